"""The compiled support-consistent chain of a floating-base robot (numba).

One call of :func:`floating_chain` does, for one tick, what :func:`wbc.controllers.floating.
resolve_floating` does with some forty LAPACK and numpy calls, when no level needs its rank
policy (``docs/performance.md §2.10``):

- the supports eliminated on the coordinates they involve: with C the non-zero columns of
  J_s (for two feet: the base and the legs) and F the others, ``Z = [N_C 0; 0 I]`` spans
  ``null(J_s)`` (N_C from a Householder QR of ``J_s[:, C]ᵀ``), and ``X = Z U⁻¹`` with
  ``Zᵀ A Z = Uᵀ U`` is an A-orthonormal basis of it: ``q̈ = q̈₀ + X w`` with the torque
  coordinates w, in which the torque metric Φ* is ‖w‖² and ``Γ = X_b (X_bᵀ X_b)⁻¹ w``
  (X_b the actuated rows of X); q̈₀ is the acceleration at Γ = 0;
- each priority level as a minimum-norm least-squares problem in the directions the levels
  above left free (their Householder reflectors, applied in turn), the last or an
  over-determined level by the Cholesky factor of its Gram matrix refined once with its
  residual;
- the support wrenches from the supports' rows of the dynamics, every level's residual and,
  optionally, the check of Γ against the torque box and of the wrenches against their
  contact-wrench cones.

The rank test of a level is a Cholesky factorisation of its ``Λ*⁻¹ − shift·I`` (``Λ*⁻¹`` the
Gram matrix of its rows in the free torque coordinates, ``shift`` the policy's σ² bound): it
succeeds exactly when the policy would leave the level untouched. When it fails, or when the
supports are redundant or leave a base direction uncontrolled, the kernel returns 2 and the
caller takes the numpy path, which applies the policy (eigen-decomposition, damping, dropped
rows) or decides the ranks by SVDs. The bases differ from the numpy path's (other orthonormal
bases of the same subspaces); the torques, accelerations and wrenches do not: they are the
unique lexicographic minimum-norm point. Matrices are small (nv ≈ 40) and row-major; loops run
along rows.
"""

from __future__ import annotations

import math

import numpy as np

from wbc.kernels import jit

#: a triangular factor whose smallest |diagonal| is at most this × its largest is rank-deficient
#: (the numpy path's ``wbc.controllers.floating.QR_RTOL``)
QR_RTOL = 1e-7


@jit
def _house(M, V, beta):
    """Householder QR of M (p × k, p ≥ k, row-major) in place.

    On return R is M's upper k × k triangle (zeros below) and ``M_in = H_0 … H_{k−1} [R; 0]``
    with ``H_j = I − β_j v_j v_jᵀ``, v_j in ``V[j]`` (zero before j). Loops run along rows.
    """
    p, k = M.shape
    t = np.empty(k)
    for j in range(k):
        s = 0.0
        for i in range(j, p):
            s += M[i, j] * M[i, j]
        for i in range(j):
            V[j, i] = 0.0
        nrm = math.sqrt(s)
        if nrm == 0.0:
            beta[j] = 0.0
            for i in range(j, p):
                V[j, i] = 0.0
            continue
        a = M[j, j]
        d = -nrm if a >= 0.0 else nrm
        V[j, j] = a - d
        for i in range(j + 1, p):
            V[j, i] = M[i, j]
        b = 2.0 / ((a - d) * (a - d) + (s - a * a))
        beta[j] = b
        M[j, j] = d
        for i in range(j + 1, p):
            M[i, j] = 0.0
        if j + 1 < k:
            for c in range(j + 1, k):
                t[c] = 0.0
            for i in range(j, p):
                vi = V[j, i]
                for c in range(j + 1, k):
                    t[c] += vi * M[i, c]
            for c in range(j + 1, k):
                t[c] *= b
            for i in range(j, p):
                vi = V[j, i]
                for c in range(j + 1, k):
                    M[i, c] -= vi * t[c]


@jit
def _apply_q(V, beta, k, x):
    """Apply the Q of :func:`_house` to x in place: x ← H_0 … H_{k−1} x."""
    p = x.shape[0]
    for j in range(k - 1, -1, -1):
        t = 0.0
        for i in range(j, p):
            t += V[j, i] * x[i]
        t *= beta[j]
        for i in range(j, p):
            x[i] -= t * V[j, i]


