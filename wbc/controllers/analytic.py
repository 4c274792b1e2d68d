"""The analytic Park–Khatib multi-contact controller, eqs. (4)–(25).

Contact-force control has strict priority; motion runs in the dynamically consistent null space
N_cᵀ. With an exact model and f̂_c = f_c the closed loop is ϑ̇_c = f_c* (eq. 12) and ẍ_m = f_m*
(eq. 24). A is factored once per tick (Cholesky); Λ_c and Λ_m|c come from the rank policy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import lapack

from wbc.controllers.base import ControlOutput, LevelStatus
from wbc.errors import ConfigError, InvalidState
from wbc.model import RobotModel
from wbc.problem import ControlProblem
from wbc.rank import RankReport, RankSettings, resolve

Array = NDArray[np.float64]


def _cholesky(A: Array) -> Array:
    """Lower Cholesky factor of the joint-space inertia (LAPACK dpotrf, ~1 µs)."""
    c, info = lapack.dpotrf(A, lower=1, clean=0)
    if info != 0:
        raise InvalidState(f"the joint-space inertia A(q) is not positive definite (dpotrf {info})")
    return c


def _cho_solve(c: Array, B: Array) -> Array:
    """A⁻¹ B from the Cholesky factor of A (LAPACK dpotrs)."""
    x, _ = lapack.dpotrs(c, B, lower=1)
    return x


@dataclass(frozen=True)
class AnalyticTerms:
    """The named quantities of eqs. (6)–(25) at one tick (kept contact and motion rows only).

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
    Gamma: Array  # (nv,) eq. (25), plus J_dᵀ f̂_d for dropped rows
    keep_c: NDArray[np.int64]
    keep_m: NDArray[np.int64]
    ranks: tuple[RankReport, ...]


