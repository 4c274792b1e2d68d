"""The per-tick problem every whole-body controller consumes: stacked contact and motion terms.

Contacts and tasks emit linear terms; :func:`build_problem` stacks them (contact rows highest
priority first) into one frozen :class:`ControlProblem`. The analytic controller and the
hierarchical QP read the same object and never look at contact or task types.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from wbc.contacts import Contact
from wbc.errors import InvalidState
from wbc.model import Kinematics
from wbc.tasks import MotionTask

Array = NDArray[np.float64]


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

    """

    J: Array
    drift: Array
    f_star: Array
    error: Array
    names: tuple[str, ...]

    @property
    def k(self) -> int:
        """Number of motion rows."""
        return len(self.names)


def order_contacts(contacts: Sequence[Contact]) -> list[Contact]:
    """Contacts sorted by priority (0 first), stable for equal priorities."""
    return sorted(contacts, key=lambda c: c.priority)


def stack_contacts(contacts: Sequence[Contact], kin: Kinematics) -> ContactSpace:
    """Stack the rows of ``contacts`` (in the given order) at snapshot ``kin``."""
    nv = kin.robot.nv
    if not contacts:
        e = np.zeros(0)
        return ContactSpace(np.zeros((0, nv)), e, e, (), np.zeros(0, dtype=np.int64), e)
    # one 6-vector weight per row on its frame's Jacobian: J_c = W J_frames in one product
    weights: list[list[float]] = []
    drift: list[float] = []
    velocity: list[float] = []
    channels: tuple[str, ...] = ()
    priority: list[int] = []
    stiffness: list[float] = []
    frames: dict[int, int] = {}  # frame id -> block index in the stacked frame Jacobians
    blocks: list[Array] = []
    row_block: list[int] = []
    for c in contacts:
        w, d, v, ft = c.row_weights(kin)
        k = frames.get(c.frame_id)
        if k is None:
            k = frames[c.frame_id] = len(blocks)
            blocks.append(ft.J)
        n_r = len(w)
        weights += w
        drift += d
        velocity += v
        channels += c.channels
        priority += [c.priority] * n_r
        stiffness += [c.stiffness] + [c.moment_stiffness] * (n_r - 1)
        row_block += [k] * n_r
    if len(blocks) == 1:
        J = np.array(weights) @ blocks[0]
    else:
        zeros = [0.0] * (6 * len(blocks))
        wide = []
        for w, k in zip(weights, row_block, strict=True):
            row = zeros.copy()
            row[6 * k : 6 * k + 6] = w
            wide.append(row)
        J = np.array(wide) @ np.concatenate(blocks)
    return ContactSpace(
        J=J,
        drift=np.array(drift),
        velocity=np.array(velocity),
        channels=channels,
        priority=np.array(priority, dtype=np.int64),
        stiffness=np.array(stiffness),
    )


def stack_tasks(tasks: Sequence[MotionTask], kin: Kinematics, t: float) -> MotionSpace:
    """Stack the terms of ``tasks`` at snapshot ``kin`` and time ``t`` [s]."""
    nv = kin.robot.nv
    if not tasks:
        e = np.zeros(0)
        return MotionSpace(np.zeros((0, nv)), e, e, e, ())
    Js: list[Array] = []
    drift: list[float] = []
    f_star: list[float] = []
    error: list[float] = []
    names: tuple[str, ...] = ()
    for task in tasks:
        J, d, f, e = task.term_lists(kin, t)
        Js.append(J)
        drift += d
        f_star += f
        error += e
        names += task.row_names
    return MotionSpace(
        J=np.concatenate(Js),
        drift=np.array(drift),
        f_star=np.array(f_star),
        error=np.array(error),
        names=names,
    )


@dataclass(frozen=True)
class ControlProblem:
    """Everything a whole-body controller needs at one tick.

    Attributes:
        kin: the kinematics snapshot (A, b, g, q, v).
        contact: stacked contact rows.
        f_star_c: commanded contact-space accelerations ϑ̇_c* (eq. 12) [m/s², rad/s²], (m,).
        f_hat: measured contact forces f̂_c [N, N·m], (m,), sign of DESIGN §1.
        motion: stacked motion rows with their commanded accelerations f_m*.

    """

    kin: Kinematics
    contact: ContactSpace
    f_star_c: Array
    f_hat: Array
    motion: MotionSpace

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


def build_problem(
    kin: Kinematics,
    contact: ContactSpace,
    motion: MotionSpace,
    f_star_c: Array,
    f_hat: Array,
) -> ControlProblem:
    """Check the shapes and finiteness of the commanded and measured terms; build the problem."""
    m = contact.m
    f_star_c = _vector(f_star_c)
    f_hat = _vector(f_hat)
    for label, arr in (("f_star_c", f_star_c), ("f_hat", f_hat)):
        if arr.shape != (m,):
            raise InvalidState(
                f"{label} must have one entry per contact row {contact.channels}, got {arr.shape}"
            )
    # one finiteness test for all three vectors: NaN/inf propagate through the dot products
    # (an overflow to inf of finite values falls through to the exact per-vector tests)
    total = float(f_star_c @ f_star_c) + float(f_hat @ f_hat) + float(motion.f_star @ motion.f_star)
    if not math.isfinite(total):
        for label, arr in (("f_star_c", f_star_c), ("f_hat", f_hat)):
            if not np.all(np.isfinite(arr)):
                raise InvalidState(f"{label} contains NaN/inf: {arr}")
        if not np.all(np.isfinite(motion.f_star)):
            raise InvalidState(f"motion f_m* contains NaN/inf for rows {motion.names}")
    return ControlProblem(kin, contact, f_star_c, f_hat, motion)
