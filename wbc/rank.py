"""Rank-deficiency policies for task-space inertias (paper §2.4), shared by both controllers.

A priority level is a set of rows ``J q̈ ≈ t`` (m rows, priority order) whose inverse task-space
inertia is ``Λ⁻¹ = J A⁻¹ Jᵀ = V diag(σ²) Vᵀ`` (the projected one, eq. 19, for the motion level).
Singular values are those of the A^{-1/2}-weighted Jacobian, σ_i = √eig(Λ⁻¹) [1/√kg for force
rows]. A policy turns the level into rows that are well conditioned (every kept direction has
σ ≥ ``tolerance``), which both controllers then treat with exact, undamped strict priority:

- ``remove_singular``: the eigen-directions with σ < tolerance are removed; the level becomes the
  rows ``V_keepᵀ J`` with targets ``V_keepᵀ t`` (the pseudo-inverse solution of eqs. 11, 23);
- ``drop``: rows that add no rank (their residual σ after the higher-priority rows below
  ``tolerance``, greedy in row order) are dropped, lowest priority first;
- ``damped``: as ``remove_singular``, and each weak direction (tolerance ≤ σ_i < threshold) keeps
  only the fraction ``s_i = σ_i² / (σ_i² + λ_i²)`` of its requested change: its target becomes
  ``s_i t_i + (1 − s_i) a0_i`` in eigen-coordinates, where ``a0`` is what the level's rows do when
  the level adds no torque of its own. Solved exactly, that target gives the level the torque
  ``Jᵀ V diag(1/(σ_i² + λ_i²)) Vᵀ (t − a0)`` of damped least squares; λ_i² ramps from 0 at
  σ_i = threshold to ``damping_max²`` at σ_i = 0 (selectively damped least squares: directions
  with σ ≥ threshold stay exact), and is raised where needed so that each weak direction alone
  asks for no more than the torque limits.

Because lower levels then work in the exact null space of the kept rows, the analytic controller
and the hierarchical QP, given the same transformed rows, compute the same torques.
"""

from __future__ import annotations

import enum
import functools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import lapack

from wbc.errors import ConfigError

Array = NDArray[np.float64]
Index = NDArray[np.int64]


class RankPolicy(enum.Enum):
    """How a controller resolves a rank-deficient task space."""

    DAMPED = "damped"
    DROP = "drop"
    REMOVE_SINGULAR = "remove_singular"

    @classmethod
    def parse(cls, value: str | RankPolicy) -> RankPolicy:
        """The policy named ``value``; an unknown name lists the allowed ones."""
        if isinstance(value, RankPolicy):
            return value
        try:
            return cls(value)
        except ValueError:
            allowed = ", ".join(p.value for p in cls)
            raise ConfigError(
                f"unknown rank policy '{value}'; allowed: {allowed}", field="rank_policy"
            ) from None


