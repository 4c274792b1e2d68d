"""The analytic Park–Khatib multi-contact controller, eqs. (4)–(25).

Contact-force control has strict priority; motion runs in the dynamically consistent null space
N_cᵀ. With an exact model and f̂_c = f_c the closed loop is ϑ̇_c = f_c* (eq. 12) and ẍ_m = f_m*
(eq. 24). A is factored once per tick (Cholesky); Λ_c and Λ_m|c come from the rank policy.
"""

from __future__ import annotations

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

    def solve(self, problem: ControlProblem) -> ControlOutput:
        """Joint torques Γ of eq. (25) for one tick, with rank diagnostics and residuals."""
        terms = self.terms(problem)
        Gamma = terms.Gamma
        if not np.all(np.isfinite(Gamma)):
            raise InvalidState(
                "analytic controller produced a non-finite torque; the model or the commanded "
                f"terms are degenerate (rank reports: {terms.ranks})"
            )
        kin = problem.kin
        contact, motion = problem.contact, problem.motion
        h = kin.b + kin.g + problem.J_c.T @ problem.f_hat
        qdd = np.linalg.solve(kin.A, Gamma - h)
        levels = (
            LevelStatus(
                "contact",
                float(np.linalg.norm(contact.J @ qdd + contact.drift - problem.f_star_c)),
                "m/s²",
            ),
            LevelStatus(
                "motion",
                float(np.linalg.norm(motion.J @ qdd + motion.drift - motion.f_star)),
                "task units/s²",
            ),
        )
        return ControlOutput(
            tau=Gamma[self.robot.n_base :],
            qdd=qdd,
            ranks=terms.ranks,
            levels=levels,
            rows_controlled=tuple(contact.channels[i] for i in terms.keep_c),
        )
