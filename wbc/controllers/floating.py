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

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray
from scipy.linalg import lapack

from wbc import kernels
from wbc.controllers.base import ControlOutput, LazyOutput, LevelStatus
from wbc.errors import ConfigError, InvalidState
from wbc.model import Kinematics, RobotModel
from wbc.problem import ControlProblem
from wbc.rank import LevelRows, RankPolicy, RankReport, RankSettings, resolve_level
from wbc.schedule import GRAVITY, support_bound
from wbc.supports import Support

Array = NDArray[np.float64]

#: a plan of the compiled chain with the ``normal_bounds`` it was built for (:func:`chain_plan`)
_CachedPlan = tuple[object, Array, tuple[str, ...], list[int], int, list[int]]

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
        # planes held rigidly (no pose feedback): their rows are the frame Jacobian and their
        # target −J̇_s q̇, read without the velocity and pose the feedback would need
        self._rigid_plane = [
            s.kind == "plane" and s.kp == 0.0 and s.kd in (None, 0.0) for s in supports
        ]
        local = [s.local_rows() for s in supports]
        n_cone = sum(r[0].shape[0] for r in local)
        K = np.zeros((n_cone, 6))
        starts = [0]
        for s, (Ks, _, _, _) in zip(supports, local, strict=True):
            K[starts[-1] : starts[-1] + Ks.shape[0], : s.dim] = Ks
            starts.append(starts[-1] + Ks.shape[0])
        #: the cone rows of every support in its cone axes, (n_cone, 6), zero beyond its dim
        self.cone_K = K
        #: ``[S, dim_0 …, cone_start_0 … cone_start_S]`` (floats): the kernel's support layout
        self.cone_layout = np.array(
            [len(supports), *(s.dim for s in supports), *starts], dtype=float
        )
        self._cone_bounds: tuple[object, float, Array, Array] | None = None
        #: the compiled chain's plans (:func:`chain_plan`) by problem shape, with the
        #: ``normal_bounds`` they were built for
        self.plans: dict[tuple[object, ...], _CachedPlan] = {}
        self._fixed_R: list[list[list[float]] | None] | None = None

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
        e = np.zeros(self.m)
        r = 0
        refs = self.refs
        for s, fid, rigid in zip(self.supports, self.ids, self._rigid_plane, strict=True):
            d = s.dim
            if rigid and s.name in refs:
                J[r : r + d] = kin.frame_jacobian(fid)
                np.negative(kin.frame_drift(fid), out=c[r : r + d])
                r += d
                continue
            terms = s.terms(kin, fid)
            ref = refs.get(s.name)
            if ref is None:
                ref = refs[s.name] = s.reference(kin, fid, terms)
            J[r : r + d] = terms[0]
            s.acceleration_target_into(kin, fid, ref, terms, c[r : r + d], e[r : r + d])
            r += d
        return J, c, e

    def cone_rotations(self, kin: Kinematics) -> Array:
        """R_world_cone of every support at the snapshot, (S, 3, 3)."""
        fixed = self._fixed_R
        if fixed is None:  # a support with a fixed normal has a constant cone rotation
            fixed = self._fixed_R = [
                None if s.normal is None else s.cone_rotation(kin, fid).tolist()
                for s, fid in zip(self.supports, self.ids, strict=True)
            ]
        return np.array(
            [
                kin.frame_state(fid)[0] if R is None else R
                for fid, R in zip(self.ids, fixed, strict=True)
            ]
        )

    def cone_limits(self, tol: float) -> tuple[Array, Array]:
        """(lower − tol, upper + tol) of every cone row this tick (scheduled bounds included)."""
        cached = self._cone_bounds
        if cached is not None and cached[0] is self.normal_bounds and cached[1] == tol:
            return cached[2], cached[3]
        lo, hi = [], []
        for s in self.supports:
            kl, ku = self.cone_bounds(s)
            lo.append(kl - tol)
            hi.append(ku + tol)
        klo = np.concatenate(lo) if lo else np.zeros(0)
        khi = np.concatenate(hi) if hi else np.zeros(0)
        self._cone_bounds = (self.normal_bounds, tol, klo, khi)
        return klo, khi

    def split(self, f: Array) -> dict[str, Array]:
        """A stacked support vector (m,) as one array per support."""
        out, r = {}, 0
        for s in self.supports:
            out[s.name] = f[r : r + s.dim].copy()
            r += s.dim
        return out


