"""The hierarchical QP whole-body controller, interchangeable with the analytic one.

:class:`HierarchicalQPController` holds what every base shares (rank policies, torque limits,
the soft joint-limit and force-rate levels, the back end and the lexicographic solver of
:mod:`wbc.qp.hierarchy`) and delegates a tick to its *formulation*, an object that owns the
decision vector's layout, the dynamics rows and how the torques are recovered:

- :class:`FixedBase`: x = q̈ (``Layout.fixed_base``); Γ = A q̈ + h with h = b + g + J_cᵀ f̂_c.
  Levels, in priority order:

  0. torque limits ``−τ_max ≤ A q̈ + h ≤ τ_max``, the only hard constraints: any Γ in the box is
     reachable (q̈ = A⁻¹(Γ − h)), so every level always has a feasible point;
  1. ``joint_limits`` (with a horizon T_h): ``q_min ≤ q + q̇ T_h + ½ q̈ T_h² ≤ q_max``, soft;
  2. ``contact_rate`` (only with :class:`ForceRateBounds`): ``|ḟ_c| ≤ ḟ_max`` predicted one
     horizon ahead with the spring model ``ḟ_c = k_s ϑ_c`` (eq. 14), soft;
  3. ``contact``: ``min ‖J_c' q̈ − t_c'‖²`` on the contact rows after the rank policy (eq. 12);
  4. ``motion``: ``min ‖J_m' q̈ − t_m'‖²`` on the motion rows after the rank policy;
  5. ``effort``: ``min (Γ − Γ_fix)ᵀ A⁻¹ (Γ − Γ_fix)`` (Γ_fix compensates measured forces on
     removed contact rows; 0 when none is removed).

  The rank policies are applied by :func:`wbc.controllers.analytic.resolve_priorities`, the
  function the analytic controller uses; with no inequality active the lexicographic optimum is
  its Γ of eq. (25). With ``closed_form`` (default) that Γ is returned when it satisfies every
  inequality; when only the torque box binds, the exact box solver (:mod:`wbc.qp.box`) runs;
  otherwise the levels are QPs started from that Γ clipped into the box. With the compiled
  kernels (:mod:`wbc.qp.kernels`) and no rank policy acting, the first two cases are one
  compiled call each after the analytic kernel (:meth:`FixedBase.tick`).
- :class:`FloatingReduced` (floating base, default): x = (q̈, f_s per support); the hard
  equalities are the 6 unactuated rows of the dynamics and the supports ``J_s q̈ = −J̇_s q̇``;
  τ is recovered from the actuated rows, so the torque limits are two-sided rows on x and the
  effort ``τᵀ W τ + w_f ‖f_s‖²`` (W = Φ* + κ P_n, the analytic controller's metric) a quadratic
  in x. The support-consistent chain of :mod:`wbc.controllers.floating` (the analytic
  controller's, same rank policies) is the lexicographic optimum when no inequality binds: its
  torque and wrenches are checked against the torque box and the support cones and returned
  without any QP (one compiled call when no level needs its rank policy,
  docs/performance.md §2.10). Otherwise one QR of the equality rows and one Cholesky give a
  null-space basis orthonormal in the effort's metric, on which the generic solver runs.
- :class:`FloatingFull`: x = (q̈, τ, f_s) with the whole dynamics as equalities (the same
  solution, slower; the agreement test uses it).

A level whose QP fails with every back end keeps the higher levels' solution (its status says
so); the final torque is clipped into the box to remove the solvers' tolerance, and the clip is
reported (``ControlOutput.clipped``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray
from scipy.linalg.lapack import dgeqrf, dorgqr, dpotrf, dpotrs, dtrtri, dtrtrs

from wbc import kernels
from wbc.controllers.analytic import (
    CompiledSolve,
    Priorities,
    cholesky,
    contact_residual,
    damping_limits,
    floating_residuals,
    floating_rows_controlled,
    motion_residual,
    resolve_priorities,
    rows_controlled,
    solve_compiled,
)
from wbc.controllers.base import ControlOutput, LazyOutput, LevelStatus
from wbc.controllers.floating import (
    ChainOutput,
    FloatingPriorities,
    SupportSet,
    compiled_chain,
    resolve_floating,
)
from wbc.errors import ConfigError
from wbc.model import RobotModel
from wbc.problem import ControlProblem, record
from wbc.qp import kernels as qp_kernels
from wbc.qp.backends import ProxQPBackend, QPBackend, make_backend
from wbc.qp.box import solve_box_levels
from wbc.qp.hierarchy import HierarchicalSolver, HierarchySolution, Level
from wbc.qp.layout import Layout
from wbc.qp.terms import Equality, Inequality, Objective, active_rows
from wbc.rank import LevelRows, RankReport, RankSettings
from wbc.supports import Support

Array = NDArray[np.float64]

#: (name, slack norm, active rows, iterations, status) of one solved level
_Record = tuple[str, float, tuple[str, ...], int, str]

#: a closed-form point may exceed an inequality by this much (then it is clipped) [row units]
_FEAS_TOL = 1e-9


@dataclass(frozen=True)
class ForceRateBounds:
    """Bounds on the contact-force rates, ``|ḟ_c,i| ≤ max_rate`` one horizon ahead.

    The prediction uses the spring model: ``ḟ_c(t + T_h) = k_s (ϑ_c + T_h ϑ̇_c)`` with
    ``ϑ̇_c = J_c q̈ + J̇_c q̇`` (eqs. 14, 12).

    Attributes:
        max_rate: ḟ_max [N/s] (N·m/s for moment rows), > 0.
        horizon: T_h [s], > 0 (typically the control period).
        channels: contact rows that are bounded; None bounds all of them.

    """

    max_rate: float
    horizon: float
    channels: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        if not (np.isfinite(self.max_rate) and self.max_rate > 0):
            raise ConfigError(f"max_rate must be > 0 [N/s], got {self.max_rate}", field="max_rate")
        if not (np.isfinite(self.horizon) and self.horizon > 0):
            raise ConfigError(f"horizon must be > 0 [s], got {self.horizon}", field="horizon")


class Formulation(Protocol):
    """How one kind of base writes the tick as a lexicographic problem on its decision vector."""

    layout: Layout

    def solve(self, problem: ControlProblem, cA: Array) -> ControlOutput:
        """One tick (``cA`` the lower Cholesky factor of A)."""
        ...

    def hard(self, problem: ControlProblem, h: Array) -> Inequality:
        """Hard inequalities on x (torque box, support cones), h = b + g + J_cᵀ f̂_c."""
        ...

    def embed_qdd(self, C: Array) -> Array:
        """Rows on q̈ written on the whole decision vector."""
        ...

    def support_wrenches(self) -> dict[str, Array]:
        """Each support's wrench at the last solve (empty for a fixed base)."""
        ...


