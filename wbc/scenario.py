"""Build a runnable scenario from a validated spec: robot, contacts, tasks, controllers, plant.

Specs come from :mod:`wbc.config`; every mapping from a ``type`` to an object goes through an
explicit registry here. Each builder is usable on its own (``build_contacts``, ``build_tasks``,
``build_controller``, ``build_plant``), and :func:`build_scenario` wires them together. Errors
about a field carry the YAML file and line.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from wbc import robots, signals
from wbc.config import (
    FORCE_DESIGNS,
    ContactSpec,
    LoadedScenario,
    ScenarioSpec,
    SequenceRef,
    load_scenario,
)
from wbc.contacts import Contact, ContactType
from wbc.controllers import AnalyticController
from wbc.errors import ConfigError, FrameNotFound
from wbc.force_control import (
    DeflectionFusion,
    ForceController,
    FusionDesign,
    make_force_controller,
)
from wbc.force_control.wrench_estimation import ContactForceEstimator, WrenchEstimatorDesign
from wbc.model import RobotModel
from wbc.plant import (
    Actuation,
    Capsule,
    CapsulePlaneEstimator,
    EnvironmentForceSensor,
    FaultSchedule,
    ForceChannel,
    ForceNoise,
    PinocchioPlant,
    Plane,
    PlantState,
    SensorDropout,
    SensorSpike,
    SensorStuck,
    Sphere,
    SurfaceMoved,
    SurfaceRemoved,
    WristForceSensor,
    expand_robot_info,
    from_robot_info,
)
from wbc.plant.contact_model import line_contact
from wbc.problem import order_contacts, stack_contacts
from wbc.rank import RankPolicy, RankSettings
from wbc.schedule import SwitchSchedule
from wbc.schedule import from_spec as schedule_from_spec
from wbc.supports import Support
from wbc.tasks import (
    CoMTask,
    FrameOrientation,
    FramePosition,
    JointTask,
    LinkPointAxis,
    MotionTask,
    PostureTask,
)

Array = NDArray[np.float64]


# --------------------------------------------------------------------------- signals
def build_signal(spec: Any) -> signals.Signal:
    """A :mod:`wbc.signals` signal from a reference spec (or a plain number)."""
    if spec is None:
        return signals.Constant(0.0)
    if isinstance(spec, int | float):
        return signals.Constant(float(spec))
    kind = spec.type
    if kind == "constant":
        return signals.Constant(spec.value)
    if kind == "step":
        return signals.Step(time=spec.time, initial=spec.initial, final=spec.final)
    if kind == "square":
        return signals.Square(
            first=spec.first,
            second=spec.second,
            period=spec.period,
            duty=spec.duty,
            t_start=spec.start,
        )
    if kind == "sine":
        return signals.Sine(
            amplitude=spec.amplitude,
            frequency=spec.frequency,
            offset=spec.offset,
            phase=spec.phase,
            t_start=spec.start,
        )
    if kind == "ramp":
        return signals.Ramp(
            initial=spec.initial, final=spec.final, t_start=spec.start, t_end=spec.end
        )
    if isinstance(spec, SequenceRef):
        return signals.Sequence(
            tuple(
                (seg.at, seg.value if seg.signal is None else build_signal(seg.signal))
                for seg in spec.segments
            )
        )
    raise ConfigError(f"unknown reference type {kind!r}")  # pragma: no cover - schema forbids


# --------------------------------------------------------------------------- robot
def initial_configuration(
    robot: RobotModel, pose: str | Mapping[str, float], base_pose: Any = None
) -> Array:
    """q0 from a named pose of robot.yaml or a mapping joint name → angle [rad].

    ``base_pose`` ([x, y, z] [m], [qx, qy, qz, qw]) replaces the floating base's pose (default:
    the named pose's base pose in robot.yaml, if it has one).
    """
    q = robot.pose(pose) if isinstance(pose, str) else robot.configuration(pose)
    if base_pose is not None:
        if not robot.floating_base:
            raise ConfigError(f"{robot.name} has a fixed base: base_pose does not apply")
        b = np.asarray(base_pose, dtype=float)
        q = q.copy()
        q[:3] = b[:3]
        q[3:7] = b[3:] / np.linalg.norm(b[3:])
    return q


# --------------------------------------------------------------------------- supports
def _geometry_entry(robot: RobotModel, name: str) -> dict:
    for entry in robot.info.contact_geometry:
        if entry.get("name") == name:
            return dict(entry)
    names = [e.get("name") for e in robot.info.contact_geometry]
    raise ConfigError(
        f"unknown contact geometry '{name}' for {robot.name}; geometries: "
        f"{', '.join(map(str, names)) or '(none)'}",
        field="geometry",
    )


def build_supports(loaded: LoadedScenario, robot: RobotModel) -> list[Support]:
    """The rigid supports of a floating base (feet, resting hands), checked against the robot.

    A plane support on a ``sole`` geometry without ``half_size`` takes the largest sole
    rectangle centred on its frame that the sole's corners contain.
    """
    spec = loaded.spec
    if spec.supports and not robot.floating_base:
        raise loaded.error(
            "supports", f"{robot.name} has a fixed base: rigid supports need a floating base"
        )
    out = []
    for i, sp in enumerate(spec.supports):
        field = f"supports.{i}"
        try:
            robot.frame_id(sp.frame)
        except FrameNotFound as exc:
            raise loaded.error(f"{field}.frame", str(exc)) from None
        half = sp.half_size
        entry = None
        if sp.geometry is not None:
            try:
                entry = _geometry_entry(robot, sp.geometry)
            except ConfigError as exc:
                raise loaded.error(f"{field}.geometry", exc.reason) from None
        if sp.type == "plane" and half is None:
            if entry is None or entry.get("shape") != "sole":
                raise loaded.error(
                    f"{field}.half_size",
                    "a plane support needs half_size [X, Y] [m] or a 'sole' geometry to take "
                    "it from",
                )
            c = np.asarray(entry["corners"], dtype=float)
            half = (
                float(min(c[:, 0].max(), -c[:, 0].min())),
                float(min(c[:, 1].max(), -c[:, 1].min())),
            )
            if not (half[0] > 0 and half[1] > 0):
                raise loaded.error(
                    f"{field}.half_size",
                    f"the sole '{sp.geometry}' does not surround the origin of '{sp.frame}': give "
                    "half_size",
                )
        normal: Array | tuple[float, ...] | None = sp.normal
        if sp.type in ("point", "line") and normal is None:
            normal = _surface_plane(spec, sp.surface).normal
        try:
            out.append(
                Support(
                    sp.name,
                    sp.frame,
                    kind=sp.type,
                    friction=sp.friction,
                    half_size=half if sp.type == "plane" else None,
                    min_normal_force=sp.min_normal_force,
                    max_normal_force=np.inf if sp.max_normal_force is None else sp.max_normal_force,
                    normal=None if normal is None else tuple(np.asarray(normal, dtype=float)),
                    offset=tuple(sp.offset),
                    kp=sp.kp,
                    kd=sp.kd,
                    line_axis=tuple(sp.line_axis),
                    half_length=sp.half_length,
                )
            )
        except ConfigError as exc:
            raise loaded.error(f"{field}.{exc.field or 'type'}", exc.reason) from None
    return out


def _surface_plane(spec: ScenarioSpec, name: str, stiffness_scale: float = 1.0) -> Plane:
    s = next(s for s in spec.environment.surfaces if s.name == name)
    return Plane(
        name=s.name,
        point=np.asarray(s.point),
        normal=np.asarray(s.normal) / np.linalg.norm(s.normal),
        stiffness=s.stiffness * stiffness_scale,
        damping=s.damping,
        friction=s.friction,
        static_friction=s.static_friction,
        size=tuple(s.size),
    )


def _geometry(robot: RobotModel, name: str) -> Sphere | Capsule:
    for entry in robot.info.contact_geometry:
        if entry.get("name") == name:
            return from_robot_info(dict(entry))
    names = [e.get("name") for e in robot.info.contact_geometry]
    raise ConfigError(
        f"unknown contact geometry '{name}' for {robot.name}; geometries: "
        f"{', '.join(map(str, names)) or '(none)'}"
    )


# --------------------------------------------------------------------------- contacts
@dataclass
class ContactChannel:
    """A controlled contact with everything the loop needs per tick.

    Attributes:
        contact: the controller's contact (rows nᵀJ).
        force_controller: the channel's force controller (f* from measured and desired force).
        reference: desired force f_d(t) [N].
        tracker: the contact geometry from a kinematics snapshot: returns the signed gap [m]
            (negative pressing in) and, when ``slides``, re-estimates the contact point; None
            without a contact geometry.
        slides: whether the tracker moves the contact point (``estimate_point``).
        fusion: fuses the force reading with the contact model (deflection, and the friction of
            the mates) before the force controller, or None (the raw reading).
        mates: indices (in the channel list) of the other contacts whose forces the same sensor
            carries: their friction enters this channel's reading.

    """

    contact: Contact
    force_controller: ForceController
    reference: signals.Signal
    tracker: Callable[[Any], float] | None = None
    slides: bool = False
    fusion: DeflectionFusion | None = None
    mates: tuple[int, ...] = ()


def _auto_point(
    robot: RobotModel, kin: Any, frame_id: int, geometry: Sphere | Capsule | None, plane: Plane
) -> Array:
    """Contact point in frame coordinates: the geometry's point closest to the plane."""
    R, o = kin.frame_pose(frame_id)
    if geometry is None:
        return np.zeros(3)
    g_fid = robot.frame_id(geometry.frame)
    Rg, og = kin.frame_pose(g_fid)
    if isinstance(geometry, Sphere):
        p_world = og + Rg @ geometry.center - geometry.radius * plane.normal
    else:
        est = CapsulePlaneEstimator(geometry, plane).estimate(_T(Rg, og))
        p_world = est.point_world
    return R.T @ (p_world - o)


