"""Compiled kernel of the six-axis contact-force estimator's tick (numba).

:meth:`wbc.force_control.wrench_estimation.ContactForceEstimator.update` is a few hundred
floating-point operations on matrices of at most 15 × 10; from Python its cost is the number of
calls, not the arithmetic. :func:`wrench_update` does the whole tick in one compiled call: the
whitened wrench rows and the pseudo-measurements, the Kalman step of the deflection parameters θ,
the least squares of the forces (Householder QR, then R⁻¹) and the per-contact outputs. The
Python method of the estimator stays the reference (``WBC_COMPILED=0``); the tests check that
both agree.

The rank-deficient fit — the wrench rows of two contacts alone, rank 3k − 1 — is done without
an SVD: the direction the wrench cannot see is known, N = [d; −d] / (√2 |d|) with d = p₁ − p₂
(the internal force along the line through the tips), so A⁺r and H⁺ = (AᵀA)⁺ come from the QR of
A with the row Nᵀ appended: (AᵀA + NNᵀ)⁻¹ = H⁺ + NNᵀ. Any other rank-deficient case returns
:data:`NEEDS_REFERENCE_FIT` and the caller runs the reference fit (an SVD) before the rest.

Buffers are flat float64 arrays laid out by :func:`layout` (``par``: constants, ``inp``: one
tick's inputs, ``state``: θ, P and the filtered friction, ``out``: the estimate).
"""

from __future__ import annotations

import math

import numpy as np

from wbc.kernels import cholesky, jit

__all__ = ["NEEDS_REFERENCE_FIT", "NON_FINITE", "OK", "UNDETERMINED", "layout", "wrench_update"]

#: return codes of :func:`wrench_update`
OK = 0
NON_FINITE = 1  #: the input is not finite (nothing was changed)
UNDETERMINED = 2  #: the wrench and the priors leave a contact force undetermined
NEEDS_REFERENCE_FIT = 3  #: θ's fit needs the reference path's SVD (P has had its walk, no more)

#: smallest per-axis noise variance (wrench_estimation._VARIANCE_FLOOR)
_VARIANCE_FLOOR = 1e-6

#: singular values above this fraction of the largest count as determined (wrench_estimation)
_SEEN = 1e-9

#: par: k, model_std, slip_speed, slip_std, q (θ's walk per tick), friction low-pass α, k̂ (k)
PAR_K, PAR_MODEL_STD, PAR_SLIP_SPEED, PAR_SLIP_STD, PAR_Q, PAR_ALPHA, PAR_K_HAT = range(7)


def layout(k: int) -> dict[str, tuple[int, int]]:
    """Offsets (start, stop) of the blocks of ``inp``, ``state`` and ``out`` for k contacts.

    inp: wrench (6) [N, N·m] in sensor axes, its variances (6), R_world_sensor (9, row-major),
    origin (3) [m], points (3k) [m], normals (3k), gaps (k) [m], gap rates (k) [m/s], velocities
    (3k) [m/s], has_velocities (1: 1.0 when given). state: θ (2k), P (4k², row-major), friction
    (3k) [N], started (1: 1.0 once the friction filter holds a value). out: forces (3k) [N],
    covariance (9k²) [N²], normal (k) [N], normal variance (k) [N²], tangential (3k) [N], friction
    (3k) [N] (the filter's new value). All in world axes but the wrench.
    """
    blocks = {
        "inp": (
            ("wrench", 6),
            ("variances", 6),
            ("R", 9),
            ("origin", 3),
            ("points", 3 * k),
            ("normals", 3 * k),
            ("gaps", k),
            ("rates", k),
            ("velocities", 3 * k),
            ("has_velocities", 1),
        ),
        "state": (("theta", 2 * k), ("P", 4 * k * k), ("friction", 3 * k), ("started", 1)),
        "out": (
            ("forces", 3 * k),
            ("covariance", 9 * k * k),
            ("normal", k),
            ("normal_variance", k),
            ("tangential", 3 * k),
            ("friction", 3 * k),
        ),
    }
    out: dict[str, tuple[int, int]] = {}
    for group, sizes in blocks.items():
        at = 0
        for name, n in sizes:
            out[f"{group}.{name}"] = (at, at + n)
            at += n
        out[f"{group}.size"] = (0, at)
    return out