class HierarchicalQPController:
    """Lexicographic QP over q̈ reproducing eq. (25), with inequalities and rank policies.

    Args:
        robot: the controller's model.
        contact_rank: rank policy of the contact level (Λ_c, eq. 6).
        motion_rank: rank policy of the motion level (Λ_m|c, eq. 19).
        backend: ``"daqp"`` (direct daqp, exact; default), ``"proxqp"`` (proxsuite dense,
            warm-started), ``"quadprog"``, ``"qpsolvers:<solver>"``, or a back-end object.
        torque_limits: True uses ``robot.torque_limits``, False disables them, an array gives
            symmetric limits [N·m], shape (nu,).
        joint_limit_horizon: T_h [s] of the (soft) joint-limit avoidance
            ``q_min ≤ q + q̇ T_h + ½ q̈ T_h² ≤ q_max``; None disables it.
        force_rate_bounds: bounds on the predicted contact-force rates, or None.
        closed_form: return eq. (25) without any QP when it satisfies every inequality
            (default); False solves every level as a QP (the equivalence tests use both).
        warm_start: warm-start each level from the previous tick.
        active_tol: distance to a bound under which an inequality is reported active.
        supports: rigid supports of a floating-base robot (their wrenches become QP variables).
        force_weight: floating base: weight of ‖f_s‖² [1/(N²)·(N/√kg)²] added to the effort
            ``τᵀ (Φ* + κ P_n) τ``; 0 (default) keeps the effort the analytic controller's metric
            (:mod:`wbc.controllers.floating`), so both agree where no inequality binds.
        damping_torque_limits: torques [N·m], (nu,), that each damped direction must not
            exceed; None uses ``robot.torque_limits`` (as the analytic controller does, so both
            damp alike whatever ``torque_limits`` the QP enforces).
        fallbacks: back ends tried in turn when ``backend`` fails on a level; None uses the
            other bundled back ends, then proxsuite at a relaxed tolerance.
        start_from_eq25: fixed base: start the QP levels from Γ of eq. (25) clipped into the
            box (default); False starts from Γ = h clipped (gravity and measured-force
            compensation only), a generic feasible point that leaves the QP all the work (tests).
        eliminate_tau: floating base: decision variables (q̈, f_s) with τ recovered from the
            actuated rows of the dynamics (default); False uses (q̈, τ, f_s) with the whole
            dynamics as equalities (same solution, several times slower).
        compiled: fixed base: the closed-form tick and the torque-box solver as compiled
            kernels (:mod:`wbc.qp.kernels`, after :func:`wbc.controllers.analytic.solve_compiled`)
            whenever no rank policy acts; False keeps the plain-numpy reference path. None
            follows :func:`wbc.kernels.compiled` (``WBC_COMPILED`` in the environment).

    Floating base: dynamics ``A q̈ + h = Sᵀτ + Σ J_sᵀ f_s`` and supports
    ``J_s q̈ + J̇_s q̇ = a_s`` (pose feedback, :class:`wbc.supports.Support`) are hard; the
    contact-force rows and one level per motion-task ``level`` follow in strict priority, after
    the rank policies of the analytic controller's support-consistent chain; the effort level
    minimises ``τᵀ (Φ* + κ P_n) τ + w_f ‖f_s‖²`` (Φ* the support-consistent torque-to-motion
    metric, P_n the projector on the supports' internal forces).

    """

    name = "hqp"

    def __init__(
        self,
        robot: RobotModel,
        *,
        contact_rank: RankSettings | None = None,
        motion_rank: RankSettings | None = None,
        backend: str | QPBackend = "daqp",
        torque_limits: bool | Array = True,
        joint_limit_horizon: float | None = None,
        force_rate_bounds: ForceRateBounds | None = None,
        closed_form: bool = True,
        warm_start: bool = True,
        active_tol: float = 1e-7,
        supports: Sequence[Support] = (),
        force_weight: float = 0.0,
        damping_torque_limits: Array | None = None,
        fallbacks: Sequence[QPBackend] | None = None,
        start_from_eq25: bool = True,
        eliminate_tau: bool = True,
        compiled: bool | None = None,
    ) -> None:
        self.support_set = SupportSet(robot, supports)
        supports = self.support_set.supports
        if not (np.isfinite(force_weight) and force_weight >= 0):
            raise ConfigError(f"force_weight must be ≥ 0, got {force_weight}", field="force_weight")
        self.robot = robot
        self.supports = supports
        self._support_ids = self.support_set.ids
        local = [s.local_rows() for s in supports]
        # (rows of all support cones, names of the torque rows and the cone rows)
        self._cones: tuple[int, tuple[str, ...]] = (
            sum(r[0].shape[0] for r in local),
            tuple(nm for r in local for nm in r[3]),
        )
        self.force_weight = float(force_weight)
        self.floating = robot.floating_base
        self.eliminate_tau = bool(eliminate_tau) and self.floating
        self.formulation: Formulation
        if not self.floating:
            self.formulation = FixedBase(self)
        elif self.eliminate_tau:
            self.formulation = FloatingReduced(self)
        else:
            self.formulation = FloatingFull(self)
        self.layout = self.formulation.layout
        self.last_solution: HierarchySolution | None = None
        self.contact_rank = contact_rank or RankSettings()
        self.motion_rank = motion_rank or RankSettings()
        self.damping_tau_max = damping_limits(robot, damping_torque_limits)
        self.backend = make_backend(backend, warm_start=warm_start)
        self.warm_start = bool(warm_start)
        if self.eliminate_tau and isinstance(backend, str) and backend == "proxqp":
            # the null-space bases of the levels change from tick to tick: warm-start from the
            # higher levels' point (z = 0) and the previous multipliers, not the previous z
            self.backend.zero_primal_start = True  # type: ignore[attr-defined]  # a ProxQPBackend
        self.force_rate_bounds = force_rate_bounds
        self.closed_form = bool(closed_form)
        self.start_from_eq25 = bool(start_from_eq25)
        self.active_tol = float(active_tol)
        if joint_limit_horizon is not None and not (
            np.isfinite(joint_limit_horizon) and joint_limit_horizon > 0
        ):
            raise ConfigError(
                f"joint_limit_horizon must be > 0 [s] or None, got {joint_limit_horizon}",
                field="joint_limit_horizon",
            )
        self.joint_limit_horizon = joint_limit_horizon
        if torque_limits is True:
            lim = np.array(robot.torque_limits, dtype=float)
        elif torque_limits is False:
            lim = np.full(robot.nu, np.inf)
        else:
            lim = np.asarray(torque_limits, dtype=float).reshape(-1)
            if lim.shape != (robot.nu,) or np.any(~(lim > 0)):
                raise ConfigError(
                    f"torque_limits must be True, False or {robot.nu} positive values [N·m], "
                    f"got {torque_limits}",
                    field="torque_limits",
                )
        self.tau_max: Array = lim
        joints = robot.actuated_joint_names
        self._tau_rows = np.flatnonzero(np.isfinite(lim))
        self._tau_every = len(self._tau_rows) == robot.nu
        self._tau_names = tuple(f"tau[{joints[i]}]" for i in self._tau_rows)
        self._cones = (self._cones[0], self._tau_names + self._cones[1])
        qlo, qhi = robot.q_lower, robot.q_upper
        iq = np.array([robot.joint_q_index(j) for j in joints], dtype=int)
        iv = np.array([robot.joint_v_index(j) for j in joints], dtype=int)
        finite = np.isfinite(qlo[iq]) | np.isfinite(qhi[iq])
        self._jl_q = iq[finite]
        self._jl_v = iv[finite]
        self._jl_names = tuple(f"q[{j}]" for j, f in zip(joints, finite, strict=True) if f)
        self._q_lo = qlo[self._jl_q]
        self._q_hi = qhi[self._jl_q]
        self._eye_jl = np.eye(robot.nv)[self._jl_v]
        if fallbacks is None:
            name = getattr(self.backend, "name", "")
            others = [b for b in ("daqp", "proxqp", "quadprog") if not name.endswith(b)]
            fallbacks = [make_backend(b, warm_start=False) for b in others]
            fallbacks.append(ProxQPBackend(eps_abs=1e-7, max_iter=5000, warm_start=False))
        self.solver = HierarchicalSolver(
            self.layout.n,
            self.backend,
            active_tol=active_tol,
            closed_form=closed_form,
            fallback=tuple(fallbacks),
            lazy_phase1=self.eliminate_tau,
        )
        self.compiled = kernels.compiled() if compiled is None else bool(compiled)
        if self.compiled:
            kernels.warm_up()
        self._fixed = self.formulation if isinstance(self.formulation, FixedBase) else None
        self._soft_configured = force_rate_bounds is not None or (
            joint_limit_horizon is not None and len(self._jl_v) > 0
        )
        self._tau_bound_names = (
            tuple(f"tau_max[{j}]" for j in joints),
            tuple(f"tau_min[{j}]" for j in joints),
        )

    def reset(self) -> None:
        """Forget warm starts (e.g. after a jump of the state) and the supports' held poses."""
        self.backend.reset()
        self.support_set.reset()
        if self._fixed is not None:
            self._fixed.box_start = None

    def solve(self, problem: ControlProblem) -> ControlOutput:
        """Joint torques for one tick, with rank reports and per-level status."""
        if self._fixed is not None:
            return self._fixed.tick(problem)
        return self.formulation.solve(problem, cholesky(problem.kin.A))

    def hard_constraints(self, problem: ControlProblem) -> Inequality:
        """Hard inequalities on x for this tick: the torque box (and support cones)."""
        c = problem.contact
        h = problem.bias + c.J.T @ problem.f_hat if c.m else problem.bias
        return self.formulation.hard(problem, h)

    def support_wrenches(self) -> dict[str, Array]:
        """Wrench of each support at the last solve, on the robot, world axes [N; N·m], (6,)."""
        return self.formulation.support_wrenches()

    # ------------------------------------------------------------------ shared levels
    def _joint_limit_level(self, problem: ControlProblem) -> Level | None:
        """Soft joint-limit avoidance on q̈ one horizon ahead, or None."""
        T = self.joint_limit_horizon
        if T is None or not len(self._jl_v):
            return None
        kin = problem.kin
        drift = kin.q[self._jl_q] + kin.v[self._jl_v] * T
        C = self.formulation.embed_qdd(self._eye_jl)
        lo = 2.0 * (self._q_lo - drift) / T**2
        hi = 2.0 * (self._q_hi - drift) / T**2
        return Level("joint_limits", None, Inequality.trusted(C, lo, hi, self._jl_names))

    def _rate_level(self, problem: ControlProblem) -> Level | None:
        bounds = self.force_rate_bounds
        contact = problem.contact
        if bounds is None or not contact.m:
            return None
        if bounds.channels is None:
            rows = np.arange(contact.m)
        else:
            unknown = [c for c in bounds.channels if c not in contact.channels]
            if unknown:
                raise ConfigError(
                    f"force_rate_bounds channels {unknown} not among {contact.channels}",
                    field="force_rate_bounds.channels",
                )
            rows = np.array([contact.channels.index(c) for c in bounds.channels], dtype=int)
        k = contact.stiffness[rows]
        T = bounds.horizon
        # ḟ(t+T) = k ϑ + k T (J q̈ + J̇q̇)  ∈ [−ḟ_max, ḟ_max]
        C = (k * T)[:, None] * contact.J[rows]
        offset = k * contact.velocity[rows] + k * T * contact.drift[rows]
        R = bounds.max_rate
        names = tuple(f"fdot[{contact.channels[i]}]" for i in rows)
        C = self.formulation.embed_qdd(C)
        return Level("contact_rate", None, Inequality(C, -R - offset, R - offset, names))

    def _soft_levels(self, problem: ControlProblem) -> list[Level]:
        return [lv for lv in (self._joint_limit_level(problem), self._rate_level(problem)) if lv]

    # ------------------------------------------------------------------ tick

    def _clip_to_box(self, tau: Array) -> tuple[Array, float]:
        """``tau`` clipped into the torque box (solver tolerance), and its largest excess [N·m]."""
        if not len(self._tau_rows):
            return tau, 0.0
        worst = float((np.abs(tau) - self.tau_max).max())
        if worst <= 0.0:
            return tau, 0.0
        return np.clip(tau, -self.tau_max, self.tau_max), worst

    def _all_tau_names(self) -> tuple[str, ...]:
        names: tuple[str, ...] | None = self.__dict__.get("_all_tau_names_cache")
        if names is None:
            names = tuple(f"tau[{j}]" for j in self.robot.actuated_joint_names)
            self.__dict__["_all_tau_names_cache"] = names
        return names


