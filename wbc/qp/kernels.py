"""Compiled kernels of the fixed-base hierarchical QP (numba), with their plain-numpy twins.

- :func:`box_check` — the test that decides a fixed-base tick: is eq. (25)'s torque inside the
  torque box? It also gives what the level statuses report: the effort ``√(Γᵀ A⁻¹ Γ)``, the
  largest excess over a limit and which torques sit at a bound.
- :func:`box_levels` — :func:`wbc.qp.box.solve_box_levels` (exact lexicographic least squares
  in a box by primal active sets) as one compiled call: the same iterations, steps and
  multiplier tests, on flat arrays;
- :func:`box_tick` — a whole fixed-base tick whose eq. (25) torque leaves the box: the levels
  in Γ, :func:`box_levels`, q̈, the residuals and the effort.

Both follow :func:`wbc.kernels.compiled` through their callers (``WBC_COMPILED=0`` keeps the
numpy reference path); the tests compare both paths.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from wbc.kernels import cholesky, jit

Array = NDArray[np.float64]


@jit
def box_check(A, Gamma, tau_max, feas_tol, active_tol, out):
    """Whether ``|Γ_i| ≤ τ_max_i + feas_tol`` for every i, with the statuses' figures.

    Args:
        A: joint-space inertia, (n, n) (its lower triangle is read).
        Gamma: torque, (n,).
        tau_max: limits [N·m], (n,), +inf where a joint has none.
        feas_tol: excess accepted as inside the box.
        active_tol: distance to a bound under which a torque is reported at it.
        out: (n + 2,): effort √(Γᵀ A⁻¹ Γ) [N/√kg], the largest excess ``|Γ_i| − τ_max_i``
            (−inf with no finite limit), then per torque +1 at its upper bound, −1 at its lower
            bound, 0 otherwise.

    Returns:
        0 inside the box, 1 outside, −1 when A is not positive definite.

    """
    n = Gamma.shape[0]
    worst = -math.inf
    inside = True
    for i in range(n):
        g = Gamma[i]
        lim = tau_max[i]
        e = abs(g) - lim
        if e > worst:
            worst = e
        if not (abs(g) <= lim + feas_tol):
            inside = False
        flag = 0.0
        if g >= lim - active_tol:
            flag = 1.0
        elif g <= -lim + active_tol:
            flag = -1.0
        out[2 + i] = flag
    out[1] = worst
    # effort: ‖L⁻¹ Γ‖ with A = L Lᵀ
    L = np.zeros((n, n))
    y = np.zeros(n)
    if not cholesky(A, L):
        return -1
    e2 = 0.0
    for i in range(n):
        t = Gamma[i]
        for p in range(i):
            t -= L[i, p] * y[p]
        y[i] = t / L[i, i]
        e2 += y[i] * y[i]
    out[0] = math.sqrt(e2)
    return 0 if inside else 1


# --------------------------------------------------------------------------- box active sets
# The box solver's matrices have at most a dozen rows and columns: a one-sided Jacobi SVD in
# loops costs less than one LAPACK call from compiled code (its workspace queries dominate).
@jit
def _jacobi(M):
    """``M V = W`` with V orthogonal (p × p) and W's columns orthogonal: σ_j = ‖W[:, j]‖.

    Returns (W, V, σ, rank) with rank = #{σ_j > 1e-11·max(1, σ_max)} (as box._svd).
    """
    m, p = M.shape
    W = M.copy()
    V = np.eye(p)
    fro2 = 0.0
    for k in range(m):
        for j in range(p):
            fro2 += W[k, j] * W[k, j]
    tiny = 1e-32 * fro2  # a column this small is zero to rounding: never rotated
    for _ in range(60):
        rotated = False
        for i in range(p - 1):
            for j in range(i + 1, p):
                a = 0.0
                b = 0.0
                g = 0.0
                for k in range(m):
                    a += W[k, i] * W[k, i]
                    b += W[k, j] * W[k, j]
                    g += W[k, i] * W[k, j]
                if a <= tiny or b <= tiny or abs(g) <= 1e-15 * math.sqrt(a * b):
                    continue
                rotated = True
                zeta = (b - a) / (2.0 * g)
                t = math.copysign(1.0, zeta) / (abs(zeta) + math.sqrt(1.0 + zeta * zeta))
                cs = 1.0 / math.sqrt(1.0 + t * t)
                sn = cs * t
                for k in range(m):
                    wi = W[k, i]
                    W[k, i] = cs * wi - sn * W[k, j]
                    W[k, j] = sn * wi + cs * W[k, j]
                for k in range(p):
                    vi = V[k, i]
                    V[k, i] = cs * vi - sn * V[k, j]
                    V[k, j] = sn * vi + cs * V[k, j]
        if not rotated:
            break
    sigma = np.zeros(p)
    smax = 0.0
    for j in range(p):
        s = 0.0
        for k in range(m):
            s += W[k, j] * W[k, j]
        sigma[j] = math.sqrt(s)
        smax = max(smax, sigma[j])
    tol = 1e-11 * max(1.0, smax)
    rank = 0
    for j in range(p):
        if sigma[j] > tol:
            rank += 1
    return W, V, sigma, tol, rank


@jit
def _null(M):
    """Orthonormal basis of the null space of M (p × (p − rank))."""
    _, V, sigma, tol, rank = _jacobi(M)
    p = M.shape[1]
    N = np.empty((p, p - rank))
    c = 0
    for j in range(p):
        if not (sigma[j] > tol):
            for k in range(p):
                N[k, c] = V[k, j]
            c += 1
    return N


@jit
def _lstsq(M, r):
    """Minimum-norm least-squares solution of ``M c ≈ r``, as box._lstsq."""
    m, p = M.shape
    c = np.zeros(p)
    if m == 0 or p == 0:
        return c
    W, V, sigma, tol, _ = _jacobi(M)
    for j in range(p):
        if sigma[j] > tol:
            a = 0.0
            for k in range(m):
                a += W[k, j] * r[k]
            a /= sigma[j] * sigma[j]  # u_jᵀ r / σ_j with u_j = W[:, j] / σ_j
            for k in range(p):
                c[k] += V[k, j] * a
    return c


@jit
def _mv(A, x, trans):
    """``A x`` (trans False) or ``Aᵀ x`` (trans True) by loops."""
    m, p = A.shape
    y = np.zeros(p if trans else m)
    for i in range(m):
        for j in range(p):
            if trans:
                y[j] += A[i, j] * x[i]
            else:
                y[i] += A[i, j] * x[j]
    return y


@jit
def _mm(A, B):
    """``A B`` by loops."""
    m, p = A.shape
    q = B.shape[1]
    C = np.zeros((m, q))
    for i in range(m):
        for k in range(p):
            a = A[i, k]
            for j in range(q):
                C[i, j] += a * B[k, j]
    return C


@jit
def _norm(x):
    s = 0.0
    for v in x:
        s += v * v
    return math.sqrt(s)


@jit
def box_levels(M, r, sizes, lo, hi, start, max_iter, x, info):
    """Lexicographic ``min ‖M_k x − r_k‖²`` subject to ``lo ≤ x ≤ hi`` (box.solve_box_levels).

    Args:
        M: the levels' rows stacked in priority order, (Σ m_k, n).
        r: their targets, (Σ m_k,).
        sizes: m_k of each level (float values), (K,).
        lo, hi: bounds, (n,), ±inf allowed.
        start: a point (clipped into the box), (n,).
        max_iter: active-set iterations per level.
        x: output, the solution, (n,).
        info: output, (K, n + 2): per level its iterations, 1.0 if it converged, then per
            coordinate +1 held at its upper bound, −1 at its lower bound, 0 free.

    """
    n = lo.shape[0]
    K = sizes.shape[0]
    upper = np.zeros(n, dtype=np.bool_)
    lower = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        xi = min(max(start[i], lo[i]), hi[i])
        tlo = 1e-10 * max(1.0, abs(lo[i]) if math.isfinite(lo[i]) else 1.0)
        thi = 1e-10 * max(1.0, abs(hi[i]) if math.isfinite(hi[i]) else 1.0)
        if xi >= hi[i] - thi:
            upper[i] = True
            xi = hi[i]
        elif xi <= lo[i] + tlo:
            lower[i] = True
            xi = lo[i]
        x[i] = xi
    row0 = 0
    for k in range(K):
        mk = int(sizes[k])
        Mk = M[row0 : row0 + mk]
        rk = r[row0 : row0 + mk]
        E = M[:row0]  # the higher levels' rows, kept at their values
        ne = row0
        iterations = 0
        converged = False
        while iterations < max_iter:
            iterations += 1
            nf = 0
            for i in range(n):
                if not (upper[i] or lower[i]):
                    nf += 1
            F = np.empty(nf, dtype=np.int64)
            j = 0
            for i in range(n):
                if not (upper[i] or lower[i]):
                    F[j] = i
                    j += 1
            res = _mv(Mk, x, False) - rk
            # directions of the free coordinates that keep the higher levels' values
            EF = np.empty((ne, nf))
            for a in range(ne):
                for b in range(nf):
                    EF[a, b] = E[a, F[b]]
            N = _null(EF) if ne and nf else np.eye(nf)
            step = np.zeros(n)
            if N.shape[1]:
                MF = np.empty((mk, nf))
                for a in range(mk):
                    for b in range(nf):
                        MF[a, b] = Mk[a, F[b]]
                d = _mv(N, _lstsq(_mm(MF, N), -res), False)
                for b in range(nf):
                    step[F[b]] = d[b]
            if _norm(step) <= 1e-12 * (1.0 + _norm(x)):
                # at the minimiser with the held coordinates fixed: check their multipliers
                if nf == n:
                    converged = True
                    break
                g = 2.0 * _mv(Mk, res, True)
                if ne and nf:
                    gF = np.empty(nf)
                    for b in range(nf):
                        gF[b] = -g[F[b]]
                    nu = _lstsq(EF.T.copy(), gF)
                else:
                    nu = np.zeros(ne)
                scale = 1.0
                for i in range(n):
                    scale = max(scale, abs(g[i]))
                release = -1
                for i in range(n):
                    if upper[i] or lower[i]:
                        t = g[i]
                        for a in range(ne):
                            t += E[a, i] * nu[a]
                        mu = -t if upper[i] else t
                        if mu < -1e-9 * scale:
                            release = i  # Bland's rule: the first one
                            break
                if release < 0:
                    converged = True
                    break
                upper[release] = False
                lower[release] = False
                continue
            alpha = 1.0
            block = -1
            at_upper = False
            for b in range(nf):
                i = F[b]
                s = step[i]
                if s > 0.0 and x[i] + s > hi[i]:
                    a = (hi[i] - x[i]) / s
                    if a < alpha:
                        alpha, block, at_upper = max(a, 0.0), i, True
                elif s < 0.0 and x[i] + s < lo[i]:
                    a = (lo[i] - x[i]) / s
                    if a < alpha:
                        alpha, block, at_upper = max(a, 0.0), i, False
            for i in range(n):
                x[i] = x[i] + alpha * step[i]
            if block >= 0:
                x[block] = hi[block] if at_upper else lo[block]
                upper[block] = at_upper
                lower[block] = not at_upper
        for i in range(n):
            x[i] = min(max(x[i], lo[i]), hi[i])
            info[k, 2 + i] = 1.0 if upper[i] else (-1.0 if lower[i] else 0.0)
        info[k, 0] = iterations
        info[k, 1] = 1.0 if converged else 0.0
        row0 += mk


@jit
def box_tick(A, Jc, drift_c, fstar_c, Jm, drift_m, fstar_m, XcT, XmT, t_c, t_m, h, lim, start,
             max_iter, out, info):  # fmt: skip
    """A fixed-base tick whose eq. (25) torque left the box: the levels in Γ, solved exactly.

    The levels (as :meth:`wbc.controllers.hqp.FixedBase._solve_box` writes them, both full
    rank): contact ``J_c A⁻¹ Γ = t_c + J_c A⁻¹ h``, motion ``J_m A⁻¹ Γ = t_m + J_m A⁻¹ h``
    (each only with rows), effort ``‖L⁻¹ Γ‖²`` (A = L Lᵀ), in ``−lim ≤ Γ ≤ lim`` by
    :func:`box_levels`; then q̈ = A⁻¹(Γ − h), both levels' residuals over their rows and the
    effort.

    Args:
        A: joint-space inertia, (n, n). Jc, drift_c, fstar_c: contact rows (m, n), J̇_c q̇, f_c*.
        Jm, drift_m, fstar_m: motion rows (k, n), J̇_m q̇, f_m*.
        XcT, XmT: A⁻¹ J_cᵀ (n, m) and A⁻¹ J_mᵀ (n, k). t_c, t_m: the levels' targets.
        h: b + g + J_cᵀ f̂_c, (n,). lim: torque limits, (n,). start: a start point, (n,).
        max_iter: active-set iterations per level.
        out: (2 n + 3,): Γ, q̈, contact residual, motion residual, effort.
        info: (K, n + 2), K the levels with rows: :func:`box_levels`'s per-level record.

    Returns:
        −1 if A is not positive definite, else 0.

    """
    n = A.shape[0]
    m = Jc.shape[0]
    k = Jm.shape[0]
    L = np.zeros((n, n))
    if not cholesky(A, L):
        return -1
    rows = m + k + n
    M = np.zeros((rows, n))
    r = np.zeros(rows)
    for i in range(m):
        s = t_c[i]
        for p in range(n):
            M[i, p] = XcT[p, i]
            s += XcT[p, i] * h[p]
        r[i] = s
    for i in range(k):
        s = t_m[i]
        for p in range(n):
            M[m + i, p] = XmT[p, i]
            s += XmT[p, i] * h[p]
        r[m + i] = s
    for c in range(n):  # L⁻¹, column by column
        for i in range(n):
            t = 1.0 if i == c else 0.0
            for p in range(i):
                t -= L[i, p] * M[m + k + p, c]
            M[m + k + i, c] = t / L[i, i]
    K = (1 if m else 0) + (1 if k else 0) + 1
    sizes = np.empty(K)
    j = 0
    if m:
        sizes[j] = m
        j += 1
    if k:
        sizes[j] = k
        j += 1
    sizes[j] = n
    lo = np.empty(n)
    hi = np.empty(n)
    x0 = np.empty(n)
    for i in range(n):
        lo[i] = -lim[i]
        hi[i] = lim[i]
        x0[i] = start[i]
    x = np.empty(n)
    box_levels(M, r, sizes, lo, hi, x0, max_iter, x, info)  # the types of its one signature
    y = np.empty(n)
    e2 = 0.0
    for i in range(n):  # y = L⁻¹ (Γ − h), and the effort ‖L⁻¹ Γ‖ (rows of L⁻¹ in M)
        u = x[i] - h[i]
        for p in range(i):
            u -= L[i, p] * y[p]
        y[i] = u / L[i, i]
        s = 0.0
        for p in range(i + 1):
            s += M[m + k + i, p] * x[p]
        e2 += s * s
    for i in range(n - 1, -1, -1):  # q̈ = L⁻ᵀ y
        t = y[i]
        for p in range(i + 1, n):
            t -= L[p, i] * y[p]
        y[i] = t / L[i, i]
    for i in range(n):
        out[i] = x[i]
        out[n + i] = y[i]
    s = 0.0
    for i in range(m):
        e = drift_c[i] - fstar_c[i]
        for p in range(n):
            e += Jc[i, p] * y[p]
        s += e * e
    out[2 * n] = math.sqrt(s)
    s = 0.0
    for i in range(k):
        e = drift_m[i] - fstar_m[i]
        for p in range(n):
            e += Jm[i, p] * y[p]
        s += e * e
    out[2 * n + 1] = math.sqrt(s)
    out[2 * n + 2] = math.sqrt(e2)
    return 0


def signatures() -> dict[str, tuple[object, tuple[object, ...]]]:
    """Each kernel and its one signature: read-only inputs (box_levels: C arrays), C outputs."""
    from numba import types

    f8 = types.float64

    def ro(nd: int) -> object:
        return types.Array(f8, nd, "A", readonly=True)

    def rw(nd: int) -> object:
        return types.Array(f8, nd, "C")

    return {
        "box_check": (box_check, (ro(2), ro(1), ro(1), f8, f8, rw(1))),
        # C-contiguous arrays throughout: box_tick calls it with these very types (one build)
        "box_levels": (box_levels, (
            rw(2), rw(1), rw(1), rw(1), rw(1), rw(1), types.int64, rw(1), rw(2)
        )),
        "box_tick": (box_tick, (
            ro(2), ro(2), ro(1), ro(1), ro(2), ro(1), ro(1), ro(2), ro(2), ro(1), ro(1), ro(1),
            ro(1), ro(1), types.int64, rw(1), rw(2)
        )),
    }  # fmt: skip
