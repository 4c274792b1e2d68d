"""Unitree G1 robot data and the initial poses of its scenarios (PlaCo IK); writes robot.yaml.

Environment (world frame: the floor, z up, x forward of the robot):

- the floor z = 0, normal +z;
- a table in front, its top z = Z_TABLE, normal +z, a TABLE_SIZE patch centred on TABLE_CENTER.

Poses: ``standing`` (feet flat, CoM over the middle of the feet, Unitree's knees-bent stance)
and ``hands_on_table`` (plus both hands' spheres on the table at HANDS_ON_TABLE, the hands
pointing down, the CoM moved COM_SHIFT toward the table). Solved by
``robots/humanoid_poses.py``; run ``python robots/g1/find_initial_poses.py`` to rewrite robot.yaml.

Data sources (README.md has the details):

- soles: the URDF's ``*_ankle_roll_link`` carries four collision spheres (radius 5 mm) at
  x ∈ {−0.05, 0.12} m, y = ±0.025 (heel) / ±0.03 (toe), z = −0.03 m: the sole plane is
  z = −0.035 m, which is also the lowest point of the foot mesh (−0.0354 m). The added frame
  ``*_sole`` sits on the sole plane at the middle of those points, (0.035, 0, −0.035) m in the
  ankle-roll frame, axes parallel to it; the corners are the four sphere contact points.
- hands: a sphere on ``*_rubber_hand`` whose far point is the hand's end (x = 0.132 m in that
  frame, the mesh's extent); radius 0.032 m (the hand is 0.067 m thick along y), centre at the
  middle of the mesh's y and z extents.
- forearms: a capsule on ``*_elbow_link`` (the forearm runs along the link's x), x ∈ [0.02,
  0.09] m; radius 0.037 m (the mesh's enclosing circle there, centre (±0.006, −0.01) in y, z).
- armature: the reflected rotor inertias of the G1's actuators as published with Unitree's
  motor data in the G1 actuator configurations of mjlab / BeyondMimic (HybridRobotics
  whole_body_tracking): 7520-14 motor 0.010177520 kg·m² (hip pitch, hip yaw, waist yaw),
  7520-22 0.025101925 (hip roll, knee), 5020 0.003609725 (shoulders, elbow, wrist roll),
  4010 0.00425 (wrist pitch, yaw); the ankles and the waist roll/pitch are driven by two 5020
  through a linkage: 2 × 0.003609725.
"""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))  # robots/humanoid_poses.py: the solver both robots share

import humanoid_poses as hp  # noqa: E402

#: Table top height [m] [mine]: the hands reach it with the elbows bent, the torso upright.
Z_TABLE = 0.70
#: Table patch: centre and size along (x, y) [m] [mine].
TABLE_CENTER = (0.45, 0.0, Z_TABLE)
TABLE_SIZE = (0.50, 0.90)
#: Where the hands' sphere centres sit on the table (x, ±y) [m] [mine].
HANDS_ON_TABLE = (0.30, 0.17)
#: How far the CoM moves toward the table in ``hands_on_table`` [m] [mine].
COM_SHIFT = 0.02
#: Feet: sole frames at (x, y, yaw) on the floor [m, m, rad].
FEET = {"left_sole": (0.0, 0.12, 0.0), "right_sole": (0.0, -0.12, 0.0)}
#: The sole frame in the ankle-roll frame [m] (see the module docstring).
SOLE_IN_ANKLE = (0.035, 0.0, -0.035)
#: Sole corner points in the sole frame [m]: (x, half width) of the toe and of the heel.
TOE = (0.085, 0.03)
HEEL = (-0.085, 0.025)

#: Unitree's knees-bent standing posture (as used by mjlab / BeyondMimic for the G1) [rad].
STANDING = {
    "left_hip_pitch_joint": -0.312,
    "left_knee_joint": 0.669,
    "left_ankle_pitch_joint": -0.363,
    "right_hip_pitch_joint": -0.312,
    "right_knee_joint": 0.669,
    "right_ankle_pitch_joint": -0.363,
    "left_shoulder_pitch_joint": 0.2,
    "left_shoulder_roll_joint": 0.2,
    "left_elbow_joint": 0.6,
    "right_shoulder_pitch_joint": 0.2,
    "right_shoulder_roll_joint": -0.2,
    "right_elbow_joint": 0.6,
}

ARMATURE_5020 = 0.003609725
ARMATURE_7520_14 = 0.010177520
ARMATURE_7520_22 = 0.025101925
ARMATURE_4010 = 0.00425


def armature() -> dict[str, float]:
    """Reflected rotor inertia [kg·m²] per joint (see the module docstring)."""
    out = {"waist_yaw_joint": ARMATURE_7520_14}
    out["waist_roll_joint"] = out["waist_pitch_joint"] = 2.0 * ARMATURE_5020
    for s in ("left", "right"):
        out[f"{s}_hip_pitch_joint"] = ARMATURE_7520_14
        out[f"{s}_hip_roll_joint"] = ARMATURE_7520_22
        out[f"{s}_hip_yaw_joint"] = ARMATURE_7520_14
        out[f"{s}_knee_joint"] = ARMATURE_7520_22
        out[f"{s}_ankle_pitch_joint"] = 2.0 * ARMATURE_5020
        out[f"{s}_ankle_roll_joint"] = 2.0 * ARMATURE_5020
        for j in ("shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow", "wrist_roll"):
            out[f"{s}_{j}_joint"] = ARMATURE_5020
        out[f"{s}_wrist_pitch_joint"] = ARMATURE_4010
        out[f"{s}_wrist_yaw_joint"] = ARMATURE_4010
    return out


