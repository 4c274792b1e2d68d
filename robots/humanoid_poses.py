"""Initial poses of the humanoid scenarios by PlaCo's whole-body kinematics solver.

Shared by ``robots/talos/find_initial_poses.py`` and ``robots/g1/find_initial_poses.py``: each
robot script states its data (sole frames, contact geometry, armature, the surfaces of its
experiments and what touches them) and calls :func:`main`, which solves every pose with PlaCo,
checks it with pinocchio on wbc's own model (frames added from robot.yaml) and rewrites the
robot's ``robot.yaml``.

What a pose solve asks of PlaCo's ``KinematicsSolver`` (floating base free, joint limits on):

- hard: every sole frame at its target pose on the floor (flat, z = 0, given x, y and yaw);
- hard: every contact geometry tangent to its surface (a sphere's centre at distance r along the
  surface normal; both axis ends of a capsule at distance r, so the capsule lies flat on it);
- soft: where on the surface the contact sits (the tangential coordinates), the CoM over a target
  point of the floor (x, y), an axis of the contact link aligned with a world direction, and a
  posture regularisation toward the robot's reference posture.

PlaCo gets the URDF with one fixed link added per frame of robot.yaml's ``added_frames`` and one
per contact point (sphere centres, capsule ends), so every target is a frame origin. The checks
(repeated by ``tests/test_humanoid_plant_poses.py``) run on wbc's model: sole height and tilt,
tangency gaps, CoM over the support polygon, joint-limit margins.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import yaml
from numpy.typing import NDArray

Array = NDArray[np.float64]

#: Solver iterations per pose, and the residual [m | rad] below which a pose is accepted.
ITERATIONS = 400
TOLERANCE = 1e-7
#: Weight of PlaCo's step regularisation (damping of the full-step iteration).
REGULARIZATION = 1e-2
#: Distance kept from every joint limit [rad] (joints with a range under 4× this keep theirs).
LIMIT_MARGIN = 0.1


@dataclass(frozen=True)
class Plane:
    """A plane surface of an experiment (robot.yaml ``experiments.<name>.surfaces``).

    Attributes:
        name: surface name.
        point: centre of the patch, world [m], shape (3,).
        normal: unit normal out of the environment toward the robot, world.
        size: extent of the patch along its two tangent axes [m] (drawing; contact if bounded).
        bounded: contact only over the patch (a table top), not the whole half-space.
    """

    name: str
    point: tuple[float, float, float]
    normal: tuple[float, float, float]
    size: tuple[float, float] = (2.0, 2.0)
    bounded: bool = False

    def signed_distance(self, p: Array) -> float:
        """Signed distance of world point ``p`` [m]; positive on the robot's side."""
        return float(np.asarray(self.normal) @ (np.asarray(p) - np.asarray(self.point)))

    def as_yaml(self) -> dict[str, Any]:
        """The robot.yaml entry."""
        return {
            "name": self.name,
            "type": "plane",
            "point": [float(x) for x in self.point],
            "normal": [float(x) for x in self.normal],
            "size": [float(x) for x in self.size],
            "bounded": self.bounded,
        }


@dataclass(frozen=True)
class Touch:
    """A contact geometry resting on a surface in a pose.

    Attributes:
        geometry: contact-geometry name (sphere or capsule of robot.yaml).
        surface: surface name.
        frame: the frame a controller attaches the contact to (the geometry's link frame).
        at: soft target of the contact's centre along the surface's tangent directions, world
            [m] (only the components orthogonal to the normal count); None leaves it free.
        axis: (axis in the geometry frame, world direction) to align softly, or None.
        sensor: the force/torque sensor frame between the contact and the robot, or None.
    """

    geometry: str
    surface: str
    frame: str
    at: tuple[float, float, float] | None = None
    axis: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None
    sensor: str | None = None


