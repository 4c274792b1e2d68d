"""A second plant on MuJoCo: the same robot, surfaces and sensors, simulated by other people's code.

:class:`MujocoPlant` implements the :class:`wbc.plant.Plant` protocol like the bundled
:class:`wbc.plant.PinocchioPlant`; the rigid-body dynamics, the collisions, the normal contact
force and the integration are MuJoCo's, and by default the friction laws are the scenario's
(``friction_law``):

- **Robot.** MuJoCo's own URDF importer builds the kinematic tree (``mujoco.MjSpec.from_file``);
  a free joint is added at the root of a floating-base robot. The armature of every joint is the
  robot model's (robot.yaml), the joint friction the scenario's (see **Friction**). Joint limits
  are off, as in the bundled plant (the controllers handle limits).
  Link masses and inertias are the URDF's as MuJoCo parses them, times the mass mismatch.
- **Inertias MuJoCo refuses.** MuJoCo requires every body's principal moments to satisfy the
  triangle inequality A + B ≥ C. A URDF may not (the PUMA's link 3: 0.066 + 0.0125 < 0.086). The
  excess δ = C − A − B along the principal axis a is moved out of the body into the armature of a
  fixed tendon with coefficients c = aᵀ J_ω (the body's angular Jacobian in its own frame, projected
  on a), which adds exactly δ cᵀc to the joint-space inertia when c does not depend on q (PUMA:
  a is the joint-3 axis, parallel to joint 2, orthogonal to joint 1, so c = e₂ + e₃). If c varies
  with q the excess cannot be represented and construction fails.
- **Surfaces** are geoms of the world body (planes: MuJoCo planes, infinite for collision; boxes:
  boxes), the robot's contact geometry (spheres, capsules; contact points such as sole corners as
  1 mm spheres touching at the point) geoms of the links, and each simulated (geometry, surface)
  pair an explicit MuJoCo contact pair, so nothing else collides. A capsule touches a plane at
  its end spheres, each a contact of the surface's stiffness, its radius less the smoothing band
  ε of the bundled line contact (which, like the controllers' trackers, starts a capsule's contact
  at −ε when one end touches): where one end touches (the PUMA's forearm on its 5° tilted
  surface) the two plants agree; a capsule lying flat on a surface has twice its stiffness here,
  where the bundled plant smooths it into one point.
- **Contact softness.** MuJoCo's soft contact gives, for a normal row with impedance d and the
  "direct" reference ``solref = (−K, −B)`` (K, B ≥ 0), the force

      f = (K δ + B δ̇ + δ̈) / R,   R = (1 − d)/d · Â,   (K, B scaled by 1/d², 1/d internally)

  with Â MuJoCo's approximation of the contact's inverse effective mass (from ``body_invweight0``,
  a constant of the model). With a constant impedance ``solimp = (d, d, …)`` this is

      f = k δ + c δ̇ + m_a δ̈,   k = K/((1 − d) Â),  c = B/((1 − d) Â),  m_a = d/((1 − d) Â),

  so a surface of stiffness k [N/m] and damping c [N·s/m] is ``solref = (−k (1−d) Â, −c (1−d) Â)``
  and the only departure from a spring–damper is the apparent contact mass m_a, about
  d/(1 − d) = 1 % of the body's effective mass at the default d = 0.01. The static penetration test
  (``tests/test_mujoco.py``) checks f = k δ to 5 %.
- **Friction**, ``friction_law="scenario"`` (the default): MuJoCo's contacts are frictionless
  (condim 1) and the scenario's own laws act as generalised forces (``qfrc_applied``) evaluated
  on MuJoCo's state at every physics step (``mj_step1``, the forces, ``mj_step2``): each
  surface's stiction anchor (spring k_t, damper c_t, sticking up to μ_s f_n, sliding at μ f_n,
  :func:`wbc.plant.contact_model.stiction_friction`) at MuJoCo's contact point with MuJoCo's
  normal force of the step before, and each joint's viscous + tanh Coulomb law
  (:meth:`wbc.plant.actuation.ActuationModel.friction`). These laws are the scenario's property,
  like its stiffness; MuJoCo has no tangential spring to express the first. The anchors are
  part of the saved state.
- **Friction**, ``friction_law="mujoco"``: MuJoCo's Coulomb cone (elliptic, condim 3) solved by
  MuJoCo's no-slip pass, and MuJoCo's joint damping (``dof_damping``) and friction loss. Below
  the cone a contact's slip is cancelled at ``stiction_rate`` (rigid stiction), at the cone it
  slides. The cone has one coefficient; the surface's two are switched on it between ticks
  (:meth:`MujocoPlant._switch_friction`): a contact holds up to μ_s f_n and slides at μ f_n.
  MuJoCo's main solver alone would not do: its soft friction is a damper below the cone, and
  when a sliding contact's slip demand (damping × slip speed) exceeds the cone its regularised
  cone projection raises the normal force above k δ + c δ̇ (by up to 1.4 N on the PUMA's sliding
  tips, 0.3–0.7 N on average, which the controllers' deflection models took for a force error);
  with the no-slip pass on, the main solver's friction rows are made 100 times softer than its
  normal rows (:data:`NOSLIP_IMPRATIO`), so that their force stays inside the cone.
  :meth:`MujocoPlant._set_stiction` gives the friction rows' settings. Rigid stiction passes
  every tangential load fluctuation to the contact, where the bundled spring filters it: on the
  PUMA's static tips the friction then chatters between the μ and μ_s cones.
  A frictionless surface is condim 1 under either law.
- **Sensors** read MuJoCo's contact forces (``mj_contactForce``), summed per pair, through the same
  :class:`wbc.plant.sensors.ForceSensorSuite` (wrist sums, environment sensors, noise schedules,
  sliding noise, bias, delay) and the same :class:`wbc.plant.faults.FaultSchedule` as the bundled
  plant; actuation (torque limits, torque noise) through the same
  :class:`wbc.plant.actuation.ActuationModel`. The random draws come in the bundled plant's order,
  so a seed gives the same noise sequences on both plants.
- **Six-axis sensors** (a wrist sensor with a ``frame``, an environment sensor with a ``point``)
  measure the wrench of the contacts they carry through the suite's own assembly
  (:meth:`~wbc.plant.sensors.ForceSensorSuite.true_wrenches`, the bundled plant's): each pair's
  force at its point plus, because MuJoCo applies every contact's force at its own contact
  position (the middle of the penetration; a capsule lying flat touches at both ends), the couple
  Σ (p_c − p) × F_c of its contacts about the pair's point, so the moment is that of MuJoCo's own
  forces. A wrist sensor frame is a MuJoCo site on the link of its frame, placed at the frame, so
  MuJoCo's kinematics give its pose.

Integration: MuJoCo's semi-implicit Euler at ``1 / physics_rate``, the torque held as
``qfrc_applied`` over ``physics_rate / control_rate`` steps (with MuJoCo's friction: one
``mj_step`` call with ``nstep``).

MuJoCo is an optional dependency (``pip install wbc[mujoco]``); building a :class:`MujocoPlant`
without it raises :class:`MujocoMissing` (a :class:`wbc.errors.ConfigError`) with the install
command.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from wbc.errors import ConfigError, FrameNotFound, InvalidState, UnstableSimulation, WbcError
from wbc.geometry import Capsule, Geometry, Sphere
from wbc.plant.actuation import Actuation, ActuationModel
from wbc.plant.contact_model import stiction_friction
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

__all__ = [
    "FRICTION_LAWS",
    "INSTALL_HINT",
    "NOSLIP_IMPRATIO",
    "MujocoMissing",
    "MujocoPlant",
    "contact_solref",
    "mujoco_available",
    "require_mujoco",
]

#: Radius [m] MuJoCo gets for a contact point (a sphere of radius 0, e.g. a sole corner).
POINT_RADIUS = 1e-3

#: MuJoCo's ``impratio`` (friction-to-normal impedance ratio) with the no-slip pass on: the main
#: solver's friction rows 100 times softer than its normal rows, so that their force stays inside
#: the cone and cannot lift the normal force (the no-slip pass then sets the friction).
NOSLIP_IMPRATIO = 1e-2

#: Who computes friction (contacts and joints): "scenario" — the scenario's own laws (the surfaces'
#: stiction anchor, the joints' viscous + tanh Coulomb law) evaluated on MuJoCo's state at every
#: physics step and applied as generalised forces, MuJoCo's contacts frictionless; "mujoco" —
#: MuJoCo's friction cone (no-slip pass) and MuJoCo's joint damping and friction loss.
FRICTION_LAWS = ("scenario", "mujoco")

#: What to run when MuJoCo is missing.
INSTALL_HINT = "pip install 'wbc[mujoco]'  (or: pip install mujoco)"


class MujocoMissing(ConfigError):
    """The MuJoCo plant was asked for but the ``mujoco`` package is not installed."""


def require_mujoco() -> Any:
    """The ``mujoco`` module, or :class:`MujocoMissing` naming the install command."""
    try:
        import mujoco
    except ImportError:
        raise MujocoMissing(
            f"the MuJoCo plant needs the mujoco package, which is not installed: {INSTALL_HINT}",
            field="plant.engine",
        ) from None
    return mujoco


def contact_solref(
    stiffness: float, damping: float, inv_mass: float, impedance: float
) -> tuple[float, float]:
    """MuJoCo ``solref`` (direct form) of a contact of stiffness k and damping c.

    ``(−k (1 − d) Â, −c (1 − d) Â)``: the mapping of the module docstring, which makes MuJoCo's
    contact force k δ + c δ̇ (+ the small apparent mass d/((1 − d) Â) times δ̈).

    Args:
        stiffness: k [N/m].
        damping: c [N·s/m].
        inv_mass: Â, MuJoCo's inverse effective mass of the contact [1/kg].
        impedance: d, the constant impedance of ``solimp`` (0 < d < 1).
    """
    scale = (1.0 - impedance) * inv_mass
    return -stiffness * scale, -damping * scale


@dataclass(frozen=True)
class _PairIndex:
    """One simulated (geometry, surface) pair as MuJoCo ids."""

    robot_geom: int
    surface_geom: int
    body: int
    pair: int  # MuJoCo's pair id
    friction: float  # kinetic μ
    mu_static: float  # static μ_s ≥ μ
    c_tangential: float  # the surface's tangential damping c_t [N·s/m]
    plane_normal: tuple[float, float, float] | None


def _site(sensor: WristForceSensor) -> str:
    """Name of the MuJoCo site at a six-axis wrist sensor's frame."""
    return f"{sensor.name}/frame"