@jit
def _householder_qr(A, m, nc, nx):
    """A[:m, :nc] ← its QR (R in the upper triangle of the first nx columns; Qᵀ applied to all).

    LAPACK's dlarfg convention (β = −sign(α) ‖x‖): R and Qᵀr match dgeqrf's up to rounding.
    """
    for j in range(min(nx, m)):
        alpha = A[j, j]
        xn = 0.0
        for i in range(j + 1, m):
            xn += A[i, j] * A[i, j]
        if xn == 0.0:
            continue  # H = I (τ = 0)
        norm = math.sqrt(alpha * alpha + xn)
        beta = -norm if alpha >= 0.0 else norm
        tau = (beta - alpha) / beta
        scale = 1.0 / (alpha - beta)
        for i in range(j + 1, m):
            A[i, j] *= scale
        A[j, j] = beta
        for c in range(j + 1, nc):
            w = A[j, c]
            for i in range(j + 1, m):
                w += A[i, j] * A[i, c]
            w *= tau
            A[j, c] -= w
            for i in range(j + 1, m):
                A[i, c] -= w * A[i, j]


@jit
def _upper_inverse(A, n, Ri):
    """Ri ← R⁻¹ for the upper triangle R of A[:n, :n] (strictly lower part of Ri zero)."""
    for j in range(n):
        for i in range(j + 1, n):
            Ri[i, j] = 0.0
        Ri[j, j] = 1.0 / A[j, j]
        for i in range(j - 1, -1, -1):
            s = 0.0
            for p in range(i + 1, j + 1):
                s += A[i, p] * Ri[p, j]
            Ri[i, j] = -s / A[i, i]


@jit
def _frobenius_bound_ok(A, Ri, n):
    """σ_min > 10 _SEEN σ_max certainly (‖R‖_F ‖R⁻¹‖_F bound, as ``_full_rank``)."""
    a = 0.0
    b = 0.0
    for i in range(n):
        for j in range(i, n):
            a += A[i, j] * A[i, j]
            b += Ri[i, j] * Ri[i, j]
    fr = a * b
    return fr * (10.0 * _SEEN) ** 2 < 1.0


@jit
def _kalman_one(theta, P, u, Sx, SHS, phi, pressed, npressed, k, ms2):
    """θ's Kalman step on one combination uᵀf of the normal forces (``_fit_one``)."""
    m = 2 * k
    y = 0.0
    for i in range(k):
        y += u[i] * Sx[i]
    r_m = 0.0
    for i in range(k):
        s = 0.0
        for j in range(k):
            s += SHS[i, j] * u[j]
        r_m += u[i] * s
    uu = 0.0
    for i in range(k):
        uu += u[i] * u[i]
    r_m += ms2 * uu
    h = np.zeros(m)
    for t in range(npressed):
        i = pressed[t]
        h[2 * i] = u[i] * phi[t, 0]
        h[2 * i + 1] = u[i] * phi[t, 1]
    pht = np.zeros(m)
    for r in range(m):
        s = 0.0
        for c in range(m):
            s += P[r * m + c] * h[c]
        pht[r] = s
    g = r_m
    for r in range(m):
        g += h[r] * pht[r]
    innovation = y
    for r in range(m):
        innovation -= h[r] * theta[r]
    hP = np.zeros(m)
    for c in range(m):
        s = 0.0
        for r in range(m):
            s += h[r] * P[r * m + c]
        hP[c] = s
    for r in range(m):
        theta[r] += pht[r] / g * innovation
    new = np.empty((m, m))
    for r in range(m):
        for c in range(m):
            new[r, c] = P[r * m + c] - pht[r] / g * hP[c]
    for r in range(m):
        for c in range(m):
            P[r * m + c] = 0.5 * (new[r, c] + new[c, r])


