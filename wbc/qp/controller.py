"""Hierarchical QP whole-body controller, interchangeable with the analytic one.

Fixed base: the decision vector is x = q̈ (``Layout.fixed_base``); Γ = A q̈ + h with
h = b + g + J_cᵀ f̂_c is recovered afterwards. Levels, in priority order:

0. torque limits ``−τ_max ≤ A q̈ + h ≤ τ_max``, the only hard constraints: any Γ in the box is
   reachable (q̈ = A⁻¹(Γ − h)), so every level always has a feasible point;
1. ``joint_limits`` (with a horizon T_h): ``q_min ≤ q + q̇ T_h + ½ q̈ T_h² ≤ q_max``, soft: its
   violation is minimised within the box;
2. ``contact_rate`` (only with :class:`ForceRateBounds`): ``|ḟ_c| ≤ ḟ_max`` predicted one
   horizon ahead with the spring model ``ḟ_c = k_s ϑ_c`` (eq. 14), soft;
3. ``contact``: ``min ‖J_c' q̈ − t_c'‖²`` on the contact rows after the rank policy (eq. 12);
4. ``motion``: ``min ‖J_m' q̈ − t_m'‖²`` on the motion rows after the rank policy;
5. ``effort``: ``min (Γ − Γ_fix)ᵀ A⁻¹ (Γ − Γ_fix)`` (Γ_fix compensates measured forces on
   removed contact rows; 0 when none is removed).

The rank policies are applied by :func:`wbc.controllers.analytic.resolve_priorities`, the same
function the analytic controller uses; with no inequality active the lexicographic optimum is
then exactly its Γ of eq. (25). With ``closed_form`` (default) that Γ is computed first and
returned when it satisfies every inequality; otherwise the levels are solved as QPs, starting
from that Γ clipped into the box. A level whose QP fails with every back end keeps the higher
levels' solution (its status says so); the final torque is clipped into the box to remove the
solvers' tolerance, and the clip is reported (``ControlOutput.clipped``).

Floating base (default, ``eliminate_tau=True``): x = (q̈, f_s per support); the hard equalities
are the 6 unactuated rows of the dynamics and the supports ``J_s q̈ = −J̇_s q̇``; τ is recovered
from the actuated rows, so the torque limits are two-sided rows on x and the effort
``τᵀ (S A⁻¹ Sᵀ) τ + w_f ‖f_s‖²`` a quadratic in x. One QR of the equality rows and one Cholesky
give a null-space basis orthonormal in the effort's metric; without a binding inequality the
levels are then one minimum-norm prioritised least-squares solve (no QP); otherwise the generic
solver runs on the same basis. ``eliminate_tau=False`` keeps x = (q̈, τ, f_s) with the full
dynamics as equalities (the same solution, slower; the agreement test uses it). The same levels
on the same rows either way (the rank decisions use Λ⁻¹ = J A⁻¹ Jᵀ without the supports).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.linalg.lapack import dgeqrf, dorgqr, dpotrf, dpotrs, dtrtri, dtrtrs

from wbc.controllers.analytic import (
    Priorities,
    cholesky,
    contact_residual,
    damping_limits,
    floating_residuals,
    floating_rows_controlled,
    motion_residual,
    resolve_priorities,
    rows_controlled,
)
from wbc.controllers.base import ControlOutput, LevelStatus
from wbc.controllers.floating import FloatingPriorities, SupportSet, resolve_floating
from wbc.errors import ConfigError
from wbc.model import RobotModel
from wbc.problem import ControlProblem
from wbc.qp.backends import ProxQPBackend, QPBackend, make_backend
from wbc.qp.box import solve_box_levels
from wbc.qp.hierarchy import HierarchicalSolver, HierarchySolution, Level
from wbc.qp.layout import Layout
from wbc.qp.terms import Equality, Inequality, Objective, active_rows
from wbc.rank import LevelRows, RankSettings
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


class HierarchicalQPController:
    """Lexicographic QP over q̈ reproducing eq. (25), with inequalities and rank policies.

    Args:
        robot: the controller's model.
        contact_rank: rank policy of the contact level (Λ_c, eq. 6).
        motion_rank: rank policy of the motion level (Λ_m|c, eq. 19).
        backend: ``"proxqp"`` (proxsuite dense, warm-started; default), ``"daqp"``,
            ``"quadprog"``, ``"qpsolvers:<solver>"``, or a back-end object.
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
        backend: str | QPBackend = "proxqp",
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
        if not self.floating:
            self.layout = Layout.fixed_base(robot.nv)
        elif self.eliminate_tau:
            self.layout = Layout(
                (("qdd", robot.nv), *((f"force:{s.name}", s.dim) for s in supports))
            )
        else:
            self.layout = Layout.floating_base(
                robot.nv, robot.nu, [(s.name, s.dim) for s in supports]
            )
        self.last_solution: HierarchySolution | None = None
        self.contact_rank = contact_rank or RankSettings()
        self.motion_rank = motion_rank or RankSettings()
        self.damping_tau_max = damping_limits(robot, damping_torque_limits)
        self.backend = make_backend(backend, warm_start=warm_start)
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

    def reset(self) -> None:
        """Forget warm starts (e.g. after a jump of the state) and the supports' held poses."""
        self.backend.reset()
        self.support_set.reset()

    # ------------------------------------------------------------------ pieces
    def hard_constraints(self, problem: ControlProblem) -> Inequality:
        """Hard inequalities on x for this tick: the torque box (and support cones)."""
        return self._hard(problem, problem.bias + problem.J_c.T @ problem.f_hat)

    def _hard(self, problem: ControlProblem, h: Array) -> Inequality:
        """:meth:`hard_constraints` with h = b + g + J_cᵀ f̂_c [N·m] already computed."""
        kin = problem.kin
        Cs, ls, us = [], [], []
        names: tuple[str, ...] = ()
        lay = self.layout
        if len(self._tau_rows):
            rows = self._tau_rows
            every = self._tau_every  # all rows bounded: whole arrays instead of gathers
            lim = self.tau_max if every else self.tau_max[rows]
            if self.floating:  # box on the τ block
                Cs.append(lay.embed("tau", np.eye(self.robot.nu)[rows]))
                ls.append(-lim)
                us.append(lim.copy())
            else:  # τ = A q̈ + h
                h_r = h if every else h[rows]
                Cs.append(kin.A if every else kin.A[rows])
                ls.append(-lim - h_r)
                us.append(lim - h_r)
            names = self._tau_names
        for sup, fid in zip(self.supports, self._support_ids, strict=True):
            kn = sup.local_rows()[3]
            kl, ku = self.support_set.cone_bounds(sup)  # with a scheduled normal-force bound
            Cs.append(lay.embed(f"force:{sup.name}", sup.world_rows(kin, fid)))
            ls.append(kl)
            us.append(ku)
            names = names + kn
        if not Cs:
            return Inequality.trusted(np.zeros((0, lay.n)), np.zeros(0), np.zeros(0), ())
        if len(Cs) == 1:
            return Inequality.trusted(Cs[0], ls[0], us[0], names)
        return Inequality.trusted(np.vstack(Cs), np.concatenate(ls), np.concatenate(us), names)

    def _joint_limit_level(self, problem: ControlProblem) -> Level | None:
        """Soft joint-limit avoidance on q̈ one horizon ahead, or None."""
        T = self.joint_limit_horizon
        if T is None or not len(self._jl_v):
            return None
        kin = problem.kin
        drift = kin.q[self._jl_q] + kin.v[self._jl_v] * T
        C = self.layout.embed("qdd", self._eye_jl) if self.floating else self._eye_jl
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
        if self.floating:
            C = self.layout.embed("qdd", C)
        return Level("contact_rate", None, Inequality(C, -R - offset, R - offset, names))

    def _embed(self, obj: Objective) -> Objective:
        """A q̈-objective written on the full decision vector (identity for a fixed base)."""
        if not self.floating:
            return obj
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

    def support_wrenches(self) -> dict[str, Array]:
        """Wrench of each support at the last solve, on the robot, world axes [N; N·m], (6,)."""
        if self.last_solution is None:
            return {}
        x = self.last_solution.x
        return {s.name: x[self.layout.force(s.name)].copy() for s in self.supports}

    def _dynamics(self, problem: ControlProblem, h: Array) -> Equality:
        """Hard equalities: A q̈ − Sᵀτ − Σ J_sᵀ f_s = −h and J_s q̈ = −J̇_s q̇."""
        kin = problem.kin
        lay = self.layout
        nv = self.robot.nv
        rows = [np.zeros((nv, lay.n))]
        rows[0][:, lay["qdd"]] = kin.A
        rows[0][:, lay["tau"]] = -self.robot.S.T
        rhs = [-h]
        names = [f"dyn[{i}]" for i in range(nv)]
        J_all, c_all, _ = self.support_set.rows(kin)
        r = 0
        for sup in self.supports:
            d = sup.dim
            J_s = J_all[r : r + d]
            rows[0][:, lay.force(sup.name)] = -J_s.T
            rows.append(lay.embed("qdd", J_s))
            rhs.append(c_all[r : r + d])
            names += [f"support[{sup.name}/{k}]" for k in range(d)]
            r += d
        return Equality(np.vstack(rows), np.concatenate(rhs), tuple(names))

    def _task_levels(self, pr: Priorities) -> list[Level]:
        """Contact and motion levels on the rows the rank policies kept."""
        out = []
        for name, rows in (("contact", pr.contact), ("motion", pr.motion)):
            out.append(Level(name, self._embed(_least_squares(rows)) if rows.J.shape[0] else None))
        return out

    def _soft_levels(self, problem: ControlProblem) -> list[Level]:
        return [lv for lv in (self._joint_limit_level(problem), self._rate_level(problem)) if lv]

    # ------------------------------------------------------------------ tick
    def solve(self, problem: ControlProblem) -> ControlOutput:
        """Joint torques for one tick, with rank reports and per-level status."""
        cA = cholesky(problem.kin.A)
        if self.floating:
            return self._solve_floating(problem, cA)
        return self._solve_fixed(problem, cA)

    def _solve_fixed(self, problem: ControlProblem, cA: Array) -> ControlOutput:
        t0 = time.perf_counter()
        kin = problem.kin
        A = kin.A
        pr = resolve_priorities(
            problem, cA, self.contact_rank, self.motion_rank, self.damping_tau_max
        )
        soft = self._soft_levels(problem)
        lim = self.tau_max
        bounded = len(self._tau_rows) > 0
        Gamma = pr.Gamma
        if self.closed_form:
            ok = not bounded or bool(np.all(np.abs(Gamma) <= lim + _FEAS_TOL))
            for lv in soft:
                if not ok:
                    break
                ok = bool(np.all(lv.inequalities.violation(pr.qdd) <= _FEAS_TOL))
            if ok:
                self.last_solution = None
                records: list[_Record] = [(name, 0.0, (), 0, "closed form") for name in _LEVELS]
                return self._output(problem, pr, Gamma, pr.qdd, cA, records, t0)
            if not soft:
                out = self._solve_box(problem, pr, cA, t0)
                if out is not None:
                    return out
        h = pr.h
        levels = [
            *soft,
            *self._task_levels(pr),
            Level("effort", Objective.quadratic(2.0 * A, 2.0 * pr.h_kept)),
        ]
        Gamma0 = Gamma if self.start_from_eq25 else h
        start = dpotrs(cA, np.clip(Gamma0, -lim, lim) - h, lower=1)[0]
        sol = self.solver.solve(levels, hard=self._hard(problem, h), context=problem, start=start)
        self.last_solution = sol
        qdd = sol.x
        return self._output(problem, pr, A @ qdd + h, qdd, cA, _records(sol), t0)

    def _solve_box(
        self, problem: ControlProblem, pr: Priorities, cA: Array, t0: float
    ) -> ControlOutput | None:
        """The levels as least squares in Γ under the torque box, by exact active sets.

        Returns None if a level hit the iteration limit (the QP levels then take over).
        """
        h = pr.h
        lim = self.tau_max
        names, levels = [], []
        for name, rows in (("contact", pr.contact), ("motion", pr.motion)):
            if rows.J.shape[0]:
                M = rows.Ainv_JT.T  # J' A⁻¹: J' q̈ = t' ⇔ J' A⁻¹ Γ = t' + J' A⁻¹ h
                names.append(name)
                levels.append((M, rows.target + M @ h))
        L_inv = dtrtri(np.tril(cA), lower=1)[0]
        names.append("effort")  # ‖Γ − Γ_fix‖²_{A⁻¹} = ‖L⁻¹ (Γ − Γ_fix)‖², A = L Lᵀ
        levels.append((L_inv, L_inv @ (h - pr.h_kept)))
        Gamma, results = solve_box_levels(levels, -lim, lim, np.clip(pr.Gamma, -lim, lim))
        if not all(r.converged for r in results):
            return None
        qdd = dpotrs(cA, Gamma - h, lower=1)[0]
        tau_names = self._all_tau_names()
        by_name = dict(zip(names, results, strict=True))
        records: list[_Record] = []
        for name in _LEVELS:
            r = by_name.get(name)
            if r is None:
                records.append((name, 0.0, (), 0, "no rows"))
                continue
            active = tuple(f"tau_max{tau_names[i][3:]}" for i in r.upper) + tuple(
                f"tau_min{tau_names[i][3:]}" for i in r.lower
            )
            records.append((name, 0.0, active, r.iterations, "active set"))
        self.last_solution = None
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
        Gamma, clipped = self._clip_to_box(Gamma)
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

    def _clip_to_box(self, tau: Array) -> tuple[Array, float]:
        """``tau`` clipped into the torque box (solver tolerance), and its largest excess [N·m]."""
        if not len(self._tau_rows):
            return tau, 0.0
        worst = float((np.abs(tau) - self.tau_max).max())
        if worst <= 0.0:
            return tau, 0.0
        return np.clip(tau, -self.tau_max, self.tau_max), worst

    def _solve_reduced(self, problem: ControlProblem, cA: Array) -> ControlOutput:
        """Floating base with τ eliminated: x = (q̈, f_s per support).

        Hard equalities: the unactuated rows of the dynamics,
        ``A_b q̈ + h_b = Σ J_s,bᵀ f_s``, and the supports ``J_s q̈ = a_s − J̇_s q̇``. The actuated
        rows give ``τ = T x + t`` with ``T = [A_a, −J_s,aᵀ …]`` and ``t = h_a``, so the torque box
        is a pair of bounds on T x and the effort ``τᵀ W τ + w_f ‖f_s‖²`` (W = Φ* + κ P_n) is a
        quadratic in x: the same lexicographic problem as the (q̈, τ, f_s) formulation, on fewer
        variables.

        One QR of the equality rows gives x = x0 + Z z; Z is made orthonormal in the effort's
        metric and x0 the effort minimiser (:func:`_effort_basis`), so the effort is
        ``const + ½‖z‖²`` and the whole hierarchy without inequalities is the minimum-norm
        prioritised least-squares solution in z (one QR per level). When that point meets every
        inequality (and no soft level is configured) it is the exact lexicographic optimum;
        otherwise the generic solver takes over on the same basis.
        """
        t0 = time.perf_counter()
        kin = problem.kin
        J_all, c_all, _ = self.support_set.rows(kin)
        pr = resolve_floating(problem, cA, J_all, c_all, self.contact_rank, self.motion_rank)
        h = pr.space.h
        lay = self.layout
        robot = self.robot
        nv, nb = robot.nv, robot.n_base
        n = lay.n
        A = kin.A
        T = np.empty((robot.nu, n))
        T[:, :nv] = A[nb:]
        t_a = h[nb:]
        m_s = self.support_set.m
        m_eq = nb + m_s
        E = np.zeros((m_eq, n))
        E[:nb, :nv] = A[:nb]
        e = np.empty(m_eq)
        e[:nb] = -h[:nb]
        r0 = 0
        for sup in self.supports:
            d = sup.dim
            J_s = J_all[r0 : r0 + d]
            blk = lay.force(sup.name)
            T[:, blk] = -J_s[:, nb:].T
            E[:nb, blk] = -J_s[:, :nb].T
            E[nb + r0 : nb + r0 + d, :nv] = J_s
            e[nb + r0 : nb + r0 + d] = c_all[r0 : r0 + d]
            r0 += d
        # hard inequalities: torque box on T x + t, then the support cones (their rows in the
        # cone axes are constant: rotate them into the world)
        cones = self._cones
        m_tau = len(self._tau_rows)
        C = np.zeros((m_tau + cones[0], n))
        lo = np.empty(m_tau + cones[0])
        hi = np.empty(m_tau + cones[0])
        if m_tau:
            rows = self._tau_rows
            lim = self.tau_max if self._tau_every else self.tau_max[rows]
            t_r = t_a if self._tau_every else t_a[rows]
            C[:m_tau] = T if self._tau_every else T[rows]
            np.subtract(-lim, t_r, out=lo[:m_tau])
            np.subtract(lim, t_r, out=hi[:m_tau])
        r0 = m_tau
        for sup, fid in zip(self.supports, self._support_ids, strict=True):
            kl, ku = self.support_set.cone_bounds(sup)  # with a scheduled normal-force bound
            k = len(kl)
            blk = lay.force(sup.name)
            C[r0 : r0 + k, blk] = sup.world_rows(kin, fid)
            lo[r0 : r0 + k] = kl
            hi[r0 : r0 + k] = ku
            r0 += k
        hard = Inequality.trusted(C, lo, hi, cones[1])
        # effort τᵀ W τ + w_f ‖f‖², W = Lbᵀ Lb (the analytic controller's metric)
        Lb = pr.space.effort_root
        W_tau = Lb.T @ Lb
        basis = _effort_basis(E, e, T, t_a, Lb, nv, self.force_weight, self.solver.null_rtol)
        soft = self._soft_levels(problem)
        x = None
        if basis is not None and self.closed_form and not soft:
            x = _prioritised_chain(basis, pr.levels, nv, self.solver.null_rtol)
            if x is not None and hard.m:
                y = hard.C @ x
                if np.any(y > hard.u + _FEAS_TOL) or np.any(y < hard.l - _FEAS_TOL):
                    x = None
        level_names = [name for name, _ in pr.levels]
        if x is not None:
            sol = HierarchySolution(x, (), hard)
            records: list[_Record] = [
                (name, 0.0, (), 0, "closed form") for name in (*level_names, "effort")
            ]
        else:
            WT = W_tau @ T
            H = T.T @ WT
            H += H.T
            if self.force_weight:
                idx = np.arange(nv, n)
                H[idx, idx] += 2.0 * self.force_weight
            g = 2.0 * (WT.T @ t_a)
            levels = [
                *soft,
                *self._floating_levels(pr),
                Level("effort", Objective.quadratic(H, g)),
            ]
            sol = self.solver.solve(
                levels,
                hard=hard,
                hard_eq=Equality(E, e, ()),
                context=problem,
                eq_basis=basis,
            )
            records = _records(sol)
        self.last_solution = sol
        x = sol.x
        qdd = x[:nv]
        tau = T @ x + t_a
        tau, clipped = self._clip_to_box(tau)  # q̈ and the wrenches keep the QP's values
        return self._floating_output(problem, pr, records, qdd, tau, W_tau, clipped, t0)

    def _floating_levels(self, pr: FloatingPriorities) -> list[Level]:
        """The contact and motion levels of the support-consistent chain, on q̈."""
        return [
            Level(name, self._embed(_least_squares(rows)) if rows.J.shape[0] else None)
            for name, rows in pr.levels
        ]

    def _floating_output(
        self,
        problem: ControlProblem,
        pr: FloatingPriorities,
        records: list[tuple[str, float, tuple[str, ...], int, str]],
        qdd: Array,
        tau: Array,
        W_tau: Array,
        clipped: float,
        t0: float,
    ) -> ControlOutput:
        by_name = {lv.name: lv for lv in floating_residuals(pr, qdd)}
        effort = float(np.sqrt(max(float(tau @ W_tau @ tau), 0.0)))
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

    def _solve_floating(self, problem: ControlProblem, cA: Array) -> ControlOutput:
        if self.eliminate_tau:
            return self._solve_reduced(problem, cA)
        t0 = time.perf_counter()
        kin = problem.kin
        J_all, c_all, _ = self.support_set.rows(kin)
        pr = resolve_floating(problem, cA, J_all, c_all, self.contact_rank, self.motion_rank)
        h = pr.space.h
        lay = self.layout
        Lb = pr.space.effort_root
        W_tau = Lb.T @ Lb
        H = np.zeros((lay.n, lay.n))
        H[lay["tau"], lay["tau"]] = 2.0 * W_tau
        for sup in self.supports:
            blk = lay.force(sup.name)
            H[blk, blk] = 2.0 * self.force_weight * np.eye(sup.dim)
        levels = [
            *self._soft_levels(problem),
            *self._floating_levels(pr),
            Level("effort", Objective.quadratic(H, np.zeros(lay.n))),
        ]
        sol = self.solver.solve(
            levels, hard=self._hard(problem, h), hard_eq=self._dynamics(problem, h), context=problem
        )
        self.last_solution = sol
        qdd = sol.x[lay["qdd"]]
        tau = sol.x[lay["tau"]]
        tau, clipped = self._clip_to_box(tau)  # q̈ and the wrenches keep the QP's values
        return self._floating_output(problem, pr, _records(sol), qdd, tau, W_tau, clipped, t0)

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
        if W_tau is None:
            effort = math.sqrt(max(float(tau @ dpotrs(cA, tau, lower=1)[0]), 0.0))
        else:
            t_a = tau[self.robot.n_base :]
            effort = math.sqrt(max(float(t_a @ W_tau @ t_a), 0.0))
        residuals = {
            "contact": (contact_residual(problem, qdd), "m/s²"),
            "motion": (motion_residual(problem, qdd), "task units/s²"),
            "effort": (effort, "N/√kg"),
        }
        dt = (time.perf_counter() - t0) * 1e6 / max(1, len(records))
        out = []
        for name, slack, active, iterations, status in records:
            if name in residuals:
                residual, unit = residuals[name]
            else:  # soft inequality levels: the violation they settled on
                residual = slack
                unit = "N/s" if name == "contact_rate" else "rad/s²"
            if not active and status == "closed form" and W_tau is None and len(self._tau_rows):
                active = active_rows(
                    tau, -self.tau_max, self.tau_max, self._all_tau_names(), self.active_tol
                )
            out.append(LevelStatus(name, residual, unit, active, iterations, dt, status))
        return tuple(out)

    def _all_tau_names(self) -> tuple[str, ...]:
        joints = self.robot.actuated_joint_names
        return tuple(f"tau[{j}]" for j in joints)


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
