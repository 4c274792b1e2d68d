"""``wbc sweep STUDY``: the command line of a study.

:mod:`wbc.cli` adds the parser (:func:`add_parser`) beside the others and calls :func:`command`.

Exit codes: 0 every variant has its row (failed variants included: they are results); 2 bad
input; 130 / 143 stopped by SIGINT / SIGTERM (the finished rows are kept: run it again to resume).
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from pathlib import Path
from typing import Any


def add_parser(sub: Any) -> None:
    """Add the ``sweep`` subcommand to the subparsers of ``wbc``."""
    p = sub.add_parser(
        "sweep",
        help="run a Monte-Carlo study: many variants of a scenario, a table and plots",
        description="Run every variant of a study (a bundled name or a .yaml path) and write "
        "results.csv, success_map.png and settling.png. Rerun on the same folder to resume.",
    )
    p.add_argument("study", help="a bundled study (see `wbc list`) or a .yaml path")
    p.add_argument("--workers", type=int, help="worker processes (default: the CPUs here)")
    p.add_argument(
        "--engine",
        choices=["local", "ray"],
        default="local",
        help="local process pool (default) or Ray (pip install 'wbc[ray]')",
    )
    p.add_argument("--address", help="a running Ray cluster (with --engine ray)")
    p.add_argument("--out", type=Path, help="study folder (default: out/<study name>)")
    p.add_argument("--quiet", action="store_true", help="no progress line")


class Progress:
    """A one-line progress display on stderr: a bar on a terminal, a line per 10 % elsewhere."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled
        self.tty = sys.stderr.isatty()
        self.start = time.perf_counter()
        self.first: int | None = None
        self.last_decile = -1

    def __call__(self, done: int, total: int, failed: int) -> None:
        """Show ``done`` of ``total`` rows, ``failed`` of them not ok."""
        if not self.enabled or total == 0:
            return
        if self.first is None:
            self.first = done  # rows of an earlier run: not part of the rate
            self.start = time.perf_counter()
        elapsed = time.perf_counter() - self.start
        new = done - self.first
        eta = (total - done) * elapsed / new if new else float("nan")
        eta_txt = "—" if eta != eta else f"{int(eta // 60)}m{int(eta % 60):02d}s"
        frac = done / total
        text = f"{done}/{total} variants, {failed} failed, eta {eta_txt}"
        if self.tty:
            bar = "#" * int(30 * frac)
            sys.stderr.write(f"\r[{bar:<30}] {text} ")
            if done == total:
                sys.stderr.write("\n")
        elif int(10 * frac) > self.last_decile:
            self.last_decile = int(10 * frac)
            sys.stderr.write(f"{100 * frac:3.0f} %: {text}\n")
        sys.stderr.flush()

    def end(self) -> None:
        """End the bar's line (an interrupted study)."""
        if self.enabled and self.tty:
            sys.stderr.write("\n")


def command(args: argparse.Namespace) -> int:
    """Run ``wbc sweep``; returns the exit code."""
    from wbc.errors import ConfigError
    from wbc.sweep.engine import check_engine_args, run_study, summary
    from wbc.sweep.study import load_study

    check_engine_args(args.engine, args.address)
    if args.workers is not None and not 1 <= args.workers <= 4096:
        raise ConfigError(f"must be in [1, 4096], got {args.workers}", field="--workers")
    study = load_study(args.study)
    progress = Progress(not args.quiet)
    where = args.out if args.out is not None else Path("out") / study.spec.name
    print(f"study {study.spec.name}: results in {where}", flush=True)
    run = run_study(
        study,
        args.out,
        workers=args.workers,
        engine=args.engine,
        address=args.address,
        progress=progress,
    )
    if run.reused:
        print(f"resumed: {run.reused} of {run.total} variants were already done", flush=True)
    if run.interrupted:
        progress.end()
        print(
            f"interrupted by {run.interrupted}: {len(run.rows)} of {run.total} variants are in "
            f"{run.table}; run the same command again to resume",
            file=sys.stderr,
        )
        return 128 + int(getattr(signal, run.interrupted, signal.SIGINT))
    counts = ", ".join(f"{n} {status}" for status, n in sorted(run.counts.items()))
    print(f"{run.total} variants ({counts}); {run.ran} run now")
    print(summary(run, study.spec))
    print(f"   table: {run.table}")
    for what, path in run.plots.items():
        print(f"{what:>8}: {path}")
    return 0