class SupportSpace:
    """The supports eliminated at one tick (factored; see the module docstring).

    The motion-producing part of the acceleration is ``q̈ = q̈₀ + X w`` with w the torque
    coordinates, in which the torque metric Φ* is ‖w‖² and ``Γ = T_w w``.

    Attributes:
        cA: lower Cholesky factor L of A (A = L Lᵀ), (nv, nv).
        Y_s: L⁻¹ J_sᵀ, (nv, m_s).
        Q_s: orthonormal basis of range(Y_s), (nv, r_s).
        Ys_pinv_T: (Y_sᵀ)⁺ = Y_s (Y_sᵀ Y_s)⁺, (nv, m_s).
        U: orthonormal basis of range(B), B = P L⁻¹ Sᵀ (range of the motion torques), (nv, ρ).
        X: L⁻ᵀ U: the acceleration each torque coordinate produces, (nv, ρ).
        T_w: torque of each coordinate, Γ = T_w w [N·m], (nu, ρ).
        qdd0: q̈ at Γ = 0 [rad/s²], (nv,).
        h: b + g + J_cᵀ f̂_c [N·m], (nv,).
        c_s: target of J_s q̈, (m_s,).
        nb: unactuated (base) coordinates.

    """

    def __init__(
        self,
        cA: Array,
        Y_s: Array,
        Q_s: Array,
        Ys_pinv_T: Array,
        U: Array,
        X: Array,
        T_w: Array,
        qdd0: Array,
        h: Array,
        c_s: Array,
        nb: int,
        root: Array | None = None,
    ) -> None:
        self.cA = cA
        self.Y_s = Y_s
        self.Q_s = Q_s
        self.Ys_pinv_T = Ys_pinv_T
        self.U = U
        self.X = X
        self.T_w = T_w
        self.qdd0 = qdd0
        self.h = h
        self.c_s = c_s
        self.nb = nb
        self._root = root

    @property
    def rho(self) -> int:
        """Number of torque coordinates (rank of Φ*)."""
        return self.U.shape[1]

    @property
    def effort_root(self) -> Array:
        """W^½ with W = Φ* + κ P_n (κ = σ_max² of B): ``Γᵀ W Γ = ‖W^½ Γ‖²``, (nu, nu).

        Computed on first use (an SVD of the torque map B; only the QP path needs it).
        """
        if self._root is None:
            # B = U (Uᵀ B) and Uᵀ B = (L⁻ᵀ U)ᵀ Sᵀ = X[nb:]ᵀ: the same singular values and V
            _, s, Vt = _svd(self.X[self.nb :].T)
            rho = self.rho
            s_max = float(s[0]) if len(s) else 1.0
            self._root = np.vstack([s[:rho, None] * Vt[:rho], s_max * Vt[rho:]])
        return self._root

    def torque(self, w: Array) -> Array:
        """Γ = T_w w [N·m], (nu,)."""
        return self.T_w @ w


def _svd(M: Array) -> tuple[Array, Array, Array]:
    U, s, Vt = np.linalg.svd(M, full_matrices=True)
    return U, s, Vt


#: a triangular factor whose smallest |diagonal| is below this × its largest is treated as
#: rank-deficient: the SVD path then decides the ranks with ``RTOL``
QR_RTOL = 1e-7


