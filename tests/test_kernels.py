"""The compiled hot path (wbc.kernels) against the plain-numpy reference path.

Every compiled stage — the snapshot copy, the contact and link-point rows, eqs. (6)–(25) with
the rank test — must give the numbers of the numpy path on random states, contact sets, commands
and rank policies; a snapshot kept for many ticks keeps its values.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pinocchio as pin
import pytest

from wbc import kernels
from wbc.contacts import Contact
from wbc.controllers import AnalyticController
from wbc.controllers.analytic import solve_compiled
from wbc.errors import InvalidState
from wbc.problem import _task_plan, build_problem, stack_contacts, stack_tasks
from wbc.rank import RankPolicy, RankSettings
from wbc.robots import load
from wbc.signals import Sine
from wbc.tasks import CoMTask, FrameOrientation, FramePosition, JointTask, LinkPointAxis
from wbc.testing import (
    line_and_plane_contacts,
    random_state,
    three_contacts_two_links,
    two_contacts_one_link,
)

CONTACT_SETS = (two_contacts_one_link, three_contacts_two_links, line_and_plane_contacts)


@pytest.fixture
def numpy_path() -> Iterator[None]:
    """Switch the compiled kernels off for the test body (and back on after)."""
    was = kernels.compiled()
    kernels.set_compiled(False)
    yield
    kernels.set_compiled(was)


def _tasks(robot):
    return [
        LinkPointAxis("along", robot, "link3", point=[0.2, 0.05, 0.0], axis=[0, -1, 0], kp=400.0),
        JointTask("joint4", robot, "joint4", kp=400.0),
        FramePosition("wrist_x", robot, "link5", axes="x", kp=100.0),
        FrameOrientation("orientation", robot, "link6", kp=100.0),
    ]


def _problems(robot, seed: int, n: int):
    """(contacts, tasks, q, v, t, f*, f̂) of random ticks over every contact set."""
    rng = np.random.default_rng(seed)
    for i in range(n):
        contacts = CONTACT_SETS[i % len(CONTACT_SETS)](robot)
        tasks = _tasks(robot)[: 1 + i % 4]
        q, v = random_state(robot, rng)
        m = sum(c.n_rows for c in contacts)
        yield contacts, tasks, q, v, 0.01 * i, rng.normal(size=m), rng.normal(scale=10, size=m)


def _build(robot, contacts, tasks, q, v, t, f_star, f_hat):
    kin = robot.kinematics(q, v)
    return build_problem(
        kin, stack_contacts(contacts, kin), stack_tasks(tasks, kin, t), f_star, f_hat
    )


def test_compiled_and_numpy_paths_build_the_same_problem(arm6):
    assert kernels.compiled()
    for contacts, tasks, q, v, t, f_star, f_hat in _problems(arm6, 1, 60):
        for task in tasks:
            task.reset(arm6.kinematics(q, v))
        a = _build(arm6, contacts, tasks, q, v, t, f_star, f_hat)
        kernels.set_compiled(False)
        try:
            b = _build(arm6, contacts, tasks, q, v, t, f_star, f_hat)
        finally:
            kernels.set_compiled(True)
        for x, y in (
            (a.kin.A, b.kin.A),
            (a.kin.b, b.kin.b),
            (a.kin.g, b.kin.g),
            (a.bias, b.bias),
            (a.contact.J, b.contact.J),
            (a.contact.drift, b.contact.drift),
            (a.contact.velocity, b.contact.velocity),
            (a.motion.J, b.motion.J),
            (a.motion.drift, b.motion.drift),
            (a.motion.f_star, b.motion.f_star),
            (a.motion.error, b.motion.error),
        ):
            np.testing.assert_allclose(x, y, rtol=0, atol=1e-12)


@pytest.mark.parametrize("policy", list(RankPolicy))
def test_compiled_and_numpy_torques_agree(arm6, policy):
    settings = RankSettings(policy=policy)
    fast = AnalyticController(arm6, contact_rank=settings, motion_rank=settings, compiled=True)
    ref = AnalyticController(arm6, contact_rank=settings, motion_rank=settings, compiled=False)
    n_compiled = 0
    for contacts, tasks, q, v, t, f_star, f_hat in _problems(arm6, 2, 200):
        problem = _build(arm6, contacts, tasks, q, v, t, f_star, f_hat)
        n_compiled += solve_compiled(problem, settings, settings) is not None
        a, b = fast.solve(problem), ref.solve(problem)
        scale = max(1.0, float(np.abs(b.tau).max()))
        assert np.abs(a.tau - b.tau).max() <= 1e-10 * scale
        assert np.abs(a.qdd - b.qdd).max() <= 1e-10 * max(1.0, float(np.abs(b.qdd).max()))
        assert a.rows_controlled == b.rows_controlled
        for ra, rb in zip(a.ranks, b.ranks, strict=True):
            assert (ra.level, ra.n_rows, ra.rank, ra.deficient) == (
                rb.level,
                rb.n_rows,
                rb.rank,
                rb.deficient,
            )
            assert ra.sigma_min == pytest.approx(rb.sigma_min, rel=1e-9, abs=1e-12)
        for la, lb in zip(a.levels, b.levels, strict=True):
            assert la.name == lb.name
            assert la.unit == lb.unit
            assert la.residual == pytest.approx(lb.residual, rel=1e-8, abs=1e-7)  # rounding
    assert n_compiled > 50  # both paths ran: the kernel on the well-conditioned states


def test_rank_loss_takes_the_numpy_path(arm6):
    """Two identical contact rows: Λ_c⁻¹ is singular, the rank test fails, the policy acts."""
    c1 = Contact("table", arm6, "link6", [0.0, 0.0, 0.1], [0, 0, 1], 6000.0)
    c2 = Contact("table2", arm6, "link6", [0.0, 0.0, 0.1], [0, 0, 1], 6000.0, priority=1)
    rng = np.random.default_rng(3)
    q, v = random_state(arm6, rng)
    problem = _build(arm6, [c1, c2], [], q, v, 0.0, np.zeros(2), np.full(2, -5.0))
    settings = RankSettings(policy=RankPolicy.DROP)
    assert solve_compiled(problem, settings, settings) is None
    out = AnalyticController(arm6, contact_rank=settings, motion_rank=settings).solve(problem)
    assert out.ranks[0].rows_dropped == ("table2",)
    assert np.all(np.isfinite(out.tau))


def test_snapshot_kept_for_many_ticks_keeps_its_values(arm6):
    rng = np.random.default_rng(4)
    contacts = three_contacts_two_links(arm6)
    q, v = random_state(arm6, rng)
    kin = arm6.kinematics(q, v)
    fid = contacts[0].frame_id
    before = (kin.A.copy(), kin.b.copy(), stack_contacts(contacts, kin).J.copy())
    for _ in range(20):  # newer ticks reuse the robot's working pinocchio Data
        arm6.kinematics(*random_state(arm6, rng))
    assert not kin.current
    np.testing.assert_array_equal(kin.A, before[0])
    np.testing.assert_array_equal(kin.b, before[1])
    np.testing.assert_array_equal(stack_contacts(contacts, kin).J, before[2])
    fresh = arm6.kinematics(q, v)  # queries beyond the copy recompute at the snapshot's state
    np.testing.assert_allclose(kin.frame_jacobian(fid), fresh.frame_jacobian(fid), atol=1e-14)
    np.testing.assert_allclose(kin.com, fresh.com, atol=1e-14)
    with pytest.raises(ValueError, match="read-only"):
        kin.A[0, 0] = 1.0


@pytest.mark.parametrize("bad", [np.nan, np.inf, 2.0e6])
def test_compiled_snapshot_rejects_a_bad_state(arm6, bad):
    q, v = random_state(arm6, np.random.default_rng(5))
    q[2] = bad
    with pytest.raises(InvalidState, match="joint3"):
        arm6.kinematics(q, v)
    good = arm6.kinematics(*random_state(arm6, np.random.default_rng(6)))
    assert good.current
    assert np.all(np.isfinite(good.A))


def test_numpy_path_switch(arm6, numpy_path):
    assert not kernels.compiled()
    contacts = two_contacts_one_link(arm6)
    q, v = random_state(arm6, np.random.default_rng(7))
    problem = _build(arm6, contacts, [], q, v, 0.0, np.zeros(2), np.full(2, -5.0))
    assert solve_compiled(problem, RankSettings(), RankSettings()) is None
    assert np.all(np.isfinite(AnalyticController(arm6).solve(problem).tau))


def _pinocchio_dynamics(robot, q, v):
    data = robot.model.createData()
    M = pin.crba(robot.model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    nle = pin.nonLinearEffects(robot.model, data, q, v).copy()
    g = pin.computeGeneralizedGravity(robot.model, data, q).copy()
    return M, nle, g


@pytest.mark.parametrize("name", ["arm6", "puma560"])
def test_kernel_dynamics_match_pinocchio(arm6, name):
    """Small fixed-base models: A, b, g from the snapshot kernel equal CRBA / RNEA's."""
    robot = arm6 if name == "arm6" else load("puma560")
    assert robot._compiled_dynamics
    rng = np.random.default_rng(8)
    for _ in range(50):
        q, v = random_state(robot, rng)
        v = v * 3.0
        kin = robot.kinematics(q, v)
        M, nle, g = _pinocchio_dynamics(robot, q, v)
        for mine, ref in ((kin.A, M), (kin.nle, nle), (kin.g, g), (kin.b, nle - g)):
            np.testing.assert_allclose(mine, ref, rtol=0, atol=1e-12 * max(1.0, abs(ref).max()))
        # the working Data is filled in when it is read
        np.testing.assert_allclose(np.triu(kin.data.M), np.triu(M), rtol=0, atol=1e-12)
        np.testing.assert_allclose(kin.data.g, g, rtol=0, atol=1e-12)


