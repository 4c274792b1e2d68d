"""wbc: multi-contact force control and whole-body control (Park & Khatib, Robotica 2008).

The data flows one way: robot model → contacts and tasks → controller → torques → plant → log
→ metrics, plots and viewer. The usual entry points::

    import wbc
    scenario = wbc.build_scenario("puma560_two_contacts")     # YAML → robot, contacts, plant …
    log = wbc.Simulation(scenario).run(duration=3.0)          # the closed loop
    print(wbc.format_table(wbc.compute_metrics(log)))

and, for controllers on their own, :class:`RobotModel` (``wbc.robots.load``), :class:`Contact`,
the motion tasks, :class:`AnalyticController` and :class:`HierarchicalQPController`.
"""

from wbc import robots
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
from wbc.tasks import (
    CoMTask,
    FrameOrientation,
    FramePosition,
    JointTask,
    LinkPointAxis,
    PostureTask,
)

__version__ = "0.1.0"

__all__ = [
    "AnalyticController",
    "CoMTask",
    "ConfigError",
    "Contact",
    "ContactType",
    "ControlOutput",
    "ControlProblem",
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
