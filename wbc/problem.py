"""The per-tick problem every whole-body controller consumes: stacked contact and motion terms.

Contacts and tasks emit linear terms; :func:`build_problem` stacks them (contact rows highest
priority first) into one frozen :class:`ControlProblem`. The analytic controller and the
hierarchical QP read the same object and never look at contact or task types.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from wbc import kernels
from wbc.contacts import Contact
from wbc.contacts import moves as contact_moves
from wbc.contacts import revision as contact_revision
from wbc.errors import InvalidState
from wbc.model import Kinematics
from wbc.tasks import MotionTask, Reference, _Hold
from wbc.tasks import revision as task_revision

Array = NDArray[np.float64]
_T = TypeVar("_T")


@dataclass(frozen=True)
class ContactSpace:
    """Stacked contact rows (eq. 2), highest priority first.

    Attributes:
        J: J_c, shape (m, nv).
        drift: J̇_c q̇ [m/s², rad/s²], shape (m,).
        velocity: ϑ_c = J_c q̇ [m/s, rad/s], shape (m,).
        channels: row names, shape (m,).
        priority: contact priority of each row (0 highest), shape (m,).
        stiffness: model stiffness k̂_s of each row [N/m or N·m/rad], shape (m,).

    """

    J: Array
    drift: Array
    velocity: Array
    channels: tuple[str, ...]
    priority: NDArray[np.int64]
    stiffness: Array

    @property
    def m(self) -> int:
        """Number of contact rows."""
        return len(self.channels)


@dataclass(frozen=True)
class MotionSpace:
    """Stacked motion-task rows, in task order (earlier tasks keep rank first).

    Attributes:
        J: J_m, shape (k, nv).
        drift: J̇_m q̇, shape (k,).
        f_star: commanded task accelerations f_m*, shape (k,).
        error: task errors, shape (k,).
        names: row names, shape (k,).
        levels: priority level of each row (smaller is higher; all equal: one motion level),
            shape (k,).
        weights: weight of each row inside its level (least-squares weight), shape (k,).

    """

    J: Array
    drift: Array
    f_star: Array
    error: Array
    names: tuple[str, ...]
    levels: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    weights: Array = field(default_factory=lambda: np.zeros(0))

    @property
    def k(self) -> int:
        """Number of motion rows."""
        return len(self.names)


def order_contacts(contacts: Sequence[Contact]) -> list[Contact]:
    """Contacts sorted by priority (0 first), stable for equal priorities."""
    return sorted(contacts, key=lambda c: c.priority)


def record(cls: type[_T], **fields: object) -> _T:
    """An instance of the frozen dataclass ``cls`` without its per-field ``__setattr__`` calls.

    Every field must be given (no defaults are applied, no ``__post_init__`` runs).
    """
    obj = object.__new__(cls)
    obj.__dict__.update(fields)
    return obj


_record = record


class _ContactPlan:
    """What stays fixed while the contact list and the contacts' settings do not change.

    With the compiled kernels it also holds the rows' parameters for :func:`wbc.kernels.rows`,
    refreshed per contact when its :meth:`Contact.param_rows` changes.
    """

    __slots__ = (
        "channels", "contacts", "joints", "m", "masks", "moved", "params", "priority",
        "revision", "spans", "src", "stiffness", "tidx",
    )  # fmt: skip

    def __init__(self, contacts: Sequence[Contact]) -> None:
        channels: tuple[str, ...] = ()
        joints: tuple[int, ...] = ()
        priority: list[int] = []
        stiffness: list[float] = []
        spans: list[tuple[int, int]] = []
        for c in contacts:
            n_r = c.n_rows
            spans.append((len(channels), len(channels) + n_r))
            channels += c.channels
            joints += c._row_joints
            priority += [c.priority] * n_r
            stiffness += [c.stiffness] + [c.moment_stiffness] * (n_r - 1)
        self.contacts = tuple(contacts)
        self.channels = channels
        self.joints = joints
        self.m = len(channels)
        self.spans = spans
        self.priority = np.array(priority, dtype=np.int64)
        self.priority.setflags(write=False)
        self.stiffness = np.array(stiffness, dtype=float)
        self.stiffness.setflags(write=False)
        self.revision = contact_revision()
        self.masks = np.array([c._mask for c in contacts for _ in range(c.n_rows)])
        self.tidx = max((c._tidx for c in contacts), default=-1)
        self.params: Array | None = None
        self.src: list[object] = [None] * len(contacts)
        self.moved = -1

    def kernel_params(self) -> Array:
        """The rows' parameters for :func:`wbc.kernels.rows`, current with every contact."""
        params = self.params
        if params is None:
            params = np.zeros((self.m, kernels.ROW_MASK + self.masks.shape[1]))
            for c, (a, b) in zip(self.contacts, self.spans, strict=True):
                params[a:b, kernels.ROW_GROUP] = c._group
            params[:, kernels.ROW_MASK :] = self.masks
            self.params = params
        elif self.moved == contact_moves():
            return params
        self.moved = contact_moves()
        src = self.src
        for i, c in enumerate(self.contacts):
            p = c.param_rows()
            if p is not src[i]:  # kind, frame, point, direction of each row
                a, b = self.spans[i]
                rows = np.array(p)
                params[a:b, :2] = rows[:, :2]
                params[a:b, kernels.ROW_POINT : kernels.ROW_IQ] = rows[:, 2:8]
                src[i] = p
        return params