class _FixedOutput(LazyOutput):
    """A compiled fixed-base tick: rank reports and level statuses built on first read.

    Same fields and values as the output the numpy path builds. ``ranks`` come from the
    analytic kernel's buffer (:class:`wbc.controllers.analytic.CompiledSolve`); ``levels``
    from the residuals and effort the kernels computed and their bound flags (+1 at an upper
    bound, −1 at a lower one, per torque).
    """

    def _build_ranks(self) -> tuple[RankReport, ...]:
        """Rank reports, contact first (both levels full rank)."""
        return self.__dict__["_fast"].ranks()

    def _build_levels(self) -> tuple[LevelStatus, ...]:
        """Contact, motion and effort status."""
        return _fixed_statuses(*self.__dict__["_spec"])


def _fixed_statuses(
    residuals: tuple[float, float, float],
    flags: Sequence[Array | None],
    iterations: Sequence[int],
    statuses: Sequence[str],
    names: tuple[tuple[str, ...], tuple[str, ...]],
    dt: float,
) -> tuple[LevelStatus, ...]:
    """Contact, motion and effort :class:`LevelStatus` records (active rows from bound flags)."""
    out = []
    for i, (name, unit) in enumerate(_UNITS):
        f = flags[i]
        active: tuple[str, ...] = ()
        if f is not None and (f != 0.0).any():
            hi = [names[0][j] for j in np.flatnonzero(f > 0.0)]
            lo = [names[1][j] for j in np.flatnonzero(f < 0.0)]
            active = (*hi, *lo)
        out.append(
            record(
                LevelStatus,
                name=name,
                residual=float(residuals[i]),
                unit=unit,
                active=active,
                iterations=int(iterations[i]),
                time_us=dt,
                status=statuses[i],
            )
        )
    return tuple(out)


