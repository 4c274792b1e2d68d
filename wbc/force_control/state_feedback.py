"""Full-state feedback with a reference model (docs/design.md §10.2).

State x = [f, ḟ] ([N], [N/s]). The force is measured; the force rate is reconstructed from the
encoder velocity through the contact model, ḟ̂ = k̂_s ϑ (eq. 14). The control is

u = L_c f_d − L x̂,   f* = u − K_v ϑ   [m/s²]

with L placing a critically damped double pole z_d = e^{−ω_n T} (ω_n from t_s) on the ZOH model
of f̈ = k̂_s f* (velocity damping folded in), and L_c the DC-gain compensation. There is no
integral action: a constant input disturbance d [m/s²] leaves a steady-state error ≈ d/L₁.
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
from wbc.force_control.design import reference_feedback

__all__ = ["StateFeedbackController", "StateFeedbackDesign", "check_reference_model"]


def check_reference_model(t_s: float, criterion: float, K_v: float) -> None:
    """Validate the shared reference-model fields (t_s [s], criterion, K_v [1/s])."""
    if not (math.isfinite(t_s) and t_s > 0.0):
        raise ConfigError(f"must be a settling time > 0 [s], got {t_s!r}", field="t_s")
    if not 0.0 < criterion < 1.0:
        raise ConfigError(f"must be in (0, 1), got {criterion!r}", field="criterion")
    if not (math.isfinite(K_v) and K_v >= 0.0):
        raise ConfigError(f"must be a damping gain ≥ 0 [1/s], got {K_v!r}", field="K_v")


@dataclass(frozen=True)
class StateFeedbackDesign:
    """Design of the full-state feedback controller.

    t_s: settling time [s] of the reference model (default 0.23); criterion: band (default 0.02,
        ω_n = 5.834/t_s). K_v: velocity damping [1/s] (default 0). contact_loss: see
        ContactLossDesign (None disables it). reading_guard: which readings are refused (a
        refused reading is a dropout: the last accepted one is held).
    """

    t_s: float = 0.23
    criterion: float = 0.02
    K_v: float = 0.0
    contact_loss: ContactLossDesign | None = field(default_factory=ContactLossDesign)
    reading_guard: ReadingGuardDesign = field(default_factory=ReadingGuardDesign)

    def __post_init__(self) -> None:
        check_reference_model(self.t_s, self.criterion, self.K_v)


class StateFeedbackController(ForceControllerBase):
    """Pole-placement force control on [f, k̂_s ϑ] with DC-gain compensation.

    Attributes after construction: Phi (2, 2), Gamma (2, 1) the model, L (2,) [(m/s²)/N,
    (m/s²)/(N/s)], L_c [(m/s²)/N].
    """

    def __init__(self, design: StateFeedbackDesign, T: float, k_s: float) -> None:
        super().__init__(design, T, k_s)
        self.design = design
        self.K_v = float(design.K_v)
        self.Phi, self.Gamma, self.L, self.L_c = reference_feedback(
            self.T, self.k_s, self.K_v, design.t_s, design.criterion
        )
        self.reset()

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
        refused reading holds the last accepted one.
        """
        self._observe(f_measured, f_desired, velocity, position, f_sensor)
        mon = self._monitor
        if mon.lost:
            self._f_star = mon.approach_command(velocity, position)
            return self._f_star
        if mon.just_regained:
            mon.start_ramp(self._f_measured)
        L = self.L
        u = (
            self.L_c * mon.reference(f_desired)
            - L[0] * self._f_measured
            - L[1] * self.k_s * velocity
        )
        self._f_star = float(u - self.K_v * velocity)
        mon.record_command(self._f_star)
        return self._f_star

    @property
    def status(self) -> ForceControllerStatus:
        """Return the status after the last tick."""
        return self._status(
            noise_variance=None,
            integrator=None,
            integrating=False,
            force_estimate=self._f_measured,
            reading_rejected=self._guard.rejected,
            rejected_readings=self._guard.rejected_count,
        )
