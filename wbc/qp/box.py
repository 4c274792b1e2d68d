"""Exact lexicographic least squares in a box: the fixed-base levels when only torque limits act.

With the torque Γ as the variable, the torque limits are simple bounds ``lo ≤ Γ ≤ hi`` and every
level of the fixed-base controller is a least-squares objective ``‖M Γ − r‖²`` (contact and
motion rows ``J' A⁻¹ Γ = t' + J' A⁻¹ h``, then the effort ``‖L⁻¹(Γ − Γ_fix)‖²`` with A = L Lᵀ).
:func:`solve_box_levels` solves them in strict priority with a primal active-set method on the
bounds, level after level:

- the higher levels' optimal values are kept as equalities ``M_j Γ = M_j Γ*_j`` (exact: the
  optimal residual of a least-squares level over a convex set is unique);
- the working set is the coordinates held at a bound; a step goes to the nearest minimiser with
  those held and the equalities kept, shortened at the first bound it meets (that coordinate is
  then held); at a minimiser a held coordinate whose multiplier has the wrong sign is released
  (Bland's rule: the first one), otherwise the point is the level's optimum (KKT).

Every iterate stays in the box and keeps the higher levels' values, so the method starts from any
feasible point (the controller uses eq. 25 clipped into the box) and can stop at any iteration
with a feasible, improved answer. A handful of 6×6 factorisations per level: exact to rounding.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.linalg.lapack import dgesdd

Array = NDArray[np.float64]


@dataclass(frozen=True)
class BoxLevelResult:
    """One level of :func:`solve_box_levels`.

    Attributes:
        upper: coordinates held at their upper bound at the level's optimum.
        lower: coordinates held at their lower bound.
        iterations: active-set iterations.
        converged: whether the KKT conditions were met (else the iteration limit stopped it at a
            feasible point no worse than its start).

    """

    upper: tuple[int, ...]
    lower: tuple[int, ...]
    iterations: int
    converged: bool


def _svd(M: Array) -> tuple[Array, Array, Array, int]:
    U, S, Vt, info = dgesdd(M, full_matrices=1)
    if info != 0:  # pragma: no cover - LAPACK failure on a tiny matrix
        U, S, Vt = np.linalg.svd(M, full_matrices=True)
    tol = 1e-11 * max(1.0, float(S[0])) if len(S) else 0.0
    return U, S, Vt, int(np.sum(tol < S))


def _lstsq(M: Array, r: Array) -> Array:
    """Minimum-norm least-squares solution of ``M c ≈ r``."""
    if M.shape[0] == 0 or M.shape[1] == 0:
        return np.zeros(M.shape[1])
    U, S, Vt, rank = _svd(M)
    return Vt[:rank].T @ ((U[:, :rank].T @ r) / S[:rank])


def solve_box_levels(
    levels: Sequence[tuple[Array, Array]],
    lo: Array,
    hi: Array,
    start: Array,
    *,
    max_iter: int | None = None,
) -> tuple[Array, tuple[BoxLevelResult, ...]]:
    """Lexicographic ``min ‖M_k x − r_k‖²``, k = 1…K, subject to ``lo ≤ x ≤ hi``.

    Args:
        levels: (M_k (m_k, n), r_k (m_k,)) in priority order.
        lo: lower bounds, shape (n,), −inf allowed.
        hi: upper bounds, shape (n,), +inf allowed.
        start: a point in the box, shape (n,).
        max_iter: active-set iterations per level; default 4 n + 8.

    Returns:
        The solution, shape (n,), and one :class:`BoxLevelResult` per level.

    """
    n = len(lo)
    x = np.clip(np.asarray(start, dtype=float), lo, hi)
    limit = 4 * n + 8 if max_iter is None else int(max_iter)
    tol_lo = 1e-10 * np.maximum(1.0, np.where(np.isfinite(lo), np.abs(lo), 1.0))
    tol_hi = 1e-10 * np.maximum(1.0, np.where(np.isfinite(hi), np.abs(hi), 1.0))
    upper = x >= hi - tol_hi
    lower = ~upper & (x <= lo + tol_lo)
    x[upper] = hi[upper]
    x[lower] = lo[lower]
    E = np.zeros((0, n))  # the higher levels' rows, kept at their optimal values
    results = []
    for M, r in levels:
        iterations = 0
        converged = False
        while iterations < limit:
            iterations += 1
            free = ~(upper | lower)
            F = np.flatnonzero(free)
            res = M @ x - r
            # directions of the free coordinates that keep the higher levels' values
            if E.shape[0] and len(F):
                _, _, Vt, rank = _svd(E[:, F])
                N = Vt[rank:].T
            else:
                N = np.eye(len(F))
            step = np.zeros(n)
            if N.shape[1]:
                step[F] = N @ _lstsq(M[:, F] @ N, -res)
            if np.linalg.norm(step) <= 1e-12 * (1.0 + float(np.linalg.norm(x))):
                # at the minimiser with the held coordinates fixed: check their multipliers
                held = np.flatnonzero(~free)
                if not len(held):
                    converged = True
                    break
                g = 2.0 * (M.T @ res)
                nu = _lstsq(E[:, F].T, -g[F]) if E.shape[0] and len(F) else np.zeros(E.shape[0])
                # g + Eᵀν + Σ s_i μ_i e_i = 0 with s_i = +1 at an upper bound, −1 at a lower one
                mu = -np.where(upper[held], 1.0, -1.0) * (g[held] + E[:, held].T @ nu)
                scale = max(1.0, float(np.abs(g).max()))
                wrong = np.flatnonzero(mu < -1e-9 * scale)
                if not len(wrong):
                    converged = True
                    break
                i = held[wrong[0]]  # Bland's rule
                upper[i] = lower[i] = False
                continue
            alpha, block, at_upper = 1.0, -1, False
            for i in F:
                s = step[i]
                if s > 0.0 and x[i] + s > hi[i]:
                    a = (hi[i] - x[i]) / s
                    if a < alpha:
                        alpha, block, at_upper = max(a, 0.0), int(i), True
                elif s < 0.0 and x[i] + s < lo[i]:
                    a = (lo[i] - x[i]) / s
                    if a < alpha:
                        alpha, block, at_upper = max(a, 0.0), int(i), False
            x = x + alpha * step
            if block >= 0:
                x[block] = hi[block] if at_upper else lo[block]
                upper[block] = at_upper
                lower[block] = not at_upper
        np.clip(x, lo, hi, out=x)
        results.append(
            BoxLevelResult(
                tuple(np.flatnonzero(upper).tolist()),
                tuple(np.flatnonzero(lower).tolist()),
                iterations,
                converged,
            )
        )
        E = np.vstack([E, M])
    return x, tuple(results)