@jit
def _kalman_all(theta, P, Sx, SHS, phi, pressed, npressed, k, ms2):
    """θ's Kalman step on all k normal forces (the full-rank fit of ``_fit`` for k > 1)."""
    m = 2 * k
    Hm = np.zeros((k, m))
    for t in range(npressed):
        i = pressed[t]
        Hm[i, 2 * i] = phi[t, 0]
        Hm[i, 2 * i + 1] = phi[t, 1]
    PHt = np.zeros((m, k))  # P Hmᵀ
    for r in range(m):
        for c in range(k):
            s = 0.0
            for p in range(m):
                s += P[r * m + p] * Hm[c, p]
            PHt[r, c] = s
    G = np.empty((k, k))  # Hm P Hmᵀ + S H Sᵀ + ms2 I (symmetric positive definite)
    for r in range(k):
        for c in range(k):
            s = 0.0
            for p in range(m):
                s += Hm[r, p] * PHt[p, c]
            G[r, c] = s + SHS[r, c] + (ms2 if r == c else 0.0)
    L = np.zeros((k, k))  # Cholesky of G
    if not cholesky(G, L):  # only non-finite inputs: θ and P stay as they were
        return
    K = np.empty((m, k))  # K = P Hmᵀ G⁻¹: each row solves G Kᵣᵀ = (P Hmᵀ)ᵣᵀ
    z = np.empty(k)
    for r in range(m):
        for i in range(k):
            t = PHt[r, i]
            for p in range(i):
                t -= L[i, p] * z[p]
            z[i] = t / L[i, i]
        for i in range(k - 1, -1, -1):
            t = z[i]
            for p in range(i + 1, k):
                t -= L[p, i] * z[p]
            z[i] = t / L[i, i]
        for i in range(k):
            K[r, i] = z[i]
    e = np.empty(k)  # innovation y − Hm θ
    for i in range(k):
        s = 0.0
        for p in range(m):
            s += Hm[i, p] * theta[p]
        e[i] = Sx[i] - s
    HP = np.empty((k, m))
    for i in range(k):
        for c in range(m):
            s = 0.0
            for p in range(m):
                s += Hm[i, p] * P[p * m + c]
            HP[i, c] = s
    for r in range(m):
        s = 0.0
        for i in range(k):
            s += K[r, i] * e[i]
        theta[r] += s
    new = np.empty((m, m))
    for r in range(m):
        for c in range(m):
            s = 0.0
            for i in range(k):
                s += K[r, i] * HP[i, c]
            new[r, c] = P[r * m + c] - s
    for r in range(m):
        for c in range(m):
            P[r * m + c] = 0.5 * (new[r, c] + new[c, r])


@jit
def _rows(par, inp, A, k):
    """The whitened wrench rows and the model-free pseudo-measurements [A r] into A; their count.

    Also returns the pressed contacts (their indices) and how many there are.
    """
    nx = 3 * k
    nc = nx + 1
    o_var, o_R, o_o, o_p = 6, 12, 21, 24
    o_n = o_p + 3 * k
    o_g = o_n + 3 * k
    o_v = o_g + 2 * k
    has_vel = inp[o_v + 3 * k] != 0.0
    for r in range(A.shape[0]):
        for c in range(nc):
            A[r, c] = 0.0
    for ax in range(3):
        sf = 1.0 / math.sqrt(max(inp[o_var + ax], _VARIANCE_FLOOR))
        sm = 1.0 / math.sqrt(max(inp[o_var + 3 + ax], _VARIANCE_FLOOR))
        r0 = inp[o_R + ax]  # column ax of R: row ax of Rᵀ
        r1 = inp[o_R + 3 + ax]
        r2 = inp[o_R + 6 + ax]
        for i in range(k):
            A[ax, 3 * i] = r0 * sf
            A[ax, 3 * i + 1] = r1 * sf
            A[ax, 3 * i + 2] = r2 * sf
            x = inp[o_p + 3 * i] - inp[o_o]
            y = inp[o_p + 3 * i + 1] - inp[o_o + 1]
            z = inp[o_p + 3 * i + 2] - inp[o_o + 2]
            A[3 + ax, 3 * i] = (r1 * z - r2 * y) * sm
            A[3 + ax, 3 * i + 1] = (r2 * x - r0 * z) * sm
            A[3 + ax, 3 * i + 2] = (r0 * y - r1 * x) * sm
        A[ax, nx] = inp[ax] * sf
        A[3 + ax, nx] = inp[3 + ax] * sm
    m = 6
    w_off = 1.0 / par[PAR_MODEL_STD]
    pressed = np.empty(k, dtype=np.int64)
    npressed = 0
    for i in range(k):
        if inp[o_g + i] >= 0.0:
            for j in range(3):
                A[m, 3 * i + j] = w_off
                m += 1
        else:
            pressed[npressed] = i
            npressed += 1
    if has_vel:
        for t in range(npressed):
            i = pressed[t]
            n0, n1, n2 = inp[o_n + 3 * i], inp[o_n + 3 * i + 1], inp[o_n + 3 * i + 2]
            v0, v1, v2 = inp[o_v + 3 * i], inp[o_v + 3 * i + 1], inp[o_v + 3 * i + 2]
            vn = n0 * v0 + n1 * v1 + n2 * v2
            t0, t1, t2 = v0 - vn * n0, v1 - vn * n1, v2 - vn * n2
            speed = math.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
            if speed > par[PAR_SLIP_SPEED]:
                s = 1.0 / (speed * par[PAR_SLIP_STD])
                A[m, 3 * i] = (n1 * t2 - n2 * t1) * s
                A[m, 3 * i + 1] = (n2 * t0 - n0 * t2) * s
                A[m, 3 * i + 2] = (n0 * t1 - n1 * t0) * s
                m += 1
    return m, pressed, npressed