def _log3_rotation(rng, angle):
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    return pin.exp3(angle * axis)


def test_orientation_rows_match_log3_and_fall_back_beyond_log3_max(arm6):
    """The kernel's log3 equals pinocchio's; beyond LOG3_MAX the tick takes the numpy path."""
    rng = np.random.default_rng(9)
    task = FrameOrientation("orientation", arm6, "link6", kp=100.0)
    q, v = random_state(arm6, rng)
    kin = arm6.kinematics(q, v)
    task.reset(kin)
    R = kin.frame_pose(task.frame_id)[0]
    for angle in [0.0, 1e-9, 1e-5, 0.3, 1.5, 2.9, kernels.LOG3_MAX - 1e-3, 3.14, np.pi]:
        task.R_ref = _log3_rotation(rng, angle) @ R
        compiled = stack_tasks([task], kin, 0.0)
        kernels.set_compiled(False)
        try:
            ref = stack_tasks([task], kin, 0.0)
        finally:
            kernels.set_compiled(True)
        np.testing.assert_allclose(ref.error, pin.log3(task.R_ref @ R.T), atol=1e-12)
        nv = arm6.nv
        out = np.empty(3 * (nv + 4))
        params = _task_plan([task], kin).params
        status = kernels.rows(kin._buf, arm6.nq, nv, kin._ng, kin._nt, params, True, out)
        assert status == (angle > kernels.LOG3_MAX)
        if not status:  # the kernel's own error (e is the last block)
            np.testing.assert_allclose(out[-3:], ref.error, rtol=0, atol=1e-10)
        np.testing.assert_allclose(compiled.error, ref.error, rtol=0, atol=1e-10)
        np.testing.assert_allclose(compiled.f_star, ref.f_star, rtol=0, atol=1e-8)
        np.testing.assert_allclose(compiled.J, ref.J, rtol=0, atol=1e-12)