_UNITS = (("contact", "m/s²"), ("motion", "task units/s²"), ("effort", "N/√kg"))


class FixedBase:
    """Fixed base: x = q̈, τ = A q̈ + h (levels in the module docstring)."""

    def __init__(self, ctrl: HierarchicalQPController) -> None:
        self.ctrl = ctrl
        self.layout = Layout.fixed_base(ctrl.robot.nv)
        #: the torque-box solver's last answer when the previous tick needed it (warm start)
        self.box_start: Array | None = None

    def embed_qdd(self, C: Array) -> Array:
        """The rows as they are (x is q̈)."""
        return C

    def support_wrenches(self) -> dict[str, Array]:
        """A fixed base has no supports."""
        return {}

    def hard(self, problem: ControlProblem, h: Array) -> Inequality:
        """The torque box on Γ = A q̈ + h."""
        c = self.ctrl
        kin = problem.kin
        n = self.layout.n
        if not len(c._tau_rows):
            return Inequality.trusted(np.zeros((0, n)), np.zeros(0), np.zeros(0), ())
        rows = c._tau_rows
        every = c._tau_every  # all rows bounded: whole arrays instead of gathers
        lim = c.tau_max if every else c.tau_max[rows]
        h_r = h if every else h[rows]
        C = kin.A if every else kin.A[rows]
        return Inequality.trusted(C, -lim - h_r, lim - h_r, c._tau_names)

    def _task_levels(self, pr: Priorities) -> list[Level]:
        """Contact and motion levels on the rows the rank policies kept."""
        out = []
        for name, rows in (("contact", pr.contact), ("motion", pr.motion)):
            out.append(Level(name, _least_squares(rows) if rows.J.shape[0] else None))
        return out

    def tick(self, problem: ControlProblem) -> ControlOutput:
        """One tick, compiled where it can be (else :meth:`solve`).

        With both levels full rank (no rank policy acts), no soft level and ``closed_form``:
        eq. (25) from the analytic kernel (:func:`wbc.controllers.analytic.solve_compiled`),
        then one compiled test of the torque box (:func:`wbc.qp.kernels.box_check`). Inside
        the box that is the answer; when a limit binds, the levels in Γ go through the exact
        box solver in one compiled call (:func:`wbc.qp.kernels.box_tick`), started from the
        previous tick's answer when it came from there. Statuses and rank reports are built
        when first read. Same results as :meth:`solve` (the numpy path) to rounding.
        """
        c = self.ctrl
        if not (c.compiled and c.closed_form) or c._soft_configured:
            return self.solve(problem, cholesky(problem.kin.A))
        t0 = time.perf_counter()
        prev, self.box_start = self.box_start, None
        fast = solve_compiled(problem, c.contact_rank, c.motion_rank)
        if fast is None:  # a rank policy acts: the numpy path applies it
            self.box_start = prev
            return self.solve(problem, cholesky(problem.kin.A), t0=t0, try_compiled=False)
        A = problem.kin.A
        check = np.empty(A.shape[0] + 2)
        inside = qp_kernels.box_check(A, fast.Gamma, c.tau_max, _FEAS_TOL, c.active_tol, check)
        c.last_solution = None
        if inside == 0 and check[1] <= 0.0:
            res_c, res_m = fast.residuals
            flags = check[2:]
            spec = ((res_c, res_m, check[0]), (flags,) * 3, (0, 0, 0), ("closed form",) * 3)
            return self._lazy(problem, fast, fast.Gamma, fast.qdd, spec, t0)
        if inside == 1 and math.isfinite(float(fast.Gamma @ fast.Gamma)):
            out = self._box_tick(problem, fast, prev, t0)
            if out is not None:
                return out
        pr = fast.priorities()
        cA = cholesky(A)
        if inside == 0:  # within the tolerance of a limit: clipped into the box
            records: list[_Record] = [(name, 0.0, (), 0, "closed form") for name in _LEVELS]
            return self._output(problem, pr, fast.Gamma, fast.qdd, cA, records, t0)
        return self._qp_levels(problem, pr, cA, [], t0)

    def _lazy(
        self,
        problem: ControlProblem,
        fast: CompiledSolve,
        tau: Array,
        qdd: Array,
        spec: tuple[object, ...],
        t0: float,
    ) -> ControlOutput:
        """The output of a compiled tick; ``spec`` is (residuals, flags, iterations, statuses)."""
        out = object.__new__(_FixedOutput)
        out.__dict__.update(
            tau=tau,
            qdd=qdd,
            rows_controlled=problem.contact.channels,
            clipped=0.0,
            support_wrenches={},
            _fast=fast,
            _spec=(*spec, self.ctrl._tau_bound_names, (time.perf_counter() - t0) * 1e6 / 3),
            _ranks=None,
            _levels=None,
        )
        return out

    def _box_tick(
        self, problem: ControlProblem, fast: CompiledSolve, prev: Array | None, t0: float
    ) -> ControlOutput | None:
        """The torque-box levels in one compiled call (:func:`wbc.qp.kernels.box_tick`).

        Returns None if a level hit the iteration limit.
        """
        c = self.ctrl
        kin = problem.kin
        contact, motion = problem.contact, problem.motion
        nv = kin.A.shape[0]
        m, k = contact.m, motion.k
        present = (m > 0, k > 0, True)
        buf = np.empty(2 * nv + 3)
        info = np.empty((sum(present), nv + 2))
        start = prev if prev is not None and c.warm_start else fast.Gamma
        qp_kernels.box_tick(
            kin.A,
            contact.J,
            contact.drift,
            problem.f_star_c,
            motion.J,
            motion.drift,
            motion.f_star,
            fast.block("Ainv_JcT", nv) if m else np.zeros((nv, 0)),
            fast.block("Ainv_JmT", nv) if k else np.zeros((nv, 0)),
            fast.block("t_c"),
            fast.block("t_m"),
            fast.block("h"),
            c.tau_max,
            start,
            4 * nv + 8,
            buf,
            info,
        )
        if not info[:, 1].all():
            return None
        tau = buf[:nv]
        self.box_start = tau.copy()
        rows = iter(info)
        per = [next(rows) if p else None for p in present]
        spec = (
            buf[2 * nv :],
            [None if r is None else r[2:] for r in per],
            [0 if r is None else int(r[0]) for r in per],
            ["no rows" if r is None else "active set" for r in per],
        )
        return self._lazy(problem, fast, tau, buf[nv : 2 * nv], spec, t0)

    def solve(
        self,
        problem: ControlProblem,
        cA: Array,
        *,
        t0: float | None = None,
        try_compiled: bool = True,
    ) -> ControlOutput:
        """One tick: eq. (25) if it fits, else the exact box solver, else the QP levels."""
        c = self.ctrl
        if t0 is None:
            t0 = time.perf_counter()
        prev, self.box_start = self.box_start, None
        pr = resolve_priorities(
            problem,
            cA,
            c.contact_rank,
            c.motion_rank,
            c.damping_tau_max,
            compiled=try_compiled and c.compiled,
        )
        soft = c._soft_levels(problem)
        lim = c.tau_max
        bounded = len(c._tau_rows) > 0
        Gamma = pr.Gamma
        if c.closed_form:
            ok = not bounded or bool(np.all(np.abs(Gamma) <= lim + _FEAS_TOL))
            for lv in soft:
                if not ok:
                    break
                ok = bool(np.all(lv.inequalities.violation(pr.qdd) <= _FEAS_TOL))
            if ok:
                c.last_solution = None
                records: list[_Record] = [(name, 0.0, (), 0, "closed form") for name in _LEVELS]
                return self._output(problem, pr, Gamma, pr.qdd, cA, records, t0)
            if not soft:
                out = self._solve_box(problem, pr, cA, t0, prev)
                if out is not None:
                    return out
        return self._qp_levels(problem, pr, cA, soft, t0)

    def _qp_levels(
        self, problem: ControlProblem, pr: Priorities, cA: Array, soft: list[Level], t0: float
    ) -> ControlOutput:
        """Every level through the generic lexicographic solver."""
        c = self.ctrl
        A = problem.kin.A
        lim = c.tau_max
        Gamma = pr.Gamma
        h = pr.h
        levels = [
            *soft,
            *self._task_levels(pr),
            Level("effort", Objective.quadratic(2.0 * A, 2.0 * pr.h_kept)),
        ]
        Gamma0 = Gamma if c.start_from_eq25 else h
        start = dpotrs(cA, np.clip(Gamma0, -lim, lim) - h, lower=1)[0]
        sol = c.solver.solve(levels, hard=self.hard(problem, h), context=problem, start=start)
        c.last_solution = sol
        qdd = sol.x
        return self._output(problem, pr, A @ qdd + h, qdd, cA, _records(sol), t0)

    def _solve_box(
        self, problem: ControlProblem, pr: Priorities, cA: Array, t0: float, prev: Array | None
    ) -> ControlOutput | None:
        """The levels as least squares in Γ under the torque box, by exact active sets.

        The active-set iterations start from ``prev`` (the previous tick's answer, when it
        came from here and ``warm_start``; its bounds are the likely active set), else from
        eq. (25) clipped into the box; the optimum is unique (the effort level is strictly
        convex), so the start changes the work, not the answer. Returns None if a level hit
        the iteration limit (the QP levels then take over).
        """
        c = self.ctrl
        h = pr.h
        lim = c.tau_max
        names, levels = [], []
        for name, rows in (("contact", pr.contact), ("motion", pr.motion)):
            if rows.J.shape[0]:
                M = rows.Ainv_JT.T  # J' A⁻¹: J' q̈ = t' ⇔ J' A⁻¹ Γ = t' + J' A⁻¹ h
                names.append(name)
                levels.append((M, rows.target + M @ h))
        L_inv = dtrtri(np.tril(cA), lower=1)[0]
        names.append("effort")  # ‖Γ − Γ_fix‖²_{A⁻¹} = ‖L⁻¹ (Γ − Γ_fix)‖², A = L Lᵀ
        levels.append((L_inv, L_inv @ (h - pr.h_kept)))
        start = np.clip(pr.Gamma if prev is None or not c.warm_start else prev, -lim, lim)
        # (upper, lower, iterations) of each level
        held: list[tuple[Sequence[int], Sequence[int], int]] = []
        if c.compiled:
            n = len(lim)
            M = np.ascontiguousarray(np.concatenate([lv[0] for lv in levels]))
            r = np.concatenate([lv[1] for lv in levels])
            sizes = np.array([lv[0].shape[0] for lv in levels], dtype=float)
            Gamma = np.empty(n)
            info = np.empty((len(levels), n + 2))
            qp_kernels.box_levels(M, r, sizes, -lim, lim, start, 4 * n + 8, Gamma, info)
            if not info[:, 1].all():
                return None
            for row in info:
                flags = row[2:]
                upper = np.flatnonzero(flags > 0.0).tolist()
                held.append((upper, np.flatnonzero(flags < 0.0).tolist(), int(row[0])))
        else:
            Gamma, results = solve_box_levels(levels, -lim, lim, start)
            if not all(res.converged for res in results):
                return None
            held = [(res.upper, res.lower, res.iterations) for res in results]
        self.box_start = Gamma.copy()
        qdd = dpotrs(cA, Gamma - h, lower=1)[0]
        hi_names, lo_names = c._tau_bound_names
        by_name = dict(zip(names, held, strict=True))
        records: list[_Record] = []
        for name in _LEVELS:
            hit = by_name.get(name)
            if hit is None:
                records.append((name, 0.0, (), 0, "no rows"))
                continue
            upper, lower, iterations = hit
            active = tuple(hi_names[i] for i in upper) + tuple(lo_names[i] for i in lower)
            records.append((name, 0.0, active, iterations, "active set"))
        c.last_solution = None
        return self._output(problem, pr, Gamma, qdd, cA, records, t0)

    def _output(
        self,
        problem: ControlProblem,
        pr: Priorities,
        Gamma: Array,
        qdd: Array,
        cA: Array,
        records: list[tuple[str, float, tuple[str, ...], int, str]],
        t0: float,
    ) -> ControlOutput:
        """Clip Γ into the box (solver tolerance), recompute q̈ if clipped, build the output."""
        c = self.ctrl
        Gamma, clipped = c._clip_to_box(Gamma)
        if clipped:
            qdd = dpotrs(cA, Gamma - pr.h, lower=1)[0]
        statuses = self._statuses(problem, records, qdd, Gamma, cA, t0)
        return ControlOutput(
            tau=Gamma,
            qdd=qdd,
            ranks=pr.ranks,
            levels=statuses,
            rows_controlled=rows_controlled(problem, pr),
            clipped=clipped,
        )

    def _statuses(
        self,
        problem: ControlProblem,
        records: list[tuple[str, float, tuple[str, ...], int, str]],
        qdd: Array,
        tau: Array,
        cA: Array,
        t0: float,
        W_tau: Array | None = None,
    ) -> tuple[LevelStatus, ...]:
        """Per-level status; residuals recomputed on every original row at the final q̈."""
        c = self.ctrl
        if W_tau is None:
            effort = math.sqrt(max(float(tau @ dpotrs(cA, tau, lower=1)[0]), 0.0))
        else:
            t_a = tau[c.robot.n_base :]
            effort = math.sqrt(max(float(t_a @ W_tau @ t_a), 0.0))
        residuals = {
            "contact": (contact_residual(problem, qdd), "m/s²"),
            "motion": (motion_residual(problem, qdd), "task units/s²"),
            "effort": (effort, "N/√kg"),
        }
        dt = (time.perf_counter() - t0) * 1e6 / max(1, len(records))
        out = []
        tau_active: tuple[str, ...] | None = None  # the torque rows at a bound, found once
        for name, slack, active, iterations, status in records:
            if name in residuals:
                residual, unit = residuals[name]
            else:  # soft inequality levels: the violation they settled on
                residual = slack
                unit = "N/s" if name == "contact_rate" else "rad/s²"
            if not active and status == "closed form" and W_tau is None and len(c._tau_rows):
                if tau_active is None:
                    tau_active = active_rows(
                        tau, -c.tau_max, c.tau_max, c._all_tau_names(), c.active_tol
                    )
                active = tau_active
            out.append(LevelStatus(name, residual, unit, active, iterations, dt, status))
        return tuple(out)


