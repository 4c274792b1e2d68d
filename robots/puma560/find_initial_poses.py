"""Initial poses of the paper's PUMA560 experiments by inverse kinematics; writes robot.yaml.

Environment (world frame = the robot's mounting surface, z up, x forward, AKB frame 0 axes):

- a horizontal table, the plane z = Z_TABLE, normal +z;
- a vertical board at 90° to the table, the plane y = Y_BOARD, normal −y (it stands on the +y side
  of the tool, the side the board bar points to);
- three-contact experiment only: a plane touching the upper (outer) face of the forearm, normal
  along the forearm's X3 at that pose, pointing toward the robot.

The IK solves exactly the paper's task set of §4.1 (6 equations, 6 joints): the table-tip sphere
tangent to the table (1), the board-tip sphere tangent to the board (1), the tool-flange
orientation equal to R_WORLD_FLANGE (3) and the wrist-centre x coordinate (1). Newton steps with a
small damping (damped least squares on pinocchio's Jacobians), stopped at a residual below 1e-12.
For §4.2 the same equations are solved at another wrist x; the link-3 surface is then the plane
tangent to the forearm capsule at the ``link3_contact`` point, with the contact normal along X3.

Checks printed (and repeated by tests/test_puma560.py): tangency of every contact geometry to its
surface, no penetration of any geometry into any surface, joint-limit margins, singular values of
the contact rows J_c and of the motion rows projected into the null space of J_c.

Run ``python robots/puma560/find_initial_poses.py`` after ``build.py``; it rewrites robot.yaml.
"""

from __future__ import annotations

import importlib.util
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pinocchio as pin
import yaml
from numpy.typing import NDArray

HERE = Path(__file__).resolve().parent


