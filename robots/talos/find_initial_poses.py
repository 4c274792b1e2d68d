"""TALOS robot data and the initial poses of its scenarios (PlaCo IK); writes robot.yaml.

Environment (world frame: the floor, z up, x forward of the robot):

- the floor z = 0, normal +z;
- a wall in front, the plane x = X_WALL, normal −x, a WALL_SIZE patch centred on WALL_CENTER
  (the right hand presses forward on it);
- a table to the front left, its top z = Z_TABLE, normal +z, a TABLE_SIZE patch centred on
  TABLE_CENTER (the left forearm rests on it).

Poses: ``standing`` (feet flat, CoM over the middle of the feet, the half-sitting posture),
``hand_on_wall`` (plus the right hand's sphere tangent to the wall at HAND_ON_WALL, the gripper
pointing at the wall) and ``forearm_and_hand`` (plus the left forearm's capsule lying on the
table along x). Solved by ``robots/humanoid_poses.py``; run
``python robots/talos/find_initial_poses.py`` to rewrite robot.yaml.

Data sources (README.md has the details):

- soles: ``left_sole_link`` / ``right_sole_link`` of the URDF, 0.107 m below the ankle, which is
  the lowest point of the foot mesh (``ankle_X_lo_res.stl``, z_min = −0.1074 m). The sole
  rectangle is where that mesh is flat (vertices within 1 mm of its lowest point span
  x ∈ [−0.103, 0.092] m, y ∈ [−0.055, 0.057] m): corners x ∈ {−0.10, 0.09}, y = ±0.055.
- hands: a sphere on ``gripper_*_base_link`` whose front point is the fingertips' end
  (z = −0.152 m in that frame, gripper pointing along −z); radius 0.04 m (the fingers' half
  spread along x is 0.048 m).
- forearms: a capsule on ``arm_*_5_link`` (the link's z axis runs along the forearm toward the
  elbow), z ∈ [0.03, 0.15] m; radius 0.075 m (the forearm mesh's enclosing circle there is
  0.076 m, centred on the axis).
- armature: talos.srdf ``<rotor_params>`` gives every leg, torso, arm and head joint a rotor
  inertia of 1e-5 kg·m² and a gear ratio of 100: reflected inertia 1e-5 × 100² = 0.1 kg·m²;
  the gripper joint has none.
"""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))  # robots/humanoid_poses.py: the solver both robots share

import humanoid_poses as hp  # noqa: E402

#: The wall plane x = X_WALL [m] [mine]: the right hand reaches it with the elbow bent.
X_WALL = 0.50
#: Wall patch: centre and size along (y, z) [m] [mine]; it ends at y = −0.05 m, so the left arm
#: (on the table in ``forearm_and_hand``) passes beside it.
WALL_CENTER = (X_WALL, -0.65, 1.0)
WALL_SIZE = (1.2, 2.0)
#: Where the right hand's sphere centre sits on the wall (its x is the wall's) [m] [mine].
HAND_ON_WALL = (X_WALL, -0.30, 1.05)
#: Table top height [m] [mine]: the forearm lies flat on it, the upper arm hanging forward.
Z_TABLE = 0.95
#: Table patch: centre and size along (x, y) [m] [mine].
TABLE_CENTER = (0.40, 0.35, Z_TABLE)
TABLE_SIZE = (0.60, 0.50)
#: Where the forearm capsule's middle rests on the table [m] [mine].
FOREARM_ON_TABLE = (0.30, 0.32, Z_TABLE)
#: Feet: sole frames at (x, y, yaw) on the floor [m, m, rad] (half-sitting's stance).
FEET = {"left_sole_link": (0.0, 0.085, 0.0), "right_sole_link": (0.0, -0.085, 0.0)}
#: Sole rectangle corners in the sole frame [m] (see the module docstring).
SOLE_X = (-0.10, 0.09)
SOLE_HALF_WIDTH = 0.055

HALF_SITTING = {
    "leg_left_1_joint": 0.0,
    "leg_left_2_joint": 0.0,
    "leg_left_3_joint": -0.411354,
    "leg_left_4_joint": 0.859395,
    "leg_left_5_joint": -0.448041,
    "leg_left_6_joint": -0.001708,
    "leg_right_1_joint": 0.0,
    "leg_right_2_joint": 0.0,
    "leg_right_3_joint": -0.411354,
    "leg_right_4_joint": 0.859395,
    "leg_right_5_joint": -0.448041,
    "leg_right_6_joint": -0.001708,
    "torso_1_joint": 0.0,
    "torso_2_joint": 0.006761,
    "arm_left_1_joint": 0.25847,
    "arm_left_2_joint": 0.173046,
    "arm_left_3_joint": -0.0002,
    "arm_left_4_joint": -0.525366,
    "arm_right_1_joint": -0.25847,
    "arm_right_2_joint": -0.173046,
    "arm_right_3_joint": 0.0002,
    "arm_right_4_joint": -0.525366,
}

REDUCED_JOINTS = [f"leg_{s}_{i}_joint" for s in ("left", "right") for i in range(1, 7)]


def armature() -> dict[str, float]:
    """Reflected rotor inertia [kg·m²] per joint, from talos.srdf's rotor_params (0.1 each)."""
    joints = [f"leg_{s}_{i}_joint" for s in ("left", "right") for i in range(1, 7)]
    joints += ["torso_1_joint", "torso_2_joint"]
    joints += [f"arm_{s}_{i}_joint" for s in ("left", "right") for i in range(1, 8)]
    joints += ["head_1_joint", "head_2_joint"]
    return dict.fromkeys(joints, 1e-5 * 100.0**2)