def _T(R: Array, o: Array) -> Array:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, o
    return T


def _make_tracker(
    robot: RobotModel, contact: Contact, geometry: Sphere | Capsule, plane: Plane, slide: bool
) -> Callable[[Any], float]:
    """Per-tick contact geometry from the controller's kinematics: gap and (sliding) point.

    Returns the signed gap [m]; with ``slide`` also re-estimates the contact point (§4.2).

    The point of the robot geometry closest to the known plane, in the contact frame's
    coordinates; for a capsule the same smoothed rule as the plant's line contact
    (:func:`wbc.plant.contact_model.line_contact`), so an exact model gives the plant's point and
    gap. The gap is negative when the geometry presses into the surface.
    """
    g_fid = robot.frame_id(geometry.frame)
    fid = contact.frame_id
    n = [float(x) for x in plane.normal]
    n_point = float(np.dot(plane.normal, plane.point))

    def along_n(p: list[float]) -> float:
        return n[0] * p[0] + n[1] * p[1] + n[2] * p[2]

    def to_frame(kin: Any, p: list[float]) -> Array:  # world point → contact-frame coordinates
        return np.array(kin.frame_terms(fid).to_frame(p))

    if isinstance(geometry, Capsule):
        p0, p1 = [float(x) for x in geometry.p0], [float(x) for x in geometry.p1]
        radius, band = geometry.radius, CapsulePlaneEstimator(geometry, plane).band

        def update(kin: Any) -> float:
            ft = kin.frame_terms(g_fid)
            a, b = ft.position(p0), ft.position(p1)
            gap, s = line_contact(
                along_n(a) - n_point - radius, along_n(b) - n_point - radius, band
            )
            if slide:
                contact.slide(
                    to_frame(kin, [a[i] + s * (b[i] - a[i]) - radius * n[i] for i in range(3)])
                )
            return gap

        return update
    center, radius = [float(x) for x in geometry.center], geometry.radius

    def update_sphere(kin: Any) -> float:
        c = kin.frame_terms(g_fid).position(center)
        if slide:
            contact.slide(to_frame(kin, [c[i] - radius * n[i] for i in range(3)]))
        return along_n(c) - n_point - radius

    return update_sphere


