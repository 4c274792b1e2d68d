"""The per-tick read-only snapshot of a robot's dynamics and kinematics (:class:`Kinematics`)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from wbc import kernels
from wbc.errors import InvalidState
from wbc.model.spatial import FrameKinematics, FrameState, PointKinematics, _lwa, _skew, point_state

if TYPE_CHECKING:
    from wbc.model.robot import RobotModel

Array = NDArray[np.float64]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
V_MAX = 1.0e4
"""Largest accepted |v_i| [rad/s or m/s]: far beyond any robot, short of a float overflow."""
Q_MAX = 1.0e6
"""Largest accepted |q_i| [rad or m]: beyond it a configuration is a numerical accident."""
_AUTO_TRACK = 32  # frames queried on a snapshot join the batch of later ones, up to this many
_EMPTY = np.zeros(0)
_EMPTY_R = np.zeros((0, 3, 3))
_EMPTY_O = np.zeros((0, 3))


def _readonly(a: Array) -> Array:
    a.setflags(write=False)
    return a


def _batch(model: pin.Model, data: pin.Data, q: Array, v: Array) -> None:
    """The snapshot's pinocchio calls: J, J̇ (world), frame placements, CRBA, b + g, g."""
    pin.computeJointJacobiansTimeVariation(model, data, q, v)
    pin.updateFramePlacements(model, data)
    _batch_dynamics(model, data, q, v)


def _batch_dynamics(model: pin.Model, data: pin.Data, q: Array, v: Array) -> None:
    """The dynamics part of the batch: CRBA, b + g, g."""
    pin.crba(model, data, q)
    pin.nonLinearEffects(model, data, q, v)
    pin.computeGeneralizedGravity(model, data, q)


def _fill(
    q: Array,
    v: Array,
    data: pin.Data,
    gmasks: Array,
    R: list[Array],
    o: list[Array],
    buf: Array,
    lay: dict[str, tuple[int, int]],
) -> bool:
    """The numpy twin of :func:`wbc.kernels.snapshot` (same layout, same numbers)."""

    def put(name: str, x: Array) -> None:
        a, b = lay[name]
        buf[a:b] = x.reshape(-1)

    M = np.triu(data.M)
    put("q", q)
    put("v", v)
    put("A", M + np.triu(M, 1).T)
    put("b", data.nle - data.g)
    put("g", data.g)
    put("nle", data.nle)
    put("J", data.J)
    put("dJ", data.dJ)
    mv = gmasks * v
    put("V", mv @ data.J.T)
    put("Ad", mv @ data.dJ.T)
    put("R", np.array(R) if R else _EMPTY_R)
    put("o", np.array(o) if o else _EMPTY_O)
    with np.errstate(invalid="ignore"):
        return bool(np.all(np.abs(q) <= Q_MAX) and np.all(np.abs(v) <= V_MAX))


class _View:
    """A block of the snapshot's buffer, made a view on first access (then an attribute)."""

    def __init__(self, block: str, shape: tuple[str, ...]) -> None:
        self.block = block
        self.shape = shape

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, kin: Kinematics | None, owner: type) -> Any:
        if kin is None:
            return self
        a, b = kin._layout[self.block]
        x = kin._buf[a:b]
        if len(self.shape) > 1:
            sizes = {"nv": kin.robot.nv, "nt": kin._nt, "3": 3, "6": 6}
            x = x.reshape([sizes[s] for s in self.shape])
        kin.__dict__[self.name] = x  # later reads find the instance attribute
        return x


class _Cache:
    """A per-snapshot dict, made on first access (then an attribute)."""

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, kin: Kinematics | None, owner: type) -> Any:
        if kin is None:
            return self
        d: dict[int, Any] = {}
        kin.__dict__[self.name] = d
        return d


