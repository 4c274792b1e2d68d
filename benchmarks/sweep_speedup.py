"""Speed-up of a study on N local workers over 1: the same 200 short variants, the same machine.

The study is the PUMA560 two-contact scenario over 10 plant stiffnesses × 2 force controllers ×
10 seeds, each variant cut to ``--duration`` simulated seconds. Each worker count runs the whole
study into a fresh folder (variants made, pool started, every variant run, table written; no
plots), timed end to end; the runs alternate (1, N, 1, N …) so that a change of load on the
machine falls on both. Prints the wall time of each run, the speed-up of the medians, and the
parallelism actually reached (the variants' own wall times added up, over the elapsed time). It
also checks that both worker counts give the same table.

    python benchmarks/sweep_speedup.py                     # 1 vs 2 workers, 200 variants
    python benchmarks/sweep_speedup.py --workers 4 --repeat 3 --duration 0.5
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

from wbc._threads import default_to_one_thread

STUDY = """\
schema_version: 1
name: speedup
scenario: puma560_two_contacts
overrides: {{duration: {duration}}}
parameters:
  - name: stiffness_ratio
    field: plant.stiffness_scale
    values: [0.5, 0.75, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 5.0]
  - name: controller
    field: contacts.*.force_controller
    values:
      AOB: {{type: aob, t_s: 0.23, K_v: 100.0, q: [0.0, 0.0, 0.03]}}
      PI: {{type: pi, t_s: 0.23}}
seeds: {{first: 1, count: 10}}
metrics: [rms_error_N, peak_coupling_N, saturated_ticks]
"""


def run_once(study: Path, out: Path, workers: int) -> tuple[float, float, list[dict]]:
    """One whole study: (elapsed wall time [s], sum of the variants' wall times [s], rows)."""
    from wbc.sweep import run_study
    from wbc.sweep.store import RUN_FACTS

    t0 = time.perf_counter()
    run = run_study(study, out, workers=workers, plots=False)
    elapsed = time.perf_counter() - t0
    busy = sum(r["wall_time_s"] for r in run.rows)
    if run.counts.get("ok") != run.total:
        raise SystemExit(f"not every variant completed: {run.counts}")
    rows = [{k: v for k, v in r.items() if k not in RUN_FACTS} for r in run.rows]
    return elapsed, busy, rows


def main(argv: Sequence[str] | None = None) -> int:
    """Run the comparison and print it; returns the exit code."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--workers", type=int, default=2, help="the pool compared with 1 worker")
    p.add_argument("--repeat", type=int, default=1, help="runs of each worker count")
    p.add_argument("--duration", type=float, default=0.3, help="simulated time per variant [s]")
    args = p.parse_args(argv)
    default_to_one_thread()
    load0 = os.getloadavg()
    print(
        f"{os.cpu_count()} CPUs, load average {load0[0]:.2f} at the start; 200 variants of "
        f"{args.duration:g} s; 1 vs {args.workers} workers, {args.repeat} run(s) each"
    )
    times: dict[int, list[float]] = {1: [], args.workers: []}
    tables = {}
    with tempfile.TemporaryDirectory() as tmp:
        study = Path(tmp) / "speedup.yaml"
        study.write_text(STUDY.format(duration=args.duration))
        for k in range(args.repeat):
            for workers in (1, args.workers):
                elapsed, busy, rows = run_once(study, Path(tmp) / f"out-{workers}-{k}", workers)
                times[workers].append(elapsed)
                tables[workers] = rows
                print(
                    f"  {workers} worker(s): {elapsed:7.2f} s elapsed, variants busy "
                    f"{busy:7.2f} s (parallelism {busy / elapsed:.2f}), "
                    f"{1e3 * elapsed / len(rows):.0f} ms per variant",
                    flush=True,
                )
    t1 = statistics.median(times[1])
    tn = statistics.median(times[args.workers])
    same = tables[1] == tables[args.workers]
    print(
        f"speed-up {args.workers} workers over 1: {t1 / tn:.2f}x (median {t1:.2f} s → {tn:.2f} s); "
        f"load average {os.getloadavg()[0]:.2f} at the end; same table: {'yes' if same else 'NO'}"
    )
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