_plans: dict[tuple[Contact, ...], _ContactPlan] = {}


def _contact_plan(contacts: Sequence[Contact]) -> _ContactPlan:
    key = tuple(contacts)
    plan = _plans.get(key)
    if plan is None or plan.revision != contact_revision():
        if len(_plans) > 256:
            _plans.clear()
        plan = _plans[key] = _ContactPlan(key)
    return plan


def stack_contacts(contacts: Sequence[Contact], kin: Kinematics) -> ContactSpace:
    """Stack the rows of ``contacts`` (in the given order) at snapshot ``kin``.

    Every row is a 6-vector weight on the world joint Jacobian of its body
    (:meth:`Contact.emit_rows`): J_c = (W J_world) ∘ support masks. With the compiled kernels
    (:func:`wbc.kernels.compiled`) all rows, drifts and velocities come from one call of
    :func:`wbc.kernels.rows` on the snapshot's buffer; otherwise from one matrix product over the
    rows the contacts emit in Python. The arrays are new at every call.
    """
    if not contacts:
        nv = kin.robot.nv
        e = np.zeros(0)
        return ContactSpace(np.zeros((0, nv)), e, e, (), np.zeros(0, dtype=np.int64), e)
    plan = _contact_plan(contacts)
    if kernels.compiled() and plan.tidx < kin._nt:
        robot = kin.robot
        m, nv = plan.m, robot.nv
        out = np.empty(m * (nv + 2))
        kernels.warm_up()
        kernels.rows(
            kin._buf, robot.nq, nv, kin._ng, kin._nt, plan.kernel_params(), False, out
        )  # fmt: skip
        cs = object.__new__(ContactSpace)
        cs.__dict__.update(
            J=out[: m * nv].reshape(m, nv), drift=out[m * nv : m * nv + m],
            velocity=out[m * nv + m :], channels=plan.channels, priority=plan.priority,
            stiffness=plan.stiffness,
        )  # fmt: skip
        return cs
    W: list[list[float]] = []
    velocity: list[float] = []
    drift: list[float] = []
    for c in contacts:
        c.emit_rows(kin, W, velocity, drift)
    J = np.dot(W, kin.world_jacobians()[0])
    J *= kin.robot._row_mask(plan.joints)
    dv = np.array((drift, velocity))
    return _record(
        ContactSpace,
        J=J,
        drift=dv[0],
        velocity=dv[1],
        channels=plan.channels,
        priority=plan.priority,
        stiffness=plan.stiffness,
    )


