"""The per-contact force controller interface, its status value type and contact-loss handling.

One controller runs per contact force channel (DESIGN §6). After decoupling (eqs. 11–15) the
channel is the linear plant f̈ = k_s f*, sampled at the servo period T. Every tick the caller passes

- ``f_measured`` [N]: the measured contact force along the normal, DESIGN §1 sign (pressing < 0);
- ``f_desired`` [N]: the reference, same sign convention;
- ``velocity`` ϑ = nᵀv [m/s]: the contact point's velocity along the normal, world frame, from the
  encoders (ϑ < 0 moves into the environment);

and gets back f* [m/s²], the commanded ϑ̇_c along the normal (eq. 12–13).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from wbc.errors import ConfigError, InvalidState

__all__ = [
    "ContactLossDesign",
    "ContactMonitor",
    "ForceController",
    "ForceControllerStatus",
    "check_measurement",
]


@dataclass(frozen=True)
class ForceControllerStatus:
    """What a force channel reports after a tick.

    contact_lost: the measured force has stayed on the pulling side of the threshold long enough;
        the channel has frozen its integrator / active state and commands an approach velocity.
    noise_variance: the measurement-noise variance R_k in use [N²] (None for controllers that do
        not estimate it).
    integrator: the integral-action state — PI: the force-error integral ∫e dt [N·s]; AOB: the
        active state p̂ (input-referred disturbance) [m/s²]; None for plain state feedback.
    integrating: False while the integrator is frozen (contact lost or torque limits saturated).
    saturated: the last value given to ``set_saturated``.
    f_star: the last command returned [m/s²] (0 before the first tick).
    force_estimate: the channel's best estimate of the contact force [N]: the observer's f̂ for
        the AOB, the last measurement otherwise (the f̂_c of eq. 11).
    """

    contact_lost: bool
    noise_variance: float | None
    integrator: float | None
    integrating: bool
    saturated: bool
    f_star: float
    force_estimate: float = 0.0


@runtime_checkable
class ForceController(Protocol):
    """A stateful per-contact force controller; all its state lives in the instance."""

    T: float
    k_s: float

    def update(self, f_measured: float, f_desired: float, velocity: float) -> float:
        """Advance one servo tick and return f* [m/s²] (see the module docstring for units)."""
        ...

    def reset(self) -> None:
        """Forget all state; the next ``update`` initialises from its measurement."""
        ...

    def set_saturated(self, saturated: bool) -> None:
        """Tell the controller whether the torque limits clipped the last command (anti-windup).

        Call it after the torque stage of each tick. While True, integral action is frozen, and the
        integration of the tick that led to saturation is undone.
        """
        ...

    @property
    def status(self) -> ForceControllerStatus:
        """Return the status after the last tick."""
        ...


@dataclass(frozen=True)
class ContactLossDesign:
    """How a channel detects a lost contact and re-approaches (DESIGN §1: f > 0 is pulling).

    threshold: [N] the contact counts as gone while f_measured > threshold (default −0.5 N: a
        contact force near 0 means no contact).
    ticks: number of consecutive ticks on the pulling side before the loss is declared (default
        10, i.e. 20 ms at 500 Hz; robust against noise of a sliding contact).
    approach_speed: v_approach [m/s] > 0, the speed along −n toward the environment (default 0.02).
    approach_gain: k_v [1/s] of the velocity loop f* = −k_v (ϑ − ϑ_approach) (default 20).
    max_accel: a_max [m/s²], bound on |f*| while approaching (default 2).
    """

    threshold: float = -0.5
    ticks: int = 10
    approach_speed: float = 0.02
    approach_gain: float = 20.0
    max_accel: float = 2.0

    def __post_init__(self) -> None:
        if not math.isfinite(self.threshold):
            raise ConfigError(f"must be finite [N], got {self.threshold!r}", field="threshold")
        if isinstance(self.ticks, bool) or not isinstance(self.ticks, int) or self.ticks < 1:
            raise ConfigError(f"must be an integer ≥ 1, got {self.ticks!r}", field="ticks")
        for name in ("approach_speed", "approach_gain", "max_accel"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0.0):
                raise ConfigError(f"must be a finite number > 0, got {v!r}", field=name)


class ContactMonitor:
    """Counts ticks on the pulling side of the threshold and tracks the lost/regained state.

    ``observe(f_measured)`` updates the counters; then ``pulling_ticks`` (consecutive ticks above
    the threshold, 0 in firm contact), ``lost`` (loss declared), ``just_lost`` and ``just_regained``
    (transitions on this tick) describe the situation. Contact is regained on the first tick the
    force is back at or below the threshold.
    """

    def __init__(self, design: ContactLossDesign | None) -> None:
        self.design = design
        self.reset()

    def reset(self) -> None:
        """Start in contact."""
        self.pulling_ticks = 0
        self.lost = False
        self.just_lost = False
        self.just_regained = False

    def observe(self, f_measured: float) -> None:
        """Update with this tick's measured force [N]."""
        self.just_lost = False
        self.just_regained = False
        d = self.design
        if d is None:
            return
        if f_measured > d.threshold:
            self.pulling_ticks += 1
            if not self.lost and self.pulling_ticks >= d.ticks:
                self.lost = True
                self.just_lost = True
        else:
            self.pulling_ticks = 0
            if self.lost:
                self.lost = False
                self.just_regained = True

    def approach_command(self, velocity: float) -> float:
        """f* = −k_v (ϑ + v_approach), clipped to ±a_max [m/s²]; ϑ = ``velocity`` [m/s]."""
        d = self.design
        if d is None:  # pragma: no cover - only called when a loss was declared
            return 0.0
        f = -d.approach_gain * (velocity + d.approach_speed)
        return max(-d.max_accel, min(d.max_accel, f))


def check_measurement(f_measured: float, f_desired: float, velocity: float) -> None:
    """Raise InvalidState when a per-tick input is NaN or infinite."""
    if not (math.isfinite(f_measured) and math.isfinite(f_desired) and math.isfinite(velocity)):
        raise InvalidState(
            "force controller inputs must be finite: "
            f"f_measured={f_measured!r} [N], f_desired={f_desired!r} [N], "
            f"velocity={velocity!r} [m/s]"
        )
