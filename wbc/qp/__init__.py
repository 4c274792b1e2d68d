"""Hierarchical (lexicographic) QP whole-body control.

- :mod:`wbc.qp.layout`: named blocks of the decision vector (q̈, τ, support forces).
- :mod:`wbc.qp.terms`: frozen value types (equalities, inequalities, objectives) that can check
  a solution.
- :mod:`wbc.qp.backends`: the only place that talks to proxsuite and qpsolvers.
- :mod:`wbc.qp.hierarchy`: the generic lexicographic solver (null-space parametrisation, slacks).
- :mod:`wbc.qp.box`: exact lexicographic least squares in the torque box (fixed base, active
  sets), used when the torque limits are the only inequalities and eq. (25) violates them.
- :mod:`wbc.qp.supports`: a support's contact-wrench cone (:class:`wbc.supports.Support`) on
  its wrench block.

The controller that builds these levels from a :class:`~wbc.problem.ControlProblem` is
:class:`wbc.controllers.hqp.HierarchicalQPController` (re-exported here, with
:class:`~wbc.controllers.hqp.ForceRateBounds`).

Example::

    ctrl = HierarchicalQPController(robot, backend="proxqp", joint_limit_horizon=0.1)
    out = ctrl.solve(problem)  # same ControlProblem as AnalyticController.solve
    for lv in out.levels:      # contact, motion, effort
        print(lv.name, f"{lv.residual:.2e} {lv.unit}", lv.active, lv.iterations, lv.time_us)
"""

from typing import TYPE_CHECKING, Any

from wbc.qp.backends import ProxQPBackend, QPBackend, QpsolversBackend, make_backend
from wbc.qp.hierarchy import HierarchicalSolver, HierarchySolution, Level, LevelSolution
from wbc.qp.layout import Layout
from wbc.qp.supports import Support
from wbc.qp.terms import Equality, Inequality, Objective

if TYPE_CHECKING:
    from wbc.controllers.hqp import ForceRateBounds, HierarchicalQPController

_CONTROLLER = ("ForceRateBounds", "HierarchicalQPController")


def __getattr__(name: str) -> Any:
    """The controller's names, imported on first use (wbc.controllers.hqp imports this package)."""
    if name in _CONTROLLER:
        from wbc.controllers import hqp

        return getattr(hqp, name)
    raise AttributeError(f"module 'wbc.qp' has no attribute {name!r}")


__all__ = [
    "Equality",
    "ForceRateBounds",
    "HierarchicalQPController",
    "HierarchicalSolver",
    "HierarchySolution",
    "Inequality",
    "Layout",
    "Level",
    "LevelSolution",
    "Objective",
    "ProxQPBackend",
    "QPBackend",
    "QpsolversBackend",
    "Support",
    "make_backend",
]
