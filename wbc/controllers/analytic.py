"""The analytic Park–Khatib multi-contact controller, eqs. (4)–(25).

Contact-force control has strict priority; motion runs in the dynamically consistent null space
N_cᵀ. With an exact model and f̂_c = f_c the closed loop is ϑ̇_c = f_c* (eq. 12) and ẍ_m = f_m*
(eq. 24). A is factored once per tick (Cholesky).

Rank deficiency is handled before the equations: :func:`wbc.rank.resolve_level` turns each level
into well-conditioned rows (a subset or eigen-combinations of the original ones, with damped
targets for the weak directions), and eqs. (6)–(25) are applied exactly to those rows. The
hierarchical QP consumes the same :class:`Priorities`, so both controllers agree whatever the
rank policy.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import lapack

from wbc import kernels
from wbc.controllers.base import ControlOutput, LazyOutput, LevelStatus
from wbc.controllers.floating import FloatingBaseAnalytic, FloatingPriorities
from wbc.errors import ConfigError, InvalidState
from wbc.model import RobotModel
from wbc.problem import ControlProblem, record
from wbc.rank import (
    LevelRows,
    RankPolicy,
    RankReport,
    RankSettings,
    all_rows,
    identity,
    resolve_level,
)
from wbc.supports import Support

Array = NDArray[np.float64]


def cholesky(A: Array) -> Array:
    """Lower Cholesky factor of the joint-space inertia (LAPACK dpotrf)."""
    c, info = lapack.dpotrf(A, lower=1, clean=0)
    if info != 0:
        raise InvalidState(f"the joint-space inertia A(q) is not positive definite (dpotrf {info})")
    return c


def cho_solve(c: Array, B: Array) -> Array:
    """A⁻¹ B from the Cholesky factor of A (LAPACK dpotrs)."""
    x, _ = lapack.dpotrs(c, B, lower=1)
    return x


@dataclass(frozen=True)
class Priorities:
    """Both priority levels after their rank policies, and the torque eq. (25) gives for them.

    The contact level's rows ``J_c' q̈ ≈ t_c'`` carry the measured forces ``f̂_c' = Bᵀ f̂_c``
    (B = ``contact.basis``); forces on removed rows or directions are compensated by the fixed
    torque ``Γ_fix = J_cᵀ f̂_c − J_c'ᵀ f̂_c'``. Eq. (25) on the kept rows is then the A⁻¹-smallest
    ``Γ − Γ_fix`` that meets both levels in strict priority, with ``Γ = A q̈ + h``.

    Attributes:
        contact: the contact level after its policy.
        motion: the motion level after its policy (rows projected in eq. 19 for the decision).
        h: b + g + J_cᵀ f̂_c [N·m], (nv,).
        h_kept: b + g + J_c'ᵀ f̂_c' [N·m], (nv,) (h − Γ_fix).
        F_c: contact-space force of eq. (11) on the kept rows [N], (r,).
        F_m: motion-space force of eq. (23) on the kept rows, (k_r,).
        Gamma: eq. (25) plus Γ_fix [N·m], (nv,).
        qdd: A⁻¹(Γ − h) [rad/s²], (nv,).

    """

    contact: LevelRows
    motion: LevelRows
    h: Array
    h_kept: Array
    F_c: Array
    F_m: Array
    Gamma: Array
    qdd: Array

    @property
    def ranks(self) -> tuple[RankReport, RankReport]:
        """Rank reports, contact first."""
        return (self.contact.report, self.motion.report)


def _qr_reduced(M: Array) -> tuple[Array, Array]:
    """``M = Q R`` for a tall M (p × r, p ≥ r): Q (p × r) orthonormal columns, R (r × r) upper.

    The LAPACK pair numpy's ``qr`` calls (dgeqrf + dorgqr), without its wrapper
    (docs/performance.md §3.2).
    """
    r = M.shape[1]
    a, tau, _, info = lapack.dgeqrf(M)
    if info != 0:  # pragma: no cover - LAPACK failure on a small finite matrix
        raise InvalidState(f"QR of the contact rows failed (dgeqrf {info})")
    Q, _, info = lapack.dorgqr(a, tau)
    if info != 0:  # pragma: no cover
        raise InvalidState(f"QR of the contact rows failed (dorgqr {info})")
    return Q, np.triu(a[:r])


_shifts: dict[int, tuple[RankSettings, float]] = {}


def _shift(settings: RankSettings) -> float:
    """σ² below which a level is not left untouched by ``settings.policy`` (cached)."""
    hit = _shifts.get(id(settings))
    if hit is not None and hit[0] is settings:
        return hit[1]
    s = settings.tolerance
    if settings.policy is RankPolicy.DAMPED:
        s = max(s, settings.threshold)
    if len(_shifts) > 64:
        _shifts.clear()
    _shifts[id(settings)] = (settings, s * s)
    return s * s


_layouts: dict[tuple[int, int, int], dict[str, tuple[int, int]]] = {}


class CompiledSolve:
    """The output of :func:`wbc.kernels.analytic_fixed` for one problem, read lazily.

    Attributes:
        problem: the problem it solves.
        out: the kernel's output buffer (:func:`wbc.kernels.analytic_layout`).
        Gamma: eq. (25) [N·m], (nv,).
        qdd: A⁻¹(Γ − h) [rad/s²], (nv,).
        residuals: (contact, motion) residual norms over every row.

    """

    __slots__ = ("Gamma", "layout", "out", "problem", "qdd", "residuals")

    def __init__(
        self, problem: ControlProblem, out: Array, layout: dict[str, tuple[int, int]], nv: int
    ) -> None:
        self.problem = problem
        self.out = out
        self.layout = layout
        self.Gamma: Array = out[:nv]
        self.qdd: Array = out[nv : 2 * nv]
        a, _ = layout["residuals"]
        self.residuals: tuple[float, float] = (float(out[a]), float(out[a + 1]))

    def block(self, name: str, rows: int = 0) -> Array:
        """The block ``name`` of the output buffer (reshaped to ``rows`` rows if > 0)."""
        a, b = self.layout[name]
        x = self.out[a:b]
        return x.reshape(rows, -1) if rows else x

    def ranks(self) -> tuple[RankReport, RankReport]:
        """Rank reports of both levels (full rank; σ_min computed when first read)."""
        p = self.problem
        m, k = p.contact.m, p.motion.k
        return (
            RankReport.full("contact", m, self.block("Lambda_c_inv", m) if m else None),
            RankReport.full("motion", k, self.block("Lambda_m_inv", k) if k else None),
        )

    def priorities(self) -> Priorities:
        """The same :class:`Priorities` as the numpy path (both levels untouched)."""
        p = self.problem
        contact, motion = p.contact, p.motion
        m, k = contact.m, motion.k
        nv = self.Gamma.shape[0]
        rep_c, rep_m = self.ranks()
        rows_c = record(
            LevelRows,
            J=contact.J,
            target=self.block("t_c"),
            Lambda=self.block("Lambda_c", m) if m else np.zeros((0, 0)),
            Ainv_JT=self.block("Ainv_JcT", nv),
            basis=identity(m),
            keep=all_rows(m),
            report=rep_c,
        )
        rows_m = record(
            LevelRows,
            J=motion.J,
            target=self.block("t_m") if k else motion.f_star,
            Lambda=self.block("Lambda_m", k) if k else np.zeros((0, 0)),
            Ainv_JT=self.block("Ainv_JmT", nv),
            basis=identity(k),
            keep=all_rows(k),
            report=rep_m,
        )
        h = self.block("h")
        return record(
            Priorities,
            contact=rows_c,
            motion=rows_m,
            h=h,
            h_kept=h,
            F_c=self.block("F_c"),
            F_m=self.block("F_m"),
            Gamma=self.Gamma,
            qdd=self.qdd,
        )


def solve_compiled(
    problem: ControlProblem, contact_rank: RankSettings, motion_rank: RankSettings
) -> CompiledSolve | None:
    """Eqs. (6)–(25) in one compiled call when both levels pass their rank test, else None.

    None means a level needs its rank policy (or numba is unavailable or switched off): the
    caller then takes the numpy path of :func:`resolve_priorities`.

    Raises:
        InvalidState: A(q) is not positive definite.

    """
    if not kernels.compiled():
        return None
    status, out, layout = _run_kernel(problem, contact_rank, motion_rank)
    if status and status != 3:
        if status < 0:
            raise InvalidState("the joint-space inertia A(q) is not positive definite")
        return None
    return CompiledSolve(problem, out, layout, problem.kin.A.shape[0])


def _run_kernel(
    problem: ControlProblem, contact_rank: RankSettings, motion_rank: RankSettings
) -> tuple[int, Array, dict[str, tuple[int, int]]]:
    """:func:`wbc.kernels.analytic_fixed` on ``problem``: its status, output buffer and layout.

    Status 0: both levels passed their rank test; 3: Γ is not finite; < 0: A(q) is not positive
    definite; otherwise a rank policy acts.
    """
    kernels.warm_up()
    kin = problem.kin
    contact, motion = problem.contact, problem.motion
    key = (kin.A.shape[0], contact.m, motion.k)
    layout = _layouts.get(key)
    if layout is None:
        layout = _layouts[key] = kernels.analytic_layout(*key)
    out = np.empty(layout["size"][1])
    status = kernels.analytic_fixed(
        kin.A,
        problem.bias,
        contact.J,
        contact.drift,
        problem.f_star_c,
        problem.f_hat,
        motion.J,
        motion.drift,
        motion.f_star,
        _shift(contact_rank),
        _shift(motion_rank),
        out,
    )
    return status, out, layout


def resolve_priorities(
    problem: ControlProblem,
    cA: Array,
    contact_rank: RankSettings,
    motion_rank: RankSettings,
    tau_max: Array | None,
    *,
    compiled: bool = True,
) -> Priorities:
    """Apply the rank policies to both levels and evaluate eqs. (6)–(25) on the kept rows.

    When both levels pass their rank test (every σ above the policy's bound, so no policy acts)
    and ``compiled`` (and :func:`wbc.kernels.compiled`), one compiled kernel evaluates the
    equations (:func:`solve_compiled`); otherwise the numpy path below, which applies the
    policies. Both give the same numbers to rounding.

    Args:
        problem: the tick's problem.
        cA: lower Cholesky factor of A.
        contact_rank: policy of the contact level (Λ_c, eq. 6).
        motion_rank: policy of the motion level (Λ_m|c, eq. 19).
        tau_max: torque limits [N·m], (nv,), that bound each damped direction's torque; None
            leaves the damping at its ramp.
        compiled: try the compiled kernel first.

    """
    if compiled:
        fast = solve_compiled(problem, contact_rank, motion_rank)
        if fast is not None:
            return fast.priorities()
    contact, motion = problem.contact, problem.motion
    m, k = contact.m, motion.k
    bg = problem.bias  # b + g (+ known forces such as the contacts' friction)
    J_c, J_m = contact.J, motion.J
    f_hat = problem.f_hat
    Jall = np.concatenate((J_c, J_m)) if k else J_c
    # with A = L Lᵀ: Y = L⁻¹ [J_cᵀ J_mᵀ (b + g)], X = L⁻ᵀ Y = A⁻¹ [...], G = Yᵀ Y
    Y = lapack.dtrtrs(cA, np.concatenate((Jall, bg[None, :])).T, lower=1)[0]
    X = lapack.dtrtrs(cA, Y, lower=1, trans=1)[0]
    G = Y[:, : m + k].T @ Y  # [J_c; J_m] A⁻¹ [J_cᵀ J_mᵀ (b + g)]

    # ---- contact level, eqs. (6)–(11)
    Lc_inv = G[:m, :m]
    Lc_inv = 0.5 * (Lc_inv + Lc_inv.T)
    t_c = problem.f_star_c - contact.drift
    rows_c = resolve_level(
        J_c,
        t_c,
        Lc_inv,
        X[:, :m],
        contact.channels,
        contact_rank,
        "contact",
        a0=-G[:m, -1],
        torque_map=J_c.T,
        tau_max=tau_max,
    )
    B = rows_c.basis
    untouched = rows_c.keep is not None and len(rows_c.keep) == m
    Jk = rows_c.J
    # Λ_c of the kept rows from the QR factors of L⁻¹ J_c'ᵀ = Q R (Λ_c = R⁻¹ R⁻ᵀ), and the
    # motion level's projected Gram matrix from the orthogonal complement of Q: both keep the
    # conditioning of the rows (σ) instead of squaring it (σ²) as Λ_c⁻¹ and eq. (19) would
    W_c = Y[:, :m] if untouched else Y[:, :m] @ B
    r = W_c.shape[1]
    if r:
        Q, R = _qr_reduced(W_c)
        R_inv = lapack.dtrtri(R, lower=0)[0]
        Lk = R_inv @ R_inv.T
    else:
        Lk = np.zeros((0, 0))
    if untouched:
        f_hat_k, JAbg = f_hat, G[:m, -1]
        h = h_kept = bg + J_c.T @ f_hat
    else:
        f_hat_k, JAbg = B.T @ f_hat, B.T @ G[:m, -1]
        h = bg + J_c.T @ f_hat
        h_kept = bg + Jk.T @ f_hat_k
    F_c = Lk @ (rows_c.target + JAbg) + f_hat_k  # (11): Λ_c f_c* + μ_c + p_c + f̂_c
    Gamma = h - h_kept + Jk.T @ F_c  # Γ_fix + J_cᵀ F_c

    # ---- motion level in the null space, eqs. (19)–(23)
    if k:
        Y_m = Y[:, m : m + k]
        if r:
            Q_m = Q.T @ Y_m
            Y_m = Y_m - Q @ Q_m  # L⁻¹ J_mᵀ projected off the kept contact rows
            CL = Q_m.T @ R_inv.T  # (J_m A⁻¹ J_c'ᵀ) Λ_c
        else:
            CL = np.zeros((k, 0))
        Lm_inv = Y_m.T @ Y_m  # (19): J_m A⁻¹ N_cᵀ J_mᵀ
        t_m = motion.f_star - motion.drift
        # J_m q̈ without motion torque: J_m A⁻¹ (J_c'ᵀ F_c − h_kept)
        a0_m = CL @ (rows_c.target + JAbg) - G[m:, -1]
        NJmT = J_m.T - Jk.T @ CL.T  # N_cᵀ J_mᵀ
        rows_m = resolve_level(
            J_m,
            t_m,
            Lm_inv,
            X[:, m : m + k],
            motion.names,
            motion_rank,
            "motion",
            a0=a0_m,
            torque_map=NJmT,
            tau_max=tau_max,
        )
        Bm = rows_m.basis
        F_m = rows_m.Lambda @ (rows_m.target - Bm.T @ a0_m)  # (23)
        Gamma = Gamma + NJmT @ (Bm @ F_m)  # (25)
    else:
        rows_m = resolve_level(
            J_m, motion.f_star, np.zeros((0, 0)), X[:, :0], (), motion_rank, "motion"
        )
        F_m = np.zeros(0)
    qdd = cho_solve(cA, Gamma - h)
    return Priorities(rows_c, rows_m, h, h_kept, F_c, F_m, Gamma, qdd)


@dataclass(frozen=True)
class AnalyticQuantities:
    """The named quantities of eqs. (6)–(25) at one tick, on the kept rows of each level.

    Shapes: r kept contact rows, k_r kept motion rows, nv joints. Units follow the rows:
    Λ [kg] for force rows, F [N], Γ [N·m].
    """

    Lambda_c: Array  # (r, r) eq. (6)
    Jbar_c_T: Array  # (r, nv) eq. (7)
    N_c_T: Array  # (nv, nv) eq. (8)
    mu_c: Array  # (r,) eq. (9)
    p_c: Array  # (r,) eq. (10)
    F_c: Array  # (r,) eq. (11)
    Lambda_mc: Array  # (k_r, k_r) eq. (19)
    Jbar_mc_T: Array  # (k_r, nv) eq. (20)
    mu_mc: Array  # (k_r,) eq. (21)
    p_mc: Array  # (k_r,) eq. (22)
    F_m: Array  # (k_r,) eq. (23)
    Gamma: Array  # (nv,) eq. (25), plus the compensation of forces on removed rows
    keep_c: NDArray[np.int64]
    keep_m: NDArray[np.int64]
    ranks: tuple[RankReport, ...]


AnalyticTerms = AnalyticQuantities
"""Former name of :class:`AnalyticQuantities`."""


def _kept(rows: LevelRows, m: int) -> NDArray[np.int64]:
    return rows.keep if rows.keep is not None else np.arange(m, dtype=np.int64)


class AnalyticController:
    """Γ = J_cᵀ F_c + N_cᵀ J_mᵀ F_m (eq. 25) for a fixed-base robot.

    A floating-base robot is controlled on its rigid ``supports`` with the support-consistent
    quantities (Λ_s, N_s, Φ*, J*, Λ*) of :mod:`wbc.controllers.floating`, the contact-force rows
    first and one strict level per motion-task ``level``.

    Args:
        robot: the controller's model.
        contact_rank: rank policy and tolerances for Λ_c (eq. 6).
        motion_rank: rank policy and tolerances for Λ_m|c (eq. 19).
        damping_torque_limits: torques [N·m], shape (nu,), that each damped direction must not
            exceed (the damping is raised until it does); None uses ``robot.torque_limits``.
            The hierarchical QP uses the same default, so both damp alike.
        supports: floating base: the rigid supports (:class:`wbc.supports.Support`).
        compiled: fixed base: evaluate eqs. (6)–(25) with the compiled kernel whenever no rank
            policy acts (:func:`solve_compiled`); False keeps the plain-numpy reference path.
            None follows :func:`wbc.kernels.compiled` (``WBC_COMPILED`` in the environment).

    """

    name = "analytic"

    def __init__(
        self,
        robot: RobotModel,
        *,
        contact_rank: RankSettings | None = None,
        motion_rank: RankSettings | None = None,
        damping_torque_limits: Array | None = None,
        supports: Sequence[Support] = (),
        compiled: bool | None = None,
    ) -> None:
        self.robot = robot
        self.compiled = kernels.compiled() if compiled is None else bool(compiled)
        if self.compiled:
            kernels.warm_up()
        self.contact_rank = contact_rank or RankSettings()
        self.motion_rank = motion_rank or RankSettings()
        self.damping_tau_max = damping_limits(robot, damping_torque_limits)
        self.floating: FloatingBaseAnalytic | None = None
        if robot.floating_base:
            self.floating = FloatingBaseAnalytic(
                robot, supports, contact_rank=self.contact_rank, motion_rank=self.motion_rank
            )
        elif tuple(supports):
            raise ConfigError(
                f"{robot.name} has a fixed base: rigid supports need a floating base",
                field="supports",
            )

    @property
    def supports(self) -> tuple[Support, ...]:
        """The rigid supports (floating base; empty for a fixed base)."""
        return () if self.floating is None else self.floating.supports

    def reset(self) -> None:
        """Forget the supports' held poses (floating base); nothing else is kept."""
        if self.floating is not None:
            self.floating.reset()

    def priorities(self, problem: ControlProblem) -> Priorities:
        """Both levels after their rank policies, with Γ of eq. (25)."""
        return resolve_priorities(
            problem,
            cholesky(problem.kin.A),
            self.contact_rank,
            self.motion_rank,
            self.damping_tau_max,
            compiled=self.compiled,
        )

    def terms(self, problem: ControlProblem) -> AnalyticQuantities:
        """All named quantities of eqs. (6)–(25) for one tick (on the kept rows)."""
        kin = problem.kin
        nv = self.robot.nv
        pr = self.priorities(problem)
        cA = cholesky(kin.A)
        rc, rm = pr.contact, pr.motion
        Jk = rc.J
        Jbar_c_T = rc.Lambda @ rc.Ainv_JT.T  # (7)
        N_c_T = np.eye(nv) - Jk.T @ Jbar_c_T  # (8)
        drift_c = rc.basis.T @ problem.contact.drift
        mu_c = Jbar_c_T @ kin.b - rc.Lambda @ drift_c  # (9)
        p_c = Jbar_c_T @ kin.g  # (10)
        if problem.motion.k:
            Jm = rm.J
            Jbar_mc_T = rm.Lambda @ cho_solve(cA, N_c_T @ Jm.T).T  # (20)
            drift_m = rm.basis.T @ problem.motion.drift
            mu_mc = Jbar_mc_T @ kin.b - rm.Lambda @ drift_m  # (21)
            p_mc = Jbar_mc_T @ kin.g  # (22)
        else:
            Jbar_mc_T = np.zeros((0, nv))
            mu_mc = p_mc = np.zeros(0)
        return AnalyticQuantities(
            rc.Lambda,
            Jbar_c_T,
            N_c_T,
            mu_c,
            p_c,
            pr.F_c,
            rm.Lambda,
            Jbar_mc_T,
            mu_mc,
            p_mc,
            pr.F_m,
            pr.Gamma,
            _kept(rc, problem.contact.m),
            _kept(rm, problem.motion.k),
            pr.ranks,
        )

    def solve(self, problem: ControlProblem) -> ControlOutput:
        """Joint torques Γ of eq. (25) for one tick, with rank diagnostics and residuals."""
        if self.floating is not None:
            return self._solve_floating(problem, self.floating)
        if self.compiled:
            out = self._solve_compiled(problem)
            if out is not None:
                return out
        pr = self.priorities(problem)
        Gamma = pr.Gamma
        if not math.isfinite(float(Gamma @ Gamma)) and not np.all(np.isfinite(Gamma)):
            raise InvalidState(
                "analytic controller produced a non-finite torque; the model or the commanded "
                f"terms are degenerate (rank reports: {pr.ranks})"
            )
        return ControlOutput(
            tau=Gamma[self.robot.n_base :],
            qdd=pr.qdd,
            ranks=pr.ranks,
            levels=level_residuals(problem, pr.qdd),
            rows_controlled=rows_controlled(problem, pr),
        )

    def _solve_compiled(self, problem: ControlProblem) -> ControlOutput | None:
        """Eq. (25) by :func:`wbc.kernels.analytic_fixed`, or None when a rank policy acts."""
        status, out, layout = _run_kernel(problem, self.contact_rank, self.motion_rank)
        contact, nv = problem.contact, self.robot.nv
        if status:  # 3: Γ not finite, < 0: A not positive definite, else a rank policy acts
            if status == 3:
                raise InvalidState(
                    "analytic controller produced a non-finite torque; the model or the "
                    "commanded terms are degenerate"
                )
            if status < 0:
                raise InvalidState("the joint-space inertia A(q) is not positive definite")
            return None
        res = object.__new__(_CompiledOutput)
        res.__dict__.update(
            tau=out[:nv],
            qdd=out[nv : 2 * nv],
            rows_controlled=contact.channels,
            clipped=0.0,
            support_wrenches={},
            _fast=(problem, out, layout),
            _ranks=None,
            _levels=None,
        )
        return res

    def _solve_floating(self, problem: ControlProblem, fl: FloatingBaseAnalytic) -> ControlOutput:
        return fl.solve(problem, compiled=self.compiled)


class _CompiledOutput(LazyOutput):
    """A :class:`ControlOutput` whose rank reports and level statuses are built when first read.

    Same fields and values as the numpy path's output; ``ranks`` and ``levels`` come from the
    kernel's buffer (:class:`CompiledSolve`) on first access.
    """

    def solution(self) -> CompiledSolve:
        """The kernel's whole output for this tick (Λ's, forces, residuals)."""
        fast = self.__dict__["_fast"]
        if type(fast) is tuple:
            problem, out, layout = fast
            fast = self.__dict__["_fast"] = CompiledSolve(problem, out, layout, self.qdd.shape[0])
        return fast

    def _build_ranks(self) -> tuple[RankReport, ...]:
        """Rank reports, contact first (both levels full rank)."""
        return self.solution().ranks()

    def _build_levels(self) -> tuple[LevelStatus, ...]:
        """Contact and motion level status (residuals over every original row)."""
        res_c, res_m = self.solution().residuals
        return (
            record(LevelStatus, **_CONTACT_STATUS, residual=res_c),
            record(LevelStatus, **_MOTION_STATUS, residual=res_m),
        )


_CONTACT_STATUS = dict(name="contact", unit="m/s²", active=(), iterations=0, time_us=0.0, status="")
_MOTION_STATUS = dict(
    name="motion", unit="task units/s²", active=(), iterations=0, time_us=0.0, status=""
)


def floating_residuals(pr: FloatingPriorities, qdd: Array) -> tuple[LevelStatus, ...]:
    """Each level's residual ‖J q̈ − t‖ on its original (weighted) rows."""
    out = []
    for spec in pr.specs:
        unit = "m/s²" if spec.name == "contact" else "task units/s²"
        res = float(np.linalg.norm(spec.J @ qdd - spec.target)) if spec.J.shape[0] else 0.0
        out.append(LevelStatus(spec.name, res, unit))
    return tuple(out)


def floating_rows_controlled(problem: ControlProblem, pr: FloatingPriorities) -> tuple[str, ...]:
    """Names of the contact rows the contact level controls (all but the dropped ones)."""
    rows = pr.levels[0][1]
    channels = problem.contact.channels
    keep = rows.keep
    if keep is None or len(keep) == len(channels):
        return channels
    return tuple(channels[i] for i in keep)


def damping_limits(robot: RobotModel, limits: Array | None) -> Array | None:
    """Torques [N·m], (nv,), that bound each damped direction, or None (no finite limit)."""
    lim = robot.torque_limits if limits is None else np.asarray(limits, dtype=float).reshape(-1)
    if lim.shape != (robot.nu,) or np.any(~(lim > 0)):
        raise ConfigError(
            f"damping torque limits must be {robot.nu} positive values [N·m], got {lim}",
            field="damping_torque_limits",
        )
    if robot.floating_base or not np.all(np.isfinite(lim)):
        return None
    return np.array(lim, dtype=float)


def rows_controlled(problem: ControlProblem, pr: Priorities) -> tuple[str, ...]:
    """Names of the contact rows the contact level controls (all but the dropped ones)."""
    keep = pr.contact.keep
    channels = problem.contact.channels
    if keep is None or len(keep) == len(channels):
        return channels
    return tuple(channels[i] for i in keep)


def _residual(J: Array, qdd: Array, drift: Array, f_star: Array) -> float:
    """‖J q̈ + J̇q̇ − f*‖ summed over float lists (a handful of rows)."""
    return math.sqrt(
        sum(
            (y + d - f) ** 2
            for y, d, f in zip((J @ qdd).tolist(), drift.tolist(), f_star.tolist(), strict=True)
        )
    )


def contact_residual(problem: ControlProblem, qdd: Array) -> float:
    """‖J_c q̈ + J̇_c q̇ − f_c*‖ on every contact row [m/s²]."""
    c = problem.contact
    return _residual(c.J, qdd, c.drift, problem.f_star_c)


def motion_residual(problem: ControlProblem, qdd: Array) -> float:
    """‖J_m q̈ + J̇_m q̇ − f_m*‖ on every motion row [task units/s²]."""
    mo = problem.motion
    return _residual(mo.J, qdd, mo.drift, mo.f_star)


def level_residuals(problem: ControlProblem, qdd: Array) -> tuple[LevelStatus, LevelStatus]:
    """Contact and motion level status (residuals over every original row)."""
    return (
        LevelStatus("contact", contact_residual(problem, qdd), "m/s²"),
        LevelStatus("motion", motion_residual(problem, qdd), "task units/s²"),
    )