class Kinematics:
    """Read-only snapshot of the robot's dynamics and kinematics at one state (q, v).

    Computed once per tick: pinocchio's world joint Jacobians and their time variation in the
    robot's working Data, then one compiled pass (:func:`wbc.kernels.snapshot`) that checks the
    state and writes one buffer the snapshot owns: q, v, A, b, g, the world joint Jacobians and
    their time variation, the spatial velocity and acceleration of every tracked body, and the
    pose of every tracked frame (:meth:`RobotModel.track_frame`), posed from the joint
    placements. A, b and g come from CRBA, non-linear effects and gravity in pinocchio, or, for
    a small fixed-base model, from the same kernel (composite-inertia CRBA and a world-frame
    RNEA over the Jacobians: same quantities to rounding). Without the compiled kernels the
    whole batch runs in pinocchio and numpy copies it. The arrays below are read-only views of
    the buffer. A snapshot kept for any number of ticks keeps its values: a query beyond what it
    copied (a frame Jacobian, the CoM, an untracked frame) reads the working Data while it still
    holds this state (:attr:`current`; its frame placements, M, nle and g are filled in when
    first read) and otherwise recomputes a private Data once at (q, v) — same algorithms, same
    numbers.

    Attributes:
        q: configuration, shape (nq,).
        v: generalized velocity, shape (nv,) [rad/s, m/s].
        A: joint-space inertia A(q) including armature [kg·m²], shape (nv, nv), symmetric.
        b: Coriolis and centrifugal torques b(q, v) [N·m], shape (nv,).
        g: gravity torques g(q) [N·m], shape (nv,).
        nle: b + g as pinocchio computes it [N·m], shape (nv,).

    Raises:
        InvalidState: a coordinate is NaN/inf or beyond Q_MAX / V_MAX (the message names it).

    """

    _own: pin.Data | None = None  # private Data, recomputed when asked after a newer tick
    _com: tuple[Array, Array, Array] | None = None
    if TYPE_CHECKING:
        _frames: dict[int, FrameState]
        _jac: dict[int, Array]
        _terms: dict[int, FrameKinematics]
        q: Array
        v: Array
        A: Array
        b: Array
        g: Array
        nle: Array
        _J: Array
        _dJ: Array
        _R: Array
        _o: Array
    else:  # per-snapshot caches and views of the buffer, made on first access
        _frames = _Cache()
        _jac = _Cache()
        _terms = _Cache()
        q = _View("q", ("nq",))
        v = _View("v", ("nv",))
        A = _View("A", ("nv", "nv"))
        b = _View("b", ("nv",))
        g = _View("g", ("nv",))
        nle = _View("nle", ("nv",))
        _J = _View("J", ("6", "nv"))
        _dJ = _View("dJ", ("6", "nv"))
        _R = _View("R", ("nt", "3", "3"))
        _o = _View("o", ("nt", "3"))

    def __init__(self, robot: RobotModel, q: Array, v: Array) -> None:
        self.robot = robot
        data = robot._data
        robot._owner = -1
        compiled = kernels.compiled()
        model = robot.model
        pin.computeJointJacobiansTimeVariation(model, data, q, v)
        body = _EMPTY
        if compiled:  # the tracked frames' poses in the kernel
            if robot._compiled_dynamics:
                body = robot.dynamics_data()  # A, b, g in the kernel too
            else:
                _batch_dynamics(model, data, q, v)
        else:
            pin.updateFramePlacements(model, data)
            _batch_dynamics(model, data, q, v)
        gmasks, track, lay, size, ng, nt = robot._snapshot_plan
        buf = np.empty(size)
        if compiled:
            kernels.warm_up()
            # the robot's cached views of data.M, nle, g, J, dJ (pinocchio writes them in place)
            ok = kernels.snapshot(
                q,
                v,
                robot._M,
                robot._nle,
                robot._gravity,
                robot._J_world,
                robot._dJ_world,
                gmasks,
                robot._joint_placements_now(),
                track,
                body,
                Q_MAX,
                V_MAX,
                buf,
            )
        else:
            ok = _fill(q, v, data, gmasks, robot._track_R, robot._track_o, buf, lay)
        if not ok:
            robot._check_ranges(np.asarray(q), np.asarray(v))
            raise InvalidState(f"{robot.name}: state out of range")  # pragma: no cover
        tick = robot._ticks
        robot._ticks = tick + 1
        robot._owner = tick
        if body is _EMPTY:
            robot._dynamics_tick = tick
        if not compiled:
            robot._frames_tick = tick
        self._tick = tick
        buf.setflags(write=False)
        self._buf = buf
        self._layout = lay
        self._ng = ng
        self._nt = nt
        # the blocks every controller reads, made now; the others on first access (_View)
        nq, nv = robot.nq, robot.nv
        self.v = buf[nq : nq + nv]
        self.A = buf[nq + nv : nq + nv + nv * nv].reshape(nv, nv)
        a = nq + nv + nv * nv + 2 * nv
        self.nle = buf[a : a + nv]

    @property
    def current(self) -> bool:
        """Whether the robot's working Data still holds this snapshot's state."""
        return self.robot._owner == self._tick

    @property
    def data(self) -> pin.Data:
        """The pinocchio Data holding this snapshot's state (read it, never write it).

        It holds the world joint Jacobians J and J̇ (``data.J``, ``data.dJ``), joint and frame
        placements, ``data.M`` (upper triangle), ``data.nle`` and ``data.g`` (what the snapshot
        computed elsewhere is filled in on this first read). After a newer tick of the same
        robot this is a private Data recomputed once at (q, v).
        """
        robot = self.robot
        if robot._owner == self._tick:
            if robot._frames_tick != self._tick:  # the kernel posed the tracked frames only
                pin.updateFramePlacements(robot.model, robot._data)
                robot._frames_tick = self._tick
            if robot._dynamics_tick != self._tick:  # the kernel computed A, b, g: fill them in
                _batch_dynamics(robot.model, robot._data, self.q, self.v)
                robot._dynamics_tick = self._tick
            return robot._data
        if self._own is None:
            self._own = robot.model.createData()
            _batch(robot.model, self._own, self.q, self.v)
        return self._own

    def world_jacobians(self) -> tuple[Array, Array]:
        """(J_world, J̇_world) of all joints, world frame at the origin, shape (6, nv) each.

        Column block of joint j is its motion subspace in world coordinates; the Jacobian of a
        body is these columns masked to the body's support (:meth:`RobotModel.support_mask`).
        Read-only copies owned by this snapshot.
        """
        return self._J, self._dJ

    def tracked_frames(self) -> tuple[Array, Array]:
        """(R_world_frame (nt, 3, 3), p_world_frame (nt, 3) [m]) of the frames tracked at this tick.

        Row i is the frame of :meth:`RobotModel.tracked_index` i (frames tracked after this
        snapshot was taken are not in it).
        """
        return self._R, self._o

    def rows(self, frame_id: int, W: list[list[float]]) -> Array:
        """Rows ``W J_world`` restricted to the support of ``frame_id``'s body, (len(W), nv).

        Args:
            frame_id: the frame whose body the rows belong to.
            W: weights on the world spatial velocity [v_O; ω], one list of 6 floats per row.

        """
        J = np.dot(W, self._J)
        J *= self.robot._joint_mask[self.robot._frame_joint[frame_id]]
        return J

    # -- frames
    def frame_state(self, frame_id: int) -> FrameState:
        """Pose, world spatial velocity and acceleration of a frame as lists (see FrameState)."""
        fr = self._frames.get(frame_id)
        if fr is None:
            robot = self.robot
            i = robot._tracked.get(frame_id)
            if i is not None and i < self._nt:
                g = robot._track_group[i]
                a = self._layout["V"][0] + 6 * g
                b = self._layout["Ad"][0] + 6 * g
                buf = self._buf
                fr = (
                    self._R[i].tolist(),
                    self._o[i].tolist(),
                    buf[a : a + 6].tolist(),
                    buf[b : b + 6].tolist(),
                )
            else:
                data = self.data
                M = data.oMf[frame_id]
                mv = robot._joint_mask[robot._frame_joint[frame_id]] * self.v
                fr = (
                    M.rotation.tolist(),
                    M.translation.tolist(),
                    self._J.dot(mv).tolist(),
                    self._dJ.dot(mv).tolist(),
                )
                if i is None and len(robot._tracked) < _AUTO_TRACK:  # batch it from now on
                    robot.track_frame(frame_id)
            self._frames[frame_id] = fr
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

    def frame_terms(self, frame_id: int) -> FrameKinematics:
        """Pose, velocity, drift and Jacobian of frame ``frame_id`` at once (cached per snapshot).

        Same values as :meth:`frame_pose`, :meth:`frame_velocity`, :meth:`frame_drift` and
        :meth:`frame_jacobian`, with the small vectors as float lists (see
        :class:`FrameKinematics`); the Jacobian is computed on first access.
        """
        ft = self._terms.get(frame_id)
        if ft is None:
            fr = self.frame_state(frame_id)
            vel, drift = _lwa(fr)
            ft = FrameKinematics(
                fr[0], fr[1], vel, drift, jacobian=lambda: self.frame_jacobian(frame_id)
            )
            self._terms[frame_id] = ft
        return ft

    def frame_pose(self, frame_id: int) -> tuple[Array, Array]:
        """(R_world_frame (3, 3), p_world_frame (3,) [m]) as read-only numpy arrays."""
        fr = self.frame_state(frame_id)
        return _readonly(np.array(fr[0])), _readonly(np.array(fr[1]))

    def point(self, frame_id: int, p_frame: Array) -> PointKinematics:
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
        return PointKinematics(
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