@dataclass(frozen=True)
class PoseGoal:
    """One initial pose to solve.

    Attributes:
        name: pose name in robot.yaml.
        description: one line for robot.yaml.
        feet: sole frame → (x, y, yaw) on the floor [m, m, rad].
        com_xy: CoM target over the floor [m], world.
        touches: contact geometries on surfaces (hands, forearms).
        surfaces: the experiment's surfaces (the floor first).
        posture_weight: weight of the posture regularisation (soft, relative to the others).
    """

    name: str
    description: str
    feet: dict[str, tuple[float, float, float]]
    com_xy: tuple[float, float]
    touches: tuple[Touch, ...] = ()
    surfaces: tuple[Plane, ...] = ()
    posture_weight: float = 1e-2


@dataclass
class RobotData:
    """What a robot script states; :func:`main` turns it into robot.yaml.

    Attributes:
        name: robot folder name.
        header: comment lines at the top of robot.yaml.
        static: the robot.yaml keys written as given (description, urdf, base, tools, …).
        added_frames: robot.yaml ``added_frames`` entries (frames the URDF lacks).
        contact_geometry: robot.yaml ``contact_geometry`` entries.
        armature: joint → reflected rotor inertia [kg·m²].
        posture: the reference posture, joint → angle [rad] (regularisation target and the
            ``standing`` pose's joint angles before the solve).
        soles: sole frame → foot geometry name (shape ``sole``).
        goals: the poses to solve.
        notes: robot.yaml ``notes``.
        extra_poses: poses written as given (no IK), e.g. a published reference posture.
        frozen_joints: joints the IK keeps at their posture value (grippers, head).
    """

    name: str
    header: str
    static: dict[str, Any]
    added_frames: list[dict[str, Any]]
    contact_geometry: list[dict[str, Any]]
    armature: dict[str, float]
    posture: dict[str, float]
    soles: dict[str, str]
    goals: list[PoseGoal]
    notes: dict[str, Any] = field(default_factory=dict)
    extra_poses: dict[str, dict[str, float]] = field(default_factory=dict)
    frozen_joints: tuple[str, ...] = ()


# ------------------------------------------------------------------------------------- PlaCo
def _fixed_link(name: str, parent: str, xyz: Array, rpy: Array) -> str:
    x, y, z = (f"{float(v):.12g}" for v in xyz)
    r, p, w = (f"{float(v):.12g}" for v in rpy)
    return (
        f'<link name="{name}"/><joint name="{name}_joint" type="fixed">'
        f'<parent link="{parent}"/><child link="{name}"/>'
        f'<origin xyz="{x} {y} {z}" rpy="{r} {p} {w}"/></joint>'
    )


def _frame_parent_link(model: pin.Model, frame: str) -> tuple[str, pin.SE3]:
    """The URDF link (body frame) a frame hangs from, and the frame's placement in it."""
    fid = model.getFrameId(frame)
    target = model.frames[fid]
    f = target
    while f.type != pin.BODY and f.parentFrame != fid:
        fid = f.parentFrame
        f = model.frames[fid]
    if f.type != pin.BODY:
        raise RuntimeError(f"frame {frame} is not on a URDF link")
    # both placements are in the parent joint's frame
    return f.name, f.placement.inverse() * target.placement


def contact_points(geometry: dict[str, Any]) -> list[tuple[str, Array]]:
    """IK point frames of one geometry: (suffix, point in the geometry frame [m])."""
    if geometry["shape"] == "sphere":
        return [("c", np.asarray(geometry.get("center", [0.0, 0.0, 0.0]), float))]
    if geometry["shape"] == "capsule":
        return [
            ("a", np.asarray(geometry["from"], float)),
            ("b", np.asarray(geometry["to"], float)),
        ]
    return []