def test_task_settings_changed_between_ticks_are_re_planned(arm6):
    """Gains, targets, points and followed contacts changed after a tick reach the next one."""
    rng = np.random.default_rng(10)
    contact = Contact("tip", arm6, "link5", [0.0, 0.0, 0.1], [0, 0, 1], 6000.0)
    tasks = [
        LinkPointAxis("along", arm6, "link5", axis=[0, -1, 0], kp=400.0, follow=contact),
        JointTask("joint4", arm6, "joint4", kp=400.0, target=Sine(0.1, 0.5)),
        FramePosition("wrist", arm6, "link6", axes="xz", kp=100.0),
        CoMTask("com", arm6, axes="z", kp=10.0),  # not compiled: filled by its own rows
    ]
    q, v = random_state(arm6, rng)
    for task in tasks:
        task.reset(arm6.kinematics(q, v))

    def both(t):
        kin = arm6.kinematics(*random_state(arm6, rng))
        a = stack_tasks(tasks, kin, t)
        kernels.set_compiled(False)
        try:
            b = stack_tasks(tasks, kin, t)
        finally:
            kernels.set_compiled(True)
        for x, y in ((a.J, b.J), (a.drift, b.drift), (a.f_star, b.f_star), (a.error, b.error)):
            np.testing.assert_allclose(x, y, rtol=0, atol=1e-10)
        return a

    first = both(0.1)
    tasks[1].kp = 50.0
    tasks[2].point = np.array([0.0, 0.05, 0.02])
    contact.update(point=[0.01, 0.0, 0.12])
    tasks[0].prioritise(1, 2.0)
    second = both(0.7)
    assert tasks[0].point is contact.point  # the followed point reached the task
    assert second.levels.tolist() == [1, 0, 0, 0, 0]
    assert not np.allclose(first.f_star, second.f_star)