def build_contacts(loaded: LoadedScenario, robot: RobotModel, q0: Array) -> list[ContactChannel]:
    """Contacts, force controllers and references, in priority order."""
    spec = loaded.spec
    T = 1.0 / spec.control_rate
    kin = robot.kinematics(q0, np.zeros(robot.nv))
    channels = []
    for i, c in enumerate(spec.contacts):
        field = f"contacts.{i}"
        plane = _surface_plane(spec, c.surface)
        try:
            frame_id = robot.frame_id(c.frame)
        except FrameNotFound as exc:
            raise loaded.error(f"{field}.frame", str(exc)) from None
        geometry = None
        if c.geometry is not None:
            try:
                geometry = _geometry(robot, c.geometry)
            except ConfigError as exc:
                raise loaded.error(f"{field}.geometry", exc.reason) from None
        normal = np.asarray(c.normal if c.normal is not None else plane.normal, dtype=float)
        point = (
            _auto_point(robot, kin, frame_id, geometry, plane)
            if c.point == "auto"
            else np.asarray(c.point)
        )
        try:
            contact = Contact(
                c.name,
                robot,
                c.frame,
                point,
                normal,
                c.stiffness,
                type=ContactType(c.type),
                priority=c.priority,
                moment_axes=c.moment_axes,
            )
        except ConfigError as exc:
            raise loaded.error(f"{field}.{exc.field or 'type'}", exc.reason) from None
        try:
            fc = make_force_controller(_force_design(c), T, c.stiffness)
        except ConfigError as exc:
            raise loaded.error(
                f"{field}.force_controller.{exc.field or 'type'}", exc.reason
            ) from None
        tracker = None
        for key, wanted in (("estimate_point", c.estimate_point), ("fusion", c.fusion)):
            if wanted and geometry is None:
                raise loaded.error(f"{field}.{key}", f"{key} needs the contact's 'geometry'")
        six_axis = spec.plant.sensors.type == "six_axis"  # the wrench estimator needs the gap
        if c.estimate_point or c.fusion is not None or (six_axis and geometry is not None):
            tracker = _make_tracker(robot, contact, geometry, plane, c.estimate_point)
        channels.append(
            ContactChannel(contact, fc, build_signal(c.reference), tracker, c.estimate_point)
        )
    ordered = order_contacts([ch.contact for ch in channels])
    by_contact = {id(ch.contact): (ch, c) for ch, c in zip(channels, spec.contacts, strict=True)}
    result = [by_contact[id(c)][0] for c in ordered]
    specs = [by_contact[id(c)][1] for c in ordered]
    for ch, c in zip(result, specs, strict=True):  # fusion: which other contacts share its sensor
        if c.fusion is None:
            continue
        # a six-axis sensor's wrench is resolved per contact first: no mate's friction is left
        ch.mates = tuple(
            j
            for j, other in enumerate(specs)
            if other is not c
            and other.sensor == c.sensor
            and (c.sensor == "wrist" or other.surface == c.surface)
            and spec.plant.sensors.type != "six_axis"
        )
        try:
            design = _design_of(FusionDesign, c.fusion)
        except ConfigError as exc:
            i = spec.contacts.index(c)
            raise loaded.error(f"contacts.{i}.fusion.{exc.field or 'type'}", exc.reason) from None
        ch.fusion = DeflectionFusion(design, T, c.stiffness, n_mates=len(ch.mates))
    _check_controllable(loaded, robot, kin, result)
    return result


def _design_of(design_cls: type, spec: Any) -> Any:
    """The design dataclass ``design_cls`` filled from its YAML mirror ``spec``."""
    return design_cls(**{f.name: getattr(spec, f.name) for f in dataclasses.fields(design_cls)})


