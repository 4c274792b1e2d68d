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
- :mod:`wbc.qp.controller`: :class:`HierarchicalQPController`, interchangeable with the analytic
  controller (``solve(problem) -> ControlOutput``).

Example::

    ctrl = HierarchicalQPController(robot, backend="proxqp", joint_limit_horizon=0.1)
    out = ctrl.solve(problem)  # same ControlProblem as AnalyticController.solve
    for lv in out.levels:      # contact, motion, effort
        print(lv.name, f"{lv.residual:.2e} {lv.unit}", lv.active, lv.iterations, lv.time_us)
"""

from wbc.qp.backends import ProxQPBackend, QPBackend, QpsolversBackend, make_backend
from wbc.qp.controller import ForceRateBounds, HierarchicalQPController
from wbc.qp.hierarchy import HierarchicalSolver, HierarchySolution, Level, LevelSolution
from wbc.qp.layout import Layout
from wbc.qp.supports import Support
from wbc.qp.terms import Equality, Inequality, Objective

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
