"""Friction compensation: a known external generalized force in the problem, both controllers."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import wbc
from wbc.config import load_scenario
from wbc.controllers import AnalyticController
from wbc.problem import build_problem, stack_contacts, stack_tasks
from wbc.qp import HierarchicalQPController


def _problem(seed: int, tau_known: np.ndarray | None):
    """A tick of the three-contact scenario at a perturbed state, with random commands."""
    sc = wbc.build_scenario("puma560_three_contacts_static_ideal")
    rng = np.random.default_rng(seed)
    robot = sc.robot
    q = sc.q0 + 0.02 * rng.standard_normal(robot.nq)
    v = 0.1 * rng.standard_normal(robot.nv)
    kin = robot.kinematics(q, v)
    for task in sc.tasks:
        task.reset(robot.kinematics(sc.q0, np.zeros(robot.nv)))
    contacts = [ch.contact for ch in sc.channels]
    space = stack_contacts(contacts, kin)
    motion = stack_tasks(sc.tasks, kin, 0.3)
    f_star = rng.standard_normal(space.m)
    f_hat = -5.0 - 10.0 * rng.random(space.m)
    return sc, kin, space, motion, build_problem(kin, space, motion, f_star, f_hat, tau_known)


@pytest.mark.parametrize("controller", [AnalyticController, HierarchicalQPController])
def test_no_known_force_and_a_zero_one_give_the_same_bits(controller):
    sc, *_, p_none = _problem(1, None)
    *_, p_zero = _problem(1, np.zeros(sc.robot.nv))
    ctrl = controller(sc.robot)
    assert np.array_equal(ctrl.solve(p_none).tau, ctrl.solve(p_zero).tau)


@pytest.mark.parametrize("seed", [2, 3, 4])
def test_the_known_force_is_compensated_exactly_by_both_controllers(seed):
    """With the friction torque acting on the plant, the contact and motion rows still get f*."""
    sc, kin, space, motion, _ = _problem(seed, None)
    rng = np.random.default_rng(seed + 10)
    # tangential forces of the robot on the environment at the two tips (1-4 N) → J_pᵀ f_t
    tau_known = np.zeros(sc.robot.nv)
    for ch in sc.channels[1:]:
        c = ch.contact
        t = rng.standard_normal(3)
        t -= (t @ c.normal) * c.normal
        tau_known += kin.point_jacobian(c.frame_id, c.point).T @ (rng.uniform(1, 4) * t)
    problem = build_problem(kin, space, motion, rng.standard_normal(space.m), -8.0 * np.ones(3))
    problem = build_problem(
        kin, space, motion, problem.f_star_c, problem.f_hat, tau_known=tau_known
    )
    taus = []
    for controller in (AnalyticController(sc.robot), HierarchicalQPController(sc.robot)):
        tau = controller.solve(problem).tau
        # the plant: A q̈ + b + g + J_cᵀ f_c + J_tᵀ f_t = Γ, with f_c = f̂_c
        rhs = tau - kin.b - kin.g - space.J.T @ problem.f_hat - tau_known
        qdd = np.linalg.solve(kin.A, rhs)
        assert np.allclose(space.J @ qdd + space.drift, problem.f_star_c, atol=1e-9)
        assert np.allclose(motion.J @ qdd + motion.drift, motion.f_star, atol=1e-8)
        taus.append(tau)
    assert np.allclose(taus[0], taus[1], atol=1e-8 * np.abs(taus[0]).max())
    # without the compensation the rows miss f* by the friction's effect
    tau = (
        AnalyticController(sc.robot)
        .solve(build_problem(kin, space, motion, problem.f_star_c, problem.f_hat))
        .tau
    )
    qdd = np.linalg.solve(kin.A, tau - kin.b - kin.g - space.J.T @ problem.f_hat - tau_known)
    assert np.abs(space.J @ qdd + space.drift - problem.f_star_c).max() > 1e-3


def test_a_bad_known_force_is_refused():
    sc, kin, space, motion, p = _problem(5, None)
    with pytest.raises(wbc.errors.InvalidState, match="tau_known"):
        build_problem(kin, space, motion, p.f_star_c, p.f_hat, np.full(sc.robot.nv, np.nan))
    with pytest.raises(wbc.errors.InvalidState, match="tau_known"):
        build_problem(kin, space, motion, p.f_star_c, p.f_hat, np.zeros(2))


def _legacy(name: str):
    """The scenario with the wrist sensor as a force sum and no friction compensation."""
    loaded = load_scenario(name)
    spec = loaded.spec
    plant = spec.plant.model_copy(
        update={"sensors": spec.plant.sensors.model_copy(update={"type": "force"})}
    )
    controller = spec.controller.model_copy(update={"friction_compensation": False})
    return dataclasses.replace(
        loaded, spec=spec.model_copy(update={"plant": plant, "controller": controller})
    )


def test_compensation_off_reproduces_the_earlier_results_bit_for_bit():
    """Figures of the moving three-contact run before six-axis sensing (commit 013f215)."""
    log = wbc.Simulation(wbc.build_scenario(_legacy("puma560_three_contacts_moving"))).run(0.4)
    assert float(np.abs(log.tau).sum()) == pytest.approx(9419.656158553265, rel=1e-13)
    assert float(log.f_true.sum()) == pytest.approx(-2839.0265038604684, rel=1e-13)
    assert float(log.f_fused.sum()) == pytest.approx(-2994.9314665697734, rel=1e-13)
    q_end = [
        -0.02895234157874351, -0.36290440981025757, 3.0900162112172085,
        0.004061616989338012, 0.9348742474320412, -0.01289701123831766,
    ]  # fmt: skip
    assert np.allclose(log.q[-1], q_end, rtol=0.0, atol=1e-14)


def test_compensation_needs_the_six_axis_sensor(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text(
        "schema_version: 1\nextends: puma560_three_contacts_static\nname: bad\n"
        "plant:\n  sensors: {type: force}\n"
    )
    with pytest.raises(wbc.errors.ConfigError, match=r"friction_compensation.*six_axis"):
        load_scenario(path)


def test_true_force_metrics_against_a_known_response():
    """First-order steps with a known 5 % settling time, an offset and a mate's coupling bump."""
    from wbc.log import RunLog
    from wbc.report import compute_metrics

    dt, tau = 0.002, 0.1
    n = 2500
    log = RunLog.allocate(
        n, nq=1, nv=1, nu=1, channels=("a", "b"), motion_names=(), level_names=(), meta={"dt": dt}
    )
    t = np.arange(n) * dt
    log.t[:] = t
    des = np.where((t >= 1.0) & (t < 3.0), -15.0, -5.0)
    log.f_desired[:, 0] = des
    log.f_desired[:, 1] = -5.0
    resp = np.full(n, -5.0)
    for t0, y0, y1 in ((1.0, -5.0, -15.0), (3.0, -15.0, -5.0)):
        on = t >= t0
        resp[on] = y1 + (y0 - y1) * np.exp(-(t[on] - t0) / tau)
    log.f_true[:, 0] = resp + 0.2  # 0.2 N short of every command
    bump = np.where(t >= 1.0, 0.4 * np.exp(-(t - 1.0) / 0.1) * (t - 1.0) / 0.1 * np.e, 0.0)
    log.f_true[:, 1] = -5.0 + bump  # peaks at 0.4 N, 0.1 s after channel a steps
    log.f_reading[:] = log.f_true
    log.f_measured[:] = log.f_true
    m = compute_metrics(log)
    a = m["channels"]["a"]["true_force"]
    # the 0.2 N offset (2 % of the step) moves the 5 % crossing to e^(−t/τ) = 0.03 on the press
    # and 0.07 on the release; the 0.1 s centred mean delays it by τ ln(sinh(0.5)/0.5) ≈ 4 ms
    for step, left in zip(a["steps"], (0.03, 0.07), strict=True):
        expected = tau * np.log(1.0 / left) + tau * np.log(np.sinh(0.5) / 0.5)
        assert step["settling_time_s"] == pytest.approx(expected, abs=0.004)
    errors = [g["steady_state_error_N"] for g in a["segments"]]
    assert errors == pytest.approx([0.2, 0.2, 0.2], abs=1e-3)
    b = m["channels"]["b"]["true_force"]
    assert b["peak_coupling_N"] == pytest.approx(0.4, abs=0.02)  # smoothing takes a little
    assert b["peak_coupling_percent_of_step"] == pytest.approx(4.0, abs=0.2)
    assert m["true_force_steps_settled"] == 2
