"""Compiled kernels of the fixed-base hot path (numba), with their plain-numpy references.

Each tick of a fixed-base controller is a few hundred floating-point operations on matrices of a
handful of rows; from Python every numpy call costs more than its arithmetic
(docs/performance.md §2.5). The kernels here do the snapshot copy, the stacking of contact rows
and the analytic eqs. (6)–(25) in one compiled call each:

- :func:`snapshot` — the state check and the copy of one tick's pinocchio results (A, b, g, J,
  J̇, body velocities and accelerations) into the buffer a :class:`wbc.model.Kinematics` owns;
- :func:`contact_rows` — rows ``nᵀ J_p`` and ``n_mᵀ J_ω`` of every contact, their drift J̇q̇ and
  velocity, from the snapshot's world joint Jacobians (eqs. 1–2);
- :func:`analytic_fixed` — the rank test of both levels (a Cholesky factorisation of Λ⁻¹ shifted
  by the policy's σ² bound: it succeeds exactly when every direction is well conditioned) and,
  when it passes, eqs. (6)–(25), q̈ and both levels' residuals. When it fails the caller takes the
  numpy path of :func:`wbc.controllers.analytic.resolve_priorities`, which applies the policy.

Kernels compile on first use and are cached on disk (``cache=True``): the first process that
compiles them prints one line saying so and how long it took; later processes load them.
``WBC_COMPILED=0`` in the environment (or :func:`set_compiled`) selects the plain-numpy path
everywhere; the tests check that both give the same torques.
"""

from __future__ import annotations

import math
import os
import sys
import time

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

try:  # numba is a dependency; without it (a broken install) the numpy path still works
    from numba import njit
except ImportError:  # pragma: no cover
    njit = None

_enabled = njit is not None and os.environ.get("WBC_COMPILED", "1") not in ("0", "false", "no")
_warm = False


def compiled() -> bool:
    """Whether the compiled kernels are used (numba importable and not switched off)."""
    return _enabled


def set_compiled(on: bool) -> None:
    """Use the compiled kernels (True) or the plain-numpy reference path (False) from now on."""
    global _enabled
    if on and njit is None:  # pragma: no cover
        raise RuntimeError("numba is not installed: only the numpy path is available")
    _enabled = bool(on)


def _jit(fn):
    if njit is None:  # pragma: no cover
        return fn
    return njit(cache=True, nogil=True)(fn)


# --------------------------------------------------------------------------- small linear algebra
@_jit
def _cholesky(S, L, shift):
    """Lower Cholesky factor of ``S − shift·I`` into L; False if it is not positive definite."""
    n = S.shape[0]
    for j in range(n):
        s = S[j, j] - shift
        for p in range(j):
            s -= L[j, p] * L[j, p]
        if not (s > 0.0):
            return False
        d = math.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, n):
            t = S[i, j]
            for p in range(j):
                t -= L[i, p] * L[j, p]
            L[i, j] = t / d
        for i in range(j):
            L[i, j] = 0.0
    return True


@_jit
def _forward(L, B):
    """B ← L⁻¹ B in place (L lower triangular, B (n, c))."""
    n, c = B.shape
    for col in range(c):
        for i in range(n):
            t = B[i, col]
            for p in range(i):
                t -= L[i, p] * B[p, col]
            B[i, col] = t / L[i, i]


@_jit
def _backward(L, B):
    """B ← L⁻ᵀ B in place (L lower triangular, B (n, c))."""
    n, c = B.shape
    for col in range(c):
        for i in range(n - 1, -1, -1):
            t = B[i, col]
            for p in range(i + 1, n):
                t -= L[p, i] * B[p, col]
            B[i, col] = t / L[i, i]


@_jit
def _spd_inverse(L, out):
    """Out ← (L Lᵀ)⁻¹ from the lower Cholesky factor L."""
    n = L.shape[0]
    for i in range(n):
        for j in range(n):
            out[i, j] = 1.0 if i == j else 0.0
    _forward(L, out)
    _backward(L, out)


