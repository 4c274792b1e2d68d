"""Where the variants run: a local process pool (default), or a Ray cluster.

Both take the tasks in table order, keep a few more of them in flight than there are workers,
and hand every finished row to a callback as soon as it is back (in whatever order the workers
finish; the table is put in order at the end). A worker process that dies (a crash in native
code, the kernel's out-of-memory killer) costs only its variant: that variant becomes a
``crashed`` row, and the others go on.

Ray: ``ray.init(num_cpus=workers)`` starts a single-node cluster on this machine, torn down at
the end; with ``address`` the variants go to that running cluster, every node of which needs wbc
installed (``pip install 'wbc[ray]'``). Ray's old ``local_mode`` no longer exists (Ray 2.60
refuses it), so the tests use the single-node cluster.
"""

from __future__ import annotations

import collections
import contextlib
import multiprocessing
import signal
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Protocol

from wbc.errors import ConfigError
from wbc.sweep.runner import Task, run_variant

OnRow = Callable[[Task, dict[str, Any]], None]
RunFn = Callable[[Task], dict[str, Any]]

CRASHED = "the worker process died while running this variant (a crash in native code, or killed)"


class Executor(Protocol):
    """Runs tasks and reports each row as it finishes."""

    workers: int

    def run(self, tasks: Iterable[Task], on_row: OnRow) -> None:
        """Run every task; call ``on_row(task, row)`` in the caller's thread as each finishes."""

    def close(self) -> None:
        """Stop every worker (also the running ones, after an interrupt)."""


def crashed_row(reason: str = CRASHED) -> dict[str, Any]:
    """The row of a variant whose worker died."""
    return {"status": "crashed", "reason": reason}


def _init_worker() -> None:
    """In each pool process: Ctrl-C is the parent's to handle (it stops the workers)."""
    from wbc._threads import default_to_one_thread

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    default_to_one_thread()


def _context() -> multiprocessing.context.BaseContext:
    """How pool processes start: forked from a server that has imported wbc once.

    Where the system has one ('forkserver'), a new worker then costs milliseconds, not the second
    of importing wbc; never forked from the caller, whose threads (a test runner's, a
    notebook's) a fork would break. Elsewhere each worker starts afresh ('spawn').
    """
    if "forkserver" in multiprocessing.get_all_start_methods():
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(["wbc.sweep.runner", "wbc.scenario", "wbc.simulation"])
        return ctx
    return multiprocessing.get_context("spawn")


class LocalPool:
    """A pool of ``workers`` processes on this machine (see :func:`_context`).

    Args:
        workers: processes [-], ≥ 1.
        fn: the function run on each task (default :func:`wbc.sweep.runner.run_variant`).

    """

    def __init__(self, workers: int, fn: RunFn = run_variant) -> None:
        if workers < 1:
            raise ConfigError(f"must be ≥ 1, got {workers}", field="--workers")
        self.workers = workers
        self.fn = fn
        self._pool: ProcessPoolExecutor | None = None

    def _new_pool(self, workers: int) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(
            max_workers=workers, mp_context=_context(), initializer=_init_worker
        )

    def run(self, tasks: Iterable[Task], on_row: OnRow) -> None:
        """Run every task on the pool (see the module docstring)."""
        pending = collections.deque(tasks)
        self._pool = self._new_pool(self.workers)
        inflight: dict[Future[dict[str, Any]], Task] = {}
        while pending or inflight:
            while pending and len(inflight) < 2 * self.workers:
                task = pending.popleft()
                inflight[self._pool.submit(self.fn, task)] = task
            done, _ = wait(inflight, return_when=FIRST_COMPLETED)
            broken: list[Task] = []
            for fut in done:
                task = inflight.pop(fut)
                try:
                    row = fut.result()
                except BrokenProcessPool:
                    broken.append(task)
                    continue
                on_row(task, row)
            if broken:  # a worker died; every variant in flight is suspect: run each alone
                broken += list(inflight.values())
                inflight.clear()
                self._terminate()
                self._one_by_one(sorted(broken, key=lambda t: t.index), on_row)
                self._pool = self._new_pool(self.workers)
        self._pool.shutdown()
        self._pool = None

    def _one_by_one(self, tasks: list[Task], on_row: OnRow) -> None:
        """Run tasks one at a time on one process: the task that kills it is the culprit."""
        for task in tasks:
            if self._pool is None:
                self._pool = self._new_pool(1)
            try:
                row = self._pool.submit(self.fn, task).result()
            except BrokenProcessPool:
                self._terminate()
                row = crashed_row()
            on_row(task, row)
        self._terminate()

    def _terminate(self) -> None:
        """Stop the pool now, running variants included (they are rerun on resume)."""
        pool, self._pool = self._pool, None
        if pool is None:
            return
        # the standard library has no public way to stop a running worker before Python 3.14
        for proc in list(getattr(pool, "_processes", {}).values()):
            if proc.is_alive():
                proc.terminate()
        pool.shutdown(wait=True, cancel_futures=True)

    def close(self) -> None:
        """Stop every worker."""
        self._terminate()


