"""The ``wbc`` command: run, validate and list scenarios.

Exit codes: 0 ok, 1 the run failed (its partial results are still written), 2 bad input.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from wbc.errors import ConfigError, WbcError

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="wbc",
        description="Multi-contact force control and whole-body control (Park & Khatib 2008).",
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    run = sub.add_parser("run", help="run a scenario: metrics, log, plots and a replay")
    run.add_argument("scenario", help="a bundled scenario name (see `wbc list`) or a .yaml path")
    run.add_argument("--controller", choices=["analytic", "hqp"], help="override controller.type")
    run.add_argument("--duration", type=float, help="simulated time [s] (default: the scenario's)")
    run.add_argument("--out", type=Path, help="output directory (default: out/<scenario>)")
    run.add_argument("--seed", type=int, help="override plant.seed")
    run.add_argument("--no-replay", action="store_true", help="do not write replay.html")
    run.add_argument("--viz", action="store_true", help="watch the run live in Meshcat")
    run.add_argument(
        "--speed", type=float, default=1.0, help="--viz playback speed (1 = real time)"
    )
    run.add_argument("--quiet", action="store_true", help="no progress bar")

    val = sub.add_parser("validate", help="check a scenario without running it")
    val.add_argument("scenario", nargs="+")

    sub.add_parser("list", help="list the bundled robots and scenarios")
    return p


class _Progress:
    """A one-line progress bar on stderr."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled and sys.stderr.isatty()
        self.start = time.perf_counter()

    def __call__(self, k: int, n: int) -> None:
        if not self.enabled:
            return
        frac = k / n
        bar = "#" * int(30 * frac)
        rate = k / max(time.perf_counter() - self.start, 1e-9)
        eta = (n - k) / rate if rate > 0 else 0.0
        sys.stderr.write(f"\r[{bar:<30}] {100 * frac:5.1f} %  eta {eta:5.1f} s ")
        if k == n:
            sys.stderr.write("\n")
        sys.stderr.flush()


def _cmd_list() -> int:
    from wbc import robots
    from wbc.config import bundled_scenarios, load_scenario

    print("robots:")
    for name in robots.available():
        spec, _ = robots.read_robot_yaml(name)
        print(f"  {name:<12} {spec.base:<9} {spec.description.split('.')[0][:70]}")
    print("scenarios:")
    for name in bundled_scenarios():
        desc = load_scenario(name).spec.description
        print(f"  {name:<38} {desc[:80]}")
    return EXIT_OK


def _cmd_validate(names: Sequence[str]) -> int:
    from wbc.scenario import build_scenario

    for name in names:
        sc = build_scenario(name)
        spec = sc.spec
        print(
            f"ok: {name} — robot {spec.robot}, {len(sc.channels)} contact rows "
            f"({', '.join(ch.contact.name for ch in sc.channels)}), "
            f"{sum(t.dim for t in sc.tasks)} motion rows, controller {spec.controller.type}, "
            f"{spec.duration:g} s"
        )
    return EXIT_OK


def _cmd_run(args: argparse.Namespace) -> int:
    from wbc.outputs import run_and_report
    from wbc.scenario import build_scenario

    sc = build_scenario(args.scenario, controller=args.controller, seed=args.seed)
    if args.duration is not None and not args.duration > 0:
        raise ConfigError(f"--duration must be > 0 [s], got {args.duration}", field="duration")
    log = run_and_report(
        sc,
        duration=args.duration,
        out=args.out or Path("out") / sc.spec.name,
        replay=not args.no_replay,
        viz=args.viz,
        speed=args.speed,
        progress=_Progress(not args.quiet),
    )
    if log.meta.get("aborted"):
        print(f"error: the run stopped early: {log.meta['aborted']}", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``wbc`` console script."""
    args = _parser().parse_args(argv)
    try:
        if args.command == "list":
            return _cmd_list()
        if args.command == "validate":
            return _cmd_validate(args.scenario)
        return _cmd_run(args)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except WbcError as exc:
        print(f"error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return EXIT_FAILED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
