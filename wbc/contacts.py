"""Contacts as Park & Khatib define them: rows ``nᵀJ`` of the contact operational space (eqs. 1–2).

A contact lives on any frame of the robot, at a point offset on that link, with a normal that
points out of the environment toward the robot (docs/design.md §1). A point contact controls one
normal force; a line contact adds one moment row (the rotation it blocks), a plane contact two.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wbc.errors import ConfigError, InvalidState
from wbc.model import FrameKinematics, Kinematics, RobotModel, point_rows, point_state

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


_UNIT_TOL = 1e-6
"""Accepted deviation of a given normal's length from 1 (it is then normalized exactly)."""
P_MAX = 1.0e3
"""Largest accepted |coordinate| of a contact point in its frame [m]."""

_revision = 0  # bumped whenever a contact's channels, priority or stiffness change


def revision() -> int:
    """A counter that changes whenever any contact's priority or stiffness changes."""
    return _revision


_moves = 0  # bumped whenever a contact's rows' point, normal or axes change


def moves() -> int:
    """Counter of contact moves: stacked-row parameters read at another value are stale."""
    return _moves


def _moved() -> None:
    global _moves
    _moves += 1


def _bump() -> None:
    global _revision
    _revision += 1


def _vec3(v: ArrayLike, what: str, name: str) -> Array:
    try:
        a = np.array(v, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ConfigError(
            f"contact '{name}': {what} must be 3 finite numbers, got {v!r}", field=what
        ) from None
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ConfigError(
            f"contact '{name}': {what} must be 3 finite numbers, got {v!r}", field=what
        )
    return a


def _unit(v: ArrayLike, what: str, name: str, *, strict: bool = False) -> Array:
    v = _vec3(v, what, name)
    norm = float(np.linalg.norm(v))
    if norm < 1e-9:
        raise ConfigError(f"contact '{name}': {what} has zero length", field=what)
    if strict and abs(norm - 1.0) > _UNIT_TOL:
        raise ConfigError(
            f"contact '{name}': {what} must be a unit vector (length 1 ± {_UNIT_TOL:g}), "
            f"got {v.tolist()} of length {norm:.9g}",
            field=what,
        )
    return v / norm


def _positive(x: object, what: str, name: str, unit: str) -> float:
    try:
        value = float(x)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ConfigError(
            f"contact '{name}': {what} must be a number > 0 [{unit}], got {x!r}", field=what
        ) from None
    if not (math.isfinite(value) and value > 0.0) or isinstance(x, bool):
        raise ConfigError(
            f"contact '{name}': {what} must be finite and > 0 [{unit}], got {x!r}", field=what
        )
    return value


def tangent_basis(n: Array) -> Array:
    """Two unit vectors orthogonal to the unit vector ``n`` and to each other, shape (2, 3)."""
    return np.array(_tangents(n.tolist() if isinstance(n, np.ndarray) else list(n)))


def _tangents(n: list[float]) -> list[list[float]]:
    n0, n1, n2 = n
    # t1 = n × helper / |n × helper|, helper = x unless n is close to x (then y); t2 = n × t1
    if abs(n0) < 0.9:
        c0, c1, c2 = 0.0, n2, -n1
    else:
        c0, c1, c2 = -n2, 0.0, n0
    s = math.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
    t0, t1, t2 = c0 / s, c1 / s, c2 / s
    return [[t0, t1, t2], [n1 * t2 - n2 * t1, n2 * t0 - n0 * t2, n0 * t1 - n1 * t0]]


class Contact:
    """One contact between a robot link and the environment.

    Args:
        name: channel name, unique in a controller.
        robot: the robot model the frame belongs to.
        frame: name of the frame (on any link) the contact point is fixed to.
        point: contact point in frame coordinates [m], shape (3,), finite, each |p_i| ≤ P_MAX.
        normal: normal of the environment surface, world frame, pointing toward the robot;
            finite and non-zero, normalized here (wbc.testing passes un-normalized ones).
        stiffness: model stiffness k̂_s of the spring model ḟ = k_s ϑ (eq. 14) [N/m], > 0.
        type: point, line or plane contact.
        priority: 0 is the highest; rows of lower priority are dropped first on rank loss.
        moment_axes: world axes of the blocked rotations, shape (n_moments, 3); a line contact
            needs one, a plane contact defaults to the two tangent axes of ``normal``.
        moment_stiffness: rotational stiffness for moment rows [N·m/rad], > 0; None (the
            default) takes ``stiffness`` times 1 m², so that moment channels get a usable plant.

    Raises:
        ConfigError: naming the field (stiffness, moment_stiffness, priority, point, normal,
            moment_axes, type) that is not finite, not positive, not unit or of the wrong shape.
        FrameNotFound: ``frame`` is not a frame of ``robot``.

    """

    def __init__(
        self,
        name: str,
        robot: RobotModel,
        frame: str,
        point: ArrayLike,
        normal: ArrayLike,
        stiffness: float,
        *,
        type: ContactType = ContactType.POINT,
        priority: int = 0,
        moment_axes: ArrayLike | None = None,
        moment_stiffness: float | None = None,
    ) -> None:
        self.name = name
        self.frame = frame
        self.frame_id = robot.frame_id(frame)
        if not isinstance(type, ContactType):
            raise ConfigError(
                f"contact '{name}': type must be one of "
                f"{', '.join(t.value for t in ContactType)}, got {type!r}",
                field="type",
            )
        self.type = type
        self.stiffness = stiffness
        self.moment_stiffness = stiffness if moment_stiffness is None else moment_stiffness
        self.priority = priority
        self._point = np.zeros(3)
        self._point_l = [0.0, 0.0, 0.0]
        self._params: list[list[float]] | None = None
        self._normal = np.zeros(3)
        self._normal_l = [0.0, 0.0, 1.0]
        self._axes = np.zeros((type.n_moments, 3))
        self._axes_l: list[list[float]] = []
        self._explicit_axes = moment_axes is not None
        self.update(point=point, normal=normal, moment_axes=moment_axes)
        self.channels: tuple[str, ...] = (name, *(f"{name}/m{k}" for k in range(type.n_moments)))
        self._row_joints = (robot._frame_joint[self.frame_id],) * self.n_rows
        self._tidx = robot.tracked_index(self.frame_id)
        self._group = robot._track_group[self._tidx]  # its body's entry in the snapshot's V, Ad
        self._mask = robot.support_mask(self.frame_id)

    # -- validated attributes (a change re-plans the stacked contact rows)
    @property
    def stiffness(self) -> float:
        """Model stiffness k̂_s of the force row [N/m], > 0."""
        return self._stiffness

    @stiffness.setter
    def stiffness(self, value: float) -> None:
        self._stiffness = _positive(value, "stiffness", self.name, "N/m")
        _bump()

    @property
    def moment_stiffness(self) -> float:
        """Rotational stiffness of the moment rows [N·m/rad], > 0."""
        return self._moment_stiffness

    @moment_stiffness.setter
    def moment_stiffness(self, value: float) -> None:
        self._moment_stiffness = _positive(value, "moment_stiffness", self.name, "N·m/rad")
        _bump()

    @property
    def priority(self) -> int:
        """Contact priority, 0 the highest."""
        return self._priority

    @priority.setter
    def priority(self, value: int) -> None:
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
            raise ConfigError(
                f"contact '{self.name}': priority must be an integer ≥ 0, got {value!r}",
                field="priority",
            )
        self._priority = int(value)
        _bump()

    @property
    def point(self) -> Array:
        """Contact point in frame coordinates [m], read-only, shape (3,)."""
        return self._point

    @point.setter
    def point(self, value: Array) -> None:
        self.slide(value)

    @property
    def normal(self) -> Array:
        """Unit normal of the surface, world frame, toward the robot, read-only, shape (3,)."""
        return self._normal

    @normal.setter
    def normal(self, value: Array) -> None:
        self.update(normal=value)

    @property
    def n_rows(self) -> int:
        """Rows this contact adds to J_c: 1 + number of blocked rotations."""
        return 1 + self.type.n_moments

    @property
    def moment_axes(self) -> Array:
        """World axes of the moment rows, shape (n_moments, 3)."""
        return self._axes

    def param_rows(self) -> list[list[float]]:
        """This contact's rows as :func:`wbc.kernels.contact_rows` reads them (cached).

        One list per row: kind (0 force, 1 moment), the frame's tracked index, the point in
        frame coordinates [m] (3) and the world direction (3): the normal, or a moment axis.
        """
        p = self._params
        if p is None:
            t = float(self._tidx)
            p = [[0.0, t, *self._point_l, *self._normal_l]]
            p += [[1.0, t, 0.0, 0.0, 0.0, *axis] for axis in self._axes_l]
            self._params = p
        return p

    def _set_normal(self, n: Array) -> None:
        self._params = None
        _moved()
        n.setflags(write=False)
        self._normal = n
        self._normal_l = n.tolist()

    def _set_axes(self, axes: Array) -> None:
        self._params = None
        _moved()
        axes.setflags(write=False)
        self._axes = axes
        self._axes_l = axes.tolist()

    def update(
        self,
        point: ArrayLike | None = None,
        normal: ArrayLike | None = None,
        moment_axes: ArrayLike | None = None,
    ) -> None:
        """Move the contact (sliding contacts): new point [m, frame coords] and/or world normal.

        Raises:
            ConfigError: naming the field that is not finite, not unit or of the wrong shape.

        """
        if point is not None:
            p = _vec3(point, "point", self.name)
            if np.any(np.abs(p) > P_MAX):
                raise ConfigError(
                    f"contact '{self.name}': point must lie within {P_MAX:g} m of the frame "
                    f"origin, got {p.tolist()}",
                    field="point",
                )
            p.setflags(write=False)
            self._point = p
            self._point_l = p.tolist()
            self._params = None
            _moved()
        if normal is not None:
            self._set_normal(_unit(normal, "normal", self.name))
        n_m = self.type.n_moments
        if moment_axes is not None:
            try:
                axes = np.atleast_2d(np.asarray(moment_axes, dtype=float))
            except (TypeError, ValueError):
                axes = np.zeros((0, 0))
            if axes.shape != (n_m, 3):
                raise ConfigError(
                    f"contact '{self.name}': a {self.type.value} contact needs {n_m} moment "
                    f"axes of 3 numbers, got shape {axes.shape}",
                    field="moment_axes",
                )
            self._set_axes(
                np.vstack([_unit(a, "moment_axes", self.name) for a in axes])
                if n_m
                else np.zeros((0, 3))
            )
            self._explicit_axes = True
        elif n_m and not self._explicit_axes:
            if self.type is ContactType.LINE:
                raise ConfigError(
                    f"contact '{self.name}': a line contact needs moment_axes (the blocked "
                    "rotation axis, world frame)",
                    field="moment_axes",
                )
            self._set_axes(np.array(_tangents(self._normal_l)))

    def slide(self, point: Array, normal: Array | None = None) -> None:
        """Per-tick move of a sliding contact by an estimator, with a cheap range check.

        Args:
            point: new contact point in frame coordinates [m], shape (3,), finite,
                each |p_i| ≤ P_MAX.
            normal: new unit world normal, shape (3,), or None to keep it.

        Raises:
            InvalidState: the point or the normal is not finite, out of range or (normal) not
                of unit length; the contact is left unchanged.

        """
        try:
            p = np.array(point, dtype=float).reshape(3)
        except (TypeError, ValueError):
            raise InvalidState(
                f"contact '{self.name}': slide needs a point of 3 numbers [m], got {point!r}"
            ) from None
        pl = p.tolist()
        x, y, z = pl
        if not (abs(x) <= P_MAX and abs(y) <= P_MAX and abs(z) <= P_MAX):
            raise InvalidState(
                f"contact '{self.name}': slide point must be finite and within {P_MAX:g} m of "
                f"the frame origin, got {pl}"
            )
        if normal is not None:
            try:
                n = np.array(normal, dtype=float).reshape(3)
            except (TypeError, ValueError):
                raise InvalidState(
                    f"contact '{self.name}': slide needs a normal of 3 numbers, got {normal!r}"
                ) from None
            n0, n1, n2 = n.tolist()
            if not abs(n0 * n0 + n1 * n1 + n2 * n2 - 1.0) <= _UNIT_TOL:
                raise InvalidState(
                    f"contact '{self.name}': slide normal must be a finite unit vector, "
                    f"got {n.tolist()}"
                )
            self._set_normal(n)
            if self.type.n_moments and not self._explicit_axes:
                self._set_axes(np.array(_tangents(self._normal_l)))
        p.setflags(write=False)
        self._point = p
        self._point_l = pl
        self._params = None
        _moved()

    def emit_rows(
        self, kin: Kinematics, W: list[list[float]], velocity: list[float], drift: list[float]
    ) -> None:
        """Append this contact's rows as 6-vector weights on the world joint Jacobian.

        With p the contact point, (v_O, ω) and (a_O, α) the world spatial velocity and
        acceleration of the frame's body (:meth:`Kinematics.frame_state`), the force row is
        ``nᵀ J_p = [n; p × n]ᵀ J_world`` (masked to the body's support, eq. 1), its velocity
        ``nᵀ ṗ`` and drift ``nᵀ p̈``; a moment row about d is ``[0; d]ᵀ J_world``, ``d·ω``, ``d·α``.

        Args:
            kin: the snapshot.
            W: receives the weights, one list of 6 floats per row.
            velocity: receives ϑ of each row [m/s, rad/s].
            drift: receives J̇q̇ of each row [m/s², rad/s²].

        """
        fr = kin.frame_state(self.frame_id)
        (p0, p1, p2), (u0, u1, u2), (a0, a1, a2) = point_state(fr, self._point_l)
        n0, n1, n2 = self._normal_l
        W.append([n0, n1, n2, p1 * n2 - p2 * n1, p2 * n0 - p0 * n2, p0 * n1 - p1 * n0])
        velocity.append(n0 * u0 + n1 * u1 + n2 * u2)
        drift.append(n0 * a0 + n1 * a1 + n2 * a2)
        if self._axes_l:
            w = fr[2]
            al = fr[3]
            for d0, d1, d2 in self._axes_l:
                W.append([0.0, 0.0, 0.0, d0, d1, d2])
                velocity.append(d0 * w[3] + d1 * w[4] + d2 * w[5])
                drift.append(d0 * al[3] + d1 * al[4] + d2 * al[5])

    def row_weights(
        self, kin: Kinematics
    ) -> tuple[list[list[float]], list[float], list[float], FrameKinematics]:
        """Each row of this contact as a 6-vector weight on its frame's spatial quantities.

        A force row is ``nᵀ J_p = [n; r × n]ᵀ J`` with ``r = R_world_frame p`` and ``J`` the frame
        Jacobian (LOCAL_WORLD_ALIGNED, eq. 1); a moment row about the world axis ``d`` is
        ``[0; d]ᵀ J``. Velocities and drifts follow from the same weights, plus the centripetal
        term ``nᵀ(ω × (ω × r)) = (n·ω)(ω·r) − (n·r)|ω|²`` of the point's acceleration.

        Returns:
            (weights, drift, velocity, frame): weights shape (r, 6); drift J̇q̇ [m/s², rad/s²] and
            velocity ϑ [m/s, rad/s] of each row, shape (r,); the frame's :class:`FrameKinematics`.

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
        W: list[list[float]] = []
        vel: list[float] = []
        drift: list[float] = []
        self.emit_rows(kin, W, vel, drift)
        J = kin.rows(self.frame_id, W)
        return ContactRows(J, np.array(drift), np.array(vel), self.channels)

    def world_point(self, kin: Kinematics) -> Array:
        """Contact point in world coordinates [m], shape (3,)."""
        return np.array(point_state(kin.frame_state(self.frame_id), self._point_l)[0])

    def __repr__(self) -> str:
        return (
            f"Contact({self.name!r}, frame={self.frame!r}, type={self.type.value}, "
            f"k_s={self.stiffness:g} N/m, priority={self.priority})"
        )
