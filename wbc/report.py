"""Run metrics of docs/design.md §12 from a :class:`wbc.log.RunLog`, and the printed table.

The headline is the force the robot really applies: each channel's ``true_force`` block holds
the step metrics of the plant's true normal force of that contact (``f_true``), smoothed by a
centred mean of ``true_window`` samples (50 = 0.1 s, which removes the stick-slip jitter but not a
step response): settling in a 5 % band of the step, overshoot, the steady-state error of every
constant-force segment (mean over its second half) and the peak coupling while another channel
steps.

Beside it, under the keys the metrics have always had, the same on each channel's noise-free
sensor reading (``f_reading``): the quantity a force controller regulates when it reads its
channel directly, without the sensor noise of σ ≈ 0.8 N (0.6 N²) that would swamp a 1 % coupling
figure. With a wrist sensor that only sums the forces of two tool tips the two differ by the
friction of the other tip; with a six-axis sensor resolved per contact they agree. The RMS errors
of the measured force and of the true normal force are reported too.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from wbc.log import RunLog
from wbc.metrics import overshoot_percent, settling_time

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Step:
    """A jump of one channel's force reference."""

    channel: int
    index: int
    t: float
    before: float
    after: float

    @property
    def size(self) -> float:
        """Step size |after − before| [N]."""
        return abs(self.after - self.before)


def find_steps(log: RunLog, min_size: float = 1e-6) -> list[Step]:
    """All reference jumps, in time order (a contact switch's force ramp is not a jump)."""
    steps = []
    ramps = log.meta.get("switch_ramps_s") or []
    for i in range(len(log.channels)):
        d = np.diff(log.f_desired[:, i])
        for k in np.flatnonzero(np.abs(d) > min_size):
            if any(a <= log.t[k + 1] <= b for a, b in ramps):
                continue
            steps.append(
                Step(
                    i,
                    int(k + 1),
                    float(log.t[k + 1]),
                    float(log.f_desired[k, i]),
                    float(log.f_desired[k + 1, i]),
                )
            )
    return sorted(steps, key=lambda s: (s.t, s.channel))


def _finite(x: float) -> float | None:
    return None if not math.isfinite(x) else float(x)


def smoothed(y: Array, dt: float, cutoff_hz: float | None) -> Array:
    """Zero-phase 2nd-order Butterworth low-pass of the columns of ``y`` (None: unchanged).

    What ``scipy.signal.filtfilt(*butter(2, cutoff / nyquist), y, axis=0, padlen=9)`` returns
    (odd extension at both ends, each pass started from the filter's steady state), written
    out: importing scipy.signal costs more than a second of every ``wbc run``.
    """
    if cutoff_hz is None or len(y) < 16:
        return y
    nyquist = 0.5 / dt
    if not 0 < cutoff_hz < nyquist:
        return y
    b, a = _butter2(cutoff_hz / nyquist)
    y = np.asarray(y, dtype=float)
    pad = min(len(y) - 1, 3 * max(len(a), len(b)))
    ext = np.concatenate((2.0 * y[:1] - y[pad:0:-1], y, 2.0 * y[-1:] - y[-2 : -(pad + 2) : -1]))
    columns = ext.reshape(len(ext), -1).T.tolist()
    out = np.empty((len(ext), len(columns)))
    for j, x in enumerate(columns):
        forward = _lfilter2(b, a, x)
        out[:, j] = _lfilter2(b, a, forward[::-1])[::-1]
    return out[pad:-pad].reshape(y.shape)


def _butter2(wn: float) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """(b, a) of the digital 2nd-order Butterworth low-pass at ``wn`` × Nyquist, a[0] = 1.

    The analog prototype at the prewarped cut-off K = tan(π wn / 2) through the bilinear
    transform: H(z) = K² (1 + z⁻¹)² / ((1 + √2 K + K²) + 2 (K² − 1) z⁻¹ + (1 − √2 K + K²) z⁻²).
    """
    K = math.tan(0.5 * math.pi * wn)
    r2K, K2 = math.sqrt(2.0) * K, K * K
    norm = 1.0 / (1.0 + r2K + K2)
    b0 = K2 * norm
    return (b0, 2.0 * b0, b0), (1.0, 2.0 * (K2 - 1.0) * norm, (1.0 - r2K + K2) * norm)


