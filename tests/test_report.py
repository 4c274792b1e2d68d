"""wbc.report: the run metrics of docs/design.md §12 on synthetic logs with known answers.

The responses are written in closed form: a critically damped step whose 2 % settling time is
t_s exactly (1 − (1 + ω τ) e^{−ω τ}, ω = 5.834 / t_s), an underdamped step whose overshoot is
e^{−πζ/√(1−ζ²)}, a coupling bump of known height on another channel.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from wbc.log import RunLog
from wbc.report import compute_metrics, find_steps, format_table, smoothed

DT = 0.002
T_END = 4.0
T_S = 0.23  # designed settling time [s]
OMEGA = 5.834 / T_S  # 2 % settling of a critically damped pair


def _log(n_channels: int = 2, *, duration: float = T_END) -> RunLog:
    n = round(duration / DT)
    log = RunLog.allocate(
        n,
        nq=1,
        nv=1,
        nu=1,
        channels=tuple(f"c{i}" for i in range(n_channels)),
        motion_names=("joint",),
        level_names=("contact", "motion"),
        meta={"scenario": "synthetic", "controller": "none", "dt": DT},
    )
    log.t[:] = DT * np.arange(n)
    log.f_desired[:] = -5.0
    return log


def _critically_damped(t: np.ndarray, t0: float, y0: float, y1: float) -> np.ndarray:
    tau = np.clip(t - t0, 0.0, None)
    return y0 + (y1 - y0) * (1.0 - (1.0 + OMEGA * tau) * np.exp(-OMEGA * tau))


def _one_step(log: RunLog, t0: float = 1.0, y1: float = -15.0, ch: int = 0) -> None:
    log.f_desired[log.t >= t0, ch] = y1
    log.f_reading[:, ch] = _critically_damped(log.t, t0, -5.0, y1)
    log.f_measured[:, ch] = log.f_reading[:, ch]
    log.f_true[:, ch] = log.f_reading[:, ch]


def test_find_steps_lists_every_reference_jump_in_time_order():
    log = _log(2)
    log.f_desired[log.t >= 2.0, 0] = -15.0
    log.f_desired[log.t >= 1.0, 1] = -10.0
    log.f_desired[log.t >= 3.0, 1] = -5.0
    steps = find_steps(log)
    assert [(s.channel, s.t, s.before, s.after) for s in steps] == [
        (1, 1.0, -5.0, -10.0),
        (0, 2.0, -5.0, -15.0),
        (1, 3.0, -10.0, -5.0),
    ]
    assert [s.size for s in steps] == [5.0, 10.0, 5.0]
    assert log.f_desired[steps[0].index, 1] == -10.0  # index: the first sample after the jump


def test_settling_overshoot_and_steady_state_of_a_designed_step():
    log = _log(1)
    _one_step(log)
    m = compute_metrics(log, filter_hz=None)
    (step,) = m["channels"]["c0"]["steps"]
    # the first sample inside the 2 % band: t_s rounded up to the sample grid
    assert step["settling_time_s"] == pytest.approx(T_S, abs=DT)
    assert step["settling_band_N"] == pytest.approx(0.2)
    assert step["overshoot_percent"] == 0.0
    assert abs(step["steady_state_error_N"]) < 1e-9
    assert (step["t_s"], step["from_N"], step["to_N"]) == (1.0, -5.0, -15.0)
    # the default 10 Hz zero-phase low-pass keeps a 4 Hz response's settling
    m10 = compute_metrics(log)
    assert m10["channels"]["c0"]["settling_time_max_s"] == pytest.approx(T_S, abs=0.01)


def test_overshoot_of_an_underdamped_step():
    zeta, wn = 0.5, 30.0
    log = _log(1)
    log.f_desired[log.t >= 1.0, 0] = -15.0
    tau = np.clip(log.t - 1.0, 0.0, None)
    wd = wn * math.sqrt(1 - zeta**2)
    unit = 1 - np.exp(-zeta * wn * tau) * (
        np.cos(wd * tau) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * tau)
    )
    log.f_reading[:, 0] = -5.0 - 10.0 * unit
    m = compute_metrics(log, filter_hz=None)
    expected = 100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2))  # 16.3 %
    assert m["channels"]["c0"]["overshoot_max_percent"] == pytest.approx(expected, rel=2e-3)


def test_a_response_that_never_settles_reports_none():
    log = _log(1)
    _one_step(log)
    log.f_reading[log.t >= 1.0, 0] = -10.0  # stuck halfway
    m = compute_metrics(log, filter_hz=None)
    c = m["channels"]["c0"]
    assert c["steps"][0]["settling_time_s"] is None
    assert c["settling_time_max_s"] is None
    assert c["steps"][0]["steady_state_error_N"] == pytest.approx(5.0)
    json.dumps(m)  # None, not inf: metrics.json stays valid JSON


def test_peak_coupling_is_the_other_channels_largest_deviation():
    log = _log(2)
    _one_step(log, ch=0)
    bump = 0.3 * np.sin(np.pi * np.clip((log.t - 1.0) / 0.5, 0.0, 1.0))  # 0.3 N over 0.5 s
    log.f_reading[:, 1] = -5.0 + bump
    m = compute_metrics(log, filter_hz=None)
    c1 = m["channels"]["c1"]
    assert c1["peak_coupling_N"] == pytest.approx(0.3, rel=1e-4)
    assert c1["peak_coupling_percent_of_step"] == pytest.approx(3.0, rel=1e-4)
    assert c1["steps"] == []
    assert m["channels"]["c0"]["peak_coupling_N"] == 0.0  # nothing else stepped


def test_the_band_widens_to_three_times_the_pre_step_jitter():
    rng = np.random.default_rng(1)
    log = _log(1)
    _one_step(log)
    sigma = 0.2  # 3σ = 0.6 N > 2 % of the 10 N step
    log.f_reading[:, 0] += rng.normal(0.0, sigma, log.n)
    m = compute_metrics(log, filter_hz=None)
    band = m["channels"]["c0"]["steps"][0]["settling_band_N"]
    assert band == pytest.approx(3 * sigma, rel=0.15)
    quiet = compute_metrics(_quiet_copy(log), filter_hz=None)
    assert quiet["channels"]["c0"]["steps"][0]["settling_band_N"] == pytest.approx(0.2)


def _quiet_copy(log: RunLog) -> RunLog:
    q = log.truncated(log.n)
    q.f_reading = _critically_damped(log.t, 1.0, -5.0, -15.0)[:, None].copy()
    return q


def test_rms_errors_and_run_figures():
    log = _log(1)
    _one_step(log)
    log.f_measured[:, 0] = log.f_reading[:, 0] + 0.5  # a biased sensor
    log.f_true[:, 0] = log.f_reading[:, 0] - 1.0
    log.motion_error[:, 0] = 1e-3
    log.controller_time_us[:] = np.arange(log.n, dtype=float)
    log.rank_event[::100] = True
    log.saturated[:5] = True
    log.meta.update(real_time_factor=1.6, run_id="abc")
    m = compute_metrics(log, filter_hz=None, transient_s=0.5)
    after = log.t >= 0.5
    e = log.f_reading[after, 0] - log.f_desired[after, 0]
    c = m["channels"]["c0"]
    assert c["rms_error_N"] == pytest.approx(float(np.sqrt(np.mean(e**2))), rel=1e-12)
    assert c["rms_error_measured_N"] == pytest.approx(
        float(np.sqrt(np.mean((e + 0.5) ** 2))), rel=1e-12
    )
    assert c["rms_error_true_normal_N"] == pytest.approx(
        float(np.sqrt(np.mean((e - 1.0) ** 2))), rel=1e-12
    )
    assert m["motion"]["joint"]["rms_error"] == pytest.approx(1e-3)
    assert m["controller_step_median_us"] == pytest.approx(np.median(np.arange(log.n)))
    assert m["controller_step_p99_us"] == pytest.approx(np.percentile(np.arange(log.n), 99))
    assert m["rank_events"] == len(range(0, log.n, 100))
    assert m["saturated_ticks"] == 5
    assert (m["ticks"], m["duration_s"]) == (log.n, pytest.approx(T_END))
    assert (m["real_time_factor"], m["run_id"], m["complete"]) == (1.6, "abc", True)
    assert m["step_metrics_signal"] == "noise-free sensor reading"


def test_format_table_shows_the_figures_and_an_abort():
    log = _log(2)
    _one_step(log)
    log.meta["aborted"] = "UnstableSimulation: diverged"
    m = compute_metrics(log, filter_hz=None)
    assert m["complete"] is False
    text = format_table(m)
    lines = text.splitlines()
    assert lines[0].startswith("scenario synthetic — controller none — 4.00 s simulated")
    # the plant's true normal force first (the headline), then the sensor reading
    true_row, reading_row = (line for line in lines if line.startswith("c0 "))
    c0 = m["channels"]["c0"]
    assert f"{c0['true_force']['settling_time_max_s']:.3f}" in true_row
    assert f"{c0['settling_time_max_s']:.3f}" in reading_row
    assert all("—" in line for line in lines if line.startswith("c1 "))  # no step: no figure
    assert "motion joint" in text
    assert lines[-1] == "ABORTED: UnstableSimulation: diverged"


def test_smoothed_is_a_zero_phase_low_pass():
    t = DT * np.arange(2000)
    slow = np.sin(2 * np.pi * 1.0 * t)
    fast = np.sin(2 * np.pi * 100.0 * t)
    y = np.column_stack((slow + fast, np.full_like(t, -7.0)))
    out = smoothed(y, DT, 10.0)
    mid = slice(200, -200)  # away from the ends
    # |H|² of a forward-backward 2nd-order Butterworth: 1 / (1 + (f/f_c)⁴)
    np.testing.assert_allclose(out[mid, 0], slow[mid] / (1 + 0.1**4), atol=2e-3)
    np.testing.assert_allclose(out[:, 1], -7.0, atol=1e-12)
    assert smoothed(y, DT, None) is y
    np.testing.assert_array_equal(smoothed(y[:10], DT, 10.0), y[:10])  # too short: unchanged
    np.testing.assert_array_equal(smoothed(y, DT, 400.0), y)  # above Nyquist: unchanged
