"""One variant, run where an executor puts it: the same build, loop and metrics as ``wbc run``.

:func:`run_variant` never raises for a variant's own failure: a scenario the builders refuse, a
run that stops early and an unexpected exception all come back as a row with a status and the
reason, so a study never loses its other variants to one of them.
"""

from __future__ import annotations

import dataclasses
import math
import os
import socket
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from wbc.sweep.study import CHANNEL_METRICS, RUN_METRICS

#: Row statuses: the run completed; it stopped early (the simulation's abort reason); the
#: scenario refused the variant; wbc failed unexpectedly; the worker process died.
STATUSES = ("ok", "aborted", "invalid", "error", "crashed")


@dataclasses.dataclass(frozen=True)
class Task:
    """What a worker needs to run one variant (plain data: it crosses process boundaries).

    Attributes:
        index: the variant's row.
        key: the variant's key.
        data: the whole scenario (``ScenarioSpec.model_dump(mode="json")``).
        source: the scenario file, for messages, or None.
        metrics: the metrics to collect (names of :data:`CHANNEL_METRICS` and RUN_METRICS).
        channels: the force channels that have columns in the table.

    """

    index: int
    key: str
    data: Mapping[str, Any]
    source: str | None
    metrics: tuple[str, ...]
    channels: tuple[str, ...]


def metric_columns(metrics: Sequence[str], channels: Sequence[str]) -> list[str]:
    """The table's metric columns: each channel's, the worst over channels, the run's."""
    per_channel = [m for m in metrics if m in CHANNEL_METRICS]
    cols = [f"{ch}.{m}" for ch in channels for m in per_channel]
    cols += [f"worst.{m}" for m in per_channel]
    cols += [m for m in metrics if m in RUN_METRICS]
    return cols


def _settling(channel: Mapping[str, Any]) -> float | None:
    """Slowest settling time of a channel's steps [s]: inf if one never settles, None if none."""
    times = [s["settling_time_s"] for s in channel["steps"]]
    if not times:
        return None
    return math.inf if None in times else float(max(times))


def collect(report: Mapping[str, Any], task: Task) -> dict[str, Any]:
    """The metric cells of a run from its ``compute_metrics`` report (None: not measured)."""
    cells: dict[str, Any] = {c: None for c in metric_columns(task.metrics, task.channels)}
    per_channel = [m for m in task.metrics if m in CHANNEL_METRICS]
    for m in per_channel:
        seen = []
        for ch, values in report["channels"].items():
            v = _settling(values) if m == "settling_time_max_s" else values.get(m)
            if ch in task.channels:
                cells[f"{ch}.{m}"] = v
            if v is not None:
                seen.append(float(v))
        cells[f"worst.{m}"] = max(seen) if seen else None
    for m in task.metrics:
        if m in RUN_METRICS:
            cells[m] = report.get(m)
    return cells


def worker_name() -> str:
    """``host:pid`` of the process running a variant."""
    return f"{socket.gethostname()}:{os.getpid()}"


def run_variant(task: Task) -> dict[str, Any]:
    """Run one variant; returns its status, reason, metric cells, wall time and worker."""
    from wbc.config import LoadedScenario, ScenarioSpec
    from wbc.errors import ConfigError, WbcError
    from wbc.report import compute_metrics
    from wbc.scenario import build_scenario
    from wbc.simulation import Simulation

    t0 = time.perf_counter()
    row: dict[str, Any] = {"status": "ok", "reason": None, "worker": worker_name()}
    row.update({c: None for c in metric_columns(task.metrics, task.channels)})
    try:
        try:
            spec = ScenarioSpec.model_validate(task.data)
            loaded = LoadedScenario(spec, Path(task.source) if task.source else None, {})
            sim = Simulation(build_scenario(loaded))
            sim.ticks()
        except (ConfigError, WbcError) as exc:  # what `wbc run` reports as bad input
            row.update(status="invalid", reason=f"{type(exc).__name__}: {exc}")
            return row
        log = sim.run()
        report = compute_metrics(log)
        row.update(collect(report, task))
        if report["aborted"]:
            row.update(status="aborted", reason=str(report["aborted"]))
    except MemoryError:
        row.update(status="error", reason="MemoryError: out of memory")
    except Exception as exc:
        row.update(status="error", reason=f"unexpected {type(exc).__name__}: {str(exc)[:300]}")
    finally:
        row["wall_time_s"] = time.perf_counter() - t0
    return row
