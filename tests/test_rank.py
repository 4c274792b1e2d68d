"""Rank-deficient contact and motion spaces (paper §2.4, docs/design.md §6), each policy."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from wbc.contacts import Contact
from wbc.controllers import AnalyticController
from wbc.errors import ConfigError
from wbc.problem import build_problem, stack_contacts, stack_tasks
from wbc.rank import RankPolicy, RankSettings
from wbc.tasks import FramePosition, JointTask

POLICIES = [RankPolicy.DAMPED, RankPolicy.DROP, RankPolicy.REMOVE_SINGULAR]
Q = np.array([0.3, -0.7, 1.1, 0.4, 0.8, -0.2])
V = np.array([0.2, -0.1, 0.3, 0.5, -0.4, 0.1])
P6 = [0.05, 0.0, 0.12]


def _solve(robot, contacts, tasks, f_star, f_hat, policy):
    settings = RankSettings(policy=policy)
    ctrl = AnalyticController(robot, contact_rank=settings, motion_rank=settings)
    kin = robot.kinematics(Q, V)
    for task in tasks:
        task.reset(kin)
    problem = build_problem(
        kin, stack_contacts(contacts, kin), stack_tasks(tasks, kin, 0.0), f_star, f_hat
    )
    out = ctrl.solve(problem)
    assert np.all(np.isfinite(out.tau))
    data = robot.model.createData()
    qdd = pin.aba(robot.model, data, Q, V, out.tau - problem.J_c.T @ problem.f_hat)
    acc = problem.J_c @ qdd + problem.contact.drift
    return out, acc, problem, qdd


@pytest.mark.parametrize("policy", POLICIES)
def test_two_parallel_rows_on_one_link(arm6, policy):
    contacts = [
        Contact("high", arm6, "link6", P6, [0, 0, 1], 6000.0, priority=0),
        Contact("low", arm6, "link6", P6, [0, 0, 1], 6000.0, priority=1),
    ]
    tasks = [JointTask("j1", arm6, "joint1")]
    f_star = np.array([0.4, -0.6])
    out, acc, _, _ = _solve(arm6, contacts, tasks, f_star, [-5.0, -5.0], policy)
    report = out.ranks[0]
    assert report.n_rows == 2
    assert report.rank == 1
    assert report.sigma_min < 1e-6
    if policy is RankPolicy.DROP:
        assert report.rows_dropped == ("low",)
        assert out.rows_controlled == ("high",)
        assert acc[0] == pytest.approx(f_star[0], abs=1e-9)  # the high-priority row is decoupled
    elif policy is RankPolicy.REMOVE_SINGULAR:
        assert report.directions_removed == 1
        # both rows are the same coordinate: the pseudo-inverse gives the least-squares compromise
        np.testing.assert_allclose(acc, [f_star.mean()] * 2, atol=1e-9)
    else:
        assert report.damping > 0
        assert set(report.rows_damped) == {"high", "low"}
        np.testing.assert_allclose(acc, [f_star.mean()] * 2, atol=1e-3)


@pytest.mark.parametrize("policy", POLICIES)
def test_row_the_joints_before_its_link_cannot_move(arm6, policy):
    """A vertical normal on link 1: joint 1 (about z) cannot move the point along z."""
    contacts = [
        Contact("table", arm6, "link6", P6, [0, 0, 1], 6000.0, priority=0),
        Contact("link1_z", arm6, "link1", [0.1, 0.0, 0.0], [0, 0, 1], 6000.0, priority=1),
    ]
    tasks = [JointTask("j4", arm6, "joint4")]
    f_star = np.array([0.3, 0.5])
    out, acc, problem, _ = _solve(arm6, contacts, tasks, f_star, [-5.0, -3.0], policy)
    assert np.allclose(problem.J_c[1], 0.0)
    report = out.ranks[0]
    assert (report.n_rows, report.rank) == (2, 1)
    if policy is RankPolicy.DROP:
        assert report.rows_dropped == ("link1_z",)
    # the table contact stays decoupled (damping only perturbs it by λ²/σ² ≪ 1)
    tol = 1e-9 if policy is not RankPolicy.DAMPED else 1e-3 * abs(f_star[0])
    assert acc[0] == pytest.approx(f_star[0], abs=tol)


@pytest.mark.parametrize("policy", POLICIES)
def test_motion_that_conflicts_with_the_contact(arm6, policy):
    """A motion row equal to the contact row: force wins, the motion level reports rank 0."""
    contacts = [Contact("table", arm6, "link6", P6, [0, 0, 1], 6000.0)]
    push = FramePosition("into_table", arm6, "link6", point=P6, axes="z", target=[-1.0], kp=50.0)
    tasks = [push, JointTask("j1", arm6, "joint1")]
    f_star = np.array([0.7])
    out, acc, problem, qdd = _solve(arm6, contacts, tasks, f_star, [-8.0], policy)
    assert acc[0] == pytest.approx(f_star[0], abs=1e-9 if policy is not RankPolicy.DAMPED else 1e-6)
    motion = out.ranks[1]
    assert (motion.n_rows, motion.rank) == (2, 1)
    assert motion.deficient
    if policy is RankPolicy.DROP:
        assert motion.rows_dropped == ("into_table/z",)
    # the independent joint-1 row is still tracked
    j1 = problem.motion.J[1] @ qdd + problem.motion.drift[1]
    tol = 1e-9 if policy is not RankPolicy.DAMPED else 1e-3 * max(1, abs(problem.motion.f_star[1]))
    assert j1 == pytest.approx(problem.motion.f_star[1], abs=tol)


def test_unknown_policy_lists_the_allowed_ones():
    with pytest.raises(ConfigError, match="allowed: damped, drop, remove_singular"):
        RankPolicy.parse("pinv")


@pytest.mark.parametrize("tilt", [1e-2, 3e-2, 1e-1])
def test_damped_weak_contact_asks_for_no_more_than_the_limits(arm6, tilt):
    """A nearly vertical normal on link 1 (weak: σ just above the tolerance), f_c* = 10³ m/s².

    The damping of a weak direction is raised until its own torque Γ − J_cᵀ f̂_c (what the level
    adds to the measured-force compensation) is within the torque limits; undamped it would be
    f*/σ² ≈ 10⁵–10⁸ N·m.
    """
    n = [tilt, 0.0, 1.0]
    contacts = [Contact("weak", arm6, "link1", [0.1, 0.0, 0.0], n, 6000.0)]
    out, _, problem, _ = _solve(arm6, contacts, [], np.array([1e3]), [-5.0], RankPolicy.DAMPED)
    report = out.ranks[0]
    assert report.rank == 1
    assert report.damping > 0
    own = out.tau - problem.J_c.T @ problem.f_hat
    assert np.all(np.abs(own) <= arm6.torque_limits * (1 + 1e-9))
    assert np.max(np.abs(own) / arm6.torque_limits) > 0.99  # the bound is what acts


@pytest.mark.parametrize("policy", POLICIES)
def test_weak_second_contact_both_controllers_agree(arm6, policy):
    """The issue's case: a strong table contact plus a weak contact on link 1, with motion.

    Both controllers apply the same rank policy and give the same torques (they differed by
    10³ before); the table row stays nearly decoupled.
    """
    from wbc.qp import HierarchicalQPController

    contacts = [
        Contact("table", arm6, "link6", P6, [0, 0, 1], 6000.0, priority=0),
        Contact("weak", arm6, "link1", [0.1, 0.0, 0.0], [2e-3, 0.0, 1.0], 6000.0, priority=1),
    ]
    tasks = [JointTask("j4", arm6, "joint4"), FramePosition("wrist", arm6, "link6", axes="x")]
    f_star = np.array([0.3, 50.0])
    out, acc, problem, _ = _solve(arm6, contacts, tasks, f_star, [-5.0, -3.0], policy)
    settings = RankSettings(policy=policy)
    for closed_form in (True, False):
        hqp = HierarchicalQPController(
            arm6,
            contact_rank=settings,
            motion_rank=settings,
            torque_limits=False,
            closed_form=closed_form,
        ).solve(problem)
        rel = np.linalg.norm(hqp.tau - out.tau) / max(1.0, np.linalg.norm(out.tau))
        assert rel <= 1e-6, (closed_form, hqp.tau, out.tau)
    assert acc[0] == pytest.approx(f_star[0], abs=1e-3)  # the weak direction mixes both rows
    assert np.all(np.abs(out.tau - problem.J_c.T @ problem.f_hat) <= 10 * arm6.torque_limits)
