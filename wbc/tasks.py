"""Motion tasks (docs/design.md §5): each emits J_m, J̇_m q̇ and a PD law with feed-forward.

Every task gives :class:`TaskRows` for the current snapshot and time: its Jacobian rows, their
drift J̇q̇, the commanded acceleration ``f_m* = ẍ_ref + K_d ė + K_p e`` and the error ``e``.
Controllers consume the terms and never switch on the task type. References are constants or
any object with ``value(t)``, ``derivative(t)`` and ``second_derivative(t)`` (see wbc.signals);
a reference left as None holds the value found at :meth:`MotionTask.reset`, which a task calls
itself on its first :meth:`MotionTask.terms` when it has not been reset.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from wbc.errors import ConfigError, InvalidState
from wbc.model import Kinematics, RobotModel, point_state
from wbc.signals import Constant

Array = NDArray[np.float64]

_AXES = {"x": 0, "y": 1, "z": 2}
_ANGULAR = np.eye(6)[3:].tolist()  # weights selecting ω from [v_O; ω]


@runtime_checkable
class Reference(Protocol):
    """A scalar reference signal r(t) with analytic derivatives."""

    def value(self, t: float) -> float:
        """r(t)."""
        ...

    def derivative(self, t: float) -> float:
        """ṙ(t)."""
        ...

    def second_derivative(self, t: float) -> float:
        """r̈(t)."""
        ...


class _Hold:
    """Constant reference (used for None → hold, and for plain numbers)."""

    def __init__(self, value: float) -> None:
        self._v = float(value)

    def value(self, t: float) -> float:
        return self._v

    def derivative(self, t: float) -> float:
        return 0.0

    def second_derivative(self, t: float) -> float:
        return 0.0


class _Offset:
    """Reference r(t) = x0 + s(t): a signal applied as an offset from the held start value."""

    def __init__(self, x0: float, signal: Reference) -> None:
        self.x0, self.s = float(x0), signal

    def value(self, t: float) -> float:
        return self.x0 + self.s.value(t)

    def derivative(self, t: float) -> float:
        return self.s.derivative(t)

    def second_derivative(self, t: float) -> float:
        return self.s.second_derivative(t)


RefLike = float | Reference | None

_revision = 0  # bumped whenever an attribute of any task is set (except those below)
_UNPLANNED = frozenset({"point", "_last"})


def revision() -> int:
    """Counter of task setting changes: stacked-row plans built at another value are stale."""
    return _revision


@dataclass(frozen=True)
class TaskRows:
    """The rows one motion task adds to the motion level at one tick.

    Attributes:
        J: task Jacobian J_m, shape (k, nv).
        drift: J̇_m q̇ [task units/s²], shape (k,).
        f_star: commanded task acceleration f_m* = ẍ_ref + K_d ė + K_p e, shape (k,).
        error: position error e = x_ref − x [task units], shape (k,).
        names: one name per row.

    """

    J: Array
    drift: Array
    f_star: Array
    error: Array
    names: tuple[str, ...]


TaskTerms = TaskRows
"""Former name of :class:`TaskRows`."""


def _gains(
    kp: float | Sequence[float] | Array,
    kd: float | Sequence[float] | Array | None,
    k: int,
    name: str,
) -> tuple[Array, Array]:
    kp_a = np.broadcast_to(np.asarray(kp, dtype=float), (k,)).copy()
    if np.any(~np.isfinite(kp_a)) or np.any(kp_a < 0):
        raise ConfigError(f"task '{name}': kp must be ≥ 0, got {kp}", field="kp")
    if kd is None:
        kd_a = 2.0 * np.sqrt(kp_a)  # critical damping of ë + kd ė + kp e = 0
    else:
        kd_a = np.broadcast_to(np.asarray(kd, dtype=float), (k,)).copy()
        if np.any(~np.isfinite(kd_a)) or np.any(kd_a < 0):
            raise ConfigError(f"task '{name}': kd must be ≥ 0, got {kd}", field="kd")
    return kp_a, kd_a


class MotionTask:
    """Base of motion tasks: PD law on k task coordinates with per-row references.

    Subclasses implement :meth:`_measure` returning (J, drift, x, xdot) at the snapshot; the base
    turns them into :class:`TaskRows`. ``x`` may be None for tasks whose error is computed
    directly (orientation), in which case :meth:`_error` is overridden.
    """

    row_names: tuple[str, ...] = ()
    #: priority level among the motion tasks (smaller is higher; equal levels share one
    #: least-squares level); the contact-force rows are always above every motion level
    level: int = 0
    #: weight of the task's rows inside its level (> 0)
    weight: float = 1.0

    def prioritise(self, level: int, weight: float = 1.0) -> MotionTask:
        """Set ``level`` (int ≥ 0, smaller is higher) and ``weight`` (> 0); returns the task."""
        if isinstance(level, bool) or not isinstance(level, int | np.integer) or level < 0:
            raise ConfigError(
                f"task '{self.name}': level must be an integer ≥ 0, got {level!r}", field="level"
            )
        if not (isinstance(weight, int | float) and math.isfinite(weight) and weight > 0):
            raise ConfigError(
                f"task '{self.name}': weight must be > 0, got {weight!r}", field="weight"
            )
        self.level = int(level)
        self.weight = float(weight)
        return self

    def __init__(
        self,
        name: str,
        k: int,
        refs: Sequence[RefLike] | None,
        kp: float | Sequence[float],
        kd: float | Sequence[float] | None,
        *,
        relative: bool = False,
    ) -> None:
        self.name = name
        self.k = k
        raw = list(refs) if refs is not None else [None] * k
        if len(raw) != k:
            raise ConfigError(f"task '{name}': needs {k} references, got {len(raw)}")
        self._raw_refs = raw
        self._relative = relative
        self._refs: list[Reference] | None = None
        self.kp, self.kd = _gains(kp, kd, k, name)

    @property
    def kp(self) -> Array:
        """Stiffness K_p per row [1/s²], read-only, shape (k,)."""
        return self._kp

    @kp.setter
    def kp(self, value: Array) -> None:
        self._kp, _ = _gains(value, 0.0, self.k, self.name)
        self._kp.setflags(write=False)
        self._kp_l = self._kp.tolist()

    @property
    def kd(self) -> Array:
        """Damping K_d per row [1/s], read-only, shape (k,)."""
        return self._kd

    @kd.setter
    def kd(self, value: Array) -> None:
        _, self._kd = _gains(0.0, value, self.k, self.name)
        self._kd.setflags(write=False)
        self._kd_l = self._kd.tolist()

    @property
    def dim(self) -> int:
        """Number of task rows."""
        return self.k

    def reset(self, kin: Kinematics) -> None:
        """Bind references: None holds the current value; with relative=True signals are offsets."""
        x0 = self._current(kin)
        refs: list[Reference] = []
        for i, r in enumerate(self._raw_refs):
            if type(r) is Constant:  # a constant signal is a number (same floats, fast path)
                r = r.value(0.0)
            if r is None:
                refs.append(_Hold(x0[i]))
            elif isinstance(r, int | float):
                refs.append(_Hold(x0[i] + float(r) if self._relative else float(r)))
            elif self._relative:
                refs.append(_Offset(x0[i], r))
            else:
                refs.append(r)
        self._refs = refs
        self._held = all(type(r) is _Hold for r in refs)

    def references(self, t: float) -> tuple[Array, Array, Array]:
        """(x_ref, ẋ_ref, ẍ_ref) at time t [s], each shape (k,)."""
        if self._refs is None:
            raise InvalidState(
                f"task '{self.name}': its references are bound to a state; call "
                "reset(kin) or terms(kin, t) once before references(t)"
            )
        x = np.array([r.value(t) for r in self._refs])
        xd = np.array([r.derivative(t) for r in self._refs])
        xdd = np.array([r.second_derivative(t) for r in self._refs])
        return x, xd, xdd

    def terms(self, kin: Kinematics, t: float) -> TaskRows:
        """The task's rows at snapshot ``kin`` and time ``t`` [s].

        On first use (no :meth:`reset` yet) the references are bound to ``kin``.
        """
        J, drift, f_star, e = self.row_lists(kin, t)
        return TaskRows(J, np.array(drift), np.array(f_star), np.array(e), self.row_names)

    def term_lists(
        self, kin: Kinematics, t: float
    ) -> tuple[Array, list[float], list[float], list[float]]:
        """Former name of :meth:`row_lists`."""
        return self.row_lists(kin, t)

    def row_lists(
        self, kin: Kinematics, t: float
    ) -> tuple[Array, list[float], list[float], list[float]]:
        """(J_m (k, nv), J̇_m q̇, f_m*, e) with the three vectors as float lists (hot path).

        The same values as :meth:`terms`; :func:`wbc.problem.stack_tasks` stacks the lists of all
        tasks into one array each instead of creating per-task arrays. On first use (no
        :meth:`reset` yet) the references are bound to ``kin``, as :meth:`reset` does.
        """
        refs = self._refs
        if refs is None:  # first use: bind the references to this snapshot, as reset(kin) does
            self.reset(kin)
            refs = self._refs
            assert refs is not None
        J, drift, xdot = self._measure(kin)
        if self._held:  # constant references: ẋ_ref = ẍ_ref = 0
            e = self._error(kin, [r._v for r in refs])  # type: ignore[attr-defined]
            f_star = [
                kp * ei - kd * xd
                for kp, kd, xd, ei in zip(self._kp_l, self._kd_l, xdot, e, strict=True)
            ]
            return J, drift, f_star, e
        e = self._error(kin, [r.value(t) for r in refs])
        # f_m* = ẍ_ref + K_d (ẋ_ref − ẋ) + K_p e
        f_star = [
            r.second_derivative(t) + kd * (r.derivative(t) - xd) + kp * ei
            for r, kp, kd, xd, ei in zip(refs, self._kp_l, self._kd_l, xdot, e, strict=True)
        ]
        return J, drift, f_star, e

    # -- the compiled rows (wbc.problem.stack_tasks)
    def __setattr__(self, name: str, value: object) -> None:
        """Set an attribute; any but ``point`` and scratch state re-plans the stacked rows."""
        object.__setattr__(self, name, value)
        if name not in _UNPLANNED:
            global _revision
            _revision += 1

    #: whether :meth:`_kernel_rows` reads ``self.point`` (refreshed at every tick instead)
    _has_point = False

    def _kernel_rows(self) -> list[list[float]] | None:
        """This task's rows as :func:`wbc.kernels.rows` reads them, or None (not compiled).

        Called when the task's settings change (:func:`revision`); the point of tasks with
        ``_has_point`` is refreshed at every tick, and so are the references of rows whose
        reference is a signal.
        """
        return None

    def _sync(self) -> None:
        """Bring per-tick settings up to date (a followed point); nothing by default."""

    def _row(
        self,
        i: int,
        kind: int,
        *,
        point: Sequence[float] = (0.0, 0.0, 0.0),
        d: Sequence[float] = (0.0, 0.0, 0.0),
        iq: int = 0,
        iv: int = 0,
        extra: Sequence[float] = (0.0, 0.0, 0.0),
    ) -> list[float]:
        """Row ``i`` of this task for :func:`wbc.kernels.rows` (layout of ``ROW_*``)."""
        ref = self._refs[i] if self._refs is not None else None
        x_ref = ref._v if type(ref) is _Hold else 0.0
        frame = self.__dict__.get("_kframe") or (0.0, 0.0, self.__dict__["_kmask"])
        return [
            float(kind), frame[0], frame[1], *point, *d, float(iq), float(iv), *extra,
            self._kp_l[i], self._kd_l[i], x_ref, 0.0, 0.0, *frame[2],
        ]  # fmt: skip

    def _bind_frame(self, robot: RobotModel, frame_id: int) -> None:
        """Track ``frame_id`` and keep what the compiled rows need of it."""
        tidx = robot.tracked_index(frame_id)
        self._kframe = (
            float(tidx),
            float(robot._track_group[tidx]),
            robot.support_mask(frame_id).tolist(),
        )

    # -- subclass hooks
    def _current(self, kin: Kinematics) -> Array:
        raise NotImplementedError

    def _measure(self, kin: Kinematics) -> tuple[Array, list[float], list[float]]:
        """(J (k, nv), drift (k,), ẋ (k,)) at the snapshot; the vectors as float lists."""
        raise NotImplementedError

    def _error(self, kin: Kinematics, x_ref: list[float]) -> list[float]:
        """Position error e = x_ref − x as a float list, shape (k,)."""
        return [xr - x for xr, x in zip(x_ref, self._current(kin).tolist(), strict=True)]


def _axis_rows(axes: str | Sequence[Sequence[float]], name: str) -> tuple[Array, tuple[str, ...]]:
    if isinstance(axes, str):
        if not axes or any(a not in _AXES for a in axes) or len(set(axes)) != len(axes):
            raise ConfigError(
                f"task '{name}': axes must be a subset of 'xyz', got '{axes}'", field="axes"
            )
        return np.eye(3)[[_AXES[a] for a in axes]], tuple(axes)
    rows = np.atleast_2d(np.asarray(axes, dtype=float))
    if rows.ndim != 2 or rows.shape[1] != 3:
        raise ConfigError(f"task '{name}': axes must be unit 3-vectors", field="axes")
    norms = np.linalg.norm(rows, axis=1)
    if np.any(norms < 1e-9):
        raise ConfigError(f"task '{name}': an axis has zero length", field="axes")
    return rows / norms[:, None], tuple(f"a{i}" for i in range(len(rows)))


class FramePosition(MotionTask):
    """Position of a point on a frame along selected world axes (e.g. wrist point x).

    Args:
        name: task name.
        robot: robot model.
        frame: frame the point is fixed to.
        point: point in frame coordinates [m], shape (3,).
        axes: subset of "xyz" or explicit world unit axes, shape (k, 3).
        target: per-axis reference [m] (None holds the start value).
        relative: signals in ``target`` are offsets from the start value.
        kp: stiffness [1/s²]; kd: damping [1/s], None = critical.

    """

    def __init__(
        self,
        name: str,
        robot: RobotModel,
        frame: str,
        *,
        point: Sequence[float] = (0.0, 0.0, 0.0),
        axes: str | Sequence[Sequence[float]] = "xyz",
        target: Sequence[RefLike] | None = None,
        relative: bool = False,
        kp: float | Sequence[float] = 100.0,
        kd: float | Sequence[float] | None = None,
    ) -> None:
        self.frame_id = robot.frame_id(frame)
        self.point = _frozen(point)
        self.P, labels = _axis_rows(axes, name)
        self.P.setflags(write=False)
        self._P_l = self.P.tolist()
        self.row_names = tuple(f"{name}/{a}" for a in labels)
        super().__init__(name, len(self.P), target, kp, kd, relative=relative)
        self._bind_frame(robot, self.frame_id)

    _has_point = True

    def _kernel_rows(self) -> list[list[float]] | None:
        point = self.point.tolist()
        return [self._row(i, 0, point=point, d=d) for i, d in enumerate(self.P.tolist())]

    def _current(self, kin: Kinematics) -> Array:
        return self.P @ kin.point_position(self.frame_id, self.point)

    def _measure(self, kin: Kinematics) -> tuple[Array, list[float], list[float]]:
        # rows dᵀ J_p = [d; p × d]ᵀ J_world (support-masked), ϑ = dᵀ ṗ, J̇q̇ = dᵀ p̈
        (p0, p1, p2), (u0, u1, u2), (a0, a1, a2) = point_state(
            kin.frame_state(self.frame_id), self.point.tolist()
        )
        W, vel, drift = [], [], []
        for d0, d1, d2 in self._P_l:
            W.append([d0, d1, d2, p1 * d2 - p2 * d1, p2 * d0 - p0 * d2, p0 * d1 - p1 * d0])
            vel.append(d0 * u0 + d1 * u1 + d2 * u2)
            drift.append(d0 * a0 + d1 * a1 + d2 * a2)
        return kin.rows(self.frame_id, W), drift, vel


class FrameOrientation(MotionTask):
    """Orientation of a frame (3 rows, world axes); error e = log3(R_ref R_worldᵀ) [rad].

    Args:
        target: R_world_frame reference, shape (3, 3); None holds the start orientation.

    """

    def __init__(
        self,
        name: str,
        robot: RobotModel,
        frame: str,
        *,
        target: Array | None = None,
        kp: float | Sequence[float] = 100.0,
        kd: float | Sequence[float] | None = None,
    ) -> None:
        self.frame_id = robot.frame_id(frame)
        self.R_ref = None if target is None else _frozen(target)
        self.row_names = tuple(f"{name}/r{a}" for a in "xyz")
        super().__init__(name, 3, [0.0, 0.0, 0.0], kp, kd)
        self._bind_frame(robot, self.frame_id)

    def reset(self, kin: Kinematics) -> None:
        """Hold the current orientation unless a target was given."""
        if self.R_ref is None:
            self.R_ref = _frozen(kin.frame_pose(self.frame_id)[0])
        super().reset(kin)

    def _kernel_rows(self) -> list[list[float]] | None:
        R_ref = np.asarray(self.R_ref, dtype=float)
        if R_ref.shape != (3, 3):
            return None  # the numpy path reports the bad target
        eye = np.eye(3).tolist()
        return [self._row(i, 3, d=eye[i], iq=i, extra=R_ref[i].tolist()) for i in range(3)]

    def _current(self, kin: Kinematics) -> Array:
        return np.zeros(3)

    def _measure(self, kin: Kinematics) -> tuple[Array, list[float], list[float]]:
        # the angular rows of the world Jacobian are those of the frame Jacobian (any point)
        fr = kin.frame_state(self.frame_id)
        return kin.rows(self.frame_id, _ANGULAR), fr[3][3:], fr[2][3:]

    def _error(self, kin: Kinematics, x_ref: list[float]) -> list[float]:
        R = np.array(kin.frame_state(self.frame_id)[0])
        return pin.log3(self.R_ref.dot(R.T)).tolist()


class LinkPointAxis(MotionTask):
    """A point on a link along a link-fixed axis (the paper's "contact position along Z3").

    With ``follow`` (an object with a ``point`` attribute, e.g. a sliding
    :class:`wbc.contacts.Contact` on the same frame) the controlled point moves with it.
    The row is ``J = a(q)ᵀ J_p`` with ``a`` the world direction of ``axis`` (given in frame
    coordinates) and ``J_p`` the point Jacobian, so its velocity is ϑ = aᵀṗ and its drift
    includes the rotation of the axis: J̇q̇ = aᵀ(J̇_p q̇) + (ω × a)ᵀ ṗ. The error is measured
    along the current axis from the point's world position at reset: e = aᵀ(p_ref − p) + r(t)
    where r is the (relative) reference.
    """

    def __init__(
        self,
        name: str,
        robot: RobotModel,
        frame: str,
        *,
        point: Sequence[float] = (0.0, 0.0, 0.0),
        axis: Sequence[float] = (0.0, 0.0, 1.0),
        target: RefLike = None,
        kp: float = 100.0,
        kd: float | None = None,
        follow: Any = None,
    ) -> None:
        self.frame_id = robot.frame_id(frame)
        self.point = _frozen(point)
        self.follow = follow
        a = np.asarray(axis, dtype=float)
        if a.shape != (3,) or np.linalg.norm(a) < 1e-9:
            raise ConfigError(f"task '{name}': axis must be a non-zero 3-vector", field="axis")
        self.axis = _frozen(a / np.linalg.norm(a))
        self.p_ref: Array | None = None
        self.row_names = (name,)
        super().__init__(name, 1, [0.0 if target is None else target], kp, kd)
        self._axis_l = self.axis.tolist()
        self._last: tuple[Kinematics, list[float], list[float]] | None = None
        self._bind_frame(robot, self.frame_id)

    def _sync(self) -> None:
        if self.follow is not None:
            self.point = self.follow.point

    def set_point(self, point: Sequence[float]) -> None:
        """Move the controlled point on the link (sliding contact re-estimation) [m, frame]."""
        self.point = _frozen(point)

    def reset(self, kin: Kinematics) -> None:
        """Hold the point's current world position along the axis."""
        self._sync()
        self.p_ref = _frozen(kin.point_position(self.frame_id, self.point))
        super().reset(kin)

    _has_point = True

    def _kernel_rows(self) -> list[list[float]] | None:
        p_ref = self.p_ref.tolist() if self.p_ref is not None else [0.0, 0.0, 0.0]
        return [self._row(0, 2, point=self.point.tolist(), d=self.axis.tolist(), extra=p_ref)]

    def _current(self, kin: Kinematics) -> Array:
        return np.zeros(1)

    def _point_axis(self, kin: Kinematics) -> tuple[list[float], ...]:
        """(p, ṗ, p̈, a) of the controlled point and the world axis, world coordinates."""
        fr = kin.frame_state(self.frame_id)
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = fr[0]
        x, y, z = self._axis_l
        a = [r00 * x + r01 * y + r02 * z, r10 * x + r11 * y + r12 * z, r20 * x + r21 * y + r22 * z]
        return (*point_state(fr, self.point.tolist()), a)

    def _error(self, kin: Kinematics, x_ref: list[float]) -> list[float]:
        last = self._last
        if last is not None and last[0] is kin:
            p, a = last[1], last[2]
        else:
            self._sync()
            p, _, _, a = self._point_axis(kin)
        p0, p1, p2 = self.p_ref.tolist()
        # e = aᵀ(p_ref − p) + r(t), p = o + R p_frame
        return [a[0] * (p0 - p[0]) + a[1] * (p1 - p[1]) + a[2] * (p2 - p[2]) + x_ref[0]]

    def _measure(self, kin: Kinematics) -> tuple[Array, list[float], list[float]]:
        self._sync()
        (p0, p1, p2), (u0, u1, u2), (b0, b1, b2), (a0, a1, a2) = self._point_axis(kin)
        self._last = (kin, [p0, p1, p2], [a0, a1, a2])
        w0, w1, w2 = kin.frame_state(self.frame_id)[2][3:]
        # ϑ = aᵀ ṗ;  J̇q̇ = aᵀ p̈ + (ω × a)ᵀ ṗ (the axis turns with the link)
        wa0, wa1, wa2 = w1 * a2 - w2 * a1, w2 * a0 - w0 * a2, w0 * a1 - w1 * a0
        drift = a0 * b0 + a1 * b1 + a2 * b2 + (wa0 * u0 + wa1 * u1 + wa2 * u2)
        W = [[a0, a1, a2, p1 * a2 - p2 * a1, p2 * a0 - p0 * a2, p0 * a1 - p1 * a0]]
        return kin.rows(self.frame_id, W), [drift], [a0 * u0 + a1 * u1 + a2 * u2]


class JointTask(MotionTask):
    """One joint coordinate (e.g. joint 4 on a sinusoid): J = e_iᵀ, drift 0."""

    def __init__(
        self,
        name: str,
        robot: RobotModel,
        joint: str,
        *,
        target: RefLike = None,
        relative: bool = False,
        kp: float = 100.0,
        kd: float | None = None,
    ) -> None:
        self.iv = robot.joint_v_index(joint)
        self.iq = robot.joint_q_index(joint)
        self.nv = robot.nv
        self.row_names = (name,)
        self._J = np.zeros((1, self.nv))
        self._J[0, self.iv] = 1.0
        self._J.setflags(write=False)
        self._kmask = [0.0] * self.nv
        super().__init__(name, 1, [target], kp, kd, relative=relative)

    def _kernel_rows(self) -> list[list[float]] | None:
        return [self._row(0, 4, iq=self.iq, iv=self.iv)]

    def _current(self, kin: Kinematics) -> Array:
        return np.array([kin.q[self.iq]])

    def _error(self, kin: Kinematics, x_ref: list[float]) -> list[float]:
        return [x_ref[0] - float(kin.q[self.iq])]

    def _measure(self, kin: Kinematics) -> tuple[Array, list[float], list[float]]:
        return self._J, [0.0], [float(kin.v[self.iv])]

    def row_lists(
        self, kin: Kinematics, t: float
    ) -> tuple[Array, list[float], list[float], list[float]]:
        """As :meth:`MotionTask.row_lists`; a held reference in scalar arithmetic."""
        refs = self._refs
        if refs is None or not self._held:
            return super().row_lists(kin, t)
        e = refs[0]._v - float(kin.q[self.iq])  # type: ignore[attr-defined]
        f = self._kp_l[0] * e - self._kd_l[0] * float(kin.v[self.iv])  # ẋ_ref = ẍ_ref = 0
        return self._J, [0.0], [f], [e]


class PostureTask(MotionTask):
    """Actuated-joint posture: rows e_iᵀ for the named joints (all actuated joints by default).

    Args:
        target: joint name → reference [rad]; joints not named hold their start value.

    """

    def __init__(
        self,
        name: str,
        robot: RobotModel,
        *,
        joints: Sequence[str] | None = None,
        target: dict[str, RefLike] | None = None,
        kp: float | Sequence[float] = 10.0,
        kd: float | Sequence[float] | None = None,
    ) -> None:
        names = list(joints) if joints is not None else list(robot.actuated_joint_names)
        self.iv = np.array([robot.joint_v_index(j) for j in names], dtype=int)
        self.iq = np.array([robot.joint_q_index(j) for j in names], dtype=int)
        target = target or {}
        for j in target:
            if j not in names:
                raise ConfigError(f"task '{name}': joint '{j}' is not in {names}", field="target")
        self.nv = robot.nv
        self.row_names = tuple(f"{name}/{j}" for j in names)
        self._J = np.zeros((len(names), self.nv))
        self._J[np.arange(len(names)), self.iv] = 1.0
        self._J.setflags(write=False)
        self._kmask = [0.0] * self.nv
        super().__init__(name, len(names), [target.get(j) for j in names], kp, kd)
        # contiguous joints (the usual case): slices instead of gathers
        self._q_rows = _as_slice(self.iq)
        self._v_rows = _as_slice(self.iv)
        self._x_ref: Array | None = None

    def reset(self, kin: Kinematics) -> None:
        """Bind the references (see :meth:`MotionTask.reset`)."""
        super().reset(kin)
        self._x_ref = np.array([r._v for r in self._refs]) if self._held else None  # type: ignore[attr-defined]

    def _kernel_rows(self) -> list[list[float]] | None:
        return [
            self._row(i, 4, iq=iq, iv=iv)
            for i, (iq, iv) in enumerate(zip(self.iq.tolist(), self.iv.tolist(), strict=True))
        ]

    def _current(self, kin: Kinematics) -> Array:
        return kin.q[self._q_rows]

    def _measure(self, kin: Kinematics) -> tuple[Array, list[float], list[float]]:
        return self._J, [0.0] * len(self.iv), kin.v[self._v_rows].tolist()

    def row_lists(
        self, kin: Kinematics, t: float
    ) -> tuple[Array, list[float], list[float], list[float]]:
        """As :meth:`MotionTask.row_lists`; held references in a few array operations."""
        if self._x_ref is None or not self._held:
            return super().row_lists(kin, t)
        e = self._x_ref - kin.q[self._q_rows]
        f_star = self.kp * e - self.kd * kin.v[self._v_rows]  # ẋ_ref = ẍ_ref = 0
        return self._J, [0.0] * len(self.iv), f_star.tolist(), e.tolist()


def _frozen(x: ArrayLike) -> Array:
    """A read-only float copy of ``x`` (a task's settings are replaced, never edited in place)."""
    a = np.array(x, dtype=float)
    a.setflags(write=False)
    return a


def _as_slice(index: Array) -> slice | Array:
    """``index`` as a slice when it is a contiguous increasing range, else itself."""
    if len(index) and np.array_equal(index, np.arange(index[0], index[0] + len(index))):
        return slice(int(index[0]), int(index[0]) + len(index))
    return index


class CoMTask(MotionTask):
    """Centre of mass along selected world axes [m]."""

    def __init__(
        self,
        name: str,
        robot: RobotModel,
        *,
        axes: str = "xyz",
        target: Sequence[RefLike] | None = None,
        relative: bool = False,
        kp: float | Sequence[float] = 100.0,
        kd: float | Sequence[float] | None = None,
    ) -> None:
        self.P, labels = _axis_rows(axes, name)
        self._xyz = bool(np.array_equal(self.P, np.eye(3)))
        self.row_names = tuple(f"{name}/{a}" for a in labels)
        super().__init__(name, len(self.P), target, kp, kd, relative=relative)

    def _current(self, kin: Kinematics) -> Array:
        return kin.com if self._xyz else self.P.dot(kin.com)

    def _measure(self, kin: Kinematics) -> tuple[Array, list[float], list[float]]:
        Jcom = kin.com_jacobian
        if self._xyz:  # P = I: skip three exact identity products
            return Jcom, kin.com_drift.tolist(), Jcom.dot(kin.v).tolist()
        P = self.P
        return P.dot(Jcom), P.dot(kin.com_drift).tolist(), P.dot(Jcom.dot(kin.v)).tolist()


def critical_damping(kp: float) -> float:
    """K_d = 2√K_p: critical damping of the unit-mass error dynamics [1/s]."""
    return 2.0 * math.sqrt(kp)
