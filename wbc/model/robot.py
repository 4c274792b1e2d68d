"""The robot model over pinocchio (:class:`RobotModel`) and its metadata (:class:`RobotInfo`).

The controller and the plant each hold their own :class:`RobotModel`, so model mismatch is a
setting, never a hack. :meth:`RobotModel.kinematics` computes the per-tick snapshot
(:class:`wbc.model.kinematics.Kinematics`) everything downstream of the state reads.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from wbc import kernels
from wbc.errors import ConfigError, FrameNotFound, InvalidState
from wbc.model.kinematics import Q_MAX, V_MAX, Kinematics

Array = NDArray[np.float64]
_KERNEL_DYNAMICS_NV = 12  # up to this many velocities the snapshot kernel computes A, b, g


def _readonly(a: Array) -> Array:
    a.setflags(write=False)
    return a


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
        self._tracked: dict[int, int] = {}  # frame id -> index among the tracked frames
        self._track_se3: list[pin.SE3] = []  # references into data.oMf (kept alive for the views)
        self._track_R: list[Array] = []  # views of their rotations, in tracking order
        self._track_o: list[Array] = []  # views of their translations
        self._track_group: list[int] = []  # group of each tracked frame
        self._groups: list[int] = []  # parent joint of each group
        self._group_masks = np.zeros((0, self.nv))
        # the joint placements as one flat view (12 floats each) when pinocchio stores them
        # contiguously: the snapshot kernel reads the tracked frames' poses from them, and
        # small fixed-base models: A, b and g computed by the snapshot kernel from the joint
        # placements and Jacobians (wbc.kernels.snapshot) instead of three more pinocchio calls
        self._joint_placements = kernels.placements_view(data.oMi)
        self._compiled_dynamics = (
            not self.floating_base
            and self.nv <= _KERNEL_DYNAMICS_NV
            and self._joint_placements is not None
        )
        self._dynamics: Array | None = None  # built at the first snapshot (dynamics_data)
        self._dynamics_tick = -1  # tick whose M, nle, g the working Data holds
        self._frames_tick = -1  # tick whose frame placements the working Data holds
        self._track_local = np.zeros(0)  # per tracked frame: parent joint, T_joint_frame (13)
        self._snapshot_plan = self._plan_snapshot()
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
        self._tracked[frame_id] = len(self._track_group)
        self._track_group.append(group)
        M = self._data.oMf[frame_id]  # a reference: its views follow updateFramePlacements
        self._track_se3.append(M)
        self._track_R.append(M.rotation)
        self._track_o.append(M.translation)
        local = self.model.frames[frame_id].placement
        row = [float(joint), *np.asarray(local.rotation).reshape(-1), *local.translation]
        self._track_local = _readonly(np.concatenate((self._track_local, row)))
        self._snapshot_plan = self._plan_snapshot()

    def _plan_snapshot(self) -> tuple[Any, ...]:
        """What a snapshot needs of the tracking: masks, tracked frames, buffer layout."""
        ng, nt = self._group_masks.shape[0], self._track_local.shape[0] // 13
        lay = kernels.snapshot_layout(self.nq, self.nv, ng, nt)
        return (self._group_masks, self._track_local, lay, lay["size"][1], ng, nt)

    def _joint_placements_now(self) -> Array:
        """The joint placements as :func:`wbc.kernels.snapshot` reads them (flat, 12 each)."""
        if self._joint_placements is not None:
            return self._joint_placements
        # pinocchio's placements are not one contiguous block: copy them
        oMi = self._data.oMi
        out = np.empty(12 * len(oMi))
        for i in range(len(oMi)):
            out[12 * i : 12 * i + 9] = oMi[i].rotation.reshape(-1, order="F")
            out[12 * i + 9 : 12 * i + 12] = oMi[i].translation
        return out

    def dynamics_data(self) -> Array:
        """The model's inertial data as :func:`wbc.kernels.snapshot` reads it (built once).

        Read from the pinocchio model at the first call (the first snapshot): body masses,
        centres of mass and inertias, the joint tree, the armature and gravity; edit a model
        before its first snapshot, or build a new :class:`RobotModel` after editing it.
        """
        body = self._dynamics
        if body is None:
            model = self.model
            nj, nv = model.njoints, model.nv
            lay = kernels.dynamics_layout(nj, nv)
            body = np.zeros(lay["size"][1])
            for j in range(1, nj):
                inertia = model.inertias[j]
                o = 14 * (j - 1)
                body[o] = model.parents[j]
                body[o + 1] = inertia.mass
                body[o + 2 : o + 5] = inertia.lever
                body[o + 5 : o + 14] = np.asarray(inertia.inertia).reshape(-1)
            a, b = lay["masks"]
            body[a:b] = self._joint_mask.reshape(-1)
            a, _ = lay["column_joint"]
            for j in range(1, nj):
                jm = model.joints[j]
                body[a + jm.idx_v : a + jm.idx_v + jm.nv] = j
            a, b = lay["armature"]
            body[a:b] = model.armature
            a, b = lay["gravity"]
            body[a:b] = model.gravity.linear
            self._dynamics = body = _readonly(body)
        return body

    def tracked_index(self, frame_id: int) -> int:
        """Index of a tracked frame in the snapshots' frame arrays (tracking it if needed)."""
        self.track_frame(frame_id)
        return self._tracked[frame_id]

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
        if not (
            type(q) is np.ndarray
            and type(v) is np.ndarray
            and q.shape == (self.nq,)
            and v.shape == (self.nv,)
            and q.dtype == np.float64
            and v.dtype == np.float64
        ):
            q, v = self.check_state(q, v)  # float copies of the right shapes, or InvalidState
        return Kinematics(self, q, v)
