"""Hierarchical QP whole-body controller, interchangeable with the analytic one (DESIGN §4).

Fixed base: the decision vector is x = q̈ (``Layout.fixed_base``); Γ = A q̈ + h with
h = b + g + J_cᵀ f̂_c is recovered afterwards. Levels, in priority order:

0. physics (hard, at every level): torque limits ``−τ_max ≤ A q̈ + h ≤ τ_max`` and, with a
   horizon T_h, joint-limit avoidance ``q_min ≤ q + q̇ T_h + ½ q̈ T_h² ≤ q_max``;
1. ``contact_rate`` (only with :class:`ForceRateBounds`): ``|ḟ_c| ≤ ḟ_max`` predicted one
   horizon ahead with the spring model ``ḟ_c = k_s ϑ_c`` (eq. 14), soft at this level;
2. ``contact``: ``min ‖J_c q̈ + J̇_c q̇ − f_c*‖²`` (eq. 12);
3. ``motion``: ``min ‖J_m q̈ + J̇_m q̇ − f_m*‖²``;
4. ``effort``: ``min Γᵀ A⁻¹ Γ = q̈ᵀ A q̈ + 2 hᵀ q̈ + const``.

With no inequality active the lexicographic optimum is Γ of eq. (25) (DESIGN §4).

Rank policies act like the analytic controller's (same :func:`wbc.rank.resolve`, same reports):
``drop`` removes the same rows; ``remove_singular`` keeps only the eigen-directions of Λ⁻¹ with
σ ≥ tolerance; ``damped`` adds ``λ² ‖q̈ + A⁻¹(b + g)‖²_A`` to the level, whose minimiser is the
analytic damped-least-squares solution with Λ = (Λ⁻¹ + λ² I)⁻¹; lower levels keep the level's
rows at their optimum.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.linalg.lapack import dpotrf, dpotrs

from wbc.controllers.base import ControlOutput, LevelStatus
from wbc.errors import ConfigError, InvalidState
from wbc.model import RobotModel
from wbc.problem import ControlProblem
from wbc.qp.backends import ProxQPBackend, QPBackend, QpsolversBackend, make_backend
from wbc.qp.hierarchy import HierarchicalSolver, HierarchySolution, Level
from wbc.qp.layout import Layout
from wbc.qp.supports import Support
from wbc.qp.terms import Equality, Inequality, Objective
from wbc.rank import RankPolicy, RankReport, RankSettings, Resolved, resolve

Array = NDArray[np.float64]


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


def _level_objectives(
    J: Array,
    r: Array,
    names: tuple[str, ...],
    Lambda_inv: Array,
    res: Resolved,
    settings: RankSettings,
    A: Array,
    bg: Array,
) -> list[tuple[str, Objective]]:
    """The level's objective(s) after the rank policy, for rows ``J q̈ ≈ r``.

    Returns one objective, or for the damped policy with weak directions two sub-levels: the
    strong eigen-directions of Λ⁻¹ as exact least squares, then the weak ones i with their
    damping λ_i² (same formula as :func:`wbc.rank.resolve`) as

        ``λ_w² [Σ_i (v_iᵀ(J q̈ − r))² / λ_i² + ‖q̈ + A⁻¹(b + g)‖²_A]``,  λ_w = min λ_i,

    whose minimiser is the analytic damped solution with Λ = V diag(1/(σ_i² + λ_i²)) Vᵀ.
    Directions with λ_i² < 1e-6 λ_max² count as strong (relative change of their gain < 1e-6).

    Args:
        J: level rows, shape (m, nv).
        r: targets f* − J̇q̇, shape (m,).
        names: row names.
        Lambda_inv: inverse task-space inertia of the rows (eq. 6 or 19), shape (m, m).
        res: what :func:`resolve` decided.
        settings: the level's rank settings.
        A: joint-space inertia [kg·m²], (nv, nv).
        bg: b + g [N·m], (nv,).

    """
    policy = settings.policy
    if policy is RankPolicy.DROP:
        keep = res.keep
        return [("", Objective.least_squares(J[keep], r[keep], tuple(names[i] for i in keep)))]
    if policy is RankPolicy.REMOVE_SINGULAR:
        if res.report.directions_removed == 0:
            return [("", Objective.least_squares(J, r, names))]
        w, V = np.linalg.eigh(Lambda_inv)
        good = V[:, np.sqrt(np.maximum(w, 0.0)) >= settings.tolerance]
        dirs = tuple(f"dir{i}" for i in range(good.shape[1]))
        return [("", Objective.least_squares(good.T @ J, good.T @ r, dirs))]
    if res.report.damping <= 0.0:
        return [("", Objective.least_squares(J, r, names))]
    w, V = np.linalg.eigh(Lambda_inv)
    sigma = np.sqrt(np.maximum(w, 0.0))
    eps = settings.threshold
    lam2 = np.where(sigma < eps, (1.0 - (sigma / eps) ** 2) * settings.damping_max**2, 0.0)
    weak = lam2 >= 1e-6 * settings.damping_max**2
    Vs, Vw = V[:, ~weak], V[:, weak]
    out: list[tuple[str, Objective]] = []
    if Vs.shape[1]:
        dirs = tuple(f"dir{i}" for i in range(Vs.shape[1]))
        out.append(("", Objective.least_squares(Vs.T @ J, Vs.T @ r, dirs)))
    lam2_w = lam2[weak]
    lam2_min = float(lam2_w.min())
    scale = np.sqrt(lam2_min / lam2_w)[:, None]
    dirs = tuple(f"weak{i}" for i in range(Vw.shape[1]))
    out.append(
        (
            ":damped",
            Objective(
                A=scale * (Vw.T @ J),
                b=scale[:, 0] * (Vw.T @ r),
                H=2.0 * lam2_min * A,
                g=2.0 * lam2_min * bg,
                names=dirs,
            ),
        )
    )
    return out


class HierarchicalQPController:
    """Lexicographic QP over q̈ reproducing eq. (25), with inequalities and rank policies.

    Args:
        robot: the controller's model (fixed base).
        contact_rank: rank policy of the contact level (Λ_c, eq. 6).
        motion_rank: rank policy of the motion level (Λ_m|c, eq. 19).
        backend: ``"proxqp"`` (proxsuite dense, warm-started; default), ``"daqp"``,
            ``"quadprog"``, ``"qpsolvers:<solver>"``, or a back-end object.
        torque_limits: True uses ``robot.torque_limits``, False disables them, an array gives
            symmetric limits [N·m], shape (nu,).
        joint_limit_horizon: T_h [s] of the joint-limit avoidance
            ``q_min ≤ q + q̇ T_h + ½ q̈ T_h² ≤ q_max``; None disables it.
        force_rate_bounds: bounds on the predicted contact-force rates, or None.
        closed_form: try each level without inequalities first and call the back end only when
            that point violates one (exact, see :mod:`wbc.qp.hierarchy`); default False keeps
            every level a QP.
        warm_start: warm-start each level from the previous tick (proxqp back end).
        active_tol: distance to a bound under which an inequality is reported active.
        supports: rigid supports of a floating-base robot (their wrenches become QP variables).
        force_weight: floating base: weight of ‖f_s‖² [1/(N²)·(N/√kg)²] next to τᵀ(S A⁻¹ Sᵀ)τ
            in the effort level (it fixes the internal forces between supports).

    Floating base (DESIGN §8): x = (q̈, τ, f_s per support); hard equalities
    ``A q̈ + h = Sᵀτ + Σ J_sᵀ f_s`` and ``J_s q̈ + J̇_s q̇ = 0``; the effort level minimises
    ``τᵀ (S A⁻¹ Sᵀ) τ + w_f ‖f_s‖²``. The rank reports then use Λ⁻¹ = J A⁻¹ Jᵀ without the
    supports (a diagnostic only).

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
        closed_form: bool = False,
        warm_start: bool = True,
        active_tol: float = 1e-7,
        supports: Sequence[Support] = (),
        force_weight: float = 1e-3,
    ) -> None:
        supports = tuple(supports)
        if supports and not robot.floating_base:
            raise ConfigError(
                f"{robot.name} has a fixed base: rigid supports need a floating base",
                field="supports",
            )
        if len({s.name for s in supports}) != len(supports):
            raise ConfigError("support names must be unique", field="supports")
        if not (np.isfinite(force_weight) and force_weight > 0):
            raise ConfigError(f"force_weight must be > 0, got {force_weight}", field="force_weight")
        self.robot = robot
        self.supports = supports
        self._support_ids = [s.frame_id(robot) for s in supports]
        self.force_weight = float(force_weight)
        self.floating = robot.floating_base
        self.layout = (
            Layout.floating_base(robot.nv, robot.nu, [(s.name, 6) for s in supports])
            if self.floating
            else Layout.fixed_base(robot.nv)
        )
        self.last_solution: HierarchySolution | None = None
        self.contact_rank = contact_rank or RankSettings()
        self.motion_rank = motion_rank or RankSettings()
        self.backend = make_backend(backend, warm_start=warm_start)
        self.force_rate_bounds = force_rate_bounds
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
        self._tau_every = not self.floating and len(self._tau_rows) == robot.nu == robot.nv
        self._tau_names = tuple(f"tau[{joints[i]}]" for i in self._tau_rows)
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
        fallback = QpsolversBackend("daqp") if isinstance(self.backend, ProxQPBackend) else None
        self.solver = HierarchicalSolver(
            self.layout.n,
            self.backend,
            active_tol=active_tol,
            closed_form=closed_form,
            fallback=fallback,
        )

    def reset(self) -> None:
        """Forget warm starts (e.g. after a jump of the state)."""
        self.backend.reset()

    # ------------------------------------------------------------------ pieces
    def hard_constraints(self, problem: ControlProblem) -> Inequality:
        """Physics-level inequalities on x = q̈ for this tick (torque limits, joint limits)."""
        kin = problem.kin
        return self._hard(problem, kin.b + kin.g + problem.J_c.T @ problem.f_hat)

    def _hard(self, problem: ControlProblem, h: Array) -> Inequality:
        """:meth:`hard_constraints` with h = b + g + J_cᵀ f̂_c [N·m] already computed."""
        kin = problem.kin
        Cs, ls, us, names = [], [], [], ()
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
        T = self.joint_limit_horizon
        if T is not None and len(self._jl_v):
            drift = kin.q[self._jl_q] + kin.v[self._jl_v] * T
            Cs.append(lay.embed("qdd", self._eye_jl) if self.floating else self._eye_jl)
            ls.append(2.0 * (self._q_lo - drift) / T**2)
            us.append(2.0 * (self._q_hi - drift) / T**2)
            names = names + self._jl_names
        for sup, fid in zip(self.supports, self._support_ids, strict=True):
            ineq = sup.inequalities(kin, fid, lay)
            Cs.append(ineq.C)
            ls.append(ineq.l)
            us.append(ineq.u)
            names = names + ineq.names
        nv = lay.n
        if not Cs:
            return Inequality.trusted(np.zeros((0, nv)), np.zeros(0), np.zeros(0), ())
        if len(Cs) == 1:
            return Inequality.trusted(Cs[0], ls[0], us[0], names)
        return Inequality.trusted(np.vstack(Cs), np.concatenate(ls), np.concatenate(us), names)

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
        """Hard equalities: A q̈ − Sᵀτ − Σ J_sᵀ f_s = −h and J_s q̈ = −J̇_s q̇ (eq. of DESIGN §8)."""
        kin = problem.kin
        lay = self.layout
        nv = self.robot.nv
        rows = [np.zeros((nv, lay.n))]
        rows[0][:, lay["qdd"]] = kin.A
        rows[0][:, lay["tau"]] = -self.robot.S.T
        rhs = [-h]
        names = [f"dyn[{i}]" for i in range(nv)]
        for sup, fid in zip(self.supports, self._support_ids, strict=True):
            J_s = kin.frame_jacobian(fid)
            rows[0][:, lay.force(sup.name)] = -J_s.T
            rows.append(lay.embed("qdd", J_s))
            rhs.append(-kin.frame_drift(fid))
            names += [f"support[{sup.name}/{k}]" for k in range(6)]
        return Equality(np.vstack(rows), np.concatenate(rhs), tuple(names))

    # ------------------------------------------------------------------ tick
    def solve(self, problem: ControlProblem) -> ControlOutput:
        """Joint torques for one tick, with rank reports and per-level status."""
        kin = problem.kin
        A, b, g = kin.A, kin.b, kin.g
        bg = b + g
        L_A, info = dpotrf(A, lower=1)
        if info != 0:
            raise InvalidState(f"joint-space inertia A(q) is not positive definite (dpotrf {info})")

        contact, motion = problem.contact, problem.motion
        J_c = contact.J
        h = bg + J_c.T @ problem.f_hat
        levels: list[Level] = []
        rate = self._rate_level(problem)
        if rate is not None:
            levels.append(rate)
        m, k = contact.m, motion.k
        if m and k:  # one solve and one Gram matrix for both levels (eqs. 6, 19)
            X = dpotrs(L_A, np.concatenate((J_c, motion.J)).T, lower=1)[0]
            Ainv_JcT = X[:, :m]
            G_c = J_c @ Ainv_JcT
            G_m = motion.J @ X
        elif m:
            Ainv_JcT = dpotrs(L_A, J_c.T, lower=1)[0]
            G_c = J_c @ Ainv_JcT

        # ---- contact level (eqs. 6, 12)
        if m:
            Lambda_c_inv = G_c + G_c.T
            Lambda_c_inv *= 0.5
            res_c = resolve(Lambda_c_inv, contact.channels, self.contact_rank, "contact")
            r_c = problem.f_star_c - contact.drift
            for suffix, obj in _level_objectives(
                J_c, r_c, contact.channels, Lambda_c_inv, res_c, self.contact_rank, A, bg
            ):
                levels.append(Level("contact" + suffix, self._embed(obj)))
            report_c = res_c.report
            keep = res_c.keep
            every_c = len(keep) == m
            controlled = contact.channels if every_c else tuple(contact.channels[i] for i in keep)
        else:
            levels.append(Level("contact", None))
            report_c = RankReport("contact", 0, 0, np.inf)
            controlled = ()
        reports = [report_c]

        # ---- motion level (eq. 19 for the rank decision)
        if k:
            J_m = motion.J
            if m:
                Lambda_mc_inv = G_m[:, m:]
                Cm = G_m[:, :m] if every_c else G_m[:, keep]
                Lambda_mc_inv = Lambda_mc_inv - Cm @ res_c.Lambda @ Cm.T
            else:
                Lambda_mc_inv = J_m @ dpotrs(L_A, J_m.T, lower=1)[0]
            Lambda_mc_inv += Lambda_mc_inv.T
            Lambda_mc_inv *= 0.5
            res_m = resolve(Lambda_mc_inv, motion.names, self.motion_rank, "motion")
            r_m = motion.f_star - motion.drift
            for suffix, obj in _level_objectives(
                J_m, r_m, motion.names, Lambda_mc_inv, res_m, self.motion_rank, A, bg
            ):
                levels.append(Level("motion" + suffix, self._embed(obj)))
            reports.append(res_m.report)
        else:
            levels.append(Level("motion", None))

        hard = self._hard(problem, h)
        if not self.floating:
            # ---- effort level: Γᵀ A⁻¹ Γ = q̈ᵀ A q̈ + 2 hᵀ q̈ + hᵀ A⁻¹ h
            levels.append(Level("effort", Objective.quadratic(2.0 * A, 2.0 * h)))
            sol = self.solver.solve(levels, hard=hard, context=problem)
            qdd = sol.x
            tau = A @ qdd + h
            W_tau = None
        else:
            lay = self.layout
            nb = self.robot.n_base
            A_inv = dpotrs(L_A, np.eye(A.shape[0]), lower=1)[0]
            W_tau = A_inv[nb:, nb:]  # S A⁻¹ Sᵀ
            H = np.zeros((lay.n, lay.n))
            H[lay["tau"], lay["tau"]] = 2.0 * W_tau
            for sup in self.supports:
                blk = lay.force(sup.name)
                H[blk, blk] = 2.0 * self.force_weight * np.eye(6)
            levels.append(Level("effort", Objective.quadratic(H, np.zeros(lay.n))))
            sol = self.solver.solve(
                levels, hard=hard, hard_eq=self._dynamics(problem, h), context=problem
            )
            qdd = sol.x[lay["qdd"]]
            tau = np.concatenate([np.zeros(nb), sol.x[lay["tau"]]])
        self.last_solution = sol
        statuses = self._statuses(problem, sol, qdd, tau, L_A, W_tau)
        return ControlOutput(
            tau=tau[self.robot.n_base :],
            qdd=qdd,
            ranks=tuple(reports),
            levels=statuses,
            rows_controlled=controlled,
        )

    def _statuses(
        self,
        problem: ControlProblem,
        sol: HierarchySolution,
        qdd: Array,
        tau: Array,
        L_A: Array,
        W_tau: Array | None = None,
    ) -> tuple[LevelStatus, ...]:
        contact, motion = problem.contact, problem.motion
        merged: dict[str, list] = {}
        for lv in sol.levels:  # sub-levels ("contact:damped") report under their level
            name = lv.name.partition(":")[0]
            entry = merged.get(name)
            if entry is None:
                entry = merged[name] = [[], 0, 0.0, lv]
            entry[0].extend(a for a in lv.active if a not in entry[0])
            entry[1] += lv.iterations
            entry[2] += lv.time_us
            entry[3] = lv
        out = []
        for name, (active, iterations, time_us, last) in merged.items():
            if name == "contact_rate":
                residual = float(np.linalg.norm(last.slack))
                unit = "N/s"
            elif name == "contact":
                residual, unit = (
                    _residual_norm(contact.J, qdd, contact.drift, problem.f_star_c),
                    "m/s²",
                )
            elif name == "motion":
                residual = _residual_norm(motion.J, qdd, motion.drift, motion.f_star)
                unit = "task units/s²"
            else:  # effort: ‖Γ‖ in the A⁻¹ metric
                if W_tau is None:
                    residual = math.sqrt(max(float(tau @ dpotrs(L_A, tau, lower=1)[0]), 0.0))
                else:
                    t_a = tau[self.robot.n_base :]
                    residual = float(np.sqrt(max(t_a @ W_tau @ t_a, 0.0)))
                unit = "N/√kg"
            out.append(LevelStatus(name, residual, unit, tuple(active), iterations, time_us))
        return tuple(out)


def _residual_norm(J: Array, qdd: Array, drift: Array, f_star: Array) -> float:
    """‖J q̈ + J̇q̇ − f*‖ summed over float lists (a handful of rows)."""
    return math.sqrt(
        sum(
            (y + d - f) ** 2
            for y, d, f in zip((J @ qdd).tolist(), drift.tolist(), f_star.tolist(), strict=True)
        )
    )