def _qr(M: Array) -> tuple[Array, Array] | None:
    """``M = Q [R; 0]`` for a tall M (p × k): full Q (p × p) and R (k × k); None if R is singular.

    R is the upper triangle of the second array (its strict lower triangle is not zero). Raw
    LAPACK (dgeqrf + dorgqr). "Singular": some |R_ii| ≤ ``QR_RTOL`` · max |R_ii|.
    """
    p, k = M.shape
    a, tau, _, info = lapack.dgeqrf(M)
    if info != 0:  # pragma: no cover - LAPACK failure on a small finite matrix
        return None
    d = np.abs(a.diagonal())
    if k and not d.min() > QR_RTOL * d.max():
        return None
    R = a[:k]  # upper triangle: R (the strict lower part holds reflectors; callers read only R)
    if p > k:
        full = np.empty((p, p))
        full[:, :k] = a
        a = full
    Q, _, info = lapack.dorgqr(a, tau)
    if info != 0:  # pragma: no cover
        return None
    return Q, R


def support_space(
    kin: Kinematics, cA: Array, J_s: Array, c_s: Array, h: Array, nb: int
) -> SupportSpace:
    """Eliminate the supports ``J_s q̈ = c_s`` at one tick (see the module docstring).

    Two QR factorisations when the supports are independent and leave every base direction
    controlled (``Y_s`` of full column rank, ``B`` of full row rank on the complement of
    ``range(Y_s)``): then ``U`` is that complement and ``Γ = B⁺ U w`` follows from the
    triangular factor of ``Bᵀ U``. Otherwise (a redundant or too weak set of supports) two
    SVDs decide the ranks.

    Args:
        kin: snapshot (A, b, g).
        cA: lower Cholesky factor of A.
        J_s: stacked support rows, (m_s, nv).
        c_s: their acceleration target (a_s − J̇_s q̇), (m_s,).
        h: b + g + J_cᵀ f̂_c [N·m], (nv,).
        nb: unactuated (base) coordinates.

    """
    nv = cA.shape[0]
    nu = nv - nb
    m_s = J_s.shape[0]
    Y_s = lapack.dtrtrs(cA, J_s.T, lower=1)[0] if m_s else np.zeros((nv, 0))
    qr = _qr(Y_s) if 0 < m_s < nv and nv - m_s <= nu else None
    if qr is not None:
        Q, R_s = qr
        XQ = lapack.dtrtrs(cA, Q, lower=1, trans=1)[0]  # L⁻ᵀ [Q_s, U]
        X = XQ[:, m_s:]
        Bt = X[nb:]  # Bᵀ U (nu × ρ) = Q_b R_b
        b, _, _, info = lapack.dgeqrf(Bt)
        d = np.abs(b.diagonal())
        if info == 0 and d.min() > QR_RTOL * d.max():
            # Γ = B⁺ U w = (Bᵀ U) (Uᵀ B Bᵀ U)⁻¹ w with Uᵀ B Bᵀ U = R_bᵀ R_b;  (Y_sᵀ)⁺ = Q_s R_s⁻ᵀ
            T_w = lapack.dpotrs(b[: Bt.shape[1]], Bt.T, lower=0)[0].T
            Q_s = Q[:, :m_s]
            Ys_pinv_T = lapack.dtrtrs(R_s, Q_s.T, lower=0)[0].T
            U = Q[:, m_s:]
            Lh = lapack.dtrtrs(cA, h, lower=1)[0]
            # q̈₀ = L⁻ᵀ (−U Uᵀ L⁻¹ h + Q_s R_s⁻ᵀ c_s)
            qdd0 = XQ[:, :m_s] @ lapack.dtrtrs(R_s, c_s, lower=0, trans=1)[0] - X @ (U.T @ Lh)
            return SupportSpace(cA, Y_s, Q_s, Ys_pinv_T, U, X, T_w, qdd0, h, c_s, nb)
    return _support_space_svd(cA, Y_s, c_s, h, nb)


