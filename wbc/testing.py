"""Small robots built in code, for tests, examples and quick experiments.

``planar_arm`` is simple enough that Λ_c and the torque can be written by hand; ``spatial_arm``
is a 6-DOF arm (PUMA-like kinematics, asymmetric inertias) whose links can hold several contacts.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from wbc.contacts import Contact, ContactType
from wbc.model import RobotModel


def _frame(
    model: pin.Model,
    name: str,
    joint: int,
    placement: pin.SE3,
    kind: pin.FrameType = pin.FrameType.OP_FRAME,
) -> int:
    parent_frame = model.getFrameId(model.names[joint]) if joint else 0
    return model.addFrame(pin.Frame(name, joint, parent_frame, placement, kind))


def planar_arm(
    n: int = 3,
    *,
    lengths: tuple[float, ...] = (0.5, 0.4, 0.3),
    masses: tuple[float, ...] = (2.0, 1.5, 1.0),
    gravity: bool = True,
) -> RobotModel:
    """A planar n-link arm (n ≤ 3) in the x–y plane, revolute about z, point masses at link tips.

    Each link i has a point mass ``masses[i]`` [kg] at its tip, at distance ``lengths[i]`` [m]
    from its joint; frames ``tip1 … tipn`` sit at the tips. Gravity acts along −y when enabled,
    so g(q) is non-trivial in the plane.
    """
    if not 1 <= n <= len(lengths):
        raise ValueError(f"planar_arm supports 1…{len(lengths)} links, got {n}")
    model = pin.Model()
    model.name = f"planar{n}"
    parent = 0
    placement = pin.SE3.Identity()
    for i in range(n):
        jid = model.addJoint(parent, pin.JointModelRZ(), placement, f"joint{i + 1}")
        tip = np.array([lengths[i], 0.0, 0.0])
        inertia = pin.Inertia(masses[i], tip, np.zeros((3, 3)))
        model.appendBodyToJoint(jid, inertia, pin.SE3.Identity())
        _frame(model, f"link{i + 1}", jid, pin.SE3.Identity(), pin.FrameType.BODY)
        _frame(model, f"tip{i + 1}", jid, pin.SE3(np.eye(3), tip))
        model.effortLimit[i] = 200.0
        parent = jid
        placement = pin.SE3(np.eye(3), tip)
    model.gravity = pin.Motion(np.array([0.0, -9.81 if gravity else 0.0, 0, 0, 0, 0]))
    model.lowerPositionLimit[:] = -np.pi
    model.upperPositionLimit[:] = np.pi
    return RobotModel(model, name=model.name)


def spatial_arm() -> RobotModel:
    """A 6-DOF anthropomorphic arm (PUMA-like modified-DH chain) with generic full inertias.

    Frames: ``link1 … link6`` (body frames) and ``tool`` 0.1 m beyond the wrist. Inertias are
    deliberately asymmetric (non-zero products, off-axis COMs) so no identity holds by accident.
    """
    rng = np.random.default_rng(1234)
    dh = [  # (alpha_{i-1}, a_{i-1}, d_i)
        (0.0, 0.0, 0.0),
        (-np.pi / 2, 0.0, 0.24),
        (0.0, 0.43, -0.09),
        (np.pi / 2, -0.02, 0.43),
        (-np.pi / 2, 0.0, 0.0),
        (np.pi / 2, 0.0, 0.0),
    ]
    masses = [3.0, 17.0, 5.0, 1.0, 0.5, 0.3]
    model = pin.Model()
    model.name = "arm6"
    parent = 0
    for i, (alpha, a, d) in enumerate(dh):
        R = pin.utils.rotate("x", alpha)
        placement = pin.SE3(R, R @ np.array([0.0, 0.0, d]) + np.array([a, 0.0, 0.0]))
        jid = model.addJoint(parent, pin.JointModelRZ(), placement, f"joint{i + 1}")
        com = rng.uniform(-0.08, 0.08, 3)
        B = rng.normal(size=(3, 3))
        I_c = 0.02 * masses[i] * (B @ B.T + np.eye(3))
        model.appendBodyToJoint(jid, pin.Inertia(masses[i], com, I_c), pin.SE3.Identity())
        _frame(model, f"link{i + 1}", jid, pin.SE3.Identity(), pin.FrameType.BODY)
        model.armature[i] = 0.1 + 0.05 * i
        model.effortLimit[i] = [100.0, 200.0, 90.0, 25.0, 20.0, 20.0][i]
        parent = jid
    _frame(model, "tool", parent, pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.1])))
    model.lowerPositionLimit[:] = -np.pi
    model.upperPositionLimit[:] = np.pi
    return RobotModel(model, name=model.name)


def random_state(robot: RobotModel, rng: np.random.Generator, v_scale: float = 1.0):
    """A random configuration within ±2.5 rad per joint (random base pose if floating) and v."""
    if robot.floating_base:
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        lo = np.maximum(robot.q_lower[7:], -2.5)
        hi = np.minimum(robot.q_upper[7:], 2.5)
        q = np.concatenate([rng.uniform(-1.0, 1.0, 3), quat, rng.uniform(lo, hi)])
    else:
        q = rng.uniform(np.maximum(robot.q_lower, -2.5), np.minimum(robot.q_upper, 2.5))
    v = rng.normal(scale=v_scale, size=robot.nv)
    return q, v


def two_contacts_one_link(robot: RobotModel) -> list[Contact]:
    """Two point contacts on ``link6`` of :func:`spatial_arm`: a table (z) and a board (y)."""
    return [
        Contact("table", robot, "link6", [0.05, 0.0, 0.12], [0, 0, 1], 6000.0, priority=0),
        Contact("board", robot, "link6", [-0.04, 0.06, 0.1], [0, -1, 0], 6000.0, priority=1),
    ]


def three_contacts_two_links(robot: RobotModel) -> list[Contact]:
    """A link-3 contact plus the two ``link6`` contacts (the paper's §4.2 shape)."""
    return [
        Contact("link3", robot, "link3", [0.2, 0.05, 0.0], [1, 0.2, 0], 6000.0, priority=0),
        Contact("table", robot, "link6", [0.05, 0.0, 0.12], [0, 0, 1], 6000.0, priority=1),
        Contact("board", robot, "link6", [-0.04, 0.06, 0.1], [0, -1, 0], 3000.0, priority=2),
    ]


def line_and_plane_contacts(robot: RobotModel) -> list[Contact]:
    """A line contact on ``link6`` (1 moment row) and a plane contact on ``link5`` (2 rows)."""
    return [
        Contact(
            "edge",
            robot,
            "link6",
            [0.0, 0.03, 0.1],
            [0, 0, 1],
            5000.0,
            type=ContactType.LINE,
            moment_axes=[[1.0, 0.0, 0.0]],
            priority=0,
        ),
        Contact(
            "pad",
            robot,
            "link5",
            [0.0, 0.0, 0.05],
            [0, 1, 0],
            4000.0,
            type=ContactType.PLANE,
            priority=1,
        ),
    ]