class AnalyticController:
    """Γ = J_cᵀ F_c + N_cᵀ J_mᵀ F_m (eq. 25) for a fixed-base robot.

    Args:
        robot: the controller's model (fixed base).
        contact_rank: rank policy and tolerances for Λ_c (eq. 6).
        motion_rank: rank policy and tolerances for Λ_m|c (eq. 19).

    """

    name = "analytic"

    def __init__(
        self,
        robot: RobotModel,
        *,
        contact_rank: RankSettings | None = None,
        motion_rank: RankSettings | None = None,
    ) -> None:
        if robot.floating_base:
            raise ConfigError(
                f"the analytic controller handles fixed-base robots; {robot.name} has a floating "
                "base: use the hierarchical QP controller (controller: hqp)",
                field="controller",
            )
        self.robot = robot
        self.contact_rank = contact_rank or RankSettings()
        self.motion_rank = motion_rank or RankSettings()
        self._I = np.eye(robot.nv)

    def terms(self, problem: ControlProblem) -> AnalyticTerms:
        """All named quantities of eqs. (6)–(25) for one tick."""
        kin = problem.kin
        nv = self.robot.nv
        A, b, g = kin.A, kin.b, kin.g
        cA = _cholesky(A)
        J_c, f_hat = problem.J_c, problem.f_hat
        contact = problem.contact
        empty = np.zeros(0)

        # ---- contact level, eqs. (6)–(11)
        if contact.m:
            Ainv_JcT = _cho_solve(cA, J_c.T)
            Lambda_c_inv = J_c @ Ainv_JcT  # (6)
            res_c = resolve(Lambda_c_inv, contact.channels, self.contact_rank, "contact")
            keep = res_c.keep
            Jk = J_c[keep]
            Ainv_JkT = Ainv_JcT[:, keep]
            Lambda_c = res_c.Lambda
            Jbar_c_T = Lambda_c @ Ainv_JkT.T  # (7)
            N_c_T = self._I - Jk.T @ Jbar_c_T  # (8)
            mu_c = Jbar_c_T @ b - Lambda_c @ contact.drift[keep]  # (9)
            p_c = Jbar_c_T @ g  # (10)
            F_c = Lambda_c @ problem.f_star_c[keep] + mu_c + p_c + f_hat[keep]  # (11)
            tau_c = Jk.T @ F_c
            if len(keep) < contact.m:  # dropped rows: still compensate their measured force
                dropped = np.setdiff1d(np.arange(contact.m), keep)
                tau_c = tau_c + J_c[dropped].T @ f_hat[dropped]
            report_c = res_c.report
        else:
            keep = np.zeros(0, dtype=np.int64)
            Ainv_JkT = np.zeros((nv, 0))
            Lambda_c, Jbar_c_T = np.zeros((0, 0)), np.zeros((0, nv))
            N_c_T = self._I
            mu_c = p_c = F_c = empty
            tau_c = np.zeros(nv)
            report_c = RankReport("contact", 0, 0, np.inf)

        # ---- motion level in the null space, eqs. (19)–(23)
        motion = problem.motion
        ranks = [report_c]
        Gamma = tau_c
        if motion.k:
            J_m = motion.J
            Ainv_JmT = _cho_solve(cA, J_m.T)
            # (19): J_m A⁻¹ N_cᵀ J_mᵀ = J_m A⁻¹ J_mᵀ − (J_m A⁻¹ J_cᵀ) Λ_c (J_m A⁻¹ J_cᵀ)ᵀ
            C = J_m @ Ainv_JkT
            Lambda_mc_inv = J_m @ Ainv_JmT - C @ Lambda_c @ C.T
            Lambda_mc_inv = 0.5 * (Lambda_mc_inv + Lambda_mc_inv.T)
            res_m = resolve(Lambda_mc_inv, motion.names, self.motion_rank, "motion")
            keep_m = res_m.keep
            Lambda_mc = res_m.Lambda
            Jbar_mc_T = Lambda_mc @ Ainv_JmT[:, keep_m].T  # (20)
            mu_mc = Jbar_mc_T @ b - Lambda_mc @ motion.drift[keep_m]  # (21)
            p_mc = Jbar_mc_T @ g  # (22)
            coupling = Jbar_mc_T @ (J_c.T @ f_hat - tau_c)  # J̄_m|cᵀ J_cᵀ (f̂_c − F_c)
            F_m = Lambda_mc @ motion.f_star[keep_m] + mu_mc + p_mc + coupling  # (23)
            Gamma = tau_c + N_c_T @ (J_m[keep_m].T @ F_m)  # (25)
            ranks.append(res_m.report)
        else:
            keep_m = np.zeros(0, dtype=np.int64)
            Lambda_mc, Jbar_mc_T = np.zeros((0, 0)), np.zeros((0, nv))
            mu_mc = p_mc = F_m = empty
        return AnalyticTerms(
            Lambda_c,
            Jbar_c_T,
            N_c_T,
            mu_c,
            p_c,
            F_c,
            Lambda_mc,
            Jbar_mc_T,
            mu_mc,
            p_mc,
            F_m,
            Gamma,
            keep,
            keep_m,
            tuple(ranks),
        )

    def _fast_gamma(self, problem: ControlProblem, cA: Array) -> tuple[Array, tuple] | None:
        """Γ of eq. (25) with few array operations, or None when a rank policy dropped rows.

        The same quantities as :meth:`terms`, regrouped so that one Cholesky solve and one Gram
        matrix serve both levels: with J = [J_c; J_m], and A⁻¹ applied to [Jᵀ, b + g] at once,

        - F_c = Λ_c (f_c* − J̇_c q̇ + J_c A⁻¹(b + g)) + f̂_c  (eqs. 9–11: μ_c + p_c = J̄_cᵀ(b + g)
          − Λ_c J̇_c q̇);
        - F_m = Λ_m|c (f_m* − J̇_m q̇ + J_m A⁻¹(b + g) + C (f̂_c − F_c)), C = J_m A⁻¹ J_cᵀ
          (eqs. 21–23, the coupling term J̄_m|cᵀ J_cᵀ(f̂_c − F_c));
        - Γ = J_cᵀ (F_c − Λ_c Cᵀ F_m) + J_mᵀ F_m  (eq. 25, N_cᵀ = I − J_cᵀ J̄_cᵀ).

        Returns:
            (Γ, rank reports), or None if :meth:`terms` must be used.

        """
        kin = problem.kin
        contact, motion = problem.contact, problem.motion
        m, k = contact.m, motion.k
        if not (m and k):
            return None
        bg = kin.b + kin.g
        Jb = np.concatenate((contact.J, motion.J, bg[None, :]))  # (m + k + 1, nv)
        X = _cho_solve(cA, Jb.T)  # A⁻¹ [J_cᵀ J_mᵀ (b + g)]
        G = Jb[: m + k] @ X  # [J_c; J_m] A⁻¹ [J_cᵀ J_mᵀ (b + g)]
        res_c = resolve(G[:m, :m], contact.channels, self.contact_rank, "contact")  # (6)
        if len(res_c.keep) < m:
            return None
        Lambda_c = res_c.Lambda
        F_c = Lambda_c @ (problem.f_star_c - contact.drift + G[:m, -1]) + problem.f_hat  # (11)
        C = G[m:, :m]
        Lambda_mc_inv = G[m:, m : m + k] - C @ Lambda_c @ C.T  # (19)
        Lambda_mc_inv += Lambda_mc_inv.T
        Lambda_mc_inv *= 0.5
        res_m = resolve(Lambda_mc_inv, motion.names, self.motion_rank, "motion")
        if len(res_m.keep) < k:
            return None
        F_m = res_m.Lambda @ (
            motion.f_star - motion.drift + G[m:, -1] + C @ (problem.f_hat - F_c)
        )  # (23)
        Gamma = Jb[: m + k].T @ np.concatenate((F_c - Lambda_c @ (C.T @ F_m), F_m))  # (25)
        return Gamma, (res_c.report, res_m.report)

    def solve(self, problem: ControlProblem) -> ControlOutput:
        """Joint torques Γ of eq. (25) for one tick, with rank diagnostics and residuals."""
        kin = problem.kin
        cA = _cholesky(kin.A)
        contact, motion = problem.contact, problem.motion
        fast = self._fast_gamma(problem, cA)
        if fast is not None:
            Gamma, ranks = fast
            controlled = contact.channels
        else:
            terms = self.terms(problem)
            Gamma, ranks = terms.Gamma, terms.ranks
            controlled = tuple(contact.channels[i] for i in terms.keep_c)
        if not math.isfinite(float(Gamma @ Gamma)) and not np.all(np.isfinite(Gamma)):
            raise InvalidState(
                "analytic controller produced a non-finite torque; the model or the commanded "
                f"terms are degenerate (rank reports: {ranks})"
            )
        h = kin.b + kin.g + problem.J_c.T @ problem.f_hat
        qdd = _cho_solve(cA, Gamma - h)
        # level residuals ‖J q̈ + J̇q̇ − f*‖ as float sums (a handful of rows)
        e_c = (contact.J @ qdd).tolist()
        e_m = (motion.J @ qdd).tolist()
        r_c = math.sqrt(
            sum(
                (y + d - f) ** 2
                for y, d, f in zip(
                    e_c, contact.drift.tolist(), problem.f_star_c.tolist(), strict=True
                )
            )
        )
        r_m = math.sqrt(
            sum(
                (y + d - f) ** 2
                for y, d, f in zip(e_m, motion.drift.tolist(), motion.f_star.tolist(), strict=True)
            )
        )
        levels = (
            LevelStatus("contact", r_c, "m/s²"),
            LevelStatus("motion", r_m, "task units/s²"),
        )
        return ControlOutput(
            tau=Gamma[self.robot.n_base :],
            qdd=qdd,
            ranks=ranks,
            levels=levels,
            rows_controlled=controlled,
        )