@jit
def _fit(par, inp, state, A, m, pressed, npressed, phi, k):
    """θ's Kalman step on the normal forces the rows [A r] (m rows) determine.

    Returns False when the reference fit (SVD) must do it instead.
    """
    nx = 3 * k
    nc = nx + 1
    o_n = 24 + 3 * k
    ms2 = par[PAR_MODEL_STD] ** 2
    theta = state[: 2 * k]
    P = state[2 * k : 2 * k + 4 * k * k]
    if m < nx:
        return False
    wrench_only = k > 1 and m == 6
    if wrench_only and k != 2:
        return False
    B = np.empty((m + 1, nc))
    for r in range(m):
        for c in range(nc):
            B[r, c] = A[r, c]
    mb = m
    N = np.zeros(nx)
    if wrench_only:  # rank 5: append the row along the one direction nothing determines
        o_p = 24
        d0 = inp[o_p] - inp[o_p + 3]
        d1 = inp[o_p + 1] - inp[o_p + 4]
        d2 = inp[o_p + 2] - inp[o_p + 5]
        dn = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        if not dn > 0.0:
            return False
        s = 1.0 / (math.sqrt(2.0) * dn)
        N[0], N[1], N[2] = d0 * s, d1 * s, d2 * s
        N[3], N[4], N[5] = -d0 * s, -d1 * s, -d2 * s
        for c in range(nx):
            B[m, c] = N[c]
        B[m, nx] = 0.0
        mb = m + 1
    _householder_qr(B, mb, nc, nx)
    for j in range(nx):
        if B[j, j] == 0.0:
            return False
    Ri = np.empty((nx, nx))
    _upper_inverse(B, nx, Ri)
    if not _frobenius_bound_ok(B, Ri, nx):
        return False
    # S R⁻¹ (S: the normal-force selection f = S x), S x_s and S H Sᵀ
    SR = np.zeros((k, nx))
    for i in range(k):
        n0, n1, n2 = inp[o_n + 3 * i], inp[o_n + 3 * i + 1], inp[o_n + 3 * i + 2]
        for c in range(nx):
            SR[i, c] = n0 * Ri[3 * i, c] + n1 * Ri[3 * i + 1, c] + n2 * Ri[3 * i + 2, c]
    Sx = np.empty(k)
    for i in range(k):
        s = 0.0
        for c in range(nx):
            s += SR[i, c] * B[c, nx]
        Sx[i] = s
    SHS = np.empty((k, k))
    for i in range(k):
        for j in range(k):
            s = 0.0
            for c in range(nx):
                s += SR[i, c] * SR[j, c]
            SHS[i, j] = s
    u = np.empty(k)
    if wrench_only:
        # H⁺ = (AᵀA + NNᵀ)⁻¹ − NNᵀ; the normal forces along N, S N, fix one combination
        sn0 = inp[o_n] * N[0] + inp[o_n + 1] * N[1] + inp[o_n + 2] * N[2]
        sn1 = inp[o_n + 3] * N[3] + inp[o_n + 4] * N[4] + inp[o_n + 5] * N[5]
        SHS[0, 0] -= sn0 * sn0
        SHS[0, 1] -= sn0 * sn1
        SHS[1, 0] -= sn1 * sn0
        SHS[1, 1] -= sn1 * sn1
        norm = math.hypot(sn0, sn1)
        if norm > 0.0:
            u[0], u[1] = -sn1 / norm, sn0 / norm
            _kalman_one(theta, P, u, Sx, SHS, phi, pressed, npressed, k, ms2)
        else:
            _kalman_all(theta, P, Sx, SHS, phi, pressed, npressed, k, ms2)
    elif k == 1:
        u[0] = 1.0
        _kalman_one(theta, P, u, Sx, SHS, phi, pressed, npressed, k, ms2)
    else:
        _kalman_all(theta, P, Sx, SHS, phi, pressed, npressed, k, ms2)
    return True


