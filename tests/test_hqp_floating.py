"""Floating-base hierarchical QP (docs/design.md §8) on Talos standing on two rigid feet.

Independent checks after every solve: the full equation of motion with pinocchio's RNEA
(A q̈ + b + g = Sᵀτ + Σ J_sᵀ f_s), zero sole accelerations, friction pyramid, unilaterality and CoP
bounds recomputed from the returned wrenches, torque limits, and Newton's law for the centre of
mass (Σ f_s = m (c̈ − g_vec)).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from wbc.problem import build_problem, stack_contacts, stack_tasks
from wbc.qp import HierarchicalQPController, Support
from wbc.robots import load
from wbc.tasks import CoMTask, PostureTask


@pytest.fixture(scope="module")
def talos():
    return load("talos", visuals=False)


@pytest.mark.parametrize("backend", ["proxqp", "daqp"])
def test_standing_on_two_feet(talos, backend):
    robot = talos
    supports = [Support("left", "left_sole_link"), Support("right", "right_sole_link")]
    ctrl = HierarchicalQPController(robot, supports=supports, backend=backend)
    rng = np.random.default_rng(0)
    q0 = robot.pose("half_sitting")
    tasks = [CoMTask("com", robot), PostureTask("posture", robot)]
    tasks_kin = robot.kinematics(q0, np.zeros(robot.nv))
    for t in tasks:
        t.reset(tasks_kin)
    mass = sum(inertia.mass for inertia in robot.model.inertias)
    for _ in range(6):
        v = np.zeros(robot.nv)
        v[6:] = rng.normal(scale=0.05, size=robot.nu)
        kin = robot.kinematics(q0, v)
        ms = stack_tasks(tasks, kin, 0.0)
        ms = replace(ms, f_star=ms.f_star + rng.normal(scale=0.2, size=ms.k))
        problem = build_problem(kin, stack_contacts([], kin), ms, np.zeros(0), np.zeros(0))
        out = ctrl.solve(problem)
        W = ctrl.support_wrenches()
        assert out.tau.shape == (robot.nu,)
        assert np.all(np.abs(out.tau) <= robot.torque_limits + 1e-6)
        # equation of motion with RNEA
        data = robot.model.createData()
        lhs = pin.rnea(robot.model, data, kin.q, kin.v, out.qdd)
        rhs = robot.S.T @ out.tau
        for s in supports:
            fid = robot.frame_id(s.frame)
            rhs = rhs + kin.frame_jacobian(fid).T @ W[s.name]
            # rigid support: the sole does not accelerate
            acc = kin.frame_jacobian(fid) @ out.qdd + kin.frame_drift(fid)
            assert np.abs(acc).max() <= 1e-8
            # friction pyramid, unilaterality, CoP, in the sole frame
            R = kin.placement(fid).rotation
            f_loc = R.T @ W[s.name][:3]
            m_loc = R.T @ W[s.name][3:]
            assert f_loc[2] >= -1e-7
            assert abs(f_loc[0]) <= s.friction * f_loc[2] + 1e-7
            assert abs(f_loc[1]) <= s.friction * f_loc[2] + 1e-7
            X, Y = s.half_size
            assert abs(m_loc[0]) <= Y * f_loc[2] + 1e-7
            assert abs(m_loc[1]) <= X * f_loc[2] + 1e-7
        np.testing.assert_allclose(lhs, rhs, atol=1e-7 * max(1.0, np.abs(lhs).max()))
        # Newton: total support force = m (c̈ − g_vec)
        c_ddot = kin.com_jacobian @ out.qdd + kin.com_drift
        total = W["left"][:3] + W["right"][:3]
        g_vec = robot.model.gravity.linear
        np.testing.assert_allclose(total, mass * (c_ddot - g_vec), atol=1e-6 * mass * 9.81)
        status = {lv.name: lv for lv in out.levels}
        assert set(status) == {"contact", "motion", "effort"}
        e = ms.J @ out.qdd + ms.drift - ms.f_star
        assert abs(status["motion"].residual - np.linalg.norm(e)) <= 1e-6 * max(
            1.0, np.linalg.norm(e)
        )


def test_supports_need_a_floating_base():
    from wbc.testing import spatial_arm

    with pytest.raises(Exception, match="floating base"):
        HierarchicalQPController(spatial_arm(), supports=[Support("foot", "link6")])


def test_tau_eliminated_matches_full_formulation(talos):
    """(q̈, f_s) with τ recovered afterwards vs (q̈, τ, f_s): same torques and wrenches.

    200 random standing states (feet flat, random upper-body posture, random velocities, CoM and
    posture targets and hand force) with a hand force row at the top, CoM and posture, torque
    limits and the full support cones. The effort metric τᵀ(S A⁻¹ Sᵀ)τ + w_f ‖f_s‖² makes the
    answer unique: where no inequality binds both formulations must agree to 1e-9; where
    inequalities bind both answers are QP solutions, equal to 1e-6 (the back ends' accuracy).
    """
    from wbc.contacts import Contact

    robot = talos
    supports = [Support("left", "left_sole_link"), Support("right", "right_sole_link")]
    new = HierarchicalQPController(robot, supports=supports)
    old = HierarchicalQPController(robot, supports=supports, eliminate_tau=False)
    assert "tau" not in new.layout
    assert "tau" in old.layout
    hand = Contact("hand", robot, "gripper_left_base_link", [0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 5e3)
    q0 = robot.pose("half_sitting")
    tasks = [CoMTask("com", robot), PostureTask("posture", robot)]
    kin0 = robot.kinematics(q0, np.zeros(robot.nv))
    for t in tasks:
        t.reset(kin0)
    rng = np.random.default_rng(7)
    worst = {True: np.zeros(3), False: np.zeros(3)}  # by "no inequality binds"
    count = {True: 0, False: 0}
    for _ in range(200):
        q = q0.copy()
        q[19:] += rng.normal(scale=0.05, size=robot.nu - 12)  # the legs keep the feet flat
        v = np.zeros(robot.nv)
        v[6:] = rng.normal(scale=0.05, size=robot.nu)
        kin = robot.kinematics(q, v)
        ms = stack_tasks(tasks, kin, 0.0)
        ms = replace(ms, f_star=ms.f_star + rng.normal(scale=0.2, size=ms.k))
        cs = stack_contacts([hand], kin)
        f_hat = np.array([rng.uniform(-30.0, 0.0)])
        problem = build_problem(kin, cs, ms, np.array([rng.normal(scale=0.5)]), f_hat)
        a, b = new.solve(problem), old.solve(problem)
        wa, wb = new.support_wrenches(), old.support_wrenches()
        fa = np.concatenate([wa[s.name] for s in supports])
        fb = np.concatenate([wb[s.name] for s in supports])
        free = all(lv.status == "closed form" for lv in a.levels)
        count[free] += 1
        for i, (x, y) in enumerate(((a.tau, b.tau), (fa, fb), (a.qdd, b.qdd))):
            err = np.abs(x - y).max() / max(1.0, np.abs(y).max())
            worst[free][i] = max(worst[free][i], err)
        assert [lv.name for lv in a.levels] == [lv.name for lv in b.levels]
    assert count[True] >= 100, count
    assert np.all(worst[True] <= 1e-9), worst
    assert np.all(worst[False] <= 1e-6), worst
