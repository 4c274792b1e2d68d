"""Cost of the contact-force estimator's update, on inputs recorded from a bundled scenario.

Runs ``--scenario`` (default the PUMA560 three-contact moving case) for ``--duration`` simulated
seconds, records every call the loop makes of the estimator (:meth:`ContactForceEstimator.update`
or :meth:`~ContactForceEstimator.update_normals`, one per six-axis sensor and tick), then replays
each estimator's sequence through ``update`` from a reset, ``--repeats`` times, and prints the
median µs per update. ``--compare REV`` loads the estimator of a git revision beside the working
tree's; ``--reference`` runs the working tree's plain-Python reference path beside its compiled
kernel (:mod:`wbc.force_control.kernels`). Both replay on the same recorded inputs, interleaved
sequence by sequence, and print the largest difference of any output (forces, covariance,
normal force and its variance, friction, fitted parameters) and the same-run ratio of the medians.

    python benchmarks/wrench_estimation.py
    python benchmarks/wrench_estimation.py --compare int --repeats 5
    python benchmarks/wrench_estimation.py --reference --duration 8.6
    python benchmarks/wrench_estimation.py --loop --duration 8.6

``--loop`` instead times, inside one closed-loop run, the per-tick work of the force loop on the
controller side: the contact trackers, ``Simulation._resolve_contacts`` (the six-axis
estimators and the friction torque), ``Simulation._fuse`` and the force controllers' ``update``,
``status`` and ``set_saturated``; it prints the median and the mean µs per tick of each (the
mean includes the preemptions of a loaded machine) and the sum of the medians.
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from wbc.config import load_scenario
from wbc.force_control import wrench_estimation
from wbc.scenario import build_scenario
from wbc.simulation import Simulation

ROOT = Path(__file__).resolve().parents[1]


def record(scenario: str, duration: float, controller: str | None) -> list[dict[str, Any]]:
    """The estimators of a short run and the arguments of each of their updates, in order."""
    calls: dict[int, dict[str, Any]] = {}
    cls = wrench_estimation.ContactForceEstimator
    originals = {name: getattr(cls, name) for name in ("update", "update_normals", "update_packed")}
    inside: list[bool] = []  # update_normals of the reference path calls update: count it once

    def spying(name):
        def spy(self, *args, **kwargs):
            if not inside:
                entry = calls.setdefault(
                    id(self),
                    {"design": self.design, "T": self.T, "k_hat": self.k_hat.copy(), "calls": []},
                )
                # update_packed: the same arguments, unpacked
                given = _unpack(args[0], self.k) if name == "update_packed" else args
                entry["calls"].append(
                    tuple(
                        np.array(a, dtype=np.float64, copy=True) if a is not None else None
                        for a in given
                    )
                )
            inside.append(True)
            try:
                return originals[name](self, *args, **kwargs)
            finally:
                inside.pop()

        return spy

    sim = Simulation(build_scenario(load_scenario(scenario), controller=controller))
    for name in originals:
        setattr(cls, name, spying(name))
    try:
        sim.run(duration)
    finally:
        for name, fn in originals.items():
            setattr(cls, name, fn)
    return list(calls.values())


def _unpack(values: list[float], k: int) -> tuple[Any, ...]:
    """The arguments of ``update`` from the flat list of ``update_packed``."""
    v = np.asarray(values, dtype=np.float64)
    at = 24 + 6 * k
    velocities = v[at + 2 * k : at + 5 * k].reshape(k, 3) if values[-1] != 0.0 else None
    return (
        v[:6],
        v[6:12],
        v[12:21].reshape(3, 3),
        v[21:24],
        v[24 : 24 + 3 * k].reshape(k, 3),
        v[24 + 3 * k : at].reshape(k, 3),
        v[at : at + k],
        v[at + k : at + 2 * k],
        velocities,
    )


def load_revision(rev: str):
    """The wrench_estimation module of git revision ``rev``, imported under another name."""
    text = subprocess.run(
        ["git", "show", f"{rev}:wbc/force_control/wrench_estimation.py"],
        cwd=ROOT,
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    path = Path(tempfile.mkdtemp()) / "wrench_estimation_ref.py"
    path.write_text(text)
    spec = importlib.util.spec_from_file_location("wrench_estimation_ref", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules["wrench_estimation_ref"] = module
    spec.loader.exec_module(module)
    return module


def replay(
    module, entry: dict[str, Any], compiled: bool | None = None
) -> tuple[list[float], list[Any]]:
    """Per-update times [µs] and estimates of one estimator's recorded sequence, from a reset.

    ``compiled``: the working tree's kernel (True) or reference path (False); None: the default.
    """
    kwargs = {} if compiled is None else {"compiled": compiled}
    est = module.ContactForceEstimator(entry["design"], entry["T"], entry["k_hat"], **kwargs)
    times, outs = [], []
    for args in entry["calls"]:
        t0 = time.perf_counter()
        out = est.update(*args)
        times.append((time.perf_counter() - t0) * 1e6)
        outs.append(out)
    outs.append((est.theta.copy(), est.P.copy()))
    return times, outs


def _difference(a: list[Any], b: list[Any]) -> float:
    worst = 0.0
    for x, y in zip(a[:-1], b[:-1], strict=True):
        for name in ("forces", "covariance", "normal", "normal_variance", "tangential", "friction"):
            u, v = getattr(x, name), getattr(y, name)
            worst = max(worst, float(np.max(np.abs(u - v) / (1.0 + np.abs(v)))))
    for u, v in zip(a[-1], b[-1], strict=True):
        worst = max(worst, float(np.max(np.abs(u - v) / (1.0 + np.abs(v)))))
    return worst


def loop_split(scenario: str, duration: float, controller: str | None) -> dict[str, list[float]]:
    """Per-tick seconds of the force loop's parts inside one closed-loop run (see ``--loop``)."""
    sim = Simulation(build_scenario(load_scenario(scenario), controller=controller))
    spent: dict[str, float] = {}
    clock = time.perf_counter

    def timed(fn, key):
        def wrapper(*args, **kwargs):
            t0 = clock()
            try:
                return fn(*args, **kwargs)
            finally:
                spent[key] = spent.get(key, 0.0) + clock() - t0

        return wrapper

    sim._resolve_contacts = timed(sim._resolve_contacts, "six-axis estimation")  # type: ignore[method-assign]
    sim._fuse = timed(sim._fuse, "fusion")  # type: ignore[method-assign]
    for ch in sim.channels:
        fc = ch.force_controller
        fc.update = timed(fc.update, "force controllers")
        fc.set_saturated = timed(fc.set_saturated, "force controllers")
        if ch.tracker is not None:
            ch.tracker = timed(ch.tracker, "contact trackers")
    statuses = {type(ch.force_controller): type(ch.force_controller).status for ch in sim.channels}
    for cls, prop in statuses.items():  # the status record, built every tick
        cls.status = property(timed(prop.fget, "force controllers"))
    per_tick: dict[str, list[float]] = {}
    last: dict[str, float] = {}

    def on_tick(log, k):
        for key, value in spent.items():
            per_tick.setdefault(key, []).append(value - last.get(key, 0.0))
            last[key] = value

    try:
        sim.run(duration, on_tick=on_tick)
    finally:
        for cls, prop in statuses.items():
            cls.status = prop
    return per_tick


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="puma560_three_contacts_moving")
    parser.add_argument("--controller", default=None)
    parser.add_argument("--duration", type=float, default=2.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--compare", metavar="REV", default=None)
    parser.add_argument(
        "--reference", action="store_true", help="compare with the plain-Python reference path"
    )
    parser.add_argument("--loop", action="store_true", help="time the force loop in a run")
    args = parser.parse_args(argv)
    if args.loop:
        split = loop_split(args.scenario, args.duration, args.controller)
        print(f"{args.scenario}, {args.duration:g} s, force loop per tick (µs):")
        total = 0.0
        for key, values in split.items():
            med = statistics.median(values) * 1e6
            total += med
            print(f"  {key:>20}: median {med:7.1f}, mean {statistics.fmean(values) * 1e6:7.1f}")
        print(f"  {'sum of the medians':>20}: {total:7.1f}")
        return
    if args.compare and args.reference:
        parser.error("--compare and --reference exclude each other")

    entries = record(args.scenario, args.duration, args.controller)
    modules: dict[str, tuple[Any, bool | None]] = {"working tree": (wrench_estimation, None)}
    if args.compare:
        modules[args.compare] = (load_revision(args.compare), None)
    if args.reference:
        modules = {"compiled": (wrench_estimation, True), "reference": (wrench_estimation, False)}
    names = list(modules)
    times: dict[str, list[float]] = {name: [] for name in modules}
    worst = 0.0
    for _ in range(args.repeats):
        for entry in entries:
            results = {}
            for name, (module, compiled) in modules.items():  # interleaved: same sequence
                t, outs = replay(module, entry, compiled)
                times[name] += t
                results[name] = outs
            if len(names) == 2:
                worst = max(worst, _difference(results[names[0]], results[names[1]]))
    n_calls = sum(len(e["calls"]) for e in entries)
    print(
        f"{args.scenario}, {args.duration:g} s: {len(entries)} estimators, {n_calls} updates, "
        f"{args.repeats} replays"
    )
    for name, t in times.items():
        q = np.percentile(t, [10, 50, 90])
        print(f"  {name:>14}: median {q[1]:7.1f} µs per update (p10 {q[0]:.1f}, p90 {q[2]:.1f})")
    if len(names) == 2:
        a, b = names
        ratio = statistics.median(times[a]) / statistics.median(times[b])
        print(f"  same-run ratio {a} / {b}: {ratio:.3f}")
        print(f"  largest relative difference of any output: {worst:.2e}")


if __name__ == "__main__":
    main()