class _Floating:
    """What both floating-base formulations share: q̈ embedding, support wrenches, output."""

    layout: Layout

    def __init__(self, ctrl: HierarchicalQPController) -> None:
        self.ctrl = ctrl
        self._f: Array | None = None  # the supports' stacked wrenches at the last solve

    def embed_qdd(self, C: Array) -> Array:
        """Rows on q̈, zero on the other blocks."""
        return self.layout.embed("qdd", C)

    def support_wrenches(self) -> dict[str, Array]:
        """Wrench of each support at the last solve, on the robot, world axes [N; N·m]."""
        if self._f is None:
            return {}
        return self.ctrl.support_set.split(self._f)

    def _forces_of(self, x: Array) -> Array:
        """The stacked support wrenches of a solution x."""
        lay = self.layout
        parts = [x[lay.force(s.name)] for s in self.ctrl.supports]
        return np.concatenate(parts) if parts else np.zeros(0)

    def _embed(self, obj: Objective) -> Objective:
        """A q̈-objective written on the full decision vector."""
        lay = self.layout
        H = g = None
        if obj.H is not None:
            H = np.zeros((lay.n, lay.n))
            H[lay["qdd"], lay["qdd"]] = obj.H
        if obj.g is not None:
            g = np.zeros(lay.n)
            g[lay["qdd"]] = obj.g
        A = None if obj.A is None else lay.embed("qdd", obj.A)
        return Objective(A=A, b=obj.b, H=H, g=g, names=obj.names)

    def _floating_levels(self, pr: FloatingPriorities) -> list[Level]:
        """The contact and motion levels of the support-consistent chain, on q̈."""
        return [
            Level(name, self._embed(_least_squares(rows)) if rows.J.shape[0] else None)
            for name, rows in pr.levels
        ]

    def _cones(self, problem: ControlProblem, C: Array, lo: Array, hi: Array, r0: int) -> None:
        """The support cones (world axes) into rows ``r0…`` of ``C``, ``lo``, ``hi``."""
        c = self.ctrl
        kin = problem.kin
        lay = self.layout
        for sup, fid in zip(c.supports, c._support_ids, strict=True):
            kl, ku = c.support_set.cone_bounds(sup)  # with a scheduled normal-force bound
            k = len(kl)
            C[r0 : r0 + k, lay.force(sup.name)] = sup.world_rows(kin, fid)
            lo[r0 : r0 + k] = kl
            hi[r0 : r0 + k] = ku
            r0 += k

    def _output(
        self,
        problem: ControlProblem,
        pr: FloatingPriorities,
        records: list[_Record],
        qdd: Array,
        tau: Array,
        effort: float,
        clipped: float,
        t0: float,
    ) -> ControlOutput:
        by_name = {lv.name: lv for lv in floating_residuals(pr, qdd)}
        dt = (time.perf_counter() - t0) * 1e6 / max(1, len(records))
        statuses = []
        for name, slack, active, iterations, status in records:
            lv = by_name.get(name)
            if lv is not None:
                residual, unit = lv.residual, lv.unit
            elif name == "effort":
                residual, unit = effort, "N/√kg"
            else:  # soft inequality levels: the violation they settled on
                residual = slack
                unit = "N/s" if name == "contact_rate" else "rad/s²"
            statuses.append(LevelStatus(name, residual, unit, active, iterations, dt, status))
        return ControlOutput(
            tau=tau,
            qdd=qdd,
            ranks=pr.ranks,
            levels=tuple(statuses),
            rows_controlled=floating_rows_controlled(problem, pr),
            clipped=clipped,
            support_wrenches=self.support_wrenches(),
        )