def _support_space_svd(cA: Array, Y_s: Array, c_s: Array, h: Array, nb: int) -> SupportSpace:
    """:func:`support_space` with the ranks decided by SVDs (degenerate supports)."""
    nv = cA.shape[0]
    L_inv = np.tril(lapack.dtrtri(cA, lower=1)[0])
    m_s = Y_s.shape[1]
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
    U = U[:, :rho]
    X = lapack.dtrtrs(cA, U, lower=1, trans=1)[0]
    s_max = float(s[0]) if len(s) else 1.0
    root = np.vstack([s[:rho, None] * Vt[:rho], s_max * Vt[rho:]])
    T_w = Vt[:rho].T / s[:rho]
    return SupportSpace(cA, Y_s, Q_s, Ys_pinv_T, U, X, T_w, qdd0, h, c_s, nb, root)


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
    if len(distinct) == 1 and bool(np.all(weights == 1.0)):  # one level of unit weights
        out.append(LevelSpec("motion", mo.J, t_m, tuple(mo.names), motion_rank))
        return out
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
    c = problem.contact
    h = problem.bias + c.J.T @ problem.f_hat if c.m else problem.bias
    space = support_space(kin, cA, J_s, c_s, h, nb)
    X = space.X
    rho = X.shape[1]
    N: Array | None = None  # basis of the w-directions the levels above left free
    w = np.zeros(rho)
    qdd = space.qdd0.copy()
    specs = problem_levels(problem, contact_rank, motion_rank)
    out = []
    last = len(specs) - 1
    for index, spec in enumerate(specs):
        J, t = spec.J, spec.target
        m = J.shape[0]
        p = rho if N is None else N.shape[1]
        if m == 0:
            out.append((spec.name, _empty_rows(J, t, spec.name)))
            continue
        Mk = J @ X  # J L⁻ᵀ U: the level's rows in w
        MkN = Mk if N is None else Mk @ N
        a0 = J @ qdd
        # a level with more rows than free directions: first its least-squares directions
        # (an orthonormal basis of the range of its rows in the free directions), which the
        # exact solve below then meets
        pre = None
        Jr, tr, a0r, names = J, t, a0, spec.names
        if m > p:
            pre = _range_basis(MkN)
            Jr, tr, a0r = pre.T @ J, pre.T @ t, pre.T @ a0
            MkN = pre.T @ MkN
            names = _ls_names(spec.name, p)
        Ainv_JT = lapack.dpotrs(cA, Jr.T, lower=1)[0]
        G = MkN @ MkN.T
        rows = resolve_level(
            Jr, tr, 0.5 * (G + G.T), Ainv_JT, names, spec.settings, spec.name, a0=a0r
        )
        basis = rows.basis
        kept_all = rows.keep is not None and len(rows.keep) == len(tr)  # basis = identity
        Mr = MkN if kept_all else basis.T @ MkN
        r = Mr.shape[0]
        if pre is not None:
            # damped least-squares directions: no original row is named as damped
            report = replace(rows.report, n_rows=m, available=p, rows_damped=())
            full_basis = pre if kept_all else pre @ basis
            rows = LevelRows(
                rows.J, rows.target, rows.Lambda, rows.Ainv_JT, full_basis, None, report
            )
        else:
            report = replace(rows.report, n_rows=m, available=p)
            rows = LevelRows(
                rows.J, rows.target, rows.Lambda, rows.Ainv_JT, basis, rows.keep, report
            )
        out.append((spec.name, rows))
        if r == 0 or p == 0:
            continue
        rhs = rows.target - rows.J @ qdd
        # the smallest ‖y‖ with Mr y = rhs: Mrᵀ = Q R, y = Q₁ R⁻ᵀ rhs; Q₂ spans what stays free
        N_prev = N
        if p == r:  # square (full rank after the policy): the unique solution, nothing left free
            _, _, y, info = lapack.dgesv(Mr, rhs)
            if info == 0:
                N = np.zeros((rho, 0))
                dw = y if N_prev is None else N_prev @ y
                w += dw
                qdd += X @ dw
                continue
        a, tau, _, _ = lapack.dgeqrf(Mr.T)
        y_r = lapack.dtrtrs(a[:r], rhs, lower=0, trans=1)[0]
        if index < last:
            full = np.empty((p, p))
            full[:, :r] = a
            Q = lapack.dorgqr(full, tau)[0]
            y = Q[:, :r] @ y_r
            N = Q[:, r:] if N_prev is None else N_prev @ Q[:, r:]
        else:
            y = lapack.dorgqr(a, tau)[0] @ y_r
            if p == r:
                N = np.zeros((rho, 0))
        dw = y if N_prev is None else N_prev @ y
        w += dw
        qdd += X @ dw
    Gamma = space.torque(w)
    f_s = _support_force(space, Gamma, nb)
    if not (np.all(np.isfinite(Gamma)) and np.all(np.isfinite(qdd))):
        raise InvalidState(
            "the floating-base chain produced a non-finite torque; the model or the commanded "
            f"terms are degenerate (ranks: {[rw.report for _, rw in out]})"
        )
    return FloatingPriorities(tuple(out), tuple(specs), space, w, Gamma, qdd, f_s)


