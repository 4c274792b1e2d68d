"""Build a runnable scenario from a validated spec: robot, contacts, tasks, controllers, plant.

Specs come from :mod:`wbc.config`; every mapping from a YAML ``type`` to an object goes through an
explicit registry (``SIGNAL_BUILDERS``, ``TASK_BUILDERS``, ``CONTROLLERS``, ``PLANTS``,
``FAULTS``). Each builder is usable on its own, and :func:`build_scenario` wires them together.
Errors about a field carry the YAML file and line.

- :mod:`~wbc.scenario.signals`: reference signals;
- :mod:`~wbc.scenario.world`: the start pose, the surfaces, the robot's contact geometry;
- :mod:`~wbc.scenario.supports`: a floating base's rigid supports;
- :mod:`~wbc.scenario.contacts`: contacts and their channels (force controller, reference,
  tracker, fusion), checked for controllability;
- :mod:`~wbc.scenario.tasks`: motion tasks;
- :mod:`~wbc.scenario.controller`: the whole-body controller;
- :mod:`~wbc.scenario.plant`: the simulated world, its six-axis wrench groups and the preloaded
  start pose;
- :mod:`~wbc.scenario.faults`, :mod:`~wbc.scenario.schedule`: injected faults, contact switches;
- :mod:`~wbc.scenario.build`: :class:`Scenario` and :func:`build_scenario`.
"""

from wbc.scenario.build import Scenario, build_scenario
from wbc.scenario.contacts import ContactChannel, build_contacts
from wbc.scenario.controller import CONTROLLERS, build_controller
from wbc.scenario.faults import FAULTS, build_faults
from wbc.scenario.plant import (
    PLANTS,
    WrenchGroup,
    build_plant,
    build_wrench_groups,
    preloaded_configuration,
)
from wbc.scenario.schedule import build_schedule
from wbc.scenario.signals import SIGNAL_BUILDERS, build_signal
from wbc.scenario.supports import build_supports
from wbc.scenario.tasks import TASK_BUILDERS, build_tasks
from wbc.scenario.world import initial_configuration

__all__ = [
    "CONTROLLERS",
    "FAULTS",
    "PLANTS",
    "SIGNAL_BUILDERS",
    "TASK_BUILDERS",
    "ContactChannel",
    "Scenario",
    "WrenchGroup",
    "build_contacts",
    "build_controller",
    "build_faults",
    "build_plant",
    "build_scenario",
    "build_schedule",
    "build_signal",
    "build_supports",
    "build_tasks",
    "build_wrench_groups",
    "initial_configuration",
    "preloaded_configuration",
]
