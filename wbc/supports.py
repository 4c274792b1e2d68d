"""Rigid supports of a floating-base robot: feet (plane), hands and knees (point), forearms (line).

A support holds a frame (plane, 6 rows) or a point (3 rows) of the robot in place; its
constraint is written as an acceleration target with pose feedback,

    J_s q̈ + J̇_s q̇ = a_s,   a_s = K_p e_s − K_d J_s q̇,

where ``e_s`` is the pose error of the support with respect to the pose it had when the
controller started (position [m] and, for a plane, the rotation vector ``log(R_ref Rᵀ)`` [rad],
world axes). With ``kp = kd = 0`` it is the rigid constraint ``J_s q̈ + J̇_s q̇ = 0``. Rows are
LOCAL_WORLD_ALIGNED at the frame origin (plane) or the point (point and line supports).

A line support (a forearm resting along a table edge or on a table, like the PUMA's line
contact) has 4 rows: the three of its centre point and one angular row, the rotation about
``a = n × d`` (n the surface normal, d the line's direction in the world), the one rotation that
would lift one end of the line off the surface. Its wrench is [f (3); m_a], m_a the moment about
``a`` at the centre [N·m]; the rotations about d (rolling) and n (yaw) stay free.

The support contributes a wrench ``f_s`` acting *on the robot*, world axes, at the same point:
[force (N); moment (N·m)] for a plane, a force (N) for a point, to the dynamics
``A q̈ + h = Sᵀ τ + Σ J_sᵀ f_s``. Its admissible set is the contact-wrench cone
(:meth:`Support.local_rows`): a plane support is a rectangular sole with Coulomb friction (linear
pyramid), the centre of pressure inside the sole and the bound on the moment about the normal
that four corner contacts with friction pyramids imply (Caron, Pham & Nakamura, "Stability of
surface contacts for humanoid robots", ICRA 2015); a point support has a friction pyramid; a line
support of half-length L the friction pyramid on its force and ``|m_a| ≤ L f_n`` (the centre of
pressure on the line), exactly the set two end-point supports with friction pyramids give. All
have a normal force between ``min_normal_force`` and ``max_normal_force``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from wbc.errors import ConfigError
from wbc.model import Kinematics, RobotModel

Array = NDArray[np.float64]

KINDS = ("plane", "point", "line")

#: rows of each kind: a plane's wrench, a point's force, a line's force and one moment
DIMS = {"plane": 6, "point": 3, "line": 4}


@dataclass(frozen=True)
class Support:
    """A rigid support: a plane (sole) on frame ``frame`` or a point of a link.

    Attributes:
        name: support name (its wrench block is ``force:<name>``).
        frame: plane: frame whose origin is the sole centre and whose z axis is the surface
            normal (from the ground into the robot); point: the link frame the point is on.
        kind: "plane" (6 rows, wrench) or "point" (3 rows, force).
        friction: Coulomb coefficient μ of the friction pyramid, > 0.
        half_size: plane: sole half-lengths (X, Y) in the frame [m]; the CoP and yaw-moment
            bounds need them. None (plane) leaves the moments free.
        min_normal_force: lower bound of the normal force [N] (0: unilateral), ≥ 0.
        max_normal_force: upper bound of the normal force [N], > min (inf: none).
        normal: point, line: the surface normal in world axes (toward the robot); None uses the
            frame's z axis (as for a plane).
        offset: point: the contact point in the frame [m]; line: the line's centre; shape (3,).
        line_axis: line: the line's direction in the frame (unit after normalising), e.g. the
            forearm's long axis.
        half_length: line: half the length of the line [m] (the centre of pressure bound).
        kp: pose-feedback stiffness [1/s²] (0: none).
        kd: pose-feedback damping [1/s]; None is critical damping 2√kp.

    """

    name: str
    frame: str
    kind: str = "plane"
    friction: float = 0.6
    half_size: tuple[float, float] | None = (0.1, 0.05)
    min_normal_force: float = 0.0
    max_normal_force: float = math.inf
    normal: tuple[float, float, float] | None = None
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    kp: float = 0.0
    kd: float | None = None
    line_axis: tuple[float, float, float] = (1.0, 0.0, 0.0)
    half_length: float = 0.1

    def __post_init__(self) -> None:
        where = f"support '{self.name}'"
        if self.kind not in KINDS:
            raise ConfigError(
                f"{where}: kind must be one of {', '.join(KINDS)}, got '{self.kind}'", field="kind"
            )
        if not (np.isfinite(self.friction) and self.friction > 0):
            raise ConfigError(f"{where}: friction must be > 0", field="friction")
        if self.half_size is not None and not all(np.isfinite(h) and h > 0 for h in self.half_size):
            raise ConfigError(f"{where}: half_size must be > 0 [m]", field="half_size")
        lo, hi = self.min_normal_force, self.max_normal_force
        if not (np.isfinite(lo) and lo >= 0):
            raise ConfigError(
                f"{where}: min_normal_force must be ≥ 0 [N]", field="min_normal_force"
            )
        if not hi > lo:
            raise ConfigError(
                f"{where}: max_normal_force must exceed min_normal_force ({lo} N), got {hi}",
                field="max_normal_force",
            )
        if self.normal is not None:
            n = np.asarray(self.normal, dtype=float)
            if n.shape != (3,) or not np.all(np.isfinite(n)) or np.linalg.norm(n) < 1e-9:
                raise ConfigError(f"{where}: normal must be a non-zero 3-vector", field="normal")
            object.__setattr__(self, "normal", tuple((n / np.linalg.norm(n)).tolist()))
        if len(self.offset) != 3 or not all(np.isfinite(self.offset)):
            raise ConfigError(f"{where}: offset must be 3 finite values [m]", field="offset")
        d = np.asarray(self.line_axis, dtype=float)
        if d.shape != (3,) or not np.all(np.isfinite(d)) or np.linalg.norm(d) < 1e-9:
            raise ConfigError(f"{where}: line_axis must be a non-zero 3-vector", field="line_axis")
        object.__setattr__(self, "line_axis", tuple((d / np.linalg.norm(d)).tolist()))
        if not (np.isfinite(self.half_length) and self.half_length > 0):
            raise ConfigError(f"{where}: half_length must be > 0 [m]", field="half_length")
        if not (np.isfinite(self.kp) and self.kp >= 0):
            raise ConfigError(f"{where}: kp must be ≥ 0 [1/s²]", field="kp")
        if self.kd is not None and not (np.isfinite(self.kd) and self.kd >= 0):
            raise ConfigError(f"{where}: kd must be ≥ 0 [1/s] or None (critical)", field="kd")

    @property
    def dim(self) -> int:
        """Rows of the support constraint (and size of its wrench): 6 plane, 3 point, 4 line."""
        return DIMS[self.kind]

    @property
    def damping(self) -> float:
        """K_d [1/s] (critical damping 2√K_p when ``kd`` is None)."""
        return 2.0 * math.sqrt(self.kp) if self.kd is None else float(self.kd)

    def frame_id(self, robot: RobotModel) -> int:
        """Frame index; raises FrameNotFound listing the frames."""
        return robot.frame_id(self.frame)

    # ------------------------------------------------------------------ kinematics
    def terms(self, kin: Kinematics, frame_id: int) -> tuple[Array, Array, Array, Array]:
        """(J_s (dim, nv), J̇_s q̇ (dim,), J_s q̇ (dim,), position (3,)) at the snapshot.

        Plane: the frame origin, LOCAL_WORLD_ALIGNED [m/s; rad/s]; point: the contact point,
        world axes [m/s]; line: the centre point's rows and the angular row about the blocked
        axis ``a`` (:meth:`blocked_axis`) [m/s; rad/s].
        """
        if self.kind == "plane":
            return (
                kin.frame_jacobian(frame_id),
                kin.frame_drift(frame_id),
                kin.frame_velocity(frame_id),
                kin.frame_pose(frame_id)[1],
            )
        pt = kin.point(frame_id, np.asarray(self.offset, dtype=float))
        if self.kind == "point":
            return pt.J, pt.drift, pt.velocity, pt.position
        a = self.blocked_axis(kin, frame_id)
        J = np.vstack([pt.J, a @ kin.frame_jacobian(frame_id)[3:]])
        drift = np.append(pt.drift, a @ np.asarray(kin.frame_drift(frame_id))[3:])
        vel = np.append(pt.velocity, a @ np.asarray(kin.frame_velocity(frame_id))[3:])
        return J, drift, vel, pt.position

    def blocked_axis(self, kin: Kinematics, frame_id: int) -> Array:
        """Line: the world axis ``a = n × d`` whose rotation the line blocks, unit, (3,)."""
        R = self.cone_rotation(kin, frame_id)
        n = R[:, 2]
        d = np.array(kin.placement(frame_id).rotation) @ np.asarray(self.line_axis)
        a = np.cross(n, d)
        norm = np.linalg.norm(a)
        if norm < 1e-6:
            raise ConfigError(
                f"support '{self.name}': the line lies along the surface normal (line_axis "
                "must be tangent to the surface)",
                field="line_axis",
            )
        return a / norm

    def cone_rotation(self, kin: Kinematics, frame_id: int) -> Array:
        """R_world_cone (3, 3): the axes the cone rows are written in (z = surface normal)."""
        if self.normal is None:
            return kin.frame_pose(frame_id)[0]
        n = np.asarray(self.normal)
        t1 = np.cross(n, [0.0, 1.0, 0.0]) if abs(n[0]) > 0.9 else np.cross([1.0, 0.0, 0.0], n)
        t1 = np.cross(n, np.cross(t1, n))
        t1 /= np.linalg.norm(t1)
        return np.column_stack([t1, np.cross(n, t1), n])

    def reference(
        self,
        kin: Kinematics,
        frame_id: int,
        terms: tuple[Array, Array, Array, Array] | None = None,
    ) -> tuple[Array, Array]:
        """(position [m], R_world_frame) to hold: the current pose (taken at the start).

        ``terms`` is :meth:`terms` at this snapshot if the caller has it.
        """
        p = (terms if terms is not None else self.terms(kin, frame_id))[3]
        return p.copy(), np.array(kin.frame_pose(frame_id)[0])

    def acceleration_target(
        self, kin: Kinematics, frame_id: int, ref: tuple[Array, Array] | None
    ) -> tuple[Array, Array]:
        """(J_s q̈ target ``a_s − J̇_s q̇``, pose error e_s) [m/s², rad/s²; m, rad], (dim,) each."""
        target, e = np.empty(self.dim), np.empty(self.dim)
        self.acceleration_target_into(kin, frame_id, ref, self.terms(kin, frame_id), target, e)
        return target, e

    def acceleration_target_into(
        self,
        kin: Kinematics,
        frame_id: int,
        ref: tuple[Array, Array] | None,
        terms: tuple[Array, Array, Array, Array],
        target: Array,
        e: Array,
    ) -> None:
        """:meth:`acceleration_target` written into ``target`` and ``e`` (dim,), from ``terms``."""
        _, drift, vel, p = terms
        if ref is None or (self.kp == 0.0 and self.kd in (None, 0.0)):
            np.negative(drift, out=target)
            e[:] = 0.0
            return
        e[:3] = ref[0] - p
        if self.dim > 3:
            R = kin.frame_pose(frame_id)[0]
            rot = pin.log3(ref[1] @ R.T)
            e[3:] = rot if self.dim == 6 else self.blocked_axis(kin, frame_id) @ rot
        np.multiply(e, self.kp, out=target)
        target -= self.damping * vel
        target -= drift

    # ------------------------------------------------------------------ wrench cone
    def local_rows(self) -> tuple[Array, Array, Array, tuple[str, ...]]:
        """The contact-wrench cone ``lower ≤ K w_local ≤ upper``: (K, lower, upper, names).

        ``w_local`` is the support's wrench (on the robot) in the cone axes
        (:meth:`cone_rotation`): [f; m] (plane, at the sole centre) or f (point). The world rows
        are ``[K_f Rᵀ, K_m Rᵀ]``. Rows: the normal force, four friction faces; for a plane with a
        sole, four CoP rows and eight yaw-moment rows. Computed once, read-only.
        """
        cached = self.__dict__.get("_local")
        if cached is not None:
            return cached
        mu = self.friction
        d = self.dim
        rows: list[list[float]] = []

        def row(f: tuple[float, float, float], m: tuple[float, float, float] = (0, 0, 0)) -> None:
            rows.append([*f, *m][:d])

        row((0.0, 0.0, 1.0))
        row((1.0, 0.0, -mu))
        row((-1.0, 0.0, -mu))
        row((0.0, 1.0, -mu))
        row((0.0, -1.0, -mu))
        names = [
            f"fn[{self.name}]",
            *(f"friction[{self.name}/{k}]" for k in ("t1+", "t1-", "t2+", "t2-")),
        ]
        if d == 4:  # the line's centre of pressure: |m_a| ≤ L f_n
            L = self.half_length
            rows.append([0.0, 0.0, -L, 1.0])
            rows.append([0.0, 0.0, -L, -1.0])
            names += [f"cop[{self.name}/+]", f"cop[{self.name}/-]"]
        if d == 6 and self.half_size is not None:
            X, Y = self.half_size
            row((0.0, 0.0, -Y), (1.0, 0.0, 0.0))  # m_x ≤ Y f_n (CoP y ≥ −Y)
            row((0.0, 0.0, -Y), (-1.0, 0.0, 0.0))
            row((0.0, 0.0, -X), (0.0, 1.0, 0.0))  # m_y ≤ X f_n
            row((0.0, 0.0, -X), (0.0, -1.0, 0.0))
            names += [f"cop[{self.name}/{k}]" for k in ("x+", "x-", "y+", "y-")]
            # m_z bounds of four corner pyramids:
            #   m_z ≥ −μ(X+Y) f_n + |Y f_x − μ m_x| + |X f_y − μ m_y|
            #   m_z ≤ +μ(X+Y) f_n − |Y f_x + μ m_x| − |X f_y + μ m_y|
            c = -mu * (X + Y)
            for s1 in (1.0, -1.0):
                for s2 in (1.0, -1.0):
                    row((s1 * Y, s2 * X, c), (-s1 * mu, -s2 * mu, -1.0))
                    row((s1 * Y, s2 * X, c), (s1 * mu, s2 * mu, 1.0))
            names += [f"yaw[{self.name}/{side}{i}]" for i in range(4) for side in ("min", "max")]
        k = len(rows)
        lower = np.full(k, -np.inf)
        upper = np.zeros(k)
        lower[0], upper[0] = self.min_normal_force, self.max_normal_force
        K = np.array(rows, dtype=float)
        for a in (K, lower, upper):
            a.setflags(write=False)
        cached = (K, lower, upper, tuple(names))
        object.__setattr__(self, "_local", cached)
        return cached

    def local_wrench(self, kin: Kinematics, frame_id: int, wrench: Array) -> Array:
        """A world-axes wrench (dim,) in the cone axes, the vector ``local_rows`` bound."""
        R = self.cone_rotation(kin, frame_id)
        if self.dim == 3:
            return wrench @ R
        out = np.empty(self.dim)
        out[:3] = wrench[:3] @ R
        if self.dim == 4:  # the moment row is already about the world axis a
            out[3] = wrench[3]
        else:
            out[3:] = wrench[3:] @ R
        return out

    def world_rows(self, kin: Kinematics, frame_id: int) -> Array:
        """The cone rows on the world-axes wrench, (k, dim)."""
        K = self.local_rows()[0]
        Rt = self.cone_rotation(kin, frame_id).T
        if self.dim == 3:
            return K @ Rt
        if self.dim == 4:  # the moment row is already about the world axis a
            return np.hstack([K[:, :3] @ Rt, K[:, 3:]])
        return np.hstack([K[:, :3] @ Rt, K[:, 3:] @ Rt])


def support_cop(wrench: Array, R_world_sole: Array, p_world_sole: Array) -> Array:
    """World centre of pressure [m] of a plane support's wrench (on the robot, at the sole centre).

    ``p = p_sole + R (−m_y/f_n, m_x/f_n, 0)`` in the sole's axes; NaN when f_n ≤ 0 (no contact).
    """
    f = R_world_sole.T @ wrench[:3]
    m = R_world_sole.T @ wrench[3:]
    if not f[2] > 1e-9:
        return np.full(3, np.nan)
    return p_world_sole + R_world_sole @ np.array([-m[1] / f[2], m[0] / f[2], 0.0])