# --------------------------------------------------------------------------- snapshot
def snapshot_layout(nq: int, nv: int, ng: int) -> dict[str, tuple[int, int]]:
    """Offsets (start, stop) of each block of :func:`snapshot`'s output buffer."""
    sizes = (
        ("q", nq),
        ("v", nv),
        ("A", nv * nv),
        ("b", nv),
        ("g", nv),
        ("nle", nv),
        ("J", 6 * nv),
        ("dJ", 6 * nv),
        ("V", 6 * ng),
        ("Ad", 6 * ng),
    )
    out: dict[str, tuple[int, int]] = {}
    at = 0
    for name, n in sizes:
        out[name] = (at, at + n)
        at += n
    out["size"] = (0, at)
    return out


@_jit
def snapshot(q, v, M, nle, g, Jw, dJw, gmasks, q_max, v_max, out):
    """Copy one tick's pinocchio results into ``out`` (:func:`snapshot_layout`), check the state.

    A is the symmetric matrix of M's upper triangle; b = nle − g; V and Ad are the world spatial
    velocity and acceleration at q̈ = 0 of each group's body (``gmasks`` (ng, nv) its support).

    Returns:
        True when every q_i, v_i is finite with |q_i| ≤ q_max and |v_i| ≤ v_max.

    """
    nq = q.shape[0]
    nv = v.shape[0]
    ng = gmasks.shape[0]
    ok = True
    for i in range(nq):
        x = q[i]
        if not (abs(x) <= q_max):
            ok = False
        out[i] = x
    o = nq
    for i in range(nv):
        x = v[i]
        if not (abs(x) <= v_max):
            ok = False
        out[o + i] = x
    o += nv
    for i in range(nv):
        for j in range(nv):
            out[o + i * nv + j] = M[i, j] if i <= j else M[j, i]
    o += nv * nv
    for i in range(nv):
        out[o + i] = nle[i] - g[i]
        out[o + nv + i] = g[i]
        out[o + 2 * nv + i] = nle[i]
    o += 3 * nv
    for a in range(6):
        for c in range(nv):
            out[o + a * nv + c] = Jw[a, c]
            out[o + 6 * nv + a * nv + c] = dJw[a, c]
    o += 12 * nv
    for r in range(ng):
        for a in range(6):
            sv = 0.0
            sa = 0.0
            for c in range(nv):
                mv = gmasks[r, c] * v[c]
                sv += Jw[a, c] * mv
                sa += dJw[a, c] * mv
            out[o + r * 6 + a] = sv
            out[o + 6 * ng + r * 6 + a] = sa
    return ok


