"""What a run leaves behind: metrics.json, log.npz, forces.png, noise.png and replay.html.

Also the live Meshcat view of a run (streamed while it is simulated, then replayed). Everything
here only reads the scenario's models and the run log.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Any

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


def write_outputs(sc: Scenario, log: RunLog, out: Path, *, replay: bool = True) -> dict[str, Path]:
    """Write every output of a run into ``out``; returns what was written, by kind."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = {"log": log.save(out / "log.npz")}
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
        self.viewer.show_sample(
            log.q[k],
            log.f_measured[k],
            log.f_desired[k],
            log.contact_points[k],
            log.contact_normals[k],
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
    out: Path,
    replay: bool = True,
    viz: bool = False,
    speed: float = 1.0,
    progress: ProgressFn | None = None,
) -> RunLog:
    """Run, print the metrics table, write the outputs (and watch it live with ``viz``)."""
    sim = Simulation(sc)
    if viz:
        with LiveView(sc, sim) as live:
            log = sim.run(duration, progress=progress, on_tick=live.on_tick)
            _report(sc, log, out, replay)
            live.replay(log, speed)
    else:
        log = sim.run(duration, progress=progress)
        _report(sc, log, out, replay)
    return log


def _report(sc: Scenario, log: RunLog, out: Path, replay: bool) -> None:
    written = write_outputs(sc, log, out, replay=replay)
    print(format_table(compute_metrics(log)))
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
