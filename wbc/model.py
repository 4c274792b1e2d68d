"""Robot-model layer over pinocchio: :class:`RobotModel` and the per-tick :class:`Kinematics`.

The controller and the plant each hold their own :class:`RobotModel`, so model mismatch is a
setting, never a hack. Everything downstream of the state reads one :class:`Kinematics` snapshot,
computed once per tick.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from wbc.errors import ConfigError, FrameNotFound, InvalidState

Array = NDArray[np.float64]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

V_MAX = 1.0e4
"""Largest accepted |v_i| [rad/s or m/s]: far beyond any robot, short of a float overflow."""
Q_MAX = 1.0e6
"""Largest accepted |q_i| [rad or m]: beyond it a configuration is a numerical accident."""
_AUTO_TRACK = 32  # frames queried on a snapshot join the batch of later ones, up to this many


def _readonly(a: Array) -> Array:
    a.setflags(write=False)
    return a


def _skew(r: Array) -> Array:
    x, y, z = r.tolist()
    return np.array(((0.0, -z, y), (z, 0.0, -x), (-y, x, 0.0)))


def cross(a: Array, b: Array) -> Array:
    """Cross product of two 3-vectors (np.cross costs ~60 µs per call here; this ~2 µs)."""
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    return np.array((a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0))


@dataclass(frozen=True)
class RobotInfo:
    """Metadata of a robot folder (``robots/<name>/robot.yaml``), already validated.

    Attributes:
        tools: tool name → (frame name, tip radius [m]).
        poses: named configurations, joint name → angle [rad].
        contact_geometry: raw contact-geometry entries (spheres, capsules) for the plant.
        experiments: raw experiment entries (initial pose, surfaces) for bundled scenarios.
        extra: every other key of robot.yaml, untouched.

    """

    tools: Mapping[str, tuple[str, float]] = field(default_factory=dict)
    poses: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    contact_geometry: tuple[Mapping[str, Any], ...] = ()
    experiments: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    extra: Mapping[str, Any] = field(default_factory=dict)


class RobotModel:
    """A pinocchio model with the metadata a whole-body controller needs.

    Fixed-base robots actuate every joint; a floating base (a ``JointModelFreeFlyer`` root joint)
    leaves the first 6 velocity coordinates unactuated, and ``S`` selects the actuated ones:
    ``tau_full = Sᵀ tau``.

    Args:
        model: pinocchio model; copied, so the caller's object is never mutated.
        name: robot name used in messages.
        visual_model: visual geometry for viewers, or None.
        collision_model: collision geometry, or None.
        torque_limits: symmetric actuator limits ``|tau| <= torque_limits`` [N·m], shape (nu,);
            None takes ``model.effortLimit`` of the actuated coordinates (inf where it is 0).
        info: metadata from robot.yaml.

    """

    def __init__(
        self,
        model: pin.Model,
        *,
        name: str | None = None,
        visual_model: pin.GeometryModel | None = None,
        collision_model: pin.GeometryModel | None = None,
        torque_limits: Array | None = None,
        info: RobotInfo | None = None,
    ) -> None:
        self.model: pin.Model = pin.Model(model)
        self.name: str = name or model.name or "robot"
        self.visual_model = visual_model
        self.collision_model = collision_model
        self.info: RobotInfo = info or RobotInfo()
        root = self.model.joints[1].shortname() if self.model.njoints > 1 else ""
        self.floating_base: bool = root == "JointModelFreeFlyer"
        self.nq: int = self.model.nq
        self.nv: int = self.model.nv
        self.n_base: int = 6 if self.floating_base else 0
        self.nu: int = self.nv - self.n_base
        self.actuated_joint_names: tuple[str, ...] = tuple(
            self.model.names[j]
            for j in range(1, self.model.njoints)
            if not (self.floating_base and j == 1)
        )
        self.S: Array = _readonly(np.eye(self.nv)[self.n_base :].copy())
        if torque_limits is None:
            lim = np.array(self.model.effortLimit[self.n_base :], dtype=float)
            lim[lim <= 0.0] = np.inf
        else:
            lim = np.asarray(torque_limits, dtype=float).reshape(-1)
            if lim.shape != (self.nu,) or np.any(~(lim > 0)):
                raise ConfigError(
                    f"torque_limits of {self.name} must be {self.nu} positive values, got {lim}",
                    field="torque_limits",
                )
            self.model.effortLimit[self.n_base :] = np.where(np.isfinite(lim), lim, 0.0)
        self.torque_limits: Array = _readonly(lim)
        self.q_lower: Array = _readonly(np.array(self.model.lowerPositionLimit, dtype=float))
        self.q_upper: Array = _readonly(np.array(self.model.upperPositionLimit, dtype=float))
        self._frame_ids = {self.model.frames[i].name: i for i in range(len(self.model.frames))}
        # One working pinocchio Data for every snapshot of this model: a snapshot copies what it
        # exposes, and recomputes its own Data only if it is asked for more after a newer tick.
        self._data = self.model.createData()
        data = self._data
        # live views into the working Data (pinocchio writes these buffers in place)
        self._J_world = _readonly(data.J)  # world-frame joint Jacobians, (6, nv)
        self._dJ_world = _readonly(data.dJ)  # their time derivative, (6, nv)
        self._J_world_T = self._J_world.T
        self._dJ_world_T = self._dJ_world.T
        self._M = _readonly(data.M)  # CRBA output (the Python binding symmetrizes it)
        self._nle = _readonly(data.nle)
        self._gravity = _readonly(data.g)
        self._owner = -1  # tick whose state the working Data holds
        self._ticks = 0
        # support mask of each joint: 1 on the velocity coordinates that move its body
        masks = np.zeros((self.model.njoints, self.nv))
        for j in range(1, self.model.njoints):
            for s in self.model.supports[j]:
                if s:
                    js = self.model.joints[s]
                    masks[j, js.idx_v : js.idx_v + js.nv] = 1.0
        self._joint_mask = _readonly(masks)
        self._frame_joint = [int(f.parentJoint) for f in self.model.frames]
        self._row_masks: dict[tuple[int, ...], Array] = {}
        # frames read eagerly by every snapshot (those of contacts and tasks), grouped by joint
        self._tracked: dict[int, int] = {}  # frame id -> group index
        self._track_se3: list[pin.SE3] = []  # references into data.oMf (kept alive for the views)
        self._track_views: list[tuple[int, Array, Array, int]] = []  # (fid, R, o, group)
        self._groups: list[int] = []  # parent joint of each group
        self._group_masks = np.zeros((0, self.nv))
        self._q_labels, self._v_labels = self._coordinate_labels()

    def _coordinate_labels(self) -> tuple[list[str], list[str]]:
        """Joint name (with the axis of multi-DOF joints) of every q and v coordinate."""
        ql = [""] * self.nq
        vl = [""] * self.nv
        for j in range(1, self.model.njoints):
            jm, name = self.model.joints[j], self.model.names[j]
            for k in range(jm.nq):
                ql[jm.idx_q + k] = name if jm.nq == 1 else f"{name}[{k}]"
            for k in range(jm.nv):
                vl[jm.idx_v + k] = name if jm.nv == 1 else f"{name}[{k}]"
        return ql, vl

    def track_frame(self, frame_id: int) -> None:
        """Have every snapshot read frame ``frame_id`` eagerly (contacts and tasks call this).

        A tracked frame's pose and spatial velocity and acceleration come out of the snapshot's
        batch (one matrix product for all tracked frames) instead of per-frame queries.
        """
        if frame_id in self._tracked:
            return
        joint = self._frame_joint[frame_id]
        if joint not in self._groups:
            self._groups.append(joint)
            self._group_masks = _readonly(self._joint_mask[self._groups].copy())
        group = self._groups.index(joint)
        self._tracked[frame_id] = group
        M = self._data.oMf[frame_id]  # a reference: its views follow updateFramePlacements
        self._track_se3.append(M)
        self._track_views.append((frame_id, M.rotation, M.translation, group))

    def support_mask(self, frame_id: int) -> Array:
        """1 on the velocity coordinates that move frame ``frame_id``'s body, else 0, (nv,)."""
        return self._joint_mask[self._frame_joint[frame_id]]

    def _row_mask(self, joints: tuple[int, ...]) -> Array:
        """(len(joints), nv) support masks of rows attached to ``joints`` (cached)."""
        mask = self._row_masks.get(joints)
        if mask is None:
            if len(self._row_masks) > 256:
                self._row_masks.clear()
            mask = _readonly(self._joint_mask[list(joints)].copy())
            self._row_masks[joints] = mask
        return mask

    # ---------------------------------------------------------------- lookups
    @property
    def frame_names(self) -> list[str]:
        """All frame names of the model, in pinocchio order."""
        return list(self._frame_ids)

    def frame_id(self, name: str) -> int:
        """Index of frame ``name``; raises :class:`FrameNotFound` listing the frames that exist."""
        try:
            return self._frame_ids[name]
        except KeyError:
            raise FrameNotFound(name, self.name, self.frame_names) from None

    def has_frame(self, name: str) -> bool:
        """Whether a frame called ``name`` exists."""
        return name in self._frame_ids

    def _joint(self, name: str) -> int:
        if name in self.actuated_joint_names:
            return self.model.getJointId(name)
        raise FrameNotFound(name, self.name, list(self.actuated_joint_names), kind="joint")

    def joint_v_index(self, joint_name: str) -> int:
        """Index in v (and in the rows of A) of the 1-DOF joint ``joint_name``."""
        return int(self.model.joints[self._joint(joint_name)].idx_v)

    def joint_q_index(self, joint_name: str) -> int:
        """Index in q of the 1-DOF joint ``joint_name``."""
        return int(self.model.joints[self._joint(joint_name)].idx_q)

    def configuration(self, joints: Mapping[str, float], base: Array | None = None) -> Array:
        """Neutral configuration with the named joints set [rad] (and the base pose if floating).

        Args:
            joints: joint name → angle [rad]; names not in the model raise FrameNotFound.
            base: for a floating base, (7,) position [m] and quaternion (x, y, z, w).

        """
        q = pin.neutral(self.model)
        for name, value in joints.items():
            q[self.joint_q_index(name)] = float(value)
        if base is not None:
            if not self.floating_base:
                raise ConfigError(f"{self.name} has a fixed base; no base pose allowed")
            q[:7] = np.asarray(base, dtype=float)
        return q

    def pose(self, name: str) -> Array:
        """The named configuration ``name`` from robot.yaml (with its base pose, if it has one)."""
        if name not in self.info.poses:
            raise ConfigError(
                f"pose '{name}' not defined for {self.name}; poses: {', '.join(self.info.poses)}"
            )
        base = (self.info.extra.get("base_poses") or {}).get(name)
        return self.configuration(self.info.poses[name], None if base is None else np.array(base))

    def copy(self) -> RobotModel:
        """Deep copy (pinocchio model included), e.g. for the plant's own model."""
        return RobotModel(
            self.model,
            name=self.name,
            visual_model=self.visual_model,
            collision_model=self.collision_model,
            torque_limits=None
            if not np.all(np.isfinite(self.torque_limits))
            else self.torque_limits.copy(),
            info=copy.deepcopy(self.info),
        )

    def __deepcopy__(self, memo: dict[int, Any]) -> RobotModel:
        # the per-tick views point into this model's own Data: a copy builds its own
        return self.copy()

    # ---------------------------------------------------------------- per tick
    def check_state(self, q: Array, v: Array) -> tuple[Array, Array]:
        """Return read-only float copies of (q, v); raise InvalidState on a state out of range.

        A state is accepted when both have the model's shapes, every entry is finite,
        ``|q_i| <= Q_MAX`` and ``|v_i| <= V_MAX``; the message names the offending joints.
        """
        if (
            type(q) is np.ndarray
            and type(v) is np.ndarray
            and q.shape == (self.nq,)
            and v.shape == (self.nv,)
        ):
            qv = np.concatenate((q, v), dtype=np.float64)  # one owned buffer for both
        else:
            q = np.array(q, dtype=float)
            v = np.array(v, dtype=float)
            if q.shape != (self.nq,) or v.shape != (self.nv,):
                raise InvalidState(
                    f"{self.name}: state must have q shape ({self.nq},) and v shape "
                    f"({self.nv},), got {q.shape} and {v.shape}"
                )
            qv = np.concatenate((q, v))
        qv.setflags(write=False)
        q, v = qv[: self.nq], qv[self.nq :]
        # Σ|x| ≤ V_MAX (≤ Q_MAX) implies every entry within both bounds (NaN propagates and fails
        # the comparison; Python floats overflow to inf without a warning); anything else takes
        # the exact per-coordinate test. Cheaper here than numpy reductions.
        if not sum(map(abs, qv.tolist())) <= V_MAX:
            self._check_ranges(q, v)
        return q, v

    def _check_ranges(self, q: Array, v: Array) -> None:
        bad_q = np.flatnonzero(~np.isfinite(q)).tolist()
        bad_v = np.flatnonzero(~np.isfinite(v)).tolist()
        if bad_q or bad_v:
            raise InvalidState(
                f"{self.name}: state contains NaN/inf at q indices {bad_q}, v indices {bad_v} "
                f"(joints {self._names(bad_q, bad_v)})"
            )
        big_q = np.flatnonzero(np.abs(q) > Q_MAX).tolist()
        big_v = np.flatnonzero(np.abs(v) > V_MAX).tolist()
        if big_q or big_v:
            raise InvalidState(
                f"{self.name}: state out of range (|q| <= {Q_MAX:g} rad or m, |v| <= {V_MAX:g} "
                f"rad/s or m/s) at q indices {big_q}, v indices {big_v} "
                f"(joints {self._names(big_q, big_v)}): q = {q[big_q]}, v = {v[big_v]}"
            )

    def _names(self, iq: list[int], iv: list[int]) -> str:
        names = [self._q_labels[i] for i in iq] + [self._v_labels[i] for i in iv]
        return ", ".join(dict.fromkeys(names))

    def kinematics(self, q: Array, v: Array) -> Kinematics:
        """Compute the read-only snapshot of everything the controllers need at (q, v).

        Raises:
            InvalidState: wrong shapes, NaN/inf, or a coordinate beyond Q_MAX / V_MAX.

        """
        q, v = self.check_state(q, v)
        return Kinematics(self, q, v)