@jit
def wrench_update(par, inp, state, out, mode):
    """One tick of the contact-force estimator (:meth:`ContactForceEstimator.update`).

    Args:
        par: the estimator's constants (``PAR_*`` offsets).
        inp: this tick's inputs (:func:`layout`, ``inp.*``).
        state: θ, P and the friction filter (``state.*``), updated in place.
        out: the estimate (``out.*``), written.
        mode: 0 the whole tick; 1 the tick after the reference fit has run (no walk, no fit).

    Returns:
        OK, NON_FINITE, UNDETERMINED or NEEDS_REFERENCE_FIT (then θ and P have had their walk
        only: the caller runs the reference fit and calls again with mode 1).
    """
    k = int(par[PAR_K])
    nx = 3 * k
    nc = nx + 1
    o_g = 24 + 6 * k
    o_n = 24 + 3 * k
    if mode == 0:
        s = 0.0
        for i in range(12):
            s += inp[i]
        for i in range(2 * k):
            s += inp[o_g + i]
        if not math.isfinite(s):
            return NON_FINITE
    A = np.empty((6 + 3 * k + 1, nc))
    m, pressed, npressed = _rows(par, inp, A, k)
    phi = np.empty((k, 2))
    fitted = False
    for t in range(npressed):
        i = pressed[t]
        phi[t, 0] = par[PAR_K_HAT + i] * inp[o_g + i]
        phi[t, 1] = par[PAR_K_HAT + i] * inp[o_g + k + i]
        if phi[t, 0] != 0.0 or phi[t, 1] != 0.0:
            fitted = True
    theta = state[: 2 * k]
    P = state[2 * k : 2 * k + 4 * k * k]
    if mode == 0:
        for i in range(2 * k):
            P[i * 2 * k + i] += par[PAR_Q]
        if fitted and not _fit(par, inp, state, A, m, pressed, npressed, phi, k):
            return NEEDS_REFERENCE_FIT
    # the deflection model as a pseudo-measurement, then the joint least squares
    ms2 = par[PAR_MODEL_STD] ** 2
    mk = 2 * k
    for t in range(npressed):
        i = pressed[t]
        a, b = phi[t, 0], phi[t, 1]
        model = a * theta[2 * i] + b * theta[2 * i + 1]
        model_var = a * (a * P[2 * i * mk + 2 * i] + b * P[2 * i * mk + 2 * i + 1])
        model_var += b * (a * P[(2 * i + 1) * mk + 2 * i] + b * P[(2 * i + 1) * mk + 2 * i + 1])
        model_var += ms2
        scale = 1.0 / math.sqrt(model_var)
        A[m, 3 * i] = inp[o_n + 3 * i] * scale
        A[m, 3 * i + 1] = inp[o_n + 3 * i + 1] * scale
        A[m, 3 * i + 2] = inp[o_n + 3 * i + 2] * scale
        A[m, nx] = model * scale
        m += 1
    if m < nx:
        return UNDETERMINED
    _householder_qr(A, m, nc, nx)
    dmax = 0.0
    dmin = math.inf
    for j in range(nx):
        d = abs(A[j, j])
        dmax = max(dmax, d)
        dmin = min(dmin, d)
    if not dmin > 1e-12 * max(dmax, 1e-300):
        return UNDETERMINED
    Ri = np.empty((nx, nx))
    _upper_inverse(A, nx, Ri)
    o_cov = nx
    for i in range(nx):
        s = 0.0
        for c in range(i, nx):
            s += Ri[i, c] * A[c, nx]
        out[i] = s
        for j in range(nx):
            s = 0.0
            for c in range(max(i, j), nx):
                s += Ri[i, c] * Ri[j, c]
            out[o_cov + i * nx + j] = s
    o_f = o_cov + nx * nx
    o_nv = o_f + k
    o_t = o_nv + k
    o_fr = 2 * k + 4 * k * k
    started = state[o_fr + 3 * k] != 0.0
    alpha = par[PAR_ALPHA]
    for i in range(k):
        n0, n1, n2 = inp[o_n + 3 * i], inp[o_n + 3 * i + 1], inp[o_n + 3 * i + 2]
        f0, f1, f2 = out[3 * i], out[3 * i + 1], out[3 * i + 2]
        f = n0 * f0 + n1 * f1 + n2 * f2
        c = o_cov + 3 * i * nx + 3 * i
        nv = n0 * (n0 * out[c] + n1 * out[c + 1] + n2 * out[c + 2])
        nv += n1 * (n0 * out[c + nx] + n1 * out[c + nx + 1] + n2 * out[c + nx + 2])
        nv += n2 * (n0 * out[c + 2 * nx] + n1 * out[c + 2 * nx + 1] + n2 * out[c + 2 * nx + 2])
        out[o_f + i] = f
        out[o_nv + i] = nv
        t0, t1, t2 = f0 - f * n0, f1 - f * n1, f2 - f * n2
        out[o_t + 3 * i], out[o_t + 3 * i + 1], out[o_t + 3 * i + 2] = t0, t1, t2
        j = o_fr + 3 * i
        if started:
            state[j] += alpha * (t0 - state[j])
            state[j + 1] += alpha * (t1 - state[j + 1])
            state[j + 2] += alpha * (t2 - state[j + 2])
        else:
            state[j], state[j + 1], state[j + 2] = t0, t1, t2
        out[o_t + 3 * k + 3 * i] = state[j]
        out[o_t + 3 * k + 3 * i + 1] = state[j + 1]
        out[o_t + 3 * k + 3 * i + 2] = state[j + 2]
    state[o_fr + 3 * k] = 1.0
    return OK