def contact_geometry() -> list[dict]:
    """Feet, hands and forearms (robot.yaml ``contact_geometry``)."""
    x0, x1 = SOLE_X
    w = SOLE_HALF_WIDTH
    out: list[dict] = []
    for side in ("left", "right"):
        out.append(
            {
                "name": f"{side}_foot",
                "frame": f"{side}_sole_link",
                "shape": "sole",
                "corners": [[x1, w, 0.0], [x1, -w, 0.0], [x0, -w, 0.0], [x0, w, 0.0]],
                "normal": [0.0, 0.0, 1.0],
                "description": "flat part of the foot mesh; normal = sole frame +z",
            }
        )
    for side in ("left", "right"):
        out.append(
            {
                "name": f"{side}_hand",
                "frame": f"gripper_{side}_base_link",
                "shape": "sphere",
                "center": [0.0, 0.0, -0.112],
                "radius": 0.04,
                "description": "fingertips' end (gripper along -z)",
            }
        )
    for side in ("left", "right"):
        out.append(
            {
                "name": f"{side}_forearm",
                "frame": f"arm_{side}_5_link",
                "shape": "capsule",
                "from": [0.0, 0.0, 0.03],
                "to": [0.0, 0.0, 0.15],
                "radius": 0.075,
                "description": "forearm between wrist and elbow (link z toward the elbow)",
            }
        )
    return out


def surfaces() -> dict[str, object]:
    """The surfaces of the experiments."""
    return {
        "floor": hp.Plane("floor", (0.0, 0.0, 0.0), (0.0, 0.0, 1.0), (3.0, 3.0)),
        "wall": hp.Plane("wall", WALL_CENTER, (-1.0, 0.0, 0.0), WALL_SIZE, bounded=True),
        "table": hp.Plane("table", TABLE_CENTER, (0.0, 0.0, 1.0), TABLE_SIZE, bounded=True),
    }


def goals() -> list[object]:
    """The three poses."""
    s = surfaces()
    hand = hp.Touch(
        "right_hand",
        "wall",
        "gripper_right_base_link",
        at=HAND_ON_WALL,
        axis=((0.0, 0.0, -1.0), (1.0, 0.0, 0.0)),
        sensor="wrist_right_ft_link",
    )
    forearm = hp.Touch(
        "left_forearm",
        "table",
        "arm_left_5_link",
        at=FOREARM_ON_TABLE,
        axis=((0.0, 0.0, 1.0), (-1.0, 0.0, 0.0)),
        sensor="wrist_left_ft_link",
    )
    com = (0.0, 0.0)
    return [
        hp.PoseGoal(
            "standing",
            "feet flat on the floor, half-sitting posture",
            FEET,
            com,
            surfaces=(s["floor"],),
        ),
        hp.PoseGoal(
            "hand_on_wall",
            "feet flat, right hand on the wall in front",
            FEET,
            com,
            touches=(hand,),
            surfaces=(s["floor"], s["wall"]),
        ),
        hp.PoseGoal(
            "forearm_and_hand",
            "feet flat, left forearm on the table, right hand on the wall",
            FEET,
            com,
            touches=(forearm, hand),
            surfaces=(s["floor"], s["table"], s["wall"]),
        ),
    ]


def robot_data() -> object:
    """Everything robot.yaml holds, before the IK."""
    return hp.RobotData(
        name="talos",
        header=(
            "# TALOS metadata for wbc. Generated by robots/talos/find_initial_poses.py (PlaCo IK\n"
            "# for the poses); edit that script, not this file. Sources: README.md.\n"
        ),
        static={
            "name": "talos",
            "description": (
                "PAL Robotics TALOS humanoid (reduced model: arms without fingers), floating "
                "base. URDF and meshes from example-robot-data (talos_data, talos_reduced.urdf)."
            ),
            "urdf": "example-robot-data:talos_data/robots/talos_reduced.urdf",
            "base": "floating",
            "tools": {
                "left_hand": {"frame": "gripper_left_base_link", "radius": 0.0},
                "right_hand": {"frame": "gripper_right_base_link", "radius": 0.0},
            },
            "frames": {
                "soles": ["left_sole_link", "right_sole_link"],
                "hands": ["gripper_left_base_link", "gripper_right_base_link"],
                "forearms": ["arm_left_5_link", "arm_right_5_link"],
                "wrist_sensors": ["wrist_left_ft_link", "wrist_right_ft_link"],
            },
        },
        added_frames=[],
        contact_geometry=contact_geometry(),
        armature=armature(),
        posture=HALF_SITTING,
        soles={"left_sole_link": "left_foot", "right_sole_link": "right_foot"},
        goals=goals(),
        extra_poses={"half_sitting": HALF_SITTING},
        frozen_joints=("gripper_left_joint", "gripper_right_joint", "head_1_joint", "head_2_joint"),
        notes={
            "environment": (
                f"world = floor, z up, x forward. Wall: plane x = {X_WALL} m, normal -x, "
                f"{WALL_SIZE[0]} x {WALL_SIZE[1]} m (y, z) centred at y = {WALL_CENTER[1]}, "
                f"z = {WALL_CENTER[2]} m. Table: "
                f"top z = {Z_TABLE} m, normal +z, {TABLE_SIZE[0]} x {TABLE_SIZE[1]} m centred "
                f"at x = {TABLE_CENTER[0]}, y = {TABLE_CENTER[1]} m. Feet at y = +-0.085 m."
            ),
            "torque_limits": "URDF <limit effort>",
            "generated_by": "robots/talos/find_initial_poses.py (do not edit by hand)",
        },
    )


def main(argv: list[str] | None = None) -> int:
    """Solve the poses and rewrite robot.yaml."""
    del argv
    return hp.main(robot_data(), HERE)


if __name__ == "__main__":
    raise SystemExit(main())
