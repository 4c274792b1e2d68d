"""Finite-difference checks of every row type's Jacobian and drift J̇q̇.

For a row with Jacobian J(q), the velocity J(q) v must equal the time derivative of the row's
coordinate along q(t) = integrate(q, v t), and the drift must equal d/dt [J(q(t)) v] at constant
v (q̈ = 0), both by central differences with ``pin.integrate``. Rows without a coordinate
(angular velocity) are checked through the rotation: log3(R(t+ε) R(t−ε)ᵀ) / 2ε.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from wbc.contacts import Contact, ContactType
from wbc.robots import load
from wbc.tasks import (
    CoMTask,
    FrameOrientation,
    FramePosition,
    JointTask,
    LinkPointAxis,
    PostureTask,
)
from wbc.testing import random_state, spatial_arm

EPS = 1e-6


def _along(robot, q, v, t):
    return pin.integrate(robot.model, q, v * t)


def _rows_fn(robot, make_rows):
    """(J, drift, vel) of a row builder at (q, v)."""

    def fn(q, v):
        return make_rows(robot.kinematics(q, v))

    return fn


def _check_rows(robot, fn, coord, q, v, *, tol_J=1e-6, tol_drift=2e-5):
    J, drift, vel = fn(q, v)
    # J v equals the reported velocity
    np.testing.assert_allclose(J @ v, vel, atol=1e-12, rtol=1e-12)
    # J v equals the derivative of the coordinate (or of the rotation for angular rows)
    if coord is not None:
        fd_vel = (coord(_along(robot, q, v, EPS)) - coord(_along(robot, q, v, -EPS))) / (2 * EPS)
        np.testing.assert_allclose(J @ v, fd_vel, atol=tol_J * max(1, np.abs(fd_vel).max()))
    # drift equals d/dt [J(q(t)) v]
    Jp, _, _ = fn(_along(robot, q, v, EPS), v)
    Jm, _, _ = fn(_along(robot, q, v, -EPS), v)
    fd_drift = (Jp @ v - Jm @ v) / (2 * EPS)
    np.testing.assert_allclose(drift, fd_drift, atol=tol_drift * max(1, np.abs(fd_drift).max()))


def _robots():
    return [
        ("arm6", spatial_arm(), "link3", "link6"),
        ("talos", load("talos", visuals=False), "arm_left_4_link", "gripper_left_base_link"),
    ]


@pytest.mark.parametrize(("name", "robot", "mid", "tip"), _robots(), ids=["arm6", "talos"])
def test_contact_and_task_rows_match_finite_differences(name, robot, mid, tip):
    rng = np.random.default_rng(7)
    point = np.array([0.03, -0.02, 0.05])
    n = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    fid_tip = robot.frame_id(tip)
    fid_mid = robot.frame_id(mid)
    joint = robot.actuated_joint_names[3]

    point_c = Contact("c", robot, tip, point, n, 1000.0)
    line_c = Contact(
        "l", robot, mid, point, n, 1000.0, type=ContactType.LINE, moment_axes=[[0.0, 1.0, 0.0]]
    )
    plane_c = Contact("p", robot, tip, point, n, 1000.0, type=ContactType.PLANE)

    def pos(fid, p):
        def f(q):
            kin = robot.kinematics(q, np.zeros(robot.nv))
            return kin.point_position(fid, p)

        return f

    def contact_fn(c):
        def f(kin):
            r = c.rows(kin)
            return r.J, r.drift, r.velocity

        return f

    def task_fn(task, q, v):
        task.reset(robot.kinematics(q, v))
        task.kp, task.kd = 0.0, 1.0  # f_m* = −ẋ: the velocity the task's own PD law uses

        def f(kin):
            terms = task.terms(kin, 0.0)
            return terms.J, terms.drift, -terms.f_star

        return f

    for _ in range(3):
        q, v = random_state(robot, rng)
        # point contact: coordinate nᵀ p
        _check_rows(
            robot,
            _rows_fn(robot, contact_fn(point_c)),
            lambda qq: np.array([n @ pos(fid_tip, point)(qq)]),
            q,
            v,
        )
        # line and plane contacts: force row + moment rows (angular: no coordinate)
        _check_rows(robot, _rows_fn(robot, contact_fn(line_c)), None, q, v)
        _check_rows(robot, _rows_fn(robot, contact_fn(plane_c)), None, q, v)
        # frame position along selected axes
        fp = FramePosition("fp", robot, tip, point=point, axes="xz")
        _check_rows(
            robot,
            _rows_fn(robot, task_fn(fp, q, v)),
            lambda qq: pos(fid_tip, point)(qq)[[0, 2]],
            q,
            v,
        )
        # orientation: J v must be the world angular velocity from the rotation's log
        fo = FrameOrientation("fo", robot, tip)
        fn_o = _rows_fn(robot, task_fn(fo, q, v))

        def rot(qq, fid=fid_tip):
            return robot.kinematics(qq, np.zeros(robot.nv)).placement(fid).rotation

        omega_fd = pin.log3(rot(_along(robot, q, v, EPS)) @ rot(_along(robot, q, v, -EPS)).T)
        np.testing.assert_allclose(fn_o(q, v)[0] @ v, omega_fd / (2 * EPS), atol=1e-6)
        _check_rows(robot, fn_o, None, q, v)
        # link point along a link-fixed axis: check the velocity row and the drift
        lp = LinkPointAxis("lp", robot, mid, point=point, axis=[0, 0, 1])
        fn_lp = _rows_fn(robot, task_fn(lp, q, v))
        _check_rows(robot, fn_lp, None, q, v)
        # its velocity is aᵀṗ, a the world link axis (not d/dt aᵀp: the axis turns with the link)
        p_mid = pos(fid_mid, point)
        p_dot = (p_mid(_along(robot, q, v, EPS)) - p_mid(_along(robot, q, v, -EPS))) / (2 * EPS)
        a = robot.kinematics(q, v).placement(fid_mid).rotation[:, 2]
        np.testing.assert_allclose(fn_lp(q, v)[0] @ v, [a @ p_dot], atol=1e-6)
        # joint, posture and CoM
        jt = JointTask("j", robot, joint)
        iq = robot.joint_q_index(joint)
        _check_rows(robot, _rows_fn(robot, task_fn(jt, q, v)), lambda qq, iq=iq: qq[[iq]], q, v)
        pt = PostureTask("p", robot)
        _check_rows(robot, _rows_fn(robot, task_fn(pt, q, v)), None, q, v)
        ct = CoMTask("com", robot)

        def com(qq):
            return robot.kinematics(qq, np.zeros(robot.nv)).com

        _check_rows(robot, _rows_fn(robot, task_fn(ct, q, v)), com, q, v)


def test_link_point_axis_velocity_is_axis_projection_of_point_velocity(arm6):
    """ϑ = aᵀ ṗ with a the world link axis: checked against finite differences of p."""
    rng = np.random.default_rng(3)
    q, v = random_state(arm6, rng)
    fid = arm6.frame_id("link3")
    p = np.array([0.2, 0.05, 0.0])
    task = LinkPointAxis("lp", arm6, "link3", point=p, axis=[0, 0, 1])
    kin = arm6.kinematics(q, v)
    task.reset(kin)
    J = task.terms(kin, 0.0).J

    def pw(qq):
        return arm6.kinematics(qq, np.zeros(6)).point_position(fid, p)

    pdot = (pw(_along(arm6, q, v, EPS)) - pw(_along(arm6, q, v, -EPS))) / (2 * EPS)
    a = kin.placement(fid).rotation[:, 2]
    np.testing.assert_allclose(J @ v, [a @ pdot], atol=1e-7)


def test_snapshot_is_read_only_and_dynamics_match_rnea(arm6):
    rng = np.random.default_rng(0)
    q, v = random_state(arm6, rng)
    kin = arm6.kinematics(q, v)
    with pytest.raises(ValueError, match="read-only"):
        kin.A[0, 0] = 1.0
    qdd = rng.normal(size=6)
    data = arm6.model.createData()
    tau = pin.rnea(arm6.model, data, q, v, qdd)
    np.testing.assert_allclose(kin.A @ qdd + kin.b + kin.g, tau, rtol=1e-12, atol=1e-10)
    np.testing.assert_allclose(kin.A, kin.A.T, atol=0)


def test_frame_terms_point_helpers_match_the_array_api():
    """The float helpers of the hot path agree with the numpy/pinocchio point terms."""
    robot = spatial_arm()
    rng = np.random.default_rng(7)
    for _ in range(20):
        q, v = random_state(robot, rng)
        kin = robot.kinematics(q, v)
        fid = robot.frame_id("link4")
        ft = kin.frame_terms(fid)
        p = rng.normal(size=3) * 0.1
        x = ft.position(p.tolist())
        assert np.allclose(x, kin.point_position(fid, p), atol=1e-14)
        assert np.allclose(ft.to_frame(x), p, atol=1e-14)
        velocity = ft.point_velocity(ft.rotate(p.tolist()))
        assert np.allclose(velocity, kin.point_velocity(fid, p), atol=1e-12)