@jit
def friction_torque(J, masks, inp, out, tau):
    """Add the joint torques of the filtered friction: Σ_i mask_i ⊙ J_worldᵀ [f_i; p_i × f_i].

    Args:
        J: world joint Jacobian (6, nv) (the snapshot's, at the world origin).
        masks: each contact's body support (k, nv), 1 on the joints that move it.
        inp: the estimator's input buffer of the tick (its points, world [m]).
        out: the estimator's output buffer of the tick (its friction, world [N]).
        tau: (nv,), added to.
    """
    k = masks.shape[0]
    nv = J.shape[1]
    o_p = 24
    o_fr = 3 * k + 9 * k * k + 2 * k + 3 * k
    w = np.empty(6)
    for i in range(k):
        x, y, z = inp[o_p + 3 * i], inp[o_p + 3 * i + 1], inp[o_p + 3 * i + 2]
        f0, f1, f2 = out[o_fr + 3 * i], out[o_fr + 3 * i + 1], out[o_fr + 3 * i + 2]
        w[0], w[1], w[2] = f0, f1, f2
        w[3], w[4], w[5] = y * f2 - z * f1, z * f0 - x * f2, x * f1 - y * f0
        for c in range(nv):
            if masks[i, c] != 0.0:
                s = 0.0
                for a in range(6):
                    s += J[a, c] * w[a]
                tau[c] += masks[i, c] * s


# --------------------------------------------------------------------------- deflection fusion
#: fusion par: k̂_s, θ's walk q, the offset walk q, reading range, window, noise floor, initial
#: variance, contact offset std, supplied noise (1.0: ``noise_source: estimate``), n = 2 + mates
(
    FP_K_S,
    FP_Q,
    FP_GAIN_Q,
    FP_RANGE,
    FP_WINDOW,
    FP_FLOOR,
    FP_INITIAL,
    FP_OFFSET_STD,
    FP_SUPPLIED,
    FP_N,
) = range(10)

#: fusion state scalars (then θ (n), P (n², row-major), L[h] (n), h − L[h] (n), the window (w))
(
    FS_STARTED,
    FS_OFFSET,
    FS_Y_LOW,
    FS_FUSED,
    FS_STALE,
    FS_R,
    FS_GAIN_VAR,
    FS_REJECTED,
    FS_REJECTED_COUNT,
    FS_CAL_N,
    FS_CAL_YH,
    FS_CAL_HH,
    FS_CAL_H,
    FS_NOISE_N,
    FS_NOISE_I,
    FS_NOISE_ANCHOR,
    FS_NOISE_S1,
    FS_NOISE_S2,
    FS_NOISE_SINCE,
    FS_NOISE_VAR,
    FS_OUTPUT_VAR,
) = range(21)
FS_SCALARS = 21

#: fusion_update's return codes besides OK
FUSION_BAD_MODEL = 1  #: non-finite model input (nothing changed)
FUSION_BAD_SAMPLE = 2  #: non-finite residual for the noise window


