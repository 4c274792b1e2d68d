"""Robot-model layer over pinocchio: :class:`RobotModel` and the per-tick :class:`Kinematics`.

The controller and the plant each hold their own :class:`RobotModel`, so model mismatch is a
setting, never a hack. Everything downstream of the state reads one :class:`Kinematics` snapshot,
computed once per tick.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from wbc.errors import ConfigError, FrameNotFound, InvalidState

Array = NDArray[np.float64]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_DATA_RING = 8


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
        # A small ring of pinocchio Data objects: a snapshot owns one until it is recycled
        # _DATA_RING ticks later (createData costs ~25 µs, more than the whole kinematics).
        self._ring = [self.model.createData() for _ in range(_DATA_RING)]
        self._ring_owner: list[int] = [-1] * _DATA_RING
        self._ticks = 0
        self._lower = np.tril(np.ones((self.nv, self.nv), dtype=bool), -1)
        self._zero_nv = _readonly(np.zeros(self.nv))  # q̈ = 0 for the forward kinematics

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
        """The named configuration ``name`` from robot.yaml."""
        if name not in self.info.poses:
            raise ConfigError(
                f"pose '{name}' not defined for {self.name}; poses: {', '.join(self.info.poses)}"
            )
        return self.configuration(self.info.poses[name])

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

    # ---------------------------------------------------------------- per tick
    def check_state(self, q: Array, v: Array) -> tuple[Array, Array]:
        """Return (q, v) as float arrays; raise InvalidState on a wrong shape or NaN/inf."""
        q = np.asarray(q, dtype=float)
        v = np.asarray(v, dtype=float)
        if q.shape != (self.nq,) or v.shape != (self.nv,):
            raise InvalidState(
                f"{self.name}: state must have q shape ({self.nq},) and v shape ({self.nv},), "
                f"got {q.shape} and {v.shape}"
            )
        # one reduction over both vectors (NaN/inf propagate through the dot products)
        if not math.isfinite(float(q @ q) + float(v @ v)) and not (
            np.all(np.isfinite(q)) and np.all(np.isfinite(v))
        ):
            bad_q = np.flatnonzero(~np.isfinite(q)).tolist()
            bad_v = np.flatnonzero(~np.isfinite(v)).tolist()
            raise InvalidState(
                f"{self.name}: state contains NaN/inf at q indices {bad_q}, v indices {bad_v}"
            )
        return q, v

    def kinematics(self, q: Array, v: Array) -> Kinematics:
        """Compute the read-only snapshot of everything the controllers need at (q, v)."""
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

    __slots__ = ("J", "R", "drift", "o", "velocity")

    def __init__(
        self,
        R: list[list[float]],
        o: list[float],
        velocity: list[float],
        drift: list[float],
        J: Array,
    ) -> None:
        self.R = R
        self.o = o
        self.velocity = velocity
        self.drift = drift
        self.J = J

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


class Kinematics:
    """Read-only snapshot of the robot's dynamics and kinematics at one state (q, v).

    Computed once per tick (forward kinematics with zero acceleration, joint Jacobians, CRBA,
    non-linear effects, gravity); frame queries are extracted from the computed data on demand
    and cached.

    Attributes:
        q: configuration, shape (nq,).
        v: generalized velocity, shape (nv,) [rad/s, m/s].
        A: joint-space inertia A(q) including armature [kg·m²], shape (nv, nv), symmetric.
        b: Coriolis and centrifugal torques b(q, v) [N·m], shape (nv,).
        g: gravity torques g(q) [N·m], shape (nv,).

    """

    def __init__(self, robot: RobotModel, q: Array, v: Array) -> None:
        self.robot = robot
        model = robot.model
        tick = robot._ticks
        robot._ticks += 1
        slot = tick % _DATA_RING
        robot._ring_owner[slot] = tick
        self._tick, self._slot = tick, slot
        data = robot._ring[slot]
        self._data = data
        q = q.copy()
        q.setflags(write=False)
        v = v.copy()
        v.setflags(write=False)
        self.q = q
        self.v = v
        pin.forwardKinematics(model, data, q, v, robot._zero_nv)
        pin.computeJointJacobians(model, data)
        pin.updateFramePlacements(model, data)
        A = pin.crba(model, data, q).copy()
        np.copyto(A, A.T, where=robot._lower)  # crba fills the upper triangle
        A.setflags(write=False)
        self.A: Array = A
        b = pin.nonLinearEffects(model, data, q, v).copy()
        g = pin.computeGeneralizedGravity(model, data, q).copy()
        b -= g
        g.setflags(write=False)
        b.setflags(write=False)
        self.g: Array = g
        self.b: Array = b
        self._jac: dict[int, Array] = {}
        self._pose: dict[int, tuple[Array, Array]] = {}
        self._acc: dict[int, Array] = {}
        self._vel: dict[int, Array] = {}
        self._terms: dict[int, FrameTerms] = {}
        self._com: tuple[Array, Array, Array] | None = None

    @property
    def data(self) -> pin.Data:
        """The pinocchio Data this snapshot was computed in (read it, never write it).

        Raises:
            InvalidState: the snapshot is more than a few ticks old and its Data was recycled.

        """
        if self.robot._ring_owner[self._slot] != self._tick:
            raise InvalidState(
                f"kinematics snapshot of tick {self._tick} is stale: {self.robot.name} has "
                f"computed {_DATA_RING} newer ones; keep the values you need, not the snapshot"
            )
        return self._data

    # -- frames
    def placement(self, frame_id: int) -> pin.SE3:
        """World placement T_world_frame of frame ``frame_id``."""
        return self.data.oMf[frame_id]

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
        w = self._vel.get(frame_id)
        if w is None:
            w = pin.getFrameVelocity(self.robot.model, self.data, frame_id, _LWA).vector
            w.setflags(write=False)
            self._vel[frame_id] = w
        return w

    def frame_drift(self, frame_id: int) -> Array:
        """J̇q̇ of the frame origin at q̈ = 0, LOCAL_WORLD_ALIGNED, shape (6,).

        The linear part is the classical acceleration of the origin [m/s²]; the angular part the
        angular acceleration [rad/s²].
        """
        a = self._acc.get(frame_id)
        if a is None:
            a = pin.getFrameClassicalAcceleration(
                self.robot.model, self.data, frame_id, _LWA
            ).vector
            a.setflags(write=False)
            self._acc[frame_id] = a
        return a

    def frame_terms(self, frame_id: int) -> FrameTerms:
        """Pose, velocity, drift and Jacobian of frame ``frame_id`` at once (cached per snapshot).

        Same values as :meth:`frame_pose`, :meth:`frame_velocity`, :meth:`frame_drift` and
        :meth:`frame_jacobian`, with the small vectors as float lists (see :class:`FrameTerms`).
        """
        ft = self._terms.get(frame_id)
        if ft is None:
            data = self.data
            model = self.robot.model
            H = data.oMf[frame_id].homogeneous.tolist()
            J = self._jac.get(frame_id)
            if J is None:
                J = pin.getFrameJacobian(model, data, frame_id, _LWA)
                J.setflags(write=False)
                self._jac[frame_id] = J
            ft = FrameTerms(
                [H[0][:3], H[1][:3], H[2][:3]],
                [H[0][3], H[1][3], H[2][3]],
                pin.getFrameVelocity(model, data, frame_id, _LWA).vector.tolist(),
                pin.getFrameClassicalAcceleration(model, data, frame_id, _LWA).vector.tolist(),
                J,
            )
            self._terms[frame_id] = ft
        return ft

    def frame_pose(self, frame_id: int) -> tuple[Array, Array]:
        """(R_world_frame (3, 3), p_world_frame (3,) [m]) as cached read-only numpy arrays."""
        pose = self._pose.get(frame_id)
        if pose is None:
            M = self.data.oMf[frame_id]
            pose = (_readonly(M.rotation.copy()), _readonly(M.translation.copy()))
            self._pose[frame_id] = pose
        return pose

    def point(self, frame_id: int, p_frame: Array) -> PointTerms:
        """Position, Jacobian, velocity and drift of a point fixed on a frame, all at once.

        Args:
            frame_id: frame the point is fixed to.
            p_frame: the point in frame coordinates [m], shape (3,).

        """
        R, o = self.frame_pose(frame_id)
        r = R @ p_frame
        J = self.frame_jacobian(frame_id)
        w = self.frame_velocity(frame_id)
        a = self.frame_drift(frame_id)
        omega = w[3:]
        # v_p = v_o + ω × r = v_o − [r]× ω ;  a_p = a_o + α × r + ω × (ω × r)
        return PointTerms(
            position=o + r,
            J=J[:3] - _skew(r) @ J[3:],
            velocity=w[:3] + cross(omega, r),
            drift=a[:3] + cross(a[3:], r) + cross(omega, cross(omega, r)),
        )

    def point_position(self, frame_id: int, p_frame: Array) -> Array:
        """World position [m] of the point ``p_frame`` given in frame coordinates, shape (3,)."""
        R, o = self.frame_pose(frame_id)
        return o + R @ p_frame

    def point_jacobian(self, frame_id: int, p_frame: Array) -> Array:
        """Linear Jacobian of a point fixed on the frame, world axes, shape (3, nv)."""
        return self.point(frame_id, p_frame).J

    def point_velocity(self, frame_id: int, p_frame: Array) -> Array:
        """World velocity [m/s] of a point fixed on the frame, shape (3,)."""
        return self.point(frame_id, p_frame).velocity

    def point_drift(self, frame_id: int, p_frame: Array) -> Array:
        """J̇q̇ of a point fixed on the frame: its classical acceleration at q̈ = 0 [m/s²], (3,)."""
        return self.point(frame_id, p_frame).drift

    def angular_jacobian(self, frame_id: int) -> Array:
        """Angular-velocity Jacobian of the frame, world axes, shape (3, nv)."""
        return self.frame_jacobian(frame_id)[3:]

    def angular_drift(self, frame_id: int) -> Array:
        """J̇_ω q̇ of the frame at q̈ = 0 [rad/s²], world axes, shape (3,)."""
        return self.frame_drift(frame_id)[3:]

    # -- centre of mass
    def _com_terms(self) -> tuple[Array, Array, Array]:
        if self._com is None:
            model = self.robot.model
            data = self.data  # recomputing at the same (q, v, 0) leaves the other terms intact
            pin.centerOfMass(model, data, self.q, self.v, np.zeros(model.nv))
            com = data.com[0].copy()
            drift = data.acom[0].copy()
            Jcom = pin.jacobianCenterOfMass(model, data, self.q)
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