def placo_robot(urdf: Path, data: RobotData, model: pin.Model) -> Any:
    """PlaCo's RobotWrapper on the URDF with the added frames and the contact points as links."""
    import placo

    text = urdf.read_text()
    text = re.sub(r"<collision\b.*?</collision>", "", text, flags=re.S)
    text = re.sub(r"<visual\b.*?</visual>", "", text, flags=re.S)
    links = []
    for f in data.added_frames:
        links.append(_fixed_link(f["name"], f["parent"], f["translation"], f.get("rpy", [0] * 3)))
    for g in data.contact_geometry:
        link, T_link_frame = _frame_parent_link(model, g["frame"])
        for suffix, p in contact_points(g):
            links.append(
                _fixed_link(f"ik_{g['name']}_{suffix}", link, T_link_frame.act(p), np.zeros(3))
            )
    text = text.replace("</robot>", "\n".join(links) + "\n</robot>")
    return placo.RobotWrapper(str(urdf.parent), placo.Flags.ignore_collisions, text)


def solve_goal(
    probot: Any, data: RobotData, goal: PoseGoal, q_start: Array
) -> tuple[Array, float, int]:
    """Solve one pose with PlaCo's KinematicsSolver; (q in PlaCo order, residual, iterations)."""
    import placo

    geoms = {g["name"]: g for g in data.contact_geometry}
    planes = {s.name: s for s in goal.surfaces}
    probot.state.q = q_start.copy()
    probot.update_kinematics()
    model = probot.model
    for j in range(2, model.njoints):  # the actuated joints, limits shrunk by LIMIT_MARGIN
        name = model.names[j]
        lo = model.lowerPositionLimit[model.joints[j].idx_q]
        hi = model.upperPositionLimit[model.joints[j].idx_q]
        if hi - lo > 4.0 * LIMIT_MARGIN and name not in data.frozen_joints:
            probot.set_joint_limits(name, lo + LIMIT_MARGIN, hi - LIMIT_MARGIN)
            i = model.joints[j].idx_q
            probot.state.q[i] = min(max(probot.state.q[i], lo + LIMIT_MARGIN), hi - LIMIT_MARGIN)
    probot.update_kinematics()
    solver = placo.KinematicsSolver(probot)
    solver.mask_fbase(False)
    for name in data.frozen_joints:
        solver.mask_dof(name)
    solver.enable_joint_limits(True)
    solver.enable_velocity_limits(False)
    hard: list[Any] = []
    late: list[Any] = []  # contact tasks made hard once the pose is near
    for sole, (x, y, yaw) in goal.feet.items():
        T = np.eye(4)
        T[:3, :3] = pin.utils.rotate("z", yaw)
        T[:3, 3] = (x, y, 0.0)
        task = solver.add_frame_task(sole, T)
        task.configure(sole, "hard", 1.0, 1.0)
        hard += [task.position(), task.orientation()]
    for touch in goal.touches:
        g, s = geoms[touch.geometry], planes[touch.surface]
        n = np.asarray(s.normal, float)
        axis = "xyz"[int(np.argmax(np.abs(n)))]
        if abs(abs(n).max() - 1.0) > 1e-12:
            raise ValueError(f"surface {s.name}: the IK needs a normal along a world axis")
        names = [f"ik_{g['name']}_{suffix}" for suffix, _ in contact_points(g)]
        for name in names:  # tangent: the point at distance r above the plane along n
            target = np.asarray(s.point, float) + g["radius"] * n
            task = solver.add_position_task(name, target)
            task.mask.set_axises(axis)
            # soft (strong) first: a far target as a hard equality makes PlaCo's linearised
            # step infeasible against the joint limits; hard once close (below)
            task.configure(f"{name}_normal", "soft", 1e3)
            hard.append(task)
            late.append(task)
        if touch.at is not None:
            tangent = "".join(a for a in "xyz" if a != axis)
            for name in names:
                task = solver.add_position_task(name, np.asarray(touch.at, float))
                task.mask.set_axises(tangent)
                task.configure(f"{name}_place", "soft", 1.0 / len(names))
        if touch.axis is not None:
            local, world = touch.axis
            task = solver.add_axisalign_task(touch.frame, np.asarray(local), np.asarray(world))
            task.configure(f"{touch.frame}_axis", "soft", 0.3)
    com = solver.add_com_task(np.array([*goal.com_xy, 0.0]))
    com.mask.set_axises("xy")
    com.configure("com", "soft", 10.0)
    posture = solver.add_joints_task()
    posture.set_joints(dict(data.posture))
    posture.configure("posture", "soft", goal.posture_weight)
    # PlaCo applies each step in full: without a step penalty the iteration cycles between two
    # configurations against the joint limits; this damps it into converging
    solver.add_regularization_task(REGULARIZATION)
    residual = math.inf
    for it in range(ITERATIONS):
        if it == ITERATIONS // 4:
            for task in late:
                task.configure(task.name, "hard", 1.0)
        solver.solve(True)
        probot.update_kinematics()
        residual = max(float(t.error_norm()) for t in hard) if hard else 0.0
        if it > ITERATIONS // 4 and residual < TOLERANCE:
            break
    return np.array(probot.state.q), residual, it + 1


