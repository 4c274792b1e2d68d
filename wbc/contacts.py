"""Contacts as Park & Khatib define them: rows ``nᵀJ`` of the contact operational space (eqs. 1–2).

A contact lives on any frame of the robot, at a point offset on that link, with a normal that
points out of the environment toward the robot (DESIGN §1). A point contact controls one normal
force; a line contact adds one moment row (the rotation it blocks), a plane contact two.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from wbc.errors import ConfigError
from wbc.model import FrameTerms, Kinematics, RobotModel, point_rows

Array = NDArray[np.float64]


class ContactType(enum.Enum):
    """Contact kinds of the paper's Fig. 4 and the number of rows each controls."""

    POINT = "point"
    LINE = "line"
    PLANE = "plane"

    @property
    def n_moments(self) -> int:
        """Number of moment rows: point 0, line 1, plane 2."""
        return {"point": 0, "line": 1, "plane": 2}[self.value]


@dataclass(frozen=True)
class ContactRows:
    """The linear terms one contact contributes to the contact space.

    Attributes:
        J: rows ``nᵀ J_p`` (force) and ``n_mᵀ J_ω`` (moments), shape (r, nv).
        drift: ``J̇ q̇`` of those rows [m/s², rad/s²], shape (r,).
        velocity: current ``J q̇`` of those rows, i.e. ϑ [m/s, rad/s], shape (r,).
        channels: channel names, ``<contact>`` for the force row, ``<contact>/m<k>`` for moments.

    """

    J: Array
    drift: Array
    velocity: Array
    channels: tuple[str, ...]


def _unit(v: Array, what: str, name: str) -> Array:
    v = np.asarray(v, dtype=float).reshape(-1)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ConfigError(f"contact '{name}': {what} must be 3 finite numbers, got {v}", field=what)
    norm = float(np.linalg.norm(v))
    if norm < 1e-9:
        raise ConfigError(f"contact '{name}': {what} has zero length", field=what)
    return v / norm


