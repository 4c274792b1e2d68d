"""What a run leaves behind: metrics.json, log.npz, forces.png, noise.png and replay.html.

The outputs of a run are written into a temporary folder beside the target and swapped in whole
(:class:`OutputFolder`), so an output folder always holds one run: a complete one, or a partial
one marked ``"aborted"`` in metrics.json and in the log's meta, never files of two runs.
:class:`Interrupts` turns SIGINT and SIGTERM into a clean stop of the loop.

Also the live Meshcat view of a run (streamed while it is simulated, then replayed). Everything
here only reads the scenario's models and the run log.
"""

from __future__ import annotations

import contextlib
import ctypes
import json
import os
import shutil
import signal
import sys
import tempfile
import threading
import time
import uuid
from collections.abc import Iterator
from pathlib import Path
from types import FrameType
from typing import Any

from wbc.errors import ConfigError
from wbc.log import RunLog
from wbc.plots import channel_color, plot_forces, plot_noise
from wbc.report import compute_metrics, format_table
from wbc.scenario import Scenario
from wbc.simulation import ProgressFn, Simulation


def scene_for(sc: Scenario, log: RunLog) -> Any:
    """The viewer's scene of a run: robot, surfaces where they are touched, force arrows."""
    from wbc.viz import build_scene, surface_visuals

    colors = {}
    for i, name in enumerate(log.channels):
        hexcol = channel_color(i).lstrip("#")
        colors[name] = tuple(int(hexcol[k : k + 2], 16) / 255.0 for k in (0, 2, 4))
    return build_scene(
        sc.robot,
        log,
        surfaces=surface_visuals(list(sc.plant.surfaces.values()), log.contact_points),
        channel_colors=colors,
    )


def write_replay(sc: Scenario, log: RunLog, path: Path) -> Path:
    """Write the self-contained Meshcat replay (opens offline, no server) of a run."""
    from wbc.viz import write_replay_html

    return write_replay_html(scene_for(sc, log), path)


