"""Scalar reference signals: constant, step, square wave, sine, ramp and piecewise sequences.

Every signal is a small frozen dataclass with ``value(t)``, ``derivative(t)`` and
``second_derivative(t)`` (analytic). Time ``t`` is in [s]; the value is in whatever unit the
consumer uses (a force channel reads [N], a joint task [rad], a position task [m]). Signals are
scalar on purpose: a task that needs a vector reference holds one signal per axis.

Discontinuous signals (steps, square waves) report zero derivatives everywhere: a reference with a
jump has no useful feed-forward velocity, and consumers must not differentiate through the jump.
At a kink (start or end of a ramp, start of a sine) the derivatives are the right-hand ones.

The paper's force references are expressible directly, for example (docs/design.md §13, pressing is
negative)::

    Step(time=1.0, initial=0.0, final=-10.0)            # a 10 N press
    Square(first=-5.0, second=-15.0, period=4.0)         # −5 N ↔ −15 N
    Sequence(((0.0, -5.0), (2.0, Step(0.5, -5.0, -15.0))))
"""

from __future__ import annotations

import math
from collections.abc import Sequence as _Seq
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from wbc.errors import ConfigError

__all__ = [
    "Constant",
    "Ramp",
    "Sequence",
    "Signal",
    "Sine",
    "Square",
    "Step",
    "as_signal",
    "sample",
]


@runtime_checkable
class Signal(Protocol):
    """A scalar reference r(t) with analytic first and second time derivatives."""

    def value(self, t: float) -> float:
        """Return r(t) at time ``t`` [s]."""
        ...

    def derivative(self, t: float) -> float:
        """Return ṙ(t) [unit/s]."""
        ...

    def second_derivative(self, t: float) -> float:
        """Return r̈(t) [unit/s²]."""
        ...


def _finite(name: str, x: float) -> float:
    try:
        xf = float(x)
    except (TypeError, ValueError):
        raise ConfigError(f"expected a real number, got {x!r}", field=name) from None
    if not math.isfinite(xf):
        raise ConfigError(f"expected a finite number, got {x!r}", field=name)
    return xf


def _positive(name: str, x: float) -> float:
    xf = _finite(name, x)
    if xf <= 0.0:
        raise ConfigError(f"must be > 0, got {x!r}", field=name)
    return xf


@dataclass(frozen=True)
class Constant:
    """A constant reference r(t) = ``level``."""

    level: float

    def __post_init__(self) -> None:
        _finite("level", self.level)

    def value(self, t: float) -> float:
        """Return the constant level."""
        return float(self.level)

    def derivative(self, t: float) -> float:
        """Return 0."""
        return 0.0

    def second_derivative(self, t: float) -> float:
        """Return 0."""
        return 0.0


@dataclass(frozen=True)
class Step:
    """A step from ``initial`` to ``final`` at ``time`` [s]; r(time) = final."""

    time: float
    initial: float
    final: float

    def __post_init__(self) -> None:
        _finite("time", self.time)
        _finite("initial", self.initial)
        _finite("final", self.final)

    def value(self, t: float) -> float:
        """Return ``initial`` before ``time`` and ``final`` from ``time`` on."""
        return float(self.final if t >= self.time else self.initial)

    def derivative(self, t: float) -> float:
        """Return 0 (the jump carries no feed-forward)."""
        return 0.0

    def second_derivative(self, t: float) -> float:
        """Return 0."""
        return 0.0


@dataclass(frozen=True)
class Square:
    """A square wave alternating between ``first`` and ``second``.

    Before ``t_start`` [s] the value is ``first``. From ``t_start`` on, each period [s] begins with
    ``first`` for ``duty · period`` and then holds ``second`` for the rest of the period.
    ``Square(first=-5, second=-15, period=4)`` is the paper's −5 N ↔ −15 N square.
    """

    first: float
    second: float
    period: float
    duty: float = 0.5
    t_start: float = 0.0

    def __post_init__(self) -> None:
        _finite("first", self.first)
        _finite("second", self.second)
        _positive("period", self.period)
        _finite("t_start", self.t_start)
        d = _finite("duty", self.duty)
        if not 0.0 < d < 1.0:
            raise ConfigError(f"must be in (0, 1), got {self.duty!r}", field="duty")

    def value(self, t: float) -> float:
        """Return ``first`` or ``second`` depending on the phase of ``t`` in the period."""
        if t < self.t_start:
            return float(self.first)
        phase = math.fmod(t - self.t_start, self.period) / self.period
        return float(self.first if phase < self.duty else self.second)

    def derivative(self, t: float) -> float:
        """Return 0 (the jumps carry no feed-forward)."""
        return 0.0

    def second_derivative(self, t: float) -> float:
        """Return 0."""
        return 0.0


@dataclass(frozen=True)
class Sine:
    """r(t) = offset + amplitude · sin(2π·frequency·(t − t_start) + phase) for t ≥ t_start.

    ``frequency`` in [Hz], ``phase`` in [rad]. Before ``t_start`` the value is held at
    offset + amplitude·sin(phase) with zero derivatives.
    """

    amplitude: float
    frequency: float
    offset: float = 0.0
    phase: float = 0.0
    t_start: float = 0.0

    def __post_init__(self) -> None:
        _finite("amplitude", self.amplitude)
        _positive("frequency", self.frequency)
        _finite("offset", self.offset)
        _finite("phase", self.phase)
        _finite("t_start", self.t_start)

    def _arg(self, t: float) -> float:
        return 2.0 * math.pi * self.frequency * (t - self.t_start) + self.phase

    def value(self, t: float) -> float:
        """Return the sine value at ``t``."""
        if t < self.t_start:
            return float(self.offset + self.amplitude * math.sin(self.phase))
        return float(self.offset + self.amplitude * math.sin(self._arg(t)))

    def derivative(self, t: float) -> float:
        """Return A·ω·cos(·) with ω = 2π·frequency [rad/s]; 0 before ``t_start``."""
        if t < self.t_start:
            return 0.0
        w = 2.0 * math.pi * self.frequency
        return float(self.amplitude * w * math.cos(self._arg(t)))

    def second_derivative(self, t: float) -> float:
        """Return −A·ω²·sin(·); 0 before ``t_start``."""
        if t < self.t_start:
            return 0.0
        w = 2.0 * math.pi * self.frequency
        return float(-self.amplitude * w * w * math.sin(self._arg(t)))


