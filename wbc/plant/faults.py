"""Faults the plant can inject: surfaces that move or vanish, force readings that fail.

A :class:`FaultSchedule` is a pure function of time for the world (where each surface is, whether
it is there at all) and a small state machine for the sensors (a stuck reading holds the value the
channel had when it stuck). The simulator asks it

- :meth:`FaultSchedule.surface_state` at every physics substep: the displacement [m] (world) of a
  surface from its nominal place, and whether it has been removed;
- :meth:`FaultSchedule.corrupt` once per control tick: the readings the controller receives, with
  dropouts (NaN), spikes (a value added on one tick) and stuck channels (frozen) applied.

Fault times are in plant time [s]; a spike hits the control tick nearest to its time.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from wbc.errors import ConfigError

__all__ = [
    "FaultSchedule",
    "SensorDropout",
    "SensorSpike",
    "SensorStuck",
    "SurfaceMoved",
    "SurfaceRemoved",
]


def _finite(name: str, value: float, minimum: float | None = None) -> float:
    v = float(value)
    if not math.isfinite(v) or (minimum is not None and v < minimum):
        bound = "" if minimum is None else f" ≥ {minimum}"
        raise ConfigError(f"must be a finite number{bound}, got {value!r}", field=name)
    return v


@dataclass(frozen=True)
class SurfaceMoved:
    """Surface ``surface`` translates by ``displacement`` [m] (world) from ``time`` [s] on.

    The move is linear over ``duration`` [s] (0: a jump). Displacements of several moves of the
    same surface add up.
    """

    surface: str
    time: float
    displacement: tuple[float, float, float]
    duration: float = 0.0

    def __post_init__(self) -> None:
        _finite("time", self.time)
        _finite("duration", self.duration, 0.0)
        d = tuple(_finite("displacement", x) for x in self.displacement)
        if len(d) != 3:
            raise ConfigError(
                f"must be a 3-vector [m], got {self.displacement!r}", field="displacement"
            )
        object.__setattr__(self, "displacement", d)

    def fraction(self, t: float) -> float:
        """How much of the move has happened at ``t`` [s], in [0, 1]."""
        if t < self.time:
            return 0.0
        if self.duration <= 0.0 or t >= self.time + self.duration:
            return 1.0
        return (t - self.time) / self.duration


@dataclass(frozen=True)
class SurfaceRemoved:
    """Surface ``surface`` is gone from ``time`` [s] on (no contact with it any more)."""

    surface: str
    time: float

    def __post_init__(self) -> None:
        _finite("time", self.time)


@dataclass(frozen=True)
class _SensorInterval:
    """A fault of channel ``channel`` over ``start`` ≤ t < ``end`` [s]."""

    channel: str
    start: float
    end: float

    def __post_init__(self) -> None:
        _check_interval(self.start, self.end)


@dataclass(frozen=True)
class SensorDropout(_SensorInterval):
    """Channel ``channel`` delivers no reading (NaN) for ``start`` ≤ t < ``end`` [s]."""


@dataclass(frozen=True)
class SensorStuck(_SensorInterval):
    """Channel ``channel`` repeats its last reading before ``start`` until ``end`` [s]."""


@dataclass(frozen=True)
class SensorSpike:
    """``value`` [N] is added to channel ``channel`` on the control tick nearest each of ``times``.

    The value may be anything a broken sensor or cable can deliver: 1e200, −1e300.
    """

    channel: str
    times: tuple[float, ...]
    value: float

    def __post_init__(self) -> None:
        times = tuple(_finite("times", t) for t in self.times)
        if not times:
            raise ConfigError("needs at least one time [s]", field="times")
        object.__setattr__(self, "times", times)
        _finite("value", self.value)


def _check_interval(start: float, end: float) -> None:
    _finite("start", start)
    _finite("end", end)
    if not end > start:
        raise ConfigError(f"end must be after start, got start={start}, end={end}", field="end")


Fault = SurfaceMoved | SurfaceRemoved | SensorDropout | SensorStuck | SensorSpike


class FaultSchedule:
    """The faults of one run (see the module docstring).

    Args:
        faults: the faults, in any order.
        surfaces: the plant's surface names (checked).
        channels: the plant's force channel names, in reading order (checked).
        control_period: T [s], for the tick a spike hits.
    """

    def __init__(
        self,
        faults: Sequence[Fault],
        surfaces: Sequence[str],
        channels: Sequence[str],
        control_period: float,
    ) -> None:
        self.faults = tuple(faults)
        self.T = float(control_period)
        self._channels = tuple(channels)
        for f in self.faults:
            if isinstance(f, SurfaceMoved | SurfaceRemoved) and f.surface not in surfaces:
                raise ConfigError(
                    f"unknown surface '{f.surface}'; surfaces: {', '.join(surfaces)}",
                    field="surface",
                )
            if not isinstance(f, SurfaceMoved | SurfaceRemoved) and f.channel not in channels:
                raise ConfigError(
                    f"unknown force channel '{f.channel}'; channels: {', '.join(channels)}",
                    field="channel",
                )
        self.moves: tuple[SurfaceMoved, ...] = tuple(
            f for f in self.faults if isinstance(f, SurfaceMoved)
        )
        self.removals: tuple[SurfaceRemoved, ...] = tuple(
            f for f in self.faults if isinstance(f, SurfaceRemoved)
        )
        self._sensor = tuple(
            (self._channels.index(f.channel), f)
            for f in self.faults
            if not isinstance(f, SurfaceMoved | SurfaceRemoved)
        )
        self.surfaces = tuple(sorted({f.surface for f in self.moves + self.removals}))
        self.reset()

    def __bool__(self) -> bool:
        """True when there is any fault."""
        return bool(self.faults)

    def reset(self) -> None:
        """Forget the held values of stuck channels."""
        self._held: dict[int, float] = {}
        self._last: NDArray[np.float64] | None = None

    def surface_state(self, surface: str, t: float) -> tuple[tuple[float, float, float], bool]:
        """Displacement [m] (world) of ``surface`` from its nominal place at ``t``, and removed."""
        dx = dy = dz = 0.0
        for f in self.moves:
            if f.surface == surface:
                a = f.fraction(t)
                dx += a * f.displacement[0]
                dy += a * f.displacement[1]
                dz += a * f.displacement[2]
        removed = any(f.surface == surface and t >= f.time for f in self.removals)
        return (dx, dy, dz), removed

    def corrupt(self, t: float, readings: NDArray[np.float64]) -> NDArray[np.float64]:
        """The readings [N] the controller gets at ``t`` [s] from the sensors' ``readings``.

        Call once per control tick, in time order (stuck channels remember the previous tick).
        """
        out = np.array(readings, dtype=np.float64)
        previous = self._last
        stuck_now: set[int] = set()
        for i, f in self._sensor:
            if isinstance(f, SensorStuck) and f.start <= t < f.end:
                stuck_now.add(i)
                if i not in self._held:
                    self._held[i] = float(out[i] if previous is None else previous[i])
                out[i] = self._held[i]
        for i in list(self._held):
            if i not in stuck_now:
                del self._held[i]
        for i, f in self._sensor:
            if isinstance(f, SensorSpike) and any(abs(t - s) < 0.5 * self.T for s in f.times):
                with np.errstate(over="ignore", invalid="ignore"):
                    out[i] = out[i] + f.value
        self._last = out.copy()
        for i, f in self._sensor:
            if isinstance(f, SensorDropout) and f.start <= t < f.end:
                out[i] = math.nan
        return out