def _force_design(c: ContactSpec) -> Any:
    """The force-controller design dataclass of a contact spec (registry keyed by ``type``)."""
    return _design_of(FORCE_DESIGNS[c.force_controller.type], c.force_controller)  # type: ignore[attr-defined]


def _check_controllable(
    loaded: LoadedScenario, robot: RobotModel, kin: Any, channels: list[ContactChannel]
) -> None:
    """Every contact row must be producible by the joints and independent of the rows before."""
    contacts = [ch.contact for ch in channels]
    if not contacts:
        return
    space = stack_contacts(contacts, kin)
    index = {c.name: i for i, c in enumerate(loaded.spec.contacts)}
    A_inv = np.linalg.inv(kin.A)
    row = 0
    kept: list[Array] = []
    for c in contacts:
        for k in range(c.n_rows):
            j = space.J[row]
            field = f"contacts.{index[c.name]}"
            if np.linalg.norm(j) < 1e-6:
                raise loaded.error(
                    field,
                    f"contact '{c.name}' on frame '{c.frame}' cannot produce a force along its "
                    f"{'normal' if k == 0 else 'moment axis'} {np.round(c.normal, 3).tolist()}: "
                    "the joints that move this link cannot move the point along that direction "
                    f"at the initial pose (row nᵀJ = {np.round(j, 6).tolist()})",
                )
            basis = np.array([*kept, j])
            Li = basis @ A_inv @ basis.T
            if np.linalg.eigvalsh(Li).min() < 1e-10 * max(1.0, np.trace(Li)):
                raise loaded.error(
                    field,
                    f"contact '{c.name}' row {k} is not independent of the higher-priority rows at "
                    "the initial pose: the joints cannot control these forces separately",
                )
            kept.append(j)
            row += 1


# --------------------------------------------------------------------------- tasks
def build_tasks(
    loaded: LoadedScenario, robot: RobotModel, channels: list[ContactChannel]
) -> list[MotionTask]:
    """Motion tasks through the registry keyed by ``type``."""
    tasks = []
    contacts = {ch.contact.name: ch.contact for ch in channels}
    for i, t in enumerate(loaded.spec.motion):
        field = f"motion.{i}"
        builder = TASK_BUILDERS.get(t.type)
        if builder is None:  # pragma: no cover - the schema forbids unknown types
            raise loaded.error(f"{field}.type", f"unknown task type {t.type!r}")
        try:
            tasks.append(builder(t, robot, contacts).prioritise(t.level, t.weight))
        except FrameNotFound as exc:
            key = "joint" if exc.kind == "joint" else "frame"
            raise loaded.error(f"{field}.{key}", str(exc)) from None
        except ConfigError as exc:
            raise loaded.error(f"{field}.{exc.field or 'type'}", exc.reason) from None
    return tasks


def _frame_position(t: Any, robot: RobotModel, contacts: Mapping[str, Contact]) -> MotionTask:
    refs = None
    if t.reference is not None:
        if len(t.reference) != len(t.axes):
            raise ConfigError(
                f"reference needs one entry per axis of '{t.axes}', got {len(t.reference)}",
                field="reference",
            )
        refs = [None if r is None else build_signal(r) for r in t.reference]
    return FramePosition(
        t.name,
        robot,
        t.frame,
        point=t.point,
        axes=t.axes,
        target=refs,
        relative=True,
        kp=t.kp,
        kd=t.kd,
    )


def _link_point_axis(t: Any, robot: RobotModel, contacts: Mapping[str, Contact]) -> MotionTask:
    follow = None
    point = t.point
    if t.contact is not None:
        if t.contact not in contacts:
            raise ConfigError(
                f"unknown contact '{t.contact}'; contacts: {', '.join(contacts)}", field="contact"
            )
        follow = contacts[t.contact]
        if follow.frame != t.frame:
            raise ConfigError(
                f"contact '{t.contact}' is on frame '{follow.frame}', not '{t.frame}'",
                field="contact",
            )
        point = follow.point
    elif point == "contact":
        raise ConfigError("point: contact needs 'contact: <name>'", field="point")
    return LinkPointAxis(
        t.name,
        robot,
        t.frame,
        point=point,
        axis=t.axis,
        target=build_signal(t.reference),
        kp=t.kp,
        kd=t.kd,
        follow=follow,
    )


def _com(t: Any, robot: RobotModel) -> MotionTask:
    refs = None
    if t.reference is not None:
        if len(t.reference) != len(t.axes):
            raise ConfigError(
                f"reference needs one entry per axis of '{t.axes}', got {len(t.reference)}",
                field="reference",
            )
        refs = [None if r is None else build_signal(r) for r in t.reference]
    return CoMTask(t.name, robot, axes=t.axes, target=refs, relative=True, kp=t.kp, kd=t.kd)


TASK_BUILDERS: dict[str, Callable[[Any, RobotModel, Mapping[str, Contact]], MotionTask]] = {
    "frame_position": _frame_position,
    "frame_orientation": lambda t, r, c: FrameOrientation(t.name, r, t.frame, kp=t.kp, kd=t.kd),
    "link_point_axis": _link_point_axis,
    "joint": lambda t, r, c: JointTask(
        t.name, r, t.joint, target=build_signal(t.reference), relative=True, kp=t.kp, kd=t.kd
    ),
    "posture": lambda t, r, c: PostureTask(
        t.name, r, joints=t.joints, target=dict(t.target) or None, kp=t.kp, kd=t.kd
    ),
    "com": lambda t, r, c: _com(t, r),
}