@jit
def _apply_qt(V, beta, k, x):
    """Apply Qᵀ to x in place: x ← H_{k−1} … H_0 x."""
    p = x.shape[0]
    for j in range(k):
        t = 0.0
        for i in range(j, p):
            t += V[j, i] * x[i]
        t *= beta[j]
        for i in range(j, p):
            x[i] -= t * V[j, i]


@jit
def _apply_block(V, beta, k, W, transpose):
    """W ← Q W (transpose False) or Qᵀ W for the Q of :func:`_house`; W (p × c) row-major."""
    p, n = W.shape
    t = np.empty(n)
    for jj in range(k):
        j = jj if transpose else k - 1 - jj
        b = beta[j]
        for c in range(n):
            t[c] = 0.0
        for i in range(j, p):
            vi = V[j, i]
            for c in range(n):
                t[c] += vi * W[i, c]
        for c in range(n):
            t[c] *= b
        for i in range(j, p):
            vi = V[j, i]
            for c in range(n):
                W[i, c] -= vi * t[c]


@jit
def _chol(G, U, shift):
    """Upper Cholesky factor U of G − shift·I (G = Uᵀ U + shift·I) into U; False if not PD.

    Right-looking (each step a rank-1 update along rows). Only G's upper triangle is read.
    """
    n = G.shape[0]
    for i in range(n):
        for j in range(n):
            U[i, j] = G[i, j] if j >= i else 0.0
        U[i, i] -= shift
    for j in range(n):
        s = U[j, j]
        if not (s > 0.0):
            return False
        d = math.sqrt(s)
        U[j, j] = d
        for c in range(j + 1, n):
            U[j, c] /= d
        for i in range(j + 1, n):
            x = U[j, i]
            if x != 0.0:
                for c in range(i, n):
                    U[i, c] -= x * U[j, c]
    return True


@jit
def _cho_solve(U, b):
    """(Uᵀ U)⁻¹ b for an upper Cholesky factor U."""
    n = b.shape[0]
    x = b.copy()
    for i in range(n):  # Uᵀ y = b
        x[i] /= U[i, i]
        y = x[i]
        for c in range(i + 1, n):
            x[c] -= y * U[i, c]
    for i in range(n - 1, -1, -1):  # U x = y
        t = x[i]
        for c in range(i + 1, n):
            t -= U[i, c] * x[c]
        x[i] = t / U[i, i]
    return x


@jit
def _ratio_ok(R, k):
    """Whether min |R_jj| > QR_RTOL · max |R_jj| (k ≥ 1)."""
    lo = math.inf
    hi = 0.0
    for j in range(k):
        d = abs(R[j, j])
        lo = min(lo, d)
        hi = max(hi, d)
    return lo > QR_RTOL * hi


@jit
def _rows(J, x, t, sign):
    """``sign · (J x) + t`` per row, skipping J's zeros, (r,)."""
    r, n = J.shape
    out = np.empty(r)
    for a in range(r):
        s = 0.0
        for i in range(n):
            v = J[a, i]
            if v != 0.0:
                s += v * x[i]
        out[a] = t[a] + sign * s
    return out


@jit
def _gram(W, rows):
    """W Wᵀ (rows True) or Wᵀ W of a row-major W."""
    p, n = W.shape
    if rows:
        G = np.empty((p, p))
        for i in range(p):
            for j in range(i + 1):
                t = 0.0
                for c in range(n):
                    t += W[i, c] * W[j, c]
                G[i, j] = t
                G[j, i] = t
        return G
    G = np.zeros((n, n))
    for i in range(p):
        for a in range(n):
            x = W[i, a]
            if x != 0.0:
                for b in range(a, n):
                    G[a, b] += x * W[i, b]
    for a in range(n):
        for b in range(a):
            G[a, b] = G[b, a]
    return G


@jit
def _mv(W, x, trans):
    """W x (trans False) or Wᵀ x of a row-major W."""
    p, n = W.shape
    if trans:
        y = np.zeros(n)
        for i in range(p):
            xi = x[i]
            for c in range(n):
                y[c] += W[i, c] * xi
        return y
    y = np.empty(p)
    for i in range(p):
        t = 0.0
        for c in range(n):
            t += W[i, c] * x[c]
        y[i] = t
    return y


