"""PI force control with velocity damping — the classical baseline (docs/design.md §10.3).

f* = −K_v ϑ + (K_p e + K_i ∫e dt) / k̂_s,   e = f_d − f   [N]

With k̂_s = k_s the continuous closed loop is s³ + K_v s² + K_p s + K_i; the default design puts a
triple pole at −ω (K_v = 3ω, K_p = 3ω², K_i = ω³) with ω chosen for the settling time t_s of the
nominal loop (f/f_d = (K_p s + K_i)/(s + ω)³, whose step response depends on ω t only).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from wbc.errors import ConfigError
from wbc.force_control.base import (
    ContactLossDesign,
    ForceControllerBase,
    ForceControllerStatus,
    ReadingGuardDesign,
)
from wbc.force_control.design import pi_settling_constant

__all__ = ["PIController", "PIDesign"]


@dataclass(frozen=True)
class PIDesign:
    """Design of the PI baseline.

    t_s: settling time [s] of the nominal loop (default 0.23, the paper's) under ``criterion``
        (band, default 0.02 = 2 %); ignored when explicit gains are given.
    K_v [1/s], K_p [1/s²], K_i [1/s³]: explicit gains; give all three or none (default None: the
        triple-pole design from t_s, ω = c/t_s with c = ω t_s of (3s + 1)/(s + 1)³ ≈ 7.889 for
        2 %; t_s = 0.23 s → ω ≈ 34.3 rad/s, K_v ≈ 102.9, K_p ≈ 3.53e3, K_i ≈ 4.04e4; the reference
        design's ω = 34 of docs/design.md §10.6 is within 1 %).
    contact_loss: loss detection and approach (default ContactLossDesign()); None disables it.
    reading_guard: which readings are refused (default ReadingGuardDesign()); a refused reading
        is a dropout: the last accepted one is held and the integral frozen.
    """

    t_s: float = 0.23
    criterion: float = 0.02
    K_v: float | None = None
    K_p: float | None = None
    K_i: float | None = None
    contact_loss: ContactLossDesign | None = field(default_factory=ContactLossDesign)
    reading_guard: ReadingGuardDesign = field(default_factory=ReadingGuardDesign)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.t_s) and self.t_s > 0.0):
            raise ConfigError(f"must be a settling time > 0 [s], got {self.t_s!r}", field="t_s")
        if not 0.0 < self.criterion < 1.0:
            raise ConfigError(f"must be in (0, 1), got {self.criterion!r}", field="criterion")
        given = [g is not None for g in (self.K_v, self.K_p, self.K_i)]
        if any(given) and not all(given):
            missing = [n for n, g in zip(("K_v", "K_p", "K_i"), given, strict=True) if not g]
            raise ConfigError(
                f"give all of K_v, K_p, K_i or none; missing {', '.join(missing)}",
                field=missing[0],
            )
        for name in ("K_v", "K_p", "K_i"):
            g = getattr(self, name)
            if g is not None and not (math.isfinite(g) and g >= 0.0):
                raise ConfigError(f"must be a finite gain ≥ 0, got {g!r}", field=name)

    def gains(self) -> tuple[float, float, float]:
        """Return (K_v [1/s], K_p [1/s²], K_i [1/s³])."""
        if self.K_v is not None and self.K_p is not None and self.K_i is not None:
            return float(self.K_v), float(self.K_p), float(self.K_i)
        w = pi_settling_constant(self.criterion) / self.t_s
        return 3.0 * w, 3.0 * w * w, w**3


class PIController(ForceControllerBase):
    """PI force control with velocity damping, anti-windup and contact-loss handling.

    Built from ``design``, the servo period ``T`` [s] and the model stiffness ``k_s`` = k̂_s
    [N/m]. The integral is the rectangle sum ∫e ≈ Σ e_k T, including the current tick.
    """

    def __init__(self, design: PIDesign, T: float, k_s: float) -> None:
        super().__init__(design, T, k_s)
        self.design = design
        self.K_v, self.K_p, self.K_i = design.gains()
        self.reset()

    def reset(self) -> None:
        """Zero the integral and the flags."""
        super().reset()
        self._integral = 0.0
        self._last_increment = 0.0
        self._snapshot = 0.0

    def set_saturated(self, saturated: bool) -> None:
        """Freeze the integral while the torque limits saturate; undo the last increment."""
        if saturated:
            self._integral -= self._last_increment
            self._last_increment = 0.0
        self._saturated = bool(saturated)

    def update(
        self,
        f_measured: float,
        f_desired: float,
        velocity: float,
        position: float | None = None,
        f_sensor: float | None = None,
        variance: float | None = None,
    ) -> float:
        """Return f* [m/s²] for this tick (forces [N], velocity ϑ [m/s], docs/design.md §1 signs).

        ``position``: the contact point along the normal [m] (kinematic loss test), or None.
        ``f_sensor``: the raw reading [N] when ``f_measured`` is a fused one (the loss tests
        use it: a fusion's deflection model assumes the surface is still there), or None.
        ``variance``: the reading's stated variance [N²]; accepted and ignored (this controller
        does not weigh its reading). A
        refused reading (see :class:`ReadingGuardDesign`) holds the last accepted one and
        freezes the integral for this tick.
        """
        f = self._observe(f_measured, f_desired, velocity, position, f_sensor)
        mon = self._monitor
        if f is not None and not mon.lost and (mon.pulling_ticks == 1 or mon.built):
            self._snapshot = self._integral  # the value to fall back to if the contact is lost
        if mon.just_lost:
            self._integral = self._snapshot  # forget what was integrated while the force faded
        if mon.lost:
            self._last_increment = 0.0
            self._f_star = mon.approach_command(velocity, position)
            return self._f_star
        if mon.just_regained:
            mon.start_ramp(self._f_measured)
        e = mon.reference(f_desired) - self._f_measured
        if self._saturated or f is None:
            self._last_increment = 0.0
        else:
            self._last_increment = e * self.T
            self._integral += self._last_increment
        self._f_star = -self.K_v * velocity + (self.K_p * e + self.K_i * self._integral) / self.k_s
        mon.record_command(self._f_star)
        return self._f_star

    @property
    def status(self) -> ForceControllerStatus:
        """Return the status after the last tick (integrator = ∫e dt [N·s])."""
        return self._status(
            noise_variance=None,
            integrator=self._integral,
            integrating=not (self._monitor.lost or self._saturated),
            force_estimate=self._f_measured,
            reading_rejected=self._guard.rejected,
            rejected_readings=self._guard.rejected_count,
        )