# ------------------------------------------------------------------------------------- checks
def analyse(robot: Any, data: RobotData, goal: PoseGoal, q: Array) -> dict[str, Any]:
    """Checks of a pose on wbc's model: soles, tangency, CoM margin, joint margins."""
    model = robot.model
    d = model.createData()
    pin.framesForwardKinematics(model, d, q)
    com = pin.centerOfMass(model, d, q)
    geoms = {g["name"]: g for g in data.contact_geometry}
    planes = {s.name: s for s in goal.surfaces}
    soles = {}
    corners_world = []
    for sole in goal.feet:
        T = d.oMf[model.getFrameId(sole)]
        tilt = math.acos(max(-1.0, min(1.0, T.rotation[2, 2])))
        foot = geoms[data.soles[sole]]
        pts = [T.act(np.asarray(c, float)) for c in foot["corners"]]
        corners_world += pts
        soles[sole] = {
            "z_m": float(T.translation[2]),
            "tilt_rad": tilt,
            "corner_z_m": [float(p[2]) for p in pts],
        }
    gaps = {}
    for touch in goal.touches:
        g, s = geoms[touch.geometry], planes[touch.surface]
        T = d.oMf[model.getFrameId(g["frame"])]
        centres = [T.act(p) for _, p in contact_points(g)]
        gaps[f"{touch.geometry}->{touch.surface}"] = [
            s.signed_distance(c) - g["radius"] for c in centres
        ]
    margin = np.minimum(q - model.lowerPositionLimit, model.upperPositionLimit - q)[7:]
    frozen = [robot.joint_q_index(j) - 7 for j in data.frozen_joints]
    margin = np.delete(margin, frozen)
    return {
        "soles": soles,
        "tangency_gap_m": gaps,
        "com_m": com,
        "com_margin_m": polygon_margin(np.array(corners_world)[:, :2], com[:2]),
        "joint_margin_rad": margin,
    }


def polygon_margin(points: Array, p: Array) -> float:
    """Signed distance [m] of ``p`` inside the convex hull of ``points`` (2-D; > 0 inside)."""
    from scipy.spatial import ConvexHull

    hull = ConvexHull(points)
    # hull.equations: a·x + b ≤ 0 inside, (a unit)
    return float(-(hull.equations[:, :2] @ p + hull.equations[:, 2]).max())


# ------------------------------------------------------------------------------------- writer
def _r(x: float) -> float:
    return float(round(float(x), 12)) + 0.0