@dataclass(frozen=True)
class PointTerms:
    """Kinematics of a point fixed on a link, world axes (LOCAL_WORLD_ALIGNED).

    Attributes:
        position: world position [m], shape (3,).
        J: linear Jacobian, shape (3, nv).
        velocity: world velocity J q̇ [m/s], shape (3,).
        drift: J̇ q̇, the classical acceleration at q̈ = 0 [m/s²], shape (3,).

    """

    position: Array
    J: Array
    velocity: Array
    drift: Array


class FrameTerms:
    """Everything about one frame at one snapshot, as plain floats for scalar arithmetic.

    The hot path (contact rows, point tasks) works on a handful of 3-vectors per frame, where a
    numpy call costs more than the arithmetic; these lists are read once per frame and tick.
    All quantities are LOCAL_WORLD_ALIGNED (world axes, at the frame origin).

    Attributes:
        R: R_world_frame, row-major nested list, shape (3, 3).
        o: p_world_frame [m], shape (3,).
        velocity: spatial velocity of the origin [m/s; rad/s], shape (6,).
        drift: J̇q̇ of the origin (classical acceleration at q̈ = 0) [m/s²; rad/s²], shape (6,).
        J: frame Jacobian [lin; ang], read-only array of shape (6, nv).

    """

    __slots__ = ("R", "_J", "_jacobian", "drift", "o", "velocity")

    def __init__(
        self,
        R: list[list[float]],
        o: list[float],
        velocity: list[float],
        drift: list[float],
        J: Array | None = None,
        *,
        jacobian: Callable[[], Array] | None = None,
    ) -> None:
        self.R = R
        self.o = o
        self.velocity = velocity
        self.drift = drift
        self._J = J
        self._jacobian = jacobian

    @property
    def J(self) -> Array:
        """Frame Jacobian [lin; ang], LOCAL_WORLD_ALIGNED, read-only, shape (6, nv)."""
        if self._J is None:
            if self._jacobian is None:
                raise AttributeError("FrameTerms built without a Jacobian")
            self._J = self._jacobian()
        return self._J

    def rotate(self, p: list[float]) -> list[float]:
        """R_world_frame p for a 3-vector in frame coordinates, as a list."""
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = self.R
        x, y, z = p
        return [
            r00 * x + r01 * y + r02 * z,
            r10 * x + r11 * y + r12 * z,
            r20 * x + r21 * y + r22 * z,
        ]

    def position(self, p: list[float]) -> list[float]:
        """World position [m] of the point ``p`` given in frame coordinates, as a list."""
        r, o = self.rotate(p), self.o
        return [r[0] + o[0], r[1] + o[1], r[2] + o[2]]

    def to_frame(self, x: list[float]) -> list[float]:
        """Frame coordinates of the world point ``x`` [m]: R_world_frameᵀ (x − o), as a list."""
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = self.R
        d0, d1, d2 = x[0] - self.o[0], x[1] - self.o[1], x[2] - self.o[2]
        return [
            r00 * d0 + r10 * d1 + r20 * d2,
            r01 * d0 + r11 * d1 + r21 * d2,
            r02 * d0 + r12 * d1 + r22 * d2,
        ]

    def point_velocity(self, r: list[float]) -> list[float]:
        """World velocity [m/s] of the point at ``r`` from the origin (world axes): v_o + ω × r."""
        v0, v1, v2, w0, w1, w2 = self.velocity
        return [v0 + w1 * r[2] - w2 * r[1], v1 + w2 * r[0] - w0 * r[2], v2 + w0 * r[1] - w1 * r[0]]


