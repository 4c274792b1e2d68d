"""What every whole-body controller returns, and the protocol they share."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from wbc.problem import ControlProblem
from wbc.rank import RankReport

Array = NDArray[np.float64]


@dataclass(frozen=True)
class LevelStatus:
    """One priority level after a solve.

    Attributes:
        name: level name ("contact", "motion", "effort", …).
        residual: norm of the level's residual ‖J q̈ + J̇q̇ − f*‖ (or the objective) .
        unit: unit of ``residual`` as text.
        active: names of the inequalities active at the solution.
        iterations: solver iterations (0 for closed-form levels).
        time_us: wall time of the level [µs].
        status: how the level was solved ("closed form", "qp", "qp (polished)", "qp (<back
            end>)" after a fallback, "failed: kept the higher levels' solution"); "" for the
            analytic controller.

    """

    name: str
    residual: float
    unit: str
    active: tuple[str, ...] = ()
    iterations: int = 0
    time_us: float = 0.0
    status: str = ""


@dataclass(frozen=True)
class ControlOutput:
    """Result of one controller tick.

    Attributes:
        tau: actuated joint torques Γ [N·m], shape (nu,).
        qdd: joint accelerations the controller's model predicts for ``tau`` [rad/s²], (nv,).
        ranks: rank diagnostics per level (contact first).
        levels: per-level status (residuals, active inequalities, solver work).
        rows_controlled: names of the contact rows that were controlled this tick.
        clipped: largest amount by which the solved torque exceeded a limit and was clipped
            into the box [N·m] (solver tolerance; 0 when nothing was clipped).
        support_wrenches: floating base: each support's wrench on the robot, world axes, at the
            support point [N; N·m] (plane (6,), point (3,)); empty for a fixed base.

    """

    tau: Array
    qdd: Array
    ranks: tuple[RankReport, ...] = ()
    levels: tuple[LevelStatus, ...] = ()
    rows_controlled: tuple[str, ...] = field(default_factory=tuple)
    clipped: float = 0.0
    support_wrenches: dict[str, Array] = field(default_factory=dict)

    @property
    def rank_event(self) -> bool:
        """Whether any level lost rank or was damped at this tick."""
        return any(r.deficient for r in self.ranks)


class LazyOutput(ControlOutput):
    """A :class:`ControlOutput` whose ``ranks`` and ``levels`` are built when first read.

    A compiled tick leaves its diagnostics in its kernel's buffer; a subclass says how to turn
    them into records (:meth:`_build_ranks`, :meth:`_build_levels`), and nothing is built for a
    tick whose diagnostics nobody reads. Instances are made with ``object.__new__`` and their
    ``__dict__`` filled directly (``_ranks`` and ``_levels`` None until read); assigning either
    field stores the value given.
    """

    def _build_ranks(self) -> tuple[RankReport, ...]:
        raise NotImplementedError

    def _build_levels(self) -> tuple[LevelStatus, ...]:
        raise NotImplementedError

    @property
    def ranks(self) -> tuple[RankReport, ...]:
        """Rank reports, contact first."""
        d = self.__dict__
        r = d["_ranks"]
        if r is None:
            r = d["_ranks"] = self._build_ranks()
        return r

    @ranks.setter
    def ranks(self, value: tuple[RankReport, ...]) -> None:
        self.__dict__["_ranks"] = value

    @property
    def levels(self) -> tuple[LevelStatus, ...]:
        """Each level's status."""
        d = self.__dict__
        lv = d["_levels"]
        if lv is None:
            lv = d["_levels"] = self._build_levels()
        return lv

    @levels.setter
    def levels(self, value: tuple[LevelStatus, ...]) -> None:
        self.__dict__["_levels"] = value


class WholeBodyController(Protocol):
    """Maps a :class:`ControlProblem` to joint torques; analytic and QP controllers both do."""

    def solve(self, problem: ControlProblem) -> ControlOutput:
        """Torques for one tick."""
        ...