def _quat_z_to(normal: NDArray[np.float64], axis_u: NDArray[np.float64]) -> NDArray[np.float64]:
    """Quaternion (w, x, y, z) of the frame (u, n × u, n): its z axis on ``normal``."""
    R = np.column_stack([axis_u, np.cross(normal, axis_u), normal])
    q = pin.Quaternion(R)
    return np.array([q.w, q.x, q.y, q.z])


def _body_inertia(full: Sequence[float]) -> NDArray[np.float64]:
    """3×3 inertia from MuJoCo's (ixx, iyy, izz, ixy, ixz, iyz)."""
    ixx, iyy, izz, ixy, ixz, iyz = (float(x) for x in full)
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


class MujocoPlant(SensorReadings):
    """The robot in its environment on MuJoCo; implements :class:`wbc.plant.Plant`.

    Args:
        robot: the plant's robot (a :class:`wbc.model.RobotModel`): its pinocchio model gives the
            armature, the frames the contact geometry hangs on and the joint order of q and v;
            the bodies come from ``urdf`` through MuJoCo's importer.
        urdf: the robot's URDF; ``None`` looks it up in ``robots/<robot.name>/robot.yaml``.
        geometries, surfaces, pairs, channels, sensors, actuation, encoders, torque_limits,
        physics_rate, control_rate, seed, max_velocity, faults: as for
            :class:`wbc.plant.PinocchioPlant`. Bounded planes are not supported (MuJoCo planes
            are infinite for collision).
        mass_scale: factor on every link mass and inertia (model mismatch).
        mass_scale_per_joint: further factors by joint name.
        impedance: the constant MuJoCo impedance d of every contact (0 < d < 1); small d keeps
            the apparent contact mass small (module docstring).
        stiction_damping: with the no-slip pass off: viscous coefficient of the friction rows
            below the cone [N·s/m] per contact; ``None`` derives it from each surface
            (:meth:`_set_stiction`). Either way it is capped at every :meth:`reset` for MuJoCo's
            stability.
        solver_tolerance: MuJoCo's solver tolerance.
        noslip_iterations: iterations of MuJoCo's no-slip pass (0: off). On (the default), the
            friction of every contact is the no-slip pass's: Coulomb sliding at μ f_n on the
            main solver's normal forces and stiction that cancels a contact's slip at
            ``stiction_rate``; the main solver's friction rows are made 1/:data:`NOSLIP_IMPRATIO`
            times softer than its normal rows so that they stay inside the cone and leave the
            normal force k δ + c δ̇ (module docstring). Off: MuJoCo's soft friction alone, a
            damper below the cone (``stiction_damping``), which lifts the normal force of a
            sliding contact.
        stiction_rate: with the no-slip pass on: the rate [1/s] at which a sticking contact's
            slip velocity is cancelled (it decays by 1 − h·rate per physics step h); ``None``:
            0.5 / h. Must satisfy 0 < h·rate ≤ 1.
        friction_law: who computes friction, one of :data:`FRICTION_LAWS` (module docstring).
            With "scenario" MuJoCo solves no friction rows: ``noslip_iterations``,
            ``stiction_rate`` and ``stiction_damping`` are unused.
    """

    def __init__(
        self,
        robot: Any,
        *,
        urdf: str | Path | None = None,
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
        faults: FaultSchedule | None = None,
        mass_scale: float = 1.0,
        mass_scale_per_joint: Mapping[str, float] | None = None,
        impedance: float = 0.01,
        stiction_damping: float | None = None,
        solver_tolerance: float = 1e-10,
        noslip_iterations: int = 10,
        stiction_rate: float | None = None,
        friction_law: str = "scenario",
    ) -> None:
        self._mj = require_mujoco()
        self.robot = robot
        self.model = pin.Model(robot.model)  # joint order and frames only: no dynamics from it
        self.floating = bool(robot.floating_base)
        self._act0 = 6 if self.floating else 0
        self.nu = self.model.nv - self._act0
        if not (physics_rate > 0.0 and control_rate > 0.0):
            raise ConfigError("physics_rate and control_rate must be > 0 [Hz]")
        ratio = physics_rate / control_rate
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ConfigError(
                f"physics_rate / control_rate must be an integer ≥ 1, got {ratio}",
                field="physics_rate",
            )
        if not 0.0 < impedance < 1.0:
            raise ConfigError(f"impedance must be in (0, 1), got {impedance}", field="impedance")
        if not mass_scale > 0.0:
            raise ConfigError(f"mass scale must be > 0, got {mass_scale}", field="mass_scale")
        self.n_substeps = round(ratio)
        self.dt_physics = 1.0 / physics_rate
        self._T = 1.0 / control_rate
        self.seed = int(seed)
        self.max_velocity = float(max_velocity)
        self.impedance = float(impedance)
        self.line_contact_band = 5.0e-4  # the estimators' smoothing (the bundled plant's default)

        self.geometries = {g.name: g for g in geometries}
        if len(self.geometries) != len(geometries):
            raise ConfigError("geometry names must be unique")
        self.surfaces = {s.name: s for s in surfaces}
        if len(self.surfaces) != len(surfaces):
            raise ConfigError("surface names must be unique")
        for surf in surfaces:
            if isinstance(surf, Plane) and surf.bounded:
                raise ConfigError(
                    f"surface '{surf.name}': the MuJoCo plant has no bounded planes (MuJoCo planes "
                    "are infinite for collision); use a Box",
                    field="bounded",
                )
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
        self.faults = faults if faults else None
        if self.faults is not None:
            for name in self.faults.surfaces:
                if not isinstance(self.surfaces.get(name), Plane):
                    raise ConfigError(f"surface '{name}': only planes can move or be removed")

        plane_normals = {s.name: s.normal for s in surfaces if isinstance(s, Plane)}
        self.sensors = ForceSensorSuite(channels, sensors, self.pairs, plane_normals)
        limits = np.full(self.nu, np.inf) if torque_limits is None else np.asarray(torque_limits)
        self.actuation = ActuationModel(actuation or Actuation(), self.nu, limits)
        self.encoders = encoders or JointEncoders()

        if friction_law not in FRICTION_LAWS:
            raise ConfigError(
                f"friction_law must be one of {', '.join(FRICTION_LAWS)}, got {friction_law!r}",
                field="friction_law",
            )
        self.friction_law = friction_law
        self._law = friction_law == "scenario"
        if self._law:
            noslip_iterations = 0  # MuJoCo has no friction rows left to solve
        self.tendon_excess: dict[str, float] = {}  # body → inertia moved to a tendon [kg·m²]
        self.mj_model = self._build(
            urdf, mass_scale, mass_scale_per_joint or {}, actuation or Actuation()
        )
        self._wrench_sites = [  # per six-axis sensor: the site of its frame, or None (fixed)
            None
            if isinstance(sensor, EnvironmentForceSensor)
            else self._mj.mj_name2id(self.mj_model, self._mj.mjtObj.mjOBJ_SITE, _site(sensor))
            for sensor in self.sensors.wrench_sensors
        ]
        if noslip_iterations < 0:
            raise ConfigError(
                f"noslip_iterations must be ≥ 0, got {noslip_iterations}", field="noslip_iterations"
            )
        if stiction_rate is None:
            stiction_rate = 0.5 / self.dt_physics
        if not 0.0 < stiction_rate * self.dt_physics <= 1.0:
            raise ConfigError(
                f"stiction_rate must be in (0, 1/h] = (0, {1.0 / self.dt_physics:g}] [1/s], "
                f"got {stiction_rate}",
                field="stiction_rate",
            )
        self.noslip = noslip_iterations > 0
        self.stiction_rate = float(stiction_rate)
        self._set_contact_parameters(stiction_damping, solver_tolerance)
        self.mj_model.opt.noslip_iterations = int(noslip_iterations)
        self.mj_model.opt.impratio = NOSLIP_IMPRATIO if self.noslip else 1.0
        self.mj_data = self._mj.MjData(self.mj_model)
        self._index_joints()
        self._rng = np.random.default_rng(self.seed)
        self._geom_pos0 = self.mj_model.geom_pos.copy()
        self._force6 = np.zeros(6)
        self._vel6 = np.zeros(6)
        self._jac = np.zeros((3, self.mj_model.nv))
        P = len(self.pairs)
        self._anchors = np.zeros((P, 3))  # the stiction anchors of the scenario's friction law
        self._anchor_active = np.zeros(P, dtype=bool)
        self._friction_now = np.zeros((P, 3))  # its force at the current state (env on robot)
        self._friction_point = np.zeros((P, 3))
        self._fn_last = np.zeros(P)
        self.reset(PlantState.initial(pin.neutral(self.model)))

    # ----------------------------------------------------------------------------- construction
    @classmethod
    def from_robot(cls, robot: Any, **kwargs: Any) -> MujocoPlant:
        """Build from a :class:`wbc.model.RobotModel` (torque limits default to the robot's)."""
        kwargs.setdefault("torque_limits", getattr(robot, "torque_limits", None))
        return cls(robot, **kwargs)

    def _urdf_path(self, urdf: str | Path | None) -> Path:
        if urdf is not None:
            return Path(urdf)
        from wbc import robots

        spec, folder = robots.read_robot_yaml(self.robot.name)
        path, _ = robots.resolve_urdf(spec, folder)
        return path

    def _build(
        self,
        urdf: str | Path | None,
        mass_scale: float,
        per_joint: Mapping[str, float],
        actuation: Actuation,
    ) -> Any:
        """The MjModel: URDF bodies, free joint, armature, friction, contact geoms, pairs."""
        mj = self._mj
        path = self._urdf_path(urdf)
        spec = mj.MjSpec.from_file(str(path))
        # the importer dropped the URDF's visuals; keep our geoms (contype 0, like visuals)
        spec.compiler.discardvisual = False
        spec.compiler.inertiafromgeom = mj.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
        for g in list(spec.geoms):  # the URDF's collision geometry: only our pairs collide
            spec.delete(g)
        for mesh in list(spec.meshes):
            spec.delete(mesh)
        spec.option.timestep = self.dt_physics
        spec.option.gravity = np.asarray(self.model.gravity.linear, dtype=float)
        spec.option.cone = mj.mjtCone.mjCONE_ELLIPTIC
        spec.option.impratio = 1.0
        spec.option.solver = mj.mjtSolver.mjSOL_NEWTON
        spec.option.iterations = 100
        spec.option.enableflags |= int(mj.mjtEnableBit.mjENBL_ENERGY)
        model = self.model
        joints = {j.name: j for j in spec.joints}
        bodies_of_joint = {}
        for b in spec.bodies:
            for j in b.joints:
                bodies_of_joint[j.name] = b
        if self.floating:
            # the free flyer carries the URDF's root link: the first body frame on joint 1
            root_link = next(
                f.name for f in model.frames if f.type == pin.FrameType.BODY and f.parentJoint == 1
            )
            body = spec.body(root_link)
            if body is None:
                raise ConfigError(f"root link '{root_link}' not found in {path}")
            body.add_freejoint(name="root_free")
            bodies_of_joint[model.names[1]] = body
        # joint settings by pinocchio joint: armature, friction, no limits
        fric = ActuationModel(actuation, self.nu, np.full(self.nu, np.inf))
        for jid in range(1 + (1 if self.floating else 0), model.njoints):
            name = model.names[jid]
            if name not in joints:
                raise ConfigError(
                    f"joint '{name}' of the robot model is not in MuJoCo's import of {path.name}; "
                    f"MuJoCo joints: {', '.join(joints)}"
                )
            if model.joints[jid].nv != 1:
                raise ConfigError(f"joint '{name}': the MuJoCo plant supports 1-dof joints only")
            j = joints[name]
            iv = model.joints[jid].idx_v
            j.armature = float(model.armature[iv])
            j.limited = mj.mjtLimited.mjLIMITED_FALSE
            a = iv - self._act0
            if self._law:  # the actuation model's law, applied at every physics step
                j.damping = [0.0, 0.0, 0.0]
                j.frictionloss = 0.0
            else:
                j.damping = [0.0 if fric.viscous is None else float(fric.viscous[a]), 0.0, 0.0]
                j.frictionloss = 0.0 if fric.coulomb is None else float(fric.coulomb[a])
        # masses: the URDF's, scaled
        factors: dict[str, float] = {}
        for name, f in per_joint.items():
            if name not in joints:
                raise FrameNotFound(name, model.name, list(model.names), kind="joint")
            factors[bodies_of_joint[name].name] = float(f)
        for b in spec.bodies:
            if b.name == "world" or not b.explicitinertial:
                continue
            scale = mass_scale * factors.get(b.name, 1.0)
            # MuJoCo refuses a moving body of zero mass (PUMA link 1 is a pure rotor inertia):
            # 1 µg at its origin changes no force by more than 1e-8 N
            b.mass = max(b.mass * scale, 1e-9)
            b.fullinertia = np.asarray(b.fullinertia) * scale
        # contact geometry on the links, surfaces in the world
        for g in self.geometries.values():
            if not model.existFrame(g.frame):
                raise FrameNotFound(g.frame, model.name, [f.name for f in model.frames])
            frame = model.frames[model.getFrameId(g.frame)]
            body = bodies_of_joint.get(model.names[frame.parentJoint])
            if body is None:
                raise ConfigError(f"geometry '{g.name}': frame '{g.frame}' is on no moving link")
            M = frame.placement
            geom = body.add_geom(name=g.name, contype=0, conaffinity=0, mass=0.0)
            if isinstance(g, Sphere) and g.radius < POINT_RADIUS:
                # a contact point (a sole corner): MuJoCo needs a radius, so a sphere of
                # POINT_RADIUS whose lowest point along the frame's z (the sole normal) is it
                geom.type = mj.mjtGeom.mjGEOM_SPHERE
                geom.size = [POINT_RADIUS, 0.0, 0.0]
                geom.pos = M.act(g.center + np.array([0.0, 0.0, POINT_RADIUS]))
            elif isinstance(g, Sphere):
                geom.type = mj.mjtGeom.mjGEOM_SPHERE
                geom.size = [g.radius, 0.0, 0.0]
                geom.pos = M.act(g.center)
            elif isinstance(g, Capsule):
                # the bundled line contact, and the controllers' contact trackers, start a
                # capsule's contact at distance −ε (the smoothing band) when one end touches:
                # the same capsule here is ε thinner
                geom.type = mj.mjtGeom.mjGEOM_CAPSULE
                geom.size = [max(g.radius - self.line_contact_band, POINT_RADIUS), 0.0, 0.0]
                geom.fromto = np.concatenate([M.act(g.p0), M.act(g.p1)])
            else:
                raise ConfigError(f"unknown geometry type {type(g).__name__}")
        for sensor in self.sensors.wrench_sensors:  # a site at every six-axis wrist frame
            if isinstance(sensor, EnvironmentForceSensor):
                continue
            if sensor.frame is None or not model.existFrame(sensor.frame):
                raise FrameNotFound(str(sensor.frame), model.name, [f.name for f in model.frames])
            frame = model.frames[model.getFrameId(sensor.frame)]
            body = bodies_of_joint.get(model.names[frame.parentJoint])
            if body is None:
                raise ConfigError(
                    f"sensor '{sensor.name}': frame '{sensor.frame}' is on no moving link"
                )
            quat = pin.Quaternion(frame.placement.rotation)
            body.add_site(
                name=_site(sensor),
                pos=frame.placement.translation,
                quat=[quat.w, quat.x, quat.y, quat.z],
            )
        for s in self.surfaces.values():
            geom = spec.worldbody.add_geom(name=s.name, contype=0, conaffinity=0)
            if isinstance(s, Plane):
                u, _ = s.axes
                geom.type = mj.mjtGeom.mjGEOM_PLANE
                geom.size = [0.5 * s.size[0], 0.5 * s.size[1], 0.01]
                geom.pos = s.point
                geom.quat = _quat_z_to(s.normal, u)
            elif isinstance(s, Box):
                q = pin.Quaternion(np.asarray(s.R_world_box))
                geom.type = mj.mjtGeom.mjGEOM_BOX
                geom.size = np.asarray(s.half_extents)
                geom.pos = s.p_world_box
                geom.quat = [q.w, q.x, q.y, q.z]
            else:
                raise ConfigError(f"unknown surface type {type(s).__name__}")
        for g, s_name in self.pairs:
            surf = self.surfaces[s_name]
            spec.add_pair(
                name=f"{g}/{s_name}",
                geomname1=s_name,
                geomname2=g,
                condim=3 if surf.friction > 0.0 and not self._law else 1,
                friction=[surf.friction, surf.friction, 0.0, 0.0, 0.0],
            )
        self._move_excess_inertia(spec, bodies_of_joint)
        try:
            return spec.compile()
        except ValueError as exc:
            raise ConfigError(f"MuJoCo refused the model built from {path}: {exc}") from None

    def _move_excess_inertia(self, spec: Any, bodies_of_joint: Mapping[str, Any]) -> None:
        """Inertias violating A + B ≥ C: the excess to a fixed tendon's armature (docstring)."""
        model = self.model
        data = model.createData()
        ones = np.ones(model.nq)
        body_joint = {b.name: name for name, b in bodies_of_joint.items()}
        for b in spec.bodies:
            if b.name not in body_joint or not b.explicitinertial:
                continue
            inertia = _body_inertia(b.fullinertia)
            lam, vec = np.linalg.eigh(inertia)
            excess = lam[2] - lam[0] - lam[1]
            if excess <= 0.0:
                continue
            excess += 1e-9 * max(lam[2], 1e-12)  # strictly inside the allowed set
            a = vec[:, 2]
            b.fullinertia = _inertia_to_full(inertia - excess * np.outer(a, a))
            jid = model.getJointId(body_joint[b.name])
            samples = []
            for _ in range(4):
                q = pin.randomConfiguration(model, -np.pi * ones, np.pi * ones)
                if self.floating:
                    q[3:7] = pin.Quaternion(pin.SE3.Random().rotation).coeffs()
                pin.computeJointJacobians(model, data, q)
                J = pin.getJointJacobian(model, data, jid, pin.ReferenceFrame.LOCAL)
                samples.append(a @ J[3:])
            coef = samples[0]
            if any(np.abs(c - coef).max() > 1e-9 for c in samples[1:]):
                raise ConfigError(
                    f"link '{b.name}': its inertia violates MuJoCo's triangle inequality by "
                    f"{excess:.3g} kg·m² along an axis whose angular Jacobian depends on q; "
                    "MuJoCo cannot represent this link (fix the URDF's inertia)"
                )
            tendon = spec.add_tendon(name=f"{b.name}_excess_inertia", armature=float(excess))
            for jj in range(1, model.njoints):
                iv = model.joints[jj].idx_v
                if model.joints[jj].nv == 1 and abs(coef[iv]) > 1e-12:
                    tendon.wrap_joint(model.names[jj], float(coef[iv]))
            self.tendon_excess[b.name] = float(excess)

    def _set_contact_parameters(self, stiction_damping: float | None, tolerance: float) -> None:
        """Contact softness (solref, solimp) of every pair from its surface (module docstring)."""
        m = self.mj_model
        mj = self._mj
        m.opt.tolerance = tolerance
        self._stiction_given = stiction_damping
        d = self.impedance
        self._pair_index: list[_PairIndex] = []
        self.contact_inv_mass = np.zeros(len(self.pairs))
        for i, (g, s) in enumerate(self.pairs):
            surf = self.surfaces[s]
            gid = mj.mj_name2id(m, mj.mjtObj.mjOBJ_GEOM, g)
            sid = mj.mj_name2id(m, mj.mjtObj.mjOBJ_GEOM, s)
            body = int(m.geom_bodyid[gid])
            inv_mass = float(m.body_invweight0[body, 0])
            self.contact_inv_mass[i] = inv_mass
            # a capsule touches a plane at its end spheres, each with the surface's k and c: a
            # tilted capsule (one end in contact) has the bundled line contact's k, one lying
            # flat on the surface 2 k (the bundled plant smooths it into one point: k)
            pid = mj.mj_name2id(m, mj.mjtObj.mjOBJ_PAIR, f"{g}/{s}")  # MuJoCo sorts the pairs
            m.pair_solref[pid] = contact_solref(surf.stiffness, surf.damping, inv_mass, d)
            m.pair_solimp[pid] = [d, d, 1e-3, 0.5, 2.0]
            n = surf.normal if isinstance(surf, Plane) else None
            normal = None if n is None else (float(n[0]), float(n[1]), float(n[2]))
            self._pair_index.append(
                _PairIndex(
                    gid,
                    sid,
                    body,
                    pid,
                    float(surf.friction),
                    float(surf.mu_static),
                    float(surf.c_tangential),
                    normal,
                )
            )
        # the cone coefficient of every pair now: μ_s while it sticks, μ while it slides
        self._mu = np.array([p.mu_static for p in self._pair_index])
        self._pair_of_geoms = {}
        self._pair_lut = np.full((m.ngeom, m.ngeom), -1, dtype=np.intp)  # geoms → pair
        self._robot_geom = np.array([p.robot_geom for p in self._pair_index], dtype=np.intp)
        for i, p in enumerate(self._pair_index):
            self._pair_of_geoms[(p.surface_geom, p.robot_geom)] = i
            self._pair_of_geoms[(p.robot_geom, p.surface_geom)] = i
            self._pair_lut[p.surface_geom, p.robot_geom] = i
            self._pair_lut[p.robot_geom, p.surface_geom] = i

    def _index_joints(self) -> None:
        """Maps between pinocchio's (q, v) and MuJoCo's (qpos, qvel)."""
        m, model, mj = self.mj_model, self.model, self._mj
        q_pin, q_mj, v_pin, v_mj = [], [], [], []
        for jid in range(1 + (1 if self.floating else 0), model.njoints):
            j = mj.mj_name2id(m, mj.mjtObj.mjOBJ_JOINT, model.names[jid])
            q_pin.append(model.joints[jid].idx_q)
            q_mj.append(int(m.jnt_qposadr[j]))
            v_pin.append(model.joints[jid].idx_v)
            v_mj.append(int(m.jnt_dofadr[j]))
        self._q_pin, self._q_mj = np.array(q_pin, dtype=np.intp), np.array(q_mj, dtype=np.intp)
        self._v_pin, self._v_mj = np.array(v_pin, dtype=np.intp), np.array(v_mj, dtype=np.intp)
        # actuated torques in MuJoCo's dof order
        self._tau_mj = np.array(v_mj, dtype=np.intp)
        self._tau_src = np.array(v_pin, dtype=np.intp) - self._act0
        if self.floating:
            j = mj.mj_name2id(m, mj.mjtObj.mjOBJ_JOINT, "root_free")
            self._free_q = int(m.jnt_qposadr[j])
            self._free_v = int(m.jnt_dofadr[j])
        if m.nv != model.nv:
            raise ConfigError(f"MuJoCo model has nv = {m.nv}, the robot model {model.nv}")

    # ----------------------------------------------------------------------------- state maps
    def _to_mujoco(self, q: NDArray[np.float64], v: NDArray[np.float64]) -> None:
        d = self.mj_data
        d.qpos[self._q_mj] = q[self._q_pin]
        d.qvel[self._v_mj] = v[self._v_pin]
        if self.floating:
            a, b = self._free_q, self._free_v
            x, y, z, w = q[3:7] / np.linalg.norm(q[3:7])
            d.qpos[a : a + 3] = q[:3]
            d.qpos[a + 3 : a + 7] = (w, x, y, z)
            R = pin.Quaternion(w, x, y, z).toRotationMatrix()
            d.qvel[b : b + 3] = R @ v[:3]  # pinocchio: local linear velocity; MuJoCo: world
            d.qvel[b + 3 : b + 6] = v[3:6]  # both: angular velocity in the base frame

    def _from_mujoco(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        d, model = self.mj_data, self.model
        q = np.zeros(model.nq)
        v = np.zeros(model.nv)
        q[self._q_pin] = d.qpos[self._q_mj]
        v[self._v_pin] = d.qvel[self._v_mj]
        if self.floating:
            a, b = self._free_q, self._free_v
            w, x, y, z = d.qpos[a + 3 : a + 7]
            q[:3] = d.qpos[a : a + 3]
            q[3:7] = (x, y, z, w)
            R = pin.Quaternion(w, x, y, z).toRotationMatrix()
            v[:3] = R.T @ d.qvel[b : b + 3]
            v[3:6] = d.qvel[b + 3 : b + 6]
        return q, v

    # ----------------------------------------------------------------------------- contacts
    def _contacts(self) -> None:
        """Per-pair forces, points, normals, penetrations and speeds from MuJoCo's contacts."""
        mj, m, d = self._mj, self.mj_model, self.mj_data
        P = len(self.pairs)
        forces = np.zeros((P, 3))  # robot on environment, world [N]
        points = np.zeros((P, 3))
        weights = np.zeros(P)
        normals = np.zeros((P, 3))
        pen = np.zeros(P)
        count = np.zeros(P, dtype=int)
        moments = np.zeros((P, 3))  # Σ x_c × F_c over a pair's contacts, about the world origin
        f6 = self._force6
        for k in range(d.ncon):
            con = d.contact[k]
            i = self._pair_of_geoms.get((int(con.geom1), int(con.geom2)))
            if i is None:
                continue
            mj.mj_contactForce(m, d, k, f6)
            frame = con.frame.reshape(3, 3)  # rows: normal (geom1 → geom2), tangents
            F_on_2 = frame.T @ f6[:3]  # force of geom1 on geom2, world
            n = frame[0].copy()
            robot_is_2 = int(con.geom2) == self._pair_index[i].robot_geom
            if not robot_is_2:
                n = -n
            F_on_robot = F_on_2 if robot_is_2 else -F_on_2
            forces[i] -= F_on_robot
            moments[i] -= np.cross(con.pos, F_on_robot)  # MuJoCo applies it at con.pos
            p = np.asarray(con.pos) + 0.5 * float(con.dist) * n  # on the robot's surface
            w = max(float(f6[0]), 0.0) + 1e-12
            points[i] += w * p
            weights[i] += w
            normals[i] += n
            pen[i] = max(pen[i], -float(con.dist))
            count[i] += 1
        speeds = np.zeros(P)
        normal_forces = np.zeros(P)
        sticking = [False] * P
        v6 = self._vel6
        for i, idx in enumerate(self._pair_index):
            if count[i] == 0:
                normals[i] = idx.plane_normal if idx.plane_normal is not None else (0, 0, 1)
                points[i] = d.geom_xpos[idx.robot_geom]
                continue
            points[i] /= weights[i]
            n = (
                np.array(idx.plane_normal)
                if idx.plane_normal is not None
                else normals[i] / np.linalg.norm(normals[i])
            )
            normals[i] = n
            mj.mj_objectVelocity(m, d, mj.mjtObj.mjOBJ_GEOM, idx.robot_geom, v6, 0)
            vp = v6[3:] + np.cross(v6[:3], points[i] - d.geom_xpos[idx.robot_geom])
            vt = vp - (n @ vp) * n
            speeds[i] = float(np.linalg.norm(vt))
            if self._law:
                if idx.friction > 0.0:
                    F_t, sticking[i] = self._stiction(i, points[i], n, vp, -float(n @ forces[i]))
                    self._friction_now[i] = F_t
                    self._friction_point[i] = points[i]
                    forces[i] -= F_t  # F_t: environment on robot
                    moments[i] -= np.cross(points[i], F_t)
                    if sticking[i]:
                        speeds[i] = 0.0
                continue
            if idx.friction > 0.0:
                Fn = -float(n @ forces[i])
                normal_forces[i] = Fn
                Ft = float(np.linalg.norm(forces[i] + Fn * n))
                sticking[i] = Ft < 0.999 * self._mu[i] * Fn
                if sticking[i]:
                    speeds[i] = 0.0  # as in the bundled plant: no roughness noise while stuck
        if self._law:
            self._release_anchors(count > 0)
            self._fn_last = -np.einsum("ij,ij->i", forces, normals)
        else:
            self._switch_friction(sticking, count > 0, speeds, normal_forces)
        self._forces, self._points, self._normals = forces, points, normals
        self._pen, self._speeds, self._in_contact = pen, speeds, count > 0
        self._sticking = sticking
        # the couple of each pair's contact forces about its point (the six-axis moments)
        self._couples = moments - np.cross(points, forces)

    def _stiction(
        self,
        i: int,
        p: NDArray[np.float64],
        n: NDArray[np.float64],
        vp: NDArray[np.float64],
        f_n: float,
    ) -> tuple[NDArray[np.float64], bool]:
        """The scenario's friction of pair i (environment on robot, world [N]), and if it sticks.

        The bundled plant's stiction-anchor law (:func:`wbc.plant.contact_model.stiction_friction`)
        on MuJoCo's contact point ``p``, normal ``n``, the point's velocity ``vp`` and MuJoCo's
        normal force ``f_n``; a pair touching without an anchor drops one at ``p``. Commits the
        (possibly dragged) anchor.
        """
        idx = self._pair_index[i]
        surf = self.surfaces[self.pairs[i][1]]
        if not self._anchor_active[i]:
            self._anchors[i] = p
            self._anchor_active[i] = True
        e = p - self._anchors[i]
        e_t = e - (n @ e) * n
        v_t = vp - (n @ vp) * n
        F_t, e_new, stuck = stiction_friction(
            e_t, v_t, max(f_n, 0.0), surf.k_tangential, surf.c_tangential,
            idx.friction, idx.mu_static,
        )  # fmt: skip
        self._anchors[i] = p - e_new
        return F_t, stuck

    def _release_anchors(self, touching: NDArray[np.bool_]) -> None:
        """Pairs out of contact lose their anchor (the next contact drops a new one)."""
        self._anchor_active &= touching
        self._friction_now[~touching] = 0.0

    def _substep_friction(self) -> NDArray[np.float64]:
        """Generalised force [MuJoCo dof order] of the scenario's friction at the current step.

        After ``mj_step1`` (kinematics and collisions of this physics step): each touching
        pair's point and normal from MuJoCo's contacts, its normal force from the previous
        constraint solve, the joints' friction law at the current velocity.
        """
        mj, m, d = self._mj, self.mj_model, self.mj_data
        tau = np.zeros(m.nv)
        if self.actuation.has_friction:
            v_act = d.qvel[self._tau_mj]
            tau[self._tau_mj] = self.actuation.friction(v_act)
        P = len(self.pairs)
        depth = np.zeros(P)
        points = np.zeros((P, 3))
        normals = np.zeros((P, 3))
        if d.ncon:  # the deepest contact of each pair (MuJoCo's contact arrays, vectorised)
            c = d.contact
            pair = self._pair_lut[c.geom1, c.geom2]
            dist = np.asarray(c.dist)
            n_all = (
                np.asarray(c.frame)[:, :3]
                * np.where(c.geom2 == self._robot_geom[pair], 1.0, -1.0)[:, None]
            )
            p_all = np.asarray(c.pos) + 0.5 * dist[:, None] * n_all
            for k in np.flatnonzero(pair >= 0):
                i = pair[k]
                if -dist[k] > depth[i]:
                    depth[i] = -dist[k]
                    points[i] = p_all[k]
                    normals[i] = n_all[k]
        touching = depth > 0.0
        v6, jac = self._vel6, self._jac
        for i, idx in enumerate(self._pair_index):
            if idx.friction <= 0.0 or not touching[i]:
                continue
            n = np.array(idx.plane_normal) if idx.plane_normal is not None else normals[i]
            mj.mj_objectVelocity(m, d, mj.mjtObj.mjOBJ_GEOM, idx.robot_geom, v6, 0)
            w, r = v6[:3], points[i] - d.geom_xpos[idx.robot_geom]
            wxr = (w[1] * r[2] - w[2] * r[1], w[2] * r[0] - w[0] * r[2], w[0] * r[1] - w[1] * r[0])
            vp = v6[3:] + np.array(wxr)
            F_t, _ = self._stiction(i, points[i], n, vp, float(self._fn_last[i]))
            mj.mj_jac(m, d, jac, None, points[i], idx.body)
            tau += jac.T @ F_t
        self._release_anchors(touching)
        return tau

    def _read_normal_forces(self) -> None:
        """Each pair's normal force from the constraint solve just done (frictionless rows)."""
        d = self.mj_data
        fn = np.zeros(len(self.pairs))
        if d.ncon:
            c = d.contact
            pair = self._pair_lut[c.geom1, c.geom2]
            address = np.asarray(c.efc_address)
            ok = (pair >= 0) & (address >= 0)
            np.add.at(fn, pair[ok], d.efc_force[address[ok]])
        self._fn_last = fn

    def _switch_friction(
        self,
        sticking: Sequence[bool],
        touching: NDArray[np.bool_],
        speeds: NDArray[np.float64],
        normal_forces: NDArray[np.float64],
    ) -> None:
        """The bundled plant's static and kinetic coefficients on MuJoCo's one-μ cone.

        The bundled stiction law sticks while its spring-damper force |k_t e + c_t v| stays
        within μ_s f_n; sliding drags its anchor so that the spring carries μ f_n, so it sticks
        again as soon as c_t |v| ≤ (μ_s − μ) f_n. Here a pair sticks under a cone of μ_s; from
        the tick its friction reaches that cone it slides under a cone of μ, until its slip
        speed falls to v_s = (μ_s − μ) f_n / c_t (any speed when c_t = 0) or its friction falls
        inside the cone; then it sticks under μ_s again. A pair out of contact starts its next
        contact sticking. The coefficient is switched between control ticks, from the contact
        state at the end of each tick.
        """
        m = self.mj_model
        for i, idx in enumerate(self._pair_index):
            if idx.friction <= 0.0:
                continue
            if not touching[i] or sticking[i]:
                mu = idx.mu_static
            elif self._mu[i] == idx.mu_static:  # reached the static cone: slides
                mu = idx.friction
            else:  # sliding: sticks again once slow enough
                margin = (idx.mu_static - idx.friction) * normal_forces[i]
                slow = idx.c_tangential * speeds[i] <= margin
                mu = idx.mu_static if slow else idx.friction
            if mu != self._mu[i]:
                self._mu[i] = mu
                m.pair_friction[idx.pair, :2] = mu

    def _set_stiction(self) -> None:
        """Friction rows of every pair with friction: their ``solreffriction``.

        With the no-slip pass (the default) the pass solves each friction row as a hard
        constraint towards the reference acceleration −b v_t of MuJoCo's direct ``solref``
        (b = B / d for a constant impedance d), so ``solreffriction = (−1, −r d)`` makes a
        sticking contact's slip decay at the rate r = ``stiction_rate`` (by 1 − h r per physics
        step); beyond the cone μ f_n the contact slides at μ f_n. The position term is unused
        (a friction row has no position).

        Without it, MuJoCo's friction has no stiction spring: below the cone a friction row is a
        damper. The default gives each contact point c_s = c_t + k_t T, the surface's tangential
        damping plus the impedance of its stiction spring k_t at the control rate 1/T (the
        PUMA's tips on the realistic surfaces: 100 + 18 000 × 0.002 = 136 N·s/m). Friction is
        then c_s v_slip up to the cone μ f_n: a regularised Coulomb law with breakaway slip
        μ f_n / c_s (9–28 mm/s on the PUMA). MuJoCo's soft contact lifts the normal force when
        the slip demand c_s v_slip exceeds the cone (``tests/test_mujoco.py`` shows it). MuJoCo
        evaluates this damping at the velocity of the start of each step, stable only while
        h c_s λ < 1, λ the largest eigenvalue of J_t M⁻¹ J_tᵀ over the tangential rows of every
        contact point at the state of :meth:`reset`; c_s is capped at 0.2 / (h λ). A fixed
        ``stiction_damping`` replaces c_s.
        """
        if self.noslip:
            self.stiction_damping = np.zeros(len(self.pairs))
            for idx in self._pair_index:
                if idx.friction > 0.0:
                    self.mj_model.pair_solreffriction[idx.pair] = (
                        -1.0,
                        -self.stiction_rate * self.impedance,
                    )
            return
        mj, m, d = self._mj, self.mj_model, self.mj_data
        friction = [i for i, idx in enumerate(self._pair_index) if idx.friction > 0.0]
        self.stiction_damping = np.zeros(len(self.pairs))
        if not friction:
            return
        rows = []
        jac, jac_r = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        for i in friction:
            idx = self._pair_index[i]
            n = self._normals[i]
            u = np.cross(n, (1.0, 0.0, 0.0) if abs(n[0]) < 0.9 else (0.0, 1.0, 0.0))
            u /= np.linalg.norm(u)
            tangents = np.array([u, np.cross(n, u)])
            g = idx.robot_geom
            points = [np.asarray(d.geom_xpos[g])]
            if m.geom_type[g] == mj.mjtGeom.mjGEOM_CAPSULE:
                axis = d.geom_xmat[g].reshape(3, 3)[:, 2] * m.geom_size[g, 1]
                points = [points[0] + axis, points[0] - axis]
            for p in points:
                mj.mj_jac(m, d, jac, jac_r, p - m.geom_size[g, 0] * n, idx.body)
                rows.append(tangents @ jac)
        J_t = np.vstack(rows)
        M = np.zeros((m.nv, m.nv))
        mj.mj_fullM(m, d, M)
        lam = float(np.linalg.eigvalsh(J_t @ np.linalg.solve(M, J_t.T)).max())
        limit = 0.2 / (self.dt_physics * lam) if lam > 0.0 else np.inf
        for i in friction:
            _, s = self.pairs[i]
            surf = self.surfaces[s]
            c = self._stiction_given
            if c is None:
                c = surf.c_tangential + surf.k_tangential * self._T
            c = min(float(c), limit)
            self.stiction_damping[i] = c
            m.pair_solreffriction[self._pair_index[i].pair] = contact_solref(
                1.0, c, self.contact_inv_mass[i], self.impedance
            )

    # ----------------------------------------------------------------------------- protocol
    def reset(self, state: PlantState) -> JointReading:
        """Restart from ``state`` and return the readings.

        MuJoCo's solver warm start is not part of :class:`PlantState`, nor which contacts slide
        (every contact restarts sticking, under μ_s): a resumed run matches the original to the
        solver tolerance, not bit for bit.

        Raises:
            InvalidState: if q or v have the wrong shape or are not finite.
        """
        mj = self._mj
        q = np.array(state.q, dtype=np.float64)
        v = np.zeros(self.model.nv) if state.v is None else np.array(state.v, dtype=np.float64)
        if q.shape != (self.model.nq,) or v.shape != (self.model.nv,):
            raise InvalidState(
                f"plant state needs q ({self.model.nq},) and v ({self.model.nv},), "
                f"got {q.shape} and {v.shape}"
            )
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
            raise InvalidState("plant state q or v contains NaN or inf")
        self._rng = np.random.default_rng(self.seed)
        if state.rng_state is not None:
            self._rng.bit_generator.state = copy.deepcopy(dict(state.rng_state))
        mj.mj_resetData(self.mj_model, self.mj_data)
        for i, idx in enumerate(self._pair_index):  # every contact starts sticking
            self._mu[i] = idx.mu_static
            if idx.friction > 0.0:
                self.mj_model.pair_friction[idx.pair, :2] = idx.mu_static
        if state.anchors is not None and state.anchor_active is not None:
            self._anchors = np.array(state.anchors, dtype=np.float64)
            self._anchor_active = np.array(state.anchor_active, dtype=bool)
        else:
            self._anchors = np.zeros((len(self.pairs), 3))
            self._anchor_active = np.zeros(len(self.pairs), dtype=bool)
        self._friction_now = np.zeros((len(self.pairs), 3))
        self._t = float(state.t)
        self._tick = int(state.tick)
        self.mj_data.time = self._t
        self._to_mujoco(q, v)
        if self.faults is not None:
            self.faults.reset()
            self._move_surfaces(self._t)
        mj.mj_forward(self.mj_model, self.mj_data)
        self._q, self._v = self._from_mujoco()
        self._contacts()
        self._set_stiction()
        m = len(self.sensors.channels)
        # the buffer's columns, as in the bundled plant: the m channel readings, then the latest
        # wrench of every six-axis sensor (6 each, undelayed)
        width = m + 6 * len(self.sensors.wrench_sensors)
        self._variances = self.sensors.variances(self._t, self._speeds)
        self._wrench_variances = self.sensors.wrench_variances(self._t, self._speeds)
        if state.sensor_buffer is None:
            sample, wrench = self._sample(None)
            row = np.concatenate((sample, wrench))
            self._buffer = np.tile(row, (self.sensors.max_delay + 1, 1))
        else:
            self._buffer = np.array(state.sensor_buffer, dtype=np.float64)
            if self._buffer.shape != (self.sensors.max_delay + 1, width):
                raise InvalidState(
                    f"sensor buffer needs shape ({self.sensors.max_delay + 1}, {width}), "
                    f"got {self._buffer.shape}"
                )
        self._true_reading = self.sensors.true_readings(self._forces)
        self._corrupt_readings()
        return self.joint_reading()

    def save_state(self) -> PlantState:
        """The state (copies), for :meth:`reset`; the stiction anchors of the scenario's law."""
        anchors: dict[str, Any] = {}
        if self._law:
            anchors = {"anchors": self._anchors, "anchor_active": self._anchor_active}
        return PlantState(
            t=self._t,
            q=self._q,
            v=self._v,
            **anchors,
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
        mj, m, d = self._mj, self.mj_model, self.mj_data
        tau = np.asarray(tau, dtype=np.float64)
        if tau.shape != (self.nu,) or not np.isfinite(tau).all():
            raise InvalidState(f"torque must be finite with shape ({self.nu},), got {tau!r}")
        applied = self.actuation.applied(tau, self._rng)
        d.qfrc_applied[:] = 0.0
        d.qfrc_applied[self._tau_mj] = applied[self._tau_src]
        try:
            if self._law:
                self._step_with_friction(d.qfrc_applied.copy())
            elif self.faults is not None and self.faults.surfaces:
                for sub in range(self.n_substeps):
                    self._move_surfaces(self._t + sub * self.dt_physics)
                    mj.mj_step(m, d)
            else:
                mj.mj_step(m, d, nstep=self.n_substeps)
        except Exception as exc:  # MuJoCo reports instabilities as warnings or errors
            raise UnstableSimulation(f"MuJoCo failed after t = {self._t:.4f} s: {exc}") from None
        self._tick += 1
        self._t = self._t + self._T
        if self.faults is not None and self.faults.surfaces:
            self._move_surfaces(self._t)
        mj.mj_forward(m, d)  # the contacts at the new state (what the sensors see now)
        speed = float(np.abs(d.qvel).max()) if m.nv else 0.0
        bad = int(d.warning[mj.mjtWarning.mjWARN_BADQACC].number)
        if not (speed <= self.max_velocity and np.isfinite(d.qpos).all()) or bad:
            raise UnstableSimulation(
                f"plant diverged in the period after t = {self._t - self._T:.4f} s: "
                f"|v|max = {speed:.3g} (limit {self.max_velocity}); MuJoCo bad-qacc warnings: {bad}"
            )
        self._q, self._v = self._from_mujoco()
        self._contacts()
        true = self.sensors.true_readings(self._forces)
        sample, wrench = self._sample(true)
        self._true_reading = true
        buffer = self._buffer
        if len(buffer) > 1:
            buffer[:-1] = buffer[1:]
        buffer[-1, : len(sample)] = sample
        buffer[-1, len(sample) :] = wrench
        self._corrupt_readings()
        return self.joint_reading()

    def _step_with_friction(self, base: NDArray[np.float64]) -> None:
        """One control period of physics steps with the scenario's friction laws.

        Every step: ``mj_step1`` (kinematics, collisions), the friction of the contacts and
        joints at that state added to the held torque as ``qfrc_applied``, ``mj_step2``
        (constraint solve, integration). The first step's contact friction is the one evaluated
        at the end of the previous period (:meth:`_contacts`), as in the bundled plant.
        """
        mj, m, d = self._mj, self.mj_model, self.mj_data
        moving = self.faults is not None and self.faults.surfaces
        for sub in range(self.n_substeps):
            if moving:
                self._move_surfaces(self._t + sub * self.dt_physics)
            mj.mj_step1(m, d)
            if sub == 0:
                tau = np.zeros(m.nv)
                if self.actuation.has_friction:
                    tau[self._tau_mj] = self.actuation.friction(d.qvel[self._tau_mj])
                jac = self._jac
                for i, idx in enumerate(self._pair_index):
                    if self._anchor_active[i] and idx.friction > 0.0:
                        mj.mj_jac(m, d, jac, None, self._friction_point[i], idx.body)
                        tau += jac.T @ self._friction_now[i]
            else:
                tau = self._substep_friction()
            d.qfrc_applied[:] = base + tau
            mj.mj_step2(m, d)
            self._read_normal_forces()

    def _sample(
        self, true: NDArray[np.float64] | None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """This tick's noisy channel readings (m,) and flattened six-axis wrenches (6 S,).

        The draws in the bundled plant's order: the channels', then 6 axes per six-axis sensor.
        """
        sensors = self.sensors
        sample, self._variances = sensors.sample(
            self._t, self._forces, self._speeds, self._rng, true
        )
        if not sensors.wrench_sensors:
            return sample, np.zeros(0)
        poses = self._sensor_poses()
        true_w = sensors.true_wrenches(self._forces, self._points, poses, self._couples)
        wrench, self._wrench_variances = sensors.sample_wrench_readings(
            self._t, sample, self._variances, true_w, [R for R, _ in poses], self._speeds, self._rng
        )
        return sample, wrench.reshape(-1)

    def _sensor_poses(self) -> list[tuple[NDArray[np.float64], NDArray[np.float64]]]:
        """(R_world_sensor, origin [m]) of every six-axis sensor, from MuJoCo's sites."""
        d = self.mj_data
        poses = []
        for sensor, site in zip(self.sensors.wrench_sensors, self._wrench_sites, strict=True):
            if isinstance(sensor, EnvironmentForceSensor):  # fixed to the environment, world axes
                poses.append((np.eye(3), np.asarray(sensor.point)))
            else:
                poses.append((d.site_xmat[site].reshape(3, 3).copy(), d.site_xpos[site].copy()))
        return poses

    def true_wrenches(self) -> NDArray[np.float64]:
        """Noise-free wrench of every six-axis sensor at the current state, shape (S, 6)."""
        return self.sensors.true_wrenches(
            self._forces, self._points, self._sensor_poses(), self._couples
        )

    def _corrupt_readings(self) -> None:
        if self.faults is not None:
            self._faulted = self.faults.corrupt(
                self._t, self.sensors.delayed(self._channel_buffer())
            )

    def _move_surfaces(self, t: float) -> None:
        """Place the faulted planes where the schedule has them at ``t`` (removed: 1 km away)."""
        faults = self.faults
        if faults is None:
            return
        m = self.mj_model
        for name in faults.surfaces:
            gid = self._mj.mj_name2id(m, self._mj.mjtObj.mjOBJ_GEOM, name)
            (dx, dy, dz), removed = faults.surface_state(name, t)
            pos = self._geom_pos0[gid] + (dx, dy, dz)
            if removed:
                surface = self.surfaces[name]
                assert isinstance(surface, Plane)  # only planes can be faulted (__init__ checks)
                pos = pos - 1e3 * np.asarray(surface.normal)
            m.geom_pos[gid] = pos

    def true_channel_forces(self) -> NDArray[np.float64]:
        """True normal force of each channel's own pair, n_channelᵀ F_pair [N], shape (m,)."""
        forces = self._forces[self.sensors.pair_of_channel]
        return np.einsum("ij,ij->i", self.sensors.normals, forces)

    def true_sensor_readings(self) -> NDArray[np.float64]:
        """What each channel's sensor sees without noise, bias or delay [N], shape (m,)."""
        return self._true_reading.copy()

    def true_contact_forces(self) -> tuple[ContactForce, ...]:
        """True force of every pair in contact (robot on environment, world axes)."""
        return tuple(
            ContactForce(
                geometry=g,
                surface=s,
                force=self._forces[i].copy(),
                point=self._points[i].copy(),
                normal=self._normals[i].copy(),
                penetration=float(self._pen[i]),
                sliding_speed=float(self._speeds[i]),
                sticking=bool(self._sticking[i]),
            )
            for i, (g, s) in enumerate(self.pairs)
            if self._in_contact[i]
        )

    def contact_point(self, geometry: str, surface: str) -> NDArray[np.float64]:
        """Current contact point of a pair on the robot [m], world (geom centre out of contact)."""
        return self._points[self.pairs.index((geometry, surface))].copy()

    def mechanical_energy(self, synchronized: bool = True) -> float:
        """Kinetic + gravity potential energy [J] by MuJoCo, + the contact springs' ½ k δ².

        Args:
            synchronized: the kinetic energy at the velocity of the current instant,
                v + (h/2) q̈ (MuJoCo's semi-implicit Euler, like the bundled plant's kick–drift
                leapfrog, stores the velocity of the step just taken, half a step behind),
                rather than MuJoCo's own energy of the stored velocity.
        """
        mj, m, d = self._mj, self.mj_model, self.mj_data
        springs = sum(
            0.5 * self.surfaces[s].stiffness * self._pen[i] ** 2
            for i, (_, s) in enumerate(self.pairs)
            if self._in_contact[i]
        )
        kinetic = float(d.energy[1])
        if synchronized:
            v = d.qvel + 0.5 * self.dt_physics * d.qacc
            M = np.zeros((m.nv, m.nv))
            mj.mj_fullM(m, d, M)
            kinetic = 0.5 * float(v @ M @ v)
        return float(d.energy[0] + kinetic + springs)

    def mass_matrix(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """MuJoCo's joint-space inertia at ``q`` in pinocchio's coordinate order, (nv, nv).

        For a floating base the first 6 rows/columns are MuJoCo's free-joint coordinates (world
        linear velocity, local angular velocity), not pinocchio's.
        """
        mj, m = self._mj, self.mj_model
        d = mj.MjData(m)
        saved = self.mj_data
        self.mj_data = d
        try:
            self._to_mujoco(np.asarray(q, dtype=float), np.zeros(self.model.nv))
        finally:
            self.mj_data = saved
        mj.mj_forward(m, d)
        M = np.zeros((m.nv, m.nv))
        mj.mj_fullM(m, d, M)
        order = np.empty(m.nv, dtype=np.intp)
        order[self._v_pin] = self._v_mj
        if self.floating:
            order[:6] = np.arange(self._free_v, self._free_v + 6)
        return M[np.ix_(order, order)]


def _inertia_to_full(inertia: NDArray[np.float64]) -> NDArray[np.float64]:
    """MuJoCo's (ixx, iyy, izz, ixy, ixz, iyz) from a 3×3 inertia."""
    return np.array(
        [
            inertia[0, 0],
            inertia[1, 1],
            inertia[2, 2],
            inertia[0, 1],
            inertia[0, 2],
            inertia[1, 2],
        ]
    )


def mujoco_available() -> bool:
    """Whether the ``mujoco`` package can be imported."""
    try:
        require_mujoco()
    except WbcError:
        return False
    return True