def point_rows(
    ft: FrameTerms, r: list[float], dirs: list[list[float]]
) -> tuple[list[list[float]], list[float], list[float]]:
    """Rows ``dᵀ J_p`` of a point fixed on a frame, as 6-vector weights on the frame's terms.

    For a world direction d and the point at ``r = p − o`` (world axes, from the frame origin),
    ``dᵀ J_p = [d; r × d]ᵀ J`` (J the frame Jacobian, LOCAL_WORLD_ALIGNED); the velocity of the
    row is ``[d; r × d]ᵀ v`` and its drift (classical acceleration at q̈ = 0)
    ``dᵀ(a_o + α × r + ω × (ω × r)) = [d; r × d]ᵀ a + (d·ω)(ω·r) − (d·r)|ω|²``.

    Args:
        ft: the frame's terms at the snapshot.
        r: R_world_frame p_frame [m], shape (3,).
        dirs: world unit directions d, shape (k, 3).

    Returns:
        (weights (k, 6), velocity [m/s] (k,), drift [m/s²] (k,)).

    """
    r0, r1, r2 = r
    v0, v1, v2, w0, w1, w2 = ft.velocity
    a0, a1, a2, al0, al1, al2 = ft.drift
    wr = w0 * r0 + w1 * r1 + w2 * r2
    ww = w0 * w0 + w1 * w1 + w2 * w2
    weights, vel, drift = [], [], []
    for d0, d1, d2 in dirs:
        c0, c1, c2 = r1 * d2 - r2 * d1, r2 * d0 - r0 * d2, r0 * d1 - r1 * d0  # r × d
        weights.append([d0, d1, d2, c0, c1, c2])
        vel.append(d0 * v0 + d1 * v1 + d2 * v2 + c0 * w0 + c1 * w1 + c2 * w2)
        drift.append(
            d0 * a0
            + d1 * a1
            + d2 * a2
            + c0 * al0
            + c1 * al1
            + c2 * al2
            + (d0 * w0 + d1 * w1 + d2 * w2) * wr
            - (d0 * r0 + d1 * r1 + d2 * r2) * ww
        )
    return weights, vel, drift