def _lfilter2(b: tuple[float, ...], a: tuple[float, ...], x: list[float]) -> list[float]:
    """Direct form II transposed of a 2nd-order filter, started at the steady state of x[0].

    The initial state is scipy's ``lfilter_zi(b, a) * x[0]`` (the state a constant input
    x[0] would have settled to).
    """
    b0, b1, b2 = b
    _, a1, a2 = a
    # the steady state z = A z + B, A = companion(a)ᵀ, B = b[1:] − a[1:] b0
    B0, B1 = b1 - a1 * b0, b2 - a2 * b0
    zi0 = (B0 + B1) / (1.0 + a1 + a2)
    zi1 = B1 - a2 * zi0
    z0, z1 = zi0 * x[0], zi1 * x[0]
    out = [0.0] * len(x)
    for n, xn in enumerate(x):
        yn = z0 + b0 * xn
        z0 = z1 + xn * b1 - yn * a1
        z1 = xn * b2 - yn * a2
        out[n] = yn
    return out


def centred_mean(y: Array, window: int) -> Array:
    """Centred moving mean of the columns of ``y`` over ``window`` samples (shorter at the ends)."""
    y = np.asarray(y, dtype=float)
    if window <= 1 or len(y) == 0:
        return y
    c = np.concatenate((np.zeros((1, y.shape[1])), np.cumsum(y, axis=0)))
    n = len(y)
    lo = np.clip(np.arange(n) - window // 2, 0, n)
    hi = np.clip(np.arange(n) - window // 2 + window, 0, n)
    return (c[hi] - c[lo]) / (hi - lo)[:, None]


def true_force_metrics(
    log: RunLog,
    steps: list[Step],
    *,
    transient_s: float = 0.5,
    band: float = 0.05,
    window: int = 50,
    coupling_window_s: float = 1.0,
    step_window_s: float = 1.5,
) -> dict[str, dict]:
    """Step metrics on the plant's true normal force of each channel (module docstring).

    Args:
        log: the run.
        steps: its reference steps (:func:`find_steps`).
        transient_s: segments ending before this time are skipped [s].
        band: settling band as a fraction of the step size (5 %).
        window: samples of the centred mean.
        coupling_window_s: how long after another channel's step its effect is looked for [s].
        step_window_s: a step's response is judged until the next step of any channel, at most
            this long after it [s].
    """
    t = log.t
    n = log.n
    out: dict[str, dict] = {}
    if n == 0:
        return out
    f = centred_mean(log.f_true, window)
    step_times = sorted({s.t for s in steps})
    dt = float(log.meta.get("dt", t[1] - t[0] if n > 1 else 0.002))
    t_end_run = float(t[-1]) + dt
    guard = 0.5 * window * dt  # the centred mean lets the next step leak this far back
    for i, name in enumerate(log.channels):
        own = [s for s in steps if s.channel == i]
        rows = []
        for s in own:
            later = [x for x in step_times if x > s.t]
            t_end = min(later[0] - guard if later else t_end_run, s.t + step_window_s)
            sel = (t >= s.t) & (t < t_end)
            ts = settling_time(t[sel], f[sel, i], s.t, s.before, s.after, band=band)
            ov = overshoot_percent(t[sel], f[sel, i], s.t, s.before, s.after)
            rows.append(
                {
                    "t_s": s.t,
                    "from_N": s.before,
                    "to_N": s.after,
                    "settling_time_s": _finite(ts),
                    "overshoot_percent": _finite(ov),
                }
            )
        # constant segments of this channel's reference: the second half of each
        bounds = [0.0, *[s.t for s in own], t_end_run]
        segments = []
        for a, b in itertools.pairwise(bounds):
            if b <= transient_s:
                continue
            a = max(a, transient_s)
            sel = (t >= 0.5 * (a + b)) & (t < b)
            if not sel.any():
                continue
            err = float(np.mean(log.f_true[sel, i] - log.f_desired[sel, i]))
            segments.append({"from_s": a, "to_s": b, "steady_state_error_N": err})
        coupling = coupling_pct = 0.0
        for s in steps:
            if s.channel == i or any(o.t == s.t for o in own):
                continue
            later = [x for x in step_times if x > s.t]
            t_end = min(later[0] - guard if later else t_end_run, s.t + coupling_window_s)
            pre = (t >= s.t - guard - 0.05) & (t < s.t - guard)
            win = (t >= s.t) & (t < t_end)
            if not (pre.any() and win.any()):
                continue
            dev = float(np.max(np.abs(f[win, i] - np.mean(f[pre, i]))))
            if dev > coupling:
                coupling, coupling_pct = dev, 100.0 * dev / s.size
        settle = [r["settling_time_s"] for r in rows]
        out[name] = {
            "steps": rows,
            "segments": segments,
            "settling_time_max_s": None if not settle or None in settle else max(settle),
            "overshoot_max_percent": max(
                (r["overshoot_percent"] or 0.0 for r in rows), default=None
            ),
            "steady_state_error_max_N": max(
                (abs(g["steady_state_error_N"]) for g in segments), default=None
            ),
            "peak_coupling_N": coupling,
            "peak_coupling_percent_of_step": coupling_pct,
        }
    return out


def compute_metrics(
    log: RunLog,
    *,
    transient_s: float = 0.5,
    band: float = 0.02,
    filter_hz: float | None = 10.0,
    step_window_s: float = 1.5,
    true_band: float = 0.05,
    true_window: int = 50,
) -> dict:
    """Metrics of docs/design.md §12 (units in every key).

    Step metrics (settling, overshoot, steady-state error, coupling) are taken on the noise-free
    sensor reading low-passed at ``filter_hz`` (zero phase): the force loops are designed for
    ω_n ≈ 25 rad/s (4 Hz), so a 10 Hz filter keeps their response and removes the jitter that
    white sensor noise drives through them, which is not a step response. RMS errors use the
    unfiltered signals.

    Args:
        log: the run.
        transient_s: initial time excluded from RMS errors (the first contact is made there) [s].
        band: settling band as a fraction of the step size (2 %).
        filter_hz: cutoff of the step-metrics low-pass [Hz]; None uses the raw reading.
        step_window_s: a step's response is judged until the next step of any channel, at most
            this long after it [s].
        true_band: settling band of the true-force metrics, fraction of the step size (5 %).
        true_window: samples of the true force's centred mean.

    The true-force metrics are each channel's ``true_force`` entry (:func:`true_force_metrics`);
    every other key keeps its meaning: the noise-free sensor reading.
    """
    t = log.t
    n = log.n
    dt = float(log.meta.get("dt", t[1] - t[0] if n > 1 else 0.002))
    steps = find_steps(log)
    step_times = sorted({s.t for s in steps})
    t_end_run = float(t[-1]) + dt if n else 0.0
    channels: dict[str, Any] = {}
    true = true_force_metrics(
        log,
        steps,
        transient_s=transient_s,
        band=true_band,
        window=true_window,
        step_window_s=step_window_s,
    )
    after = t >= transient_s
    reading = smoothed(log.f_reading, dt, filter_hz)
    guard = 0.5 / filter_hz if filter_hz else 0.0
    for i, name in enumerate(log.channels):
        f = reading[:, i]
        own = [s for s in steps if s.channel == i]
        step_rows = []
        for s in own:
            later = [x for x in step_times if x > s.t]
            # the zero-phase filter lets the next step leak ~1/(2 f_c) back in time: stop short
            t_end = min(later[0] - guard if later else t_end_run, s.t + step_window_s)
            # the band is 2 % of the step, or three times the noise-driven jitter of this
            # channel before the step when that is larger (a band inside the jitter is never met)
            earlier = [x for x in step_times if x < s.t]
            quiet_from = max(s.t - 0.5, earlier[-1] + 0.4 if earlier else transient_s)
            quiet = (t >= quiet_from) & (t < s.t - guard)
            jitter = float(np.std(f[quiet] - log.f_desired[quiet, i])) if quiet.sum() > 10 else 0.0
            tol = max(band * s.size, 3.0 * jitter)
            ts = settling_time(t, f, s.t, s.before, s.after, band=tol / s.size, t_end=t_end)
            ov = overshoot_percent(t, f, s.t, s.before, s.after, t_end=t_end)
            win = (t >= s.t + 0.8 * (t_end - s.t)) & (t < t_end)
            sse = float(np.mean(f[win] - s.after)) if win.any() else float("nan")
            step_rows.append(
                {
                    "t_s": s.t,
                    "from_N": s.before,
                    "to_N": s.after,
                    "settling_time_s": _finite(ts),
                    "settling_band_N": tol,
                    "overshoot_percent": _finite(ov),
                    "steady_state_error_N": _finite(sse),
                }
            )
        coupling = 0.0
        coupling_pct = 0.0
        for s in steps:
            if s.channel == i:
                continue
            later = [x for x in step_times if x > s.t]
            t_end = min(later[0] - guard if later else t_end_run, s.t + 1.0)
            if any(o.t == s.t for o in own):
                continue  # both stepped together: no coupling figure for this one
            pre = (t >= s.t - 0.05) & (t < s.t)
            win = (t >= s.t) & (t < t_end)
            if not (pre.any() and win.any()):
                continue
            dev = float(np.max(np.abs(f[win] - np.mean(f[pre]))))
            if dev > coupling:
                coupling = dev
                coupling_pct = 100.0 * dev / s.size
        e_true = log.f_reading[after, i] - log.f_desired[after, i]
        e_meas = log.f_measured[after, i] - log.f_desired[after, i]
        e_normal = log.f_true[after, i] - log.f_desired[after, i]
        settle = [r["settling_time_s"] for r in step_rows]
        channels[name] = {
            "steps": step_rows,
            "settling_time_max_s": None if not settle or None in settle else max(settle),
            "overshoot_max_percent": max(
                (r["overshoot_percent"] or 0.0 for r in step_rows), default=None
            ),
            "steady_state_error_max_N": max(
                (abs(r["steady_state_error_N"] or 0.0) for r in step_rows), default=None
            ),
            "rms_error_N": float(np.sqrt(np.mean(e_true**2))) if e_true.size else None,
            "rms_error_measured_N": float(np.sqrt(np.mean(e_meas**2))) if e_meas.size else None,
            "rms_error_true_normal_N": (
                float(np.sqrt(np.mean(e_normal**2))) if e_normal.size else None
            ),
            "peak_coupling_N": coupling,
            "peak_coupling_percent_of_step": coupling_pct,
            "contact_lost_ticks": int(log.contact_lost[after, i].sum()),
            "true_force": true[name],
        }
    motion = {
        name: {
            "rms_error": (
                float(np.sqrt(np.mean(log.motion_error[after, j] ** 2))) if after.any() else None
            )
        }
        for j, name in enumerate(log.motion_names)
    }
    ctrl_us = log.controller_time_us
    return {
        "scenario": log.meta.get("scenario"),
        "controller": log.meta.get("controller"),
        "duration_s": float(n * dt),
        "aborted": log.meta.get("aborted"),
        "complete": not log.meta.get("aborted"),
        "ticks": n,
        "run_id": log.meta.get("run_id"),
        "step_metrics_signal": (
            "noise-free sensor reading"
            + (f", zero-phase low-pass {filter_hz:g} Hz" if filter_hz is not None else "")
        ),
        "true_force_signal": (
            f"plant's true normal force, centred mean of {true_window} samples, "
            f"{100 * true_band:g} % settling band"
        ),
        "true_force_steps_settled": sum(
            r["settling_time_s"] is not None for c in true.values() for r in c["steps"]
        ),
        "steps": len(steps),
        "channels": channels,
        "motion": motion,
        "controller_step_median_us": float(np.median(ctrl_us)) if n else None,
        "controller_step_p99_us": float(np.percentile(ctrl_us, 99)) if n else None,
        "real_time_factor": log.meta.get("real_time_factor"),
        "rank_events": int(log.rank_event.sum()),
        "fusion_fit": log.meta.get("fusion_fit"),
        "wrench_fit": log.meta.get("wrench_fit"),
        "saturated_ticks": int(log.saturated.sum()),
    }


def format_table(metrics: dict) -> str:
    """A plain-text table of the metrics a person reads first: true force, then the reading."""
    head = (
        f"{'channel':<14}{'settle max [s]':>15}{'overshoot [%]':>15}{'ss err [N]':>12}"
        f"{'rms [N]':>10}{'coupling [N]':>14}{'coupling [%]':>14}"
    )

    def fmt(x: Any, spec: str) -> str:
        return "—" if x is None else format(x, spec)

    lines = [
        f"scenario {metrics['scenario']} — controller {metrics['controller']} — "
        f"{metrics['duration_s']:.2f} s simulated",
    ]
    if any("true_force" in c for c in metrics["channels"].values()):
        lines += [
            f"true normal force ({metrics.get('true_force_signal', '')}): "
            f"{metrics.get('true_force_steps_settled')} of {metrics.get('steps')} steps settle",
            head,
            "-" * len(head),
        ]
        for name, c in metrics["channels"].items():
            tf = c["true_force"]
            lines.append(
                f"{name:<14}{fmt(tf['settling_time_max_s'], '.3f'):>15}"
                f"{fmt(tf['overshoot_max_percent'], '.1f'):>15}"
                f"{fmt(tf['steady_state_error_max_N'], '.3f'):>12}"
                f"{fmt(c['rms_error_true_normal_N'], '.3f'):>10}"
                f"{fmt(tf['peak_coupling_N'], '.3f'):>14}"
                f"{fmt(tf['peak_coupling_percent_of_step'], '.1f'):>14}"
            )
    lines += [f"sensor reading ({metrics.get('step_metrics_signal', '')})", head, "-" * len(head)]
    for name, c in metrics["channels"].items():
        lines.append(
            f"{name:<14}{fmt(c['settling_time_max_s'], '.3f'):>15}"
            f"{fmt(c['overshoot_max_percent'], '.1f'):>15}"
            f"{fmt(c['steady_state_error_max_N'], '.3f'):>12}{fmt(c['rms_error_N'], '.3f'):>10}"
            f"{fmt(c['peak_coupling_N'], '.3f'):>14}"
            f"{fmt(c['peak_coupling_percent_of_step'], '.1f'):>14}"
        )
    for name, mo in metrics["motion"].items():
        lines.append(f"motion {name:<28} rms error {fmt(mo['rms_error'], '.2e')}")
    rtf = metrics["real_time_factor"]
    lines.append(
        f"controller step: median {fmt(metrics['controller_step_median_us'], '.0f')} µs, "
        f"p99 {fmt(metrics['controller_step_p99_us'], '.0f')} µs; real-time factor "
        f"{fmt(rtf, '.2f')}; rank events {metrics['rank_events']}; "
        f"saturated ticks {metrics['saturated_ticks']}"
    )
    for name, fit in (metrics.get("fusion_fit") or {}).items():
        mates = [f"{mate} {mu:.2f}" for mate, mu in fit["friction"].items()]
        lines.append(
            f"fusion {name:<12} fitted k {fit['stiffness_N_per_m']:.0f} N/m, "
            f"c {fit['damping_N_s_per_m']:.0f} N·s/m, offset {fit['offset_N']:+.2f} N"
            + (f", friction μ of {', '.join(mates)}" if mates else "")
        )
    for name, fit in (metrics.get("wrench_fit") or {}).items():
        lines.append(
            f"wrench {name:<12} fitted k {fit['stiffness_N_per_m']:.0f} N/m, "
            f"c {fit['damping_N_s_per_m']:.0f} N·s/m (contact-force estimator)"
        )
    if metrics.get("aborted"):
        lines.append(f"ABORTED: {metrics['aborted']}")
    return "\n".join(lines)
