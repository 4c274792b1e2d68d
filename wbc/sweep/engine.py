"""A study from start to table: variants, what is already done, the executor, the plots.

:func:`run_study` is what ``wbc sweep`` calls. It makes every variant, skips those whose row is
already in the folder's ``results.csv``, writes the rows of refused variants at once, runs the
others on the executor, appends each row as it comes back, and, once every variant has its row,
puts the table in order and draws the plots. An interrupt (SIGINT, SIGTERM) stops the workers
and leaves the finished rows; running the same study on the same folder again resumes it.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import signal
import statistics
import threading
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from types import FrameType
from typing import Any

import wbc
from wbc.errors import ConfigError
from wbc.sweep.executors import Executor, make_executor
from wbc.sweep.runner import Task, metric_columns
from wbc.sweep.store import RUN_FACTS, ResultStore, check_folder
from wbc.sweep.study import LoadedStudy, StudySpec, load_study
from wbc.sweep.variants import Variant, make_variants

#: progress(rows done, rows in the study, rows that failed)
ProgressFn = Callable[[int, int, int], None]


@dataclasses.dataclass
class StudyRun:
    """What a call of :func:`run_study` did.

    Attributes:
        out: the study folder.
        table: its ``results.csv``.
        rows: every row of the table, in variant order (the finished ones if interrupted).
        total: variants in the study.
        reused: rows found from an earlier run (not rerun).
        ran: variants run now.
        interrupted: the name of the signal that stopped it, or None.
        plots: the plots drawn, by kind.

    """

    out: Path
    table: Path
    rows: list[dict[str, Any]]
    total: int
    reused: int
    ran: int
    interrupted: str | None = None
    plots: dict[str, Path] = dataclasses.field(default_factory=dict)

    @property
    def counts(self) -> dict[str, int]:
        """Rows by status."""
        out: dict[str, int] = {}
        for r in self.rows:
            out[r["status"]] = out.get(r["status"], 0) + 1
        return out


def collected_metrics(spec: StudySpec) -> tuple[str, ...]:
    """The study's metrics and those its success criteria need, in that order."""
    extra = [m for m in spec.success if m not in spec.metrics]
    return (*spec.metrics, *extra)


def table_columns(spec: StudySpec, channels: list[str]) -> list[str]:
    """The columns of the study's table."""
    return [
        "index",
        "key",
        "scenario",
        *(p.name for p in spec.parameters),
        "seed",
        "status",
        "success",
        "reason",
        *metric_columns(collected_metrics(spec), channels),
        *RUN_FACTS,
    ]


def succeeded(row: Mapping[str, Any], criteria: Mapping[str, float]) -> bool:
    """A complete run whose worst channel meets every bound (a metric not measured passes)."""
    if row.get("status") != "ok":
        return False
    for metric, bound in criteria.items():
        worst = row.get(f"worst.{metric}")
        if worst is not None and not worst <= bound:
            return False
    return True


def _channels(variants: list[Variant]) -> list[str]:
    names: list[str] = []
    for v in variants:
        for c in (v.data or {}).get("contacts", ()):
            if c["name"] not in names:
                names.append(c["name"])
    return names


class _SigtermAsInterrupt:
    """SIGTERM raises KeyboardInterrupt in the main thread while a study runs (like Ctrl-C)."""

    def __init__(self) -> None:
        self.name: str | None = None
        self._old: Any = None

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        self.name = signal.Signals(signum).name
        raise KeyboardInterrupt

    def __enter__(self) -> _SigtermAsInterrupt:
        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGTERM, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._old is not None:
            signal.signal(signal.SIGTERM, self._old)


@contextlib.contextmanager
def _executor(
    given: Executor | None, engine: str, workers: int, address: str | None
) -> Iterator[Executor]:
    ex = given if given is not None else make_executor(engine, workers, address)
    try:
        yield ex
    finally:
        ex.close()