FrameState = tuple[list[list[float]], list[float], list[float], list[float]]
"""(R_world_frame (3, 3), p_world_frame [m] (3,), V, Ȧ) of one frame at one snapshot, as lists.

V = J_world v is the spatial velocity of the frame's body in world coordinates, taken at the
world origin [m/s; rad/s]; Ȧ = J̇_world v its spatial acceleration at q̈ = 0 [m/s²; rad/s²].
"""


def point_state(
    fr: FrameState, p_frame: list[float]
) -> tuple[list[float], list[float], list[float]]:
    """World position, velocity and classical acceleration at q̈ = 0 of a point fixed on a frame.

    With (v_O, ω) = V and (a_O, α) = Ȧ (world, at the origin): p = o + R p_frame,
    ṗ = v_O + ω × p, p̈ = a_O + α × p + ω × ṗ.

    Args:
        fr: the frame's state.
        p_frame: the point in frame coordinates [m], shape (3,).

    Returns:
        (p [m], ṗ [m/s], p̈ [m/s²]) in world coordinates, each a list of 3 floats.

    """
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = fr[0]
    o0, o1, o2 = fr[1]
    v0, v1, v2, w0, w1, w2 = fr[2]
    a0, a1, a2, b0, b1, b2 = fr[3]
    x, y, z = p_frame
    p0 = o0 + (r00 * x + r01 * y + r02 * z)
    p1 = o1 + (r10 * x + r11 * y + r12 * z)
    p2 = o2 + (r20 * x + r21 * y + r22 * z)
    u0 = v0 + (w1 * p2 - w2 * p1)
    u1 = v1 + (w2 * p0 - w0 * p2)
    u2 = v2 + (w0 * p1 - w1 * p0)
    return (
        [p0, p1, p2],
        [u0, u1, u2],
        [
            a0 + (b1 * p2 - b2 * p1) + (w1 * u2 - w2 * u1),
            a1 + (b2 * p0 - b0 * p2) + (w2 * u0 - w0 * u2),
            a2 + (b0 * p1 - b1 * p0) + (w0 * u1 - w1 * u0),
        ],
    )