# --------------------------------------------------------------------------- contact rows
@_jit
def contact_rows(Jw, dJw, v, masks, R, o, params, J, drift, vel, aux):
    """Rows, drifts and velocities of stacked contacts (eqs. 1–2).

    Args:
        Jw, dJw: world joint Jacobians and their time variation, (6, nv) each.
        v: generalized velocity, (nv,).
        masks: support mask of each row's body, (m, nv).
        R, o: R_world_frame (nt, 3, 3) and p_world_frame (nt, 3) of the tracked frames.
        params: per row: kind, the row's frame index in R and o, the point in frame
            coordinates (3) and a direction (3). Kind 0: a force row ``nᵀ J_p`` (direction: the
            world normal n); kind 1: a moment row ``dᵀ J_ω`` (direction: the world axis d);
            kind 2: a point row along a link-fixed axis ``aᵀ J_p`` with ``a = R a_frame``
            (direction: a_frame), whose drift adds the turning of the axis, ``(ω × a)ᵀ ṗ``.
        J, drift, vel: outputs, (m, nv), (m,), (m,).
        aux: output, (m, 6): the world point p [m] and the world direction of each row.

    """
    m = J.shape[0]
    nv = v.shape[0]
    for r in range(m):
        # world spatial velocity (v_O, ω) and acceleration at q̈ = 0 (a_O, α) of the body
        V = np.zeros(6)
        Ad = np.zeros(6)
        for a in range(6):
            sv = 0.0
            sa = 0.0
            for c in range(nv):
                mv = masks[r, c] * v[c]
                sv += Jw[a, c] * mv
                sa += dJw[a, c] * mv
            V[a] = sv
            Ad[a] = sa
        d0, d1, d2 = params[r, 5], params[r, 6], params[r, 7]
        kind = params[r, 0]
        f = int(params[r, 1])
        if kind == 2.0:  # a link-fixed axis: a = R a_frame
            a0 = R[f, 0, 0] * d0 + R[f, 0, 1] * d1 + R[f, 0, 2] * d2
            a1 = R[f, 1, 0] * d0 + R[f, 1, 1] * d1 + R[f, 1, 2] * d2
            a2 = R[f, 2, 0] * d0 + R[f, 2, 1] * d1 + R[f, 2, 2] * d2
            d0, d1, d2 = a0, a1, a2
        if kind != 1.0:
            x, y, z = params[r, 2], params[r, 3], params[r, 4]
            p0 = o[f, 0] + R[f, 0, 0] * x + R[f, 0, 1] * y + R[f, 0, 2] * z
            p1 = o[f, 1] + R[f, 1, 0] * x + R[f, 1, 1] * y + R[f, 1, 2] * z
            p2 = o[f, 2] + R[f, 2, 0] * x + R[f, 2, 1] * y + R[f, 2, 2] * z
            # ṗ = v_O + ω × p, p̈ = a_O + α × p + ω × ṗ
            u0 = V[0] + V[4] * p2 - V[5] * p1
            u1 = V[1] + V[5] * p0 - V[3] * p2
            u2 = V[2] + V[3] * p1 - V[4] * p0
            b0 = Ad[0] + Ad[4] * p2 - Ad[5] * p1 + V[4] * u2 - V[5] * u1
            b1 = Ad[1] + Ad[5] * p0 - Ad[3] * p2 + V[5] * u0 - V[3] * u2
            b2 = Ad[2] + Ad[3] * p1 - Ad[4] * p0 + V[3] * u1 - V[4] * u0
            w0, w1, w2 = d0, d1, d2
            w3 = p1 * d2 - p2 * d1
            w4 = p2 * d0 - p0 * d2
            w5 = p0 * d1 - p1 * d0
            vel[r] = d0 * u0 + d1 * u1 + d2 * u2
            dr = d0 * b0 + d1 * b1 + d2 * b2
            if kind == 2.0:  # + (ω × a)ᵀ ṗ
                c0 = V[4] * d2 - V[5] * d1
                c1 = V[5] * d0 - V[3] * d2
                c2 = V[3] * d1 - V[4] * d0
                dr += c0 * u0 + c1 * u1 + c2 * u2
            drift[r] = dr
            aux[r, 0] = p0
            aux[r, 1] = p1
            aux[r, 2] = p2
        else:
            w0 = w1 = w2 = 0.0
            w3, w4, w5 = d0, d1, d2
            vel[r] = d0 * V[3] + d1 * V[4] + d2 * V[5]
            drift[r] = d0 * Ad[3] + d1 * Ad[4] + d2 * Ad[5]
            aux[r, 0] = aux[r, 1] = aux[r, 2] = 0.0
        aux[r, 3] = d0
        aux[r, 4] = d1
        aux[r, 5] = d2
        for c in range(nv):
            J[r, c] = masks[r, c] * (
                w0 * Jw[0, c]
                + w1 * Jw[1, c]
                + w2 * Jw[2, c]
                + w3 * Jw[3, c]
                + w4 * Jw[4, c]
                + w5 * Jw[5, c]
            )


