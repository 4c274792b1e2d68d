r"""Per-tick time of the analytic and the hierarchical QP controller on the PUMA560 setups.

A tick is everything a controller step costs from a new state: the kinematics snapshot
(pinocchio), stacking contacts and tasks, building the problem, and the solve. Controllers run
interleaved on the same state sequence (PERF lesson 5: compare within one run, report medians with
p10/p99 and same-run ratios). The state follows a small smooth trajectory around the scenario's
initial pose, so warm starts see realistic tick-to-tick changes.

Variants: ``analytic``; ``hqp`` (proxsuite, warm-started, every level a QP — the default);
``hqp_cold`` (no warm start); ``hqp_avx_reset`` / ``hqp_no_avx_reset`` (with / without the
64-element numpy op after each proxsuite solve, PERF lesson 2; ``hqp`` decides from the CPU
flags); ``hqp_closed_form`` (levels without active inequalities in closed form); ``hqp_daqp``.
Column "kin. after" times one more kinematics snapshot right after the solve, before anything
else runs: it shows the AVX-512 slowdown where it exists; "solve" is the controller call alone.

Run (one core, BLAS threads = 1, as in PERF.md)::

    OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 taskset -c 1 \\
        .venv/bin/python benchmarks/controller_tick.py --ticks 3000

"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Sequence

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

from wbc.controllers.analytic import AnalyticController
from wbc.problem import build_problem, stack_contacts, stack_tasks
from wbc.qp import HierarchicalQPController, ProxQPBackend
from wbc.scenario import build_scenario

SETUPS = {
    "two_contacts": "puma560_two_contacts",
    "three_contacts": "puma560_three_contacts_static",
}
TARGET_US = {"analytic": 40.0, "hqp": 150.0}  # three-contact targets of issue 4


def _controllers(scn) -> dict[str, object]:
    robot = scn.robot
    spec = scn.spec.controller
    hqp = build_scenario(scn.loaded, controller="hqp").controller
    kw = dict(
        contact_rank=hqp.contact_rank,
        motion_rank=hqp.motion_rank,
        torque_limits=hqp.tau_max if spec.torque_limits else False,
        joint_limit_horizon=hqp.joint_limit_horizon,
    )
    return {
        "analytic": AnalyticController(
            robot, contact_rank=hqp.contact_rank, motion_rank=hqp.motion_rank
        ),
        "hqp": HierarchicalQPController(robot, **kw),
        "hqp_cold": HierarchicalQPController(robot, warm_start=False, **kw),
        "hqp_avx_reset": HierarchicalQPController(
            robot, backend=ProxQPBackend(avx_reset=True), **kw
        ),
        "hqp_no_avx_reset": HierarchicalQPController(
            robot, backend=ProxQPBackend(avx_reset=False), **kw
        ),
        "hqp_closed_form": HierarchicalQPController(robot, closed_form=True, **kw),
        "hqp_daqp": HierarchicalQPController(robot, backend="daqp", **kw),
    }


def _states(q0: np.ndarray, n: int, dt: float) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(0)
    amp = 0.02 * rng.uniform(0.5, 1.0, q0.size)
    w = 2 * np.pi * rng.uniform(0.3, 1.0, q0.size)
    t = np.arange(n) * dt
    return [(q0 + amp * np.sin(w * tk), amp * w * np.cos(w * tk)) for tk in t]


def run_setup(name: str, ticks: int) -> dict[str, dict[str, float]]:
    """Interleaved per-tick timings [µs] of every variant on one setup."""
    scn = build_scenario(SETUPS[name], controller="analytic")
    robot = scn.robot
    contacts = [ch.contact for ch in scn.channels]
    tasks = scn.tasks
    kin0 = robot.kinematics(scn.q0, np.zeros(robot.nv))
    for task in tasks:
        task.reset(kin0)
    ctrls = _controllers(scn)
    names = list(ctrls)
    m = sum(c.n_rows for c in contacts)
    f_star_c = np.zeros(m)
    f_hat = np.full(m, -5.0)
    dt = 1.0 / scn.spec.control_rate
    states = _states(scn.q0, ticks, dt)
    tick_us = {k: np.empty(ticks) for k in names}
    kin_us = {k: np.empty(ticks) for k in names}
    post_us = {k: np.empty(ticks) for k in names}
    solve_us = {k: np.empty(ticks) for k in names}
    buf = np.zeros(64)
    for i, (q, v) in enumerate(states):
        order = names[i % len(names) :] + names[: i % len(names)]
        for k in order:
            t0 = time.perf_counter()
            kin = robot.kinematics(q, v)
            t1 = time.perf_counter()
            problem = build_problem(
                kin, stack_contacts(contacts, kin), stack_tasks(tasks, kin, i * dt), f_star_c, f_hat
            )
            t15 = time.perf_counter()
            ctrls[k].solve(problem)
            t2 = time.perf_counter()
            solve_us[k][i] = (t2 - t15) * 1e6
            robot.kinematics(q, v)
            t3 = time.perf_counter()
            tick_us[k][i] = (t2 - t0) * 1e6
            kin_us[k][i] = (t1 - t0) * 1e6
            post_us[k][i] = (t3 - t2) * 1e6
            np.multiply(buf, 0.0, out=buf)  # the next variant starts without AVX after-effects
    # warm-up ticks excluded
    skip = min(100, ticks // 10)
    out: dict[str, dict[str, float]] = {}
    for k in names:
        x = tick_us[k][skip:]
        kx = kin_us[k][skip:]
        out[k] = {
            "median_us": float(np.median(x)),
            "p10_us": float(np.percentile(x, 10)),
            "p99_us": float(np.percentile(x, 99)),
            "solve_median_us": float(np.median(solve_us[k][skip:])),
            "kinematics_median_us": float(np.median(kx)),
            "kinematics_after_solve_median_us": float(np.median(post_us[k][skip:])),
        }
    # same-run ratios: per-tick ratio to the analytic tick of the same state, then its median
    for k in names:
        r = tick_us[k][skip:] / tick_us["analytic"][skip:]
        out[k]["ratio_to_analytic_median"] = float(np.median(r))
    return out


def _calibration() -> dict[str, float]:
    """Machine speed anchors: a 6×6 matmul and pinocchio's CRBA on the PUMA560 [µs]."""
    import pinocchio as pin

    from wbc.robots import load

    robot = load("puma560")
    data = robot.model.createData()
    q = robot.pose("three_contacts")
    M = np.random.default_rng(0).normal(size=(6, 6))
    out = {}
    for label, fn in (
        ("matmul_6x6", lambda: M @ M),
        ("crba", lambda: pin.crba(robot.model, data, q)),
    ):
        fn()
        t0 = time.perf_counter()
        for _ in range(20000):
            fn()
        out[label] = (time.perf_counter() - t0) / 20000 * 1e6
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark and print a table (and optionally write JSON)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=3000)
    ap.add_argument("--setups", nargs="*", default=list(SETUPS), choices=list(SETUPS))
    ap.add_argument("--json", type=str, default=None, help="write results to this file")
    args = ap.parse_args(argv)
    results: dict[str, object] = {"calibration_us": _calibration()}
    print(
        "calibration (compare with PERF.md): "
        + ", ".join(f"{k} {v:.2f} µs" for k, v in results["calibration_us"].items())
    )
    for name in args.setups:
        res = run_setup(name, args.ticks)
        results[name] = res
        print(f"\n{name} ({args.ticks} ticks, interleaved)")
        print(
            f"{'variant':<18}{'median [µs]':>13}{'p10 [µs]':>11}{'p99 [µs]':>11}{'solve':>8}"
            f"{'kin. [µs]':>11}{'kin. after':>12}{'ratio':>8}"
        )
        for k, r in res.items():
            print(
                f"{k:<18}{r['median_us']:>13.1f}{r['p10_us']:>11.1f}{r['p99_us']:>11.1f}"
                f"{r['solve_median_us']:>8.1f}"
                f"{r['kinematics_median_us']:>11.1f}{r['kinematics_after_solve_median_us']:>12.1f}"
                f"{r['ratio_to_analytic_median']:>8.2f}"
            )
        if name == "three_contacts":
            for k, target in TARGET_US.items():
                ok = "meets" if res[k]["median_us"] <= target else "misses"
                print(f"target {k} ≤ {target:.0f} µs median: {ok} ({res[k]['median_us']:.1f} µs)")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