class _TaskPlan:
    """What stays fixed while the task list and the tasks' settings do not change.

    ``revision`` is the tasks' setting counter (:func:`wbc.tasks.revision`) it was built at; with
    the compiled kernels, ``params`` holds every row for :func:`wbc.kernels.rows` (kind −1 for
    the rows of tasks that are not compiled, which ``generic`` lists with their row span),
    ``points`` the tasks whose point is refreshed at every tick and ``dynamic`` the rows whose
    references are signals, evaluated at every tick.
    """

    __slots__ = (
        "dynamic", "generic", "levels", "names", "params", "points", "revision", "tidx",
        "weights",
    )  # fmt: skip

    def __init__(self, tasks: Sequence[MotionTask], compiled: bool, nv: int) -> None:
        names: tuple[str, ...] = ()
        levels: list[int] = []
        weights: list[float] = []
        for task in tasks:
            names += task.row_names
            levels += [task.level] * task.dim
            weights += [task.weight] * task.dim
        self.names = names
        self.levels = np.array(levels, dtype=np.int64)
        self.levels.setflags(write=False)
        self.weights = np.array(weights, dtype=float)
        self.weights.setflags(write=False)
        self.params: Array | None = None
        self.generic: list[tuple[MotionTask, int, int]] = []
        self.points: list[list[object]] = []
        self.dynamic: list[tuple[int, Reference]] = []
        self.tidx = -1
        self.revision = task_revision()
        if not compiled or not tasks:
            return
        rows: list[list[float]] = []
        for task in tasks:
            r0 = len(rows)
            spec = task._kernel_rows()
            if spec is None:
                skip = [float(kernels.KIND_SKIP)] + [0.0] * (kernels.rows_width(nv) - 1)
                rows += [skip] * task.dim
                self.generic.append((task, r0, r0 + task.dim))
                continue
            rows += spec
            if task._has_point:
                self.points.append([task, r0, r0 + len(spec), task.point])  # type: ignore[attr-defined]
            for i, ref in enumerate(task._refs or ()):
                if type(ref) is not _Hold:
                    self.dynamic.append((r0 + i, ref))
        if len(rows) != len(names):
            raise InvalidState(
                f"the tasks emitted {len(rows)} rows, their row names say {len(names)}"
            )
        self.params = np.array(rows)
        kinds = self.params[:, kernels.ROW_KIND]
        on_frames = (kinds >= 0) & (kinds != kernels.KIND_JOINT)
        self.tidx = int(np.where(on_frames, self.params[:, kernels.ROW_FRAME], -1).max())

    def refresh(self, t: float) -> None:
        """Write the tick's points and signal references into ``params``."""
        params = self.params
        assert params is not None
        for entry in self.points:
            task: Any = entry[0]
            follow = task.__dict__.get("follow")
            point = task.point if follow is None else follow.point
            if point is not entry[3]:
                task._sync()
                params[entry[1] : entry[2], kernels.ROW_POINT : kernels.ROW_DIR] = point
                entry[3] = point
        for r, ref in self.dynamic:
            params[r, kernels.ROW_REF] = ref.value(t)
            params[r, kernels.ROW_REF + 1] = ref.derivative(t)
            params[r, kernels.ROW_REF + 2] = ref.second_derivative(t)


_task_plans: dict[tuple[MotionTask, ...], _TaskPlan] = {}


def _task_plan(tasks: Sequence[MotionTask], kin: Kinematics) -> _TaskPlan:
    ts = tuple(tasks)
    plan = _task_plans.get(ts)
    if plan is None or plan.revision != task_revision():
        for task in ts:  # bind the references on first use, as row_lists does
            if task._refs is None:
                task.reset(kin)
        if len(_task_plans) > 256:
            _task_plans.clear()
        plan = _task_plans[ts] = _TaskPlan(ts, kernels.compiled(), kin.robot.nv)
    return plan