def _effort_value(tau: Array, W_tau: Array) -> float:
    """√(τᵀ W τ) [N/√kg]."""
    return float(np.sqrt(max(float(tau @ W_tau @ tau), 0.0)))


class FloatingReduced(_Floating):
    """Floating base with τ eliminated: x = (q̈, f_s per support), τ from the actuated rows.

    Hard equalities: the unactuated rows of the dynamics, ``A_b q̈ + h_b = Σ J_s,bᵀ f_s``, and
    the supports ``J_s q̈ = a_s − J̇_s q̇``. The actuated rows give ``τ = T x + t`` with
    ``T = [A_a, −J_s,aᵀ …]`` and ``t = h_a``, so the torque box is a pair of bounds on T x and
    the effort ``τᵀ W τ + w_f ‖f_s‖²`` (W = Φ* + κ P_n) is a quadratic in x: the same
    lexicographic problem as the (q̈, τ, f_s) formulation, on fewer variables.
    """

    def __init__(self, ctrl: HierarchicalQPController) -> None:
        super().__init__(ctrl)
        nv = ctrl.robot.nv
        self.layout = Layout((("qdd", nv), *((f"force:{s.name}", s.dim) for s in ctrl.supports)))
        self._tau_bound: Array | None = None  # |τ| bound of the closed-form check (first use)
        self._box: Array | None = None  # the same bound on every row (inf: none), for the kernel

    def _box_bound(self) -> Array:
        """|τ_i| bound of the closed-form check (limit + tolerance; inf where unbounded), (nu,)."""
        bound = self._box
        if bound is None:
            c = self.ctrl
            bound = np.full(c.robot.nu, np.inf)
            bound[c._tau_rows] = c.tau_max[c._tau_rows] + _FEAS_TOL
            bound.setflags(write=False)
            self._box = bound
        return bound

    def _closed_form_fits(self, problem: ControlProblem, pr: FloatingPriorities) -> bool:
        """Whether the chain's torque is in the box and every support wrench in its cone."""
        c = self.ctrl
        if len(c._tau_rows):
            tau = pr.Gamma if c._tau_every else pr.Gamma[c._tau_rows]
            if self._tau_bound is None:
                lim = c.tau_max if c._tau_every else c.tau_max[c._tau_rows]
                self._tau_bound = lim + _FEAS_TOL
            if (np.abs(tau) > self._tau_bound).any():
                return False
        kin = problem.kin
        r0 = 0
        for sup, fid in zip(c.supports, c._support_ids, strict=True):
            d = sup.dim
            kl, ku = c.support_set.cone_bounds(sup)
            y = sup.local_rows()[0] @ sup.local_wrench(kin, fid, pr.f_s[r0 : r0 + d])
            if (y > ku + _FEAS_TOL).any() or (y < kl - _FEAS_TOL).any():
                return False
            r0 += d
        return True

    def hard(self, problem: ControlProblem, h: Array) -> Inequality:
        """The torque box on ``τ = T x + t`` and the support cones."""
        J_all = self.ctrl.support_set.rows(problem.kin)[0]
        T, t_a = self._torque_map(problem, problem.kin.robot.n_base, h, J_all)
        return self._hard(problem, T, t_a)

    def _torque_map(
        self, problem: ControlProblem, nb: int, h: Array, J_all: Array
    ) -> tuple[Array, Array]:
        """(T, t): the actuated rows of the dynamics, τ = T x + t (J_all: the support rows)."""
        c = self.ctrl
        lay = self.layout
        nv = c.robot.nv
        T = np.empty((c.robot.nu, lay.n))
        T[:, :nv] = problem.kin.A[nb:]
        T[:, nv:] = -J_all[:, nb:].T  # the force blocks follow q̈ in the supports' order
        return T, h[nb:]

    def _hard(self, problem: ControlProblem, T: Array, t_a: Array) -> Inequality:
        c = self.ctrl
        cones = c._cones
        m_tau = len(c._tau_rows)
        n = self.layout.n
        C = np.zeros((m_tau + cones[0], n))
        lo = np.empty(m_tau + cones[0])
        hi = np.empty(m_tau + cones[0])
        if m_tau:
            rows = c._tau_rows
            lim = c.tau_max if c._tau_every else c.tau_max[rows]
            t_r = t_a if c._tau_every else t_a[rows]
            C[:m_tau] = T if c._tau_every else T[rows]
            np.subtract(-lim, t_r, out=lo[:m_tau])
            np.subtract(lim, t_r, out=hi[:m_tau])
        self._cones(problem, C, lo, hi, m_tau)
        return Inequality.trusted(C, lo, hi, cones[1])

    def solve(self, problem: ControlProblem, cA: Array) -> ControlOutput:
        """One tick: the support-consistent chain if it fits every inequality, else the QPs.

        The chain (:func:`wbc.controllers.floating.resolve_floating`) is the exact
        lexicographic optimum when its torque is in the box and its wrenches in their cones
        (and no soft level is configured); with the kernels on, the chain and that check are
        one compiled call (:func:`wbc.controllers.floating.compiled_chain`) whenever no level
        needs its rank policy, the numpy chain otherwise. When the point does not fit, one QR of
        the equality rows gives x = x0 + Z z; Z is made orthonormal in the effort's metric and
        x0 the effort minimiser (:func:`_effort_basis`), and the generic solver runs on that
        basis.
        """
        c = self.ctrl
        t0 = time.perf_counter()
        kin = problem.kin
        J_all, c_all, _ = c.support_set.rows(kin)
        soft = c._soft_levels(problem)
        if c.closed_form and not soft and kernels.compiled():
            chain = compiled_chain(
                problem, J_all, c_all, c.contact_rank, c.motion_rank, c.support_set,
                self._box_bound(), _FEAS_TOL,
            )  # fmt: skip
            if chain is not None and chain.fits:
                c.last_solution = None
                self._f = chain.f_s
                dt = (time.perf_counter() - t0) * 1e6 / (len(chain.names) + 1)
                return ChainOutput.of(
                    chain, c.support_set, problem.contact.channels, "closed form", dt
                )
        pr = resolve_floating(problem, cA, J_all, c_all, c.contact_rank, c.motion_rank)
        if c.closed_form and not soft and self._closed_form_fits(problem, pr):
            c.last_solution = None
            self._f = pr.f_s
            records: list[_Record] = [
                (name, 0.0, (), 0, "closed form") for name, _ in (*pr.levels, ("effort", None))
            ]
            # the chain's torque has no internal-force part: τᵀ W τ = ‖w‖²
            effort = float(np.sqrt(pr.w @ pr.w))
            return self._output(problem, pr, records, pr.qdd, pr.Gamma, effort, 0.0, t0)
        h = pr.space.h
        lay = self.layout
        robot = c.robot
        nv, nb = robot.nv, robot.n_base
        n = lay.n
        T, t_a = self._torque_map(problem, nb, h, J_all)
        m_eq = nb + c.support_set.m
        E = np.zeros((m_eq, n))
        E[:nb, :nv] = kin.A[:nb]
        E[:nb, nv:] = -J_all[:, :nb].T  # the force blocks follow q̈ in the supports' order
        E[nb:, :nv] = J_all
        e = np.empty(m_eq)
        e[:nb] = -h[:nb]
        e[nb:] = c_all
        hard = self._hard(problem, T, t_a)
        # effort τᵀ W τ + w_f ‖f‖², W = Lbᵀ Lb (the analytic controller's metric)
        Lb = pr.space.effort_root
        W_tau = Lb.T @ Lb
        basis = _effort_basis(E, e, T, t_a, Lb, nv, c.force_weight, c.solver.null_rtol)
        WT = W_tau @ T
        H = T.T @ WT
        H += H.T
        if c.force_weight:
            idx = np.arange(nv, n)
            H[idx, idx] += 2.0 * c.force_weight
        g = 2.0 * (WT.T @ t_a)
        levels = [*soft, *self._floating_levels(pr), Level("effort", Objective.quadratic(H, g))]
        sol = c.solver.solve(
            levels, hard=hard, hard_eq=Equality(E, e, ()), context=problem, eq_basis=basis
        )
        c.last_solution = sol
        x = sol.x
        self._f = self._forces_of(x)
        tau = T @ x + t_a
        tau, clipped = c._clip_to_box(tau)  # q̈ and the wrenches keep the QP's values
        effort = _effort_value(tau, W_tau)
        return self._output(problem, pr, _records(sol), x[:nv], tau, effort, clipped, t0)