@dataclass(frozen=True)
class Ramp:
    """A linear ramp from ``initial`` at ``t_start`` to ``final`` at ``t_end`` [s], held outside."""

    initial: float
    final: float
    t_start: float
    t_end: float

    def __post_init__(self) -> None:
        _finite("initial", self.initial)
        _finite("final", self.final)
        t0 = _finite("t_start", self.t_start)
        t1 = _finite("t_end", self.t_end)
        if t1 <= t0:
            raise ConfigError(
                f"must be > t_start ({self.t_start!r}), got {self.t_end!r}", field="t_end"
            )

    @property
    def slope(self) -> float:
        """Return the slope (final − initial)/(t_end − t_start) [unit/s]."""
        return (self.final - self.initial) / (self.t_end - self.t_start)

    def value(self, t: float) -> float:
        """Return the ramp value at ``t``."""
        if t <= self.t_start:
            return float(self.initial)
        if t >= self.t_end:
            return float(self.final)
        return float(self.initial + self.slope * (t - self.t_start))

    def derivative(self, t: float) -> float:
        """Return the slope on [t_start, t_end) (right-hand derivative), 0 elsewhere."""
        return float(self.slope) if self.t_start <= t < self.t_end else 0.0

    def second_derivative(self, t: float) -> float:
        """Return 0."""
        return 0.0


def as_signal(x: Signal | float) -> Signal:
    """Return ``x`` if it is a signal, else ``Constant(x)``; raise ConfigError otherwise."""
    if isinstance(x, Signal):
        return x
    if isinstance(x, bool):
        raise ConfigError(f"expected a number or a signal, got {x!r}", field="signal")
    if isinstance(x, int | float | np.floating | np.integer):
        return Constant(float(x))
    raise ConfigError(
        f"expected a number or a signal (Constant, Step, Square, Sine, Ramp, Sequence), got {x!r}",
        field="signal",
    )


@dataclass(frozen=True)
class Sequence:
    """A piecewise signal: ``segments`` is a sequence of ``(t_start, signal_or_value)`` pairs.

    Segment i is active on [t_start_i, t_start_{i+1}); the last one stays active for ever. Each
    segment's signal is evaluated in *local* time ``t − t_start_i``, so a ``Step(0.5, a, b)`` inside
    a segment starting at 2 s steps at 2.5 s. Before the first start the first segment's value at
    local time 0 is held (with zero derivatives). Plain numbers become :class:`Constant`.
    Start times must be strictly increasing.
    """

    segments: tuple[tuple[float, Signal], ...]

    def __post_init__(self) -> None:
        segs = self.segments
        if isinstance(segs, str | bytes) or not isinstance(segs, _Seq | tuple | list):
            raise ConfigError(
                f"expected a list of (t_start, signal) pairs, got {segs!r}", field="segments"
            )
        if len(segs) == 0:
            raise ConfigError("needs at least one (t_start, signal) pair", field="segments")
        norm: list[tuple[float, Signal]] = []
        for i, seg in enumerate(segs):
            try:
                t0, sig = seg
            except (TypeError, ValueError):
                raise ConfigError(
                    f"expected a (t_start, signal) pair, got {seg!r}", field=f"segments[{i}]"
                ) from None
            t0f = _finite(f"segments[{i}].t_start", t0)
            if norm and t0f <= norm[-1][0]:
                raise ConfigError(
                    f"start times must increase strictly; {t0f} follows {norm[-1][0]}",
                    field=f"segments[{i}].t_start",
                )
            norm.append((t0f, as_signal(sig)))
        object.__setattr__(self, "segments", tuple(norm))

    def _locate(self, t: float) -> tuple[float, Signal, bool]:
        """Return (local time, signal, before_first)."""
        segs = self.segments
        if t < segs[0][0]:
            return 0.0, segs[0][1], True
        active = segs[0]
        for seg in segs[1:]:
            if t >= seg[0]:
                active = seg
            else:
                break
        return t - active[0], active[1], False

    def value(self, t: float) -> float:
        """Return the active segment's value at local time."""
        tl, sig, _ = self._locate(t)
        return float(sig.value(tl))

    def derivative(self, t: float) -> float:
        """Return the active segment's derivative (0 before the first segment)."""
        tl, sig, before = self._locate(t)
        return 0.0 if before else float(sig.derivative(tl))

    def second_derivative(self, t: float) -> float:
        """Return the active segment's second derivative (0 before the first segment)."""
        tl, sig, before = self._locate(t)
        return 0.0 if before else float(sig.second_derivative(tl))


def sample(signal: Signal, t: NDArray[np.float64]) -> NDArray[np.float64]:
    """Evaluate ``signal.value`` on an array of times ``t`` [s], shape (N,) → (N,)."""
    ts = np.asarray(t, dtype=float).ravel()
    return np.fromiter((signal.value(float(x)) for x in ts), dtype=float, count=ts.size)
