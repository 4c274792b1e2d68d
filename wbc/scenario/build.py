"""A whole scenario: every builder wired together, from a bundled name or a path."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from wbc import robots
from wbc.config import LoadedScenario, ScenarioSpec, load_scenario
from wbc.controllers import WholeBodyController
from wbc.errors import ConfigError, FrameNotFound
from wbc.geometry import expand_robot_info
from wbc.model import RobotModel
from wbc.plant import PinocchioPlant, PlantState
from wbc.scenario.contacts import ContactChannel, build_contacts
from wbc.scenario.controller import build_controller
from wbc.scenario.plant import (
    WrenchGroup,
    build_plant,
    build_wrench_groups,
    preloaded_configuration,
    sunk_into_floor,
)
from wbc.scenario.schedule import build_schedule
from wbc.scenario.supports import build_supports
from wbc.scenario.tasks import build_tasks
from wbc.scenario.world import geometry_entry, initial_configuration
from wbc.schedule import SwitchSchedule
from wbc.supports import Support
from wbc.tasks import MotionTask

__all__ = ["Scenario", "build_scenario"]

Array = NDArray[np.float64]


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
    controller: WholeBodyController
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
            for g in expand_robot_info(geometry_entry(robot, sp.geometry))
        }
        if support_geometries:  # the supports start loaded: no drop onto the floor at t = 0
            q0 = sunk_into_floor(robot, plant, q0, support_geometries)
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