# ---------------------------------------------------------------------------- compiled chain
def rank_shift(settings: RankSettings) -> float:
    """σ² below which ``settings.policy`` does not leave a level untouched."""
    s = settings.tolerance
    if settings.policy is RankPolicy.DAMPED:
        s = max(s, settings.threshold)
    return s * s


def chain_layout(nv: int, nb: int, m_s: int, sizes: Sequence[int]) -> tuple[int, list[int]]:
    """Size of :func:`~wbc.controllers.floating_kernels.floating_chain`'s output, G offsets.

    ``sizes``: rows of each level (contact first). Returns (size, offset of each level's Gram
    matrix, or −1 for a level with no row left).
    """
    at = (nv - nb) + 2 * nv + m_s + 2 + 3 * len(sizes)
    p = nv - m_s
    offsets = []
    for k in sizes:
        r = min(k, p)
        offsets.append(at if r else -1)
        at += r * r
        p -= r
    return at, offsets


class FloatingChain:
    """The compiled chain's result for one tick (:func:`compiled_chain`), read lazily.

    Attributes:
        Gamma: actuated torques [N·m], (nu,).
        qdd: joint accelerations [rad/s²], (nv,).
        f_s: support wrenches on the robot, world axes, stacked, (m_s,).
        fits: whether Γ is in the torque box and every wrench in its cone (when checked).
        names: level names, contact first.

    """

    __slots__ = ("Gamma", "_at", "_offsets", "_sizes", "f_s", "fits", "names", "out", "qdd")

    def __init__(
        self,
        out: Array,
        nv: int,
        nb: int,
        m_s: int,
        names: tuple[str, ...],
        sizes: list[int],
        offsets: list[int],
    ) -> None:
        nu = nv - nb
        of = nu + 2 * nv
        self.out = out
        self.Gamma: Array = out[:nu]
        self.qdd: Array = out[nu : nu + nv]
        self.f_s: Array = out[of : of + m_s]
        self.fits = out[of + m_s + 1] != 0.0
        self.names = names
        self._at = (nu, nv, of + m_s)
        self._sizes = sizes
        self._offsets = offsets

    @property
    def h(self) -> Array:
        """The generalized forces h = b + g + J_cᵀ f̂_c [N·m], (nv,)."""
        nu, nv, _ = self._at
        return self.out[nu + nv : nu + 2 * nv]

    @property
    def effort(self) -> float:
        """‖w‖ = √(Γᵀ Φ* Γ) [N/√kg]."""
        return float(self.out[self._at[2]])

    @property
    def residuals(self) -> list[float]:
        """Each level's residual over its rows (weighted), contact first."""
        olv = self._at[2] + 2
        return self.out[olv : olv + 3 * len(self.names) : 3].tolist()

    @property
    def ranks(self) -> tuple[RankReport, ...]:
        """Rank reports, contact first (every level untouched by its policy)."""
        out = self.out
        olv = self._at[2] + 2
        reports = []
        for i, (name, k, o) in enumerate(zip(self.names, self._sizes, self._offsets, strict=True)):
            r = int(out[olv + 3 * i + 1])
            p = int(out[olv + 3 * i + 2])
            if k == 0:
                reports.append(RankReport(name, 0, 0, math.inf))
            elif r == 0:
                reports.append(RankReport(name, k, 0, math.inf, available=p))
            else:
                reports.append(_ChainReport.of(name, k, r, p, out[o : o + r * r].reshape(r, r)))
        return tuple(reports)