def _load_build() -> ModuleType:
    """Import robots/puma560/build.py (not a package) as module ``puma560_build``."""
    if "puma560_build" in sys.modules:
        return sys.modules["puma560_build"]
    spec = importlib.util.spec_from_file_location("puma560_build", HERE / "build.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["puma560_build"] = module
    spec.loader.exec_module(module)
    return module


build = _load_build()
ROBOT_YAML = HERE / "robot.yaml"

#: Table height above the mounting surface [m] [mine].
Z_TABLE = 0.20
#: Position of the vertical board plane y = Y_BOARD [m] [mine].
Y_BOARD = 0.35
#: Tilt of the tool from vertical, about world y, tips swung back toward the robot [deg] [mine].
#: With a vertical tool the table tip hangs straight below joint 5, joint 5 cannot move it along
#: z, and the three in-plane rows of §4.2 (link-3 normal, link-3 along Z3, table z) share only
#: q2 and q3: rank 4 instead of 5. 30° gives joint 5 a lever and keeps q5 near 55-60°, far from
#: the wrist singularity q5 = 0.
TOOL_PITCH_DEG = 30.0
#: Tool orientation held in both experiments: flange y toward the board (+y); flange z down,
#: tilted by TOOL_PITCH_DEG; flange x backward. Columns are the flange axes in world coordinates.
R_WORLD_FLANGE = pin.utils.rotate("y", math.radians(TOOL_PITCH_DEG)) @ np.column_stack(
    [[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]]
)
#: Wrist-centre x coordinate of each experiment's initial pose [m] [mine].
WRIST_X = {"two_contacts": 0.65, "three_contacts": 0.60}
#: Starting guess of the IK, elbow up, wrist flipped down [deg] (the branch we want).
Q_GUESS_DEG = (0.0, -30.0, 170.0, 0.0, 45.0, 0.0)
#: Contact stiffnesses used in the paper (§4.1, §4.2) [N/m], for the scenario files.
PAPER_STIFFNESS = {
    "two_contacts": {"table": 6000.0, "board": 6000.0},
    "three_contacts": {"link3_surface": 6000.0, "table": 6000.0, "board": 3000.0},
}


@dataclass(frozen=True)
class Plane:
    """A plane surface of the environment.

    Attributes:
        name: surface name.
        point: a point of the plane, world frame [m], shape (3,).
        normal: unit normal pointing out of the environment toward the robot, world, shape (3,).
    """

    name: str
    point: NDArray[np.float64]
    normal: NDArray[np.float64]

    def signed_distance(self, p: NDArray[np.float64]) -> float:
        """Signed distance of point p from the plane [m]; positive on the robot side."""
        return float(self.normal @ (p - self.point))


def _frame_ids(model: pin.Model) -> dict[str, int]:
    return {f.name: i for i, f in enumerate(model.frames)}


def wrap_into_limits(model: pin.Model, q: NDArray[np.float64]) -> NDArray[np.float64]:
    """Add multiples of 2π to each joint angle so it lies in its position limits (when possible)."""
    q = np.array(q, dtype=float)
    for i in range(model.nq):
        while q[i] > model.upperPositionLimit[i]:
            q[i] -= 2 * math.pi
        while q[i] < model.lowerPositionLimit[i]:
            q[i] += 2 * math.pi
    return q


def solve_two_tip_pose(
    model: pin.Model, wrist_x: float, q_guess: NDArray[np.float64]
) -> tuple[NDArray[np.float64], float, int]:
    """Solve the 6 equations of §4.1 (tips tangent, flange orientation, wrist x) for q.

    Returns:
        (q [rad] wrapped into the joint limits, final residual norm [m | rad], iterations).
    """
    data = model.createData()
    fid = _frame_ids(model)
    r = build.TIP_RADIUS
    q = np.array(q_guess, dtype=float)
    res = math.inf
    for it in range(200):
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        T_tt = data.oMf[fid["table_tip"]]
        T_bt = data.oMf[fid["board_tip"]]
        T_fl = data.oMf[fid["tool_flange"]]
        T_wc = data.oMf[fid["wrist_center"]]
        e = np.r_[
            T_tt.translation[2] - (Z_TABLE + r),
            T_bt.translation[1] - (Y_BOARD - r),
            pin.log3(R_WORLD_FLANGE.T @ T_fl.rotation),
            T_wc.translation[0] - wrist_x,
        ]
        res = float(np.linalg.norm(e))
        if res < 1e-12:
            return wrap_into_limits(model, q), res, it
        lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        J = np.vstack(
            [
                pin.getFrameJacobian(model, data, fid["table_tip"], lwa)[2],
                pin.getFrameJacobian(model, data, fid["board_tip"], lwa)[1],
                pin.Jlog3(R_WORLD_FLANGE.T @ T_fl.rotation)
                @ pin.getFrameJacobian(model, data, fid["tool_flange"], pin.ReferenceFrame.LOCAL)[
                    3:
                ],
                pin.getFrameJacobian(model, data, fid["wrist_center"], lwa)[0],
            ]
        )
        dq = -np.linalg.solve(J.T @ J + 1e-8 * np.eye(model.nv), J.T @ e)
        step = float(np.abs(dq).max())
        if step > 0.1:
            dq *= 0.1 / step
        q = q + dq
    raise RuntimeError(f"IK did not converge: residual {res:.3e} after 200 iterations")


def surfaces_for(model: pin.Model, experiment: str, q: NDArray[np.float64]) -> list[Plane]:
    """Surfaces touched in ``experiment`` at pose q (table, board; link-3 surface in §4.2)."""
    planes = [
        Plane("table", np.array([0.0, 0.0, Z_TABLE]), np.array([0.0, 0.0, 1.0])),
        Plane("board", np.array([0.0, Y_BOARD, 0.0]), np.array([0.0, -1.0, 0.0])),
    ]
    if experiment == "three_contacts":
        data = model.createData()
        pin.framesForwardKinematics(model, data, q)
        T_c = data.oMf[_frame_ids(model)["link3_contact"]]
        outward = T_c.rotation[:, 0]  # x of link3_contact = link's outward normal (paper X3)
        planes.insert(0, Plane("link3_surface", T_c.translation.copy(), -outward))
    return planes


def contact_bindings(experiment: str) -> list[dict[str, Any]]:
    """Which contact geometry touches which surface, and through which frame."""
    tips = [
        {"surface": "table", "geometry": "table_tip", "frame": "table_tip"},
        {"surface": "board", "geometry": "board_tip", "frame": "board_tip"},
    ]
    if experiment == "three_contacts":
        return [
            {"surface": "link3_surface", "geometry": "forearm", "frame": "link3_contact"},
            *tips,
        ]
    return tips


def contact_geometry() -> list[dict[str, Any]]:
    """Contact shapes attached to robot frames (robot.yaml ``contact_geometry``)."""
    return [
        {"name": "table_tip", "frame": "table_tip", "shape": "sphere", "radius": build.TIP_RADIUS},
        {"name": "board_tip", "frame": "board_tip", "shape": "sphere", "radius": build.TIP_RADIUS},
        {
            "name": "forearm",
            "frame": "link3",
            "shape": "capsule",
            "radius": build.FOREARM_RADIUS,
            "from": list(build.FOREARM_CAPSULE_FROM),
            "to": list(build.FOREARM_CAPSULE_TO),
        },
    ]


def geometry_distance(
    model: pin.Model, data: pin.Data, geom: dict[str, Any], plane: Plane
) -> tuple[float, NDArray[np.float64]]:
    """Signed distance of a sphere/capsule to a plane [m] and the closest surface point (world).

    Requires ``data.oMf`` up to date. For a capsule parallel to the plane every point of its
    segment is equally close; the segment start is returned.
    """
    T = data.oMf[_frame_ids(model)[geom["frame"]]]
    if geom["shape"] == "sphere":
        centres = [T.translation]
    else:
        centres = [T.act(np.array(geom["from"], float)), T.act(np.array(geom["to"], float))]
    dists = [plane.signed_distance(c) for c in centres]
    k = int(np.argmin(dists))
    return dists[k] - geom["radius"], centres[k] - geom["radius"] * plane.normal


def contact_rows(
    model: pin.Model, q: NDArray[np.float64], experiment: str, planes: list[Plane]
) -> tuple[NDArray[np.float64], NDArray[np.float64], list[str]]:
    """Contact rows nᵀJ_p (m, nv) and the paper's motion rows (k, nv) at q.

    Contact rows: one per binding, the normal of its surface times the LOCAL_WORLD_ALIGNED linear
    Jacobian of the contact point (for tips the sphere point closest to the surface, held fixed on
    the tip body; for link 3 the origin of ``link3_contact``). Motion rows: §4.1 flange orientation
    (3) and wrist-centre x (1); §4.2 the link-3 contact point along the link (Z3) and joint 4.
    """
    data = model.createData()
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    fid = _frame_ids(model)
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    by_name = {p.name: p for p in planes}
    rows = []
    for b in contact_bindings(experiment):
        plane = by_name[b["surface"]]
        T = data.oMf[fid[b["frame"]]]
        if b["frame"] == "link3_contact":
            p_world = T.translation
        else:
            p_world = T.translation - build.TIP_RADIUS * plane.normal
        J6 = pin.getFrameJacobian(model, data, fid[b["frame"]], lwa)
        J_p = J6[:3] - pin.skew(p_world - T.translation) @ J6[3:]
        rows.append(plane.normal @ J_p)
    J_c = np.array(rows)
    if experiment == "two_contacts":
        J_fl = pin.getFrameJacobian(model, data, fid["tool_flange"], lwa)
        J_wc = pin.getFrameJacobian(model, data, fid["wrist_center"], lwa)
        J_m = np.vstack([J_fl[3:], J_wc[0]])
        names = ["flange_rot_x", "flange_rot_y", "flange_rot_z", "wrist_x"]
    else:
        T_c = data.oMf[fid["link3_contact"]]
        J_l3 = pin.getFrameJacobian(model, data, fid["link3_contact"], lwa)
        e4 = np.zeros(model.nv)
        e4[model.joints[model.getJointId("joint4")].idx_v] = 1.0
        J_m = np.vstack([T_c.rotation[:, 2] @ J_l3[:3], e4])
        names = ["link3_point_along_Z3", "joint4"]
    return J_c, J_m, names


def analyse(
    model: pin.Model, experiment: str, q: NDArray[np.float64], planes: list[Plane]
) -> dict[str, Any]:
    """Tangency, penetration, joint margins and conditioning of one experiment pose."""
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    geoms = {g["name"]: g for g in contact_geometry()}
    by_name = {p.name: p for p in planes}
    tangency = {}
    for b in contact_bindings(experiment):
        gap, _ = geometry_distance(model, data, geoms[b["geometry"]], by_name[b["surface"]])
        tangency[f"{b['geometry']}->{b['surface']}"] = gap
    clearance = {}
    for g in geoms.values():
        for p in planes:
            clearance[f"{g['name']}->{p.name}"] = geometry_distance(model, data, g, p)[0]
    J_c, J_m, _ = contact_rows(model, q, experiment, planes)
    sv_c = np.linalg.svd(J_c, compute_uv=False)
    N = np.eye(model.nv) - np.linalg.pinv(J_c) @ J_c
    sv_m = np.linalg.svd(J_m @ N, compute_uv=False)
    sv_all = np.linalg.svd(np.vstack([J_c, J_m]), compute_uv=False)
    A = pin.crba(model, data, q)
    A = np.triu(A) + np.triu(A, 1).T
    sv_lam = np.linalg.svd(J_c @ np.linalg.solve(A, J_c.T), compute_uv=False)
    margin = np.minimum(q - model.lowerPositionLimit, model.upperPositionLimit - q)
    return {
        "tangency_gap_m": tangency,
        "min_clearance_m": clearance,
        "sv_J_c": sv_c,
        "sv_J_m_null": sv_m,
        "sv_stacked": sv_all,
        "eig_Lambda_c_inv": sv_lam,
        "joint_margin_deg": np.degrees(margin),
    }


def joint_friction() -> dict[str, Any]:
    """Published joint friction, link side, for a plant model (not used by the controller)."""
    names = build.joint_names()
    return {
        "stiction_Nm": dict(zip(names, (6.3, 5.5, 2.6, 1.3, 1.0, 1.2), strict=True)),
        "stiction_source": "SCL-akb",
        "viscous_Nms_per_rad": dict(zip(names, (5.80, 9.50, 3.98, 0.41, 0.43, 0.22), strict=True)),
        "coulomb_Nm_pos_neg": dict(
            zip(
                names,
                (
                    [24.7, -27.2],
                    [13.6, -7.65],
                    [7.09, -5.64],
                    [0.85, -1.29],
                    [0.67, -1.04],
                    [0.30, -0.81],
                ),
                strict=True,
            )
        ),
        "viscous_coulomb_source": (
            "C-std-py B·G² and |Tc|·|G| (derived link-side values); Corke's "
            "motor data, so only indicative for the AKB robot; order (+dir, -dir) as printed, "
            "which for the negative gear ratios of joints 1 and 3 may be the joint's (-, +)"
        ),
    }


def _r(x: float) -> float:
    """Round to 1e-12 so the YAML stays readable; tangency is unaffected (≪ 1e-6 m)."""
    return float(round(float(x), 12)) + 0.0


def robot_yaml(
    poses: dict[str, NDArray[np.float64]], planes: dict[str, list[Plane]]
) -> dict[str, Any]:
    """Return the robot.yaml content (controller metadata) from build.py and the IK results."""
    names = build.joint_names()
    all_poses: dict[str, dict[str, float]] = {
        k: {j: _r(v) for j, v in p.items()} for k, p in build.named_poses().items()
    }
    for k, q in poses.items():
        all_poses[k] = {j: _r(v) for j, v in zip(names, q, strict=True)}
    experiments: dict[str, Any] = {}
    for k, pl in planes.items():
        experiments[k] = {
            "pose": k,
            "paper": "§4.1, Fig. 6-8" if k == "two_contacts" else "§4.2, Fig. 9-11",
            "wrist_center_x": WRIST_X[k],
            "surfaces": [
                {
                    "name": p.name,
                    "type": "plane",
                    "point": [_r(x) for x in p.point],
                    "normal": [_r(x) for x in p.normal],
                    "stiffness_paper": PAPER_STIFFNESS[k][p.name],
                }
                for p in pl
            ],
            "contacts": contact_bindings(k),
        }
    return {
        "name": build.ROBOT_NAME,
        "description": (
            "Unimation PUMA560, Armstrong-Khatib-Burdick (1986) modified-DH frames and inertias "
            "(Izz3 = 0.086), reflected rotor inertias as armature, the two-bar contact tool of "
            "Park & Khatib (2008) Fig. 6/9"
        ),
        "urdf": "puma560.urdf",
        "base": "fixed",
        "armature": {j: float(v) for j, v in build.armature().items()},
        "torque_limits": {j: float(v) for j, v in build.torque_limits().items()},
        "poses": all_poses,
        "tools": {
            "table_tip": {"frame": "table_tip", "radius": build.TIP_RADIUS},
            "board_tip": {"frame": "board_tip", "radius": build.TIP_RADIUS},
        },
        "contact_geometry": contact_geometry(),
        "experiments": experiments,
        "notes": {
            "frames": (
                "tool_flange: flange on link6; table_tip / board_tip: centres of the tip spheres "
                "(axes = tool_flange axes); wrist_center: wrist point on link6 (the paper's wrist "
                "point); link3_contact: point on the forearm surface, x = outward normal of the "
                "link (paper X3), z = along the forearm elbow->wrist (paper Z3), y = sliding "
                "direction (paper Y3)."
            ),
            "environment": (
                f"world = mounting surface, z up. Table z = {Z_TABLE} m, normal +z; board "
                f"y = {Y_BOARD} m, normal -y. Tool held tilted {TOOL_PITCH_DEG} deg from vertical "
                "about y (tips back toward the robot). The link-3 surface of three_contacts "
                "touches the forearm's upper face, normal = -x of link3_contact at that pose. "
                "Surface normals point toward the robot."
            ),
            "joint_friction": joint_friction(),
            "generated_by": "robots/puma560/find_initial_poses.py (do not edit by hand)",
        },
    }


def solve_all(
    model: pin.Model,
) -> tuple[dict[str, NDArray[np.float64]], dict[str, list[Plane]], dict[str, tuple[float, int]]]:
    """Solve every experiment pose: (poses [rad], surfaces, (residual, iterations)) by name."""
    poses: dict[str, NDArray[np.float64]] = {}
    planes: dict[str, list[Plane]] = {}
    stats: dict[str, tuple[float, int]] = {}
    for exp, x_w in WRIST_X.items():
        q, res, it = solve_two_tip_pose(model, x_w, np.radians(Q_GUESS_DEG))
        poses[exp] = q
        planes[exp] = surfaces_for(model, exp, q)
        stats[exp] = (res, it)
    return poses, planes, stats


def generate() -> dict[str, Any]:
    """Return the robot.yaml content that :func:`main` writes (used by the drift test)."""
    poses, planes, _ = solve_all(build.build_model())
    return robot_yaml(poses, planes)


def main(argv: list[str] | None = None) -> int:
    """Solve both experiment poses, print the checks and write robot.yaml."""
    del argv
    model = build.build_model()
    np.set_printoptions(precision=4, suppress=True)
    poses, planes, stats = solve_all(model)
    for exp, q in poses.items():
        res, it = stats[exp]
        a = analyse(model, exp, q, planes[exp])
        print(f"== {exp}: residual {res:.1e} after {it} iterations")
        print(f"   q [deg]            {np.degrees(q)}")
        print(
            f"   joint margin [deg] {a['joint_margin_deg']}"
            f"  (min {a['joint_margin_deg'].min():.1f})"
        )
        for k, v in a["tangency_gap_m"].items():
            print(f"   tangency gap {k}: {v:.2e} m")
        others = {k: v for k, v in a["min_clearance_m"].items() if k not in a["tangency_gap_m"]}
        print(f"   smallest clearance to a non-contact surface: {min(others.values()):.3f} m")
        print(f"   singular values J_c:           {a['sv_J_c']}")
        print(f"   singular values J_m N_c:       {a['sv_J_m_null']}")
        print(f"   singular values [J_c; J_m]:    {a['sv_stacked']}")
        print(f"   eigenvalues of Λ_c⁻¹ = J_c A⁻¹ J_cᵀ [1/kg]: {a['eig_Lambda_c_inv']}")
    content = robot_yaml(poses, planes)
    header = (
        "# PUMA560 metadata for wbc. Generated by robots/puma560/find_initial_poses.py from the\n"
        "# parameter table in build.py; edit those, not this file. Sources: README.md.\n"
    )
    ROBOT_YAML.write_text(
        header + yaml.safe_dump(content, sort_keys=False, allow_unicode=True, width=100)
    )
    print(f"wrote {ROBOT_YAML}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
