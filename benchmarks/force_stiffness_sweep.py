"""Sweep the contact-stiffness mismatch for the per-contact force controllers (docs/design.md §10).

Each controller is designed for the model stiffness k̂_s and run on the exact ZOH discretisation
of f̈ = k_s (f* + d) at T = 2 ms with true k_s = ratio · k̂_s, for a 0 → −10 N press at 0.1 s,
optionally with a constant input disturbance d [m/s²] (present from t = 0) and white force-sensor
noise of variance σ² [N²]. Prints settling time (2 % band of the step, on the true force),
overshoot, steady-state error (mean of the last 0.2 s), the RMS error of the last 0.5 s, a
stability verdict (finite and the last 0.5 s within 0.1·|step| + 8σ peak to peak) and the median
controller update time. With noise, settling and overshoot see the noise-driven force too (use
``--band 0.05``).

    python benchmarks/force_stiffness_sweep.py                    # d = 0.5 m/s², no noise
    python benchmarks/force_stiffness_sweep.py --noise 0.6        # with sensor noise
    python benchmarks/force_stiffness_sweep.py --disturbance 0 --ratios 0.5 1 3
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Sequence

import numpy as np

from wbc.force_control import (
    AOBDesign,
    ForceControllerDesign,
    PIDesign,
    StateFeedbackDesign,
    make_force_controller,
)
from wbc.metrics import overshoot_percent, settling_time, steady_state_error

DESIGNS: dict[str, ForceControllerDesign] = {
    # contact-loss handling is off: the swept plant is a bilateral linear spring starting at 0 N
    "PI": PIDesign(contact_loss=None),
    "state feedback": StateFeedbackDesign(contact_loss=None),
    "AOB": AOBDesign(contact_loss=None),
}


def run(
    name: str,
    ratio: float,
    *,
    k_model: float,
    T: float,
    duration: float,
    disturbance: float,
    noise: float,
    f_step: float,
    t_step: float,
    seed: int,
    band: float = 0.02,
) -> dict[str, float | str | bool]:
    """Simulate one controller at one stiffness ratio and return its metrics."""
    ctrl = make_force_controller(DESIGNS[name], T, k_model)
    k_true = ratio * k_model
    Phi = np.array([[1.0, T], [0.0, 1.0]])
    Gam = k_true * np.array([T * T / 2.0, T])
    rng = np.random.default_rng(seed)
    n = round(duration / T)
    t = np.arange(n) * T
    f = np.zeros(n)
    x = np.zeros(2)
    sd = math.sqrt(noise)
    elapsed = np.zeros(n)
    for k in range(n):
        if not np.all(np.isfinite(x)) or abs(x[0]) > 1e6:
            f[k:] = np.nan
            break
        y = x[0] + (sd * rng.standard_normal() if noise > 0.0 else 0.0)
        ref = f_step if t[k] >= t_step else 0.0
        t0 = time.perf_counter()
        u = ctrl.update(y, ref, x[1] / k_true)
        elapsed[k] = time.perf_counter() - t0
        f[k] = x[0]
        x = Phi @ x + Gam * (u + disturbance)
    finite = bool(np.all(np.isfinite(f)))
    tail = t > duration - 0.5
    # stable: finite, and the last 0.5 s stay in a band set by the step size and the noise level
    stable = finite and float(np.ptp(f[tail])) < 0.1 * abs(f_step) + 8.0 * sd
    rms = math.sqrt(float(np.mean((f[tail] - f_step) ** 2))) if finite else math.inf
    return {
        "controller": name,
        "ratio": ratio,
        "t_s": settling_time(t, f, t_step, 0.0, f_step, band) if finite else math.inf,
        "overshoot": overshoot_percent(t, f, t_step, 0.0, f_step) if finite else math.inf,
        "e_ss": steady_state_error(t, f, f_step, 0.2) if finite else math.nan,
        "stable": stable,
        "rms": rms,
        "update_us": float(np.median(elapsed[elapsed > 0.0])) * 1e6,
    }


def main(argv: Sequence[str] | None = None) -> int:
    """Run the sweep and print the table; returns the process exit code."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--ratios", type=float, nargs="+", default=[0.5, 0.75, 1.0, 1.5, 2.0, 3.0])
    p.add_argument("--controllers", nargs="+", default=list(DESIGNS), choices=list(DESIGNS))
    p.add_argument("--k-model", type=float, default=6000.0, help="model stiffness k̂_s [N/m]")
    p.add_argument("--period", type=float, default=0.002, help="servo period T [s]")
    p.add_argument("--duration", type=float, default=2.0, help="[s]")
    p.add_argument("--disturbance", type=float, default=0.5, help="input disturbance d [m/s²]")
    p.add_argument("--noise", type=float, default=0.0, help="sensor noise variance σ² [N²]")
    p.add_argument("--step", type=float, default=-10.0, help="force step [N] (press < 0)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--band", type=float, default=0.02, help="settling band, fraction of the step")
    args = p.parse_args(argv)

    print(
        f"k̂_s = {args.k_model:g} N/m, T = {args.period * 1e3:g} ms, step 0 → {args.step:g} N "
        f"at 0.1 s, input disturbance {args.disturbance:g} m/s², noise σ² = {args.noise:g} N²"
    )
    header = (
        f"{'k_s/k̂_s':>8}  {'controller':<15} {'settling [s]':>12} {'overshoot [%]':>13} "
        f"{'ss error [N]':>12} {'rms 0.5 s [N]':>13}  {'stable':<6} {'update [µs]':>11}"
    )
    print(header)
    print("-" * len(header))
    for ratio in args.ratios:
        for name in args.controllers:
            r = run(
                name,
                ratio,
                k_model=args.k_model,
                T=args.period,
                duration=args.duration,
                disturbance=args.disturbance,
                noise=args.noise,
                f_step=args.step,
                t_step=0.1,
                seed=args.seed,
                band=args.band,
            )
            ts = "never" if math.isinf(r["t_s"]) else f"{r['t_s']:.3f}"  # type: ignore[arg-type]
            print(
                f"{ratio:>8g}  {name:<15} {ts:>12} {r['overshoot']:>13.2f} {r['e_ss']:>12.4f} "
                f"{r['rms']:>13.3f}  "
                f"{'yes' if r['stable'] else 'NO':<6} {r['update_us']:>11.1f}"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