# --------------------------------------------------------------------------- controller
def _rank(spec: Any) -> RankSettings:
    return RankSettings(
        policy=RankPolicy.parse(spec.policy),
        tolerance=spec.tolerance,
        threshold=spec.threshold,
        damping_max=spec.damping_max,
    )


def build_controller(
    loaded: LoadedScenario,
    robot: RobotModel,
    kind: str | None = None,
    supports: list[Support] | None = None,
) -> Any:
    """The whole-body controller named by the spec (or ``kind``, e.g. from ``--controller``).

    ``supports`` (default: built from the spec) are the floating base's rigid supports.
    """
    c = loaded.spec.controller
    kind = kind or c.type
    builder = CONTROLLERS.get(kind)
    if builder is None:
        raise loaded.error(
            "controller.type", f"unknown controller {kind!r}; allowed: {', '.join(CONTROLLERS)}"
        )
    if supports is None:
        supports = build_supports(loaded, robot)
    try:
        return builder(c, robot, supports)
    except ConfigError as exc:
        raise loaded.error(f"controller.{exc.field or 'type'}", exc.reason) from None


def _hqp(c: Any, robot: RobotModel, supports: list[Support]) -> Any:
    from wbc.qp import HierarchicalQPController  # imported lazily: only the QP path needs it

    return HierarchicalQPController(
        robot,
        contact_rank=_rank(c.contact_rank),
        motion_rank=_rank(c.motion_rank),
        backend=c.qp_backend,
        torque_limits=c.torque_limits,
        joint_limit_horizon=c.joint_limit_horizon,
        supports=supports,
    )


CONTROLLERS: dict[str, Callable[[Any, RobotModel, list[Support]], Any]] = {
    "analytic": lambda c, robot, supports: AnalyticController(
        robot,
        contact_rank=_rank(c.contact_rank),
        motion_rank=_rank(c.motion_rank),
        supports=supports,
    ),
    "hqp": _hqp,
}


# --------------------------------------------------------------------------- plant
def build_plant(loaded: LoadedScenario, robot: RobotModel, q0: Array) -> PinocchioPlant:
    """The simulated world: the plant's own copy of the robot, surfaces, sensors, friction."""
    spec = loaded.spec
    p = spec.plant
    if p.ideal:
        p = _ideal_plant(spec)
    surfaces = [_surface_plane(spec, s.name, p.stiffness_scale) for s in spec.environment.surfaces]
    if spec.plant.ideal:  # each surface exactly as stiff as the controller's model k̂_s
        k_hat: dict[str, float] = {}
        for c in spec.contacts:
            k_hat.setdefault(c.surface, c.stiffness)
        # a surface that only carries supports (a floor) keeps its friction and damping: the
        # controller holds the supports still, it has no spring model of them to match
        surfaces = [
            dataclasses.replace(
                s,
                stiffness=k_hat.get(s.name, s.stiffness),
                damping=0.0,
                friction=0.0,
                static_friction=None,
            )
            if s.name in k_hat or not spec.supports
            else s
            for s in surfaces
        ]
    geometries: dict[str, Sphere | Capsule] = {}
    pairs, channels = [], []
    for i, sp in enumerate(spec.supports):
        if sp.geometry is None:
            continue
        try:
            parts = expand_robot_info(_geometry_entry(robot, sp.geometry))
        except ConfigError as exc:
            raise loaded.error(f"supports.{i}.geometry", exc.reason) from None
        for g in parts:
            geometries[g.name] = g
            pairs.append((g.name, sp.surface))
    wrist_geoms: list[str] = []
    env_sensors: dict[str, EnvironmentForceSensor | WristForceSensor] = {}
    noise = ForceNoise(
        variance=p.noise.variance,
        sliding_variance=p.noise.sliding_variance,
        sliding_speed_ref=p.noise.sliding_speed,
    )
    for i, c in enumerate(spec.contacts):
        if c.geometry is None:
            raise loaded.error(
                f"contacts.{i}.geometry",
                "the simulated plant needs the robot geometry that touches the surface",
            )
        if c.type != "point":
            raise loaded.error(
                f"contacts.{i}.type",
                "the bundled plant measures normal forces only: line and plane contacts run in "
                "the controllers but cannot be simulated with force sensing yet; use type: point",
            )
        geometries[c.geometry] = _geometry(robot, c.geometry)
        pairs.append((c.geometry, c.surface))
        if c.sensor == "wrist" and robot.floating_base:
            # a humanoid has one wrist sensor per arm: each hand's contact is read alone
            sensor = f"wrist:{c.geometry}"
            env_sensors[sensor] = WristForceSensor(sensor, (c.geometry,))
        elif c.sensor == "wrist":
            wrist_geoms.append(c.geometry)
            sensor = "wrist"
        else:
            sensor = f"{c.surface}_sensor"
            env_sensors[sensor] = EnvironmentForceSensor(sensor, c.surface)
        plane = _surface_plane(spec, c.surface)
        normal = np.asarray(c.normal if c.normal is not None else plane.normal, dtype=float)
        channels.append(
            ForceChannel(
                name=c.name,
                geometry=c.geometry,
                surface=c.surface,
                sensor=sensor,
                normal=normal,
                noise=noise,
                bias=p.noise.bias,
                delay=p.noise.delay_ticks,
            )
        )
    sensors: list[Any] = list(env_sensors.values())
    if wrist_geoms:
        sensors.append(WristForceSensor("wrist", tuple(wrist_geoms)))
    if p.sensors.type == "six_axis":  # the same sensors, measuring forces and moments
        six = {"noise": noise, "moment_arm": p.sensors.moment_arm}
        sensors = [
            WristForceSensor(s.name, s.geometries, frame=p.sensors.wrist_frame, **six)
            if isinstance(s, WristForceSensor)
            else EnvironmentForceSensor(
                s.name, s.surface, point=_surface_plane(spec, s.surface).point, **six
            )
            for s in sensors
        ]
    actuation = Actuation(
        viscous=_per_joint(robot, p.joint_friction, "viscous"),
        coulomb=_per_joint(robot, p.joint_friction, "coulomb"),
        torque_noise_std=p.torque_noise or None,
    )
    plant = PLANTS[p.engine](
        robot,
        mass_scale=p.mass_scale,
        geometries=list(geometries.values()),
        surfaces=surfaces,
        pairs=pairs,
        channels=channels,
        sensors=sensors,
        actuation=actuation,
        physics_rate=p.physics_rate,
        control_rate=spec.control_rate,
        seed=p.seed,
        faults=build_faults(loaded),
    )
    plant.reset(PlantState.initial(q0))
    return plant