def _lwa(fr: FrameState) -> tuple[list[float], list[float]]:
    """LOCAL_WORLD_ALIGNED velocity and classical acceleration of the frame origin, (6,) each."""
    o0, o1, o2 = fr[1]
    v0, v1, v2, w0, w1, w2 = fr[2]
    a0, a1, a2, b0, b1, b2 = fr[3]
    u0 = v0 + (w1 * o2 - w2 * o1)
    u1 = v1 + (w2 * o0 - w0 * o2)
    u2 = v2 + (w0 * o1 - w1 * o0)
    return [u0, u1, u2, w0, w1, w2], [
        a0 + (b1 * o2 - b2 * o1) + (w1 * u2 - w2 * u1),
        a1 + (b2 * o0 - b0 * o2) + (w2 * u0 - w0 * u2),
        a2 + (b0 * o1 - b1 * o0) + (w0 * u1 - w1 * u0),
        b0,
        b1,
        b2,
    ]


def _batch(model: pin.Model, data: pin.Data, q: Array, v: Array) -> None:
    """The snapshot's pinocchio calls: J, J̇ (world), frame placements, CRBA, b + g, g."""
    pin.computeJointJacobiansTimeVariation(model, data, q, v)
    pin.updateFramePlacements(model, data)
    pin.crba(model, data, q)
    pin.nonLinearEffects(model, data, q, v)
    pin.computeGeneralizedGravity(model, data, q)


