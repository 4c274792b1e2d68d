"""The compiled support-consistent chain of a floating-base robot (numba).

One call of :func:`floating_chain` does, for one tick, what :func:`wbc.controllers.floating.
resolve_floating` does with some forty LAPACK and numpy calls when no level needs its rank
policy: the supports eliminated by a Householder QR of ``Y_s = L⁻¹ J_sᵀ`` (A = L Lᵀ), the
torque coordinates w on the complement U of ``range(Y_s)`` (``q̈ = q̈₀ + L⁻ᵀ U w``, metric ‖w‖²),
each priority level solved as a minimum-norm least-squares problem in the directions the levels
above left free, the torque ``Γ = Bᵀ_U (B_U Bᵀ_U)⁻¹ w`` (``Bᵀ_U`` the actuated rows of ``L⁻ᵀ U``),
the support wrenches, every level's residual and, optionally, the check of Γ against the torque
box and of the wrenches against their contact-wrench cones.

The rank test of a level is a Cholesky factorisation of its ``Λ*⁻¹ − shift·I`` (``Λ*⁻¹`` the
Gram matrix of its rows in the free torque coordinates, ``shift`` the policy's σ² bound): it
succeeds exactly when the policy would leave the level untouched. When it fails, or when the
supports are redundant or leave a base direction uncontrolled, the kernel returns 2 and the
caller takes the numpy path, which applies the policy (eigen-decomposition, damping, dropped
rows) or decides the ranks by SVDs. The basis of the free directions differs from the numpy
path's (another orthonormal basis of the same subspace), the torques, accelerations and
wrenches do not: they are the unique lexicographic minimum-norm point
(``docs/performance.md §2.10``).

Matrices inside are small (nv ≈ 40); loops run along rows of C-contiguous arrays, most of them
stored transposed (``Xt = Xᵀ``) so that every inner loop is contiguous.
"""

from __future__ import annotations

import math

import numpy as np

from wbc.kernels import jit

#: a triangular factor whose smallest |diagonal| is at most this × its largest is rank-deficient
#: (the numpy path's ``wbc.controllers.floating.QR_RTOL``)
QR_RTOL = 1e-7


@jit
def _house(At, V, beta):
    """Householder QR of ``M = Atᵀ`` (p × k, p ≥ k) stored by columns: At is (k, p).

    On return ``R[i, j] = At[j, i]`` (i ≤ j) and ``M = H_0 … H_{k−1} [R; 0]`` with
    ``H_j = I − β_j v_j v_jᵀ``, v_j in ``V[j]`` (zero before j).
    """
    k, p = At.shape
    for j in range(k):
        s = 0.0
        for i in range(j, p):
            s += At[j, i] * At[j, i]
        for i in range(p):
            V[j, i] = 0.0
        nrm = math.sqrt(s)
        if nrm == 0.0:
            beta[j] = 0.0
            continue
        a = At[j, j]
        d = -nrm if a >= 0.0 else nrm
        V[j, j] = a - d
        for i in range(j + 1, p):
            V[j, i] = At[j, i]
        b = 2.0 / ((a - d) * (a - d) + (s - a * a))
        beta[j] = b
        At[j, j] = d
        for i in range(j + 1, p):
            At[j, i] = 0.0
        for c in range(j + 1, k):
            t = 0.0
            for i in range(j, p):
                t += V[j, i] * At[c, i]
            t *= b
            for i in range(j, p):
                At[c, i] -= t * V[j, i]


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
def _complement(V, beta, k, p):
    """The columns k … p−1 of the full Q of :func:`_house`, as rows: (p − k, p)."""
    Ct = np.zeros((p - k, p))
    for c in range(k, p):
        Ct[c - k, c] = 1.0
        _apply_q(V, beta, k, Ct[c - k])
    return Ct


@jit
def _chol_ok(G, shift):
    """Whether the symmetric G − shift·I is positive definite (Cholesky; G's lower triangle)."""
    n = G.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        s = G[j, j] - shift
        for q in range(j):
            s -= L[j, q] * L[j, q]
        if not (s > 0.0):
            return False
        d = math.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, n):
            t = G[i, j]
            for q in range(j):
                t -= L[i, q] * L[j, q]
            L[i, j] = t / d
    return True


