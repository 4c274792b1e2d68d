"""The compiled hot path (wbc.kernels) against the plain-numpy reference path.

Every compiled stage — the snapshot copy, the contact and link-point rows, eqs. (6)–(25) with
the rank test — must give the numbers of the numpy path on random states, contact sets, commands
and rank policies; a snapshot kept for many ticks keeps its values.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from wbc import kernels
from wbc.contacts import Contact
from wbc.controllers import AnalyticController
from wbc.controllers.analytic import solve_compiled
from wbc.errors import InvalidState
from wbc.problem import build_problem, stack_contacts, stack_tasks
from wbc.rank import RankPolicy, RankSettings
from wbc.tasks import FrameOrientation, FramePosition, JointTask, LinkPointAxis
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