class FloatingFull(_Floating):
    """Floating base with x = (q̈, τ, f_s per support) and the whole dynamics as equalities."""

    def __init__(self, ctrl: HierarchicalQPController) -> None:
        super().__init__(ctrl)
        robot = ctrl.robot
        self.layout = Layout.floating_base(
            robot.nv, robot.nu, [(s.name, s.dim) for s in ctrl.supports]
        )

    def hard(self, problem: ControlProblem, h: Array) -> Inequality:
        """The box on the τ block and the support cones."""
        c = self.ctrl
        cones = c._cones
        m_tau = len(c._tau_rows)
        lay = self.layout
        C = np.zeros((m_tau + cones[0], lay.n))
        lo = np.empty(m_tau + cones[0])
        hi = np.empty(m_tau + cones[0])
        if m_tau:
            rows = c._tau_rows
            lim = c.tau_max if c._tau_every else c.tau_max[rows]
            C[:m_tau, lay["tau"]] = np.eye(c.robot.nu)[rows]
            lo[:m_tau] = -lim
            hi[:m_tau] = lim
        self._cones(problem, C, lo, hi, m_tau)
        return Inequality.trusted(C, lo, hi, cones[1])

    def _dynamics(self, problem: ControlProblem, h: Array) -> Equality:
        """Hard equalities: A q̈ − Sᵀτ − Σ J_sᵀ f_s = −h and J_s q̈ = −J̇_s q̇."""
        c = self.ctrl
        kin = problem.kin
        lay = self.layout
        nv = c.robot.nv
        rows = [np.zeros((nv, lay.n))]
        rows[0][:, lay["qdd"]] = kin.A
        rows[0][:, lay["tau"]] = -c.robot.S.T
        rhs = [-h]
        names = [f"dyn[{i}]" for i in range(nv)]
        J_all, c_all, _ = c.support_set.rows(kin)
        r = 0
        for sup in c.supports:
            d = sup.dim
            J_s = J_all[r : r + d]
            rows[0][:, lay.force(sup.name)] = -J_s.T
            rows.append(lay.embed("qdd", J_s))
            rhs.append(c_all[r : r + d])
            names += [f"support[{sup.name}/{k}]" for k in range(d)]
            r += d
        return Equality(np.vstack(rows), np.concatenate(rhs), tuple(names))

    def solve(self, problem: ControlProblem, cA: Array) -> ControlOutput:
        """One tick: every level through the generic solver on (q̈, τ, f_s)."""
        c = self.ctrl
        t0 = time.perf_counter()
        kin = problem.kin
        J_all, c_all, _ = c.support_set.rows(kin)
        pr = resolve_floating(problem, cA, J_all, c_all, c.contact_rank, c.motion_rank)
        h = pr.space.h
        lay = self.layout
        Lb = pr.space.effort_root
        W_tau = Lb.T @ Lb
        H = np.zeros((lay.n, lay.n))
        H[lay["tau"], lay["tau"]] = 2.0 * W_tau
        for sup in c.supports:
            blk = lay.force(sup.name)
            H[blk, blk] = 2.0 * c.force_weight * np.eye(sup.dim)
        levels = [
            *c._soft_levels(problem),
            *self._floating_levels(pr),
            Level("effort", Objective.quadratic(H, np.zeros(lay.n))),
        ]
        sol = c.solver.solve(
            levels, hard=self.hard(problem, h), hard_eq=self._dynamics(problem, h), context=problem
        )
        c.last_solution = sol
        self._f = self._forces_of(sol.x)
        qdd = sol.x[lay["qdd"]]
        tau = sol.x[lay["tau"]]
        tau, clipped = c._clip_to_box(tau)  # q̈ and the wrenches keep the QP's values
        effort = _effort_value(tau, W_tau)
        return self._output(problem, pr, _records(sol), qdd, tau, effort, clipped, t0)


