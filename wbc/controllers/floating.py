"""Support-consistent operational-space control of a floating-base robot.

The robot stands on rigid supports (:class:`wbc.supports.Support`): ``J_s q̈ + J̇_s q̇ = a_s``,
dynamics ``A q̈ + h = Sᵀ Γ + J_sᵀ f_s`` with ``h = b + g + J_cᵀ f̂_c`` and S selecting the
actuated joints. Following Park & Khatib ("Contact consistent control framework for humanoid
robots", ICRA 2006) and Sentis & Khatib (2005), the supports are eliminated first:

    Λ_s = (J_s A⁻¹ J_sᵀ)⁻¹,   J̄_s = A⁻¹ J_sᵀ Λ_s,   N_s = I − J̄_s J_s,
    q̈ = A⁻¹ N_sᵀ (Sᵀ Γ − h) + J̄_s (a_s − J̇_s q̇),
    f_s = Λ_s (a_s − J̇_s q̇) − J̄_sᵀ (Sᵀ Γ − h),

so torques act on the motion through ``A⁻¹ N_sᵀ Sᵀ``. With
``Φ* = S N_s A⁻¹ N_sᵀ Sᵀ`` and the dynamically consistent inverse
``(S N_s)‾ = A⁻¹ N_sᵀ Sᵀ Φ*⁺``, a row set J becomes ``J* = J (S N_s)‾`` with
``Λ* = (J* Φ* J*ᵀ)⁻¹``; the contact-force rows come first (eqs. 6–11 of the paper with
these quantities), each motion level in the null space of the levels above (eqs. 19–25).

Metric. The torque produced by this chain is the ``Γᵀ Φ* Γ``-smallest (the acceleration energy
``uᵀ A u`` of the motion ``u`` it causes) among those meeting the levels in strict priority,
and it has no component in ``null(Φ*)``. That null space is the supports' internal forces (two
feet: 6 directions that change ``f_s`` and nothing else), so the choice there is the smallest
Euclidean ‖Γ‖. The hierarchical QP's last level minimises ``Γᵀ (Φ* + κ P_n) Γ`` (P_n the
projector on ``null(Φ*)``, any κ > 0): the same point, which is what makes both controllers
agree.

Computation. With ``A = L Lᵀ``: ``A⁻¹ N_sᵀ = L⁻ᵀ P L⁻¹`` where P projects off the columns of
``L⁻¹ J_sᵀ``, and ``Φ* = Bᵀ B`` with ``B = P L⁻¹ Sᵀ``. The thin SVD ``B = U Σ Vᵀ`` gives
coordinates w of the motion-producing torques, ``Γ = V Σ⁻¹ w``, in which the metric is ‖w‖²
and every level is ``J L⁻ᵀ U w = t − J q̈₀`` (q̈₀ the acceleration at Γ = 0). The levels are then
solved in turn as minimum-norm least squares in w, each in the null space of the ones above, with
the rank policies of :mod:`wbc.rank` applied to ``Λ*⁻¹`` (the support-consistent metric, so rank
decisions see the supports). :meth:`FloatingBaseAnalytic.terms` evaluates the textbook formulas
above explicitly (pseudo-inverses, no factorisation) as an independent check.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray
from scipy.linalg import lapack

from wbc.errors import ConfigError, InvalidState
from wbc.model import Kinematics, RobotModel
from wbc.problem import ControlProblem
from wbc.rank import LevelRows, RankReport, RankSettings, resolve_level
from wbc.schedule import GRAVITY, support_bound
from wbc.supports import Support

Array = NDArray[np.float64]

#: relative singular-value threshold of the support and torque maps (structural zeros)
RTOL = 1e-10


# ---------------------------------------------------------------------------- supports
class SupportSet:
    """The supports of one controller: rows, pose references and acceleration targets.

    The pose each support holds is the one it had at the first tick after construction or
    :meth:`reset`.
    """

    def __init__(self, robot: RobotModel, supports: Sequence[Support]) -> None:
        supports = tuple(supports)
        if supports and not robot.floating_base:
            raise ConfigError(
                f"{robot.name} has a fixed base: rigid supports need a floating base",
                field="supports",
            )
        if len({s.name for s in supports}) != len(supports):
            raise ConfigError("support names must be unique", field="supports")
        self.robot = robot
        self.supports = supports
        self.ids = [s.frame_id(robot) for s in supports]
        self.dims = [s.dim for s in supports]
        self.m = sum(self.dims)
        self.refs: dict[str, tuple[Array, Array]] = {}
        #: scheduled normal-force bounds [N] by support name (a release or engage in progress,
        #: or a released support); supports not listed keep their configured bounds
        self.normal_bounds: dict[str, float] = {}
        self.weight = float(pin.computeTotalMass(robot.model)) * GRAVITY  # [N]

    def set_levels(self, levels: dict[str, float]) -> None:
        """Engagement (0 released … 1 engaged) of switched supports: their normal-force bounds.

        A support at level w may carry ``w`` × its full bound (``max_normal_force``, or the
        robot's weight when unbounded); level 1 restores the configured bound.
        """
        known = {s.name: s for s in self.supports}
        bounds: dict[str, float] = {}
        for name, w in levels.items():
            sup = known.get(name)
            if sup is None:
                raise ConfigError(
                    f"no support '{name}'; supports: {', '.join(known) or '(none)'}",
                    field="schedule",
                )
            if w < 1.0:
                bounds[name] = support_bound(sup.max_normal_force, self.weight, w)
        self.normal_bounds = bounds

    def cone_bounds(self, sup: Support) -> tuple[Array, Array]:
        """(lower, upper) of ``sup``'s cone rows this tick (the scheduled normal-force bound)."""
        _, lower, upper, _ = sup.local_rows()
        bound = self.normal_bounds.get(sup.name)
        if bound is None:
            return lower, upper
        upper = upper.copy()
        lower = lower.copy()
        upper[0] = min(upper[0], bound)
        lower[0] = min(lower[0], upper[0])
        return lower, upper

    def reset(self) -> None:
        """Forget the held poses (the next tick takes the current ones)."""
        self.refs = {}

    def rows(self, kin: Kinematics) -> tuple[Array, Array, Array]:
        """(J_s (m, nv), target c_s of ``J_s q̈`` (m,), pose errors e_s (m,)) at the snapshot."""
        nv = self.robot.nv
        J = np.empty((self.m, nv))
        c = np.empty(self.m)
        e = np.empty(self.m)
        r = 0
        for s, fid in zip(self.supports, self.ids, strict=True):
            ref = self.refs.get(s.name)
            if ref is None:
                ref = self.refs[s.name] = s.reference(kin, fid)
            Js = s.terms(kin, fid)[0]
            c_s, e_s = s.acceleration_target(kin, fid, ref)
            d = s.dim
            J[r : r + d] = Js
            c[r : r + d] = c_s
            e[r : r + d] = e_s
            r += d
        return J, c, e

    def split(self, f: Array) -> dict[str, Array]:
        """A stacked support vector (m,) as one array per support."""
        out, r = {}, 0
        for s in self.supports:
            out[s.name] = f[r : r + s.dim].copy()
            r += s.dim
        return out


@dataclass(frozen=True)
class SupportSpace:
    """The supports eliminated at one tick (factored; see the module docstring).

    Attributes:
        L_inv: L⁻¹ with A = L Lᵀ, (nv, nv).
        Y_s: L⁻¹ J_sᵀ, (nv, m_s).
        Q_s: orthonormal basis of range(Y_s), (nv, r_s).
        Ys_pinv_T: (Y_sᵀ)⁺ = Y_s (Y_sᵀ Y_s)⁺, (nv, m_s).
        U: left singular vectors of B = P L⁻¹ Sᵀ (range of the motion torques), (nv, ρ).
        sigma: singular values of B, (ρ,).
        V: right singular vectors of B, (nu, ρ).
        V_n: orthonormal basis of null(Φ*) (internal forces), (nu, nu − ρ).
        qdd0: q̈ at Γ = 0 [rad/s²], (nv,).
        h: b + g + J_cᵀ f̂_c [N·m], (nv,).
        c_s: target of J_s q̈, (m_s,).

    """

    L_inv: Array
    Y_s: Array
    Q_s: Array
    Ys_pinv_T: Array
    U: Array
    sigma: Array
    V: Array
    V_n: Array
    qdd0: Array
    h: Array
    c_s: Array

    @property
    def effort_root(self) -> Array:
        """W^½ with W = Φ* + κ P_n (κ = σ_max²): ``Γᵀ W Γ = ‖W^½ Γ‖²``, (nu, nu)."""
        s_max = float(self.sigma[0]) if len(self.sigma) else 1.0
        return np.vstack([self.sigma[:, None] * self.V.T, s_max * self.V_n.T])

    def torque(self, w: Array) -> Array:
        """Γ = V Σ⁻¹ w [N·m], (nu,)."""
        return self.V @ (w / self.sigma)


def _svd(M: Array) -> tuple[Array, Array, Array]:
    U, s, Vt = np.linalg.svd(M, full_matrices=True)
    return U, s, Vt


def support_space(
    kin: Kinematics, cA: Array, J_s: Array, c_s: Array, h: Array, nb: int
) -> SupportSpace:
    """Eliminate the supports ``J_s q̈ = c_s`` at one tick (see the module docstring).

    Args:
        kin: snapshot (A, b, g).
        cA: lower Cholesky factor of A.
        J_s: stacked support rows, (m_s, nv).
        c_s: their acceleration target (a_s − J̇_s q̇), (m_s,).
        h: b + g + J_cᵀ f̂_c [N·m], (nv,).
        nb: unactuated (base) coordinates.

    """
    nv = kin.A.shape[0]
    L_inv = np.tril(lapack.dtrtri(cA, lower=1)[0])
    m_s = J_s.shape[0]
    Y_s = L_inv @ J_s.T
    if m_s:
        Uy, sy, Vyt = _svd(Y_s)
        r_s = int(np.sum(sy > RTOL * max(1.0, float(sy[0]))))
        Q_s = Uy[:, :r_s]
        Ys_pinv_T = Q_s @ ((Vyt[:r_s].T / sy[:r_s]).T)
    else:
        Q_s = np.zeros((nv, 0))
        Ys_pinv_T = np.zeros((nv, 0))
    B = L_inv[:, nb:]
    B = B - Q_s @ (Q_s.T @ B)
    U, s, Vt = _svd(B)
    rho = int(np.sum(s > RTOL * max(1.0, float(s[0])))) if len(s) else 0
    Lh = L_inv @ h
    # q̈₀ = L⁻ᵀ (−P L⁻¹ h + (Y_sᵀ)⁺ c_s)
    z = -(Lh - Q_s @ (Q_s.T @ Lh)) + Ys_pinv_T @ c_s
    qdd0 = lapack.dtrtrs(cA, z, lower=1, trans=1)[0]
    return SupportSpace(
        L_inv=L_inv,
        Y_s=Y_s,
        Q_s=Q_s,
        Ys_pinv_T=Ys_pinv_T,
        U=U[:, :rho],
        sigma=s[:rho],
        V=Vt[:rho].T,
        V_n=Vt[rho:].T,
        qdd0=qdd0,
        h=h,
        c_s=c_s,
    )


# ---------------------------------------------------------------------------- levels
@dataclass(frozen=True)
class LevelSpec:
    """One priority level before its rank policy: rows ``J q̈ ≈ t``."""

    name: str
    J: Array
    target: Array
    names: tuple[str, ...]
    settings: RankSettings


def problem_levels(
    problem: ControlProblem, contact_rank: RankSettings, motion_rank: RankSettings
) -> list[LevelSpec]:
    """The contact-force rows, then one level per motion ``level`` (rows scaled by √weight).

    One motion level is called "motion"; several are "motion[<level>]" in priority order.
    """
    c, mo = problem.contact, problem.motion
    out = [LevelSpec("contact", c.J, problem.f_star_c - c.drift, c.channels, contact_rank)]
    t_m = mo.f_star - mo.drift
    if not mo.k:
        out.append(LevelSpec("motion", mo.J, t_m, (), motion_rank))
        return out
    levels = mo.levels if len(mo.levels) == mo.k else np.zeros(mo.k, dtype=np.int64)
    weights = mo.weights if len(mo.weights) == mo.k else np.ones(mo.k)
    distinct = sorted(set(levels.tolist()))
    for lv in distinct:
        rows = np.flatnonzero(levels == lv)
        sw = np.sqrt(weights[rows])
        J = mo.J[rows] * sw[:, None]
        name = "motion" if len(distinct) == 1 else f"motion[{lv}]"
        out.append(
            LevelSpec(name, J, t_m[rows] * sw, tuple(mo.names[i] for i in rows), motion_rank)
        )
    return out


@dataclass(frozen=True)
class FloatingPriorities:
    """Every level after its rank policy, and the torque the support-consistent chain gives.

    Attributes:
        levels: (name, rows) per level, contact first; ``rows.J q̈ = rows.target`` exactly.
        specs: the levels before the rank policies (for residuals).
        space: the eliminated supports.
        w: torque coordinates (Γ = V Σ⁻¹ w), (ρ,).
        Gamma: actuated torques [N·m], (nu,).
        qdd: joint accelerations [rad/s²], (nv,).
        f_s: support wrenches on the robot, world axes, stacked, (m_s,).

    """

    levels: tuple[tuple[str, LevelRows], ...]
    specs: tuple[LevelSpec, ...]
    space: SupportSpace
    w: Array
    Gamma: Array
    qdd: Array
    f_s: Array

    @property
    def ranks(self) -> tuple[RankReport, ...]:
        """Rank reports, contact first."""
        return tuple(rows.report for _, rows in self.levels)


def _qr_full(M: Array) -> tuple[Array, Array]:
    Q, R = np.linalg.qr(M, mode="complete")
    return Q, R[: M.shape[1]]


def resolve_floating(
    problem: ControlProblem,
    cA: Array,
    J_s: Array,
    c_s: Array,
    contact_rank: RankSettings,
    motion_rank: RankSettings,
) -> FloatingPriorities:
    """Eliminate the supports, apply the rank policies level by level, and solve the chain."""
    kin = problem.kin
    robot = kin.robot
    nb = robot.n_base
    h = problem.bias + problem.contact.J.T @ problem.f_hat
    space = support_space(kin, cA, J_s, c_s, h, nb)
    U = space.U
    rho = U.shape[1]
    N: Array | None = None  # basis of the w-directions the levels above left free
    w = np.zeros(rho)
    qdd = space.qdd0.copy()
    specs = problem_levels(problem, contact_rank, motion_rank)
    out = []
    for spec in specs:
        J, t = spec.J, spec.target
        m = J.shape[0]
        p = rho if N is None else N.shape[1]
        if m == 0:
            out.append((spec.name, _empty_rows(J, t, spec.name)))
            continue
        Yk = lapack.dtrtrs(cA, J.T, lower=1)[0]  # L⁻¹ Jᵀ
        Mk = Yk.T @ U  # J L⁻ᵀ U: the level's rows in w
        MkN = Mk if N is None else Mk @ N
        a0 = J @ qdd
        # a level with more rows than free directions: first its least-squares directions
        # (the p largest eigen-directions of Λ*⁻¹), which the exact solve below then meets
        pre = None
        Jr, tr, a0r, names = J, t, a0, spec.names
        if m > p:
            _, Vv = np.linalg.eigh(MkN @ MkN.T)
            pre = Vv[:, m - p :]
            Jr, tr, a0r = pre.T @ J, pre.T @ t, pre.T @ a0
            MkN = pre.T @ MkN
            names = tuple(f"{spec.name}/ls{i}" for i in range(p))
        Ainv_JT = lapack.dtrtrs(cA, Yk, lower=1, trans=1)[0]
        if pre is not None:
            Ainv_JT = Ainv_JT @ pre
        G = MkN @ MkN.T
        rows = resolve_level(
            Jr, tr, 0.5 * (G + G.T), Ainv_JT, names, spec.settings, spec.name, a0=a0r
        )
        basis = rows.basis
        Mr = basis.T @ MkN
        r = Mr.shape[0]
        if pre is not None:
            basis = pre @ basis
        report = replace(rows.report, n_rows=m, available=p)
        if pre is not None:  # damped least-squares directions: name the rows they weigh on
            report = replace(report, rows_damped=())
        keep = rows.keep if pre is None else None
        rows = LevelRows(rows.J, rows.target, rows.Lambda, rows.Ainv_JT, basis, keep, report)
        out.append((spec.name, rows))
        if r == 0 or p == 0:
            continue
        Q, R = _qr_full(Mr.T)
        rhs = rows.target - rows.J @ qdd
        y = Q[:, :r] @ lapack.dtrtrs(R, rhs, lower=0, trans=1)[0]
        dw = y if N is None else N @ y
        w += dw
        qdd += lapack.dtrtrs(cA, U @ dw, lower=1, trans=1)[0]
        N = Q[:, r:] if N is None else N @ Q[:, r:]
    Gamma = space.torque(w)
    f_s = _support_force(space, Gamma, nb)
    if not (np.all(np.isfinite(Gamma)) and np.all(np.isfinite(qdd))):
        raise InvalidState(
            "the floating-base chain produced a non-finite torque; the model or the commanded "
            f"terms are degenerate (ranks: {[rw.report for _, rw in out]})"
        )
    return FloatingPriorities(tuple(out), tuple(specs), space, w, Gamma, qdd, f_s)


def _support_force(space: SupportSpace, Gamma: Array, nb: int) -> Array:
    """f_s = Λ_s c_s − J̄_sᵀ (Sᵀ Γ − h) = (Y_sᵀ Y_s)⁺ (c_s − Y_sᵀ L⁻¹ (Sᵀ Γ − h))."""
    u = -space.h.copy()
    u[nb:] += Gamma
    x = space.c_s - space.Y_s.T @ (space.L_inv @ u)
    P = space.Ys_pinv_T
    return P.T @ (P @ x)


def _empty_rows(J: Array, t: Array, name: str) -> LevelRows:
    nv = J.shape[1]
    return LevelRows(
        J,
        t,
        np.zeros((0, 0)),
        np.zeros((nv, 0)),
        np.zeros((0, 0)),
        np.zeros(0, dtype=np.int64),
        RankReport(name, 0, 0, math.inf),
    )


# ---------------------------------------------------------------------------- explicit terms
@dataclass(frozen=True)
class FloatingTerms:
    """The textbook quantities at one tick (explicit pseudo-inverses; tests and inspection).

    Attributes:
        Lambda_s: (J_s A⁻¹ J_sᵀ)⁻¹, (m_s, m_s).
        Jbar_s: A⁻¹ J_sᵀ Λ_s, (nv, m_s).
        N_s: I − J̄_s J_s, (nv, nv).
        Phi_star: S N_s A⁻¹ N_sᵀ Sᵀ, (nu, nu).
        SN_bar: (S N_s)‾ = A⁻¹ N_sᵀ Sᵀ Φ*⁺, (nv, nu).
        J_star: J (S N_s)‾ per level (kept rows), each (r, nu).
        Lambda_star: (J* Φ* J*ᵀ)⁻¹ per level, projected into the levels above, each (r, r).
        Gamma: Σ_k (J*_k|prev)ᵀ Λ*_k|prev (t_k − J_k q̈_prev) [N·m], (nu,).

    """

    Lambda_s: Array
    Jbar_s: Array
    N_s: Array
    Phi_star: Array
    SN_bar: Array
    J_star: tuple[Array, ...]
    Lambda_star: tuple[Array, ...]
    Gamma: Array


def explicit_terms(problem: ControlProblem, J_s: Array, c_s: Array, pr: FloatingPriorities):
    """Evaluate the support-consistent chain with the textbook formulas on ``pr``'s kept rows.

    Every level's torque is ``(J*_k N*_prevᵀ)ᵀ Λ*_k|prev (t_k − J_k q̈_prev)`` with
    ``N*_prevᵀ = I − Σ J*ᵀ Λ* J* Φ*`` over the levels above (dynamically consistent in Φ*).
    """
    kin = problem.kin
    robot = kin.robot
    nb, nv = robot.n_base, robot.nv
    A = kin.A
    A_inv = np.linalg.inv(A)
    h = pr.space.h
    S = robot.S
    Lambda_s = np.linalg.pinv(J_s @ A_inv @ J_s.T)
    Jbar_s = A_inv @ J_s.T @ Lambda_s
    N_s = np.eye(nv) - Jbar_s @ J_s
    Phi = S @ N_s @ A_inv @ N_s.T @ S.T
    Phi = 0.5 * (Phi + Phi.T)
    Phi_pinv = np.linalg.pinv(Phi, rcond=1e-9, hermitian=True)
    SN_bar = A_inv @ N_s.T @ S.T @ Phi_pinv
    qdd0 = -N_s @ A_inv @ h + Jbar_s @ c_s
    Gamma = np.zeros(robot.nu)
    N_T = np.eye(robot.nu)  # torque null space of the levels above, transposed form
    J_stars, Lambdas = [], []
    for _, rows in pr.levels:
        if not rows.J.shape[0]:
            continue
        J_star = rows.J @ SN_bar
        Jp = J_star @ N_T.T  # J*_k N*_prev: the level in the null space of the ones above
        L_inv = Jp @ Phi @ Jp.T
        Lam = np.linalg.pinv(0.5 * (L_inv + L_inv.T), rcond=1e-12, hermitian=True)
        qdd = qdd0 + A_inv @ N_s.T @ S.T @ Gamma
        F = Lam @ (rows.target - rows.J @ qdd)
        Gamma = Gamma + Jp.T @ F
        N_T = N_T - Jp.T @ Lam @ Jp @ Phi
        J_stars.append(J_star)
        Lambdas.append(Lam)
    _ = nb
    # numpy's stub types pinv of a float64 array as floating, not float64 (the ignore below)
    return FloatingTerms(Lambda_s, Jbar_s, N_s, Phi, SN_bar, tuple(J_stars), tuple(Lambdas), Gamma)  # type: ignore[arg-type]


# ---------------------------------------------------------------------------- controller
class FloatingBaseAnalytic:
    """The analytic controller of a floating-base robot on rigid supports.

    Args:
        robot: the controller's model (floating base).
        supports: the rigid supports (at least one unless a contact holds the robot).
        contact_rank: rank policy of the contact-force rows (in Λ*⁻¹).
        motion_rank: rank policy of every motion level (in Λ*⁻¹, projected).

    """

    name = "analytic"

    def __init__(
        self,
        robot: RobotModel,
        supports: Sequence[Support],
        *,
        contact_rank: RankSettings | None = None,
        motion_rank: RankSettings | None = None,
    ) -> None:
        self.robot = robot
        self.support_set = SupportSet(robot, supports)
        self.contact_rank = contact_rank or RankSettings()
        self.motion_rank = motion_rank or RankSettings()
        self.last: FloatingPriorities | None = None

    @property
    def supports(self) -> tuple[Support, ...]:
        """The supports."""
        return self.support_set.supports

    def reset(self) -> None:
        """Forget the supports' held poses."""
        self.support_set.reset()

    def priorities(self, problem: ControlProblem, cA: Array) -> FloatingPriorities:
        """All levels after their rank policies, with the chain's Γ, q̈ and f_s."""
        J_s, c_s, _ = self.support_set.rows(problem.kin)
        return resolve_floating(problem, cA, J_s, c_s, self.contact_rank, self.motion_rank)

    def terms(self, problem: ControlProblem, cA: Array) -> FloatingTerms:
        """The textbook quantities (explicit pseudo-inverses) at this tick."""
        J_s, c_s, _ = self.support_set.rows(problem.kin)
        pr = resolve_floating(problem, cA, J_s, c_s, self.contact_rank, self.motion_rank)
        return explicit_terms(problem, J_s, c_s, pr)