def added_frames() -> list[dict]:
    """The sole frames the URDF lacks."""
    return [
        {
            "name": f"{s}_sole",
            "parent": f"{s}_ankle_roll_link",
            "translation": list(SOLE_IN_ANKLE),
            "rpy": [0.0, 0.0, 0.0],
            "description": "on the sole plane, middle of the URDF's four foot contact spheres",
        }
        for s in ("left", "right")
    ]


def contact_geometry() -> list[dict]:
    """Feet, hands and forearms (robot.yaml ``contact_geometry``)."""
    (xt, wt), (xh, wh) = TOE, HEEL
    out: list[dict] = []
    for s in ("left", "right"):
        out.append(
            {
                "name": f"{s}_foot",
                "frame": f"{s}_sole",
                "shape": "sole",
                "corners": [[xt, wt, 0.0], [xt, -wt, 0.0], [xh, -wh, 0.0], [xh, wh, 0.0]],
                "normal": [0.0, 0.0, 1.0],
                "description": "the URDF's four foot contact points; normal = sole frame +z",
            }
        )
    for s, sign in (("left", -1.0), ("right", 1.0)):
        out.append(
            {
                "name": f"{s}_hand",
                "frame": f"{s}_rubber_hand",
                "shape": "sphere",
                "center": [0.1, sign * 0.015, 0.01],
                "radius": 0.032,
                "description": "end of the rubber hand (hand along +x)",
            }
        )
    for s, sign in (("left", 1.0), ("right", -1.0)):
        out.append(
            {
                "name": f"{s}_forearm",
                "frame": f"{s}_elbow_link",
                "shape": "capsule",
                "from": [0.02, sign * 0.006, -0.01],
                "to": [0.09, sign * 0.006, -0.01],
                "radius": 0.037,
                "description": "forearm (link x toward the wrist)",
            }
        )
    return out


def goals() -> list[object]:
    """The two poses."""
    floor = hp.Plane("floor", (0.0, 0.0, 0.0), (0.0, 0.0, 1.0), (3.0, 3.0))
    table = hp.Plane("table", TABLE_CENTER, (0.0, 0.0, 1.0), TABLE_SIZE, bounded=True)
    x, y = HANDS_ON_TABLE
    hands = tuple(
        hp.Touch(
            f"{s}_hand",
            "table",
            f"{s}_rubber_hand",
            at=(x, sign * y, Z_TABLE),
            axis=((1.0, 0.0, 0.0), (0.0, 0.0, -1.0)),
        )
        for s, sign in (("left", 1.0), ("right", -1.0))
    )
    return [
        hp.PoseGoal(
            "standing", "feet flat on the floor, knees bent", FEET, (0.0, 0.0), surfaces=(floor,)
        ),
        hp.PoseGoal(
            "hands_on_table",
            "feet flat, both hands on the table in front",
            FEET,
            (COM_SHIFT, 0.0),
            touches=hands,
            surfaces=(floor, table),
        ),
    ]


def robot_data() -> object:
    """Everything robot.yaml holds, before the IK."""
    return hp.RobotData(
        name="g1",
        header=(
            "# Unitree G1 metadata for wbc. Generated by robots/g1/find_initial_poses.py (PlaCo\n"
            "# IK for the poses); edit that script, not this file. Sources: README.md.\n"
        ),
        static={
            "name": "g1",
            "description": (
                "Unitree G1 humanoid (29 DoF, rev 1.0), floating base. URDF and meshes from "
                "example-robot-data (g1_description)."
            ),
            "urdf": "example-robot-data:g1_description/urdf/g1_29dof_rev_1_0.urdf",
            "base": "floating",
            "frames": {
                "soles": ["left_sole", "right_sole"],
                "hands": ["left_rubber_hand", "right_rubber_hand"],
                "forearms": ["left_elbow_link", "right_elbow_link"],
            },
        },
        added_frames=added_frames(),
        contact_geometry=contact_geometry(),
        armature=armature(),
        posture=STANDING,
        soles={"left_sole": "left_foot", "right_sole": "right_foot"},
        goals=goals(),
        notes={
            "environment": (
                f"world = floor, z up, x forward. Table: top z = {Z_TABLE} m, normal +z, "
                f"{TABLE_SIZE[0]} x {TABLE_SIZE[1]} m centred at x = {TABLE_CENTER[0]} m. "
                "Feet (sole frames) at y = +-0.12 m."
            ),
            "torque_limits": "URDF <limit effort>",
            "generated_by": "robots/g1/find_initial_poses.py (do not edit by hand)",
        },
    )


def main(argv: list[str] | None = None) -> int:
    """Solve the poses and rewrite robot.yaml."""
    del argv
    return hp.main(robot_data(), HERE)


if __name__ == "__main__":
    raise SystemExit(main())