_LEVELS = ("contact", "motion", "effort")


def _records(sol: HierarchySolution) -> list[tuple[str, float, tuple[str, ...], int, str]]:
    """(name, slack norm, active, iterations, status) of each level of a hierarchy solve."""
    return [
        (lv.name, float(np.linalg.norm(lv.slack)), lv.active, lv.iterations, lv.status)
        for lv in sol.levels
    ]


def _effort_basis(
    E: Array, e: Array, T: Array, t: Array, Lb: Array, nv: int, w_f: float, rtol: float
) -> tuple[Array, Array] | None:
    """The effort minimiser on ``E x = e`` and a null-space basis orthonormal in its metric.

    Effort ``τᵀ W τ + w_f ‖f‖²`` with ``τ = T x + t``, ``W = Lbᵀ Lb``, f = ``x[nv:]``. One QR
    of Eᵀ (unpivoted: its basis moves continuously with the state, which keeps the back end's
    warm starts meaningful) and one Cholesky of the reduced Hessian. With ``Zᵀ H Z = I`` and
    x0 the effort minimiser, the effort at ``x0 + Z z`` is ``const + ½‖z‖²``: the
    minimum-norm closed form of each least-squares level is then its least-effort minimiser,
    which keeps the support wrenches inside their cones whenever the final answer is. Returns
    None (the solver's own pivoted QR) if E is rank-deficient or the effort is not positive
    definite on its null space.
    """
    m = E.shape[0]
    if not m:
        return None
    Q, R = _qr_full(E.T)
    d = np.abs(np.diag(R))
    if d.min() <= rtol * max(1.0, float(d.max())):
        return None
    x0 = Q[:, :m] @ dtrtrs(R, e, lower=0, trans=1)[0]
    Z = Q[:, m:]
    G = Lb @ (T @ Z)  # W^½ T Z
    Zf = Z[nv:]
    Hz = G.T @ G  # ½ of the effort's Hessian in z
    Hz += w_f * (Zf.T @ Zf)
    Hz *= 2.0
    L, info = dpotrf(Hz, lower=1)
    if info != 0:
        return None
    L = np.tril(L)
    # gradient of the effort at x0 in z: 2 (Gᵀ W^½ τ0 + w_f Zfᵀ f0)
    gz = 2.0 * (G.T @ (Lb @ (T @ x0 + t)) + w_f * (Zf.T @ x0[nv:]))
    Li = dtrtri(L, lower=1)[0]
    Li = np.tril(Li)
    Zh = Z @ Li.T  # Zhᵀ H Zh = I
    x0 = x0 - Zh @ (Li @ gz)
    return x0, Zh


def _qr_full(M: Array) -> tuple[Array, Array]:
    """``M = Q [R; 0]`` for a tall M (p × k, p ≥ k): Q (p × p) orthogonal, R (k × k) upper.

    Raw LAPACK (dgeqrf + dorgqr), without scipy.linalg.qr's wrapper (docs/performance.md §3.2).
    """
    p, k = M.shape
    a, tau, _, info = dgeqrf(M)
    if info != 0:  # pragma: no cover - LAPACK failure on a small finite matrix
        raise np.linalg.LinAlgError(f"dgeqrf failed (info {info})")
    full = np.zeros((p, p))
    full[:, :k] = a
    Q, _, info = dorgqr(full, tau)
    if info != 0:  # pragma: no cover
        raise np.linalg.LinAlgError(f"dorgqr failed (info {info})")
    return Q, np.triu(a[:k])


def _prioritised_chain(
    basis: tuple[Array, Array], levels: Sequence[tuple[str, LevelRows]], nv: int, rtol: float
) -> Array | None:
    """Each level in the null space of the ones above, then the smallest ‖z‖: x = x0 + Z z.

    The levels' rows are full rank after their rank policies, so each is met exactly (one QR
    per level). No inequality is looked at. Returns None when a level turns out rank-deficient
    in z (the generic solver then decides).
    """
    x0, Z = basis
    Zq = Z[:nv]
    q0 = x0[:nv]
    z = np.zeros(Z.shape[1])
    N: Array | None = None
    for _, rows in levels:
        k = rows.J.shape[0]
        if not k:
            continue
        M = rows.J @ Zq
        r = rows.target - rows.J @ q0 - M @ z
        if N is not None:
            M = M @ N
        p = M.shape[1]
        if k > p:
            return None
        Q, R = _qr_full(M.T)
        d = np.abs(np.diag(R))
        if d.min() <= rtol * max(1.0, float(d.max())):
            return None
        y = Q[:, :k] @ dtrtrs(R, r, lower=0, trans=1)[0]
        z = z + (y if N is None else N @ y)
        N = Q[:, k:] if N is None else N @ Q[:, k:]
    return x0 + Z @ z


def _least_squares(rows: LevelRows) -> Objective:
    """``‖J' q̈ − t'‖²`` of a level after its rank policy."""
    return Objective(A=rows.J, b=rows.target, names=())