class _ChainReport(RankReport):
    """A :class:`RankReport` of an untouched level whose σ_min is computed on first access."""

    @staticmethod
    def of(level: str, n_rows: int, rank: int, available: int, G: Array) -> RankReport:
        obj = object.__new__(_ChainReport)
        obj.__dict__.update(
            level=level,
            n_rows=n_rows,
            rank=rank,
            damping=0.0,
            rows_damped=(),
            rows_dropped=(),
            directions_removed=0,
            available=available,
            _G=G,
            _sigma=None,
        )
        return obj

    @property
    def sigma_min(self) -> float:
        """Smallest singular value of the level's rows in the free torque coordinates."""
        d = self.__dict__
        s = d["_sigma"]
        if s is None:
            G = d["_G"]
            x = float(G[0, 0]) if G.shape[0] == 1 else float(lapack.dsyev(G, compute_v=0)[0][0])
            s = d["_sigma"] = math.sqrt(x) if x > 0.0 else 0.0
        return float(s)

    @sigma_min.setter
    def sigma_min(self, value: float) -> None:
        self.__dict__["_sigma"] = value


def chain_plan(
    problem: ControlProblem,
    nb: int,
    contact_rank: RankSettings,
    motion_rank: RankSettings,
    supports: SupportSet | None,
    tau_bound: Array | None,
    tol: float,
) -> tuple[Array, tuple[str, ...], list[int], int, list[int]]:
    """What :func:`compiled_chain` passes the kernel that stays from tick to tick.

    Returns (the kernel's ``plan`` array, level names, rows of each level, output size,
    offset of each level's Gram matrix). The levels and their names are those of
    :func:`problem_levels`; the cone part is empty without ``supports`` and ``tau_bound``.
    """
    mo = problem.motion
    k = mo.k
    levels = mo.levels if len(mo.levels) == k else np.zeros(k, dtype=np.int64)
    weights = mo.weights if len(mo.weights) == k else np.ones(k)
    distinct = sorted(set(levels.tolist()))
    if not k or (len(distinct) == 1 and bool(np.all(weights == 1.0))):
        groups = [np.arange(k)]
        names: tuple[str, ...] = ("motion",)
    else:
        groups = [np.flatnonzero(levels == lv) for lv in distinct]
        names = tuple("motion" if len(distinct) == 1 else f"motion[{lv}]" for lv in distinct)
    rows = np.concatenate(groups).astype(np.int64)
    starts = np.cumsum([0, *(len(g) for g in groups)])
    sizes = [problem.contact.m, *(len(g) for g in groups)]
    kin = problem.kin
    nv = kin.robot.nv
    if supports is not None and tau_bound is not None:
        klo, khi = supports.cone_limits(tol)
        cones = [supports.cone_layout, klo, khi, supports.cone_K.reshape(-1)]
        bound = tau_bound
        m_s = supports.m
    else:
        cones = [np.zeros(2)]  # no support, no cone row
        bound = np.full(nv - nb, np.inf)
        m_s = supports.m if supports is not None else 0
    shifts = [rank_shift(contact_rank)] + [rank_shift(motion_rank)] * len(groups)
    parts = [[float(nb), float(len(groups))], starts, rows, cones[0], shifts]
    parts += [np.sqrt(weights[rows]), bound, *cones[1:]]
    plan = np.concatenate([np.asarray(x, dtype=float) for x in parts])
    plan.setflags(write=False)
    size, offsets = chain_layout(nv, nb, m_s, sizes)
    return plan, ("contact", *names), sizes, size, offsets