def robot_yaml(data: RobotData, robot: Any, poses: dict[str, Array]) -> dict[str, Any]:
    """The robot.yaml content."""
    names = robot.actuated_joint_names
    out: dict[str, Any] = dict(data.static)
    out["armature"] = {j: float(v) for j, v in data.armature.items()}
    if data.added_frames:
        out["added_frames"] = data.added_frames
    all_poses = {k: dict(v) for k, v in data.extra_poses.items()}
    base_poses = {}
    for name, q in poses.items():
        all_poses[name] = {j: _r(q[robot.joint_q_index(j)]) for j in names}
        quat = q[3:7] / np.linalg.norm(q[3:7])
        base_poses[name] = [_r(x) for x in (*q[:3], *quat)]
    out["poses"] = all_poses
    out["base_poses"] = base_poses
    out["contact_geometry"] = data.contact_geometry
    experiments = {}
    for goal in data.goals:
        experiments[goal.name] = {
            "pose": goal.name,
            "description": goal.description,
            "surfaces": [s.as_yaml() for s in goal.surfaces],
            "supports": [
                {"geometry": data.soles[sole], "surface": goal.surfaces[0].name, "frame": sole}
                for sole in goal.feet
            ],
            "contacts": [
                {
                    "geometry": t.geometry,
                    "surface": t.surface,
                    "frame": t.frame,
                    **({"sensor": t.sensor} if t.sensor else {}),
                }
                for t in goal.touches
            ],
        }
    out["experiments"] = experiments
    out["notes"] = data.notes
    return out


def solve_all(data: RobotData, folder: Path) -> tuple[Any, dict[str, Array], dict[str, Any]]:
    """Solve every pose of ``data``; (wbc robot, poses in wbc's q order, solver statistics)."""
    import wbc.robots

    spec = wbc.robots.RobotYaml.model_validate(
        data.static
        | {
            "added_frames": data.added_frames,
            "contact_geometry": data.contact_geometry,
            "armature": data.armature,
        }
    )
    urdf, _ = wbc.robots.resolve_urdf(spec, folder)
    robot = wbc.robots.build(spec, folder, visuals=False)
    probot = placo_robot(urdf, data, robot.model)
    if list(probot.model.names) != list(robot.model.names):
        raise RuntimeError("PlaCo's model orders the joints differently from wbc's")
    # the posture regularisation holds every joint: those the robot script leaves out at 0
    data.posture = {j: data.posture.get(j, 0.0) for j in robot.actuated_joint_names}
    q_start = robot.configuration(data.posture)
    q_start[2] = 1.0
    poses, stats = {}, {}
    for goal in data.goals:
        q, res, it = solve_goal(probot, data, goal, q_start)
        if not res < 1e-5:
            raise RuntimeError(f"{data.name} {goal.name}: IK residual {res:.2e} after {it} steps")
        poses[goal.name] = q
        stats[goal.name] = {"residual": res, "iterations": it}
    return robot, poses, stats


def main(data: RobotData, folder: Path) -> int:
    """Solve, print the checks, write ``folder/robot.yaml``."""
    np.set_printoptions(precision=4, suppress=True)
    robot, poses, stats = solve_all(data, folder)
    goals = {g.name: g for g in data.goals}
    for name, q in poses.items():
        a = analyse(robot, data, goals[name], q)
        res, its = stats[name]["residual"], stats[name]["iterations"]
        print(f"== {data.name} {name}: residual {res:.1e} after {its} iterations")
        print(f"   base [m, quat] {q[:7]}")
        for sole, s in a["soles"].items():
            print(f"   {sole}: z {s['z_m']:.2e} m, tilt {s['tilt_rad']:.2e} rad")
        for k, v in a["tangency_gap_m"].items():
            print(f"   tangency gap {k}: {np.array(v)} m")
        print(f"   CoM {a['com_m']} m, {a['com_margin_m'] * 1e3:.1f} mm inside the support")
        print(f"   smallest joint margin {np.degrees(a['joint_margin_rad'].min()):.1f} deg")
    content = robot_yaml(data, robot, poses)
    path = folder / "robot.yaml"
    path.write_text(
        data.header + yaml.safe_dump(content, sort_keys=False, allow_unicode=True, width=100)
    )
    print(f"wrote {path}")
    return 0
