"""wbc: multi-contact force control and whole-body control (Park & Khatib, Robotica 2008).

The data flows one way: robot model → contacts and tasks → controller → torques → plant → log
→ metrics, plots and viewer. The usual entry points::

    import wbc
    scenario = wbc.build_scenario("puma560_two_contacts")     # YAML → robot, contacts, plant …
    log = wbc.Simulation(scenario).run(duration=3.0)          # the closed loop
    print(wbc.format_table(wbc.compute_metrics(log)))

and, for controllers on their own, :class:`RobotModel` (``wbc.robots.load``), :class:`Contact`,
the motion tasks, :class:`Controller` (one tick in one call: ``Controller(robot, contacts,
tasks).step(q, v, t, …)``), :class:`AnalyticController` and :class:`HierarchicalQPController`.
"""

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the names below, imported on first use (``import wbc`` stays cheap)
    from wbc import robots
    from wbc.api import Controller
    from wbc.config import load_scenario
    from wbc.contacts import Contact, ContactType
    from wbc.controllers import AnalyticController, ControlOutput
    from wbc.errors import (
        ConfigError,
        FrameNotFound,
        InvalidState,
        QPInfeasible,
        RankDeficient,
        SolverError,
        UnstableSimulation,
        WbcError,
    )
    from wbc.log import RunLog
    from wbc.model import Kinematics, RobotModel
    from wbc.problem import ControlProblem, build_problem, stack_contacts, stack_tasks
    from wbc.qp import HierarchicalQPController
    from wbc.rank import RankPolicy, RankSettings
    from wbc.report import compute_metrics, format_table
    from wbc.scenario import Scenario, build_scenario
    from wbc.simulation import Simulation
    from wbc.supports import Support
    from wbc.tasks import (
        CoMTask,
        FrameOrientation,
        FramePosition,
        JointTask,
        LinkPointAxis,
        PostureTask,
    )

__version__ = "0.1.0"

# name -> module: ``import wbc`` loads none of pinocchio, scipy or proxsuite until a name is used,
# so `wbc validate` refuses a bad file before the numerical stack is imported
_LAZY = {
    "AnalyticController": "wbc.controllers",
    "ConfigError": "wbc.errors",
    "Contact": "wbc.contacts",
    "ContactType": "wbc.contacts",
    "ControlOutput": "wbc.controllers",
    "Controller": "wbc.api",
    "ControlProblem": "wbc.problem",
    "FrameNotFound": "wbc.errors",
    "HierarchicalQPController": "wbc.qp",
    "InvalidState": "wbc.errors",
    "Kinematics": "wbc.model",
    "QPInfeasible": "wbc.errors",
    "RankDeficient": "wbc.errors",
    "RankPolicy": "wbc.rank",
    "RankSettings": "wbc.rank",
    "RobotModel": "wbc.model",
    "RunLog": "wbc.log",
    "Support": "wbc.supports",
    "Scenario": "wbc.scenario",
    "Simulation": "wbc.simulation",
    "SolverError": "wbc.errors",
    "UnstableSimulation": "wbc.errors",
    "WbcError": "wbc.errors",
    "CoMTask": "wbc.tasks",
    "FrameOrientation": "wbc.tasks",
    "FramePosition": "wbc.tasks",
    "JointTask": "wbc.tasks",
    "LinkPointAxis": "wbc.tasks",
    "PostureTask": "wbc.tasks",
    "build_problem": "wbc.problem",
    "build_scenario": "wbc.scenario",
    "compute_metrics": "wbc.report",
    "format_table": "wbc.report",
    "load_scenario": "wbc.config",
    "stack_contacts": "wbc.problem",
    "stack_tasks": "wbc.problem",
}


def __getattr__(name: str) -> Any:
    """Import a public name's module on first use."""
    if name == "robots":
        return importlib.import_module("wbc.robots")
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'wbc' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    """The public names."""
    return sorted(__all__)


__all__ = [
    "AnalyticController",
    "CoMTask",
    "ConfigError",
    "Contact",
    "ContactType",
    "ControlOutput",
    "ControlProblem",
    "Controller",
    "FrameNotFound",
    "FrameOrientation",
    "FramePosition",
    "HierarchicalQPController",
    "InvalidState",
    "JointTask",
    "Kinematics",
    "LinkPointAxis",
    "PostureTask",
    "QPInfeasible",
    "RankDeficient",
    "RankPolicy",
    "RankSettings",
    "RobotModel",
    "RunLog",
    "Scenario",
    "Simulation",
    "SolverError",
    "Support",
    "UnstableSimulation",
    "WbcError",
    "__version__",
    "build_problem",
    "build_scenario",
    "compute_metrics",
    "format_table",
    "load_scenario",
    "robots",
    "stack_contacts",
    "stack_tasks",
]
