"""The analytic controller, eqs. (4)–(25): identities, the closed loop through ABA, a hand case."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from wbc.contacts import Contact
from wbc.controllers import AnalyticController
from wbc.errors import InvalidState
from wbc.problem import build_problem, stack_contacts, stack_tasks
from wbc.tasks import FrameOrientation, FramePosition, JointTask, LinkPointAxis
from wbc.testing import (
    line_and_plane_contacts,
    random_state,
    three_contacts_two_links,
    two_contacts_one_link,
)

CONTACT_SETS = {
    "two_on_one_link": two_contacts_one_link,
    "three_on_two_links": three_contacts_two_links,
    "line_and_plane": line_and_plane_contacts,
}


def _motion_tasks(robot, which):
    if which == "two_on_one_link":  # the paper's §4.1: orientation (3) + wrist x (1)
        return [
            FrameOrientation("orientation", robot, "link6", kp=400.0),
            FramePosition("wrist_x", robot, "link5", axes="x", kp=400.0),
        ]
    if which == "three_on_two_links":  # §4.2: link-3 point along Z3 + joint 4
        return [
            LinkPointAxis("link3_along", robot, "link3", point=[0.2, 0.05, 0.0], kp=400.0),
            JointTask("joint4", robot, "joint4", kp=400.0),
        ]
    return [JointTask("joint1", robot, "joint1", kp=100.0)]


def _problem(robot, contacts, tasks, q, v, rng, t=0.0):
    kin = robot.kinematics(q, v)
    for task in tasks:
        task.reset(robot.kinematics(q + rng.normal(scale=0.05, size=robot.nq), v))
    cs = stack_contacts(contacts, kin)
    ms = stack_tasks(tasks, kin, t)
    return build_problem(kin, cs, ms, rng.normal(size=cs.m), rng.normal(scale=10.0, size=cs.m))


def _rel(a, b):
    return np.linalg.norm(a - b) / max(1.0, np.linalg.norm(b))


@pytest.mark.parametrize("which", list(CONTACT_SETS))
def test_projector_identities_on_random_states(arm6, which):
    rng = np.random.default_rng(11)
    contacts = CONTACT_SETS[which](arm6)
    tasks = _motion_tasks(arm6, which)
    ctrl = AnalyticController(arm6)
    checked = 0
    for _ in range(60):
        q, v = random_state(arm6, rng)
        problem = _problem(arm6, contacts, tasks, q, v, rng)
        terms = ctrl.terms(problem)
        if terms.ranks[0].deficient:  # near-singular states are damped: not a projector there
            continue
        checked += 1
        A = problem.kin.A
        J_c = problem.J_c
        N_c_T = terms.N_c_T
        scale = np.linalg.norm(J_c @ np.linalg.inv(A))
        assert np.linalg.norm(J_c @ np.linalg.solve(A, N_c_T)) <= 1e-10 * scale
        assert np.linalg.norm(N_c_T @ N_c_T - N_c_T) <= 1e-10 * np.linalg.norm(N_c_T)
        L = terms.Lambda_c
        assert np.linalg.norm(L - L.T) <= 1e-10 * np.linalg.norm(L)
        assert np.linalg.eigvalsh(L).min() > 0
        # Λ_c really is the inverse of J_c A⁻¹ J_cᵀ (eq. 6)
        Li = J_c @ np.linalg.solve(A, J_c.T)
        assert np.linalg.norm(L @ Li - np.eye(len(L))) <= 1e-10 * np.linalg.cond(Li)
    assert checked >= 50


@pytest.mark.parametrize("which", ["two_on_one_link", "three_on_two_links", "line_and_plane"])
def test_closed_loop_decoupling_through_aba(arm6, which):
    """Γ of eq. (25) with f̂_c = f_c gives ϑ̇_c = f_c* and ẍ_m = f_m* through pinocchio's ABA."""
    rng = np.random.default_rng(5)
    contacts = CONTACT_SETS[which](arm6)
    tasks = _motion_tasks(arm6, which)
    ctrl = AnalyticController(arm6)
    data = arm6.model.createData()
    checked = 0
    for _ in range(60):
        q, v = random_state(arm6, rng)
        problem = _problem(arm6, contacts, tasks, q, v, rng)
        out = ctrl.solve(problem)
        if out.rank_event:
            continue
        checked += 1
        assert out.ranks[0].rank == problem.contact.m
        # the environment pushes back with exactly the measured forces: A q̈ + b + g + J_cᵀ f = Γ
        qdd = pin.aba(arm6.model, data, q, v, out.tau - problem.J_c.T @ problem.f_hat)
        contact_acc = problem.J_c @ qdd + problem.contact.drift
        motion_acc = problem.J_m @ qdd + problem.motion.drift
        assert _rel(contact_acc, problem.f_star_c) <= 1e-9
        assert _rel(motion_acc, problem.motion.f_star) <= 1e-9
        np.testing.assert_allclose(out.qdd, qdd, atol=1e-8 * max(1, np.abs(qdd).max()))
    assert checked >= 30