@jit
def floating_chain(
    A, Js, cs, bias, Jc, fstar_c, drift_c, fhat, Jm, fstar_m, drift_m, Rs, plan, out
):
    """The support-consistent chain of one tick when no level needs its rank policy.

    Args:
        A: joint-space inertia, (nv, nv).
        Js, cs: stacked support rows (m_s, nv) and the target of ``J_s q̈`` (m_s,).
        bias: b + g [N·m], (nv,).
        Jc, fstar_c, drift_c, fhat: contact rows (m, nv), f_c*, J̇_c q̇ and f̂_c (m,).
        Jm, fstar_m, drift_m: motion rows (k, nv), f_m* and J̇_m q̇ (k,).
        Rs: R_world_cone of each support whose cone is checked, (S, 3, 3).
        plan: what stays from tick to tick, integers as floats
            (:func:`wbc.controllers.floating.chain_plan`): ``[nb, L, start_0 … start_L,
            row_0 … row_{k−1}]`` — the unactuated coordinates, the number of motion levels,
            their ranges in ``row_*`` (the motion rows grouped by level, priority order) —
            then ``[S, dim_0 … dim_{S−1}, cone_start_0 … cone_start_S]``, the σ² bound of
            each level's rank test (1 + L, contact first), the √weight of each motion row in
            the order of ``row_*`` (k), the |Γ_i| bounds of the box check (nu, inf: none), the
            lower and upper bounds of the cone rows (n_cone each, tolerance included) and the
            cone rows in the cone axes (n_cone × 6, zero beyond a support's dim).
        out: output (:func:`wbc.controllers.floating.chain_layout`): Γ (nu), q̈ (nv), h (nv),
            f_s (m_s), ‖w‖, fits (1.0 / 0.0), then per level its residual, its rows after
            reduction r and the free directions p, then each level's Gram matrix ``Λ*⁻¹``
            (r × r).

    Returns:
        0 solved and the point fits the box and the cones; 1 solved, it does not fit; 2 not
        solved here (a level needs its rank policy, or the supports are degenerate): the
        caller takes the numpy path.

    """
    order = plan
    nv = A.shape[0]
    nb = int(order[0])
    nu = nv - nb
    ms = Js.shape[0]
    m = Jc.shape[0]
    nlm = int(order[1])
    nlev = 1 + nlm
    so = 2 + nlm + 1  # start of the motion row permutation in ``order``
    nk = int(order[2 + nlm])
    oc = so + nk  # the cone layout
    ns = int(order[oc])
    n_cone = int(order[oc + 1 + 2 * ns])
    o_sh = oc + 2 + 2 * ns
    shifts = plan[o_sh : o_sh + 1 + nlm]
    sw = plan[o_sh + 1 + nlm : o_sh + 1 + nlm + nk]
    o_tb = o_sh + 1 + nlm + nk
    tau_bound = plan[o_tb : o_tb + A.shape[0] - nb]
    o_kl = o_tb + A.shape[0] - nb
    klo = plan[o_kl : o_kl + n_cone]
    khi = plan[o_kl + n_cone : o_kl + 2 * n_cone]
    o_kc = o_kl + 2 * n_cone  # cone row kr: plan[o_kc + 6 kr …]
    if not (0 < ms < nv and nv - ms <= nu):
        return 2
    rho = nv - ms
    # h = b + g + J_cᵀ f̂_c
    h = np.empty(nv)
    for i in range(nv):
        h[i] = bias[i]
    for r in range(m):
        f = fhat[r]
        for i in range(nv):
            h[i] += Jc[r, i] * f
    # the coordinates the supports involve (C: a non-zero column of J_s) and the others (F)
    cols = np.empty(nv, dtype=np.int64)
    fcols = np.empty(nv, dtype=np.int64)
    nc = 0
    nf = 0
    for i in range(nv):
        used_i = False
        for r in range(ms):
            if Js[r, i] != 0.0:
                used_i = True
                break
        if used_i:
            cols[nc] = i
            nc += 1
        else:
            fcols[nf] = i
            nf += 1
    if nc <= ms:
        return 2
    # J_s[:, C]ᵀ = Q [R_s; 0] (nc × ms); N_C = the last nc − ms columns of Q: null(J_s[:, C])
    Ra = np.empty((nc, ms))
    for a in range(nc):
        for r in range(ms):
            Ra[a, r] = Js[r, cols[a]]
    Vs = np.empty((ms, nc))
    bs = np.empty(ms)
    _house(Ra, Vs, bs)
    if not _ratio_ok(Ra, ms):
        return 2
    nn = nc - ms
    rho = nn + nf  # = nv − ms
    NC = np.zeros((nc, nn))
    for c in range(nn):
        NC[ms + c, c] = 1.0
    _apply_block(Vs, bs, ms, NC, False)
    # Z = [N_C 0; 0 I] spans null(J_s); K = Zᵀ A Z = Uᵀ U; X = Z U⁻¹: Xᵀ A X = I
    P = np.zeros((nc, nn))  # A_CC N_C
    for a in range(nc):
        for b in range(nc):
            x = A[cols[a], cols[b]]
            if x != 0.0:
                for c in range(nn):
                    P[a, c] += x * NC[b, c]
    K = np.zeros((rho, rho))
    for a in range(nc):
        for i in range(nn):
            x = NC[a, i]
            for j in range(nn):
                K[i, j] += x * P[a, j]
    for f in range(nf):
        for j in range(nn):  # A_FC N_C
            s = 0.0
            for a in range(nc):
                s += A[fcols[f], cols[a]] * NC[a, j]
            K[nn + f, j] = s
            K[j, nn + f] = s
        for g in range(nf):
            K[nn + f, nn + g] = A[fcols[f], fcols[g]]
    U = np.zeros((rho, rho))
    if not _chol(K, U, 0.0):
        return 2
    Ui = np.zeros((rho, rho))  # U⁻¹ (upper), row by row from the bottom
    for i in range(rho - 1, -1, -1):
        d = 1.0 / U[i, i]
        Ui[i, i] = d
        for j in range(i + 1, rho):
            s = 0.0
            for q in range(i + 1, j + 1):
                s += U[i, q] * Ui[q, j]
            Ui[i, j] = -s * d
    X = np.zeros((nv, rho))  # the acceleration of each torque coordinate
    for a in range(nc):
        row = cols[a]
        for i in range(nn):
            x = NC[a, i]
            if x != 0.0:
                for c in range(i, rho):
                    X[row, c] += x * Ui[i, c]
    for f in range(nf):
        row = fcols[f]
        for c in range(nn + f, rho):
            X[row, c] = Ui[nn + f, c]
    # Γ = X_b (X_bᵀ X_b)⁻¹ w = Z_b (Z_bᵀ Z_b)⁻¹ Uᵀ w (X_b, Z_b: the actuated rows), and
    # Z_bᵀ Z_b = I − [N_0ᵀ N_0 0; 0 0] with N_0 the base rows of N_C (the first of C)
    if nc < nb:
        return 2
    for a in range(nb):
        if cols[a] != a:
            return 2
    Eb = np.zeros((nn, nn))
    for a in range(nb):
        for i in range(nn):
            x = NC[a, i]
            for j in range(nn):
                Eb[i, j] -= x * NC[a, j]
    for i in range(nn):
        Eb[i, i] += 1.0
    Lb = np.zeros((nn, nn))
    if not _chol(Eb, Lb, 0.0) or not _ratio_ok(Lb, nn):
        return 2
    # q̈₀ (Γ = 0): q_p = Q₁ R_s⁻ᵀ c_s on C solves J_s q = c_s; q̈₀ = q_p − X Xᵀ (A q_p + h)
    y = np.zeros(nc)
    for i in range(ms):  # R_s⁻ᵀ c_s (R_sᵀ is lower)
        t = cs[i]
        for q in range(i):
            t -= Ra[q, i] * y[q]
        y[i] = t / Ra[i, i]
    _apply_q(Vs, bs, ms, y)
    qdd = np.zeros(nv)
    for a in range(nc):
        qdd[cols[a]] = y[a]
    z = h.copy()
    for a in range(nc):
        x = y[a]
        for i in range(nv):
            z[i] += A[i, cols[a]] * x
    tz = np.zeros(rho)
    for i in range(nv):
        x = z[i]
        for c in range(rho):
            tz[c] += X[i, c] * x
    for i in range(nv):
        s = 0.0
        for c in range(rho):
            s += X[i, c] * tz[c]
        qdd[i] -= s

    # ---- the levels: contact, then each motion level
    ofs = nu + 2 * nv + ms  # ‖w‖, fits, then per level (residual, r, p)
    olv = ofs + 2
    og = olv + 3 * nlev
    w = np.zeros(rho)
    # reflectors of the levels above: level l's are Vall[vo[l] : vo[l] + rl[l]] on p_l entries
    Vall = np.empty((rho, rho))
    ball = np.empty(rho)
    vo = np.zeros(nlev, dtype=np.int64)
    rl = np.zeros(nlev, dtype=np.int64)
    pl = np.zeros(nlev, dtype=np.int64)
    nabove = 0
    used = 0
    p = rho
    for lev in range(nlev):
        k = m if lev == 0 else int(order[2 + lev]) - int(order[1 + lev])
        r_lev = min(k, p)
        out[olv + 3 * lev + 1] = r_lev
        out[olv + 3 * lev + 2] = p
        if k == 0 or p == 0:
            continue
        J = np.empty((k, nv))
        tg = np.empty(k)
        for r in range(k):
            if lev == 0:
                for i in range(nv):
                    J[r, i] = Jc[r, i]
                tg[r] = fstar_c[r] - drift_c[r]
            else:
                at = int(order[1 + lev]) + r
                row = int(order[so + at])
                x = sw[at]
                for i in range(nv):
                    J[r, i] = Jm[row, i] * x
                tg[r] = (fstar_m[row] - drift_m[row]) * x
        # the level's rows in the torque coordinates, transposed: Wt = (J X)ᵀ (ρ × k)
        Mk = np.zeros((k, rho))
        for r in range(k):
            for i in range(nv):
                x = J[r, i]
                if x != 0.0:
                    for c in range(rho):
                        Mk[r, c] += x * X[i, c]
        Wt = np.ascontiguousarray(Mk.T)
        # in the directions the levels above left free: (J X N)ᵀ = the tail of Qᵀ Wt, in turn
        for a in range(nabove):
            pa = pl[a]
            ra = rl[a]
            Va = Vall[vo[a] : vo[a] + ra, :pa]
            _apply_block(Va, ball[vo[a] : vo[a] + ra], ra, Wt, True)
            Wt = np.ascontiguousarray(Wt[ra:])
        rhs = _rows(J, qdd, tg, -1.0)
        if k > p or lev == nlev - 1:
            # the least-squares point of minimum norm by the Cholesky factor of the smaller
            # Gram matrix (k > p: MᵀM, the normal equations; else M Mᵀ, the minimum-norm
            # equations), refined once with the residual (as accurate as a QR here)
            over = k > p
            G = _gram(Wt, over)  # Λ*⁻¹ (the same σ² as R Rᵀ)
            n_g = G.shape[0]
            Lg = np.zeros((n_g, n_g))
            if not _chol(G, Lg, shifts[lev]):
                return 2
            _chol(G, Lg, 0.0)
            if over:
                dy = _cho_solve(Lg, _mv(Wt, rhs, False))
                res = rhs - _mv(Wt, dy, True)
                dy += _cho_solve(Lg, _mv(Wt, res, False))
                p_next = 0
            else:
                u = _cho_solve(Lg, rhs)
                dy = _mv(Wt, u, False)
                res = rhs - _mv(Wt, dy, True)
                dy += _mv(Wt, _cho_solve(Lg, res), False)
                p_next = p - k
        else:
            # (J X N)ᵀ = Q R (p × k): the smallest y with (J X N) y = rhs is Q₁ R⁻ᵀ rhs
            R = Wt  # factored in place
            dy = np.zeros(p)
            Vl = Vall[used : used + k, :p]
            bl = ball[used : used + k]
            _house(R, Vl, bl)
            G = np.zeros((k, k))  # Λ*⁻¹ = Rᵀ R
            for i in range(k):
                for j in range(i + 1):
                    s = 0.0
                    for c in range(j + 1):
                        s += R[c, i] * R[c, j]
                    G[i, j] = s
                    G[j, i] = s
            Lg = np.zeros((k, k))
            if not _chol(G, Lg, shifts[lev]):
                return 2
            for i in range(k):  # Rᵀ u = rhs
                s = rhs[i]
                for q in range(i):
                    s -= R[q, i] * dy[q]
                dy[i] = s / R[i, i]
            _apply_q(Vl, bl, k, dy)
            p_next = p - k
            vo[nabove] = used
            rl[nabove] = k
            pl[nabove] = p
            nabove += 1
            used += k
        # Λ*⁻¹ of the level into the output
        r_g = G.shape[0]
        for i in range(r_g):
            for j in range(r_g):
                out[og + i * r_g + j] = G[i, j]
        og += r_g * r_g
        # dw = N y (the levels above's free directions, innermost first); w += dw; q̈ += X dw
        nown = nabove - 1 if (k <= p and lev < nlev - 1) else nabove
        for a in range(nown - 1, -1, -1):
            pa = pl[a]
            ra = rl[a]
            full = np.zeros(pa)
            full[ra:] = dy
            _apply_q(Vall[vo[a] : vo[a] + ra, :pa], ball[vo[a] : vo[a] + ra], ra, full)
            dy = full
        for c in range(rho):
            w[c] += dy[c]
        for i in range(nv):
            s = 0.0
            for c in range(rho):
                s += X[i, c] * dy[c]
            qdd[i] += s
        p = p_next

    # ---- Γ = X_b (X_bᵀ X_b)⁻¹ w, the wrenches, the residuals
    v = np.zeros(rho)  # Uᵀ w
    for q in range(rho):
        x = w[q]
        for c in range(q, rho):
            v[c] += U[q, c] * x
    v[:nn] = _cho_solve(Lb, v[:nn])
    for i in range(nu):
        out[i] = 0.0
    for a in range(nb, nc):
        s = 0.0
        for i in range(nn):
            s += NC[a, i] * v[i]
        out[cols[a] - nb] = s
    for f in range(nf):
        out[fcols[f] - nb] = v[nn + f]
    ok = True
    for i in range(nu):
        if not math.isfinite(out[i]):
            ok = False
    for i in range(nv):
        out[nu + i] = qdd[i]
        out[nu + nv + i] = h[i]
        if not math.isfinite(qdd[i]):
            ok = False
    if not ok:
        return 2
    # f_s = R_s⁻¹ Q₁ᵀ (A q̈ + h − Sᵀ Γ)_C: the supports' share of the dynamics
    rc = np.empty(nc)
    for a in range(nc):
        row = cols[a]
        t = h[row] - (out[row - nb] if row >= nb else 0.0)
        for i in range(nv):
            t += A[row, i] * qdd[i]
        rc[a] = t
    _apply_qt(Vs, bs, ms, rc)
    fs = np.empty(ms)
    for i in range(ms - 1, -1, -1):  # R_s f = (Q₁ᵀ r)
        t = rc[i]
        for q in range(i + 1, ms):
            t -= Ra[i, q] * fs[q]
        fs[i] = t / Ra[i, i]
    for i in range(ms):
        out[nu + 2 * nv + i] = fs[i]
    s = 0.0
    for c in range(rho):
        s += w[c] * w[c]
    out[ofs] = math.sqrt(s)
    # every level's residual over its rows (weighted), at the final q̈
    em = _rows(Jm, qdd, drift_m, 1.0)
    for lev in range(nlev):
        s = 0.0
        if lev == 0:
            e = _rows(Jc, qdd, drift_c, 1.0)
            for r in range(m):
                s += (e[r] - fstar_c[r]) ** 2
        else:
            for at in range(int(order[1 + lev]), int(order[2 + lev])):
                row = int(order[so + at])
                s += (em[row] - fstar_m[row]) ** 2 * sw[at] * sw[at]
        out[olv + 3 * lev] = math.sqrt(s)
    # ---- the torque box and the support cones
    fits = True
    for i in range(nu):
        if abs(out[i]) > tau_bound[i]:
            fits = False
    f0 = 0
    loc = np.empty(6)
    for sup in range(ns):
        d = int(order[oc + 1 + sup])
        for a in range(3):
            loc[a] = (
                Rs[sup, 0, a] * fs[f0] + Rs[sup, 1, a] * fs[f0 + 1] + Rs[sup, 2, a] * fs[f0 + 2]
            )
        if d == 6:
            for a in range(3):
                loc[3 + a] = (
                    Rs[sup, 0, a] * fs[f0 + 3]
                    + Rs[sup, 1, a] * fs[f0 + 4]
                    + Rs[sup, 2, a] * fs[f0 + 5]
                )
        elif d == 4:
            loc[3] = fs[f0 + 3]
        for kr in range(int(order[oc + 1 + ns + sup]), int(order[oc + 2 + ns + sup])):
            t = 0.0
            for a in range(d):
                t += plan[o_kc + 6 * kr + a] * loc[a]
            if t > khi[kr] or t < klo[kr]:
                fits = False
        f0 += d
    out[ofs + 1] = 1.0 if fits else 0.0
    return 0 if fits else 1


def signatures() -> dict[str, tuple[object, tuple[object, ...]]]:
    """The kernel of this module and its one signature: read-only inputs, a C output."""
    from numba import types

    f8 = types.float64

    def ro(nd: int) -> object:
        return types.Array(f8, nd, "A", readonly=True)

    sig = (
        ro(2), ro(2), ro(1), ro(1), ro(2), ro(1), ro(1), ro(1), ro(2), ro(1), ro(1), ro(3),
        types.Array(f8, 1, "C", readonly=True), types.Array(f8, 1, "C"),
    )  # fmt: skip
    return {"floating_chain": (floating_chain, sig)}
