"""Force controllers on the exact ZOH discretisation of f̈ = k_s u at T = 2 ms (docs/design.md §10).

The plant is written here in closed form (Φ = [[1, T], [0, 1]], Γ = k_s [T²/2, T]), independently
of wbc.force_control.design; the encoder velocity is ϑ = ḟ / k_s (true stiffness).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from wbc.errors import ConfigError, InvalidState
from wbc.force_control import (
    AOBController,
    AOBDesign,
    ContactLossDesign,
    ForceController,
    KalmanGain,
    LossCause,
    PIController,
    PIDesign,
    StateFeedbackController,
    StateFeedbackDesign,
    WindowedVariance,
    design_type,
    make_force_controller,
)
from wbc.force_control import design as fcd
from wbc.force_control.base import ContactMonitor
from wbc.metrics import overshoot_percent, settling_time, steady_state_error

T = 0.002
K_S = 6000.0
D_IN = 0.5  # constant input disturbance [m/s²] of docs/design.md §10.6 (3000 N/s² at 6000 N/m)


@dataclass
class Run:
    t: np.ndarray
    f: np.ndarray  # true force [N]
    f_star: np.ndarray
    integrator: np.ndarray
    lost: np.ndarray


def simulate(
    ctrl: ForceController,
    k_true: float = K_S,
    *,
    reference=None,
    duration: float = 1.5,
    disturbance=None,
    noise_var=None,
    f0: float = 0.0,
    seed: int = 0,
) -> Run:
    """Run the closed loop x⁺ = Φ x + Γ (f* + d), y = f + noise (bilateral linear plant)."""
    rng = np.random.default_rng(seed)
    if reference is None:
        reference = lambda t: -10.0 if t >= 0.1 else 0.0  # noqa: E731
    Phi = np.array([[1.0, T], [0.0, 1.0]])
    Gam = k_true * np.array([T * T / 2.0, T])
    x = np.array([f0, 0.0])
    n = round(duration / T)
    out = Run(np.arange(n) * T, np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n, bool))
    for k in range(n):
        t = k * T
        y = x[0]
        if noise_var is not None:
            y += math.sqrt(noise_var(t)) * rng.standard_normal()
        u = ctrl.update(y, reference(t), x[1] / k_true)
        st = ctrl.status
        out.f[k], out.f_star[k] = x[0], u
        out.integrator[k] = np.nan if st.integrator is None else st.integrator
        out.lost[k] = st.contact_lost
        d = 0.0 if disturbance is None else disturbance(t)
        x = Phi @ x + Gam * (u + d)
    return out


def step_metrics(run: Run, t_step: float = 0.1, y0: float = 0.0, y1: float = -10.0):
    return (
        settling_time(run.t, run.f, t_step, y0, y1),
        overshoot_percent(run.t, run.f, t_step, y0, y1),
        steady_state_error(run.t, run.f, y1, 0.2),
    )


def const(d):
    return lambda t: d


# ------------------------------------------------------------------ design helpers vs published


def test_natural_frequency_and_pole_published():
    assert fcd.natural_frequency(0.23) == pytest.approx(25.37, abs=5e-3)
    assert math.exp(-fcd.natural_frequency(0.23) * T) == pytest.approx(0.95054, abs=1e-5)
    assert fcd.natural_frequency(0.23, 0.05) == pytest.approx(20.62, abs=1e-2)
    assert math.exp(-fcd.natural_frequency(0.23, 0.05) * T) == pytest.approx(0.95959, abs=1e-5)
    # the constants are the roots of (1 + c) e^{−c} = band
    for band, c in fcd.SETTLING_CONSTANT.items():
        assert (1 + c) * math.exp(-c) == pytest.approx(band, abs=1e-4)
    assert fcd.natural_frequency(1.0, 0.03) * 1.0 == pytest.approx(
        next(c for c in np.linspace(4, 6, 200001) if (1 + c) * math.exp(-c) < 0.03), abs=1e-4
    )


def test_force_plant_is_closed_form_zoh():
    Phi, Gam = fcd.force_plant(T, K_S)
    np.testing.assert_allclose(Phi, [[1.0, T], [0.0, 1.0]], atol=1e-15)
    np.testing.assert_allclose(Gam.ravel(), K_S * np.array([T * T / 2, T]), rtol=1e-12)
    # sampled velocity damping f* = u − K_v ḟ_k / k_s folded in as discrete state feedback
    Phi_v, Gam_v = fcd.force_plant(T, K_S, K_v=50.0)
    np.testing.assert_allclose(Phi_v, [[1.0, T - 50.0 * T * T / 2], [0.0, 1.0 - 50.0 * T]])
    np.testing.assert_allclose(Gam_v, Gam)


def test_ackermann_gain_published():
    Phi, Gam = fcd.force_plant(T, K_S)
    L = fcd.ackermann(Phi, Gam, fcd.critically_damped_poles(0.23, T))
    np.testing.assert_allclose(L, [0.10195, 0.008142], rtol=2e-4)
    assert fcd.dc_gain_compensation(Phi, Gam, L) == pytest.approx(L[0], rel=1e-10)
    # eigenvalues of the closed loop are the designed double pole
    z_d = math.exp(-5.834 / 0.23 * T)
    np.testing.assert_allclose(np.poly(Phi - Gam @ L[None, :]), np.poly([z_d, z_d]), atol=1e-12)
    # the reference values (docs/design.md §10.6) model the damping as continuous,
    # A = [[0, 1], [0, −K_v]]: its published gains
    for K_v, L_pub in ((20.0, [0.1040, 0.00497]), (50.0, [0.1071, 0.00022])):
        Phi_c, Gam_c = fcd.zoh(np.array([[0, 1], [0, -K_v]]), np.array([[0], [K_S]]), T)
        L_c = fcd.ackermann(Phi_c, Gam_c, fcd.critically_damped_poles(0.23, T))
        np.testing.assert_allclose(L_c, L_pub, rtol=2e-3, atol=1e-5)


def test_steady_state_kalman_published():
    Phi, Gam = fcd.force_plant(T, K_S)
    Phi_a, _, C_a = fcd.augmented_model(Phi, Gam, T)
    K, _ = fcd.steady_state_kalman(Phi_a, C_a, np.diag([0.0, 0.0, 1.0]), 0.6)
    np.testing.assert_allclose(K, [0.466, 72.65, 0.943], rtol=2e-3)
    K2, _ = fcd.steady_state_kalman(Phi_a, C_a, np.diag([0.0, 0.0, 1e-2]), 0.6)
    np.testing.assert_allclose(K2, [0.253, 18.40, 0.112], rtol=5e-3)
    # a time-varying Riccati recursion converges to the same gain (independent algorithm)
    P = np.eye(3) * 100.0
    for _ in range(5000):
        Pm = Phi_a @ P @ Phi_a.T + np.diag([0.0, 0.0, 1.0])
        Kk = Pm[:, 0] / (Pm[0, 0] + 0.6)
        P = Pm - np.outer(Kk, Pm[0])
    np.testing.assert_allclose(Kk, K, rtol=1e-6)


def test_pi_gains_published():
    K_v, K_p, K_i = PIDesign().gains()
    w = K_v / 3.0
    assert w == pytest.approx(34.0, rel=0.01)
    assert (K_v, K_p, K_i) == pytest.approx((3 * w, 3 * w * w, w**3))
    # the continuous closed loop (3s+1)/(s+1)³ enters the 2 % band at ω t = c (analytic check)
    c = fcd.pi_settling_constant()
    y = lambda s: 1 - math.exp(-s) * (1 + s - s * s)  # noqa: E731
    assert abs(y(c) - 1) == pytest.approx(0.02, abs=1e-4)


def test_pi_nominal_step_published():
    ts, os_, ess = step_metrics(simulate(PIController(PIDesign(contact_loss=None), T, K_S)))
    assert ts == pytest.approx(0.23, rel=0.05)
    assert os_ == pytest.approx(24.5, abs=0.5)
    assert abs(ess) < 1e-3


# ------------------------------------------------------------------ exact model, no noise


@pytest.mark.parametrize("K_v", [0.0, 50.0])
@pytest.mark.parametrize("kalman", list(KalmanGain))
def test_aob_exact_model_settles_as_designed(K_v, kalman):
    ctrl = AOBController(AOBDesign(K_v=K_v, kalman=kalman, contact_loss=None), T, K_S)
    ts, os_, ess = step_metrics(simulate(ctrl))
    assert ts == pytest.approx(0.23, rel=0.05)
    assert os_ <= 2.0
    assert abs(ess) < 1e-6


@pytest.mark.parametrize("K_v", [0.0, 50.0])
def test_state_feedback_exact_model_settles_as_designed(K_v):
    ctrl = StateFeedbackController(StateFeedbackDesign(K_v=K_v, contact_loss=None), T, K_S)
    ts, os_, ess = step_metrics(simulate(ctrl))
    assert ts == pytest.approx(0.23, rel=0.05)
    assert os_ <= 2.0
    assert abs(ess) < 1e-6


def test_aob_response_equals_reference_model():
    """(z − z_d)² reference model, K_v = 0: F(z)/F_d(z) = g (z + 1)/(z − z_d)², g = (1 − z_d)²/2."""
    run = simulate(AOBController(AOBDesign(K_v=0.0, contact_loss=None), T, K_S))
    z_d = math.exp(-5.834 / 0.23 * T)
    g = (1 - z_d) ** 2 / 2
    fd = np.where(run.t >= 0.1, -10.0, 0.0)
    F = run.f
    resid = F[2:] - 2 * z_d * F[1:-1] + z_d**2 * F[:-2] - g * (fd[1:-1] + fd[:-2])
    assert np.max(np.abs(resid)) < 1e-9
    # and with damping K_v = 50 the response has exactly the designed double pole:
    run50 = simulate(AOBController(AOBDesign(K_v=50.0, contact_loss=None), T, K_S))
    F = run50.f
    h = F[2:] - 2 * z_d * F[1:-1] + z_d**2 * F[:-2]
    k0 = round(0.1 / T) + 1
    assert np.ptp(h[k0:]) < 1e-9
    assert abs(h[k0]) > 1e-3  # the forced part is there
    # state feedback with the same design gives the same response (another algorithm)
    sf = simulate(StateFeedbackController(StateFeedbackDesign(K_v=50.0, contact_loss=None), T, K_S))
    np.testing.assert_allclose(run50.f, sf.f, atol=1e-9)


# ------------------------------------------------------------------ disturbance


def test_constant_input_disturbance_zero_steady_state_error():
    dist = lambda t: D_IN if t >= 0.8 else 0.0  # noqa: E731
    for ctrl in (
        AOBController(AOBDesign(contact_loss=None), T, K_S),
        PIController(PIDesign(contact_loss=None), T, K_S),
    ):
        run = simulate(ctrl, duration=2.5, disturbance=dist)
        assert abs(steady_state_error(run.t, run.f, -10.0, 0.2)) < 1e-3
        assert np.max(np.abs(run.f[run.t > 0.8] + 10.0)) > 0.05  # the disturbance did act
    # the state feedback has no integral action: error ≈ d / L₁ (≈ 4.9 N)
    sf = StateFeedbackController(StateFeedbackDesign(contact_loss=None), T, K_S)
    run = simulate(sf, duration=2.5, disturbance=dist)
    assert steady_state_error(run.t, run.f, -10.0, 0.2) == pytest.approx(D_IN / sf.L[0], rel=0.01)


def test_active_state_estimates_the_disturbance():
    ctrl = AOBController(AOBDesign(contact_loss=None), T, K_S)
    run = simulate(ctrl, duration=2.0, disturbance=const(D_IN))
    assert run.integrator[-1] == pytest.approx(D_IN, rel=1e-3)


def test_wrong_prediction_matrix_biases_steady_state():
    """Regression (docs/design.md §10.4): Γ top-right in Φ_n biases the steady state."""
    design = AOBDesign(K_v=0.0, noise_window=None, contact_loss=None)
    right = AOBController(design, T, K_S)
    np.testing.assert_array_equal(right.Phi_n[:2, 2], 0.0)
    np.testing.assert_allclose(right.Phi_n[:2, :2], right.Phi - right.Gamma @ right.L[None, :])

    class WrongAOB(AOBController):
        def _closed_loop_prediction_matrix(self):
            Phi_n = super()._closed_loop_prediction_matrix()
            Phi_n[:2, 2] = self.Gamma[:, 0]  # disturbance fed through the force states again
            return Phi_n

    wrong = WrongAOB(design, T, K_S)
    assert wrong.Phi_n[0, 2] != 0.0
    r_right = simulate(right, duration=3.0, disturbance=const(D_IN))
    r_wrong = simulate(wrong, duration=3.0, disturbance=const(D_IN))
    e_right = steady_state_error(r_right.t, r_right.f, -10.0, 0.2)
    e_wrong = steady_state_error(r_wrong.t, r_wrong.f, -10.0, 0.2)
    assert abs(e_right) < 1e-6
    assert e_wrong == pytest.approx(2.45, abs=0.05)  # docs/design.md §10.6: 12.45 N instead of 10 N


# ------------------------------------------------------------------ stiffness mismatch


@pytest.mark.parametrize("ratio", [0.5, 0.75, 1.0, 1.5, 2.0, 3.0])
def test_aob_robust_to_stiffness_mismatch(ratio):
    ctrl = AOBController(AOBDesign(contact_loss=None), T, K_S)
    run = simulate(ctrl, K_S * ratio, duration=2.0, disturbance=const(D_IN))
    ts, os_, ess = step_metrics(run)
    assert ts <= 0.35
    assert abs(ess) < 1e-3
    assert np.max(np.abs(run.f)) < 11.0  # bounded, overshoot below 10 %
    assert os_ < 10.0


def test_aob_without_damping_loses_the_3x_margin():
    """K_v = 0 (docs/design.md §10.6): still stable at 2×, but 3× is far outside the 0.35 s spec."""
    d = AOBDesign(K_v=0.0, contact_loss=None)
    ts2, _, _ = step_metrics(simulate(AOBController(d, T, K_S), 2 * K_S, disturbance=const(D_IN)))
    ts3, _, _ = step_metrics(simulate(AOBController(d, T, K_S), 3 * K_S, disturbance=const(D_IN)))
    assert ts2 <= 0.35
    assert ts3 > 0.5


# ------------------------------------------------------------------ noise


def test_noise_estimator_matches_numpy_and_follows_variance_step():
    rng = np.random.default_rng(3)
    x = np.concatenate([rng.normal(-10, math.sqrt(0.6), 500), rng.normal(-10, 10.0, 200)])
    est = WindowedVariance(window=50, floor=1e-2, initial=0.6)
    out = np.array([est.update(v) for v in x])
    for k in range(49, x.size):
        assert out[k] == pytest.approx(max(1e-2, np.var(x[k - 49 : k + 1], ddof=1)), rel=1e-9)
    assert out[499] == pytest.approx(0.6, rel=0.4)
    assert 50.0 < out[549] < 150.0  # 50 samples after the step: only new samples in the window
    # floor
    flat = WindowedVariance(window=50, floor=1e-2, initial=0.6)
    for _ in range(60):
        v = flat.update(-3.0)
    assert v == 1e-2


def test_noise_estimator_validation():
    with pytest.raises(ConfigError, match="window"):
        WindowedVariance(window=1)
    with pytest.raises(ConfigError, match="R_floor"):
        WindowedVariance(floor=0.0)
    with pytest.raises(InvalidState):
        WindowedVariance().update(float("nan"))


def test_adaptive_noise_variance_beats_fixed_R_when_sliding():
    """σ² steps from 0.6 N² (static) to 100 N² (sliding) at t = 1 s (paper §4)."""
    sigma2 = lambda t: 0.6 if t < 1.0 else 100.0  # noqa: E731
    ref = const(-10.0)
    metrics = {}
    for name, window in (("adaptive", 50), ("fixed", None)):
        ctrl = AOBController(AOBDesign(noise_window=window, contact_loss=None), T, K_S)
        run = simulate(
            ctrl, reference=ref, f0=-10.0, duration=3.0, disturbance=const(D_IN), noise_var=sigma2
        )
        sel = run.t > 1.2
        metrics[name] = (
            math.sqrt(np.mean((run.f[sel] + 10.0) ** 2)),  # true-force RMS error [N]
            math.sqrt(np.mean(run.f_star[sel] ** 2)),  # command RMS [m/s²]
        )
        if window is not None:
            assert ctrl.status.noise_variance == pytest.approx(100.0, rel=0.5)
    assert metrics["adaptive"][0] < 0.85 * metrics["fixed"][0]
    assert metrics["adaptive"][1] < 0.25 * metrics["fixed"][1]


# ------------------------------------------------------------------ contact loss


def simulate_unilateral(ctrl: ForceController, *, retreat_at=0.6, gap=0.01, duration=2.0):
    """Run a point mass (ẍ = f*) against a surface at s with stiffness K_S.

    The surface retreats by ``gap`` [m] along −n at ``retreat_at`` [s]; f = K_S·min(x − s, 0)
    (pressing negative).
    """
    x, v, s = -10.0 / K_S, 0.0, 0.0
    n = round(duration / T)
    t = np.arange(n) * T
    f = np.zeros(n)
    fs = np.zeros(n)
    integ = np.zeros(n)
    lost = np.zeros(n, bool)
    vel = np.zeros(n)
    for k in range(n):
        if t[k] >= retreat_at:
            s = -gap
        f[k] = K_S * min(x - s, 0.0)
        u = ctrl.update(f[k], -10.0, v)
        st = ctrl.status
        fs[k], integ[k], lost[k], vel[k] = u, st.integrator, st.contact_lost, v
        x += v * T + 0.5 * u * T * T
        v += u * T
    return t, f, fs, integ, lost, vel


@pytest.mark.parametrize(
    "make",
    [
        lambda cl: PIController(PIDesign(contact_loss=cl), T, K_S),
        lambda cl: AOBController(AOBDesign(contact_loss=cl), T, K_S),
    ],
    ids=["pi", "aob"],
)
def test_contact_loss_no_windup_and_recontact(make):
    cl = ContactLossDesign()
    t, f, fs, integ, lost, vel = simulate_unilateral(make(cl))
    k_lost = np.flatnonzero(lost)
    assert k_lost.size > 0, "loss never detected"
    k0, k1 = k_lost[0], k_lost[-1]
    assert t[k0] == pytest.approx(0.6 + (cl.ticks - 1) * T, abs=1e-9)
    # frozen: the integrator during the loss equals its value before the force faded
    k_fade = round(0.6 / T) - 1
    np.testing.assert_allclose(integ[k0 : k1 + 1], integ[k_fade], rtol=0, atol=1e-12)
    # bounded approach command, converging to the approach speed
    assert np.max(np.abs(fs[k0 : k1 + 1])) <= cl.max_accel + 1e-12
    assert vel[k1] == pytest.approx(-cl.approach_speed, rel=0.5)  # may still be braking
    assert t[k1] - t[k0] > 0.1  # a real approach phase, not a blip
    # contact returns and the force settles back to the reference without wind-up
    assert k1 < t.size - 1
    assert f[k1 + 1] <= cl.threshold
    t_back = t[k1 + 1]
    assert settling_time(t, f, t_back, 0.0, -10.0) < 0.6
    assert np.min(f[k1 + 1 :]) > -10.0 * 1.6
    # without loss handling the integral winds up and the re-contact overshoots more
    t2, f2, *_ = simulate_unilateral(make(None))
    assert np.min(f2[t2 > 0.6]) < np.min(f[k1 + 1 :]) - 1.0


# ------------------------------------------------------------------ anti-windup, API


def test_pi_anti_windup_freezes_integral():
    ctrl = PIController(PIDesign(contact_loss=None), T, K_S)
    ctrl.update(-5.0, -10.0, 0.0)
    i1 = ctrl.status.integrator
    assert i1 == pytest.approx(-5.0 * T)
    ctrl.update(-5.0, -10.0, 0.0)
    ctrl.set_saturated(True)  # the last tick saturated: its increment is undone
    assert ctrl.status.integrator == pytest.approx(i1)
    for _ in range(10):
        ctrl.update(-5.0, -10.0, 0.0)
    assert ctrl.status.integrator == pytest.approx(i1)
    assert not ctrl.status.integrating
    ctrl.set_saturated(False)
    ctrl.update(-5.0, -10.0, 0.0)
    assert ctrl.status.integrator == pytest.approx(2 * i1)


def test_aob_saturation_freezes_active_state():
    ctrl = AOBController(AOBDesign(contact_loss=None), T, K_S)
    simulate(ctrl, duration=0.3, disturbance=const(D_IN))
    p = ctrl.status.integrator
    ctrl.set_saturated(True)
    for _ in range(20):
        ctrl.update(-3.0, -10.0, 0.0)
    assert ctrl.status.integrator == p


def test_reset_reproduces_the_run():
    for design in (PIDesign(), StateFeedbackDesign(), AOBDesign(kalman="time_varying")):
        ctrl = make_force_controller(design, T, K_S)
        a = simulate(ctrl, disturbance=const(D_IN), noise_var=const(0.6), f0=-1.0, seed=5)
        ctrl.reset()
        b = simulate(ctrl, disturbance=const(D_IN), noise_var=const(0.6), f0=-1.0, seed=5)
        np.testing.assert_array_equal(a.f_star, b.f_star)


def test_registry_and_protocol():
    for design, cls in (
        (PIDesign(), PIController),
        (StateFeedbackDesign(), StateFeedbackController),
        (AOBDesign(), AOBController),
    ):
        ctrl = make_force_controller(design, T, K_S)
        assert type(ctrl) is cls
        assert isinstance(ctrl, ForceController)
    with pytest.raises(ConfigError, match="allowed: PIDesign"):
        make_force_controller(object(), T, K_S)  # type: ignore[arg-type]
    assert design_type("aob") is AOBDesign
    with pytest.raises(ConfigError, match="'pi', 'state_feedback', 'aob'"):
        design_type("pid")


def test_design_validation_names_the_field():
    with pytest.raises(ConfigError, match="K_i"):
        PIDesign(K_v=1.0, K_p=2.0)
    with pytest.raises(ConfigError, match="'q'"):
        AOBDesign(q=(0.0, 1.0))
    with pytest.raises(ConfigError, match=r"kalman.*'steady', 'time_varying'"):
        AOBDesign(kalman="fast")
    with pytest.raises(ConfigError, match="t_s"):
        StateFeedbackDesign(t_s=0.0)
    with pytest.raises(ConfigError, match="ticks"):
        ContactLossDesign(ticks=0)
    with pytest.raises(ConfigError, match="k_s"):
        AOBController(AOBDesign(), T, -1.0)
    assert AOBDesign(kalman="time_varying").kalman is KalmanGain.TIME_VARYING


def test_nan_reference_raises_nan_reading_is_a_dropout():
    ctrl = AOBController(AOBDesign(), T, K_S)
    with pytest.raises(InvalidState, match="f_desired"):
        ctrl.update(-10.0, float("nan"), 0.0)
    with pytest.raises(InvalidState, match="velocity"):
        ctrl.update(-10.0, -10.0, float("inf"))
    ctrl.update(-10.0, -10.0, 0.0)
    f_star = ctrl.update(float("nan"), -10.0, 0.0)
    assert math.isfinite(f_star)
    assert ctrl.status.reading_rejected
    assert ctrl.status.rejected_readings == 1


def test_aob2_rejects_a_ramp_disturbance_aob1_does_not():
    ramp = lambda t: 0.5 * t  # noqa: E731  [m/s²], growing 0.5 m/s³
    aob1 = AOBController(AOBDesign(contact_loss=None), T, K_S)
    aob2 = AOBController(AOBDesign(order=2, q=(0.0, 0.0, 0.0, 1.0), contact_loss=None), T, K_S)
    r1 = simulate(aob1, duration=3.0, disturbance=ramp)
    r2 = simulate(aob2, duration=3.0, disturbance=ramp)
    e1 = steady_state_error(r1.t, r1.f, -10.0, 0.2)
    e2 = steady_state_error(r2.t, r2.f, -10.0, 0.2)
    assert abs(e1) > 0.02
    assert abs(e2) < 1e-6
    # exact model: AOB-2 also follows the reference model
    run = simulate(AOBController(AOBDesign(order=2, q=(0, 0, 0, 1), contact_loss=None), T, K_S))
    ref = simulate(
        StateFeedbackController(StateFeedbackDesign(K_v=50.0, contact_loss=None), T, K_S)
    )
    np.testing.assert_allclose(run.f, ref.f, atol=1e-9)


def test_input_prediction_form_equals_closed_loop_form():
    kw = dict(disturbance=const(D_IN), noise_var=const(0.6), seed=2)
    a = simulate(AOBController(AOBDesign(contact_loss=None), T, K_S), 2 * K_S, **kw)
    b = simulate(
        AOBController(AOBDesign(contact_loss=None, prediction="input"), T, K_S), 2 * K_S, **kw
    )
    np.testing.assert_allclose(a.f_star, b.f_star, atol=1e-9)


@pytest.mark.parametrize("source", ["measurement", "innovation"])
def test_time_varying_kalman_with_noise_window_is_stable(source):
    d = AOBDesign(kalman="time_varying", noise_source=source, contact_loss=None)
    ctrl = AOBController(d, T, K_S)
    sigma2 = lambda t: 0.6 if t < 1.0 else 100.0  # noqa: E731
    run = simulate(ctrl, 3 * K_S, duration=3.0, disturbance=const(D_IN), noise_var=sigma2)
    assert np.all(np.isfinite(run.f))
    assert abs(np.mean(run.f[run.t > 1.5]) + 10.0) < 1.0
    assert ctrl.status.noise_variance == pytest.approx(100.0, rel=0.6)


def test_no_false_contact_loss_under_sliding_noise():
    ctrl = AOBController(AOBDesign(), T, K_S)
    run = simulate(ctrl, reference=const(-10.0), f0=-10.0, duration=4.0, noise_var=const(100.0))
    assert not np.any(run.lost)


# ------------------------------------------------------------------ step metrics (wbc.metrics)


def test_step_metrics_on_analytic_responses():
    t = np.arange(0.0, 3.0, 1e-5)
    w = 20.0
    tau = np.clip(t - 0.5, 0.0, None)
    # critically damped press 0 → −10 N at 0.5 s: settles at 5.834/ω (2 %), no overshoot
    y = -10.0 * (1.0 - (1.0 + w * tau) * np.exp(-w * tau))
    assert settling_time(t, y, 0.5, 0.0, -10.0) == pytest.approx(5.834 / w, abs=2e-5)
    assert settling_time(t, y, 0.5, 0.0, -10.0, band=0.05) == pytest.approx(4.744 / w, abs=2e-5)
    assert overshoot_percent(t, y, 0.5, 0.0, -10.0) == 0.0
    # underdamped, ζ = 0.3: overshoot exp(−πζ/√(1−ζ²))
    z = 0.3
    wd = w * math.sqrt(1 - z * z)
    y2 = 5.0 - 10.0 * (
        1 - np.exp(-z * w * tau) * (np.cos(wd * tau) + z / math.sqrt(1 - z * z) * np.sin(wd * tau))
    )
    os_ = overshoot_percent(t, y2, 0.5, 5.0, -5.0)
    assert os_ == pytest.approx(100 * math.exp(-math.pi * z / math.sqrt(1 - z * z)), rel=1e-4)
    assert steady_state_error(t, y2, -5.0, 0.2) == pytest.approx(0.0, abs=1e-4)
    # not settled within the record → inf; a zero step is an error
    assert settling_time(t, y2, 0.5, 5.0, -5.0, t_end=0.5 + math.pi / wd) == math.inf  # at a peak
    with pytest.raises(ConfigError):
        settling_time(t, y2, 0.5, 1.0, 1.0)


def test_stiffness_sweep_script_smoke(capsys, benchmark_script):
    mod = benchmark_script("force_stiffness_sweep")
    assert mod.main(["--ratios", "1", "3", "--duration", "1.0"]) == 0
    out = capsys.readouterr().out
    assert "settling [s]" in out
    assert out.count("AOB") == 2
    assert "NO" not in out


# ------------------------------------------------------------------ absurd readings, kinematic loss


def _with_faults(ctrl: ForceController, bad: dict[int, float], duration: float = 1.0) -> Run:
    """``simulate`` at −10 N, with the reading replaced by ``bad[k]`` on tick k."""
    n = round(duration / T)
    Phi = np.array([[1.0, T], [0.0, 1.0]])
    Gam = K_S * np.array([T * T / 2.0, T])
    x = np.array([-10.0, 0.0])
    out = Run(np.arange(n) * T, np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n, bool))
    for k in range(n):
        y = bad.get(k, x[0])
        u = ctrl.update(y, -10.0, x[1] / K_S)
        out.f[k], out.f_star[k] = x[0], u
        out.lost[k] = ctrl.status.contact_lost
        x = Phi @ x + Gam * (u + D_IN)
    return out


@pytest.mark.parametrize(
    "design", [PIDesign(), StateFeedbackDesign(), AOBDesign()], ids=["pi", "sf", "aob"]
)
def test_one_absurd_reading_does_not_poison_the_controller(design):
    clean = _with_faults(make_force_controller(design, T, K_S), {})
    ctrl = make_force_controller(design, T, K_S)
    bad = {200: -1e300, 300: 1e200, 350: float("nan"), 360: float("inf")}
    run = _with_faults(ctrl, bad)
    assert np.all(np.isfinite(run.f_star))
    assert ctrl.status.rejected_readings == 4
    assert not run.lost.any()
    # each refused tick holds the last good reading (PI, SF) or the prediction (AOB): the
    # command moves by less than a tenth of its scale, and the run is back on the clean one
    assert np.max(np.abs(run.f_star - clean.f_star)) < 0.1
    assert np.max(np.abs(run.f[-50:] - clean.f[-50:])) < 1e-3


def test_aob_innovation_gate_refuses_a_plausible_spike_pi_takes_it():
    aob_clean = _with_faults(AOBController(AOBDesign(), T, K_S), {})
    aob = AOBController(AOBDesign(), T, K_S)
    run = _with_faults(aob, {300: -10.0 - 300.0})  # −310 N: inside the sensor range
    assert aob.status.rejected_readings == 1
    assert np.max(np.abs(run.f - aob_clean.f)) < 1e-9  # as if it never happened
    pi_clean = _with_faults(PIController(PIDesign(), T, K_S), {})
    pi = _with_faults(PIController(PIDesign(), T, K_S), {300: -310.0})
    assert np.max(np.abs(pi.f - pi_clean.f)) > 1.0  # no gate: the integral takes the kick


def test_aob_gate_believes_a_lasting_jump():
    d = AOBDesign(contact_loss=None)
    ctrl = AOBController(d, T, K_S)
    for _ in range(200):
        ctrl.update(-10.0, -10.0, 0.0)
    refused = []
    for _ in range(d.gate_ticks + 20):
        ctrl.update(-60.0, -10.0, 0.0)
        refused.append(ctrl.status.reading_rejected)
    assert refused[0]  # a 50 N jump in one tick looks like an outlier at first
    assert 1 <= ctrl.status.rejected_readings <= d.gate_ticks - 1  # then it is believed
    assert not any(refused[d.gate_ticks :])
    assert ctrl.status.force_estimate == pytest.approx(-60.0, abs=5.0)


def simulate_crosstalk(ctrl: ForceController, *, retreat_at=0.5, crosstalk=-3.0, duration=1.0):
    """A point mass (ẍ = f*) on a surface that vanishes at ``retreat_at`` [s].

    After it vanishes the reading stays at ``crosstalk`` [N] (a wrist sensor carrying another
    contact's friction): the force test alone would never see the loss.
    """
    x, v = -10.0 / (3 * K_S), 0.0  # the real surface is 3× stiffer than the model
    n = round(duration / T)
    t = np.arange(n) * T
    lost = np.zeros(n, bool)
    for k in range(n):
        gone = t[k] >= retreat_at
        f = crosstalk if gone else 3 * K_S * min(x, 0.0)
        u = ctrl.update(f, -15.0 if t[k] >= 0.1 else -10.0, v, x)
        lost[k] = ctrl.status.contact_lost
        x += v * T + 0.5 * u * T * T
        v += u * T
    return t, lost


@pytest.mark.parametrize(
    "design", [PIDesign(), StateFeedbackDesign(), AOBDesign()], ids=["pi", "sf", "aob"]
)
def test_kinematic_loss_test_sees_a_vanished_surface_behind_crosstalk(design):
    t, lost = simulate_crosstalk(make_force_controller(design, T, K_S))
    k = np.flatnonzero(lost)
    assert k.size > 0
    assert 0.5 < t[k[0]] <= 0.55
    ctrl = make_force_controller(design, T, K_S)
    simulate_crosstalk(ctrl)
    assert ctrl.status.loss_cause == "kinematic"
    # without the kinematic test only the pulling one runs: it never fires through −3 N
    design_blind = type(design)(contact_loss=ContactLossDesign(margin=None))
    _, lost2 = simulate_crosstalk(make_force_controller(design_blind, T, K_S))
    assert not lost2.any()


# ------------------------------------------------------------ deflection loss test, re-contact


def _fused_channel(monitor, raw, model, f_desired=-5.0):
    """Feed (raw reading, fused model) pairs to ``monitor``; the tick of the loss or None."""
    for k, (y, m) in enumerate(zip(raw, model, strict=True)):
        monitor.observe(y, f_desired, None, m)
        if monitor.lost:
            return k
    return None


def test_deflection_loss_test_sees_a_surface_gone_under_a_fused_reading():
    # the fused reading holds −5 N (the encoders still show the spring pressed in), the sensor
    # reads the cross-talk of another contact, −0.6 N, from tick 200: the pulling test cannot
    # fire through that, the deflection test does within the 5-tick mean and its 3 ticks
    rng = np.random.default_rng(0)
    raw = np.r_[np.full(200, -5.0), np.full(100, -0.6)] + rng.normal(0.0, 0.8, 300)
    model = np.full(300, -5.0) + rng.normal(0.0, 0.05, 300)
    mon = ContactMonitor(ContactLossDesign(margin=None), K_S)
    k = _fused_channel(mon, raw, model)
    assert k is not None
    assert 200 < k <= 200 + 8
    assert mon.cause == LossCause.DEFLECTION
    blind = ContactMonitor(ContactLossDesign(margin=None, deflection_sigmas=None), K_S)
    assert _fused_channel(blind, raw, model) is None


def test_deflection_loss_test_holds_when_the_contact_starts_to_slide():
    # the same contact, held, starts to slide at tick 200: the sensor's noise jumps from 0.6 to
    # 100 N² around the model within a tick; the recent spread follows, no loss in 20 s
    rng = np.random.default_rng(1)
    n = 10_000
    sigma = np.where(np.arange(n) < 200, 0.8, 10.0)
    raw = -5.0 + rng.normal(0.0, 1.0, n) * sigma
    model = np.full(n, -5.0)
    mon = ContactMonitor(ContactLossDesign(margin=None), K_S)
    assert _fused_channel(mon, raw, model) is None


def test_regain_ramps_the_reference_from_the_contact_force():
    mon = ContactMonitor(ContactLossDesign(), K_S, settling_ticks=100)
    assert mon.ramp_ticks == 100
    assert mon.reference(-5.0) == -5.0  # no ramp before a re-contact
    mon.start_ramp(-1.0)
    r = [mon.reference(-5.0) for _ in range(120)]
    np.testing.assert_allclose(r[:99], -1.0 - 4.0 * np.arange(1, 100) / 100)
    assert r[99:] == [-5.0] * 21
    mon.start_ramp(-9.0)  # landed harder than f_d: f_d at once
    assert mon.reference(-5.0) == -5.0
    off = ContactMonitor(ContactLossDesign(regain_ramp=None), K_S, settling_ticks=100)
    off.start_ramp(-1.0)
    assert off.reference(-5.0) == -5.0


# ------------------------------------------------------------------ the shared template
CONTROLLERS = [
    (PIController, PIDesign),
    (StateFeedbackController, StateFeedbackDesign),
    (AOBController, AOBDesign),
]


@pytest.mark.parametrize(("cls", "design"), CONTROLLERS)
@pytest.mark.parametrize(("T", "k_s"), [(0.0, 6000.0), (math.nan, 6000.0), (0.002, -1.0)])
def test_every_controller_refuses_a_bad_period_or_stiffness(cls, design, T, k_s):
    with pytest.raises(ConfigError, match="> 0"):
        cls(design(), T, k_s)


@pytest.mark.parametrize(("cls", "design"), CONTROLLERS)
def test_every_controller_holds_a_refused_reading_and_checks_its_inputs(cls, design):
    ctrl = cls(design(), 0.002, 6000.0)
    for _ in range(5):
        ctrl.update(-5.0, -5.0, 0.0)
    assert ctrl.status.force_estimate == pytest.approx(-5.0, abs=0.5)
    ctrl.update(math.nan, -5.0, 0.0)  # a dropout: refused, the estimate stands
    status = ctrl.status
    assert status.reading_rejected
    assert status.rejected_readings == 1
    assert status.force_estimate == pytest.approx(-5.0, abs=0.5)
    with pytest.raises(InvalidState, match="finite"):
        ctrl.update(-5.0, math.inf, 0.0)
    ctrl.reset()
    assert ctrl.status.rejected_readings == 0
    assert ctrl.status.f_star == 0.0
