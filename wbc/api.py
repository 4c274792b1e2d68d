"""One controller tick in one call: kinematics, stacked rows, the problem and the torques.

:class:`Controller` holds a robot, its contacts, its motion tasks and a whole-body controller;
:meth:`Controller.step` turns a state (q, v, t) and the force commands into torques::

    ctl = wbc.Controller(robot, contacts, tasks)  # hierarchical QP by default
    out = ctl.step(q, v, t, f_star_c={"table": -0.3}, f_hat={"table": -8.0})
    out.tau  # joint torques [N·m]

It is the long-hand path of :func:`wbc.problem.stack_contacts`, :func:`wbc.problem.stack_tasks`,
:func:`wbc.problem.build_problem` and the controller's ``solve``, and gives the same torques. The
contacts are stacked in priority order (:func:`wbc.problem.order_contacts`, stable); the force
commands are given per contact row, by name or as an array in :attr:`Controller.channels` order.
A task binds its references (a ``None`` target holds the start value) on its first use.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import TypeAlias

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wbc.contacts import Contact
from wbc.controllers import ControlOutput, WholeBodyController
from wbc.errors import ConfigError, InvalidState
from wbc.model import RobotModel
from wbc.problem import (
    ControlProblem,
    build_problem,
    order_contacts,
    stack_contacts,
    stack_tasks,
)
from wbc.supports import Support
from wbc.tasks import MotionTask

__all__ = ["Controller", "RowValues"]

Array = NDArray[np.float64]

#: Values per contact row: a mapping row name → value (missing rows 0), or an array in
#: :attr:`Controller.channels` order.
RowValues: TypeAlias = Mapping[str, float] | ArrayLike


class Controller:
    """A robot's contacts and motion tasks under one whole-body controller, stepped per tick.

    Args:
        robot: the controller's model.
        contacts: the controlled contacts (stacked in priority order, 0 first).
        tasks: the motion tasks, in order (their level and weight from
            :meth:`wbc.tasks.MotionTask.prioritise`).
        solver: the whole-body controller (e.g. ``wbc.AnalyticController(robot)``), or its
            class, built as ``solver(robot, supports=supports)``; default
            :class:`wbc.HierarchicalQPController`.
        supports: floating base: the rigid supports given to a ``solver`` class (an instance
            brings its own).

    Attributes:
        robot: the controller's model.
        contacts: the contacts; edit between ticks to add or remove one.
        tasks: the motion tasks; edit between ticks to add or remove one.
        solver: the whole-body controller.

    """

    def __init__(
        self,
        robot: RobotModel,
        contacts: Iterable[Contact] = (),
        tasks: Iterable[MotionTask] = (),
        *,
        solver: WholeBodyController | type | None = None,
        supports: Sequence[Support] = (),
    ) -> None:
        self.robot = robot
        self.contacts: list[Contact] = list(contacts)
        self.tasks: list[MotionTask] = list(tasks)
        if solver is None:
            from wbc.qp import HierarchicalQPController  # the QP stack loads on first use

            solver = HierarchicalQPController
        if isinstance(solver, type):
            built: WholeBodyController = solver(robot, supports=tuple(supports))
        elif tuple(supports):
            raise ConfigError(
                "supports are given to a solver class; a solver instance brings its own",
                field="supports",
            )
        else:
            built = solver
        self.solver = built

    @property
    def channels(self) -> tuple[str, ...]:
        """Names of the contact rows in stacking order (the order of array force commands)."""
        return tuple(name for c in order_contacts(self.contacts) for name in c.channels)

    def problem(
        self,
        q: ArrayLike,
        v: ArrayLike,
        t: float = 0.0,
        *,
        f_star_c: RowValues | None = None,
        f_hat: RowValues | None = None,
        tau_known: ArrayLike | None = None,
    ) -> ControlProblem:
        """The control problem of one tick (what :meth:`step` solves).

        Args:
            q: configuration, shape (nq,).
            v: generalized velocity, shape (nv,).
            t: time [s] (the tasks' references are read at ``t``).
            f_star_c: commanded contact-row accelerations ϑ̇_c* [m/s², rad/s²] (from the force
                controllers), per row; None: zero (hold each contact row still).
            f_hat: measured contact forces [N, N·m] (pressing is negative, docs/design.md §1),
                per row; None: zero.
            tau_known: a known generalized force (:class:`wbc.problem.ControlProblem`); None:
                none.

        Raises:
            InvalidState: a state or a command of the wrong shape, NaN or infinite, or a row name
                that is not a contact row.

        """
        kin = self.robot.kinematics(np.asarray(q, dtype=float), np.asarray(v, dtype=float))
        contact = stack_contacts(order_contacts(self.contacts), kin)
        motion = stack_tasks(self.tasks, kin, t)
        known = None if tau_known is None else np.asarray(tau_known, dtype=float)
        return build_problem(
            kin,
            contact,
            motion,
            _rows(f_star_c, contact.channels, "f_star_c"),
            _rows(f_hat, contact.channels, "f_hat"),
            known,
        )

    def step(
        self,
        q: ArrayLike,
        v: ArrayLike,
        t: float = 0.0,
        *,
        f_star_c: RowValues | None = None,
        f_hat: RowValues | None = None,
        tau_known: ArrayLike | None = None,
    ) -> ControlOutput:
        """Torques for one tick: :meth:`problem` solved by the controller.

        Takes the arguments of :meth:`problem`; returns the controller's
        :class:`wbc.controllers.ControlOutput` (``tau`` [N·m], shape (nu,), the predicted q̈,
        the rank reports and the per-level status).
        """
        problem = self.problem(q, v, t, f_star_c=f_star_c, f_hat=f_hat, tau_known=tau_known)
        return self.solver.solve(problem)


def _rows(values: RowValues | None, channels: tuple[str, ...], what: str) -> Array:
    """``values`` as an array in ``channels`` order (a mapping's missing rows are 0)."""
    if values is None:
        return np.zeros(len(channels))
    if isinstance(values, Mapping):
        unknown = [name for name in values if name not in channels]
        if unknown:
            rows = ", ".join(channels) or "(none)"
            raise InvalidState(f"{what}: unknown contact row '{unknown[0]}'; rows: {rows}")
        return np.array([float(values.get(name, 0.0)) for name in channels])
    return np.asarray(values, dtype=float)
