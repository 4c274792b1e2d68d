"""Reference signals from their specs, through a registry keyed by the YAML ``type``."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from wbc import signals
from wbc.config import ReferenceSpec, SequenceRef
from wbc.errors import ConfigError

__all__ = ["SIGNAL_BUILDERS", "build_signal"]


def _sequence(spec: SequenceRef) -> signals.Signal:
    return signals.Sequence(
        tuple(
            (seg.at, seg.value if seg.signal is None else build_signal(seg.signal))
            for seg in spec.segments
        )
    )


#: reference ``type`` → the signal of its spec
SIGNAL_BUILDERS: dict[str, Callable[[Any], signals.Signal]] = {
    "constant": lambda s: signals.Constant(s.value),
    "step": lambda s: signals.Step(time=s.time, initial=s.initial, final=s.final),
    "square": lambda s: signals.Square(
        first=s.first, second=s.second, period=s.period, duty=s.duty, t_start=s.start
    ),
    "sine": lambda s: signals.Sine(
        amplitude=s.amplitude,
        frequency=s.frequency,
        offset=s.offset,
        phase=s.phase,
        t_start=s.start,
    ),
    "ramp": lambda s: signals.Ramp(initial=s.initial, final=s.final, t_start=s.start, t_end=s.end),
    "sequence": _sequence,
}


def build_signal(spec: ReferenceSpec | float | None) -> signals.Signal:
    """A :mod:`wbc.signals` signal from a reference spec, a plain number, or None (zero).

    Raises:
        ConfigError: a spec whose ``type`` has no builder (the message lists the known types).

    """
    if spec is None:
        return signals.Constant(0.0)
    if isinstance(spec, int | float):
        return signals.Constant(float(spec))
    kind = getattr(spec, "type", None)
    builder = SIGNAL_BUILDERS.get(kind) if isinstance(kind, str) else None
    if builder is None:
        raise ConfigError(
            f"unknown reference type {kind!r}; reference types: {', '.join(SIGNAL_BUILDERS)}",
            field="type",
        )
    return builder(spec)
