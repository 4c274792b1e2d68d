"""The simulated world from the spec (surfaces, sensors, friction, faults) and its start pose.

:func:`build_plant` builds the plant (the bundled simulator, or MuJoCo through the ``PLANTS``
registry keyed by ``plant.engine``); :func:`build_wrench_groups` the estimators of its six-axis
sensors; :func:`preloaded_configuration` solves (Newton steps on the contact gaps) for the pose
at which each contact already presses with its force reference at t = 0.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from wbc.config import FrictionSpec, LoadedScenario, NoiseSpec, PlantSpec, ScenarioSpec
from wbc.errors import ConfigError, FrameNotFound
from wbc.force_control.wrench_estimation import ContactForceEstimator, WrenchEstimatorDesign
from wbc.geometry import Capsule, Sphere, expand_robot_info
from wbc.model import Kinematics, RobotModel
from wbc.plant import (
    Actuation,
    EnvironmentForceSensor,
    ForceChannel,
    ForceNoise,
    PinocchioPlant,
    Plane,
    PlantState,
    WristForceSensor,
)
from wbc.problem import stack_contacts
from wbc.scenario.contacts import ContactChannel, design_of
from wbc.scenario.faults import build_faults
from wbc.scenario.world import contact_geometry, geometry_entry, surface_plane
from wbc.supports import Support

__all__ = [
    "PLANTS",
    "WrenchGroup",
    "build_plant",
    "build_wrench_groups",
    "preloaded_configuration",
    "sunk_into_floor",
]

Array = NDArray[np.float64]


def build_plant(loaded: LoadedScenario, robot: RobotModel, q0: Array) -> PinocchioPlant:
    """The simulated world: the plant's own copy of the robot, surfaces, sensors, friction."""
    spec = loaded.spec
    p = spec.plant
    if p.ideal:
        p = _ideal_plant(spec)
    surfaces = [surface_plane(spec, s.name, p.stiffness_scale) for s in spec.environment.surfaces]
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
            parts = expand_robot_info(geometry_entry(robot, sp.geometry))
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
        geometries[c.geometry] = contact_geometry(robot, c.geometry)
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
        plane = surface_plane(spec, c.surface)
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
                s.name, s.surface, point=surface_plane(spec, s.surface).point, **six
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
    design = design_of(WrenchEstimatorDesign, spec.controller.wrench_estimator)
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


def _ideal_plant(spec: ScenarioSpec) -> PlantSpec:
    """The plant spec of an ideal variant: no mismatch, no friction, no noise."""
    return spec.plant.model_copy(
        update={
            "mass_scale": 1.0,
            "stiffness_scale": 1.0,
            "joint_friction": FrictionSpec(),
            "torque_noise": 0.0,
            "noise": NoiseSpec(),
        }
    )


def _per_joint(robot: RobotModel, f: FrictionSpec, kind: str) -> Array | None:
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


def sunk_into_floor(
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

    def gaps(kin: Kinematics) -> Array:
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
