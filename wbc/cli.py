"""The ``wbc`` command: run, validate and list scenarios; sweep studies (:mod:`wbc.sweep.cli`).

Exit codes: 0 ok; 1 the run stopped early (its partial results are still written) or wbc failed
unexpectedly; 2 bad input (scenario file, arguments, output folder); 130 / 143 the run was stopped
by SIGINT / SIGTERM (its partial results are written). No traceback is printed for any of them;
``WBC_DEBUG=1`` shows the traceback of an unexpected failure.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

from wbc._collector import StartUp
from wbc._threads import default_to_one_thread
from wbc.errors import ConfigError, WbcError

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2
#: Default root of the output folders: ``out/<scenario name>``.
OUTPUT_ROOT = Path("out")


#: The commands this module parses itself (the sweep's parser lives in :mod:`wbc.sweep.cli`).
_OWN_COMMANDS = ("run", "validate", "list")


class _UsageError(ConfigError):
    """A command-line argument argparse refused."""


class _Parser(argparse.ArgumentParser):
    """argparse that raises instead of exiting, so :func:`main` returns every exit code."""

    def error(self, message: str) -> NoReturn:
        raise _UsageError(f"{self.prog}: {message} (see {self.prog} --help)")


def _parser(command: str | None = None) -> argparse.ArgumentParser:
    """The ``wbc`` parser; ``command``: the first argument, when known.

    The sweep subcommand's own parser (which imports :mod:`wbc.sweep`) is built only when the
    command may be ``sweep`` (or for ``--help``); for the other commands a bare ``sweep`` entry
    keeps the list of commands the same.
    """
    p = _Parser(
        prog="wbc",
        description="Multi-contact force control and whole-body control (Park & Khatib 2008).",
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=_Parser)

    run = sub.add_parser("run", help="run a scenario: metrics, log, plots and a replay")
    run.add_argument("scenario", help="a bundled scenario name (see `wbc list`) or a .yaml path")
    run.add_argument("--controller", choices=["analytic", "hqp"], help="override controller.type")
    run.add_argument("--duration", type=float, help="simulated time [s] (default: the scenario's)")
    run.add_argument("--out", type=Path, help="output directory (default: out/<scenario>)")
    run.add_argument("--seed", type=int, help="override plant.seed")
    run.add_argument(
        "--plant", choices=["bundled", "mujoco"], help="override plant.engine (the simulator)"
    )
    run.add_argument("--no-replay", action="store_true", help="do not write replay.html")
    run.add_argument("--viz", action="store_true", help="watch the run live in Meshcat")
    run.add_argument(
        "--speed", type=float, default=1.0, help="--viz playback speed (1 = real time)"
    )
    run.add_argument("--quiet", action="store_true", help="no progress bar")

    val = sub.add_parser("validate", help="check a scenario without running it")
    val.add_argument("scenario", nargs="+")

    sub.add_parser("list", help="list the bundled robots, scenarios and studies")
    if command in _OWN_COMMANDS:
        sub.add_parser("sweep")
    else:
        from wbc.sweep.cli import add_parser as add_sweep_parser

        add_sweep_parser(sub)
    return p


class _Progress:
    """A one-line progress bar on stderr."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled and sys.stderr.isatty()
        self.start = time.perf_counter()
        self.open = False

    def __call__(self, k: int, n: int) -> None:
        if not self.enabled:
            return
        frac = k / n
        bar = "#" * int(30 * frac)
        rate = k / max(time.perf_counter() - self.start, 1e-9)
        eta = (n - k) / rate if rate > 0 else 0.0
        sys.stderr.write(f"\r[{bar:<30}] {100 * frac:5.1f} %  eta {eta:5.1f} s ")
        self.open = k != n
        if k == n:
            sys.stderr.write("\n")
        sys.stderr.flush()

    def end(self) -> None:
        """End the bar's line (a run stopped before its last tick)."""
        if self.open:
            sys.stderr.write("\n")
            self.open = False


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
    from wbc.sweep.study import bundled_studies, load_study

    print("studies (wbc sweep):")
    for name in bundled_studies():
        print(f"  {name:<38} {load_study(name).spec.description[:80]}")
    return EXIT_OK


def _build(loaded: Any, controller: str | None = None) -> Any:
    """Build a loaded scenario; any library error while building is bad input."""
    from wbc.scenario import build_scenario

    try:
        return build_scenario(loaded, controller=controller)
    except ConfigError:
        raise
    except WbcError as exc:
        where = str(loaded.path) if loaded.path else None
        raise ConfigError(f"{type(exc).__name__}: {exc}", file=where) from None


def _ticks(sc: Any, from_flag: bool = False) -> int:
    """The run's own checks (duration range, log memory budget), as errors on the file's field."""
    from wbc.simulation import Simulation

    try:
        return Simulation(sc).ticks()
    except ConfigError as exc:
        if from_flag:
            raise ConfigError(
                f"{exc.reason} (given by --duration on the command line)", field="duration"
            ) from None
        raise sc.loaded.error(exc.field or "duration", exc.reason) from None


def _cmd_validate(names: Sequence[str]) -> int:
    from wbc.config import load_scenario

    for name in names:
        loaded = load_scenario(name)
        sc = _build(loaded)
        _ticks(sc)
        spec = sc.spec
        print(
            f"ok: {name} — robot {spec.robot}, {len(sc.channels)} contact rows "
            f"({', '.join(ch.contact.name for ch in sc.channels)}), "
            f"{sum(t.dim for t in sc.tasks)} motion rows, controller {spec.controller.type}, "
            f"{spec.duration:g} s"
        )
    return EXIT_OK