def stack_tasks(tasks: Sequence[MotionTask], kin: Kinematics, t: float) -> MotionSpace:
    """Stack the terms of ``tasks`` at snapshot ``kin`` and time ``t`` [s].

    With the compiled kernels the rows of the tasks that have a compiled form
    (:meth:`MotionTask._kernel_rows`) come from one call of :func:`wbc.kernels.rows` on the
    snapshot's buffer, the others from :meth:`MotionTask.row_lists`; without them (or on a tick
    where an orientation error is beyond :data:`wbc.kernels.LOG3_MAX`) every task's
    :meth:`MotionTask.row_lists`. Same numbers either way (to rounding).
    """
    if not tasks:
        nv = kin.robot.nv
        none = np.zeros(0)
        return MotionSpace(np.zeros((0, nv)), none, none, none, ())
    plan = _task_plan(tasks, kin)
    params = plan.params
    if params is not None and kernels.compiled() and plan.tidx < kin._nt:
        plan.refresh(t)
        robot = kin.robot
        k, nv = len(plan.names), robot.nv
        out = np.empty(k * (nv + 4))
        kernels.warm_up()
        status = kernels.rows(kin._buf, robot.nq, nv, kin._ng, kin._nt, params, True, out)
        if not status:
            J = out[: k * nv].reshape(k, nv)
            o = k * nv
            drift, f_star, error = out[o : o + k], out[o + 2 * k : o + 3 * k], out[o + 3 * k :]
            for task, a, b in plan.generic:
                Jt, d, f, e = task.row_lists(kin, t)
                J[a:b] = Jt
                drift[a:b] = d
                f_star[a:b] = f
                error[a:b] = e
            ms = object.__new__(MotionSpace)
            ms.__dict__.update(
                J=J, drift=drift, f_star=f_star, error=error, names=plan.names,
                levels=plan.levels, weights=plan.weights,
            )  # fmt: skip
            return ms
    Js: list[Array] = []
    drift_l: list[float] = []
    f_star_l: list[float] = []
    error_l: list[float] = []
    for task in tasks:
        J, d, f, e = task.row_lists(kin, t)
        Js.append(J)
        drift_l += d
        f_star_l += f
        error_l += e
    if len(drift_l) != len(plan.names):
        raise InvalidState(
            f"the tasks emitted {len(drift_l)} rows, their row names say {len(plan.names)}"
        )
    terms = np.array((drift_l, f_star_l, error_l))
    return record(
        MotionSpace,
        J=np.concatenate(Js) if len(Js) > 1 else Js[0].copy(),
        drift=terms[0],
        f_star=terms[1],
        error=terms[2],
        names=plan.names,
        levels=plan.levels,
        weights=plan.weights,
    )


@dataclass(frozen=True)
class ControlProblem:
    """Everything a whole-body controller needs at one tick.

    Attributes:
        kin: the kinematics snapshot (A, b, g, q, v).
        contact: stacked contact rows.
        f_star_c: commanded contact-space accelerations ϑ̇_c* (eq. 12) [m/s², rad/s²], (m,).
        f_hat: measured contact forces f̂_c [N, N·m], (m,), sign of docs/design.md §1.
        motion: stacked motion rows with their commanded accelerations f_m*.
        tau_known: known generalized force of the robot on its environment besides the contact
            rows' f̂_c [N·m], (nv,), e.g. the estimated friction Σ J_pᵀ f_t of the contacts;
            compensated like gravity (it enters b + g, so eqs. 9–11 and 21–23 carry it). None:
            nothing besides f̂_c.

    """

    kin: Kinematics
    contact: ContactSpace
    f_star_c: Array
    f_hat: Array
    motion: MotionSpace
    tau_known: Array | None = None

    @property
    def bias(self) -> Array:
        """The bias b + g (+ τ_known) [N·m], (nv,): compensated besides J_cᵀ f̂_c."""
        kin = self.kin
        if self.tau_known is None:
            return kin.nle
        return kin.nle + self.tau_known

    @property
    def J_c(self) -> Array:
        """Contact Jacobian J_c, shape (m, nv)."""
        return self.contact.J

    @property
    def J_m(self) -> Array:
        """Motion Jacobian J_m, shape (k, nv)."""
        return self.motion.J