class RayPool:
    """Variants as Ray tasks, one CPU each.

    Args:
        workers: CPUs of the local single-node cluster (on a given cluster, its CPUs count).
        address: a running cluster ("ray://host:10001", "auto" …), or None for a local one.
        fn: the function run on each task.

    Raises:
        ConfigError: Ray is not installed.

    """

    def __init__(self, workers: int, address: str | None = None, fn: RunFn = run_variant) -> None:
        try:
            import ray
        except ImportError:
            raise ConfigError(
                "the ray engine needs Ray: pip install 'wbc[ray]'", field="--engine"
            ) from None
        if workers < 1:
            raise ConfigError(f"must be ≥ 1, got {workers}", field="--workers")
        self._ray = ray
        self._owns = not ray.is_initialized()
        if self._owns:
            if address is None:
                ray.init(
                    num_cpus=workers,
                    include_dashboard=False,
                    log_to_driver=False,
                    configure_logging=False,
                )
            else:
                ray.init(address=address, log_to_driver=False, configure_logging=False)
        cpus = int(ray.cluster_resources().get("CPU", workers))
        self.workers = workers if address is None else cpus
        self._remote = ray.remote(num_cpus=1, max_retries=0)(fn)
        self._inflight: dict[Any, Task] = {}

    def run(self, tasks: Iterable[Task], on_row: OnRow) -> None:
        """Run every task on the cluster (see the module docstring)."""
        ray = self._ray
        pending = collections.deque(tasks)
        inflight = self._inflight
        while pending or inflight:
            while pending and len(inflight) < 2 * self.workers:
                task = pending.popleft()
                inflight[self._remote.remote(task)] = task
            ready, _ = ray.wait(list(inflight), num_returns=1)
            for ref in ready:
                task = inflight.pop(ref)
                try:
                    row = ray.get(ref)
                except ray.exceptions.RayError as exc:
                    first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
                    row = crashed_row(f"{type(exc).__name__}: {first[:300]}")
                on_row(task, row)

    def close(self) -> None:
        """Cancel what is in flight; shut down the cluster this pool started."""
        ray = self._ray
        for ref in list(self._inflight):
            with contextlib.suppress(Exception):  # already finished, or the cluster is gone
                ray.cancel(ref, force=True)
        self._inflight.clear()
        if self._owns and ray.is_initialized():
            ray.shutdown()


def make_executor(engine: str, workers: int, address: str | None = None) -> Executor:
    """The executor of ``engine`` ("local" or "ray")."""
    if engine == "local":
        if address is not None:
            raise ConfigError("--address is for --engine ray", field="--address")
        return LocalPool(workers)
    if engine == "ray":
        return RayPool(workers, address)
    raise ConfigError(f"unknown engine {engine!r}; engines: local, ray", field="--engine")
