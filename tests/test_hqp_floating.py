"""Floating-base hierarchical QP (DESIGN §8) on Talos standing on two rigid feet.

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