class Kinematics:
    """Read-only snapshot of the robot's dynamics and kinematics at one state (q, v).

    Computed once per tick with one batch of pinocchio calls (world joint Jacobians and their
    time variation, frame placements, CRBA, non-linear effects, gravity) in the robot's working
    Data. The snapshot copies what it exposes (A, b, g, q, v and the state of every tracked
    frame, see :meth:`RobotModel.track_frame`), so it stays valid after newer ticks; any other
    query reads the working Data while it still holds this state and otherwise recomputes a
    private Data once (same algorithms, same numbers).

    Attributes:
        q: configuration, shape (nq,).
        v: generalized velocity, shape (nv,) [rad/s, m/s].
        A: joint-space inertia A(q) including armature [kg·m²], shape (nv, nv), symmetric.
        b: Coriolis and centrifugal torques b(q, v) [N·m], shape (nv,).
        g: gravity torques g(q) [N·m], shape (nv,).

    """

    def __init__(self, robot: RobotModel, q: Array, v: Array) -> None:
        self.robot = robot
        tick = robot._ticks
        robot._ticks = tick + 1
        robot._owner = tick
        self._tick = tick
        self._own: pin.Data | None = None
        self.q = q
        self.v = v
        _batch(robot.model, robot._data, q, v)
        A = robot._M.copy()  # pinocchio's Python crba returns the symmetric matrix
        A.setflags(write=False)
        self.A: Array = A
        g = robot._gravity.copy()
        b = robot._nle - g
        g.setflags(write=False)
        b.setflags(write=False)
        self.g: Array = g
        self.b: Array = b
        frames: dict[int, FrameState] = {}
        if robot._track_views:
            mv = robot._group_masks * v  # (groups, nv): v on each tracked body's support
            V = mv.dot(robot._J_world_T).tolist()  # ndarray.dot: a third of the cost of @ here
            Ad = mv.dot(robot._dJ_world_T).tolist()
            for fid, R, o, group in robot._track_views:
                frames[fid] = (R.tolist(), o.tolist(), V[group], Ad[group])
        self._frames = frames
        self._jac: dict[int, Array] = {}
        self._terms: dict[int, FrameTerms] = {}
        self._com: tuple[Array, Array, Array] | None = None

    @property
    def current(self) -> bool:
        """Whether the robot's working Data still holds this snapshot's state."""
        return self.robot._owner == self._tick

    @property
    def data(self) -> pin.Data:
        """The pinocchio Data holding this snapshot's state (read it, never write it).

        It holds the world joint Jacobians J and J̇ (``data.J``, ``data.dJ``), joint and frame
        placements, ``data.M`` (upper triangle), ``data.nle`` and ``data.g``. After a newer
        tick of the same robot this is a private Data recomputed once at (q, v).
        """
        robot = self.robot
        if robot._owner == self._tick:
            return robot._data
        if self._own is None:
            self._own = robot.model.createData()
            _batch(robot.model, self._own, self.q, self.v)
        return self._own

    def world_jacobians(self) -> tuple[Array, Array]:
        """(J_world, J̇_world) of all joints, world frame at the origin, shape (6, nv) each.

        Column block of joint j is its motion subspace in world coordinates; the Jacobian of a
        body is these columns masked to the body's support (:meth:`RobotModel.support_mask`).
        Read-only views valid for this snapshot.
        """
        robot = self.robot
        if robot._owner == self._tick:
            return robot._J_world, robot._dJ_world
        data = self.data
        return data.J, data.dJ

    def rows(self, frame_id: int, W: list[list[float]]) -> Array:
        """Rows ``W J_world`` restricted to the support of ``frame_id``'s body, (len(W), nv).

        Args:
            frame_id: the frame whose body the rows belong to.
            W: weights on the world spatial velocity [v_O; ω], one list of 6 floats per row.

        """
        J = np.dot(W, self.world_jacobians()[0])
        J *= self.robot._joint_mask[self.robot._frame_joint[frame_id]]
        return J

    # -- frames
    def frame_state(self, frame_id: int) -> FrameState:
        """Pose, world spatial velocity and acceleration of a frame as lists (see FrameState)."""
        fr = self._frames.get(frame_id)
        if fr is None:
            data = self.data
            M = data.oMf[frame_id]
            robot = self.robot
            mv = robot._joint_mask[robot._frame_joint[frame_id]] * self.v
            fr = (
                M.rotation.tolist(),
                M.translation.tolist(),
                data.J.dot(mv).tolist(),
                data.dJ.dot(mv).tolist(),
            )
            self._frames[frame_id] = fr
            if len(robot._tracked) < _AUTO_TRACK:  # asked once: read in the batch from now on
                robot.track_frame(frame_id)
        return fr

    def placement(self, frame_id: int) -> pin.SE3:
        """World placement T_world_frame of frame ``frame_id`` (a copy)."""
        R, o = self.frame_pose(frame_id)
        return pin.SE3(R, o)

    def frame_jacobian(self, frame_id: int) -> Array:
        """Frame Jacobian at the frame origin, LOCAL_WORLD_ALIGNED, shape (6, nv) [lin; ang]."""
        J = self._jac.get(frame_id)
        if J is None:
            J = pin.getFrameJacobian(self.robot.model, self.data, frame_id, _LWA)
            J.setflags(write=False)
            self._jac[frame_id] = J
        return J

    def frame_velocity(self, frame_id: int) -> Array:
        """Spatial velocity of the frame origin, LOCAL_WORLD_ALIGNED, shape (6,) [m/s; rad/s]."""
        return _readonly(np.array(_lwa(self.frame_state(frame_id))[0]))

    def frame_drift(self, frame_id: int) -> Array:
        """J̇q̇ of the frame origin at q̈ = 0, LOCAL_WORLD_ALIGNED, shape (6,).

        The linear part is the classical acceleration of the origin [m/s²]; the angular part the
        angular acceleration [rad/s²].
        """
        return _readonly(np.array(_lwa(self.frame_state(frame_id))[1]))

    def frame_terms(self, frame_id: int) -> FrameTerms:
        """Pose, velocity, drift and Jacobian of frame ``frame_id`` at once (cached per snapshot).

        Same values as :meth:`frame_pose`, :meth:`frame_velocity`, :meth:`frame_drift` and
        :meth:`frame_jacobian`, with the small vectors as float lists (see :class:`FrameTerms`);
        the Jacobian is computed on first access.
        """
        ft = self._terms.get(frame_id)
        if ft is None:
            fr = self.frame_state(frame_id)
            vel, drift = _lwa(fr)
            ft = FrameTerms(
                fr[0], fr[1], vel, drift, jacobian=lambda: self.frame_jacobian(frame_id)
            )
            self._terms[frame_id] = ft
        return ft

    def frame_pose(self, frame_id: int) -> tuple[Array, Array]:
        """(R_world_frame (3, 3), p_world_frame (3,) [m]) as read-only numpy arrays."""
        fr = self.frame_state(frame_id)
        return _readonly(np.array(fr[0])), _readonly(np.array(fr[1]))

    def point(self, frame_id: int, p_frame: Array) -> PointTerms:
        """Position, Jacobian, velocity and drift of a point fixed on a frame, all at once.

        Args:
            frame_id: frame the point is fixed to.
            p_frame: the point in frame coordinates [m], shape (3,).

        """
        p, vel, acc = point_state(self.frame_state(frame_id), np.asarray(p_frame).tolist())
        J_world, _ = self.world_jacobians()
        robot = self.robot
        mask = robot._joint_mask[robot._frame_joint[frame_id]]
        # J_p = J_lin − [p]× J_ang of the world Jacobian (velocity at the point p)
        return PointTerms(
            position=np.array(p),
            J=(J_world[:3] - _skew(np.array(p)) @ J_world[3:]) * mask,
            velocity=np.array(vel),
            drift=np.array(acc),
        )

    def point_position(self, frame_id: int, p_frame: Array) -> Array:
        """World position [m] of the point ``p_frame`` given in frame coordinates, shape (3,)."""
        return np.array(point_state(self.frame_state(frame_id), np.asarray(p_frame).tolist())[0])

    def point_jacobian(self, frame_id: int, p_frame: Array) -> Array:
        """Linear Jacobian of a point fixed on the frame, world axes, shape (3, nv)."""
        return self.point(frame_id, p_frame).J

    def point_velocity(self, frame_id: int, p_frame: Array) -> Array:
        """World velocity [m/s] of a point fixed on the frame, shape (3,)."""
        return np.array(point_state(self.frame_state(frame_id), np.asarray(p_frame).tolist())[1])

    def point_drift(self, frame_id: int, p_frame: Array) -> Array:
        """J̇q̇ of a point fixed on the frame: its classical acceleration at q̈ = 0 [m/s²], (3,)."""
        return np.array(point_state(self.frame_state(frame_id), np.asarray(p_frame).tolist())[2])

    def angular_jacobian(self, frame_id: int) -> Array:
        """Angular-velocity Jacobian of the frame, world axes, shape (3, nv)."""
        return self.frame_jacobian(frame_id)[3:]

    def angular_drift(self, frame_id: int) -> Array:
        """J̇_ω q̇ of the frame at q̈ = 0 [rad/s²], world axes, shape (3,)."""
        return _readonly(np.array(self.frame_state(frame_id)[3][3:]))

    # -- centre of mass
    def _com_terms(self) -> tuple[Array, Array, Array]:
        if self._com is None:
            model = self.robot.model
            data = self.data  # recomputing at the same (q, v, 0) leaves the other terms intact
            pin.centerOfMass(model, data, self.q, self.v, np.zeros(model.nv))
            com = data.com[0].copy()
            drift = data.acom[0].copy()
            # the joint placements are current: no second forward pass for the Jacobian
            Jcom = pin.jacobianCenterOfMass(model, data, False).copy()
            self._com = (_readonly(com), _readonly(Jcom), _readonly(drift))
        return self._com

    @property
    def com(self) -> Array:
        """Centre-of-mass position [m], world, shape (3,)."""
        return self._com_terms()[0]

    @property
    def com_jacobian(self) -> Array:
        """Centre-of-mass Jacobian, world axes, shape (3, nv)."""
        return self._com_terms()[1]

    @property
    def com_drift(self) -> Array:
        """J̇_com q̇: CoM acceleration at q̈ = 0 [m/s²], shape (3,)."""
        return self._com_terms()[2]
