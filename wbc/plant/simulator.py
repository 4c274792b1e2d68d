"""The bundled plant: pinocchio forward dynamics with compliant contacts, sensors and actuators.

Integration: semi-implicit (symplectic) Euler on the forward dynamics at ``physics_rate``
(default 5 kHz), torques held over the control period (default 500 Hz, 10 substeps)::

    v_{k+1} = v_k + h · FD(q_k, v_k, τ + τ_ext(q_k, v_k) + τ_fric(v_k)),   FD = M⁻¹ (τ − b)
    q_{k+1} = q_k ⊕ h · v_{k+1}                       (pin.integrate, valid on SO(3)/SE(3))

Two paths compute the same substep. The reference path (Python, ``WBC_COMPILED=0``) evaluates
FD with pinocchio's ABA and the contacts in Python floats. The compiled path (the default,
:mod:`wbc.plant.kernels`) makes one WORLD ``crba`` (M, the placements and Jacobians) and one
``nonLinearEffects`` (b) per substep and one compiled call that evaluates the same contact laws
in the same order, and solves M q̈ = τ − b by the tree's sparse factorisation; its states
equal the reference's to rounding (tests/test_plant_kernels.py, docs/performance.md §2.11).

Why this scheme: it costs one forward dynamics per substep; being symplectic it does not drift
in energy on the conservative part (the contact springs and gravity), the energy error stays
bounded and oscillating (``tests/test_plant.py`` states the figure); and it is stable for contact
frequencies ω = √(k/m_eff) with ω h < 2, i.e. k = 18 000 N/m (3 × the paper's k̂_s) down to
effective masses of ≈ 0.02 kg at h = 0.2 ms. Contact damping is explicit: keep c h / m_eff < 1.

Floating bases (humanoids). The same scheme, with the robots' reflected rotor inertias as
pinocchio armature (robot.yaml ``armature``, from the robot data): without it the G1's 0.074 kg
ankle-pitch link and its light wrist links make the joint-space dynamics too stiff for a held
500 Hz torque and a 5 kHz step (its passive stand diverges at t ≈ 1.1 s; with it the G1 and
TALOS stand for 2 s, ``tests/test_humanoid_plant.py``). What the explicit scheme cannot take is a
large contact damping on a light link: the damper is stable only for c h / m_eff < 2 (the G1's
feet bounce off a floor of c = 5000 N·s/m per corner). ``implicit_damping=True`` treats every
active contact's damping implicitly (linearly implicit Euler on the damping term)::

    (M + h D) (v_{k+1} − v_k) = h (τ + τ_ext(q_k, v_k) + τ_fric − b(q_k, v_k)),
    D = Σ_pairs J_pᵀ (c n nᵀ + c_t (I − n nᵀ)) J_p        (c_t only while sticking)

which is unconditionally stable in the damping and costs a CRBA, the D assembly and one
Cholesky per substep instead of an ABA (about 3× the substep, docs/performance.md §2.3). It is off
by default: every existing run stays bit-for-bit the same.

Contact forces enter as generalised forces (docs/design.md §9.3): for a pair with the
environment pushing the robot with F_env = −F at world point p on the body of joint j,
τ_ext = J_pᵀ F_env, J_p = J_lin − [p − o_j]× J_ang (LOCAL_WORLD_ALIGNED joint Jacobian). The hot
loop uses the equivalent WORLD-convention form: with pinocchio's joint Jacobian J⁰ (twist at the
world origin), v_p = v_O + ω × p and τ_ext = J⁰ᵀ [F_env; p × F_env] over the supporting joints;
one ``computeJointJacobians`` per substep on the reference path (a WORLD ``crba``, which also
leaves them, on the compiled one), per-pair arithmetic in plain Python floats on the reference
path (a numpy call costs more than the whole 3-vector computation; docs/performance.md §3.2), in
the compiled kernel otherwise (what a substep costs: docs/performance.md §2.3 and §2.11).

The plant holds its OWN pinocchio model and surfaces; model mismatch (mass scale, surfaces stiffer
than the controller's k̂_s, friction) is a matter of what you pass here, not of the controller.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from enum import IntEnum
from typing import Any, NamedTuple

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray
from scipy.linalg.lapack import dpotrf as _dpotrf
from scipy.linalg.lapack import dpotrs as _dpotrs

from wbc import kernels
from wbc.errors import ConfigError, FrameNotFound, InvalidState, UnstableSimulation
from wbc.geometry import Capsule, Geometry, Sphere, clip_to_rectangle, line_contact, plane_gap
from wbc.plant import kernels as plant_kernels
from wbc.plant.actuation import Actuation, ActuationModel
from wbc.plant.contact_model import capsule_box, sphere_box
from wbc.plant.faults import FaultSchedule
from wbc.plant.protocol import ContactForce, JointReading, PlantState
from wbc.plant.readings import SensorReadings
from wbc.plant.sensors import (
    EnvironmentForceSensor,
    ForceChannel,
    ForceSensorSuite,
    JointEncoders,
    WristForceSensor,
)
from wbc.plant.surfaces import Box, Plane, Surface

__all__ = ["PinocchioPlant", "scale_masses"]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_WORLD = pin.Convention.WORLD


def scale_masses(
    model: pin.Model, scale: float = 1.0, per_joint: Mapping[str, float] | None = None
) -> pin.Model:
    """A copy of ``model`` with link masses and rotational inertias scaled (model mismatch).

    Args:
        model: pinocchio model (not modified).
        scale: factor on every body's mass and inertia tensor (> 0).
        per_joint: extra factors by joint name, applied to the body supported by that joint.
    """
    if not scale > 0.0:
        raise ConfigError(f"mass scale must be > 0, got {scale}", field="mass_scale")
    out = pin.Model(model)
    factors = np.full(out.njoints, float(scale))
    for name, f in (per_joint or {}).items():
        if not out.existJointName(name):
            raise FrameNotFound(name, out.name, list(out.names), kind="joint")
        factors[out.getJointId(name)] *= float(f)
    for i in range(1, out.njoints):
        Y = out.inertias[i]
        out.inertias[i] = pin.Inertia(Y.mass * factors[i], Y.lever.copy(), Y.inertia * factors[i])
    return out


class PairKind(IntEnum):
    """What a (geometry, surface) pair is, for the contact evaluation's dispatch."""

    REMOVED = -1  #: its surface was removed by a fault: no contact
    SPHERE_PLANE = 0
    CAPSULE_PLANE = 1
    SPHERE_BOX = 2
    CAPSULE_BOX = 3


#: the kinds as plain ints, for the contact evaluation's dispatch
_REMOVED, _SPHERE_PLANE, _CAPSULE_PLANE, _SPHERE_BOX = (
    int(PairKind.REMOVED),
    int(PairKind.SPHERE_PLANE),
    int(PairKind.CAPSULE_PLANE),
    int(PairKind.SPHERE_BOX),
)


class _Rect(NamedTuple):
    """A bounded plane's patch: in-plane axes u, w, centre c [m] and half sizes [m]."""

    u0: float
    u1: float
    u2: float
    w0: float
    w1: float
    w2: float
    c0: float
    c1: float
    c2: float
    half_u: float
    half_w: float


class _PairSpec(NamedTuple):
    """The constants of one pair in the contact evaluation (plain Python numbers)."""

    kind: int  #: a PairKind's value, a plain int: the interpreter compares exact ints fastest
    slot: int  #: index of the geometry's joint in the plant's contact joints
    p0: tuple[float, float, float]  #: sphere centre or capsule first end, joint frame [m]
    p1: tuple[float, float, float] | None  #: capsule second end, joint frame [m]
    radius: float  #: [m]
    normal: tuple[float, float, float]  #: plane normal, world (boxes: unused)
    offset: float  #: nᵀ point of the plane [m] (boxes: unused)
    stiffness: float  #: [N/m]
    damping: float  #: [N·s/m]
    friction: float  #: kinetic coefficient μ
    mu_static: float  #: static coefficient μ_s
    k_tangential: float  #: stiction spring [N/m]
    c_tangential: float  #: stiction damper [N·s/m]
    surface: Surface
    rect: _Rect | None  #: the patch of a bounded plane, None when unbounded (or a box)


