"""PUMA560 from published parameters: one parameter table, a pinocchio builder and a URDF writer.

The table below is the single source of truth for the bundled PUMA560. Every number carries the
id of its source (listed in ``README.md`` next to this file):

- kinematics: Armstrong, Khatib & Burdick (1986) modified DH (Craig), [C-akb];
- masses, centres of mass, principal inertias: AKB86 [C-akb = SCL-akb], with Izz3 = 0.086 kg·m²
  [SCL-akb] and the link-4 COM at z4 = −0.019 m [C-akb = SCL-akb];
- armature: AKB86 reflected rotor inertias ``inertia_gc`` [SCL-akb];
- torque limits (link side): ``force_gc_limits`` [SCL-akb = SAI2];
- joint limits: Corke 078064de [C-std-py] mapped to AKB angles (q2 and q3 shifted by 180°);
- pedestal: mounting surface to shoulder axis 0.672 m [C-std-py 078064de, d1].

Frames (modified DH): frame i sits on joint axis i, joint i rotates about its own z_i, and the
joint placement is ``Rx(α_{i-1}) · Tx(a_{i-1}) · Tz(d_i)`` (``Tz(d_i)`` commutes with ``Rz(q_i)``).
The body frame of link i equals joint frame i, so AKB's COMs and inertias are used as published.

Usage: ``python robots/puma560/build.py`` rewrites ``robots/puma560/puma560.urdf``.
This module imports only numpy, pinocchio and the standard library.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

HERE = Path(__file__).resolve().parent
URDF_PATH = HERE / "puma560.urdf"

ROBOT_NAME = "puma560"
DEG = math.pi / 180.0


@dataclass(frozen=True)
class LinkParameters:
    """One row of the parameter table: joint i and the link it moves.

    Attributes:
        link: link (body) name.
        joint: joint name.
        alpha: modified-DH twist α_{i-1} [rad].
        a: modified-DH length a_{i-1} [m].
        d: modified-DH offset d_i [m].
        mass: link mass [kg].
        com: centre of mass in link frame i [m], shape (3,).
        inertia: principal moments (Ixx, Iyy, Izz) about the COM, axes parallel to frame i
            [kg·m²]; products of inertia are zero (AKB measured principal moments only).
        armature: reflected rotor inertia on the link side [kg·m²].
        torque_limit: symmetric link-side torque limit |τ| ≤ limit [N·m].
        lower: lower joint position limit in AKB angles [rad].
        upper: upper joint position limit in AKB angles [rad].
    """

    link: str
    joint: str
    alpha: float
    a: float
    d: float
    mass: float
    com: tuple[float, float, float]
    inertia: tuple[float, float, float]
    armature: float
    torque_limit: float
    lower: float
    upper: float


# fmt: off
#: The parameter table. Kinematics [C-akb]; m, COM, I [C-akb = SCL-akb] except Izz3 = 0.086
#: [SCL-akb] (C-akb prints 0.066); armature = inertia_gc [SCL-akb]; torque limits [SCL-akb = SAI2];
#: joint limits [C-std-py 078064de] with q_AKB = q_Corke + 180° for joints 2 and 3 (README).
#: Link 1: m = 0 [C-akb]; Ixx = Iyy = 0.18 [SCL-akb] only make the inertia physically valid
#: (triangle inequality); link 1 turns about z only, so they never enter M(q) or g(q).
LINKS: tuple[LinkParameters, ...] = (
    LinkParameters("link1", "joint1", 0.0,          0.0,     0.0,
                   0.0,  (0.0, 0.0, 0.0),      (0.18, 0.18, 0.35),
                   1.14,  97.6, -160 * DEG, 160 * DEG),
    LinkParameters("link2", "joint2", -math.pi / 2, 0.0,     0.2435,
                   17.4, (0.068, 0.006, -0.016), (0.13, 0.524, 0.539),
                   4.71, 186.4, -225 * DEG, 45 * DEG),
    LinkParameters("link3", "joint3", 0.0,          0.4318,  -0.0934,
                   4.8,  (0.0, -0.070, 0.014),  (0.066, 0.0125, 0.086),
                   0.83,  89.4, -45 * DEG, 225 * DEG),
    LinkParameters("link4", "joint4", math.pi / 2,  -0.0203, 0.4331,
                   0.82, (0.0, 0.0, -0.019),    (1.8e-3, 1.8e-3, 1.3e-3),
                   0.200, 24.2, -110 * DEG, 170 * DEG),
    LinkParameters("link5", "joint5", -math.pi / 2, 0.0,     0.0,
                   0.34, (0.0, 0.0, 0.0),       (0.3e-3, 0.3e-3, 0.4e-3),
                   0.179, 20.1, -100 * DEG, 100 * DEG),
    LinkParameters("link6", "joint6", math.pi / 2,  0.0,     0.0,
                   0.09, (0.0, 0.0, 0.032),     (0.15e-3, 0.15e-3, 0.04e-3),
                   0.193, 21.3, -266 * DEG, 266 * DEG),
)
# fmt: on

#: Height of the shoulder (AKB frame 0) above the robot's mounting surface [m] [C-std-py d1].
PEDESTAL_HEIGHT = 0.672
#: Joint velocity limit written to the URDF [rad/s]. No reliable value is published; this is the
#: SAI2 placeholder. wbc does not enforce it.
VELOCITY_LIMIT_PLACEHOLDER = 1.0
#: Wrist centre to tool-mounting flange along z6 [m] [mine]; the textbook PUMA560 value d6 =
#: 56.25 mm (not in the sources of README.md, so marked as a choice).
FLANGE_OFFSET = 0.05625

# --- The paper's two-bar contact tool (Fig. 6 / Fig. 9 b), [mine]; coordinates in tool_flange ---
#: Radius of both spherical tips [m].
TIP_RADIUS = 0.015
#: Centre of the table tip: the "down" bar runs along the flange z axis [m].
TABLE_TIP_CENTER = (0.0, 0.0, 0.20)
#: Centre of the board tip: the "sideways" bar leaves the down bar at BOARD_BAR_ROOT and runs
#: along the flange +y axis [m].
BOARD_BAR_ROOT = (0.0, 0.0, 0.08)
BOARD_TIP_CENTER = (0.0, 0.20, 0.08)
#: Bar radius (visual only) [m].
BAR_RADIUS = 0.008

# --- Link-3 (forearm) contact surface, [mine]; coordinates in link3 (AKB frame 3) ---
#: The forearm centreline runs from the elbow along −y3 at x3 = a3 = −0.0203, z3 = 0 to the wrist
#: centre at y3 = −d4. It is modelled as a capsule of this radius [m].
FOREARM_RADIUS = 0.045
FOREARM_AXIS_X = -0.0203
FOREARM_CAPSULE_FROM = (FOREARM_AXIS_X, -0.06, 0.0)
FOREARM_CAPSULE_TO = (FOREARM_AXIS_X, -0.36, 0.0)
#: Default position of the link-3 contact point along the forearm (distance from the elbow axis,
#: along −y3) [m]; the controller may slide the point along the link (Contact.update).
LINK3_CONTACT_ALONG = 0.22
#: Side of the forearm touched by the link-3 surface: the link's outward normal at the contact is
#: LINK3_CONTACT_SIDE · x3 (+1 or −1). The paper's X3 is this normal direction.
LINK3_CONTACT_SIDE = -1.0


@dataclass(frozen=True)
class FixedFrame:
    """A frame rigidly attached to a link (a URDF fixed joint plus a massless child link).

    Attributes:
        name: frame (child link) name.
        parent: parent link name.
        xyz: origin in the parent link frame [m].
        rpy: roll, pitch, yaw of the frame relative to the parent link [rad].
    """

    name: str
    parent: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def joint(self) -> str:
        """Name of the URDF fixed joint that carries this frame."""
        return f"{self.name}_joint"

    def placement(self) -> pin.SE3:
        """Placement of the frame in its parent link frame."""
        return pin.SE3(pin.rpy.rpyToMatrix(*self.rpy), np.array(self.xyz, dtype=float))


def _link3_contact_frame() -> FixedFrame:
    """Link-3 contact frame: x = outward normal of the forearm (paper X3), z = along the link.

    The origin lies on the forearm surface at ``LINK3_CONTACT_ALONG`` from the elbow axis. Axes in
    frame 3 terms: x = side·x3 (normal), z = −y3 (along the forearm, elbow → wrist; paper Z3),
    y = z × x (the sliding direction, paper Y3).
    """
    s = LINK3_CONTACT_SIDE
    x_axis = np.array([s, 0.0, 0.0])
    z_axis = np.array([0.0, -1.0, 0.0])
    y_axis = np.cross(z_axis, x_axis)
    R = np.column_stack([x_axis, y_axis, z_axis])
    rpy = pin.rpy.matrixToRpy(R)
    origin = (FOREARM_AXIS_X + s * FOREARM_RADIUS, -LINK3_CONTACT_ALONG, 0.0)
    return FixedFrame(
        "link3_contact", "link3", origin, (float(rpy[0]), float(rpy[1]), float(rpy[2]))
    )


#: Fixed frames, in the order they are written to the URDF (parents before children).
FIXED_FRAMES: tuple[FixedFrame, ...] = (
    FixedFrame("wrist_center", "link6", (0.0, 0.0, 0.0)),
    FixedFrame("tool_flange", "link6", (0.0, 0.0, FLANGE_OFFSET)),
    FixedFrame("table_tip", "tool_flange", TABLE_TIP_CENTER),
    FixedFrame("board_tip", "tool_flange", BOARD_TIP_CENTER),
    _link3_contact_frame(),
)

BASE_LINK = "base_link"


def joint_names() -> tuple[str, ...]:
    """Names of the six actuated joints, base to tip."""
    return tuple(p.joint for p in LINKS)


def armature() -> dict[str, float]:
    """Reflected rotor inertias keyed by joint name [kg·m²] (the URDF cannot carry them)."""
    return {p.joint: p.armature for p in LINKS}


def torque_limits() -> dict[str, float]:
    """Symmetric link-side torque limits keyed by joint name [N·m]."""
    return {p.joint: p.torque_limit for p in LINKS}


def named_poses() -> dict[str, dict[str, float]]:
    """Return the AKB named poses [C-akb] keyed by joint name [rad]: qz, qr (ready), qstretch."""
    names = joint_names()
    poses = {
        "qz": (0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        "qr": (0.0, -math.pi / 2, math.pi / 2, 0.0, 0.0, 0.0),
        "qstretch": (0.0, 0.0, math.pi / 2, 0.0, 0.0, 0.0),
    }
    return {k: dict(zip(names, v, strict=True)) for k, v in poses.items()}


def joint_placement(index: int) -> pin.SE3:
    """Placement of joint ``index`` (0-based) in its parent: Rx(α)·Tx(a)·Tz(d) (+ pedestal)."""
    p = LINKS[index]
    M = pin.SE3(pin.utils.rotate("x", p.alpha), np.zeros(3))
    M = (
        M
        * pin.SE3(np.eye(3), np.array([p.a, 0.0, 0.0]))
        * pin.SE3(np.eye(3), np.array([0, 0, p.d]))
    )
    if index == 0:
        M = pin.SE3(np.eye(3), np.array([0.0, 0.0, PEDESTAL_HEIGHT])) * M
    return M


def link_inertia(index: int) -> pin.Inertia:
    """Spatial inertia of link ``index`` (0-based) in its own (joint) frame."""
    p = LINKS[index]
    return pin.Inertia(p.mass, np.array(p.com, dtype=float), np.diag(np.array(p.inertia)))


def build_model(with_armature: bool = True) -> pin.Model:
    """Build the PUMA560 pinocchio model directly from the parameter table.

    Args:
        with_armature: set ``model.armature`` to the reflected rotor inertias (default). False
            gives the rigid-body model only, e.g. to check that armature enters M(q).

    Returns:
        A fixed-base model, nq = nv = 6, gravity (0, 0, −9.81) m/s² in the world frame (the
        mounting surface, z up). Frames mirror those pinocchio creates from ``urdf_text()``:
        the base link, a JOINT and a BODY frame per joint, and a FIXED_JOINT and a BODY frame per
        fixed frame. Effort limits are the link-side torque limits [N·m]; position limits [rad].
    """
    model = pin.Model()
    model.name = ROBOT_NAME
    link_frame = {
        BASE_LINK: model.addFrame(
            pin.Frame(BASE_LINK, 0, 0, pin.SE3.Identity(), pin.FrameType.BODY)
        )
    }
    parent_joint = 0
    prev_frame = link_frame[BASE_LINK]
    for i, p in enumerate(LINKS):
        jid = model.addJoint(
            parent_joint,
            pin.JointModelRZ(),
            joint_placement(i),
            p.joint,
            np.array([p.torque_limit]),
            np.array([VELOCITY_LIMIT_PLACEHOLDER]),
            np.array([p.lower]),
            np.array([p.upper]),
        )
        jframe = model.addJointFrame(jid, prev_frame)
        model.appendBodyToJoint(jid, link_inertia(i), pin.SE3.Identity())
        prev_frame = model.addBodyFrame(p.link, jid, pin.SE3.Identity(), jframe)
        link_frame[p.link] = prev_frame
        parent_joint = jid
    for f in FIXED_FRAMES:
        parent = model.frames[link_frame[f.parent]]
        placement = parent.placement * f.placement()
        fj = model.addFrame(
            pin.Frame(
                f.joint,
                parent.parentJoint,
                link_frame[f.parent],
                placement,
                pin.FrameType.FIXED_JOINT,
            )
        )
        link_frame[f.name] = model.addFrame(
            pin.Frame(f.name, parent.parentJoint, fj, placement, pin.FrameType.BODY)
        )
    if with_armature:
        model.armature = np.array([p.armature for p in LINKS])
    return model


# ---------------------------------------------------------------------------------------------
# URDF writer
# ---------------------------------------------------------------------------------------------


def _f(x: float) -> str:
    """Format a float so that it parses back to the same double."""
    x = float(x)
    return "0" if x == 0.0 else repr(x)


def _v(values: tuple[float, ...] | NDArray[np.float64]) -> str:
    return " ".join(_f(x) for x in values)


def _origin(xyz: tuple[float, ...], rpy: tuple[float, ...] = (0.0, 0.0, 0.0)) -> str:
    return f'<origin xyz="{_v(xyz)}" rpy="{_v(rpy)}"/>'


def _visual(geometry: str, xyz: tuple[float, ...], rpy: tuple[float, ...], material: str) -> str:
    return (
        f"    <visual>\n      {_origin(xyz, rpy)}\n      <geometry>{geometry}</geometry>\n"
        f'      <material name="{material}"/>\n    </visual>'
    )


def _cyl(radius: float, length: float) -> str:
    return f'<cylinder radius="{_f(radius)}" length="{_f(length)}"/>'


def _box(size: tuple[float, float, float]) -> str:
    return f'<box size="{_v(size)}"/>'


def _sphere(radius: float) -> str:
    return f'<sphere radius="{_f(radius)}"/>'


_HALF_PI = math.pi / 2
#: rpy that turns a URDF cylinder (axis z) onto the x, y or z axis of its link.
_ALONG = {"x": (0.0, _HALF_PI, 0.0), "y": (_HALF_PI, 0.0, 0.0), "z": (0.0, 0.0, 0.0)}


def _bar(
    p0: tuple[float, float, float], p1: tuple[float, float, float], radius: float, material: str
) -> str:
    """Return a visual cylinder from p0 to p1 (along a coordinate axis) in link coordinates."""
    d = np.subtract(p1, p0)
    axis = "xyz"[int(np.argmax(np.abs(d)))]
    centre = tuple((np.add(p0, p1) / 2).tolist())
    return _visual(_cyl(radius, float(np.linalg.norm(d))), centre, _ALONG[axis], material)


def _visuals() -> dict[str, list[str]]:
    """Return simple visual geometry per link (cylinders, boxes, spheres), link coordinates [m]."""
    h = PEDESTAL_HEIGHT
    g: dict[str, list[str]] = {
        BASE_LINK: [
            _visual(_cyl(0.20, 0.02), (0, 0, 0.01), (0, 0, 0), "base_grey"),  # mounting plate
            _visual(_cyl(0.09, h - 0.14), (0, 0, (h - 0.14) / 2), (0, 0, 0), "puma_cream"),  # trunk
        ],
        "link1": [
            _visual(_cyl(0.095, 0.14), (0, 0, -0.07), (0, 0, 0), "puma_cream"),  # turret
            _bar((0, 0.0, 0), (0, 0.16, 0), 0.085, "puma_cream"),  # shoulder housing toward joint 2
        ],
        "link2": [
            _visual(_cyl(0.10, 0.10), (0, 0, 0), (0, 0, 0), "puma_grey"),  # shoulder motor end
            _visual(_box((0.50, 0.11, 0.09)), (0.20, 0, 0.0), (0, 0, 0), "puma_cream"),  # upper arm
            _visual(_cyl(0.06, 0.09), (0.4318, 0, 0), (0, 0, 0), "puma_cream"),  # elbow boss
        ],
        "link3": [
            _visual(_cyl(0.06, 0.09), (0, 0, 0), (0, 0, 0), "puma_grey"),  # elbow
            _bar(
                (FOREARM_AXIS_X, 0.06, 0.0),
                (FOREARM_AXIS_X, -0.39, 0.0),
                FOREARM_RADIUS,
                "puma_cream",
            ),
        ],
        "link4": [
            _bar((0, 0, -0.05), (0, 0, -0.01), 0.04, "puma_grey"),  # wrist roll housing
        ],
        "link5": [
            _visual(_sphere(0.035), (0, 0, 0), (0, 0, 0), "puma_grey"),  # wrist
        ],
        "link6": [
            _bar((0, 0, 0.0), (0, 0, FLANGE_OFFSET), 0.025, "puma_grey"),  # flange
        ],
        "tool_flange": [
            _bar(
                (0, 0, 0.0), TABLE_TIP_CENTER, BAR_RADIUS, "tool_steel"
            ),  # down bar (to the table)
            _bar(
                BOARD_BAR_ROOT, BOARD_TIP_CENTER, BAR_RADIUS, "tool_steel"
            ),  # side bar (to the board)
            _visual(_cyl(0.03, 0.02), (0, 0, 0.01), (0, 0, 0), "tool_steel"),  # mounting disc
        ],
        "table_tip": [_visual(_sphere(TIP_RADIUS), (0, 0, 0), (0, 0, 0), "tip_red")],
        "board_tip": [_visual(_sphere(TIP_RADIUS), (0, 0, 0), (0, 0, 0), "tip_blue")],
        # a flush contact pad: inside the forearm surface (frame x = outward normal)
        "link3_contact": [_visual(_box((0.004, 0.03, 0.03)), (-0.002, 0, 0), (0, 0, 0), "tip_red")],
    }
    return g


_MATERIALS = {
    "base_grey": (0.35, 0.35, 0.38, 1.0),
    "puma_cream": (0.86, 0.83, 0.74, 1.0),
    "puma_grey": (0.45, 0.45, 0.48, 1.0),
    "tool_steel": (0.7, 0.72, 0.75, 1.0),
    "tip_red": (0.8, 0.15, 0.1, 1.0),
    "tip_blue": (0.1, 0.3, 0.85, 1.0),
}


def urdf_text() -> str:
    """Write the URDF of the PUMA560 from the same table as :func:`build_model`.

    Revolute joints about z with the modified-DH placements, link-side effort limits [N·m],
    position limits [rad], AKB inertials; simple visuals; fixed frames (wrist centre, tool flange,
    ``table_tip`` and ``board_tip`` sphere centres, ``link3_contact``). Armature is not
    representable in URDF and lives in ``robot.yaml``.
    """
    vis = _visuals()
    out = [
        '<?xml version="1.0"?>',
        "<!-- Generated by robots/puma560/build.py from its parameter table; do not edit by hand.",
        "     Sources and choices: robots/puma560/README.md. Armature (reflected rotor inertia) is",
        "     not representable in URDF: it is in robot.yaml and applied by wbc.robots.load. -->",
        f'<robot name="{ROBOT_NAME}">',
    ]
    for name, rgba in _MATERIALS.items():
        out.append(f'  <material name="{name}"><color rgba="{_v(rgba)}"/></material>')

    def link(name: str, inertial: str | None) -> None:
        out.append(f'  <link name="{name}">')
        if inertial is not None:
            out.append(inertial)
        out.extend(vis.get(name, []))
        out.append("  </link>")

    link(BASE_LINK, None)
    parent = BASE_LINK
    for i, p in enumerate(LINKS):
        M = joint_placement(i)
        rpy = pin.rpy.matrixToRpy(M.rotation)
        out.append(f'  <joint name="{p.joint}" type="revolute">')
        out.append(f'    <parent link="{parent}"/>\n    <child link="{p.link}"/>')
        out.append(f"    {_origin(tuple(M.translation.tolist()), tuple(rpy.tolist()))}")
        out.append('    <axis xyz="0 0 1"/>')
        out.append(
            f'    <limit lower="{_f(p.lower)}" upper="{_f(p.upper)}" effort="{_f(p.torque_limit)}" '
            f'velocity="{_f(VELOCITY_LIMIT_PLACEHOLDER)}"/>'
        )
        out.append("  </joint>")
        ixx, iyy, izz = p.inertia
        inertial = (
            f'    <inertial>\n      {_origin(p.com)}\n      <mass value="{_f(p.mass)}"/>\n'
            f'      <inertia ixx="{_f(ixx)}" ixy="0" ixz="0" iyy="{_f(iyy)}" iyz="0"'
            f' izz="{_f(izz)}"/>\n'
            "    </inertial>"
        )
        link(p.link, inertial)
        parent = p.link
    for f in FIXED_FRAMES:
        out.append(f'  <joint name="{f.joint}" type="fixed">')
        out.append(f'    <parent link="{f.parent}"/>\n    <child link="{f.name}"/>')
        out.append(f"    {_origin(f.xyz, f.rpy)}")
        out.append("  </joint>")
        link(f.name, None)
    out.append("</robot>")
    return "\n".join(out) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Write ``puma560.urdf`` next to this file (or to the path given as the only argument)."""
    args = sys.argv[1:] if argv is None else argv
    path = Path(args[0]) if args else URDF_PATH
    path.write_text(urdf_text())
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
