"""Actuation model of the plant: torque limits, joint friction and torque noise.

The commanded torque of a control tick is clipped to the limits and perturbed by noise once per
tick (then held, zero-order hold); joint friction acts on every physics substep::

    τ_joint = clip(τ_cmd, −τ_max, τ_max) + w − b_v q̇ − τ_c tanh(q̇ / v_c)

with w ~ N(0, σ²) per tick, viscous coefficient b_v [N·m·s/rad], Coulomb torque τ_c [N·m]
smoothed over the velocity scale v_c [rad/s].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from wbc.errors import ConfigError

__all__ = ["Actuation"]


def _opt_vec(name: str, value: float | NDArray[np.float64] | None, nu: int) -> NDArray | None:
    if value is None:
        return None
    arr = np.broadcast_to(np.asarray(value, dtype=np.float64), (nu,)).copy()
    if np.any(arr < 0.0) or np.any(np.isnan(arr)):
        raise ConfigError(f"actuation: {name} must be ≥ 0, got {value!r}", field=name)
    return arr


@dataclass(frozen=True, eq=False)
class Actuation:
    """Actuator and joint-friction settings (all optional).

    Attributes:
        torque_limits: symmetric limits |τ| ≤ τ_max [N·m], scalar or shape (nu,); ``None`` uses
            the plant model's limits.
        viscous: viscous friction b_v [N·m·s/rad], scalar or (nu,); ``None`` means none.
        coulomb: Coulomb friction τ_c [N·m], scalar or (nu,); ``None`` means none.
        coulomb_velocity: tanh smoothing velocity v_c [rad/s] of the Coulomb term (> 0).
        torque_noise_std: standard deviation σ of the per-tick torque noise [N·m], scalar or
            (nu,); ``None`` means none.
    """

    torque_limits: float | NDArray[np.float64] | None = None
    viscous: float | NDArray[np.float64] | None = None
    coulomb: float | NDArray[np.float64] | None = None
    coulomb_velocity: float = 0.01
    torque_noise_std: float | NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        if not self.coulomb_velocity > 0.0:
            raise ConfigError("actuation: coulomb_velocity must be > 0 [rad/s]")


class ActuationModel:
    """:class:`Actuation` resolved for a model with ``nu`` actuated dofs."""

    def __init__(self, spec: Actuation, nu: int, model_limits: NDArray[np.float64]) -> None:
        self.nu = nu
        limits = _opt_vec("torque_limits", spec.torque_limits, nu)
        self.limits = (
            np.asarray(model_limits, dtype=np.float64).copy() if limits is None else limits
        )
        if self.limits.shape != (nu,):
            raise ConfigError(
                f"actuation: torque limits need shape ({nu},), got {self.limits.shape}"
            )
        self._neg_limits = -self.limits
        self.viscous = _opt_vec("viscous", spec.viscous, nu)
        self.coulomb = _opt_vec("coulomb", spec.coulomb, nu)
        self.inv_vc = 1.0 / spec.coulomb_velocity
        self.noise_std = _opt_vec("torque_noise_std", spec.torque_noise_std, nu)
        self.has_friction = self.viscous is not None or self.coulomb is not None
        # −b_v: (−b)·v rounds exactly like −(b·v), so friction() is one ufunc call shorter
        self._neg_viscous = None if self.viscous is None else -self.viscous

    def applied(self, tau_cmd: NDArray[np.float64], rng: np.random.Generator) -> NDArray:
        """Torque held over the control period [N·m], shape (nu,): clipped, plus noise."""
        tau = np.minimum(np.maximum(tau_cmd, self._neg_limits), self.limits)  # np.clip's values
        if self.noise_std is not None:
            tau = tau + self.noise_std * rng.standard_normal(self.nu)
        return tau

    def friction(self, v_act: NDArray[np.float64]) -> NDArray[np.float64]:
        """Joint friction torque opposing motion [N·m], shape (nu,), at actuated velocities."""
        neg = self._neg_viscous
        out = neg * v_act if neg is not None else np.zeros(self.nu)
        if self.coulomb is not None:
            out -= self.coulomb * np.tanh(v_act * self.inv_vc)
        return out
