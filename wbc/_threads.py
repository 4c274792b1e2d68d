"""BLAS threads off while wbc computes: its matrices are small (at most about 100 × 100).

On such sizes a multi-threaded BLAS gains nothing, and on a busy machine its threads spin-wait
for a core: a PUMA560 control tick then costs 2–10× its single-threaded time. The closed loop
runs with one BLAS thread (restored afterwards), and the ``wbc`` command sets the usual thread
variables to 1 before numpy loads, unless the user set them.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable
from typing import ParamSpec, TypeVar

P = ParamSpec("P")
R = TypeVar("R")

THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def default_to_one_thread() -> None:
    """Set the BLAS/OpenMP thread variables to 1 where unset (effective before numpy loads)."""
    for name in THREAD_VARIABLES:
        os.environ.setdefault(name, "1")


def single_threaded_blas(fn: Callable[P, R]) -> Callable[P, R]:
    """Run ``fn`` with one BLAS thread, then restore the previous limits."""

    @functools.wraps(fn)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        from threadpoolctl import threadpool_limits

        with threadpool_limits(limits=1, user_api="blas"):
            return fn(*args, **kwargs)

    return wrapper