_NO_R = np.zeros((0, 3, 3))


def compiled_chain(
    problem: ControlProblem,
    J_s: Array,
    c_s: Array,
    contact_rank: RankSettings,
    motion_rank: RankSettings,
    supports: SupportSet,
    tau_bound: Array | None = None,
    tol: float = 0.0,
) -> FloatingChain | None:
    """The chain of :func:`resolve_floating` in one compiled call, or None.

    None: a level needs its rank policy, or the supports are degenerate; the caller then
    takes :func:`resolve_floating` (which callers also take when :func:`wbc.kernels.compiled`
    is off). With ``tau_bound`` (|Γ| bounds, (nu,)), ``FloatingChain.fits`` says whether Γ is
    in the box and every support wrench in its cone, each to ``tol``; otherwise ``fits`` is
    True.
    """
    kernels.warm_up()
    kin = problem.kin
    robot = kin.robot
    nb = robot.n_base
    c, mo = problem.contact, problem.motion
    check = tau_bound is not None
    key = (c.m, mo.k, mo.levels.tobytes(), mo.weights.tobytes(), check)
    cached = supports.plans.get(key)
    if cached is None or cached[0] is not supports.normal_bounds:
        built = chain_plan(problem, nb, contact_rank, motion_rank, supports, tau_bound, tol)
        cached = supports.plans[key] = (supports.normal_bounds, *built)
    _, plan, names, sizes, size, offsets = cached
    out = np.empty(size)
    status = _kernel()(
        kin.A,
        J_s,
        c_s,
        problem.bias,
        c.J,
        problem.f_star_c,
        c.drift,
        problem.f_hat,
        mo.J,
        mo.f_star,
        mo.drift,
        supports.cone_rotations(kin) if check else _NO_R,
        plan,
        out,
    )
    if status == 2:
        return None
    return FloatingChain(out, robot.nv, nb, J_s.shape[0], names, sizes, offsets)


@functools.cache
def _kernel():  # the compiled function, imported when first needed
    from wbc.controllers.floating_kernels import floating_chain

    return floating_chain


_UNITS = {"contact": "m/s²"}


class ChainOutput(LazyOutput):
    """A :class:`ControlOutput` of the compiled chain; ranks, levels and wrenches built on read.

    Same fields and values as the numpy path's output.
    """

    @staticmethod
    def of(
        chain: FloatingChain,
        support_set: SupportSet,
        rows_controlled: tuple[str, ...],
        status: str = "",
        time_us: float = 0.0,
    ) -> ChainOutput:
        """The output of ``chain``; ``status`` non-empty adds the HQP's effort level."""
        obj = object.__new__(ChainOutput)
        obj.__dict__.update(
            tau=chain.Gamma,
            qdd=chain.qdd,
            rows_controlled=rows_controlled,
            clipped=0.0,
            _chain=chain,
            _set=support_set,
            _status=(status, time_us),
            _ranks=None,
            _levels=None,
            _wrenches=None,
        )
        return obj

    def _build_ranks(self) -> tuple[RankReport, ...]:
        """Rank reports, contact first."""
        return self.__dict__["_chain"].ranks

    def _build_levels(self) -> tuple[LevelStatus, ...]:
        """Each level's status (residual over its rows; the HQP adds its effort level)."""
        d = self.__dict__
        chain = d["_chain"]
        status, dt = d["_status"]
        lv = [
            LevelStatus(name, res, _UNITS.get(name, "task units/s²"), time_us=dt, status=status)
            for name, res in zip(chain.names, chain.residuals, strict=True)
        ]
        if status:
            lv.append(LevelStatus("effort", chain.effort, "N/√kg", time_us=dt, status=status))
        return tuple(lv)

    @property
    def support_wrenches(self) -> dict[str, Array]:
        """Each support's wrench on the robot, world axes [N; N·m]."""
        d = self.__dict__
        w = d["_wrenches"]
        if w is None:
            w = d["_wrenches"] = d["_set"].split(d["_chain"].f_s)
        return w

    @support_wrenches.setter
    def support_wrenches(self, value: dict[str, Array]) -> None:
        self.__dict__["_wrenches"] = value