def fusion_layout(n: int, window: int) -> dict[str, tuple[int, int]]:
    """Offsets (start, stop) of the array blocks of the fusion state (after the scalars)."""
    out: dict[str, tuple[int, int]] = {}
    at = FS_SCALARS
    for name, size in (("theta", n), ("P", n * n), ("h_low", n), ("h_rel", n), ("buf", window)):
        out[name] = (at, at + size)
        at += size
    out["size"] = (0, at)
    return out


@jit
def _window_update(par, s, o_buf, x):
    """WindowedVariance.update on the fusion state's window; returns the variance (NaN: bad)."""
    if not math.isfinite(x):
        return math.nan
    w = int(par[FP_WINDOW])
    n = int(s[FS_NOISE_N])
    i = int(s[FS_NOISE_I])
    if n == 0:
        s[FS_NOISE_ANCHOR] = x
    anchor = s[FS_NOISE_ANCHOR]
    d = x - anchor
    if n >= w:
        old = s[o_buf + i] - anchor
        s[FS_NOISE_S1] -= old
        s[FS_NOISE_S2] -= old * old
    else:
        n += 1
        s[FS_NOISE_N] = n
    s[o_buf + i] = x
    s[FS_NOISE_I] = (i + 1) % w
    s[FS_NOISE_S1] += d
    s[FS_NOISE_S2] += d * d
    s[FS_NOISE_SINCE] += 1.0
    if n >= w:
        if s[FS_NOISE_SINCE] >= w:  # re-anchor on the exact sums
            total = 0.0
            for j in range(w):
                total += s[o_buf + j]
            mean = total / w
            s1 = 0.0
            s2 = 0.0
            for j in range(w):
                dev = s[o_buf + j] - mean
                s1 += dev
                s2 += dev * dev
            s[FS_NOISE_ANCHOR] = mean
            s[FS_NOISE_S1] = s1
            s[FS_NOISE_S2] = s2
            s[FS_NOISE_SINCE] = 0.0
        s1 = s[FS_NOISE_S1]
        var = (s[FS_NOISE_S2] - s1 * s1 / w) / (w - 1)
        s[FS_NOISE_VAR] = max(par[FP_FLOOR], var)
    return s[FS_NOISE_VAR]