@dataclass
class WrenchGroup:
    """The contacts one six-axis sensor carries and the estimator that tells their forces apart.

    Attributes:
        sensor: index of the sensor in the plant's :meth:`measured_wrenches` rows.
        channels: indices of its contacts in the scenario's channel list.
        estimator: resolves the sensor's wrench into each contact's force.
        frame_id: the sensor frame in the controller's model (wrist), or None (fixed).
        origin: the sensor origin [m], world, when fixed to the environment.
    """

    sensor: int
    channels: tuple[int, ...]
    estimator: ContactForceEstimator
    frame_id: int | None
    origin: Array | None


def build_wrench_groups(
    loaded: LoadedScenario, robot: RobotModel, plant: PinocchioPlant, channels: list[ContactChannel]
) -> list[WrenchGroup]:
    """One :class:`WrenchGroup` per six-axis sensor of the plant (none without them)."""
    spec = loaded.spec
    if spec.plant.sensors.type != "six_axis":
        return []
    design = _design_of(WrenchEstimatorDesign, spec.controller.wrench_estimator)
    T = 1.0 / spec.control_rate
    index = {ch.contact.name: i for i, ch in enumerate(channels)}
    groups = []
    for k, sensor in enumerate(plant.sensors.wrench_sensors):
        members = tuple(index[c.name] for c in plant.sensors.channels if c.sensor == sensor.name)
        frame = getattr(sensor, "frame", None)
        try:
            frame_id = None if frame is None else robot.frame_id(frame)
        except FrameNotFound as exc:
            raise loaded.error("plant.sensors.wrist_frame", str(exc)) from None
        stiffness = [channels[i].contact.stiffness for i in members]
        groups.append(
            WrenchGroup(
                k,
                members,
                ContactForceEstimator(design, T, stiffness),
                frame_id,
                np.asarray(sensor.point) if isinstance(sensor, EnvironmentForceSensor) else None,
            )
        )
    return groups


def _mujoco_plant(robot: RobotModel, **kwargs: Any) -> Any:
    from wbc.plant.mujoco import MujocoPlant  # optional: raises MujocoMissing without mujoco

    return MujocoPlant.from_robot(robot, **kwargs)


#: ``plant.engine`` → the plant's constructor (same arguments)
PLANTS: dict[str, Callable[..., Any]] = {
    "bundled": PinocchioPlant.from_robot,
    "mujoco": _mujoco_plant,
}


#: fault ``type`` → the plant's fault value type
FAULTS: dict[str, type] = {
    "surface_moved": SurfaceMoved,
    "surface_removed": SurfaceRemoved,
    "sensor_dropout": SensorDropout,
    "sensor_stuck": SensorStuck,
    "sensor_spike": SensorSpike,
}


def build_faults(loaded: LoadedScenario) -> FaultSchedule | None:
    """The plant's fault schedule from the ``faults:`` list (None without faults).

    Surfaces must be surfaces of the environment, channels the names of contacts; errors name the
    file, line and field.
    """
    spec = loaded.spec
    if not spec.faults:
        return None
    surfaces = [s.name for s in spec.environment.surfaces]
    channels = [c.name for c in spec.contacts]
    faults = []
    for i, f in enumerate(spec.faults):
        field = f"faults.{i}"
        if hasattr(f, "surface") and f.surface not in surfaces:
            raise loaded.error(
                f"{field}.surface",
                f"unknown surface '{f.surface}'; surfaces: {', '.join(surfaces) or '(none)'}",
            )
        if hasattr(f, "channel") and f.channel not in channels:
            raise loaded.error(
                f"{field}.channel",
                f"unknown force channel '{f.channel}'; channels (contact names): "
                f"{', '.join(channels) or '(none)'}",
            )
        cls = FAULTS[f.type]
        try:
            faults.append(cls(**f.model_dump(exclude={"type"})))
        except ConfigError as exc:
            raise loaded.error(f"{field}.{exc.field or 'type'}", exc.reason) from None
    return FaultSchedule(faults, surfaces, channels, 1.0 / spec.control_rate)