@dataclass
class _Resolved:
    """A geometry resolved against the plant model: parent joint and points in joint frame."""

    geometry: Geometry
    joint: int
    p0: NDArray[np.float64]  # sphere centre or capsule first end, joint frame [m]
    p1: NDArray[np.float64] | None  # capsule second end, joint frame [m]
    radius: float


class _Eval:
    """Contact evaluation at one state (a pure function of q, v and the anchors).

    Per-pair results are kept as Python tuples (the hot loop avoids small numpy temporaries);
    the array views are built on demand, once per control tick at most.
    """

    __slots__ = (
        "_cache", "anchors", "forces_l", "in_contact", "normals_l", "pen_l", "points_l",
        "speeds_l", "spring_energy", "sticking", "tau_ext",
    )  # fmt: skip

    def __init__(
        self,
        tau_ext: NDArray[np.float64],
        forces_l: list[tuple[float, float, float]],
        points_l: list[tuple[float, float, float]],
        normals_l: list[tuple[float, float, float]],
        pen_l: list[float],
        speeds_l: list[float],
        in_contact: list[bool],
        sticking: list[bool],
        anchors: list[tuple[float, float, float] | None],
        spring_energy: float,
    ) -> None:
        self.tau_ext = tau_ext  # (nv,) generalised contact force on the robot
        self.forces_l = forces_l  # robot on environment, world [N]
        self.points_l = points_l  # contact points on the robot, world [m]
        self.normals_l = normals_l
        self.pen_l = pen_l  # penetration [m]
        self.speeds_l = speeds_l  # sliding speed [m/s]
        self.in_contact = in_contact
        self.sticking = sticking
        self.anchors = anchors  # stiction anchors after this evaluation (None = not anchored)
        self.spring_energy = spring_energy  # [J]
        self._cache: dict[str, NDArray[np.float64]] = {}

    def _array(self, name: str, values: list, shape: tuple[int, ...]) -> NDArray[np.float64]:
        arr = self._cache.get(name)
        if arr is None:
            arr = np.array(values, dtype=np.float64).reshape(shape)
            self._cache[name] = arr
        return arr

    @property
    def forces(self) -> NDArray[np.float64]:
        """(P, 3) robot-on-environment forces [N]."""
        return self._array("forces", self.forces_l, (-1, 3))

    @property
    def points(self) -> NDArray[np.float64]:
        """(P, 3) contact points [m]."""
        return self._array("points", self.points_l, (-1, 3))

    @property
    def normals(self) -> NDArray[np.float64]:
        """(P, 3) normals."""
        return self._array("normals", self.normals_l, (-1, 3))

    @property
    def speeds(self) -> NDArray[np.float64]:
        """(P,) sliding speeds [m/s]."""
        return self._array("speeds", self.speeds_l, (-1,))


class _TableEval(_Eval):
    """A contact evaluation held as the compiled kernel's result table (``P × NO`` rows).

    The per-pair lists of :class:`_Eval` are built from the table on first use; the arrays are
    views of it.
    """

    __slots__ = ("_lists", "_table")

    def __init__(self, tau_ext: NDArray[np.float64], table: NDArray[np.float64], energy: float):
        self.tau_ext = tau_ext
        self.spring_energy = energy
        self._table = table  # (P, NO): plant_kernels.NO columns per pair
        self._cache = {}
        self._lists: dict[str, list] = {}

    def __reduce__(self) -> tuple[Any, ...]:
        return (_TableEval, (self.tau_ext, self._table, self.spring_energy))

    def _list(self, name: str) -> list:
        out = self._lists.get(name)
        if out is None:
            t = self._table
            if name in ("forces_l", "points_l", "normals_l"):
                j = {"forces_l": 0, "points_l": 3, "normals_l": 6}[name]
                out = [tuple(r) for r in t[:, j : j + 3].tolist()]
            elif name == "pen_l":
                out = t[:, 9].tolist()
            elif name == "speeds_l":
                out = t[:, 10].tolist()
            elif name in ("in_contact", "sticking"):
                out = [x > 0.0 for x in t[:, 11 if name == "in_contact" else 12].tolist()]
            else:  # anchors
                out = [tuple(r[1:]) if r[0] > 0.0 else None for r in t[:, 13:17].tolist()]
            self._lists[name] = out
        return out

    forces_l = property(lambda self: self._list("forces_l"))
    points_l = property(lambda self: self._list("points_l"))
    normals_l = property(lambda self: self._list("normals_l"))
    pen_l = property(lambda self: self._list("pen_l"))
    speeds_l = property(lambda self: self._list("speeds_l"))
    in_contact = property(lambda self: self._list("in_contact"))
    sticking = property(lambda self: self._list("sticking"))
    anchors = property(lambda self: self._list("anchors"))

    @property
    def forces(self) -> NDArray[np.float64]:
        """(P, 3) robot-on-environment forces [N]."""
        return self._table[:, 0:3]

    @property
    def points(self) -> NDArray[np.float64]:
        """(P, 3) contact points [m]."""
        return self._table[:, 3:6]

    @property
    def normals(self) -> NDArray[np.float64]:
        """(P, 3) normals."""
        return self._table[:, 6:9]

    @property
    def speeds(self) -> NDArray[np.float64]:
        """(P,) sliding speeds [m/s]."""
        return self._table[:, 10]


#: joints whose ``pin.integrate`` is q + v (nq = nv = 1): the compiled substep integrates them
_ADDITIVE_JOINTS = frozenset(
    (
        "JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned",
        "JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned",
    )
)  # fmt: skip


def _table(view: NDArray[np.float64] | None) -> NDArray[np.float64] | None:
    """A flat placement view (12 floats each) as an (n, 12) array, the same memory."""
    return None if view is None else view.reshape(-1, 12)


def _vec3(x: Any) -> tuple[float, float, float]:
    """A 3-vector as a tuple of Python floats."""
    a, b, c = (float(e) for e in x)
    return a, b, c