def default_workers() -> int:
    """The CPUs this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def run_study(
    study: str | Path | LoadedStudy,
    out: str | Path | None = None,
    *,
    workers: int | None = None,
    engine: str = "local",
    address: str | None = None,
    executor: Executor | None = None,
    progress: ProgressFn | None = None,
    plots: bool = True,
) -> StudyRun:
    """Run a study (see the module docstring).

    Args:
        study: a bundled study name, a path, or a loaded study.
        out: the study folder (default ``out/<study name>``).
        workers: worker processes (default: the CPUs of this process).
        engine: "local" (a process pool) or "ray".
        address: a running Ray cluster (with ``engine="ray"``).
        executor: run on this executor instead (it is closed at the end).
        progress: called as progress(rows done, variants, rows failed) after each row.
        plots: draw the plots once the table is complete.

    Raises:
        ConfigError: a bad study, output folder or engine option.

    """
    loaded = study if isinstance(study, LoadedStudy) else load_study(study)
    spec = loaded.spec
    folder = Path(out) if out is not None else Path("out") / spec.name
    check_folder(folder)  # before any work
    metrics = collected_metrics(spec)
    variants = make_variants(loaded, metrics_id=metrics)
    channels = _channels(variants)
    store = ResultStore(folder, table_columns(spec, channels), {v.key: v.index for v in variants})
    _write_study_json(folder, loaded, len(variants), channels)
    reused = sum(store.done(v.key) for v in variants)
    failed = sum(1 for r in store.rows.values() if r["status"] != "ok")
    state = {"done": reused, "failed": failed, "ran": 0}
    by_index = {v.index: v for v in variants}

    def record(v: Variant, result: Mapping[str, Any]) -> None:
        if result.get("status") == "aborted" and result.get("reason") == "interrupted":
            return  # stopped by us, not by its own failure: it runs again on resume
        row = {
            "index": v.index,
            "key": v.key,
            "scenario": v.scenario,
            **v.labels,
            "seed": v.seed,
            **result,
        }
        row["success"] = succeeded(row, spec.success)
        store.add(row)
        state["done"] += 1
        state["ran"] += 1
        state["failed"] += row["status"] != "ok"
        if progress is not None:
            progress(state["done"], len(variants), state["failed"])

    if progress is not None:
        progress(state["done"], len(variants), state["failed"])
    todo = []
    for v in variants:
        if store.done(v.key):
            continue
        if v.data is None:
            record(v, {"status": "invalid", "reason": v.invalid})
            continue
        todo.append(Task(v.index, v.key, v.data, v.source, metrics, tuple(channels)))
    interrupted = None
    with _SigtermAsInterrupt() as term:
        try:
            if todo:
                with _executor(executor, engine, workers or default_workers(), address) as ex:
                    ex.run(todo, lambda task, result: record(by_index[task.index], result))
        except KeyboardInterrupt:
            interrupted = term.name or "SIGINT"
    if interrupted:
        store.close()
        rows = sorted(store.rows.values(), key=lambda r: r["index"])
        return StudyRun(folder, store.path, rows, len(variants), reused, state["ran"], interrupted)
    rows = store.finish()
    run = StudyRun(folder, store.path, rows, len(variants), reused, state["ran"])
    if plots:
        from wbc.sweep.plots import plot_study

        run.plots = plot_study(rows, spec, folder)
    return run


def _write_study_json(out: Path, loaded: LoadedStudy, n: int, channels: list[str]) -> None:
    info = {
        "study": loaded.spec.model_dump(mode="json"),
        "source": str(loaded.path) if loaded.path else None,
        "variants": n,
        "channels": channels,
        "wbc": wbc.__version__,
    }
    tmp = out / ".study.json.tmp"
    tmp.write_text(json.dumps(info, indent=2))
    os.replace(tmp, out / "study.json")


def summary(run: StudyRun, spec: StudySpec) -> str:
    """A plain-text table per group of the plots: variants, failed, unsettled, successes.

    The median settling time is over the runs that settled every step.
    """
    from wbc.sweep.plots import group_axis

    by = group_axis(spec)
    groups: dict[Any, list[dict[str, Any]]] = {}
    for r in run.rows:
        groups.setdefault(r.get(by) if by else "all", []).append(r)
    head = (
        f"{by or 'all':<24}{'variants':>9}{'failed':>8}{'never settled':>15}{'success':>9}"
        f"{'median settling [s]':>21}"
    )
    lines = [head, "-" * len(head)]
    for g, rows in groups.items():
        ok = [r for r in rows if r["status"] == "ok"]
        settle = [r.get("worst.settling_time_max_s") for r in ok]
        finite = sorted(v for v in settle if isinstance(v, float) and math.isfinite(v))
        never = sum(isinstance(v, float) and math.isinf(v) for v in settle)
        med = f"{statistics.median(finite):.3f}" if finite else "—"
        wins = sum(bool(r["success"]) for r in rows)
        lines.append(
            f"{g!s:<24}{len(rows):>9}{len(rows) - len(ok):>8}{never:>15}"
            f"{100 * wins / len(rows):>8.0f}%{med:>21}"
        )
    return "\n".join(lines)


def check_engine_args(engine: str, address: str | None) -> None:
    """Refuse an address without the ray engine (before any work)."""
    if address is not None and engine != "ray":
        raise ConfigError("--address is for --engine ray", field="--address")
