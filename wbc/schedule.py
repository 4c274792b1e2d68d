"""Contact switches during a run: supports and force-controlled contacts released or engaged.

A switch never steps a force. Each switched name has an engagement ``w(t)`` in [0, 1] that moves
between its levels along a smoothstep ``3s² − 2s³`` (s the fraction of the ramp done), so the
force it scales and that force's rate are continuous at both ends of the ramp:

- a force-controlled contact's desired force is ``w(t) f_d(t)``; once released (w = 0) and its
  reading above twice the loss threshold (−1 N by default, clear of the loss test), it is
  parked: its force controller is left alone and its contact-space command only damps the
  normal velocity (the hand rests on the surface, touching lightly); an engage restarts the
  controller (:meth:`ForceController.reset`) and ramps the desired force from the reading at
  that tick to ``f_d`` (so the first command matches the force there is);
- a support's normal-force bound is ``w(t)`` × its full bound (its ``max_normal_force``, or the
  robot's weight when unbounded); released to ``load``, w ends at ``load``; the QP keeps the
  support's wrench inside the cone with that bound, the other supports take the rest.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

#: gravity [m/s²] of the weight a support's load fraction refers to
GRAVITY = 9.81


@dataclass(frozen=True)
class Switch:
    """One ramp of a name's engagement: from ``start`` to ``end`` over [at, at + ramp] [s]."""

    name: str
    at: float
    ramp: float
    start: float
    end: float

    def level(self, t: float) -> float:
        """The engagement at ``t`` [s] (inside or after the ramp)."""
        s = min(max((t - self.at) / self.ramp, 0.0), 1.0)
        return self.start + (self.end - self.start) * s * s * (3.0 - 2.0 * s)


class SwitchSchedule:
    """The engagement of every switched support and contact over time.

    Args:
        switches: (name, at [s], ramp [s], engage, load) in any order; a name's switches must
            alternate (validated by the scenario spec). A name whose first switch is an engage
            starts released.

    """

    def __init__(self, switches: Iterable[tuple[str, float, float, bool, float]]) -> None:
        by_name: dict[str, list[tuple[float, float, bool, float]]] = {}
        for name, at, ramp, engage, load in switches:
            if not (math.isfinite(at) and at >= 0.0 and math.isfinite(ramp) and ramp > 0.0):
                raise ValueError(f"switch of '{name}': at ≥ 0 and ramp > 0 [s] needed")
            by_name.setdefault(name, []).append((float(at), float(ramp), bool(engage), load))
        self.ramps: dict[str, tuple[Switch, ...]] = {}
        self.initial: dict[str, float] = {}
        for name, items in by_name.items():
            items.sort(key=lambda x: x[0])
            level = 0.0 if items[0][2] else 1.0
            self.initial[name] = level
            out = []
            for at, ramp, engage, load in items:
                end = 1.0 if engage else float(load)
                out.append(Switch(name, at, ramp, level, end))
                level = end
            self.ramps[name] = tuple(out)

    @property
    def names(self) -> tuple[str, ...]:
        """Every switched name."""
        return tuple(self.ramps)

    def level(self, name: str, t: float) -> float:
        """Engagement of ``name`` at ``t`` [s]: 1 engaged, 0 released (1 if never switched)."""
        ramps = self.ramps.get(name)
        if ramps is None:
            return 1.0
        level = self.initial[name]
        for sw in ramps:
            if t < sw.at:
                break
            level = sw.level(t)
        return level

    def starts(self, name: str, t: float, dt: float) -> bool:
        """True when an engage of ``name`` starts in the tick [t, t + dt)."""
        return any(sw.end > sw.start and t <= sw.at < t + dt for sw in self.ramps.get(name, ()))

    def intervals(self) -> list[list[float]]:
        """[start, end] [s] of every ramp, in time order (the reference moves smoothly there)."""
        ramps = sorted((sw.at, sw.at + sw.ramp) for r in self.ramps.values() for sw in r)
        return [[a, b] for a, b in ramps]

    def times(self) -> list[float]:
        """Start and end [s] of every ramp, sorted (where torque jumps would show)."""
        ramps = [sw for r in self.ramps.values() for sw in r]
        return sorted({x for sw in ramps for x in (sw.at, sw.at + sw.ramp)})


def support_bound(max_normal_force: float, weight: float, level: float) -> float:
    """The normal-force bound [N] of a support at engagement ``level`` in [0, 1].

    ``level`` × the support's full bound: its ``max_normal_force``, or ``weight`` [N] (the
    robot's) when that is infinite, a bound no standing support reaches. A support released to
    ``load`` ends at ``load`` × the full bound.
    """
    full = max_normal_force if math.isfinite(max_normal_force) else weight
    return max(0.0, level) * full


def from_spec(schedule: Sequence[object]) -> SwitchSchedule:
    """Build from validated ``SwitchSpec`` records."""
    return SwitchSchedule(
        (
            sw.target,  # type: ignore[attr-defined]
            sw.at,  # type: ignore[attr-defined]
            sw.ramp,  # type: ignore[attr-defined]
            sw.engage is not None,  # type: ignore[attr-defined]
            sw.load,  # type: ignore[attr-defined]
        )
        for sw in schedule
    )
