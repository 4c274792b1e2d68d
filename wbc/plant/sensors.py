"""Sensor models of the plant: force channels (wrist and environment sensors) and joint encoders.

A *force channel* is one scalar the controller receives per tick, defined by a contact pair
(geometry, surface), the sensor that sees it and a normal. As on the paper's PUMA (§4):

- a :class:`WristForceSensor` (the JR3 on the wrist) measures the 3D sum F_wrist of the forces of
  every contact of the tool geometries, in world axes; each of its channels reads
  n_channelᵀ F_wrist, so the friction at the board leaks into the table channel;
- an :class:`EnvironmentForceSensor` (the JR3 under the link-3 surface) measures the 3D sum of the
  forces on its surface, projected on the channel normal.

Either sensor can be the six-axis force/torque sensor the JR3 is: given a ``frame`` (wrist) or a
``point`` (environment) it also measures the moment of the forces it carries about that point,
and :meth:`ForceSensorSuite.sample_wrenches` gives the wrench [F; M] (force [N], moment [N·m]
about the sensor origin) in the sensor's axes, each axis with its own white noise: the force axes
follow the sensor's :class:`ForceNoise` (the same schedule and sliding growth as a channel, on the
fastest sliding speed of the contacts it carries), the moment axes the same standard deviation
times ``moment_arm`` [m]. The wrench is what lets a controller tell the forces of the two tool
tips apart (:mod:`wbc.force_control.wrench_estimation`); a channel of a six-axis sensor reads the
projection of the noisy wrench's force on its normal.

Readings follow docs/design.md §1 (force of the robot on the environment, pressing < 0), a bias
and white Gaussian noise whose variance follows a schedule of t and/or grows with the channel
pair's sliding speed (paper Fig. 8: ≈ 0.6 N² static, ≈ 100 N² sliding), with an optional delay.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from wbc.errors import ConfigError

__all__ = [
    "EnvironmentForceSensor",
    "ForceChannel",
    "ForceNoise",
    "ForceSensorSuite",
    "JointEncoders",
    "PiecewiseVariance",
    "WristForceSensor",
]


@dataclass(frozen=True)
class PiecewiseVariance:
    """Piecewise-constant variance schedule: ``variances[i]`` [N²] from ``times[i]`` [s] on.

    Before ``times[0]`` the first value holds.
    """

    times: tuple[float, ...]
    variances: tuple[float, ...]

    def __post_init__(self) -> None:
        times = tuple(float(x) for x in self.times)
        variances = tuple(float(x) for x in self.variances)
        if len(times) != len(variances) or not times:
            raise ConfigError("PiecewiseVariance: times and variances need the same length ≥ 1")
        if any(b < a for a, b in itertools.pairwise(times)):
            raise ConfigError("PiecewiseVariance: times must be non-decreasing", field="times")
        if any(v < 0.0 for v in variances):
            raise ConfigError("PiecewiseVariance: variances must be ≥ 0 [N²]", field="variances")
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "variances", variances)

    def __call__(self, t: float) -> float:
        """Variance [N²] at time ``t`` [s]."""
        idx = int(np.searchsorted(self.times, t, side="right")) - 1
        return self.variances[max(idx, 0)]


@dataclass(frozen=True)
class ForceNoise:
    """White measurement noise of a force channel.

    variance(t, s) = base(t) + (sliding_variance − base(t)) · min(1, s / sliding_speed_ref),
    base(t) = ``schedule(t)`` if given, else ``variance``; s is the sliding speed [m/s] of the
    channel's contact pair. Without ``sliding_variance`` the variance does not depend on s.

    Attributes:
        variance: static variance [N²] (paper: ≈ 0.6).
        sliding_variance: variance reached when sliding at ``sliding_speed_ref`` or faster [N²]
            (paper: ≈ 100); ``None`` disables the growth.
        sliding_speed_ref: sliding speed at which ``sliding_variance`` is reached [m/s].
        schedule: callable of t [s] returning the base variance [N²] (e.g.
            :class:`PiecewiseVariance`); ``None`` means the constant ``variance``.
    """

    variance: float = 0.0
    sliding_variance: float | None = None
    sliding_speed_ref: float = 0.01
    schedule: Callable[[float], float] | None = None

    def __post_init__(self) -> None:
        if not self.variance >= 0.0:
            raise ConfigError(f"ForceNoise: variance must be ≥ 0 [N²], got {self.variance}")
        if self.sliding_variance is not None and not self.sliding_variance >= 0.0:
            raise ConfigError("ForceNoise: sliding_variance must be ≥ 0 [N²]")
        if not self.sliding_speed_ref > 0.0:
            raise ConfigError("ForceNoise: sliding_speed_ref must be > 0 [m/s]")

    def variance_at(self, t: float, sliding_speed: float) -> float:
        """Noise variance [N²] at time ``t`` [s] and sliding speed [m/s]."""
        base = self.variance if self.schedule is None else float(self.schedule(t))
        if self.sliding_variance is None:
            return base
        ratio = sliding_speed / self.sliding_speed_ref
        return base + (self.sliding_variance - base) * (ratio if ratio < 1.0 else 1.0)


def _check_six_axis(name: str, noise: ForceNoise, moment_arm: float) -> None:
    if not isinstance(noise, ForceNoise):
        raise ConfigError(f"sensor '{name}': noise must be a ForceNoise", field="noise")
    if not (isinstance(moment_arm, int | float) and math.isfinite(moment_arm) and moment_arm > 0):
        raise ConfigError(
            f"sensor '{name}': moment_arm must be a number > 0 [m], got {moment_arm!r}",
            field="moment_arm",
        )


@dataclass(frozen=True)
class WristForceSensor:
    """A force sensor on the wrist: sums the forces of the contacts of ``geometries``.

    Attributes:
        name: sensor name.
        geometries: names of the tool geometries whose contact forces it carries.
        frame: the sensor frame on the robot; given, the sensor is six-axis and measures the
            wrench about the frame origin in the frame's axes. ``None``: the force sum only.
        noise: per-axis noise of the force axes of the wrench (six-axis only).
        moment_arm: moment-axis noise std over force-axis noise std [m] (six-axis only).
    """

    name: str
    geometries: tuple[str, ...]
    frame: str | None = None
    noise: ForceNoise = ForceNoise()
    moment_arm: float = 0.05

    def __post_init__(self) -> None:
        object.__setattr__(self, "geometries", tuple(self.geometries))
        _check_six_axis(self.name, self.noise, self.moment_arm)

    @property
    def six_axis(self) -> bool:
        """Whether the sensor measures the wrench (forces and moments)."""
        return self.frame is not None


@dataclass(frozen=True, eq=False)
class EnvironmentForceSensor:
    """A force sensor under an environment surface: sums every contact force on ``surface``.

    Attributes:
        name: sensor name.
        surface: surface it carries.
        point: the sensor origin in the world [m], shape (3,); given, the sensor is six-axis and
            measures the wrench about it in world axes (the sensor is fixed to the environment).
            ``None``: the force sum only.
        noise: per-axis noise of the force axes of the wrench (six-axis only).
        moment_arm: moment-axis noise std over force-axis noise std [m] (six-axis only).
    """

    name: str
    surface: str
    point: NDArray[np.float64] | None = None
    noise: ForceNoise = ForceNoise()
    moment_arm: float = 0.05

    def __post_init__(self) -> None:
        if self.point is not None:
            p = np.array(self.point, dtype=np.float64).reshape(-1)
            if p.shape != (3,) or not np.isfinite(p).all():
                raise ConfigError(f"sensor '{self.name}': point must be a finite 3-vector [m]")
            p.setflags(write=False)
            object.__setattr__(self, "point", p)
        _check_six_axis(self.name, self.noise, self.moment_arm)

    @property
    def six_axis(self) -> bool:
        """Whether the sensor measures the wrench (forces and moments)."""
        return self.point is not None


ForceSensor = WristForceSensor | EnvironmentForceSensor


@dataclass(frozen=True, eq=False)
class ForceChannel:
    """One scalar force measurement: the projection of a sensor's force on a normal.

    Attributes:
        name: channel name (what the controller's contact channel is called).
        geometry: robot geometry of the contact pair this channel is about.
        surface: environment surface of that pair.
        sensor: name of the sensor that measures it.
        normal: projection axis (world, out of the environment toward the robot); ``None`` uses
            the surface normal (Planes only).
        noise: white-noise model; default noise-free.
        bias: constant offset added to the reading [N].
        delay: delay in control ticks (≥ 0).
    """

    name: str
    geometry: str
    surface: str
    sensor: str
    normal: NDArray[np.float64] | None = None
    noise: ForceNoise = ForceNoise()
    bias: float = 0.0
    delay: int = 0

    def __post_init__(self) -> None:
        if self.normal is not None:
            n = np.asarray(self.normal, dtype=np.float64).reshape(-1)
            if n.shape != (3,) or not np.linalg.norm(n) > 1e-9:
                raise ConfigError(f"channel '{self.name}': normal must be a non-zero 3-vector")
            n = n / np.linalg.norm(n)
            n.setflags(write=False)
            object.__setattr__(self, "normal", n)
        if int(self.delay) != self.delay or self.delay < 0:
            raise ConfigError(f"channel '{self.name}': delay must be an integer ≥ 0 ticks")


class ForceSensorSuite:
    """All force channels of a plant, vectorised over contact pairs.

    Args:
        channels: the force channels, in output order.
        sensors: the sensors the channels refer to.
        pairs: the plant's contact pairs (geometry, surface), in its order.
        surface_normals: normal of every Plane surface by name (default channel normals).
    """

    def __init__(
        self,
        channels: Sequence[ForceChannel],
        sensors: Sequence[ForceSensor],
        pairs: Sequence[tuple[str, str]],
        surface_normals: Mapping[str, NDArray[np.float64]],
    ) -> None:
        self.channels = tuple(channels)
        names = [c.name for c in self.channels]
        if len(set(names)) != len(names):
            raise ConfigError(f"force channel names must be unique, got {names}")
        by_name = {s.name: s for s in sensors}
        if len(by_name) != len(sensors):
            raise ConfigError("force sensor names must be unique")
        pair_list = list(pairs)
        m, P = len(self.channels), len(pair_list)
        self.projection = np.zeros((m, P))  # row i: weights of pair forces seen by channel i
        self.normals = np.zeros((m, 3))
        self.pair_of_channel = np.zeros(m, dtype=np.intp)
        for i, ch in enumerate(self.channels):
            if ch.sensor not in by_name:
                raise ConfigError(
                    f"channel '{ch.name}': sensor '{ch.sensor}' unknown; "
                    f"sensors: {sorted(by_name)}",
                    field="sensor",
                )
            if (ch.geometry, ch.surface) not in pair_list:
                raise ConfigError(
                    f"channel '{ch.name}': pair ({ch.geometry}, {ch.surface}) is not simulated; "
                    f"pairs: {pair_list}",
                    field="geometry",
                )
            self.pair_of_channel[i] = pair_list.index((ch.geometry, ch.surface))
            if ch.normal is not None:
                self.normals[i] = ch.normal
            elif ch.surface in surface_normals:
                self.normals[i] = surface_normals[ch.surface]
            else:
                raise ConfigError(
                    f"channel '{ch.name}': surface '{ch.surface}' has no single normal; "
                    "give the channel a normal",
                    field="normal",
                )
            sensor = by_name[ch.sensor]
            for j, (g, s) in enumerate(pair_list):
                if isinstance(sensor, WristForceSensor):
                    seen = g in sensor.geometries
                else:
                    seen = s == sensor.surface
                self.projection[i, j] = 1.0 if seen else 0.0
        self.bias = np.array([c.bias for c in self.channels], dtype=np.float64)
        self.delays = np.array([c.delay for c in self.channels], dtype=np.intp)
        self.max_delay = int(self.delays.max()) if m else 0
        self._delay_rows = self.max_delay - self.delays  # delayed(): row and column of each reading
        self._columns = np.arange(m)
        self.noises = tuple(c.noise for c in self.channels)
        self._pair_list = [int(j) for j in self.pair_of_channel]
        self.names = tuple(names)
        # six-axis sensors: which pairs each carries, and the channels read through them
        self.wrench_sensors: tuple[ForceSensor, ...] = tuple(s for s in sensors if s.six_axis)
        S = len(self.wrench_sensors)
        self.wrench_projection = np.zeros((S, P))
        for k, sensor in enumerate(self.wrench_sensors):
            for j, (g, s) in enumerate(pair_list):
                carried = (
                    g in sensor.geometries
                    if isinstance(sensor, WristForceSensor)
                    else s == sensor.surface
                )
                self.wrench_projection[k, j] = 1.0 if carried else 0.0
        index = {s.name: k for k, s in enumerate(self.wrench_sensors)}
        self.wrench_channels = tuple(
            (i, index[ch.sensor]) for i, ch in enumerate(self.channels) if ch.sensor in index
        )
        self.wrench_names = tuple(s.name for s in self.wrench_sensors)

    def true_wrenches(
        self,
        pair_forces: NDArray[np.float64],
        pair_points: NDArray[np.float64],
        poses: Sequence[tuple[NDArray[np.float64], NDArray[np.float64]]],
        pair_couples: NDArray[np.float64] | None = None,
    ) -> NDArray[np.float64]:
        """Noise-free wrench of every six-axis sensor, in its axes, shape (S, 6).

        Row k is [F; M]: the force [N] the carried contacts exert on the environment and its
        moment [N·m] about the sensor origin, both in sensor axes.

        Args:
            pair_forces: force of the robot on the environment per pair [N], world, (P, 3).
            pair_points: contact point of each pair [m], world, (P, 3).
            poses: per six-axis sensor (R_world_sensor (3, 3), origin (3,) [m], world).
            pair_couples: the moment [N·m], world, (P, 3), of a pair's forces about its point
                when the pair touches at several points (Σ (p_c − p) × F_c over its contacts);
                ``None``: every pair acts at its one point.
        """
        out = np.zeros((len(self.wrench_sensors), 6))
        f0, f1, f2 = pair_forces.T
        for k, (R, o) in enumerate(poses):
            w = self.wrench_projection[k]
            F = w @ pair_forces
            r0, r1, r2 = (pair_points - o).T  # (p − o) × F, as np.cross computes it
            moments = np.empty_like(pair_forces)
            moments[:, 0] = r1 * f2 - r2 * f1
            moments[:, 1] = r2 * f0 - r0 * f2
            moments[:, 2] = r0 * f1 - r1 * f0
            M = w @ moments
            if pair_couples is not None:
                M = M + w @ pair_couples
            out[k, :3] = R.T @ F
            out[k, 3:] = R.T @ M
        return out

    def sample_wrench_readings(
        self,
        t: float,
        readings: NDArray[np.float64],
        variances: NDArray[np.float64],
        true: NDArray[np.float64],
        rotations: Sequence[NDArray[np.float64]],
        sliding_speeds: NDArray[np.float64] | Sequence[float],
        rng: np.random.Generator,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Noisy wrenches (S, 6) and their per-axis variances (S, 6), after the channels' draws.

        Draws each sensor's 6 axes (after :meth:`sample` drew the channels, the order every
        plant keeps, so that a seed gives the same noise on each), then overwrites, in place,
        the ``readings`` and ``variances`` of the channels of six-axis sensors: such a channel
        reads its sensor's noisy force projected on its normal, with the force axes' variance.

        Args:
            t: time [s].
            readings: this tick's channel readings from :meth:`sample` [N], (m,), overwritten.
            variances: their variances [N²], (m,), overwritten.
            true: :meth:`true_wrenches`, (S, 6).
            rotations: R_world_sensor per six-axis sensor, (3, 3) each.
            sliding_speeds: sliding speed per pair [m/s], (P,).
            rng: the plant's random generator.
        """
        wrench, wrench_var = self.sample_wrenches(t, true, sliding_speeds, rng)
        self.readings_from_wrenches(readings, wrench, rotations)
        for i, k in self.wrench_channels:
            variances[i] = wrench_var[k, 0]
        return wrench, wrench_var

    def wrench_variances(
        self, t: float, sliding_speeds: NDArray[np.float64] | Sequence[float]
    ) -> NDArray[np.float64]:
        """Per-axis noise variance of every six-axis sensor [N², N²·m²], shape (S, 6).

        The force axes follow the sensor's noise at the fastest sliding speed of the pairs it
        carries; the moment axes have ``moment_arm`` times the force axes' std.
        """
        speeds = np.asarray(sliding_speeds, dtype=np.float64)
        out = np.zeros((len(self.wrench_sensors), 6))
        for k, sensor in enumerate(self.wrench_sensors):
            carried = self.wrench_projection[k] > 0.0
            speed = float(speeds[carried].max()) if carried.any() else 0.0
            var = sensor.noise.variance_at(t, speed)
            out[k, :3] = var
            out[k, 3:] = var * sensor.moment_arm**2
        return out

    def sample_wrenches(
        self,
        t: float,
        true: NDArray[np.float64],
        sliding_speeds: NDArray[np.float64] | Sequence[float],
        rng: np.random.Generator,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Noisy wrenches (S, 6) from the true ones, and the per-axis variances used (S, 6)."""
        var = self.wrench_variances(t, sliding_speeds)
        return true + rng.standard_normal(var.shape) * np.sqrt(var), var

    def readings_from_wrenches(
        self,
        readings: NDArray[np.float64],
        wrenches: NDArray[np.float64],
        rotations: Sequence[NDArray[np.float64]],
    ) -> None:
        """Overwrite, in place, the readings of the channels of six-axis sensors [N].

        Such a channel reads the projection of its sensor's (noisy) force on the channel normal,
        plus the channel's bias: n_iᵀ R_world_sensor F_sensor + b_i.
        """
        for i, k in self.wrench_channels:
            readings[i] = self.normals[i] @ (rotations[k] @ wrenches[k, :3]) + self.bias[i]

    def true_readings(self, pair_forces: NDArray[np.float64]) -> NDArray[np.float64]:
        """Noise-free, undelayed sensor readings [N], shape (m,).

        Args:
            pair_forces: force of the robot on the environment per pair [N], world, shape (P, 3).
        """
        # F_sensor for channel i = sum_j projection[i, j] F_j; reading = n_iᵀ F_sensor
        return np.einsum("ij,jk,ik->i", self.projection, pair_forces, self.normals)

    def variances(
        self, t: float, sliding_speeds: NDArray[np.float64] | Sequence[float]
    ) -> NDArray[np.float64]:
        """Noise variance per channel [N²], shape (m,), at ``t`` [s] and pair sliding speeds."""
        return np.array(
            [
                noise.variance_at(t, float(sliding_speeds[j]))
                for noise, j in zip(self.noises, self._pair_list, strict=True)
            ]
        )

    def sample(
        self,
        t: float,
        pair_forces: NDArray[np.float64],
        sliding_speeds: NDArray[np.float64] | Sequence[float],
        rng: np.random.Generator,
        true: NDArray[np.float64] | None = None,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """One noisy, biased (undelayed) reading per channel [N] and the variances used [N²].

        ``true``: :meth:`true_readings` of ``pair_forces`` when the caller has it already.
        """
        var = self.variances(t, sliding_speeds)
        noise = rng.standard_normal(len(self.channels)) * np.sqrt(var)
        if true is None:
            true = self.true_readings(pair_forces)
        return true + self.bias + noise, var

    def delayed(self, buffer: NDArray[np.float64]) -> NDArray[np.float64]:
        """Readings out of a delay buffer of shape (max_delay + 1, m), oldest first."""
        if self.max_delay == 0:  # no delays: the newest row
            return buffer[-1].copy()
        return buffer[self._delay_rows, self._columns]


@dataclass(frozen=True, eq=False)
class JointEncoders:
    """Joint encoders with optional quantisation.

    Attributes:
        resolution: position quantum per configuration coordinate [rad or m], scalar or shape
            (nq,); ``None`` reads q exactly. Do not quantise a free-flyer's quaternion: give 0 there
            (0 means exact).
        velocity_resolution: velocity quantum [rad/s or m/s], scalar or shape (nv,); ``None`` or 0
            reads v exactly.
    """

    resolution: float | NDArray[np.float64] | None = None
    velocity_resolution: float | NDArray[np.float64] | None = None

    @staticmethod
    def _quantise(x: NDArray[np.float64], res: float | NDArray[np.float64] | None) -> NDArray:
        if res is None:
            return x.copy()
        r = np.broadcast_to(np.asarray(res, dtype=np.float64), x.shape)
        out = x.copy()
        mask = r > 0.0
        out[mask] = np.round(x[mask] / r[mask]) * r[mask]
        return out

    def read(
        self, q: NDArray[np.float64], v: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Measured (q, v) from the true ones (copies)."""
        return self._quantise(q, self.resolution), self._quantise(v, self.velocity_resolution)