@dataclass(frozen=True)
class RankSettings:
    """Parameters of the rank policies.

    Attributes:
        policy: the policy.
        tolerance: σ below which a direction or row counts as lost (removed by every policy,
            and the reported rank) [1/√kg].
        threshold: σ below which damping starts (damped) [1/√kg].
        damping_max: λ_max, the damping at σ = 0 (damped) [1/√kg].

    """

    policy: RankPolicy = RankPolicy.DAMPED
    tolerance: float = 1e-4
    threshold: float = 2e-2
    damping_max: float = 2e-2

    def __post_init__(self) -> None:
        for name in ("tolerance", "threshold", "damping_max"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ConfigError(f"rank setting {name} must be > 0, got {value}", field=name)


@dataclass(frozen=True)
class RankReport:
    """What a policy did at one tick, for one level.

    Attributes:
        level: "contact" or "motion".
        n_rows: rows asked for.
        rank: numerical rank (σ ≥ tolerance).
        sigma_min: smallest singular value of the weighted Jacobian [1/√kg] (inf if no rows).
        damping: largest λ_i² applied (damped policy), else 0 [1/kg].
        rows_damped: rows with weight in the damped directions.
        rows_dropped: rows removed (drop policy).
        directions_removed: number of eigen-directions removed (σ < tolerance; remove_singular
            and damped).
        available: directions the higher levels left free for this level (floating base: the
            rows beyond them are structurally unreachable, not a loss of rank); None: n_rows.

    """

    level: str
    n_rows: int
    rank: int
    sigma_min: float
    damping: float = 0.0
    rows_damped: tuple[str, ...] = ()
    rows_dropped: tuple[str, ...] = ()
    directions_removed: int = 0
    available: int | None = None

    @property
    def deficient(self) -> bool:
        """Whether the level lost rank or needed damping at this tick."""
        full = self.n_rows if self.available is None else min(self.n_rows, self.available)
        return self.rank < full or self.damping > 0.0

    @staticmethod
    def full(level: str, n_rows: int, Lambda_inv: Array | None) -> RankReport:
        """The report of a level no policy touched: rank ``n_rows``, nothing damped or dropped.

        ``sigma_min`` is computed from ``Lambda_inv`` (the level's Λ⁻¹, (n_rows, n_rows)) when
        first read; None (no rows) gives the empty level's report.
        """
        if Lambda_inv is None or n_rows == 0:
            return _empty_report(level)
        obj = object.__new__(_FullRankReport)
        obj.__dict__.update(
            level=level,
            n_rows=n_rows,
            rank=n_rows,
            damping=0.0,
            rows_damped=(),
            rows_dropped=(),
            directions_removed=0,
            available=None,
            _Lambda_inv=Lambda_inv,
            _sigma=None,
        )
        return obj


class _FullRankReport(RankReport):
    """A :class:`RankReport` of an untouched level whose σ_min is computed on first access."""

    @property
    def sigma_min(self) -> float:
        """Smallest singular value of the weighted Jacobian [1/√kg], from Λ⁻¹."""
        d = self.__dict__
        s = d["_sigma"]
        if s is None:
            x = float(_eig(d["_Lambda_inv"])[0][0])
            s = d["_sigma"] = math.sqrt(x) if x > 0.0 else (x if x != x else 0.0)
        return float(s)

    @sigma_min.setter
    def sigma_min(self, value: float) -> None:
        self.__dict__["_sigma"] = value


@functools.cache
def _empty_report(level: str) -> RankReport:
    return RankReport(level, 0, 0, math.inf)


@dataclass(frozen=True)
class LevelRows:
    """A priority level after its rank policy: r well-conditioned rows ``J q̈ ≈ target``.

    Attributes:
        J: the kept rows (original rows, a subset, or eigen-combinations V_keepᵀ J), (r, nv).
        target: what ``J q̈`` should be (after damping), same units as the rows, (r,).
        Lambda: ``(J A⁻¹ Jᵀ)⁻¹`` of the kept rows, exact (every σ ≥ tolerance), (r, r).
        Ainv_JT: ``A⁻¹ Jᵀ`` of the kept rows (unprojected), (nv, r).
        basis: how the kept rows combine the original ones: ``J = basisᵀ J_orig``, (m, r).
        keep: the kept original rows (drop policy and untouched levels), or None when the rows
            are eigen-combinations.
        report: diagnostics.

    """

    J: Array
    target: Array
    Lambda: Array
    Ainv_JT: Array
    basis: Array
    keep: Index | None
    report: RankReport


@functools.cache
def all_rows(m: int) -> Index:
    """``arange(m)`` as a shared read-only array (the kept rows when none is dropped)."""
    rows = np.arange(m, dtype=np.int64)
    rows.setflags(write=False)
    return rows


@functools.cache
def identity(m: int) -> Array:
    """``eye(m)`` as a shared read-only array (the basis of a level no policy touched)."""
    eye = np.eye(m)
    eye.setflags(write=False)
    return eye


_all_rows = all_rows
_identity = identity


def _eig(Lambda_inv: Array) -> tuple[Array, Array]:
    w, V, info = lapack.dsyev(Lambda_inv)  # cheaper than np.linalg.eigh (docs/performance.md §3.2)
    if info != 0:
        w, V = np.linalg.eigh(Lambda_inv)
    return w, V


def resolve_level(
    J: Array,
    target: Array,
    Lambda_inv: Array,
    Ainv_JT: Array,
    names: tuple[str, ...],
    settings: RankSettings,
    level: str,
    *,
    a0: Array | None = None,
    torque_map: Array | None = None,
    tau_max: Array | None = None,
) -> LevelRows:
    """Apply ``settings.policy`` to a level (rows in priority order).

    Args:
        J: the level's rows, shape (m, nv).
        target: what ``J q̈`` should be, f* − J̇q̇ [task units/s²], shape (m,).
        Lambda_inv: the level's inverse task-space inertia (projected for lower levels), (m, m).
        Ainv_JT: ``A⁻¹ Jᵀ``, shape (nv, m).
        names: row names, shape (m,).
        settings: the policy and its tolerances.
        level: level name for the report.
        a0: ``J q̈`` when the level adds no torque of its own (damped policy), shape (m,).
        torque_map: torque per unit of each row's force, (nv, m) (``Jᵀ``, or ``N_cᵀ J_mᵀ`` for
            the motion level); with ``tau_max`` it bounds each damped direction's torque.
        tau_max: torque limits [N·m], shape (nv,), or None (no bound).

    """
    m = J.shape[0]
    if m == 0:
        return LevelRows(
            J,
            target,
            np.zeros((0, 0)),
            Ainv_JT,
            np.zeros((0, 0)),
            _all_rows(0),
            RankReport(level, 0, 0, math.inf),
        )
    w, V = _eig(Lambda_inv)
    tol = settings.tolerance
    eps = settings.threshold
    # m is small: the per-direction scalars are cheaper as floats than as numpy arrays
    sigma = [math.sqrt(x) if x > 0.0 else (x if x != x else 0.0) for x in w.tolist()]
    rank = sum(1 for s in sigma if s >= tol)
    sigma_min = sigma[0]
    policy = settings.policy

    if policy is RankPolicy.DROP:
        keep = _independent_rows(Lambda_inv, tol) if rank < m else _all_rows(m)
        if len(keep) == m:
            return LevelRows(
                J,
                target,
                (V / w) @ V.T,
                Ainv_JT,
                _identity(m),
                keep,
                RankReport(level, m, rank, sigma_min),
            )
        kept = set(keep.tolist())
        dropped = tuple(names[i] for i in range(m) if i not in kept)
        return LevelRows(
            J[keep],
            target[keep],
            np.linalg.inv(Lambda_inv[np.ix_(keep, keep)]),  # type: ignore[arg-type]  # float64 in, float64 out
            Ainv_JT[:, keep],
            _identity(m)[:, keep],
            keep,
            RankReport(level, m, rank, sigma_min, rows_dropped=dropped),
        )

    damped = policy is RankPolicy.DAMPED
    n_weak = sum(1 for s in sigma if s < eps) if damped else m - rank
    if n_weak == 0:  # nothing to do: the rows as they are
        return LevelRows(
            J,
            target,
            (V / w) @ V.T,
            Ainv_JT,
            _identity(m),
            _all_rows(m),
            RankReport(level, m, rank, sigma_min),
        )
    good = [i for i, s in enumerate(sigma) if s >= tol]
    removed = m - len(good)  # eigenvalues ascend: the removed directions come first
    Vk = V[:, removed:]
    t_eig = Vk.T @ target
    report = RankReport(level, m, rank, sigma_min, directions_removed=removed)
    if damped:
        # a removed direction counts as fully damped (s = 0); a weak one is shrunk
        lam2_max = settings.damping_max**2 if removed else 0.0
        n_kept_weak = n_weak - removed
        if n_kept_weak:
            dm2 = settings.damping_max**2
            Vw = Vk[:, :n_kept_weak]
            a_eig = Vw.T @ a0 if a0 is not None else np.zeros(n_kept_weak)
            e = (t_eig[:n_kept_weak] - a_eig).tolist()
            bound = None
            if torque_map is not None and tau_max is not None:
                bound = (np.abs(torque_map @ Vw) / tau_max[:, None]).max(axis=0).tolist()
            for j in range(n_kept_weak):
                s2 = sigma[removed + j] ** 2
                lam2 = (1.0 - s2 / eps**2) * dm2
                if bound is not None:  # this direction alone stays within the torque limits
                    lam2 = max(lam2, bound[j] * abs(e[j]) - s2)
                t_eig[j] = a_eig[j] + s2 / (s2 + lam2) * e[j]
                lam2_max = max(lam2_max, lam2)
        weight = np.abs(V[:, :n_weak]).max(axis=1).tolist()
        rows_damped = tuple(names[i] for i in range(m) if weight[i] > 0.1)
        report = RankReport(
            level,
            m,
            rank,
            sigma_min,
            damping=lam2_max,
            rows_damped=rows_damped,
            directions_removed=removed,
        )
    return LevelRows(Vk.T @ J, t_eig, np.diag(1.0 / w[removed:]), Ainv_JT @ Vk, Vk, None, report)


def _independent_rows(Lambda_inv: Array, tol: float) -> Index:
    """Greedy Cholesky in row order: keep a row if its residual σ after the kept ones ≥ tol."""
    m = Lambda_inv.shape[0]
    L = np.zeros((m, m))
    keep: list[int] = []
    for j in range(m):
        k = len(keep)
        l_j = np.linalg.solve(L[:k, :k], Lambda_inv[keep, j]) if k else np.zeros(0)
        d = Lambda_inv[j, j] - l_j @ l_j
        if d >= tol * tol:
            L[k, :k] = l_j
            L[k, k] = np.sqrt(d)
            keep.append(j)
    return np.array(keep, dtype=np.int64)