def test_planar_two_link_matches_hand_computation(planar2):
    """Two-link planar arm with point masses: A, b, g, J, Λ_c and Γ written out by hand."""
    l1, l2 = 0.5, 0.4
    m1, m2 = 2.0, 1.5
    g0 = 9.81
    rng = np.random.default_rng(2)
    n = np.array([0.6, 0.8, 0.0])
    contact = Contact("tip", planar2, "tip2", [0, 0, 0], n, 1000.0)
    task = JointTask("joint1", planar2, "joint1", target=0.3, kp=25.0, kd=10.0)
    ctrl = AnalyticController(planar2)
    for _ in range(20):
        q = rng.uniform(-2, 2, 2)
        v = rng.normal(size=2)
        f_star = rng.normal()
        f_hat = rng.normal(scale=5)
        kin = planar2.kinematics(q, v)
        task.reset(kin)
        problem = build_problem(
            kin,
            stack_contacts([contact], kin),
            stack_tasks([task], kin, 0.0),
            [f_star],
            [f_hat],
        )
        Gamma = ctrl.solve(problem).tau

        q1, q2 = q
        c1, s1, c2, s2 = np.cos(q1), np.sin(q1), np.cos(q2), np.sin(q2)
        c12, s12 = np.cos(q1 + q2), np.sin(q1 + q2)
        qd1, qd2 = v
        A = np.array(
            [
                [
                    (m1 + m2) * l1**2 + m2 * l2**2 + 2 * m2 * l1 * l2 * c2,
                    m2 * l2**2 + m2 * l1 * l2 * c2,
                ],
                [m2 * l2**2 + m2 * l1 * l2 * c2, m2 * l2**2],
            ]
        )
        b = np.array([-m2 * l1 * l2 * s2 * (2 * qd1 * qd2 + qd2**2), m2 * l1 * l2 * s2 * qd1**2])
        g = np.array([(m1 + m2) * g0 * l1 * c1 + m2 * g0 * l2 * c12, m2 * g0 * l2 * c12])
        Jp = np.array([[-l1 * s1 - l2 * s12, -l2 * s12], [l1 * c1 + l2 * c12, l2 * c12]])
        Jp_dot_qd = np.array(
            [
                -l1 * c1 * qd1**2 - l2 * c12 * (qd1 + qd2) ** 2,
                -l1 * s1 * qd1**2 - l2 * s12 * (qd1 + qd2) ** 2,
            ]
        )
        Jc = n[:2] @ Jp
        det = A[0, 0] * A[1, 1] - A[0, 1] ** 2
        Ainv = np.array([[A[1, 1], -A[0, 1]], [-A[0, 1], A[0, 0]]]) / det
        Lc = 1.0 / (Jc @ Ainv @ Jc)
        Jbar_T = Lc * (Jc @ Ainv)
        NcT = np.eye(2) - np.outer(Jc, Jbar_T)
        mu = Jbar_T @ b - Lc * (n[:2] @ Jp_dot_qd)
        p = Jbar_T @ g
        Fc = Lc * f_star + mu + p + f_hat
        Jm = np.array([1.0, 0.0])
        Lm = 1.0 / (Jm @ Ainv @ NcT @ Jm)
        Jbar_m_T = Lm * (Jm @ Ainv)
        f_m = 25.0 * (0.3 - q1) + 10.0 * (0.0 - qd1)
        Fm = Lm * f_m + Jbar_m_T @ b + Jbar_m_T @ g + Jbar_m_T @ (Jc * (f_hat - Fc))
        Gamma_hand = Jc * Fc + NcT @ (Jm * Fm)
        np.testing.assert_allclose(Gamma, Gamma_hand, rtol=1e-12, atol=1e-12)


def test_nan_state_raises_clear_error(arm6):
    q = np.zeros(6)
    q[2] = np.nan
    with pytest.raises(InvalidState, match=r"NaN/inf at q indices \[2\]"):
        arm6.kinematics(q, np.zeros(6))
    with pytest.raises(InvalidState, match="shape"):
        arm6.kinematics(np.zeros(5), np.zeros(6))


def test_nan_measured_force_raises(arm6):
    kin = arm6.kinematics(np.full(6, 0.3), np.zeros(6))
    contacts = two_contacts_one_link(arm6)
    cs = stack_contacts(contacts, kin)
    with pytest.raises(InvalidState, match="f_hat"):
        build_problem(kin, cs, stack_tasks([], kin, 0.0), np.zeros(2), [np.nan, 0.0])
