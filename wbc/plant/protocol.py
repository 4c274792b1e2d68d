"""The plant protocol: what a controller loop may ask of a simulated (or real) robot.

Controllers never see the plant's internals (docs/design.md §9): each control tick they get the
joint readings (t, q, v) and the measured contact forces, and return joint torques. The plant's full
internal state (:class:`PlantState`) exists so a run can be saved and resumed bit-for-bit.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

__all__ = ["ContactForce", "JointReading", "Plant", "PlantState"]


def _frozen_copy(a: NDArray[np.float64] | None) -> NDArray[np.float64] | None:
    if a is None:
        return None
    out = np.array(a, dtype=np.float64, copy=True)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class JointReading:
    """What the joint encoders report at the end of a control period.

    Attributes:
        t: time [s].
        q: joint configuration as measured (quantised if the encoders quantise), shape (nq,).
        v: joint velocity as measured [rad/s or m/s], shape (nv,).
    """

    t: float
    q: NDArray[np.float64]
    v: NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class ContactForce:
    """The true interaction at one active contact pair (geometry, surface).

    Attributes:
        geometry: name of the robot contact geometry (sphere or capsule).
        surface: name of the environment surface.
        force: force the ROBOT exerts ON the environment [N], world axes, shape (3,)
            (docs/design.md §1: its projection on ``normal`` is negative when pressing).
        point: contact point on the robot body [m], world, shape (3,).
        normal: surface normal out of the environment toward the robot, world, shape (3,).
        penetration: spring compression [m] (≥ 0).
        sliding_speed: tangential speed of the contact point relative to the surface [m/s].
        sticking: True while the friction force stays inside the stiction bound.
    """

    geometry: str
    surface: str
    force: NDArray[np.float64]
    point: NDArray[np.float64]
    normal: NDArray[np.float64]
    penetration: float
    sliding_speed: float
    sticking: bool

    @property
    def normal_force(self) -> float:
        """Normal component nᵀF [N] (pressing is negative, docs/design.md §1)."""
        return float(self.normal @ self.force)


@dataclass(frozen=True, eq=False)
class PlantState:
    """Everything needed to resume a run bit-for-bit.

    Attributes:
        t: time [s].
        q: true joint configuration, shape (nq,).
        v: true joint velocity, shape (nv,); ``None`` means at rest.
        anchors: stiction anchors of the friction model, one world point per contact pair [m],
            shape (P, 3); ``None`` means "no pair is anchored yet" (a fresh start).
        anchor_active: which pairs hold an anchor, shape (P,); ``None`` together with ``anchors``.
        rng_state: the numpy ``Generator``'s bit-generator state; ``None`` re-seeds the plant's
            generator from its seed.
        sensor_buffer: past force measurements kept for the sensor delay, shape (delay + 1, m),
            oldest first; ``None`` starts the buffer from a fresh measurement.
        tick: number of control periods since the start of the run.
    """

    t: float
    q: NDArray[np.float64]
    v: NDArray[np.float64] | None = None
    anchors: NDArray[np.float64] | None = None
    anchor_active: NDArray[np.bool_] | None = None
    rng_state: Mapping[str, Any] | None = field(default=None, compare=False)
    sensor_buffer: NDArray[np.float64] | None = None
    tick: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "q", _frozen_copy(self.q))
        object.__setattr__(self, "v", _frozen_copy(self.v))
        object.__setattr__(self, "anchors", _frozen_copy(self.anchors))
        object.__setattr__(self, "sensor_buffer", _frozen_copy(self.sensor_buffer))
        if self.anchor_active is not None:
            active = np.array(self.anchor_active, dtype=bool, copy=True)
            active.setflags(write=False)
            object.__setattr__(self, "anchor_active", active)

    @classmethod
    def initial(
        cls, q: NDArray[np.float64], v: NDArray[np.float64] | None = None, t: float = 0.0
    ) -> PlantState:
        """A fresh start at (q, v): no stiction anchors, generator re-seeded, sensors refilled.

        Args:
            q: joint configuration, shape (nq,).
            v: joint velocity, shape (nv,); ``None`` means at rest.
            t: start time [s].
        """
        return cls(t=float(t), q=q, v=v)


@runtime_checkable
class Plant(Protocol):
    """A robot in an environment, advanced one control period at a time.

    The torque is held constant over the control period (zero-order hold).
    """

    @property
    def control_period(self) -> float:
        """Control period [s] over which one :meth:`step` holds the torque."""
        ...

    @property
    def channel_names(self) -> tuple[str, ...]:
        """Names of the force channels, in the order of :meth:`measured_forces`."""
        ...

    def reset(self, state: PlantState) -> JointReading:
        """Restart from ``state`` and return the encoder readings there."""
        ...

    def step(self, tau: NDArray[np.float64]) -> JointReading:
        """Apply actuated torques ``tau`` [N·m], shape (nu,), for one control period."""
        ...

    def measured_forces(self) -> NDArray[np.float64]:
        """Per-channel sensor readings [N], shape (m,), pressing negative (docs/design.md §1)."""
        ...

    def true_contact_forces(self) -> tuple[ContactForce, ...]:
        """True forces of every active contact pair, robot on environment, world axes."""
        ...

    def save_state(self) -> PlantState:
        """The full internal state, for :meth:`reset` to resume bit-for-bit."""
        ...

    @property
    def pairs(self) -> tuple[tuple[str, str], ...]:
        """The simulated (geometry, surface) pairs."""
        ...

    def true_channel_forces(self) -> NDArray[np.float64]:
        """True normal force of each channel's own pair [N], shape (m,)."""
        ...

    def true_sensor_readings(self) -> NDArray[np.float64]:
        """What each channel's sensor sees without noise, bias or delay [N], shape (m,)."""
        ...

    def measured_wrenches(self) -> NDArray[np.float64]:
        """This tick's reading of every six-axis sensor, its own axes [N, N·m], shape (S, 6)."""
        ...

    def wrench_noise_variances(self) -> NDArray[np.float64]:
        """The per-axis noise variances of :meth:`measured_wrenches` [N², N²·m²], (S, 6)."""
        ...