def default_output(name: str, root: Path = OUTPUT_ROOT) -> Path:
    """``root/<name>``, refused unless it stays inside ``root`` (the schema checks names too)."""
    out = root / name
    inside = os.path.realpath(out).startswith(os.path.realpath(root) + os.sep)
    if not name or Path(name).name != name or not inside:
        raise ConfigError(
            f"the scenario name {name!r} does not make a folder inside {root}/", field="name"
        )
    return out


def _cmd_run(args: argparse.Namespace, *, process: bool = False) -> int:
    """``wbc run``; ``process``: the command is the whole process (start-up stays frozen)."""
    # no collector walks while the libraries load and the build runs (wbc._collector)
    with StartUp(thaw=not process) as startup:
        from wbc.outputs import Interrupts

        with Interrupts() as interrupts:  # from the start: a signal while building stops cleanly
            try:
                return _run(args, interrupts, startup)
            except KeyboardInterrupt:  # a second signal before the run started
                print(f"interrupted by {interrupts.name}", file=sys.stderr)
                return interrupts.exit_code


def _run(args: argparse.Namespace, interrupts: Any, startup: StartUp) -> int:
    from wbc.config import load_scenario, with_overrides
    from wbc.outputs import OutputFolder, run_and_report
    from wbc.simulation import INTERRUPTED

    if not (math.isfinite(args.speed) and 0.01 <= args.speed <= 100.0):
        raise ConfigError(f"must be in [0.01, 100], got {args.speed!r}", field="--speed")
    loaded = load_scenario(args.scenario)
    overrides: dict[str, tuple[str, Any]] = {}
    if args.duration is not None:
        overrides["duration"] = ("--duration", args.duration)
    if args.seed is not None:
        overrides["plant.seed"] = ("--seed", args.seed)
    if args.controller is not None:
        overrides["controller.type"] = ("--controller", args.controller)
    if args.plant is not None:
        overrides["plant.engine"] = ("--plant", args.plant)
    loaded = with_overrides(loaded, overrides)
    folder = OutputFolder(args.out if args.out is not None else default_output(loaded.spec.name))
    try:
        sc = _build(loaded, args.controller)
        n = _ticks(sc, from_flag=args.duration is not None)
        startup.done()
        if interrupts.requested():
            print(f"interrupted by {interrupts.name} before the run started", file=sys.stderr)
            return interrupts.exit_code
        print(
            f"running {sc.spec.name}: {sc.spec.duration:g} s, {n} ticks, "
            f"{sc.spec.plant.engine} plant",
            flush=True,
        )
        progress = _Progress(not args.quiet)
        try:
            log = run_and_report(
                sc,
                out=folder,
                replay=not args.no_replay,
                viz=args.viz,
                speed=args.speed,
                progress=progress,
                interrupts=interrupts,
            )
        except KeyboardInterrupt:
            progress.end()
            print(
                f"error: {interrupts.name} while writing the outputs: nothing written, "
                f"{folder.target} keeps what it held",
                file=sys.stderr,
            )
            return interrupts.exit_code
    finally:
        folder.discard()
    progress.end()
    aborted = log.meta.get("aborted")
    if aborted == INTERRUPTED:
        print(
            f"interrupted by {interrupts.name} at t = {log.meta.get('interrupted_at_s', 0):.3f} s: "
            f"the partial run is in {folder.target}",
            file=sys.stderr,
        )
        return interrupts.exit_code
    if aborted:
        print(f"error: the run stopped early: {aborted}", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``wbc`` console script; returns the exit code (see the module doc).

    ``argv`` None (the console script, ``python -m wbc.cli``) reads ``sys.argv`` and takes the
    call for the whole process: what a run's start-up built stays frozen out of the garbage
    collector's walks to the end (:class:`wbc._collector.StartUp`). Given ``argv`` (a caller in
    its own process), the collector is left as it was found.
    """
    default_to_one_thread()  # before numpy loads: small matrices, see wbc._threads
    from_command_line = argv is None  # the console script: this call is the whole process
    try:
        argv = list(sys.argv[1:] if argv is None else argv)
        args = _parser(argv[0] if argv else None).parse_args(argv)
        if args.command == "list":
            return _cmd_list()
        if args.command == "validate":
            return _cmd_validate(args.scenario)
        if args.command == "sweep":
            from wbc.sweep.cli import command as sweep

            return sweep(args)
        return _cmd_run(args, process=from_command_line)
    except SystemExit as exc:  # --help
        return exc.code if isinstance(exc.code, int) else EXIT_OK
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except WbcError as exc:
        print(f"error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:  # a second signal before the run started
        print("interrupted", file=sys.stderr)
        return 130
    except MemoryError:
        print("error: out of memory", file=sys.stderr)
        return EXIT_FAILED
    except Exception as exc:
        if os.environ.get("WBC_DEBUG"):
            raise
        print(
            f"error: unexpected {type(exc).__name__}: {str(exc)[:300]}\n"
            "this is a bug in wbc: rerun with WBC_DEBUG=1 to see the traceback and report it",
            file=sys.stderr,
        )
        return EXIT_FAILED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