# --------------------------------------------------------------------------- analytic eqs. 4–25
def analytic_layout(nv: int, m: int, k: int) -> dict[str, tuple[int, int]]:
    """Offsets (start, stop) of each block of :func:`analytic_fixed`'s output buffer."""
    sizes = (
        ("Gamma", nv),
        ("qdd", nv),
        ("h", nv),
        ("F_c", m),
        ("F_m", k),
        ("t_c", m),
        ("t_m", k),
        ("residuals", 2),
        ("Lambda_c", m * m),
        ("Lambda_m", k * k),
        ("Lambda_c_inv", m * m),
        ("Lambda_m_inv", k * k),
        ("Ainv_JcT", nv * m),
        ("Ainv_JmT", nv * k),
    )
    out: dict[str, tuple[int, int]] = {}
    at = 0
    for name, n in sizes:
        out[name] = (at, at + n)
        at += n
    out["size"] = (0, at)
    return out


@_jit
def analytic_fixed(
    A, bias, Jc, drift_c, fstar_c, fhat, Jm, drift_m, fstar_m, shift_c, shift_m, out
):
    """Eqs. (6)–(25) of a fixed-base robot when both levels pass the rank test.

    The rank test of a level is a Cholesky factorisation of ``Λ⁻¹ − shift·I`` (Λ⁻¹ the level's
    inverse task-space inertia, the projected one of eq. 19 for the motion level): it succeeds
    exactly when every σ² = eig(Λ⁻¹) exceeds ``shift``, i.e. when the rank policy leaves the
    level untouched. Λ_c comes from the QR factors of L⁻¹ J_cᵀ (A = L Lᵀ), the motion rows are
    projected off the contact rows' span (N_cᵀ), both as in the numpy path.

    Args:
        A: joint-space inertia, (nv, nv). bias: b + g (+ known forces), (nv,).
        Jc, drift_c, fstar_c, fhat: contact rows (m, nv), J̇_c q̇, f_c*, f̂_c (m,).
        Jm, drift_m, fstar_m: motion rows (k, nv), J̇_m q̇, f_m* (k,).
        shift_c, shift_m: σ² bounds of the rank tests.
        out: output buffer laid out by :func:`analytic_layout`.

    Returns:
        0 solved; -1 A is not positive definite; 1 the contact level, 2 the motion level failed
        its rank test (nothing else in ``out`` is meaningful then).

    """
    n = A.shape[0]
    m = Jc.shape[0]
    k = Jm.shape[0]
    L = np.zeros((n, n))
    if not _cholesky(A, L, 0.0):
        return -1
    c = m + k + 1
    Y = np.empty((n, c))
    for i in range(n):
        for j in range(m):
            Y[i, j] = Jc[j, i]
        for j in range(k):
            Y[i, m + j] = Jm[j, i]
        Y[i, m + k] = bias[i]
    _forward(L, Y)  # L⁻¹ [J_cᵀ J_mᵀ (b + g)]
    X = Y.copy()
    _backward(L, X)  # A⁻¹ [J_cᵀ J_mᵀ (b + g)]
    G = np.zeros((m + k, c))  # [J_c; J_m] A⁻¹ [J_cᵀ J_mᵀ (b + g)]
    for i in range(m + k):
        for j in range(c):
            s = 0.0
            for p in range(n):
                s += Y[p, i] * Y[p, j]
            G[i, j] = s
    o = 0
    Gamma = out[o : o + n]
    o += n
    qdd = out[o : o + n]
    o += n
    h = out[o : o + n]
    o += n
    F_c = out[o : o + m]
    o += m
    F_m = out[o : o + k]
    o += k
    t_c = out[o : o + m]
    o += m
    t_m = out[o : o + k]
    o += k
    res = out[o : o + 2]
    o += 2
    Lc = out[o : o + m * m].reshape((m, m))
    o += m * m
    Lm = out[o : o + k * k].reshape((k, k))
    o += k * k
    Lc_inv = out[o : o + m * m].reshape((m, m))
    o += m * m
    Lm_inv = out[o : o + k * k].reshape((k, k))
    o += k * k
    XJc = out[o : o + n * m].reshape((n, m))
    o += n * m
    XJm = out[o : o + n * k].reshape((n, k))

    # ---- contact level, eqs. (6)–(11)
    for i in range(m):
        for j in range(m):
            Lc_inv[i, j] = G[i, j]
    Lchk = np.zeros((m, m))
    if m and not _cholesky(Lc_inv, Lchk, shift_c):
        return 1
    # thin QR of W = L⁻¹ J_cᵀ by Gram–Schmidt with reorthogonalisation: W = Q Rq
    Q = np.empty((n, m))
    Rq = np.zeros((m, m))
    for j in range(m):
        for p in range(n):
            Q[p, j] = Y[p, j]
        for _ in range(2):
            for i in range(j):
                s = 0.0
                for p in range(n):
                    s += Q[p, i] * Q[p, j]
                Rq[i, j] += s
                for p in range(n):
                    Q[p, j] -= s * Q[p, i]
        s = 0.0
        for p in range(n):
            s += Q[p, j] * Q[p, j]
        s = math.sqrt(s)
        Rq[j, j] = s
        for p in range(n):
            Q[p, j] /= s
    # R⁻¹ (upper triangular) and Λ_c = R⁻¹ R⁻ᵀ (eq. 6)
    Ri = np.zeros((m, m))
    for j in range(m):
        Ri[j, j] = 1.0 / Rq[j, j]
        for i in range(j - 1, -1, -1):
            s = 0.0
            for p in range(i + 1, j + 1):
                s += Rq[i, p] * Ri[p, j]
            Ri[i, j] = -s / Rq[i, i]
    for i in range(m):
        for j in range(m):
            s = 0.0
            for p in range(max(i, j), m):
                s += Ri[i, p] * Ri[j, p]
            Lc[i, j] = s
    # F_c = Λ_c (f_c* − J̇_c q̇ + J_c A⁻¹ (b + g)) + f̂_c: eqs. (9)–(11)
    u = np.empty(m)
    for i in range(m):
        t_c[i] = fstar_c[i] - drift_c[i]
        u[i] = t_c[i] + G[i, m + k]
    for i in range(m):
        s = 0.0
        for j in range(m):
            s += Lc[i, j] * u[j]
        F_c[i] = s + fhat[i]
    for p in range(n):
        sh = bias[p]
        sg = 0.0
        for i in range(m):
            sh += Jc[i, p] * fhat[i]
            sg += Jc[i, p] * F_c[i]
        h[p] = sh
        Gamma[p] = sg
    for p in range(n):
        for j in range(m):
            XJc[p, j] = X[p, j]
        for j in range(k):
            XJm[p, j] = X[p, m + j]

    # ---- motion level in the null space, eqs. (19)–(25)
    if k:
        Qm = np.zeros((m, k))  # Qᵀ L⁻¹ J_mᵀ
        for i in range(m):
            for j in range(k):
                s = 0.0
                for p in range(n):
                    s += Q[p, i] * Y[p, m + j]
                Qm[i, j] = s
        Ym = np.empty((n, k))  # L⁻¹ J_mᵀ projected off the contact rows
        for p in range(n):
            for j in range(k):
                s = Y[p, m + j]
                for i in range(m):
                    s -= Q[p, i] * Qm[i, j]
                Ym[p, j] = s
        CL = np.zeros((k, m))  # (J_m A⁻¹ J_cᵀ) Λ_c = Q_mᵀ R⁻ᵀ
        for i in range(k):
            for j in range(m):
                s = 0.0
                for p in range(j, m):
                    s += Qm[p, i] * Ri[j, p]
                CL[i, j] = s
        for i in range(k):  # (19): J_m A⁻¹ N_cᵀ J_mᵀ
            for j in range(k):
                s = 0.0
                for p in range(n):
                    s += Ym[p, i] * Ym[p, j]
                Lm_inv[i, j] = s
        Lchk = np.zeros((k, k))
        if not _cholesky(Lm_inv, Lchk, shift_m):
            return 2
        _cholesky(Lm_inv, Lchk, 0.0)
        _spd_inverse(Lchk, Lm)
        e = np.empty(k)  # t_m − a0_m, a0_m = CL (t_c + J_c A⁻¹ (b + g)) − J_m A⁻¹ (b + g)
        for i in range(k):
            t_m[i] = fstar_m[i] - drift_m[i]
            s = 0.0
            for j in range(m):
                s += CL[i, j] * u[j]
            e[i] = t_m[i] - (s - G[m + i, m + k])
        for i in range(k):  # (23)
            s = 0.0
            for j in range(k):
                s += Lm[i, j] * e[j]
            F_m[i] = s
        for p in range(n):  # (25): Γ += N_cᵀ J_mᵀ F_m, N_cᵀ J_mᵀ = J_mᵀ − J_cᵀ CLᵀ
            s = 0.0
            for i in range(k):
                col = Jm[i, p]
                for j in range(m):
                    col -= Jc[j, p] * CL[i, j]
                s += col * F_m[i]
            Gamma[p] += s

    # ---- q̈ = A⁻¹ (Γ − h) and the residuals over every row
    B = np.empty((n, 1))
    for p in range(n):
        B[p, 0] = Gamma[p] - h[p]
    _forward(L, B)
    _backward(L, B)
    for p in range(n):
        qdd[p] = B[p, 0]
    s = 0.0
    for i in range(m):
        r = drift_c[i] - fstar_c[i]
        for p in range(n):
            r += Jc[i, p] * qdd[p]
        s += r * r
    res[0] = math.sqrt(s)
    s = 0.0
    for i in range(k):
        r = drift_m[i] - fstar_m[i]
        for p in range(n):
            r += Jm[i, p] * qdd[p]
        s += r * r
    res[1] = math.sqrt(s)
    return 0


