"""Run metrics (docs/design.md §12). Step-response helpers: pure functions on sampled arrays.

All functions take the sample times ``t`` [s], shape (N,), and a response ``y``, shape (N,), in the
unit of the channel (e.g. [N]). A step is described by its time ``t_step`` [s], the value before
``y0`` and the target after ``y1``. Only samples with ``t >= t_step`` are considered, and a window
can be closed with ``t_end`` (e.g. the time of the next step).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wbc.errors import ConfigError

__all__ = ["overshoot_percent", "settling_time", "steady_state_error"]


def _window(
    t: ArrayLike, y: ArrayLike, t_step: float, t_end: float | None
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    ta = np.asarray(t, dtype=float).ravel()
    ya = np.asarray(y, dtype=float).ravel()
    if ta.shape != ya.shape:
        raise ConfigError(
            f"t and y must have the same length, got {ta.size} and {ya.size}", field="y"
        )
    sel = ta >= t_step
    if t_end is not None:
        sel &= ta < t_end
    if not np.any(sel):
        raise ConfigError(f"no samples in [t_step={t_step}, t_end={t_end})", field="t_step")
    return ta[sel], ya[sel]


def settling_time(
    t: ArrayLike,
    y: ArrayLike,
    t_step: float,
    y0: float,
    y1: float,
    band: float = 0.02,
    t_end: float | None = None,
) -> float:
    """Settling time [s] after a step: the 2 % (``band``) criterion on the step size.

    The response is settled from the first sample after which it stays within
    ``band · |y1 − y0|`` of ``y1`` until the end of the window. Returns that sample's time minus
    ``t_step``; returns ``math.inf`` when the last sample of the window is outside the band (the
    response did not settle within the record). Raises ConfigError for a zero step.
    """
    if y1 == y0:
        raise ConfigError("step size y1 − y0 is zero", field="y1")
    ts, ys = _window(t, y, t_step, t_end)
    tol = band * abs(y1 - y0)
    outside = np.abs(ys - y1) > tol
    if not np.all(np.isfinite(ys)) or outside[-1]:
        return math.inf
    if not np.any(outside):
        return float(ts[0] - t_step)
    last_out = int(np.flatnonzero(outside)[-1])
    return float(ts[last_out + 1] - t_step)


def overshoot_percent(
    t: ArrayLike,
    y: ArrayLike,
    t_step: float,
    y0: float,
    y1: float,
    t_end: float | None = None,
) -> float:
    """Overshoot [%] of a step: largest excursion beyond ``y1`` away from ``y0``, over |y1 − y0|.

    Zero when the response never passes the target. Works for steps in either direction (a press
    from 0 to −10 N overshoots when the force goes below −10 N).
    """
    if y1 == y0:
        raise ConfigError("step size y1 − y0 is zero", field="y1")
    _, ys = _window(t, y, t_step, t_end)
    direction = math.copysign(1.0, y1 - y0)
    beyond = float(np.max(direction * (ys - y1)))
    return max(0.0, 100.0 * beyond / abs(y1 - y0))


def steady_state_error(
    t: ArrayLike, y: ArrayLike, y1: float, duration: float, t_end: float | None = None
) -> float:
    """Mean of ``y − y1`` over the last ``duration`` [s] of the record (or before ``t_end``)."""
    ta = np.asarray(t, dtype=float).ravel()
    stop = ta[-1] if t_end is None else t_end
    ts, ys = _window(ta, y, stop - duration, None if t_end is None else t_end)
    del ts
    return float(np.mean(ys - y1))