@jit
def _ratio_ok(At, k):
    """Whether min |R_jj| > QR_RTOL · max |R_jj| for the R of :func:`_house` (k ≥ 1)."""
    lo = math.inf
    hi = 0.0
    for j in range(k):
        d = abs(At[j, j])
        lo = min(lo, d)
        hi = max(hi, d)
    return lo > QR_RTOL * hi


@jit
def _gram(Mt):
    """Mt Mtᵀ for a (r, n) array: the Gram matrix of its rows, (r, r)."""
    r, n = Mt.shape
    G = np.empty((r, r))
    for i in range(r):
        for j in range(i + 1):
            s = 0.0
            for c in range(n):
                s += Mt[i, c] * Mt[j, c]
            G[i, j] = s
            G[j, i] = s
    return G


@jit
def floating_chain(
    cA,
    Js,
    cs,
    bias,
    Jc,
    fstar_c,
    drift_c,
    fhat,
    Jm,
    fstar_m,
    drift_m,
    sw,
    order,
    shifts,
    tau_bound,
    Rs,
    Kc,
    klo,
    khi,
    out,
):
    """The support-consistent chain of one tick when no level needs its rank policy.

    Args:
        cA: lower Cholesky factor of A (its upper triangle is not read), (nv, nv).
        Js, cs: stacked support rows (m_s, nv) and the target of ``J_s q̈`` (m_s,).
        bias: b + g [N·m], (nv,).
        Jc, fstar_c, drift_c, fhat: contact rows (m, nv), f_c*, J̇_c q̇ and f̂_c (m,).
        Jm, fstar_m, drift_m: motion rows (k, nv), f_m* and J̇_m q̇ (k,).
        sw: √weight of each motion row in the order of ``row_*`` below, (k,).
        order: integers as floats: ``[nb, L, start_0 … start_L, row_0 … row_{k−1}]`` — the
            unactuated coordinates, the number of motion levels, their ranges in ``row_*``
            (the motion rows grouped by level, priority order) — then ``[S, dim_0 …
            dim_{S−1}, cone_start_0 … cone_start_S]`` for the cone check (S supports).
        shifts: σ² bound of each level's rank test, contact first, (1 + L,).
        tau_bound: |Γ_i| bound of the box check [N·m] (inf: none), (nu,).
        Rs: R_world_cone of each support, (S, 3, 3).
        Kc: the cone rows in the cone axes, stacked over the supports, (n_cone, 6) (columns
            beyond a support's dim are zero); ``klo ≤ Kc w_local ≤ khi`` (tolerance included).
        out: output (:func:`wbc.controllers.floating.chain_layout`): Γ (nu), q̈ (nv), h (nv),
            f_s (m_s), ‖w‖, fits (1.0 / 0.0), then per level its residual, its rows after
            reduction r, the free directions p, and its Gram matrix ``Λ*⁻¹`` (r × r).

    Returns:
        0 solved and the point fits the box and the cones; 1 solved, it does not fit; 2 not
        solved here (a level needs its rank policy, or the supports are degenerate): the
        caller takes the numpy path.

    """
    nv = cA.shape[0]
    nb = int(order[0])
    nu = nv - nb
    ms = Js.shape[0]
    m = Jc.shape[0]
    nlm = int(order[1])
    if not (0 < ms < nv and nv - ms <= nu):
        return 2
    # L and Lᵀ as C arrays (lower and upper)
    L = np.zeros((nv, nv))
    LT = np.zeros((nv, nv))
    for i in range(nv):
        for j in range(i + 1):
            L[i, j] = cA[i, j]
            LT[j, i] = cA[i, j]
    # h = b + g + J_cᵀ f̂_c
    h = np.empty(nv)
    for i in range(nv):
        h[i] = bias[i]
    for r in range(m):
        f = fhat[r]
        for i in range(nv):
            h[i] += Jc[r, i] * f
    # Y_sᵀ = (L⁻¹ J_sᵀ)ᵀ, row by row
    Yt = np.empty((ms, nv))
    for r in range(ms):
        for i in range(nv):
            t = Js[r, i]
            for q in range(i):
                t -= L[i, q] * Yt[r, q]
            Yt[r, i] = t / L[i, i]
    # QR of Y_s (nv × ms): R_s, reflectors; U = the complement of range(Y_s)
    Ra = Yt.copy()
    Vs = np.empty((ms, nv))
    bs = np.empty(ms)
    _house(Ra, Vs, bs)
    if not _ratio_ok(Ra, ms):
        return 2
    rho = nv - ms
    Ut = _complement(Vs, bs, ms, nv)
    # Xᵀ = (L⁻ᵀ U)ᵀ, row by row: the acceleration of each torque coordinate
    Xt = np.empty((rho, nv))
    for c in range(rho):
        for i in range(nv - 1, -1, -1):
            t = Ut[c, i]
            for q in range(i + 1, nv):
                t -= LT[i, q] * Xt[c, q]
            Xt[c, i] = t / LT[i, i]
    # B_U Bᵀ_U (the torque metric's Gram, ρ × ρ) and its Cholesky factor: Γ = Bᵀ_U (B_U Bᵀ_U)⁻¹ w
    Gb = np.empty((rho, rho))
    for a in range(rho):
        for b in range(a + 1):
            s = 0.0
            for i in range(nb, nv):
                s += Xt[a, i] * Xt[b, i]
            Gb[a, b] = s
            Gb[b, a] = s
    Lb = np.zeros((rho, rho))
    lo = math.inf
    hi = 0.0
    for j in range(rho):
        s = Gb[j, j]
        for q in range(j):
            s -= Lb[j, q] * Lb[j, q]
        if not (s > 0.0):
            return 2
        d = math.sqrt(s)
        Lb[j, j] = d
        lo = min(lo, d)
        hi = max(hi, d)
        for i in range(j + 1, rho):
            t = Gb[i, j]
            for q in range(j):
                t -= Lb[i, q] * Lb[j, q]
            Lb[i, j] = t / d
    if not lo > QR_RTOL * hi:
        return 2
    # q̈₀ = L⁻ᵀ (Q_s R_s⁻ᵀ c_s − U Uᵀ L⁻¹ h)
    z = np.empty(nv)
    for i in range(nv):
        t = h[i]
        for q in range(i):
            t -= L[i, q] * z[q]
        z[i] = t / L[i, i]
    _apply_qt(Vs, bs, ms, z)  # Qᵀ L⁻¹ h
    y = np.empty(nv)
    for i in range(ms):  # R_s⁻ᵀ c_s (forward: R_sᵀ is lower, R_s[q, i] = Ra[i, q])
        t = cs[i]
        for q in range(i):
            t -= Ra[i, q] * y[q]
        y[i] = t / Ra[i, i]
    for i in range(ms, nv):
        y[i] = -z[i]
    _apply_q(Vs, bs, ms, y)
    qdd = np.empty(nv)
    for i in range(nv - 1, -1, -1):
        t = y[i]
        for q in range(i + 1, nv):
            t -= LT[i, q] * qdd[q]
        qdd[i] = t / LT[i, i]

    # ---- the levels: contact, then each motion level
    nlev = 1 + nlm
    onu = 0
    oq = nu
    oh = oq + nv
    of = oh + nv
    ow = of + ms
    ofit = ow + 1
    olv = ofit + 1  # per level: residual, r, p
    og = olv + 3 * nlev
    w = np.zeros(rho)
    Nt = np.empty((0, rho))  # free directions (rows), unused while ``first``
    first = True
    p = rho
    so = 2 + nlm + 1  # start of the motion row permutation in ``order``
    for lev in range(nlev):
        k = m if lev == 0 else int(order[2 + lev]) - int(order[1 + lev])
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
        r_lev = min(k, p)
        out[olv + 3 * lev + 1] = r_lev
        out[olv + 3 * lev + 2] = p
        if k == 0 or p == 0:
            continue
        # the level's rows in the free torque coordinates: MkN (k × p)
        Mk = np.empty((k, rho))
        for r in range(k):
            for c in range(rho):
                s = 0.0
                for i in range(nv):
                    s += J[r, i] * Xt[c, i]
                Mk[r, c] = s
        if first:
            MkN = Mk
        else:
            MkN = np.empty((k, p))
            for r in range(k):
                for c in range(p):
                    s = 0.0
                    for i in range(rho):
                        s += Mk[r, i] * Nt[c, i]
                    MkN[r, c] = s
        rhs = np.empty(k)
        for r in range(k):
            s = tg[r]
            for i in range(nv):
                s -= J[r, i] * qdd[i]
            rhs[r] = s
        dy = np.empty(p)
        if k > p:
            # least squares: MkN = Q₁ R₁, the level reduced to Q₁ᵀ rows (p of them)
            At = np.ascontiguousarray(MkN.T)  # (p, k): columns of MkN as rows
            Vl = np.empty((p, k))
            bl = np.empty(p)
            _house(At, Vl, bl)
            if not _ratio_ok(At, p):
                return 2
            _apply_qt(Vl, bl, p, rhs)
            # Λ*⁻¹ of the reduced rows: R₁ R₁ᵀ (R₁[i, j] = At[j, i])
            G = np.empty((p, p))
            for i in range(p):
                for j in range(i + 1):
                    s = 0.0
                    for c in range(i, p):
                        s += At[c, i] * At[c, j]
                    G[i, j] = s
                    G[j, i] = s
            if not _chol_ok(G, shifts[lev]):
                return 2
            for i in range(p - 1, -1, -1):  # R₁ y = Q₁ᵀ rhs
                s = rhs[i]
                for c in range(i + 1, p):
                    s -= At[c, i] * dy[c]
                dy[i] = s / At[i, i]
            p_next = 0
        else:
            G = _gram(MkN)
            if not _chol_ok(G, shifts[lev]):
                return 2
            # MkNᵀ = Q R (p × k): the smallest y with MkN y = rhs is Q₁ R⁻ᵀ rhs
            At = MkN.copy()  # (k, p): columns of MkNᵀ as rows
            Vl = np.empty((k, p))
            bl = np.empty(k)
            _house(At, Vl, bl)
            for i in range(k):  # Rᵀ u = rhs (R[q, i] = At[i, q])
                s = rhs[i]
                for q in range(i):
                    s -= At[i, q] * dy[q]
                dy[i] = s / At[i, i]
            for i in range(k, p):
                dy[i] = 0.0
            _apply_q(Vl, bl, k, dy)
            p_next = p - k
        # Λ*⁻¹ of the level into the output
        r_g = G.shape[0]
        for i in range(r_g):
            for j in range(r_g):
                out[og + i * r_g + j] = G[i, j]
        og += r_g * r_g
        # dw = N y; w += dw; q̈ += X dw
        if first:
            dw = dy
        else:
            dw = np.zeros(rho)
            for a in range(p):
                ya = dy[a]
                for c in range(rho):
                    dw[c] += Nt[a, c] * ya
        for c in range(rho):
            w[c] += dw[c]
            x = dw[c]
            for i in range(nv):
                qdd[i] += Xt[c, i] * x
        # the directions this level leaves free: N Q₂
        if p_next and lev < nlev - 1:
            Q2t = _complement(Vl, bl, k, p)  # (p − k, p)
            if first:
                Nt = Q2t
            else:
                Nn = np.zeros((p_next, rho))
                for a in range(p_next):
                    for c in range(p):
                        x = Q2t[a, c]
                        for i in range(rho):
                            Nn[a, i] += x * Nt[c, i]
                Nt = Nn
        first = False
        p = p_next

    # ---- Γ = Bᵀ_U (B_U Bᵀ_U)⁻¹ w, the wrenches, the residuals
    u = np.empty(rho)
    for i in range(rho):
        t = w[i]
        for q in range(i):
            t -= Lb[i, q] * u[q]
        u[i] = t / Lb[i, i]
    for i in range(rho - 1, -1, -1):
        t = u[i]
        for q in range(i + 1, rho):
            t -= Lb[q, i] * u[q]
        u[i] = t / Lb[i, i]
    for i in range(nu):
        out[onu + i] = 0.0
    for c in range(rho):
        x = u[c]
        for i in range(nu):
            out[onu + i] += Xt[c, nb + i] * x
    ok = True
    for i in range(nv):
        out[oq + i] = qdd[i]
        out[oh + i] = h[i]
        if not math.isfinite(qdd[i]):
            ok = False
    for i in range(nu):
        if not math.isfinite(out[onu + i]):
            ok = False
    if not ok:
        return 2
    # f_s = (Y_sᵀ Y_s)⁻¹ (c_s − Y_sᵀ L⁻¹ (Sᵀ Γ − h)),  Y_sᵀ Y_s = R_sᵀ R_s
    for i in range(nv):
        t = -h[i] + (out[onu + i - nb] if i >= nb else 0.0)
        for q in range(i):
            t -= L[i, q] * z[q]
        z[i] = t / L[i, i]
    fs = np.empty(ms)
    for r in range(ms):
        s = cs[r]
        for i in range(nv):
            s -= Yt[r, i] * z[i]
        fs[r] = s
    for i in range(ms):  # R_sᵀ x = fs (forward), then R_s f = x (backward)
        t = fs[i]
        for q in range(i):
            t -= Ra[i, q] * fs[q]
        fs[i] = t / Ra[i, i]
    for i in range(ms - 1, -1, -1):
        t = fs[i]
        for q in range(i + 1, ms):
            t -= Ra[q, i] * fs[q]
        fs[i] = t / Ra[i, i]
    for i in range(ms):
        out[of + i] = fs[i]
    s = 0.0
    for c in range(rho):
        s += w[c] * w[c]
    out[ow] = math.sqrt(s)
    # every level's residual over its rows (weighted), at the final q̈
    for lev in range(nlev):
        s = 0.0
        if lev == 0:
            for r in range(m):
                e = drift_c[r] - fstar_c[r]
                for i in range(nv):
                    e += Jc[r, i] * qdd[i]
                s += e * e
        else:
            a0 = int(order[1 + lev])
            for r in range(a0, int(order[2 + lev])):
                row = int(order[so + r])
                e = drift_m[row] - fstar_m[row]
                for i in range(nv):
                    e += Jm[row, i] * qdd[i]
                s += e * e * sw[r] * sw[r]
        out[olv + 3 * lev] = math.sqrt(s)
    # ---- the torque box and the support cones
    fits = True
    for i in range(nu):
        if abs(out[onu + i]) > tau_bound[i]:
            fits = False
    oc = so + int(order[2 + nlm])  # after the motion rows
    ns = int(order[oc])
    f0 = 0
    loc = np.empty(6)
    for sup in range(ns):
        d = int(order[oc + 1 + sup])
        for a in range(3):
            t = 0.0
            for b in range(3):
                t += Rs[sup, b, a] * fs[f0 + b]
            loc[a] = t
        if d == 6:
            for a in range(3):
                t = 0.0
                for b in range(3):
                    t += Rs[sup, b, a] * fs[f0 + 3 + b]
                loc[3 + a] = t
        elif d == 4:
            loc[3] = fs[f0 + 3]
        for kr in range(int(order[oc + 1 + ns + sup]), int(order[oc + 2 + ns + sup])):
            t = 0.0
            for a in range(d):
                t += Kc[kr, a] * loc[a]
            if t > khi[kr] or t < klo[kr]:
                fits = False
        f0 += d
    out[ofit] = 1.0 if fits else 0.0
    return 0 if fits else 1


def signatures() -> dict[str, tuple[object, tuple[object, ...]]]:
    """The kernel of this module and its one signature: read-only inputs, a C output."""
    from numba import types

    f8 = types.float64

    def ro(nd: int) -> object:
        return types.Array(f8, nd, "A", readonly=True)

    sig = (
        ro(2), ro(2), ro(1), ro(1), ro(2), ro(1), ro(1), ro(1), ro(2), ro(1), ro(1), ro(1),
        ro(1), ro(1), ro(1), ro(3), ro(2), ro(1), ro(1), types.Array(f8, 1, "C"),
    )  # fmt: skip
    return {"floating_chain": (floating_chain, sig)}