#: The files a run writes; an output folder holding anything else is not replaced.
OUTPUT_FILES = ("metrics.json", "log.npz", "forces.png", "noise.png", "replay.html")


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically (Linux renameat2 RENAME_EXCHANGE); False where unsupported."""
    try:
        renameat2 = ctypes.CDLL(None, use_errno=True).renameat2
    except (AttributeError, OSError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    return renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0


@contextlib.contextmanager
def _signals_deferred() -> Iterator[None]:
    """SIGINT and SIGTERM wait until the block is done (the swap of two folders)."""
    held = {signal.SIGINT, signal.SIGTERM}
    old = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


class OutputFolder:
    """The folder a run's outputs go to, replaced whole once they are all written.

    Made before the simulation, so a bad place fails at once: the target must be absent, an
    empty folder or the folder of an earlier run (only :data:`OUTPUT_FILES` in it), and its
    parent writable. The outputs are written into :attr:`staging`, a hidden folder beside the
    target, then :meth:`commit` swaps it in (atomically where the system can, SIGINT and SIGTERM
    deferred meanwhile); :meth:`discard` removes what was not committed. If writing is cut
    short, the target keeps the run it held.

    Args:
        target: the output folder.

    Raises:
        ConfigError: the target is a file, a folder with other files, or cannot be written.

    """

    def __init__(self, target: Path) -> None:
        self.target = Path(target)
        try:
            self.staging: Path | None = self._prepare()
        except (OSError, ValueError) as exc:  # a name too long, a NUL byte in the path …
            if isinstance(exc, ConfigError):
                raise
            reason = getattr(exc, "strerror", None) or exc
            raise ConfigError(
                f"cannot use {str(self.target)[:80]!r} as output folder: {reason}", field="--out"
            ) from None

    def _prepare(self) -> Path:
        """Check the target and make the staging folder beside it."""
        where = os.path.realpath(self.target)
        self._real = Path(where)
        if self._real.parent == self._real:
            raise ConfigError(f"cannot replace the root folder {where}", field="--out")
        if self._real.exists():
            if not self._real.is_dir():
                raise ConfigError(
                    f"{self.target} exists and is not a folder: give a folder for the outputs",
                    field="--out",
                )
            try:
                foreign = sorted(set(os.listdir(self._real)) - set(OUTPUT_FILES))
            except OSError as exc:
                raise ConfigError(
                    f"cannot read the folder {self.target}: {exc.strerror or exc}", field="--out"
                ) from None
            if foreign:
                shown = ", ".join(foreign[:5]) + (", …" if len(foreign) > 5 else "")
                raise ConfigError(
                    f"{self.target} holds files that are not outputs of a wbc run ({shown}); it "
                    "would be replaced whole: give a new or empty folder, or one of an earlier run",
                    field="--out",
                )
        parent = self._real.parent
        for above in parent.parents:
            if above.exists() and not above.is_dir():
                raise ConfigError(f"{above} is a file, not a folder", field="--out")
        if parent.exists() and not parent.is_dir():
            raise ConfigError(f"{parent} is a file, not a folder", field="--out")
        try:
            parent.mkdir(parents=True, exist_ok=True)
            staging = tempfile.mkdtemp(prefix=f".{self._real.name}.partial-", dir=parent)
        except OSError as exc:
            raise ConfigError(
                f"cannot write the outputs beside {self.target} (in {parent}): "
                f"{exc.strerror or exc}",
                field="--out",
            ) from None
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(staging, 0o777 & ~umask)
        return Path(staging)

    def commit(self) -> Path:
        """Put the staged outputs in place of the target (its earlier run is removed)."""
        if self.staging is None:
            raise ConfigError(f"the outputs of {self.target} were already committed")
        staging, self.staging = self.staging, None
        old: Path | None = None
        try:
            with _signals_deferred():
                if not self._real.exists():
                    os.rename(staging, self._real)
                elif _exchange(staging, self._real):
                    old = staging  # holds the earlier run now
                else:
                    old = self._real.with_name(f".{self._real.name}.old-{uuid.uuid4().hex[:8]}")
                    os.rename(self._real, old)
                    os.rename(staging, self._real)
        finally:
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)
        return self.target

    def discard(self) -> None:
        """Remove the staged outputs if they were not committed (the target is untouched)."""
        if self.staging is not None:
            shutil.rmtree(self.staging, ignore_errors=True)
            self.staging = None


class Interrupts:
    """SIGINT and SIGTERM during a run that must leave whole outputs (a context manager).

    While simulating, the first signal asks the loop to stop after the current tick
    (:meth:`requested`, given to :meth:`Simulation.run` as ``stop``): the partial run is then
    written, marked ``"aborted": "interrupted"``. A second signal, or any signal once
    :attr:`writing` is set, raises ``KeyboardInterrupt``: the outputs being staged are dropped
    and the output folder keeps the run it held. Handlers are installed only in the main thread
    and restored on exit.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.received: int | None = None
        self.writing = False
        self._old: dict[int, Any] = {}

    def requested(self) -> bool:
        """Whether a signal asked the run to stop."""
        return self.received is not None

    @property
    def exit_code(self) -> int:
        """The shell's code for the signal received: 128 + its number (130 SIGINT, 143 SIGTERM)."""
        return 128 + (self.received or signal.SIGINT)

    @property
    def name(self) -> str:
        """Name of the signal received (SIGINT when none was: a KeyboardInterrupt)."""
        return signal.Signals(self.received or signal.SIGINT).name

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        again = self.received is not None
        self.received = signum
        if again or self.writing:
            raise KeyboardInterrupt

    def __enter__(self) -> Interrupts:
        if threading.current_thread() is threading.main_thread():
            for s in self.SIGNALS:
                self._old[s] = signal.signal(s, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        for s, handler in self._old.items():
            signal.signal(s, handler)
        self._old.clear()


def write_outputs(
    sc: Scenario,
    log: RunLog,
    out: Path,
    *,
    replay: bool = True,
    metrics: dict[str, Any] | None = None,
) -> dict[str, Path]:
    """Write every output of a run into ``out``; returns what was written, by kind.

    ``metrics``: :func:`wbc.report.compute_metrics` of ``log`` when the caller has it already.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = {"log": log.save(out / "log.npz")}
    if metrics is None:
        metrics = compute_metrics(log)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    written["metrics"] = out / "metrics.json"
    written["forces"] = plot_forces(log, out / "forces.png")
    written["noise"] = plot_noise(log, out / "noise.png")
    if replay and log.n:
        written["replay"] = write_replay(sc, log, out / "replay.html")
    return written


class LiveView:
    """Streams a run to a Meshcat server on localhost (~25 frames per wall second).

    Use as ``with LiveView(sc, sim) as live: log = sim.run(on_tick=live.on_tick)``; then
    :meth:`replay` plays the finished log at a chosen speed.
    """

    def __init__(self, sc: Scenario, sim: Simulation, *, fps: float = 25.0) -> None:
        from wbc.viz import MeshcatViewer

        self.sc = sc
        probe = sim.run(2 * sim.T)  # a two-tick run gives the scene its channels and shapes
        self.viewer = MeshcatViewer(scene_for(sc, probe))
        self.period = 1.0 / fps
        self._next = 0.0

    def __enter__(self) -> LiveView:
        url = self.viewer.open(quiet=True)
        print(f"meshcat: open {url}", flush=True)
        return self

    def __exit__(self, *exc: object) -> None:
        self.viewer.close()

    def on_tick(self, log: RunLog, k: int) -> None:
        """Simulation callback: send tick ``k`` if a frame is due."""
        now = time.perf_counter()
        if now < self._next:
            return
        self._next = now + self.period
        supports = None
        if log.support_names:
            supports = tuple(
                getattr(log, a)[k]
                for a in ("support_wrench", "support_cop", "support_wrench_cmd", "support_cop_cmd")
            )
        self.viewer.show_sample(
            log.q[k],
            log.f_measured[k],
            log.f_desired[k],
            log.contact_points[k],
            log.contact_normals[k],
            supports=supports,
        )

    def replay(self, log: RunLog, speed: float = 1.0) -> None:
        """Play the finished run at ``speed`` × real time on a fresh scene holding the log."""
        from wbc.viz import MeshcatViewer

        self.viewer.close()
        self.viewer = MeshcatViewer(scene_for(self.sc, log))
        url = self.viewer.open(quiet=True)
        print(f"meshcat: replaying the run at {speed:g}x on {url}", flush=True)
        self.viewer.animate(speed)
        if sys.stdin is not None and sys.stdin.isatty():
            input("press Enter to close the viewer ")


def run_and_report(
    sc: Scenario,
    *,
    duration: float | None = None,
    out: Path | OutputFolder,
    replay: bool = True,
    viz: bool = False,
    speed: float = 1.0,
    progress: ProgressFn | None = None,
    interrupts: Interrupts | None = None,
) -> RunLog:
    """Run, write the outputs, print the metrics table (and watch it live with ``viz``).

    The outputs replace ``out`` whole once all are written (see :class:`OutputFolder`). With
    ``interrupts``, a signal stops the loop after its tick and the partial run is written.
    """
    folder = out if isinstance(out, OutputFolder) else OutputFolder(out)
    stop = interrupts.requested if interrupts is not None else None
    try:
        sim = Simulation(sc)
        if viz:
            with LiveView(sc, sim) as live:
                log = sim.run(duration, progress=progress, on_tick=live.on_tick, stop=stop)
                _report(sc, log, folder, replay, interrupts)
                live.replay(log, speed)
        else:
            log = sim.run(duration, progress=progress, stop=stop)
            _report(sc, log, folder, replay, interrupts)
    finally:
        folder.discard()
    return log


def _report(
    sc: Scenario,
    log: RunLog,
    folder: OutputFolder,
    replay: bool,
    interrupts: Interrupts | None = None,
) -> None:
    if interrupts is not None:
        interrupts.writing = True
        if interrupts.received is not None:
            log.meta["interrupted_by"] = interrupts.name
    staging = folder.staging
    if staging is None:
        raise ConfigError(f"the outputs of {folder.target} were already written")
    metrics = compute_metrics(log)
    staged = write_outputs(sc, log, staging, replay=replay, metrics=metrics)
    target = folder.commit()
    written = {what: target / path.name for what, path in staged.items()}
    if interrupts is not None:
        interrupts.writing = False
    print(format_table(metrics))
    for what, path in written.items():
        print(f"{what:>8}: {path}")
    print(f"\nthe force plot is {written['forces']}")
    if "replay" in written:
        print(f"the replay opens offline in a browser: {written['replay'].resolve().as_uri()}")


def run_example(scenario: str, argv: list[str] | None, description: str) -> int:
    """Run a bundled scenario from the command line every example shares (``--headless`` …).

    Args:
        scenario: the bundled scenario the example runs (``--ideal`` picks ``<name>_ideal``).
        argv: the arguments (None: ``sys.argv[1:]``).
        description: the example's one-line description, for ``--help``.

    Returns:
        The exit code: 0 ok, 1 the run stopped early (its results are written all the same).

    """
    import argparse

    from wbc.scenario import build_scenario

    p = argparse.ArgumentParser(description=description)
    p.add_argument("--headless", action="store_true", help="no live Meshcat viewer")
    p.add_argument("--duration", type=float, help="simulated time [s] (default: the scenario's)")
    p.add_argument("--out", type=Path, help=f"output directory (default: out/{scenario})")
    p.add_argument("--controller", choices=["analytic", "hqp"], help="override the controller")
    p.add_argument("--ideal", action="store_true", help="plant = controller model (no mismatch)")
    p.add_argument("--speed", type=float, default=1.0, help="replay speed in the viewer")
    args = p.parse_args(argv)
    name = f"{scenario}_ideal" if args.ideal else scenario
    sc = build_scenario(name, controller=args.controller)
    log = run_and_report(
        sc,
        duration=args.duration,
        out=args.out or Path("out") / name,
        viz=not args.headless,
        speed=args.speed,
    )
    return 1 if log.meta.get("aborted") else 0