def _vector(x: Array) -> Array:
    """``x`` as a 1-D float array (itself when it already is one)."""
    if type(x) is np.ndarray and x.ndim == 1 and x.dtype == np.float64:
        return x
    return np.asarray(x, dtype=float).reshape(-1)


F_MAX = 1.0e12
"""Largest accepted |entry| of f_c*, f̂_c and f_m* [m/s², rad/s², N, N·m]: beyond it a value is a
numerical accident, not a command or a measurement."""


def build_problem(
    kin: Kinematics,
    contact: ContactSpace,
    motion: MotionSpace,
    f_star_c: Array,
    f_hat: Array,
    tau_known: Array | None = None,
) -> ControlProblem:
    """Check the commanded and measured terms and build the problem.

    ``tau_known``: the known generalized force of :class:`ControlProblem` (None: none).

    Raises:
        InvalidState: a vector of the wrong shape, or an entry that is NaN, infinite or larger
            in magnitude than F_MAX.

    """
    m = len(contact.channels)
    f_star_c = _vector(f_star_c)
    f_hat = _vector(f_hat)
    if f_star_c.shape[0] != m or f_hat.shape[0] != m:
        for label, arr in (("f_star_c", f_star_c), ("f_hat", f_hat)):
            if arr.shape != (m,):
                raise InvalidState(
                    f"{label} must have one entry per contact row {contact.channels}, "
                    f"got {arr.shape}"
                )
    # Σ|x| ≤ F_MAX implies every entry within ±F_MAX (NaN propagates and fails the comparison;
    # Python floats overflow to inf without a warning); anything else takes the exact per-entry
    # test that names the rows
    values = f_star_c.tolist()
    values += f_hat.tolist()
    values += motion.f_star.tolist()
    if not sum(map(abs, values)) <= F_MAX:
        _check_magnitudes(
            (
                ("f_star_c", f_star_c, contact.channels),
                ("f_hat", f_hat, contact.channels),
                ("motion f_m*", motion.f_star, motion.names),
            )
        )
    if tau_known is not None:
        tau_known = _vector(tau_known)
        nv = kin.A.shape[0]
        if tau_known.shape != (nv,) or not np.all(np.abs(tau_known) <= F_MAX):
            raise InvalidState(
                f"tau_known must be finite, within ±{F_MAX:g}, with shape ({nv},); "
                f"got {tau_known.shape}: {tau_known}"
            )
    problem = object.__new__(ControlProblem)  # every field given: no __setattr__ per field
    problem.__dict__.update(
        kin=kin, contact=contact, f_star_c=f_star_c, f_hat=f_hat, motion=motion,
        tau_known=tau_known,
    )  # fmt: skip
    return problem


def _check_magnitudes(vectors: Sequence[tuple[str, Array, tuple[str, ...]]]) -> None:
    for label, arr, names in vectors:
        bad = np.flatnonzero(~np.isfinite(arr)).tolist()
        if bad:
            raise InvalidState(
                f"{label} contains NaN/inf for rows {[names[i] for i in bad]}: {arr[bad]}"
            )
        big = np.flatnonzero(np.abs(arr) > F_MAX).tolist()
        if big:
            raise InvalidState(
                f"{label} exceeds {F_MAX:g} in magnitude for rows {[names[i] for i in big]}: "
                f"{arr[big]}"
            )