def _ideal_plant(spec: ScenarioSpec) -> Any:
    """The plant spec of an ideal variant: no mismatch, no friction, no noise."""
    from wbc.config import FrictionSpec, NoiseSpec

    return spec.plant.model_copy(
        update={
            "mass_scale": 1.0,
            "stiffness_scale": 1.0,
            "joint_friction": FrictionSpec(),
            "torque_noise": 0.0,
            "noise": NoiseSpec(),
        }
    )


def _per_joint(robot: RobotModel, f: Any, kind: str) -> Array | None:
    if f.source == "none":
        return None
    if f.source == "explicit":
        values = getattr(f, kind)
    else:
        friction = (robot.info.extra.get("notes") or {}).get("joint_friction", {})
        key = "viscous_Nms_per_rad" if kind == "viscous" else "stiction_Nm"
        values = friction.get(key)
        if not values:
            raise ConfigError(
                f"joint_friction.source: robot, but robots/{robot.name}/robot.yaml has no "
                f"notes.joint_friction.{key}",
                field="plant.joint_friction.source",
            )
    out = np.zeros(robot.nu)
    for joint, value in values.items():
        if joint not in robot.actuated_joint_names:
            raise ConfigError(
                f"unknown joint '{joint}'; joints: {', '.join(robot.actuated_joint_names)}",
                field=f"plant.joint_friction.{kind}.{joint}",
            )
        out[robot.joint_v_index(joint) - robot.n_base] = float(value) * f.scale
    return out


def _sunk_into_floor(
    robot: RobotModel, plant: PinocchioPlant, q0: Array, geometries: set[str]
) -> Array:
    """q0 lowered so that the supports' points on a level floor carry the weight at t = 0.

    Each simulated support point (``geometries``: the plant geometries of the supports) sinks by
    ``m g / (n k)`` (n points on level surfaces, k their smallest stiffness): the static
    deflection of the compliant floor, so the run does not start with a drop.
    """
    if not geometries or not robot.floating_base:
        return q0
    level = {
        s.name
        for s in plant.surfaces.values()
        if isinstance(s, Plane) and np.allclose(np.asarray(s.normal, dtype=float), [0.0, 0.0, 1.0])
    }
    pairs = [(g, surface) for g, surface in plant.pairs if g in geometries and surface in level]
    floors = [plant.surfaces[surface] for _, surface in pairs]
    points = [g for g, _ in pairs]
    if not floors or not points:
        return q0
    k = min(float(f.stiffness) for f in floors)
    mass = sum(inertia.mass for inertia in robot.model.inertias)
    depth = mass * abs(float(robot.model.gravity.linear[2])) / (len(points) * k)
    q = np.array(q0, dtype=float)
    q[2] -= depth
    return q


def preloaded_configuration(
    robot: RobotModel,
    plant: PinocchioPlant,
    channels: list[ContactChannel],
    q0: Array,
    supports: list[Support] | None = None,
    levels: Sequence[float] | None = None,
) -> Array:
    """q0 moved so that each contact already presses with its force reference at t = 0.

    Each contact is pushed into its surface by |f_d(0)| / k (the plant's surface stiffness: the
    world's initial condition, not the controller's knowledge), with the least-norm joint
    displacement of the contact rows; Newton steps on the gap of the contact geometry where the
    channel tracks one (the point of a capsule moves as the link turns), else on the normal
    coordinate of the contact point measured from the tangent pose. ``supports`` stay where
    they are (their rows are held at zero displacement). ``levels`` (one per channel, default
    1) scale the forces: a contact that starts released (level 0) only touches its surface.
    """
    names = [ch.contact.name for ch in channels]
    stiffness = []
    for ch in channels:
        channel = next(c for c in plant.sensors.channels if c.name == ch.contact.name)
        stiffness.append(plant.surfaces[channel.surface].stiffness)
    depth = np.array(
        [max(0.0, -ch.reference.value(0.0)) / k for ch, k in zip(channels, stiffness, strict=True)]
    )
    if levels is not None:
        depth *= np.asarray(levels, dtype=float)
    q = np.array(q0, dtype=float)

    def gaps(kin: Any) -> Array:
        return np.array(
            [
                ch.tracker(kin)
                if ch.tracker is not None
                else ch.contact.normal @ ch.contact.world_point(kin)
                for ch in channels
            ]
        )

    kin = robot.kinematics(q, np.zeros(robot.nv))
    start = gaps(kin)
    target = (
        np.array(
            [0.0 if ch.tracker is not None else s for ch, s in zip(channels, start, strict=True)]
        )
        - depth
    )
    for _ in range(4):
        kin = robot.kinematics(q, np.zeros(robot.nv))
        now = gaps(kin)
        rows = stack_contacts([ch.contact for ch in channels], kin)
        J = rows.J[[rows.channels.index(n) for n in names]]
        rhs = target - now
        if supports:
            J_s = np.vstack([s.terms(kin, s.frame_id(robot))[0] for s in supports])
            J = np.vstack([J_s, J])
            rhs = np.concatenate([np.zeros(J_s.shape[0]), rhs])
        dq = np.linalg.lstsq(J, rhs, rcond=None)[0]
        q = pin.integrate(robot.model, q, dq)
    return q