@jit
def fusion_update(par, inp, s):
    """One tick of :meth:`wbc.force_control.fusion.DeflectionFusion.update` on its flat state.

    Args:
        par: the fusion's constants (``FP_*``).
        inp: f_measured [N], gap [m], gap rate [m/s], the stated variance [N²] (NaN: none),
            then one friction regressor per mate [N].
        s: the state (``FS_*`` scalars, then :func:`fusion_layout`'s blocks), updated in place;
            the fused reading is ``s[FS_FUSED]`` (NaN before a first accepted reading), its
            variance ``s[FS_OUTPUT_VAR]``.

    Returns:
        OK, FUSION_BAD_MODEL or FUSION_BAD_SAMPLE.
    """
    n = int(par[FP_N])
    w = int(par[FP_WINDOW])
    o_th = FS_SCALARS
    o_P = o_th + n
    o_hl = o_P + n * n
    o_hr = o_hl + n
    o_buf = o_hr + n
    f = inp[0]
    gap = inp[1]
    rate = inp[2]
    variance = inp[3]
    pressed = gap < 0.0
    h = np.empty(n)
    h[0] = par[FP_K_S] * gap if pressed else 0.0
    h[1] = par[FP_K_S] * rate if pressed else 0.0
    for j in range(2, n):
        h[j] = inp[2 + j]
    ok = math.isfinite(gap) and math.isfinite(rate)
    for j in range(n):
        ok = ok and math.isfinite(h[j])
    if not ok:
        return FUSION_BAD_MODEL
    rejected = not (math.isfinite(f) and abs(f) <= par[FP_RANGE])
    s[FS_REJECTED] = 1.0 if rejected else 0.0
    if rejected:  # dropout or spike: the model alone, the fit untouched
        s[FS_REJECTED_COUNT] += 1.0
        if s[FS_STARTED] == 0.0:
            return OK  # nothing known yet (the caller returns NaN)
        s[FS_STALE] += 1.0
        fused = s[FS_OFFSET]
        for j in range(n):
            s[o_hr + j] = h[j] - s[o_hl + j]
            fused += s[o_th + j] * h[j]
        s[FS_FUSED] = fused
        _output_variance(par, s, n)
        return OK
    if s[FS_STARTED] == 0.0:  # the filters start on the first sample
        s[FS_Y_LOW] = f
        for j in range(n):
            s[o_hl + j] = h[j]
        s[FS_STARTED] = 1.0
    y_high = f - s[FS_Y_LOW]
    h_high = np.empty(n)
    for j in range(n):
        h_high[j] = h[j] - s[o_hl + j]
    model = 0.0
    for j in range(n):
        model += s[o_th + j] * h_high[j]
    residual = y_high - model
    R = _window_update(par, s, o_buf, residual)
    if math.isnan(R):
        return FUSION_BAD_SAMPLE
    if par[FP_SUPPLIED] != 0.0 and variance >= 0.0 and variance < math.inf:
        full = s[FS_NOISE_N] >= w
        R = max(variance, par[FP_FLOOR] if full else par[FP_INITIAL])
    s[FS_R] = R
    s[FS_STALE] = 0.0
    calibrating = s[FS_CAL_N] < w
    h_fit = h_high.copy()
    if calibrating:  # first contact: α through the origin; the Kalman step leaves it alone
        s[FS_CAL_N] += 1.0
        s[FS_CAL_YH] += f * h[0]
        s[FS_CAL_HH] += h[0] * h[0]
        s[FS_CAL_H] += h[0]
        h_fit[0] = 0.0
    q = par[FP_Q]
    for i in range(n):
        s[o_P + i * n + i] += q
    Ph = np.empty(n)
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += s[o_P + i * n + j] * h_fit[j]
        Ph[i] = acc
    S = 0.0
    for j in range(n):
        S += h_fit[j] * Ph[j]
    inv_S = 1.0 / (S + R)
    for i in range(n):
        Ki = Ph[i] * inv_S
        s[o_th + i] += Ki * residual
        neg = -Ki
        for j in range(n):
            s[o_P + i * n + j] += neg * Ph[j]
    if calibrating and s[FS_CAL_N] == w and s[FS_CAL_HH] > 0.0:
        mean_h = abs(s[FS_CAL_H]) / s[FS_CAL_N]
        var = (par[FP_OFFSET_STD] ** 2 + R / s[FS_CAL_N]) / mean_h**2
        if var < s[o_P]:
            s[o_th] = s[FS_CAL_YH] / s[FS_CAL_HH]
            s[o_P] = var
            for j in range(1, n):
                s[o_P + j] = 0.0
            for i in range(1, n):
                s[o_P + i * n] = 0.0
    # the low-pass half: the Kalman gain of a random-walk offset (RandomWalkGain)
    gv = s[FS_GAIN_VAR]
    if math.isinf(gv):
        s[FS_GAIN_VAR] = R
        low = 1.0
    else:
        var = gv + par[FP_GAIN_Q]
        low = var / (var + R)
        s[FS_GAIN_VAR] = var * (1.0 - low)
    s[FS_Y_LOW] += low * y_high
    for j in range(n):
        s[o_hl + j] += low * h_high[j]
    offset = s[FS_Y_LOW]
    for j in range(n):
        offset -= s[o_th + j] * s[o_hl + j]
    s[FS_OFFSET] = offset
    fused = offset
    for j in range(n):
        s[o_hr + j] = h[j] - s[o_hl + j]
        fused += s[o_th + j] * h[j]
    s[FS_FUSED] = fused
    _output_variance(par, s, n)
    return OK


@jit
def _output_variance(par, s, n):
    """P_b + (h − L[h])ᵀ P_θ (h − L[h]) into ``s[FS_OUTPUT_VAR]`` (DeflectionFusion)."""
    o_P = FS_SCALARS + n
    o_hr = o_P + n * n + n
    spread = 0.0
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += s[o_P + i * n + j] * s[o_hr + j]
        spread += s[o_hr + i] * acc
    s[FS_OUTPUT_VAR] = s[FS_GAIN_VAR] + s[FS_STALE] * par[FP_GAIN_Q] + spread


def signatures() -> dict[str, tuple[object, tuple[object, ...]]]:
    """The kernel of this module and its one signature."""
    from numba import types

    f8 = types.float64
    ro = types.Array(f8, 1, "C", readonly=True)
    rw = types.Array(f8, 1, "C")
    return {
        "wrench_update": (wrench_update, (ro, ro, rw, rw, types.int64)),
        "fusion_update": (fusion_update, (ro, ro, rw)),
        "friction_torque": (
            friction_torque,
            (
                types.Array(f8, 2, "A", readonly=True),
                types.Array(f8, 2, "C", readonly=True),
                ro,
                ro,
                rw,
            ),
        ),
    }