def _signatures() -> dict[str, tuple[object, ...]]:
    """One signature per kernel: read-only inputs of any layout, C-contiguous outputs."""
    from numba import types

    f8 = types.float64

    def ro(nd: int) -> object:
        return types.Array(f8, nd, "A", readonly=True)

    def rw(nd: int) -> object:
        return types.Array(f8, nd, "C")

    return {
        "analytic_fixed": (
            ro(2), ro(1), ro(2), ro(1), ro(1), ro(1), ro(2), ro(1), ro(1), f8, f8, rw(1)
        ),
        "contact_rows": (
            ro(2), ro(2), ro(1), ro(2), ro(3), ro(2), ro(2), rw(2), rw(1), rw(1), rw(2)
        ),
        "snapshot": (ro(1), ro(1), ro(2), ro(1), ro(1), ro(2), ro(2), ro(2), f8, f8, rw(1)),
    }  # fmt: skip


def warm_up() -> None:
    """Compile every kernel for its signature, or load it from the on-disk cache.

    Prints one line (stderr) when it had to compile. After this, a call whose arguments do not
    convert to the signature raises TypeError instead of compiling again.
    """
    global _warm
    if _warm or not _enabled:
        return
    _warm = True
    t0 = time.perf_counter()
    kernels = {"analytic_fixed": analytic_fixed, "contact_rows": contact_rows, "snapshot": snapshot}
    for name, sig in _signatures().items():
        fn = kernels[name]
        fn.compile(sig)
        fn.disable_compile()
    misses = sum(sum(f.stats.cache_misses.values()) for f in kernels.values())
    if misses:
        print(
            f"wbc: compiled the numba kernels in {time.perf_counter() - t0:.1f} s "
            "(cached for later runs)",
            file=sys.stderr,
        )