# --------------------------------------------------------------------------- everything
@dataclass
class Scenario:
    """A built scenario: every object the simulation loop needs.

    Attributes:
        loaded: the validated spec and where it came from.
        robot: the controller's model.
        q0: initial configuration.
        channels: contacts with their force controllers and references, priority order.
        tasks: motion tasks.
        controller: the whole-body controller.
        plant: the simulated world (its own model copy).
        wrench_groups: the six-axis sensors and their contact-force estimators (none without).

    """

    loaded: LoadedScenario
    robot: RobotModel
    q0: Array
    channels: list[ContactChannel]
    tasks: list[MotionTask]
    controller: Any
    plant: PinocchioPlant
    wrench_groups: list[WrenchGroup] = field(default_factory=list)
    supports: list[Support] = field(default_factory=list)
    schedule: SwitchSchedule | None = None

    @property
    def spec(self) -> ScenarioSpec:
        """The validated spec."""
        return self.loaded.spec


def build_scenario(
    scenario: str | LoadedScenario,
    *,
    controller: str | None = None,
    seed: int | None = None,
) -> Scenario:
    """Load (if needed) and build a scenario.

    Args:
        scenario: a bundled name, a path, or an already loaded scenario.
        controller: override of ``controller.type`` ("analytic" | "hqp").
        seed: override of ``plant.seed``.

    """
    loaded = load_scenario(scenario) if not isinstance(scenario, LoadedScenario) else scenario
    spec = loaded.spec
    if seed is not None:
        plant_spec = spec.plant.model_copy(update={"seed": int(seed)})
        loaded = dataclasses.replace(loaded, spec=spec.model_copy(update={"plant": plant_spec}))
        spec = loaded.spec
    try:
        robot = robots.load(spec.robot)
    except ConfigError as exc:
        raise loaded.error("robot", exc.reason) from None
    if robot.floating_base and not spec.supports and not spec.contacts:
        raise loaded.error(
            "supports",
            f"{robot.name} has a floating base and the scenario gives it neither a support nor "
            "a contact: nothing holds it up, it would free-fall. Add 'supports:' (e.g. the feet "
            "on the floor, type: plane, with the robot's sole geometries)",
        )
    try:
        q0 = initial_configuration(robot, spec.initial_pose, spec.base_pose)
    except (ConfigError, FrameNotFound) as exc:
        key = "base_pose" if spec.base_pose is not None and "base" in str(exc) else "initial_pose"
        raise loaded.error(key, str(exc)) from None
    try:
        supports = build_supports(loaded, robot)
        channels = build_contacts(loaded, robot, q0)
        plant = build_plant(loaded, robot, q0)
        support_geometries = {
            g.name
            for sp in spec.supports
            if sp.geometry is not None
            for g in expand_robot_info(_geometry_entry(robot, sp.geometry))
        }
        if support_geometries:  # the supports start loaded: no drop onto the floor at t = 0
            q0 = _sunk_into_floor(robot, plant, q0, support_geometries)
            plant.reset(PlantState.initial(q0))
        schedule = build_schedule(loaded, controller)
        if spec.preload:
            levels = (
                None
                if schedule is None
                else [schedule.level(ch.contact.name, 0.0) for ch in channels]
            )
            q0 = preloaded_configuration(robot, plant, channels, q0, supports, levels)
            plant.reset(PlantState.initial(q0))
            for ch in channels:  # contact points found at the tangent pose move with the links
                if ch.slides:
                    ch.tracker(robot.kinematics(q0, np.zeros(robot.nv)))
        tasks = build_tasks(loaded, robot, channels)
        ctrl = build_controller(loaded, robot, controller, supports)
        groups = build_wrench_groups(loaded, robot, plant, channels)
    except ConfigError as exc:
        if exc.file is None and loaded.path is not None:
            raise loaded.error(exc.field or "", exc.reason) from None
        raise
    return Scenario(loaded, robot, q0, channels, tasks, ctrl, plant, groups, supports, schedule)


def build_schedule(loaded: LoadedScenario, controller: str | None = None) -> SwitchSchedule | None:
    """The contact switches of ``schedule:`` (None without any), checked against the controller.

    The spec has checked names, times and order; a controller override (``--controller``) is
    checked here: switching supports needs the QP's normal-force bounds.
    """
    spec = loaded.spec
    if not spec.schedule:
        return None
    kind = controller or spec.controller.type
    supports = {s.name for s in spec.supports}
    for i, sw in enumerate(spec.schedule):
        if sw.target in supports and kind != "hqp":
            raise loaded.error(
                f"schedule.{i}.{'release' if sw.release is not None else 'engage'}",
                f"switching the support '{sw.target}' needs controller hqp (it ramps the "
                f"support's normal-force bound), got '{kind}'",
            )
    return schedule_from_spec(spec.schedule)
