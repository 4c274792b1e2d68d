"""The stacked problem against a straightforward per-frame pinocchio reference.

The reference builds every row the textbook way: a fresh Data, ``forwardKinematics`` with q̈ = 0,
``getFrameJacobian`` / ``getFrameVelocity`` / ``getFrameClassicalAcceleration`` per frame
(LOCAL_WORLD_ALIGNED), the point Jacobian ``J_lin − [r]× J_ang`` and the point acceleration
``a_o + α × r + ω × (ω × r)``, one numpy row at a time. The library's batch (world Jacobians and
their time variation, weights on them, support masks) must give the same numbers to 1e-12.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from wbc.contacts import Contact, ContactType
from wbc.errors import InvalidState
from wbc.problem import build_problem, stack_contacts, stack_tasks
from wbc.robots import load
from wbc.tasks import (
    CoMTask,
    FrameOrientation,
    FramePosition,
    JointTask,
    LinkPointAxis,
    MotionTask,
    PostureTask,
)
from wbc.testing import random_state

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
TOL = 1e-12


def _skew(r):
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


class Reference:
    """Per-frame pinocchio getters on a fresh Data, as the rows were once computed."""

    def __init__(self, robot, q, v):
        self.model = robot.model
        self.data = robot.model.createData()
        self.q, self.v = q, v
        pin.forwardKinematics(self.model, self.data, q, v, np.zeros(robot.nv))
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)

    def frame(self, fid):
        J = pin.getFrameJacobian(self.model, self.data, fid, LWA)
        vel = pin.getFrameVelocity(self.model, self.data, fid, LWA).vector
        acc = pin.getFrameClassicalAcceleration(self.model, self.data, fid, LWA).vector
        M = self.data.oMf[fid]
        return M.rotation.copy(), M.translation.copy(), J, vel, acc

    def point(self, fid, p_frame):
        R, o, J, vel, acc = self.frame(fid)
        r = R @ p_frame
        w, alpha = vel[3:], acc[3:]
        Jp = J[:3] - _skew(r) @ J[3:]
        vp = vel[:3] + np.cross(w, r)
        ap = acc[:3] + np.cross(alpha, r) + np.cross(w, np.cross(w, r))
        return o + r, Jp, vp, ap, R, J, vel, acc

    def contact(self, c):
        _, Jp, vp, ap, _, J, vel, acc = self.point(c.frame_id, c.point)
        rows = [c.normal @ Jp]
        velocity = [c.normal @ vp]
        drift = [c.normal @ ap]
        for d in c.moment_axes:
            rows.append(d @ J[3:])
            velocity.append(d @ vel[3:])
            drift.append(d @ acc[3:])
        return np.array(rows), np.array(drift), np.array(velocity)


def _contacts(robot, frames):
    a, b = frames
    n = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    return [
        Contact("pt", robot, a, [0.03, -0.02, 0.05], n, 1000.0, priority=1),
        Contact(
            "line",
            robot,
            b,
            [0.01, 0.04, -0.02],
            [0, 0, 1],
            2000.0,
            type=ContactType.LINE,
            moment_axes=[[0.0, 1.0, 0.0]],
            moment_stiffness=30.0,
        ),
        Contact("plane", robot, a, [0.0, 0.0, 0.0], [0, 1, 0], 3000.0, type=ContactType.PLANE),
    ]


ROBOTS = {
    "puma560": ("table_tip", "link3"),
    "talos": ("left_sole_link", "arm_right_4_link"),
    "g1": ("left_ankle_roll_link", "right_wrist_pitch_link"),
}


@pytest.fixture(scope="module", params=list(ROBOTS))
def robot_frames(request):
    return load(request.param, visuals=False), ROBOTS[request.param]


def test_stacked_contacts_equal_per_frame_reference(robot_frames):
    robot, frames = robot_frames
    contacts = _contacts(robot, frames)
    rng = np.random.default_rng(11)
    for _ in range(5):
        q, v = random_state(robot, rng)
        kin = robot.kinematics(q, v)
        space = stack_contacts(contacts, kin)
        ref = Reference(robot, q, v)
        J, drift, vel = (
            np.concatenate(x) for x in zip(*(ref.contact(c) for c in contacts), strict=True)
        )
        np.testing.assert_allclose(space.J, J, rtol=0, atol=TOL)
        np.testing.assert_allclose(space.drift, drift, rtol=0, atol=TOL)
        np.testing.assert_allclose(space.velocity, vel, rtol=0, atol=TOL)
        np.testing.assert_allclose(space.J @ v, space.velocity, rtol=0, atol=TOL)
        assert space.channels == ("pt", "line", "line/m0", "plane", "plane/m0", "plane/m1")
        np.testing.assert_array_equal(space.priority, [1, 0, 0, 0, 0, 0])
        np.testing.assert_array_equal(space.stiffness, [1000, 2000, 30, 3000, 3000, 3000])
        # one contact at a time gives the same rows (Contact.rows)
        row = 0
        for c in contacts:
            r = c.rows(kin)
            np.testing.assert_allclose(r.J, space.J[row : row + c.n_rows], rtol=0, atol=TOL)
            row += c.n_rows


def test_frame_queries_equal_pinocchio_getters(robot_frames):
    robot, frames = robot_frames
    rng = np.random.default_rng(5)
    for _ in range(3):
        q, v = random_state(robot, rng)
        kin = robot.kinematics(q, v)
        ref = Reference(robot, q, v)
        for name in frames:
            fid = robot.frame_id(name)
            R, o, J, vel, acc = ref.frame(fid)
            np.testing.assert_allclose(kin.frame_jacobian(fid), J, rtol=0, atol=TOL)
            np.testing.assert_allclose(kin.frame_velocity(fid), vel, rtol=0, atol=TOL)
            np.testing.assert_allclose(kin.frame_drift(fid), acc, rtol=0, atol=TOL)
            Rk, ok = kin.frame_pose(fid)
            np.testing.assert_allclose(Rk, R, rtol=0, atol=TOL)
            np.testing.assert_allclose(ok, o, rtol=0, atol=TOL)
            ft = kin.frame_terms(fid)
            np.testing.assert_allclose(ft.J, J, rtol=0, atol=TOL)
            np.testing.assert_allclose(ft.velocity, vel, rtol=0, atol=TOL)
            np.testing.assert_allclose(ft.drift, acc, rtol=0, atol=TOL)
            p = np.array([0.02, -0.03, 0.04])
            pos, Jp, vp, ap, *_ = ref.point(fid, p)
            pt = kin.point(fid, p)
            np.testing.assert_allclose(pt.position, pos, rtol=0, atol=TOL)
            np.testing.assert_allclose(pt.J, Jp, rtol=0, atol=TOL)
            np.testing.assert_allclose(pt.velocity, vp, rtol=0, atol=TOL)
            np.testing.assert_allclose(pt.drift, ap, rtol=0, atol=TOL)


def test_stacked_tasks_equal_per_frame_reference(robot_frames):
    robot, (a, b) = robot_frames
    p = np.array([0.03, -0.02, 0.05])
    axis = np.array([0.0, 0.6, 0.8])
    joint = robot.actuated_joint_names[2]
    tasks = [
        FramePosition("fp", robot, a, point=p, axes="xz"),
        FrameOrientation("fo", robot, b),
        LinkPointAxis("lp", robot, b, point=p, axis=axis),
        JointTask("j", robot, joint, target=0.1),
        PostureTask("post", robot),
    ]
    rng = np.random.default_rng(3)
    q0, v0 = random_state(robot, rng)
    kin0 = robot.kinematics(q0, v0)
    for task in tasks:
        task.reset(kin0)
    fid_a, fid_b = robot.frame_id(a), robot.frame_id(b)
    for _ in range(5):
        q, v = random_state(robot, rng)
        kin = robot.kinematics(q, v)
        space = stack_tasks(tasks, kin, 0.0)
        ref = Reference(robot, q, v)
        rows, drift = [], []
        pos, Jp, vp, ap, *_ = ref.point(fid_a, p)
        rows += [Jp[0], Jp[2]]
        drift += [ap[0], ap[2]]
        R, _, J, vel, acc = ref.frame(fid_b)
        rows += list(J[3:])
        drift += list(acc[3:])
        pos, Jp, vp, ap, *_ = ref.point(fid_b, p)
        aw = R @ axis
        rows.append(aw @ Jp)
        drift.append(aw @ ap + np.cross(vel[3:], aw) @ vp)
        e_lp = aw @ (tasks[2].p_ref - pos)
        iv = robot.joint_v_index(joint)
        rows.append(np.eye(robot.nv)[iv])
        drift.append(0.0)
        for j in robot.actuated_joint_names:
            rows.append(np.eye(robot.nv)[robot.joint_v_index(j)])
            drift.append(0.0)
        np.testing.assert_allclose(space.J, np.array(rows), rtol=0, atol=TOL)
        np.testing.assert_allclose(space.drift, drift, rtol=0, atol=TOL)
        np.testing.assert_allclose(space.error[5], e_lp, rtol=0, atol=TOL)
        np.testing.assert_allclose(
            space.error[2:5], pin.log3(tasks[1].R_ref @ R.T), rtol=0, atol=TOL
        )
        # f* = K_p e − K_d ẋ for the held references
        xdot = space.J @ v
        kp = np.concatenate([t.kp for t in tasks])
        kd = np.concatenate([t.kd for t in tasks])
        np.testing.assert_allclose(space.f_star, kp * space.error - kd * xdot, rtol=0, atol=1e-9)


def test_old_snapshot_keeps_its_values_after_newer_ticks():
    robot = load("puma560")
    contacts = _contacts(robot, ROBOTS["puma560"])
    rng = np.random.default_rng(2)
    q, v = random_state(robot, rng)
    kin = robot.kinematics(q, v)
    fid = robot.frame_id("link3")
    J_then = kin.frame_jacobian(fid).copy()
    space_then = stack_contacts(contacts, kin)
    for _ in range(20):  # more ticks than any ring of Data would hold
        robot.kinematics(*random_state(robot, rng))
    assert not kin.current
    ref = Reference(robot, q, v)
    np.testing.assert_allclose(
        kin.frame_jacobian(robot.frame_id("table_tip")),
        ref.frame(robot.frame_id("table_tip"))[2],
        rtol=0,
        atol=TOL,
    )
    np.testing.assert_array_equal(kin.frame_jacobian(fid), J_then)
    again = stack_contacts(contacts, kin)
    np.testing.assert_allclose(again.J, space_then.J, rtol=0, atol=TOL)
    np.testing.assert_allclose(again.drift, space_then.drift, rtol=0, atol=TOL)
    np.testing.assert_allclose(kin.com, pin.centerOfMass(robot.model, ref.data, q), atol=TOL)
    np.testing.assert_allclose(kin.placement(fid).rotation, ref.frame(fid)[0], atol=TOL)


def test_build_problem_rejects_huge_commands():
    robot = load("puma560")
    contacts = _contacts(robot, ROBOTS["puma560"])
    q, v = random_state(robot, np.random.default_rng(0))
    kin = robot.kinematics(q, v)
    space = stack_contacts(contacts, kin)
    motion = stack_tasks([], kin, 0.0)
    ok = np.zeros(space.m)
    build_problem(kin, space, motion, ok, ok)
    huge = ok.copy()
    huge[3] = 1e200
    with pytest.raises(InvalidState, match=r"f_star_c exceeds .* rows \['plane'\]"):
        build_problem(kin, space, motion, huge, ok)
    with pytest.raises(InvalidState, match=r"f_hat exceeds"):
        build_problem(kin, space, motion, ok, -huge)
    nan = ok.copy()
    nan[0] = np.nan
    with pytest.raises(InvalidState, match=r"f_hat contains NaN/inf for rows \['pt'\]"):
        build_problem(kin, space, motion, ok, nan)
    # entries just under the bound pass
    big = np.full(space.m, 0.9e12)
    build_problem(kin, space, motion, big, ok)


def test_com_terms_equal_pinocchio(robot_frames):
    robot, _ = robot_frames
    rng = np.random.default_rng(8)
    task = CoMTask("com", robot, axes="xz")
    for _ in range(3):
        q, v = random_state(robot, rng)
        kin = robot.kinematics(q, v)
        data = robot.model.createData()
        pin.centerOfMass(robot.model, data, q, v, np.zeros(robot.nv))
        J = pin.jacobianCenterOfMass(robot.model, data, q)
        np.testing.assert_allclose(kin.com, data.com[0], rtol=0, atol=TOL)
        np.testing.assert_allclose(kin.com_drift, data.acom[0], rtol=0, atol=TOL)
        np.testing.assert_allclose(kin.com_jacobian, J, rtol=0, atol=TOL)
        task.reset(kin)
        Jm, drift, _, _ = task.term_lists(kin, 0.0)
        np.testing.assert_allclose(Jm, J[[0, 2]], rtol=0, atol=TOL)
        np.testing.assert_allclose(drift, data.acom[0][[0, 2]], rtol=0, atol=TOL)


def test_posture_fast_path_equals_the_generic_law(robot_frames):
    robot, _ = robot_frames
    rng = np.random.default_rng(4)
    joints = list(robot.actuated_joint_names)
    task = PostureTask(
        "p", robot, target={joints[0]: 0.2}, kp=[float(k) for k in range(1, 1 + len(joints))]
    )
    scattered = PostureTask("s", robot, joints=joints[::-2])  # a gather, not a slice
    q, v = random_state(robot, rng)
    for t in (task, scattered):
        t.reset(robot.kinematics(q, v))
    for _ in range(3):
        kin = robot.kinematics(*random_state(robot, rng))
        for t in (task, scattered):
            fast = t.term_lists(kin, 0.0)
            generic = MotionTask.row_lists(t, kin, 0.0)
            assert fast[1:] == generic[1:]
            np.testing.assert_array_equal(fast[0], generic[0])
            iq = [robot.joint_q_index(j) for j in joints] if t is task else t.iq
            np.testing.assert_array_equal(fast[3], t._x_ref - kin.q[iq])


def test_a_deep_copied_robot_computes_with_its_own_data():
    import copy

    robot = load("puma560")
    twin = copy.deepcopy(robot)
    q, v = random_state(robot, np.random.default_rng(1))
    a = robot.kinematics(q, v)
    b = twin.kinematics(q, v)
    robot.kinematics(*random_state(robot, np.random.default_rng(2)))
    fid = robot.frame_id("table_tip")
    np.testing.assert_array_equal(b.frame_jacobian(fid), a.frame_jacobian(fid))
    np.testing.assert_array_equal(b.A, a.A)