def tangent_basis(n: Array) -> Array:
    """Two unit vectors orthogonal to the unit vector ``n`` and to each other, shape (2, 3)."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    t1 = np.cross(n, helper)
    t1 /= np.linalg.norm(t1)
    return np.vstack([t1, np.cross(n, t1)])


class Contact:
    """One contact between a robot link and the environment.

    Args:
        name: channel name, unique in a controller.
        robot: the robot model the frame belongs to.
        frame: name of the frame (on any link) the contact point is fixed to.
        point: contact point in frame coordinates [m], shape (3,).
        normal: unit normal of the environment surface, world frame, pointing toward the robot.
        stiffness: model stiffness k̂_s of the spring model ḟ = k_s ϑ (eq. 14) [N/m], > 0.
        type: point, line or plane contact.
        priority: 0 is the highest; rows of lower priority are dropped first on rank loss.
        moment_axes: world axes of the blocked rotations, shape (n_moments, 3); a line contact
            needs one, a plane contact defaults to the two tangent axes of ``normal``.
        moment_stiffness: rotational stiffness for moment rows [N·m/rad]; defaults to ``stiffness``
            times 1 m², documented so that moment channels get a usable plant.

    """

    def __init__(
        self,
        name: str,
        robot: RobotModel,
        frame: str,
        point: Array,
        normal: Array,
        stiffness: float,
        *,
        type: ContactType = ContactType.POINT,
        priority: int = 0,
        moment_axes: Array | None = None,
        moment_stiffness: float | None = None,
    ) -> None:
        self.name = name
        self.frame = frame
        self.frame_id = robot.frame_id(frame)
        self.type = type
        if not (np.isfinite(stiffness) and stiffness > 0):
            raise ConfigError(
                f"contact '{name}': stiffness must be > 0 [N/m], got {stiffness}",
                field="stiffness",
            )
        self.stiffness = float(stiffness)
        self.moment_stiffness = float(moment_stiffness if moment_stiffness else stiffness)
        self.priority = int(priority)
        self.point = np.zeros(3)
        self.normal = np.zeros(3)
        self._axes = np.zeros((type.n_moments, 3))
        self._explicit_axes = moment_axes is not None
        self.update(point=point, normal=normal, moment_axes=moment_axes)
        self.channels: tuple[str, ...] = (name, *(f"{name}/m{k}" for k in range(type.n_moments)))

    @property
    def n_rows(self) -> int:
        """Rows this contact adds to J_c: 1 + number of blocked rotations."""
        return 1 + self.type.n_moments

    @property
    def moment_axes(self) -> Array:
        """World axes of the moment rows, shape (n_moments, 3)."""
        return self._axes

    def update(
        self,
        point: Array | None = None,
        normal: Array | None = None,
        moment_axes: Array | None = None,
    ) -> None:
        """Move the contact (sliding contacts): new point [m, frame coords] and/or world normal."""
        if point is not None:
            p = np.asarray(point, dtype=float).reshape(-1)
            if p.shape != (3,) or not np.all(np.isfinite(p)):
                raise ConfigError(f"contact '{self.name}': point must be 3 finite numbers [m]")
            self.point = p
        if normal is not None:
            self.normal = _unit(normal, "normal", self.name)
        n_m = self.type.n_moments
        if moment_axes is not None:
            axes = np.atleast_2d(np.asarray(moment_axes, dtype=float))
            if axes.shape != (n_m, 3):
                raise ConfigError(
                    f"contact '{self.name}': a {self.type.value} contact needs {n_m} moment "
                    f"axes of 3 numbers, got shape {axes.shape}",
                    field="moment_axes",
                )
            self._axes = np.vstack([_unit(a, "moment_axes", self.name) for a in axes])
            self._explicit_axes = True
        elif n_m and not self._explicit_axes:
            if self.type is ContactType.LINE:
                raise ConfigError(
                    f"contact '{self.name}': a line contact needs moment_axes (the blocked "
                    "rotation axis, world frame)",
                    field="moment_axes",
                )
            self._axes = tangent_basis(self.normal)

    def slide(self, point: Array, normal: Array | None = None) -> None:
        """Per-tick move of a sliding contact by an estimator, without re-validation.

        Args:
            point: new contact point in frame coordinates [m], shape (3,), finite.
            normal: new unit world normal, shape (3,), or None to keep it. The caller (an
                estimator built from validated geometry) guarantees both; use :meth:`update`
                for anything else.

        """
        self.point = point
        if normal is not None:
            self.normal = normal
            if self.type.n_moments and not self._explicit_axes:
                self._axes = tangent_basis(normal)

    def row_weights(
        self, kin: Kinematics
    ) -> tuple[list[list[float]], list[float], list[float], FrameTerms]:
        """Each row of this contact as a 6-vector weight on its frame's spatial quantities.

        A force row is ``nᵀ J_p = [n; r × n]ᵀ J`` with ``r = R_world_frame p`` and ``J`` the frame
        Jacobian (LOCAL_WORLD_ALIGNED, eq. 1); a moment row about the world axis ``d`` is
        ``[0; d]ᵀ J``. Velocities and drifts follow from the same weights, plus the centripetal
        term ``nᵀ(ω × (ω × r)) = (n·ω)(ω·r) − (n·r)|ω|²`` of the point's acceleration.

        Returns:
            (weights, drift, velocity, frame): weights shape (r, 6); drift J̇q̇ [m/s², rad/s²] and
            velocity ϑ [m/s, rad/s] of each row, shape (r,); the frame's :class:`FrameTerms`.

        """
        ft = kin.frame_terms(self.frame_id)
        weights, vel, drift = point_rows(ft, ft.rotate(self.point.tolist()), [self.normal.tolist()])
        if self.type.n_moments:
            _, _, _, w0, w1, w2 = ft.velocity
            _, _, _, al0, al1, al2 = ft.drift
            for d0, d1, d2 in self._axes.tolist():
                weights.append([0.0, 0.0, 0.0, d0, d1, d2])
                vel.append(d0 * w0 + d1 * w1 + d2 * w2)
                drift.append(d0 * al0 + d1 * al1 + d2 * al2)
        return weights, drift, vel, ft

    def rows(self, kin: Kinematics) -> ContactRows:
        """Rows of J_c for this contact at the snapshot ``kin`` (eq. 1), with drifts and ϑ."""
        weights, drift, vel, ft = self.row_weights(kin)
        return ContactRows(np.array(weights) @ ft.J, np.array(drift), np.array(vel), self.channels)

    def world_point(self, kin: Kinematics) -> Array:
        """Contact point in world coordinates [m], shape (3,)."""
        return kin.point_position(self.frame_id, self.point)

    def __repr__(self) -> str:
        return (
            f"Contact({self.name!r}, frame={self.frame!r}, type={self.type.value}, "
            f"k_s={self.stiffness:g} N/m, priority={self.priority})"
        )