@functools.cache
def _ls_names(level: str, p: int) -> tuple[str, ...]:
    """Names of the least-squares directions of a level reduced to p rows."""
    return tuple(f"{level}/ls{i}" for i in range(p))


def _range_basis(M: Array) -> Array:
    """Orthonormal basis of range(M) for a tall M (m × p, m > p), (m, p).

    The p leading columns of M's QR when M has full column rank; otherwise the p largest
    eigen-directions of M Mᵀ (the range plus directions the rank policy then removes).
    """
    p = M.shape[1]
    a, tau, _, info = lapack.dgeqrf(M)
    d = np.abs(a.diagonal())
    if info == 0 and p and d.min() > QR_RTOL * d.max():
        return lapack.dorgqr(a[:, :p], tau)[0]
    _, V = np.linalg.eigh(M @ M.T)
    return V[:, M.shape[0] - p :]


def _support_force(space: SupportSpace, Gamma: Array, nb: int) -> Array:
    """f_s = Λ_s c_s − J̄_sᵀ (Sᵀ Γ − h) = (Y_sᵀ Y_s)⁺ (c_s − Y_sᵀ L⁻¹ (Sᵀ Γ − h))."""
    u = -space.h
    u[nb:] += Gamma
    x = space.c_s - space.Y_s.T @ lapack.dtrtrs(space.cA, u, lower=1)[0]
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
        #: the last tick's chain (the numpy path's priorities or the compiled chain's result)
        self.last: FloatingPriorities | FloatingChain | None = None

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

    def solve(
        self, problem: ControlProblem, cA: Array | None = None, compiled: bool | None = None
    ) -> ControlOutput:
        """Torques, accelerations and support wrenches of one tick, with rank reports.

        The compiled chain (:func:`compiled_chain`) when ``compiled`` (None:
        :func:`wbc.kernels.compiled`) and no level needs its rank policy, the numpy path
        (:func:`resolve_floating`) otherwise; both give the same values. ``cA``: the lower
        Cholesky factor of A if the caller has it (the numpy path needs it).
        """
        sset = self.support_set
        J_s, c_s, _ = sset.rows(problem.kin)
        chain = None
        if kernels.compiled() if compiled is None else compiled:
            chain = compiled_chain(problem, J_s, c_s, self.contact_rank, self.motion_rank, sset)
        if chain is not None:
            self.last = chain
            return ChainOutput.of(chain, sset, problem.contact.channels)
        from wbc.controllers.analytic import (
            cholesky,
            floating_residuals,
            floating_rows_controlled,
        )

        if cA is None:
            cA = cholesky(problem.kin.A)
        pr = resolve_floating(problem, cA, J_s, c_s, self.contact_rank, self.motion_rank)
        self.last = pr
        return ControlOutput(
            tau=pr.Gamma,
            qdd=pr.qdd,
            ranks=pr.ranks,
            levels=floating_residuals(pr, pr.qdd),
            rows_controlled=floating_rows_controlled(problem, pr),
            support_wrenches=sset.split(pr.f_s),
        )

    def terms(self, problem: ControlProblem, cA: Array) -> FloatingTerms:
        """The textbook quantities (explicit pseudo-inverses) at this tick."""
        J_s, c_s, _ = self.support_set.rows(problem.kin)
        pr = resolve_floating(problem, cA, J_s, c_s, self.contact_rank, self.motion_rank)
        return explicit_terms(problem, J_s, c_s, pr)