class PinocchioPlant(SensorReadings):
    """Compliant-contact simulator on pinocchio; implements :class:`wbc.plant.Plant`.

    Args:
        model: the plant's own pinocchio model (copied). Gravity is ``model.gravity``.
        geometries: robot contact geometries (spheres, capsules) on frames of ``model``.
        surfaces: environment surfaces (planes, boxes).
        pairs: (geometry, surface) pairs to simulate; ``None`` means every combination.
        channels: force channels, in the order of :meth:`measured_forces`.
        sensors: force sensors the channels refer to.
        actuation: torque limits, joint friction and torque noise.
        encoders: joint encoder model.
        torque_limits: model torque limits [N·m], shape (nu,), used when ``actuation`` gives none;
            ``None`` means unlimited.
        physics_rate: integration rate [Hz].
        control_rate: control rate [Hz]; ``physics_rate / control_rate`` must be an integer.
        seed: seed of the plant's random generator (sensor and torque noise).
        max_velocity: |v| beyond which the run is declared unstable [rad/s or m/s].
        line_contact_band: smoothing ε [m] of capsule–plane contacts
            (:func:`wbc.geometry.line_contact`).
        faults: surfaces that move or vanish and readings that fail during the run
            (:class:`wbc.plant.faults.FaultSchedule`); ``None`` for none. Only planes move.
        implicit_damping: integrate the contacts' damping implicitly (module docstring): stable
            for any damping on light links, about three times the cost per substep.

    The first 6 velocity coordinates are unactuated when the root joint is a free flyer; the
    torque passed to :meth:`step` has shape (nu,) = (nv − 6,) then, (nv,) otherwise.
    """

    _eval: _Eval  # the contact evaluation at the current state
    _anchors_l: list[tuple[float, float, float] | None] | None

    def __init__(
        self,
        model: pin.Model,
        *,
        geometries: Sequence[Geometry],
        surfaces: Sequence[Surface],
        pairs: Sequence[tuple[str, str]] | None = None,
        channels: Sequence[ForceChannel] = (),
        sensors: Sequence[WristForceSensor | EnvironmentForceSensor] = (),
        actuation: Actuation | None = None,
        encoders: JointEncoders | None = None,
        torque_limits: NDArray[np.float64] | None = None,
        physics_rate: float = 5000.0,
        control_rate: float = 500.0,
        seed: int = 0,
        max_velocity: float = 1.0e3,
        line_contact_band: float = 5.0e-4,
        faults: FaultSchedule | None = None,
        implicit_damping: bool = False,
    ) -> None:
        self.model = pin.Model(model)
        self.implicit_damping = bool(implicit_damping)
        self.data = self.model.createData()
        nv = self.model.nv
        floating = (
            self.model.njoints > 1 and self.model.joints[1].shortname() == "JointModelFreeFlyer"
        )
        self._act0 = 6 if floating else 0
        self.nu = nv - self._act0
        if not (physics_rate > 0.0 and control_rate > 0.0):
            raise ConfigError("physics_rate and control_rate must be > 0 [Hz]")
        ratio = physics_rate / control_rate
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ConfigError(
                f"physics_rate / control_rate must be an integer ≥ 1, got {ratio}",
                field="physics_rate",
            )
        self.n_substeps = round(ratio)
        self.dt_physics = 1.0 / physics_rate
        self._T = 1.0 / control_rate
        self.seed = int(seed)
        self.max_velocity = float(max_velocity)
        if not line_contact_band >= 0.0:
            raise ConfigError("line_contact_band must be ≥ 0 [m]", field="line_contact_band")
        self.line_contact_band = float(line_contact_band)

        self.geometries = {g.name: g for g in geometries}
        if len(self.geometries) != len(geometries):
            raise ConfigError("geometry names must be unique")
        self.surfaces = {s.name: s for s in surfaces}
        if len(self.surfaces) != len(surfaces):
            raise ConfigError("surface names must be unique")
        if pairs is None:
            pairs = [(g.name, s.name) for g in geometries for s in surfaces]
        self.pairs = tuple((str(g), str(s)) for g, s in pairs)
        for g, s in self.pairs:
            if g not in self.geometries:
                raise ConfigError(
                    f"pair ({g}, {s}): unknown geometry; have {list(self.geometries)}"
                )
            if s not in self.surfaces:
                raise ConfigError(f"pair ({g}, {s}): unknown surface; have {list(self.surfaces)}")
        self._resolved = {name: self._resolve(g) for name, g in self.geometries.items()}
        self._pair_geo = [self._resolved[g] for g, _ in self.pairs]
        self._pair_surf = [self.surfaces[s] for _, s in self.pairs]
        self._joints = sorted({r.joint for r in self._pair_geo})
        self._build_specs()
        self.faults = faults if faults else None
        if self.faults is not None:
            for name in self.faults.surfaces:
                if not isinstance(self.surfaces.get(name), Plane):
                    raise ConfigError(f"surface '{name}': only planes can move or be removed")
        self._specs0 = list(self._specs)  # the nominal surfaces, before any fault moved them

        plane_normals = {s.name: s.normal for s in surfaces if isinstance(s, Plane)}
        self.sensors = ForceSensorSuite(channels, sensors, self.pairs, plane_normals)
        self._wrench_frames: list[int | None] = []  # per six-axis sensor: its frame, or fixed
        for sensor in self.sensors.wrench_sensors:
            frame = getattr(sensor, "frame", None)
            if frame is not None and not self.model.existFrame(frame):
                names = [f.name for f in self.model.frames]
                raise FrameNotFound(frame, self.model.name, names)
            self._wrench_frames.append(None if frame is None else self.model.getFrameId(frame))
        limits = np.full(self.nu, np.inf) if torque_limits is None else np.asarray(torque_limits)
        self.actuation = ActuationModel(actuation or Actuation(), self.nu, limits)
        self.encoders = encoders or JointEncoders()

        self._rng = np.random.default_rng(self.seed)
        self._truth_of: _Eval | None = None  # the evaluation the cached true readings are of
        self._channel_of: _Eval | None = None  # … and the cached true channel forces
        idx = self.sensors.pair_of_channel  # channel i on pair i: no gather needed
        self._channel_pairs = None if np.array_equal(idx, np.arange(len(self.pairs))) else idx
        self._setup_compiled()
        self.reset(PlantState.initial(pin.neutral(self.model)))

    # ----------------------------------------------------------------------------- construction
    @classmethod
    def from_robot(
        cls,
        robot: Any,
        *,
        mass_scale: float = 1.0,
        mass_scale_per_joint: Mapping[str, float] | None = None,
        **kwargs: Any,
    ) -> PinocchioPlant:
        """Build a plant from a :class:`wbc.model.RobotModel` (its pin.Model is copied).

        Args:
            robot: a RobotModel (needs ``.model`` and ``.torque_limits``).
            mass_scale: model mismatch, factor on every link mass and inertia.
            mass_scale_per_joint: further factors by joint name.
            **kwargs: the other arguments of :class:`PinocchioPlant`.
        """
        model = scale_masses(robot.model, mass_scale, mass_scale_per_joint)
        kwargs.setdefault("torque_limits", getattr(robot, "torque_limits", None))
        return cls(model, **kwargs)

    def _resolve(self, g: Geometry) -> _Resolved:
        if not self.model.existFrame(g.frame):
            raise FrameNotFound(g.frame, self.model.name, [f.name for f in self.model.frames])
        frame = self.model.frames[self.model.getFrameId(g.frame)]
        M = frame.placement
        if isinstance(g, Sphere):
            return _Resolved(g, int(frame.parentJoint), M.act(g.center), None, g.radius)
        if isinstance(g, Capsule):
            return _Resolved(g, int(frame.parentJoint), M.act(g.p0), M.act(g.p1), g.radius)
        raise ConfigError(f"unknown geometry type {type(g).__name__}; allowed: Sphere, Capsule")

    # ----------------------------------------------------------------------------- contacts
    def _build_specs(self) -> None:
        """Precompute per-pair constants of the hot loop (plain Python numbers)."""
        self._specs: list[_PairSpec] = []
        for r, surf in zip(self._pair_geo, self._pair_surf, strict=True):
            slot = self._joints.index(r.joint)
            capsule = r.p1 is not None
            rect = None
            n: tuple[float, float, float]
            if isinstance(surf, Plane):
                kind = int(PairKind.CAPSULE_PLANE if capsule else PairKind.SPHERE_PLANE)
                n = _vec3(surf.normal)
                off = float(surf.normal @ surf.point)
                if surf.bounded:
                    u, w = surf.axes
                    rect = _Rect(
                        *_vec3(u), *_vec3(w), *_vec3(surf.point),
                        0.5 * surf.size[0], 0.5 * surf.size[1],
                    )  # fmt: skip
            else:
                kind = int(PairKind.CAPSULE_BOX if capsule else PairKind.SPHERE_BOX)
                n, off = (0.0, 0.0, 1.0), 0.0
            self._specs.append(
                _PairSpec(
                    kind, slot, _vec3(r.p0), None if r.p1 is None else _vec3(r.p1),
                    float(r.radius), n, off, float(surf.stiffness), float(surf.damping),
                    float(surf.friction), float(surf.mu_static), float(surf.k_tangential),
                    float(surf.c_tangential), surf, rect,
                )
            )  # fmt: skip
        self._zero_tau = np.zeros(self.model.nv)
        self._zero_tau.setflags(write=False)
        model = self.model
        self._support: list[slice | NDArray[np.intp]] = []
        for j in self._joints:
            idx = [
                model.joints[i].idx_v + k
                for i in model.supports[j][1:]
                for k in range(model.joints[i].nv)
            ]
            contiguous = idx == list(range(len(idx)))
            self._support.append(slice(0, len(idx)) if contiguous else np.array(idx, dtype=np.intp))
        self._bind_views()
        # a joint supported by every velocity column (the chain's last contact link), or None
        nv = model.nv
        self._full_slot = next(
            (
                i
                for i, sup in enumerate(self._support)
                if isinstance(sup, slice) and sup == slice(0, nv) and nv > 0
            ),
            None,
        )

    def _evaluate(
        self,
        q: NDArray[np.float64],
        v: NDArray[np.float64],
        anchors: list[tuple[float, float, float] | None],
    ) -> _Eval:
        """Contact forces, generalised force and new stiction anchors at (q, v)."""
        model, data = self.model, self.data
        P = len(self._specs)
        forces: list = [(0.0, 0.0, 0.0)] * P
        points: list = [(0.0, 0.0, 0.0)] * P
        normals: list = [(0.0, 0.0, 1.0)] * P
        pen = [0.0] * P
        speeds = [0.0] * P
        in_contact = [False] * P
        sticking = [False] * P
        new_anchors: list = [None] * P
        energy = 0.0
        if P == 0:
            return _Eval(
                self._zero_tau, forces, points, normals, pen, speeds, in_contact, sticking,
                new_anchors, energy,
            )  # fmt: skip
        pin.computeJointJacobians(model, data, q)
        poses = [M.homogeneous.ravel().tolist() for M in self._oMi_refs]
        nj = len(poses)
        twists: list = [None] * nj
        wrenches: list = [None] * nj
        J_world, support = self._J_world, self._support
        J_sup, J_supT = self._J_sup, self._J_supT
        band = self.line_contact_band
        sqrt = math.sqrt
        k_sphere_plane, k_capsule_plane = _SPHERE_PLANE, _CAPSULE_PLANE
        k_sphere_box, k_removed = _SPHERE_BOX, _REMOVED
        for i in range(P):
            (kind, slot, p0, p1, r, n, off, k, c, mu, mu_s, k_t, c_t, surf, rect) = self._specs[i]
            if kind == k_removed:
                continue
            r00, r01, r02, o0, r10, r11, r12, o1, r20, r21, r22, o2, _, _, _, _ = poses[slot]
            x, y, z = p0
            ax = r00 * x + r01 * y + r02 * z + o0
            ay = r10 * x + r11 * y + r12 * z + o1
            az = r20 * x + r21 * y + r22 * z + o2
            if kind == k_sphere_plane:
                n0, n1, n2 = n
                d = plane_gap(n0, n1, n2, off, ax, ay, az, r)
                px, py, pz = ax - r * n0, ay - r * n1, az - r * n2
                if rect is not None:
                    u0, u1, u2, w0, w1, w2, c0, c1, c2, hu, hw = rect
                    dx, dy, dz = ax - c0, ay - c1, az - c2
                    if (
                        abs(u0 * dx + u1 * dy + u2 * dz) > hu
                        or abs(w0 * dx + w1 * dy + w2 * dz) > hw
                    ):
                        d = math.inf
            elif kind == k_capsule_plane:
                n0, n1, n2 = n
                x, y, z = p1
                bx = r00 * x + r01 * y + r02 * z + o0
                by = r10 * x + r11 * y + r12 * z + o1
                bz = r20 * x + r21 * y + r22 * z + o2
                lo, hi = 0.0, 1.0
                if rect is not None:
                    u0, u1, u2, w0, w1, w2, c0, c1, c2, hu, hw = rect
                    dx, dy, dz = ax - c0, ay - c1, az - c2
                    ex, ey, ez = bx - c0, by - c1, bz - c2
                    clip = clip_to_rectangle(
                        u0 * dx + u1 * dy + u2 * dz, w0 * dx + w1 * dy + w2 * dz,
                        u0 * ex + u1 * ey + u2 * ez, w0 * ex + w1 * ey + w2 * ez, hu, hw,
                    )  # fmt: skip
                    if clip is None:
                        lo = hi = -1.0
                    else:
                        lo, hi = clip
                if lo < 0.0:  # the bounded patch is missed
                    d, s = math.inf, 0.0
                else:
                    da = plane_gap(n0, n1, n2, off, ax, ay, az, r)
                    db = plane_gap(n0, n1, n2, off, bx, by, bz, r)
                    if rect is not None:
                        da, db = da + lo * (db - da), da + hi * (db - da)
                    d, s = line_contact(da, db, band)
                    s = lo + s * (hi - lo)
                px = ax + s * (bx - ax) - r * n0
                py = ay + s * (by - ay) - r * n1
                pz = az + s * (bz - az) - r * n2
            else:  # boxes: numpy path
                a_np = np.array((ax, ay, az))
                if kind == k_sphere_box:
                    d, n_np, p_np = sphere_box(a_np, r, surf)  # type: ignore[arg-type]  # kind 2: a Box
                else:
                    x, y, z = p1
                    b_np = np.array(
                        (
                            r00 * x + r01 * y + r02 * z + o0,
                            r10 * x + r11 * y + r12 * z + o1,
                            r20 * x + r21 * y + r22 * z + o2,
                        )
                    )
                    d, n_np, p_np, _ = capsule_box(a_np, b_np, r, surf)  # type: ignore[arg-type]  # a Box
                n0, n1, n2 = n_np.tolist()
                px, py, pz = p_np.tolist()
            points[i] = (px, py, pz)
            normals[i] = (n0, n1, n2)
            if d >= 0.0:
                continue
            in_contact[i] = True
            delta = -d
            pen[i] = delta
            tw = twists[slot]
            if tw is None:  # spatial velocity of the link at the world origin, world axes
                sup = support[slot]
                J = J_sup[slot]
                tw = ((J_world[:, sup] if J is None else J) @ v[sup]).tolist()
                twists[slot] = tw
                wrenches[slot] = [0.0] * 6
            # velocity of the body point p: v_O + ω × p
            vx = tw[0] + tw[4] * pz - tw[5] * py
            vy = tw[1] + tw[5] * px - tw[3] * pz
            vz = tw[2] + tw[3] * py - tw[4] * px
            vn = n0 * vx + n1 * vy + n2 * vz
            f_n = k * delta - c * vn  # δ̇ = −nᵀv_p
            if f_n < 0.0:
                f_n = 0.0
            energy += 0.5 * k * delta * delta
            Fx, Fy, Fz = f_n * n0, f_n * n1, f_n * n2  # environment on robot
            vtx, vty, vtz = vx - vn * n0, vy - vn * n1, vz - vn * n2
            speeds[i] = sqrt(vtx * vtx + vty * vty + vtz * vtz)
            if mu > 0.0:
                anc = anchors[i]
                if anc is None:
                    ex = ey = ez = 0.0
                else:
                    ex, ey, ez = px - anc[0], py - anc[1], pz - anc[2]
                    en = n0 * ex + n1 * ey + n2 * ez
                    ex, ey, ez = ex - en * n0, ey - en * n1, ez - en * n2
                Tx = -k_t * ex - c_t * vtx
                Ty = -k_t * ey - c_t * vty
                Tz = -k_t * ez - c_t * vtz
                mag = sqrt(Tx * Tx + Ty * Ty + Tz * Tz)
                if mag <= mu_s * f_n:
                    sticking[i] = True
                    # a sticking contact does not slide: the stiction spring's micro-motion
                    # makes no roughness noise (ForceNoise grows with the slip speed only)
                    speeds[i] = 0.0
                else:  # slide: kinetic force along the trial direction, drag the anchor
                    scale = mu * f_n / mag
                    Tx, Ty, Tz = scale * Tx, scale * Ty, scale * Tz
                    if k_t > 0.0:
                        ex, ey, ez = -Tx / k_t, -Ty / k_t, -Tz / k_t
                    else:
                        ex = ey = ez = 0.0
                new_anchors[i] = (px - ex, py - ey, pz - ez)
                energy += 0.5 * k_t * (ex * ex + ey * ey + ez * ez)
                Fx, Fy, Fz = Fx + Tx, Fy + Ty, Fz + Tz
            forces[i] = (-Fx, -Fy, -Fz)
            w = wrenches[slot]  # wrench about the world origin: (F, p × F)
            w[0] += Fx
            w[1] += Fy
            w[2] += Fz
            w[3] += py * Fz - pz * Fy
            w[4] += pz * Fx - px * Fz
            w[5] += px * Fy - py * Fx
        tau_ext = self._zero_tau
        full = self._full_slot
        w_full = None if full is None else wrenches[full]
        if w_full is not None and nj - wrenches.count(None) <= 2:
            # the joint whose support is every column first: a sum of two terms is the same in
            # either order, and no zero vector to start from
            tau_ext = J_supT[full] @ np.array(w_full)
            for slot in range(nj):
                w = wrenches[slot]
                if w is not None and slot != full:
                    sup = support[slot]
                    JT = J_supT[slot]
                    tau_ext[sup] += (J_world[:, sup].T if JT is None else JT) @ np.array(w)
        else:
            for slot in range(nj):
                w = wrenches[slot]
                if w is not None:
                    if tau_ext is self._zero_tau:
                        tau_ext = np.zeros(model.nv)
                    sup = support[slot]
                    JT = J_supT[slot]
                    tau_ext[sup] += (J_world[:, sup].T if JT is None else JT) @ np.array(w)
        return _Eval(
            tau_ext, forces, points, normals, pen, speeds, in_contact, sticking, new_anchors,
            energy,
        )  # fmt: skip

    def _implicit_velocity_step(
        self,
        q: NDArray[np.float64],
        v: NDArray[np.float64],
        tau: NDArray[np.float64],
        ev: _Eval,
        h: float,
    ) -> NDArray[np.float64]:
        """Δv of one substep with the contact damping implicit (module docstring), (nv,).

        Per contact link the damping is gathered as one 6 × 6 spatial matrix K at the world
        origin (the point Jacobian is J_p = [I, −[p]×] J⁰ with J⁰ pinocchio's WORLD joint
        Jacobian), so D = Σ_links J⁰ᵀ K J⁰ costs one small product per link. Uses the joint
        Jacobians ``ev`` was evaluated with (data.J at q): it runs before any other pinocchio
        call of the substep.
        """
        model, data = self.model, self.data
        D = self.damping_matrix(ev)
        nle = pin.nonLinearEffects(model, data, q, v)
        M = pin.crba(model, data, q)  # symmetric (the Python binding fills both triangles)
        if D is not None:
            M = M + h * D
        L, info = _dpotrf(M, lower=1, clean=0, overwrite_a=0)
        if info != 0:
            raise UnstableSimulation(f"M + h D is not positive definite (LAPACK info {info})")
        dv, _ = _dpotrs(L, h * (tau - nle), lower=1)
        return dv

    def damping_matrix(self, ev: _Eval | None = None) -> NDArray[np.float64] | None:
        """D = −∂τ_ext/∂v of the contacts' damping at an evaluation [N·m·s/rad], (nv, nv).

        Normal damping of every pair pressing (f_n > 0) and the stiction damper of every
        sticking pair; None when no pair contributes. ``ev`` defaults to the current state's
        (its joint Jacobians must still be in the plant's pinocchio Data).
        """
        ev = self._eval if ev is None else ev
        model = self.model
        per_slot: dict[int, list[tuple[tuple[float, ...], tuple[float, ...], float, float]]] = {}
        for i, spec in enumerate(self._specs):
            if not ev.in_contact[i]:
                continue
            c, c_t = spec.damping, spec.c_tangential
            n0, n1, n2 = ev.normals_l[i]
            Fx, Fy, Fz = ev.forces_l[i]
            if -(n0 * Fx + n1 * Fy + n2 * Fz) <= 0.0:  # the normal force is clipped at zero
                continue
            c_t = c_t if (spec.friction > 0.0 and ev.sticking[i]) else 0.0
            if c > 0.0 or c_t > 0.0:
                per_slot.setdefault(spec.slot, []).append((ev.points_l[i], ev.normals_l[i], c, c_t))
        D = None
        for slot, pairs in per_slot.items():
            P = np.array([p for p, _, _, _ in pairs])  # (k, 3) contact points, world
            N = np.array([n for _, n, _, _ in pairs])  # (k, 3) normals
            c_k = np.array([x for _, _, x, _ in pairs])  # (k,) normal dampings
            c_t_k = np.array([x for _, _, _, x in pairs])  # (k,) stiction dampings
            nn = N[:, :, None] * N[:, None, :]
            C = c_t_k[:, None, None] * (np.eye(3) - nn) + c_k[:, None, None] * nn  # (k, 3, 3)
            G = np.zeros((len(pairs), 3, 6))  # v_p = G (v_O; ω): [I, −[p]×]
            G[:, 0, 0] = G[:, 1, 1] = G[:, 2, 2] = 1.0
            G[:, 0, 4], G[:, 0, 5] = P[:, 2], -P[:, 1]
            G[:, 1, 3], G[:, 1, 5] = -P[:, 2], P[:, 0]
            G[:, 2, 3], G[:, 2, 4] = P[:, 1], -P[:, 0]
            K = (G.transpose(0, 2, 1) @ C @ G).sum(axis=0)  # Σ Gᵀ C G (einsum costs 10× more)
            sup = self._support[slot]
            A = self._J_world[:, sup]
            block = A.T @ K @ A
            if D is None:
                D = np.zeros((model.nv, model.nv))
            if isinstance(sup, slice):
                D[sup, sup] += block
            else:
                D[np.ix_(sup, sup)] += block
        return D

    # ----------------------------------------------------------------------------- compiled path
    @property
    def _anchors(self) -> list[tuple[float, float, float] | None]:
        """The stiction anchors the current evaluation was made with (None = not anchored)."""
        if self._anchors_l is None:  # after a compiled tick: from its table
            self._anchors_l = [
                (r[1], r[2], r[3]) if r[0] > 0.0 else None for r in self._anchors_tbl.tolist()
            ]
        return self._anchors_l

    @_anchors.setter
    def _anchors(self, value: list[tuple[float, float, float] | None]) -> None:
        self._anchors_l = value

    def _setup_compiled(self) -> None:
        """The buffers of the compiled substep and sensors (:mod:`wbc.plant.kernels`).

        The compiled path is taken when :func:`wbc.kernels.compiled` is on, the contact damping
        is explicit and pinocchio's placement vectors can be read in place (``_compiled_off``
        says why not otherwise).
        """
        K = plant_kernels
        if kernels.compiled():
            kernels.warm_up()  # compiled once (or loaded from the cache) before the first step
        model = self.model
        nq, nv, P, ns = model.nq, model.nv, len(self._specs), len(self._joints)
        lay = K.plant_layout(nq, nv, P, ns)
        c = np.zeros(lay["c_size"][1])
        w = np.zeros(lay["w_size"][1])
        act = self.actuation
        full = -1 if self._full_slot is None else self._full_slot
        header = [P, nv, ns, self._act0, act.viscous is not None, act.coulomb is not None,
                  act.inv_vc, self.line_contact_band, full, nq, self.dt_physics]  # fmt: skip
        additive = nq == nv and all(
            model.joints[j].shortname() in _ADDITIVE_JOINTS for j in range(1, model.njoints)
        )
        header.append(1.0 if additive else 0.0)
        header += [lay[k][0] for k in ("c_spec", "c_mask", "c_visc", "c_coul")]
        header += [
            lay[f"w_{k}"][0]
            for k in ("q", "v", "tau_cmd", "tau_ext", "tau", "anchors", "out", "twist", "wrench",
                      "active", "M", "b", "L", "a")
        ]  # fmt: skip
        header += [lay["c_nanc"][0], lay["c_anc"][0]]
        c[: len(header)] = np.asarray(header, dtype=np.float64)

        def block(arr: NDArray[np.float64], key: str) -> NDArray[np.float64]:
            return arr[lay[key][0] : lay[key][1]]

        self._c, self._w, self._lay, self._additive = c, w, lay, additive
        self._bind_buffers()
        for i in range(P):
            self._write_spec_row(i)
        mask = block(c, "c_mask").reshape(ns, nv)
        for slot, sup in enumerate(self._support):
            mask[slot, sup] = 1.0
        if act.viscous is not None:
            block(c, "c_visc")[self._act0 :] = -act.viscous
        if act.coulomb is not None:
            block(c, "c_coul")[self._act0 :] = act.coulomb
        lam = np.empty(nv)  # each velocity coordinate's parent coordinate, −1 at the root
        for i in range(1, model.njoints):
            jm, par = model.joints[i], model.parents[i]
            for k in range(jm.nv):
                if k:
                    lam[jm.idx_v + k] = jm.idx_v + k - 1
                elif par > 0:
                    lam[jm.idx_v] = model.joints[par].idx_v + model.joints[par].nv - 1
                else:
                    lam[jm.idx_v] = -1
        nanc, anc = block(c, "c_nanc"), block(c, "c_anc").reshape(nv, nv)
        for k in range(nv):  # the ancestors of every coordinate, nearest first
            i, n = int(lam[k]), 0
            while i >= 0:
                anc[k, n] = i
                i, n = int(lam[i]), n + 1
            nanc[k] = n
        self._w_of: _Eval | None = None  # the evaluation the work buffer holds
        self._anchors_tbl = np.zeros((P, 4))

        # sensors: per channel (pair, bias, normal, sliding growth, six-axis sensor)
        sens = self.sensors
        m, S = len(sens.channels), len(sens.wrench_sensors)
        slay = K.sensor_layout(m, P, S)
        cs = np.zeros(slay["c_size"][1])
        ws = np.zeros(slay["w_size"][1])
        cs[:3] = m, P, S
        cs[3 : 3 + len(K.SENSOR_HEADER)] = [slay[k][0] for k in K.SENSOR_HEADER]
        through = dict(sens.wrench_channels)
        chan = cs[slay["c_chan"][0] : slay["c_chan"][1]].reshape(m, 9)
        base = ws[slay["w_base"][0] : slay["w_base"][1]]
        self._scheduled: list[tuple[int, Any]] = []
        for i, noise in enumerate(sens.noises):
            growth = noise.sliding_variance is not None
            chan[i] = (
                sens.pair_of_channel[i], sens.bias[i], *sens.normals[i],
                noise.sliding_variance if growth else 0.0, 1.0 / noise.sliding_speed_ref,
                1.0 if growth else 0.0, through.get(i, -1),
            )  # fmt: skip
            if noise.schedule is None:
                base[i] = noise.variance
            else:
                self._scheduled.append((i, noise.schedule))
        cs[slay["c_proj"][0] : slay["c_proj"][1]] = sens.projection.ravel()
        cs[slay["c_wproj"][0] : slay["c_wproj"][1]] = sens.wrench_projection.ravel()
        per = cs[slay["c_sens"][0] : slay["c_sens"][1]].reshape(S, 10)
        for k, (sensor, fid) in enumerate(
            zip(sens.wrench_sensors, self._wrench_frames, strict=True)
        ):
            noise = sensor.noise
            growth = noise.sliding_variance is not None
            env = isinstance(sensor, EnvironmentForceSensor)
            point = np.asarray(sensor.point) if env else np.zeros(3)  # type: ignore[union-attr]
            per[k] = (
                sensor.moment_arm**2, 1.0 if growth else 0.0,
                noise.sliding_variance if growth else 0.0, 1.0 / noise.sliding_speed_ref,
                1.0 if env else 0.0, -1 if fid is None else fid, *point, 0.0,
            )  # fmt: skip
            if noise.schedule is None:
                base[m + k] = noise.variance
            else:
                self._scheduled.append((m + k, noise.schedule))
        self._cs, self._ws, self._slay = cs, ws, slay
        self._sensor_frames = [fid for fid in self._wrench_frames if fid is not None]
        self._n_draws, self._n_wrench_draws = m + 6 * S, 6 * S

    def _bind_buffers(self) -> None:
        """The named views of the compiled path's constants and work buffers (after a copy too)."""
        lay, c, w = self._lay, self._c, self._w
        P, nv = len(self._specs), self.model.nv

        def block(arr: NDArray[np.float64], key: str) -> NDArray[np.float64]:
            return arr[lay[key][0] : lay[key][1]]

        self._c_rows = block(c, "c_spec").reshape(P, plant_kernels.NS)
        self._w_q, self._w_v = block(w, "w_q"), block(w, "w_v")
        self._w_tau_cmd, self._w_tau = block(w, "w_tau_cmd"), block(w, "w_tau")
        self._w_tau_ext = block(w, "w_tau_ext")
        self._w_anchors = block(w, "w_anchors").reshape(P, 4)
        self._w_table_flat = block(w, "w_out")
        self._w_table = self._w_table_flat.reshape(P, plant_kernels.NO)
        self._w_M = block(w, "w_M").reshape(nv, nv)  # M and b of the current state, stored
        self._w_b = block(w, "w_b")

    def _bind_views(self) -> None:
        """The live views into pinocchio's Data the contact evaluations read (after a copy too).

        The Python path reads the contact joints' placements and the WORLD joint Jacobians
        (updated in place by ``computeJointJacobians`` or a WORLD ``crba``); the compiled path
        reads the placement vectors in place (:func:`wbc.kernels.placements_view`) and is off
        when it cannot (``_compiled_off`` says why).
        """
        data = self.data
        self._oMi_refs = [data.oMi[j] for j in self._joints]
        self._J_world = data.J  # (6, nv) joint Jacobians, WORLD convention (twist at origin)
        self._M, self._nle = data.M, data.nle  # CRBA's upper triangle and b = C q̇ + g, live
        # the supporting columns of each joint's Jacobian and their transposes, as live views of
        # data.J (a fancy-indexed support would copy: taken per substep then, None here)
        self._J_sup = [
            self._J_world[:, sup] if isinstance(sup, slice) else None for sup in self._support
        ]
        self._J_supT = [None if J is None else J.T for J in self._J_sup]
        self._oMi_table = _table(kernels.placements_view(self.data.oMi))
        self._oMf_table = _table(kernels.placements_view(self.data.oMf))
        off = None
        if self.implicit_damping:
            off = "implicit contact damping (numpy path)"
        elif self._oMi_table is None or self._oMf_table is None:
            off = "pinocchio's placements are not laid out contiguously"
        self._compiled_off = off

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        views = ("_oMi_refs", "_J_world", "_M", "_nle", "_J_sup", "_J_supT", "_oMi_table")
        for key in (*views, "_oMf_table"):
            state[key] = None  # views of this object's pinocchio Data: bound again on a copy
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._bind_views()
        self._bind_buffers()

    def _write_spec_row(self, i: int) -> None:
        """Row i of the compiled kernel's pair constants from ``self._specs[i]``."""
        spec = self._specs[i]
        row = self._c_rows[i]
        row[:] = 0.0
        row[0], row[1], row[2] = spec.kind, spec.slot, self._joints[spec.slot]
        row[3:6] = spec.p0
        if spec.p1 is not None:
            row[6:9] = spec.p1
        row[9] = spec.radius
        row[10:13] = spec.normal
        row[13:20] = (spec.offset, spec.stiffness, spec.damping, spec.friction, spec.mu_static,
                      spec.k_tangential, spec.c_tangential)  # fmt: skip
        if spec.rect is not None:
            row[20] = 1.0
            row[21:32] = spec.rect
        surf = spec.surface
        if isinstance(surf, Box):
            row[32:41] = surf.R_world_box.ravel()
            row[41:44] = surf.p_world_box
            row[44:47] = surf.half_extents

    def _dynamics(self, q: NDArray[np.float64], v: NDArray[np.float64]) -> None:
        """Pinocchio's batch of a compiled substep at (q, v): M, b = C q̇ + g, placements, J.

        A WORLD ``crba`` leaves M's upper triangle, the joint placements and the WORLD joint
        Jacobians; ``nonLinearEffects`` b.
        """
        pin.crba(self.model, self.data, q, _WORLD)
        pin.nonLinearEffects(self.model, self.data, q, v)

    def _load_work(self) -> None:
        """Put the current state, its evaluation and its M and b into the compiled work buffer."""
        ev = self._eval
        self._w_q[:] = self._q
        self._w_v[:] = self._v
        self._w_tau_ext[:] = ev.tau_ext
        for arr, anchors in (
            (self._w_anchors, self._anchors),
            (self._w_table[:, 13:17], ev.anchors),
        ):
            for i, anc in enumerate(anchors):
                if anc is None:
                    arr[i] = 0.0
                else:
                    arr[i, 0] = 1.0
                    arr[i, 1:] = anc
        self._dynamics(self._w_q, self._w_v)
        plant_kernels.substep(
            self._c,
            self._J_world,
            self._oMi_table,
            self._M,
            self._nle,
            self._w,
            plant_kernels.STORE,
        )
        self._w_of = ev

    def _evaluate_compiled(
        self,
        q: NDArray[np.float64],
        v: NDArray[np.float64],
        anchors: list[tuple[float, float, float] | None],
        bind: bool = False,
    ) -> _Eval:
        """:meth:`_evaluate` on the compiled kernel (overwrites the work buffer).

        ``bind``: (q, v, anchors) become the state the next compiled period starts from.
        """
        self._w_q[:] = q
        self._w_v[:] = v
        for i, anc in enumerate(anchors):
            self._w_anchors[i] = 0.0 if anc is None else (1.0, *anc)
        self._dynamics(self._w_q, self._w_v)
        mode = plant_kernels.EVAL | plant_kernels.STORE
        plant_kernels.substep(
            self._c, self._J_world, self._oMi_table, self._M, self._nle, self._w, mode
        )
        ev = _TableEval(self._w_tau_ext.copy(), self._w_table.copy(), float(self._w[0]))
        self._w_of = ev if bind else None  # whether the buffer holds the plant's state
        return ev

    def _substeps_compiled(self, tau_full: NDArray[np.float64]) -> None:
        """The control period's physics substeps on the compiled kernel (same laws and scheme).

        Per substep: :meth:`_dynamics` at (q_k, v_k) (pinocchio's M, b, joint placements and
        WORLD Jacobians), then one :func:`wbc.plant.kernels.substep`: the contacts at (q_k, v_k),
        τ_k and v_{k+1} = v_k + h M⁻¹ (τ_k − b) (the forward dynamics ABA computes), q_{k+1}.
        The first substep reuses the evaluation, M and b the last period ended with.
        """
        if self._w_of is not self._eval:
            self._load_work()
        model, data, h = self.model, self.data, self.dt_physics
        K = plant_kernels
        c, w, J, poses, M, nle = (
            self._c,
            self._w,
            self._J_world,
            self._oMi_table,
            self._M,
            self._nle,
        )
        q, v = self._w_q, self._w_v
        self._w_tau_cmd[:] = tau_full
        substep, crba, rnea, world = K.substep, pin.crba, pin.nonLinearEffects, _WORLD
        additive = self._additive
        evaluate = K.COMMIT_EVAL if self._specs else 0
        moving = self.faults is not None and bool(self.faults.surfaces)
        mode = K.ADVANCE  # the first substep: the state's evaluation, M and b are stored
        for sub in range(self.n_substeps):
            if sub:
                crba(model, data, q, world)
                rnea(model, data, q, v)
                mode = evaluate | K.STORE | K.ADVANCE
            if substep(c, J, poses, M, nle, w, mode):
                raise UnstableSimulation(
                    f"the mass matrix is not positive definite after t = {self._t:.4f} s"
                )
            if not additive:
                q[:] = pin.integrate(model, q, h * v)
            if moving:
                self._move_surfaces(self._t + (sub + 1) * h)
        crba(model, data, q, world)
        rnea(model, data, q, v)
        substep(c, J, poses, M, nle, w, evaluate | K.STORE)
        ev = _TableEval(self._w_tau_ext.copy(), self._w_table.copy(), float(w[0]))
        self._anchors_l = None
        self._anchors_tbl = self._w_anchors.copy()
        self._eval = self._w_of = ev

    def _sample_compiled(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """:meth:`_sample` on the compiled sensor kernel: same draws from the generator."""
        ws, slay, t = self._ws, self._slay, self._t
        base = slay["w_base"][0]
        for i, schedule in self._scheduled:
            ws[base + i] = float(schedule(t))
        if self._n_draws:
            ws[slay["w_z"][0] : slay["w_z"][1]] = self._rng.standard_normal(self._n_draws)
        for fid in self._sensor_frames:
            pin.updateFramePlacement(self.model, self.data, fid)
        plant_kernels.sensors(self._cs, self._w_table_flat, self._oMf_table, ws)
        out = ws[slay["w_true"][0] : slay["w_wvar"][1]].copy()  # the outputs, laid end to end
        m, S6 = self._n_draws - self._n_wrench_draws, self._n_wrench_draws
        self._true_reading = out[:m]
        sample = out[m : 2 * m]
        self._variances = out[2 * m : 3 * m]
        wrench = out[3 * m : 3 * m + S6]
        self._wrench_variances = out[3 * m + S6 :].reshape(-1, 6)
        return sample, wrench

    # ----------------------------------------------------------------------------- protocol
    def reset(self, state: PlantState) -> JointReading:
        """Restart from ``state`` (a saved state resumes bit-for-bit) and return the readings.

        Raises:
            InvalidState: if q or v have the wrong shape or are not finite.
        """
        q = np.array(state.q, dtype=np.float64)
        v = np.zeros(self.model.nv) if state.v is None else np.array(state.v, dtype=np.float64)
        if q.shape != (self.model.nq,) or v.shape != (self.model.nv,):
            raise InvalidState(
                f"plant state needs q ({self.model.nq},) and v ({self.model.nv},), "
                f"got {q.shape} and {v.shape}"
            )
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
            raise InvalidState("plant state q or v contains NaN or inf")
        P = len(self.pairs)
        anchors: list[tuple[float, float, float] | None] = [None] * P
        if state.anchors is not None:
            arr = np.asarray(state.anchors, dtype=np.float64)
            active = np.asarray(state.anchor_active, dtype=bool)
            if arr.shape != (P, 3) or active.shape != (P,):
                raise InvalidState(f"plant state anchors need shape ({P}, 3) and ({P},)")
            anchors = [tuple(arr[i].tolist()) if active[i] else None for i in range(P)]
        self._rng = np.random.default_rng(self.seed)
        if state.rng_state is not None:
            self._rng.bit_generator.state = copy.deepcopy(dict(state.rng_state))
        self._t = float(state.t)
        self._tick = int(state.tick)
        self._q, self._v = q, v
        self._anchors = anchors
        if self.faults is not None:
            self.faults.reset()
            self._move_surfaces(self._t)
        fast = kernels.compiled() and self._compiled_off is None
        if fast:
            self._eval = self._evaluate_compiled(q, v, anchors, bind=True)
        else:
            self._eval = self._evaluate(q, v, anchors)
        self._tau_full = np.zeros(self.model.nv)
        m = len(self.sensors.channels)
        # the buffer's columns: the m channel readings, then the latest wrench of every six-axis
        # sensor (6 each, undelayed), so that a saved state resumes the wrenches too
        width = m + 6 * len(self.sensors.wrench_sensors)
        self._variances = self.sensors.variances(self._t, self._eval.speeds)
        self._wrench_variances = self.sensors.wrench_variances(self._t, self._eval.speeds)
        if state.sensor_buffer is None:
            sample, wrench = self._sample_compiled() if fast else self._sample(self._eval, None)
            row = np.concatenate((sample, wrench))
            self._buffer = np.tile(row, (self.sensors.max_delay + 1, 1))
        else:
            self._buffer = np.array(state.sensor_buffer, dtype=np.float64)
            if self._buffer.shape != (self.sensors.max_delay + 1, width):
                raise InvalidState(
                    f"sensor buffer needs shape ({self.sensors.max_delay + 1}, {width}), "
                    f"got {self._buffer.shape}"
                )
        self._corrupt_readings()
        return self.joint_reading()

    def save_state(self) -> PlantState:
        """The full internal state (copies), for :meth:`reset`."""
        P = len(self.pairs)
        anchors = np.zeros((P, 3))
        active = np.zeros(P, dtype=bool)
        for i, anc in enumerate(self._anchors):
            if anc is not None:
                anchors[i] = anc
                active[i] = True
        return PlantState(
            t=self._t,
            q=self._q,
            v=self._v,
            anchors=anchors,
            anchor_active=active,
            rng_state=copy.deepcopy(self._rng.bit_generator.state),
            sensor_buffer=self._buffer,
            tick=self._tick,
        )

    def step(self, tau: NDArray[np.float64]) -> JointReading:
        """Hold ``tau`` [N·m], shape (nu,), for one control period; return encoder readings.

        Raises:
            InvalidState: if ``tau`` has the wrong shape or is not finite.
            UnstableSimulation: if the state becomes non-finite or faster than ``max_velocity``.
        """
        tau = np.asarray(tau, dtype=np.float64)
        if tau.shape != (self.nu,) or not np.isfinite(tau).all():
            raise InvalidState(f"torque must be finite with shape ({self.nu},), got {tau!r}")
        act0 = self._act0
        if act0:
            tau_full = np.zeros(self.model.nv)
            tau_full[act0:] = self.actuation.applied(tau, self._rng)
        else:  # a fresh array already (clipped)
            tau_full = self.actuation.applied(tau, self._rng)
        self._tau_full = tau_full
        fast = kernels.compiled() and self._compiled_off is None
        if fast:
            self._substeps_compiled(tau_full)
            q, v = self._w_q.copy(), self._w_v.copy()
            speed, finite = float(self._w[1]), bool(self._w[2] > 0.0)
        else:
            q, v = self._substeps_python(tau_full)
            speed = float(np.abs(v).max()) if v.size else 0.0
            finite = bool(np.isfinite(q).all())
        if not (speed <= self.max_velocity and finite):  # NaN fails the test
            raise UnstableSimulation(
                f"plant diverged in the period after t = {self._t:.4f} s: |v|max = {speed:.3g} "
                f"(limit {self.max_velocity}); check stiffness × effective mass vs physics_rate"
            )
        self._tick += 1
        self._t = self._t + self._T
        self._q, self._v, ev = q, v, self._eval
        if fast:
            sample, wrench = self._sample_compiled()
            true = self._true_reading
        else:
            true = self.sensors.true_readings(ev.forces)  # kept for true_sensor_readings()
            sample, wrench = self._sample(ev, true)
        self._true_reading, self._truth_of, self._channel_of = true, ev, None
        buffer = self._buffer
        if len(buffer) > 1:
            buffer[:-1] = buffer[1:]
        if wrench.size:
            buffer[-1, : len(sample)] = sample
            buffer[-1, len(sample) :] = wrench
        else:
            buffer[-1] = sample
        self._corrupt_readings()
        return self.joint_reading()

    def _substeps_python(
        self, tau_full: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The control period's physics substeps in Python (the reference path): the final (q, v).

        Leaves the last evaluation in ``self._eval`` and the anchors it used in ``self._anchors``.
        """
        model, data, h = self.model, self.data, self.dt_physics
        act0 = self._act0
        q, v, ev = self._q, self._v, self._eval
        anchors = self._anchors
        friction = self.actuation.friction if self.actuation.has_friction else None
        evaluate, aba, integrate = self._evaluate, pin.aba, pin.integrate
        moving = self.faults is not None and bool(self.faults.surfaces)
        implicit = self.implicit_damping
        for sub in range(self.n_substeps):
            tau_k = tau_full + ev.tau_ext
            if friction is not None:
                if act0:
                    tau_k[act0:] += friction(v[act0:])
                else:
                    tau_k += friction(v)
            if implicit:
                v = v + self._implicit_velocity_step(q, v, tau_k, ev, h)
            else:
                v = v + h * aba(model, data, q, v, tau_k)
            q = integrate(model, q, h * v)
            anchors = ev.anchors  # commit the anchors of this substep
            if moving:
                self._move_surfaces(self._t + (sub + 1) * h)
            ev = evaluate(q, v, anchors)
        self._eval = ev
        self._anchors = anchors  # the anchors ev was evaluated with
        return q, v

    def _corrupt_readings(self) -> None:
        """Apply the sensor faults to this tick's readings (once per control tick)."""
        if self.faults is not None:
            readings = self.sensors.delayed(self._channel_buffer())
            self._faulted = self.faults.corrupt(self._t, readings)

    def _sample(
        self, ev: _Eval, true: NDArray[np.float64] | None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """This tick's noisy channel readings (m,) and flattened six-axis wrenches (6 S,).

        The channel noise is drawn first, as without six-axis sensors, then the wrench noise
        (6 axes per sensor); a channel of a six-axis sensor then reads its sensor's noisy force.
        """
        sensors = self.sensors
        sample, self._variances = sensors.sample(self._t, ev.forces, ev.speeds_l, self._rng, true)
        if not sensors.wrench_sensors:
            return sample, np.zeros(0)
        poses = self._sensor_poses()
        true_w = sensors.true_wrenches(ev.forces, ev.points, poses)
        wrench, self._wrench_variances = sensors.sample_wrench_readings(
            self._t, sample, self._variances, true_w, [R for R, _ in poses], ev.speeds, self._rng
        )
        return sample, wrench.reshape(-1)

    def _sensor_poses(self) -> list[tuple[NDArray[np.float64], NDArray[np.float64]]]:
        """(R_world_sensor, origin [m]) of every six-axis sensor at the current state."""
        poses = []
        for sensor, fid in zip(self.sensors.wrench_sensors, self._wrench_frames, strict=True):
            if isinstance(sensor, EnvironmentForceSensor):  # fixed to the environment, world axes
                poses.append((np.eye(3), np.asarray(sensor.point)))
            else:  # data.oMi holds the last evaluated q
                M = pin.updateFramePlacement(self.model, self.data, fid)
                poses.append((M.rotation.copy(), M.translation.copy()))
        return poses

    def true_wrenches(self) -> NDArray[np.float64]:
        """Noise-free wrench of every six-axis sensor at the current state, shape (S, 6)."""
        ev = self._eval
        return self.sensors.true_wrenches(ev.forces, ev.points, self._sensor_poses())

    def _move_surfaces(self, t: float) -> None:
        """Place the faulted surfaces where the fault schedule has them at ``t`` [s]."""
        faults = self.faults
        if faults is None:
            return
        for i, (_, name) in enumerate(self.pairs):
            if name not in faults.surfaces:
                continue
            (dx, dy, dz), removed = faults.surface_state(name, t)
            spec = self._specs0[i]
            if removed:
                self._specs[i] = spec._replace(kind=_REMOVED)
            else:
                n, rect = spec.normal, spec.rect
                off = spec.offset + n[0] * dx + n[1] * dy + n[2] * dz
                if rect is not None:
                    rect = rect._replace(c0=rect.c0 + dx, c1=rect.c1 + dy, c2=rect.c2 + dz)
                self._specs[i] = spec._replace(offset=off, rect=rect)
            self._write_spec_row(i)

    def true_channel_forces(self) -> NDArray[np.float64]:
        """True normal force of each channel's own pair, n_channelᵀ F_pair [N], shape (m,)."""
        ev = self._eval
        if self._channel_of is not ev:
            forces = ev.forces
            idx = self._channel_pairs
            self._true_channel = np.einsum(
                "ij,ij->i", self.sensors.normals, forces if idx is None else forces[idx]
            )
            self._channel_of = ev
        return self._true_channel.copy()

    def true_sensor_readings(self) -> NDArray[np.float64]:
        """What each channel's sensor sees without noise, bias or delay [N], shape (m,)."""
        ev = self._eval
        if self._truth_of is not ev:
            self._true_reading = self.sensors.true_readings(ev.forces)
            self._truth_of = ev
        return self._true_reading.copy()

    def true_contact_forces(self) -> tuple[ContactForce, ...]:
        """True force of every pair in contact (robot on environment, world axes)."""
        ev = self._eval
        return tuple(
            ContactForce(
                geometry=g,
                surface=s,
                force=np.array(ev.forces_l[i]),
                point=np.array(ev.points_l[i]),
                normal=np.array(ev.normals_l[i]),
                penetration=float(ev.pen_l[i]),
                sliding_speed=float(ev.speeds_l[i]),
                sticking=bool(ev.sticking[i]),
            )
            for i, (g, s) in enumerate(self.pairs)
            if ev.in_contact[i]
        )

    def contact_generalized_force(self) -> NDArray[np.float64]:
        """Generalised force of all contacts on the robot, τ_ext = Σ J_pᵀ F_env [N·m], (nv,)."""
        return np.array(self._eval.tau_ext)

    def contact_point(self, geometry: str, surface: str) -> NDArray[np.float64]:
        """Current contact point of a pair on the robot body [m], world, shape (3,).

        Defined also out of contact (the closest point to the surface).
        """
        return np.array(self._eval.points_l[self.pairs.index((geometry, surface))])

    def synchronized_velocity(self) -> NDArray[np.float64]:
        """Velocity at the current time instant [m/s, rad/s], shape (nv,).

        The integrator is Störmer–Verlet (leapfrog) in kick–drift form: the stored v is the
        staggered velocity v_{k−1/2}; the velocity at t_k is v_{k−1/2} + (h/2) q̈(q_k), which
        this returns (one extra ABA). Controllers may use either (they differ by O(h)).
        """
        tau = self._tau_full + self._eval.tau_ext
        if self.actuation.has_friction:
            tau[self._act0 :] += self.actuation.friction(self._v[self._act0 :])
        a = pin.aba(self.model, self.data, self._q, self._v, tau)
        return self._v + 0.5 * self.dt_physics * a

    def mechanical_energy(self, synchronized: bool = True) -> float:
        """Kinetic + gravity potential + contact spring energy [J] at the current state.

        Args:
            synchronized: use :meth:`synchronized_velocity` (second-order accurate energy) rather
                than the staggered stored velocity (first-order, oscillates by ≈ h ω / 2).
        """
        v = self.synchronized_velocity() if synchronized else self._v
        ke = pin.computeKineticEnergy(self.model, self.data, self._q, v)
        pe = pin.computePotentialEnergy(self.model, self.data, self._q)
        return float(ke + pe + self._eval.spring_energy)
