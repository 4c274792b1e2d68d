"""Rank-deficiency policies for task-space inertias (paper §2.4, DESIGN §5).

Given an inverse task-space inertia ``Λ⁻¹ = J A⁻¹ Jᵀ`` (symmetric positive semi-definite, rows in
priority order), a policy returns the Λ to use and which rows survive:

- ``damped``: Λ = V diag(1/(σ_i² + λ_i²)) Vᵀ from the eigen-decomposition Λ⁻¹ = V diag(σ²) Vᵀ,
  where only the weak directions are damped: λ_i² ramps from 0 at σ_i = threshold up to
  λ_max² at σ_i = 0 (selectively damped least squares; well-conditioned directions stay exact);
- ``drop``: rows that add no rank (their A^{-1/2}-weighted singular value below ``tolerance``)
  are dropped, lowest priority first;
- ``remove_singular``: the eigen-directions with σ < tolerance are projected out (pseudo-inverse).

Singular values are those of the A^{-1/2}-weighted Jacobian, σ_i = √eig(Λ⁻¹) [1/√kg for force
rows]. Every call returns a :class:`RankReport` for the per-tick diagnostics.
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
        tolerance: σ below which a direction or row counts as lost (drop, remove_singular,
            and the reported rank) [1/√kg].
        threshold: σ_min below which damping starts (damped) [1/√kg].
        damping_max: λ_max, the damping at σ_min = 0 (damped) [1/√kg].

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
        damping: largest λ_i² applied (damped policy), else 0.
        rows_damped: rows with weight in the damped directions.
        rows_dropped: rows removed (drop policy).
        directions_removed: number of eigen-directions projected out (remove_singular).

    """

    level: str
    n_rows: int
    rank: int
    sigma_min: float
    damping: float = 0.0
    rows_damped: tuple[str, ...] = ()
    rows_dropped: tuple[str, ...] = ()
    directions_removed: int = 0

    @property
    def deficient(self) -> bool:
        """Whether the level lost rank or needed damping at this tick."""
        return self.rank < self.n_rows or self.damping > 0.0


@dataclass(frozen=True)
class Resolved:
    """Result of a policy: the Λ to use on the kept rows and the report.

    Attributes:
        Lambda: task-space inertia for the kept rows, shape (r, r).
        keep: indices of the kept rows, in their original order, shape (r,).
        report: diagnostics.

    """

    Lambda: Array
    keep: NDArray[np.int64]
    report: RankReport


def resolve(
    Lambda_inv: Array, names: tuple[str, ...], settings: RankSettings, level: str
) -> Resolved:
    """Apply ``settings.policy`` to ``Lambda_inv`` (rows in priority order)."""
    m = Lambda_inv.shape[0]
    if m == 0:
        return Resolved(
            np.zeros((0, 0)), np.zeros(0, dtype=np.int64), RankReport(level, 0, 0, np.inf)
        )
    w, V, info = lapack.dsyev(Lambda_inv)  # ~4 µs; np.linalg.eigh costs ~16 µs here
    if info != 0:
        w, V = np.linalg.eigh(Lambda_inv)
    # m is small: the per-direction scalars are cheaper as floats than as numpy arrays
    tol = settings.tolerance
    eps = settings.threshold
    w_l: list[float] = []  # max(w, 0), NaN kept
    sigma: list[float] = []
    rank = n_weak = 0
    for x in w.tolist():
        if not (x > 0.0 or x != x):
            x = 0.0
        s = math.sqrt(x)
        w_l.append(x)
        sigma.append(s)
        if s >= tol:
            rank += 1
        if s < eps:
            n_weak += 1
    sigma_min = sigma[0]
    policy = settings.policy
    all_rows = _all_rows(m)

    if policy is RankPolicy.DAMPED:
        # damped least squares, direction by direction: only the weak directions are damped
        if not n_weak:  # every σ ≥ threshold > 0: w was not clamped
            return Resolved(
                (V / w) @ V.T, all_rows, RankReport(level, m, rank, sigma_min, damping=0.0)
            )
        dm2 = settings.damping_max**2
        lam2 = [(1.0 - (s / eps) ** 2) * dm2 if s < eps else 0.0 for s in sigma]
        weak = np.array([s < eps for s in sigma])
        damped_rows = tuple(names[i] for i in range(m) if np.max(np.abs(V[i, weak])) > 0.1)
        Lambda = (V / (np.array(w_l) + np.array(lam2))) @ V.T
        return Resolved(
            Lambda,
            all_rows,
            RankReport(level, m, rank, sigma_min, damping=max(lam2), rows_damped=damped_rows),
        )

    w = np.array(w_l)
    if policy is RankPolicy.DROP:
        keep = _independent_rows(Lambda_inv, tol)
        if len(keep) == m:
            Lambda = (V / w) @ V.T
            return Resolved(Lambda, all_rows, RankReport(level, m, rank, sigma_min))
        sub = Lambda_inv[np.ix_(keep, keep)]
        dropped = tuple(names[i] for i in range(m) if i not in set(keep.tolist()))
        return Resolved(
            np.linalg.inv(sub), keep, RankReport(level, m, rank, sigma_min, rows_dropped=dropped)
        )

    # remove_singular
    good = np.sqrt(w) >= tol
    inv_w = np.zeros(m)
    inv_w[good] = 1.0 / w[good]
    Lambda = (V * inv_w) @ V.T
    return Resolved(
        Lambda,
        all_rows,
        RankReport(level, m, rank, sigma_min, directions_removed=int(m - good.sum())),
    )


@functools.cache
def _all_rows(m: int) -> NDArray[np.int64]:
    """``arange(m)`` as a shared read-only array (the kept rows when none is dropped)."""
    rows = np.arange(m, dtype=np.int64)
    rows.setflags(write=False)
    return rows


def _independent_rows(Lambda_inv: Array, tol: float) -> NDArray[np.int64]:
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
