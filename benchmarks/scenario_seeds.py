"""Run a bundled scenario over several plant seeds: how its step metrics spread with the noise.

One seed is one draw of the sensor and actuation noise; stick-slip makes a contact run sensitive
to it, so a single run says little about a 2 % settling band. For each seed this prints, per
force channel, the slowest settling time of its steps, how many of them miss the target (not
settled, or settled later than ``--target`` s) and the peak coupling into it [% of the step];
then the totals over all seeds.

    python benchmarks/scenario_seeds.py puma560_three_contacts_static --seeds 1 2 3 4 5 6
    python benchmarks/scenario_seeds.py puma560_three_contacts_moving --controller hqp
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence

from wbc.report import compute_metrics
from wbc.scenario import build_scenario
from wbc.simulation import Simulation


def seed_row(
    name: str, controller: str, seed: int, target: float, duration: float | None = None
) -> tuple[str, int, int, float]:
    """One run: (printed row, steps missing the target, steps, worst coupling [%])."""
    log = Simulation(build_scenario(name, controller=controller, seed=seed)).run(duration)
    metrics = compute_metrics(log)
    cells, missed, steps, worst = [], 0, 0, 0.0
    for channel, c in metrics["channels"].items():
        times = [r["settling_time_s"] for r in c["steps"]]
        late = sum(t is None or t > target for t in times)
        settled = [t for t in times if t is not None]
        slowest = f"{max(settled):.3f}" if settled else "—"
        coupling = c["peak_coupling_percent_of_step"]
        cells.append(f"{channel} {slowest} s ({late}/{len(times)} late) {coupling:4.1f} %")
        missed, steps, worst = missed + late, steps + len(times), max(worst, coupling)
    if metrics.get("aborted"):
        cells.append(f"ABORTED: {metrics['aborted']}")
    return f"seed {seed}: " + " | ".join(cells), missed, steps, worst


def main(argv: Sequence[str] | None = None) -> int:
    """Print one row per seed and the totals."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scenario", help="a bundled scenario name or a path")
    p.add_argument("--controller", default="analytic", choices=["analytic", "hqp"])
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5, 6])
    p.add_argument("--target", type=float, default=0.35, help="settling target [s]")
    p.add_argument("--duration", type=float, help="simulated time [s] (default: the scenario's)")
    args = p.parse_args(argv)
    print(
        f"{args.scenario} [{args.controller}]: slowest settling, steps later than "
        f"{args.target} s, peak coupling"
    )
    missed = steps = 0
    worst = -math.inf
    for seed in args.seeds:
        row, m, n, w = seed_row(args.scenario, args.controller, seed, args.target, args.duration)
        print(row, flush=True)
        missed, steps, worst = missed + m, steps + n, max(worst, w)
    print(
        f"all seeds: {steps - missed} of {steps} steps settle within {args.target} s; "
        f"worst coupling {worst:.1f} % of the step"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
