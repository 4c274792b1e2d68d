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


# The modules whose kernels :func:`warm_up` compiles: each defines ``signatures()``, a mapping
# of kernel name to (compiled function, its one signature), built when called (numba types).
KERNEL_MODULES: tuple[str, ...] = (
    "wbc.kernels",
    "wbc.force_control.kernels",
)


def jit(fn):
    """Compile ``fn`` with numba (cached on disk, no GIL); without numba, return it unchanged."""
    if njit is None:  # pragma: no cover
        return fn
    return njit(cache=True, nogil=True)(fn)


# --------------------------------------------------------------------------- small linear algebra
# Matrices inside the kernels are row-major blocks of flat arrays (an offset and a size): one
# workspace allocation per call and no reshaped views, which keeps the compile time short.
@jit
def _chol(S, s0, L, l0, n, shift):
    """Lower Cholesky factor of the n × n block ``S[s0:] − shift·I`` into ``L[l0:]``.

    Returns False if the block is not positive definite. Only S's lower triangle is read.
    """
    for j in range(n):
        s = S[s0 + j * n + j] - shift
        for p in range(j):
            s -= L[l0 + j * n + p] * L[l0 + j * n + p]
        if not (s > 0.0):
            return False
        d = math.sqrt(s)
        L[l0 + j * n + j] = d
        for i in range(j + 1, n):
            t = S[s0 + i * n + j]
            for p in range(j):
                t -= L[l0 + i * n + p] * L[l0 + j * n + p]
            L[l0 + i * n + j] = t / d
        for i in range(j):
            L[l0 + i * n + j] = 0.0
    return True


@jit
def _solve(L, l0, n, B, b0, c, trans):
    """B ← L⁻¹ B (trans False) or L⁻ᵀ B (trans True) for the n × c block ``B[b0:]``."""
    for col in range(c):
        if trans:
            for i in range(n - 1, -1, -1):
                t = B[b0 + i * c + col]
                for p in range(i + 1, n):
                    t -= L[l0 + p * n + i] * B[b0 + p * c + col]
                B[b0 + i * c + col] = t / L[l0 + i * n + i]
        else:
            for i in range(n):
                t = B[b0 + i * c + col]
                for p in range(i):
                    t -= L[l0 + i * n + p] * B[b0 + p * c + col]
                B[b0 + i * c + col] = t / L[l0 + i * n + i]


# --------------------------------------------------------------------------- snapshot
def _offsets(sizes: tuple[tuple[str, int], ...]) -> dict[str, tuple[int, int]]:
    """``(start, stop)`` of each named block laid end to end; ``"size"`` spans them all."""
    out: dict[str, tuple[int, int]] = {}
    at = 0
    for name, n in sizes:
        out[name] = (at, at + n)
        at += n
    out["size"] = (0, at)
    return out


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
    return _offsets(sizes)


@jit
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
@jit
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
        V0 = V1 = V2 = V3 = V4 = V5 = 0.0
        A0 = A1 = A2 = A3 = A4 = A5 = 0.0
        for c in range(nv):
            mv = masks[r, c] * v[c]
            V0 += Jw[0, c] * mv
            V1 += Jw[1, c] * mv
            V2 += Jw[2, c] * mv
            V3 += Jw[3, c] * mv
            V4 += Jw[4, c] * mv
            V5 += Jw[5, c] * mv
            A0 += dJw[0, c] * mv
            A1 += dJw[1, c] * mv
            A2 += dJw[2, c] * mv
            A3 += dJw[3, c] * mv
            A4 += dJw[4, c] * mv
            A5 += dJw[5, c] * mv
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
            u0 = V0 + V4 * p2 - V5 * p1
            u1 = V1 + V5 * p0 - V3 * p2
            u2 = V2 + V3 * p1 - V4 * p0
            b0 = A0 + A4 * p2 - A5 * p1 + V4 * u2 - V5 * u1
            b1 = A1 + A5 * p0 - A3 * p2 + V5 * u0 - V3 * u2
            b2 = A2 + A3 * p1 - A4 * p0 + V3 * u1 - V4 * u0
            w0, w1, w2 = d0, d1, d2
            w3 = p1 * d2 - p2 * d1
            w4 = p2 * d0 - p0 * d2
            w5 = p0 * d1 - p1 * d0
            vel[r] = d0 * u0 + d1 * u1 + d2 * u2
            dr = d0 * b0 + d1 * b1 + d2 * b2
            if kind == 2.0:  # + (ω × a)ᵀ ṗ
                c0 = V4 * d2 - V5 * d1
                c1 = V5 * d0 - V3 * d2
                c2 = V3 * d1 - V4 * d0
                dr += c0 * u0 + c1 * u1 + c2 * u2
            drift[r] = dr
            aux[r, 0] = p0
            aux[r, 1] = p1
            aux[r, 2] = p2
        else:
            w0 = w1 = w2 = 0.0
            w3, w4, w5 = d0, d1, d2
            vel[r] = d0 * V3 + d1 * V4 + d2 * V5
            drift[r] = d0 * A3 + d1 * A4 + d2 * A5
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
    return _offsets(sizes)


@jit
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
    c = m + k + 1
    # output blocks (analytic_layout)
    oGam = 0
    oqdd = n
    oh = 2 * n
    oFc = 3 * n
    oFm = oFc + m
    otc = oFm + k
    otm = otc + m
    ores = otm + k
    oLc = ores + 2
    oLm = oLc + m * m
    oLci = oLm + k * k
    oLmi = oLci + m * m
    oXc = oLmi + k * k
    oXm = oXc + n * m
    # workspace blocks
    wA = 0
    wL = wA + n * n
    wY = wL + n * n
    wX = wY + n * c
    wG = wX + n * c
    wK = wG + (m + k) * c
    wQ = wK + max(m, k) * max(m, k)
    wR = wQ + n * m
    wRi = wR + m * m
    wu = wRi + m * m
    wQm = wu + m
    wYm = wQm + m * k
    wCL = wYm + n * k
    wLm = wCL + k * m
    we = wLm + k * k
    wB = we + k
    w = np.zeros(wB + n)

    for i in range(n):
        for j in range(n):
            w[wA + i * n + j] = A[i, j]
    if not _chol(w, wA, w, wL, n, 0.0):
        return -1
    for i in range(n):
        for j in range(m):
            w[wY + i * c + j] = Jc[j, i]
        for j in range(k):
            w[wY + i * c + m + j] = Jm[j, i]
        w[wY + i * c + m + k] = bias[i]
    _solve(w, wL, n, w, wY, c, False)  # Y = L⁻¹ [J_cᵀ J_mᵀ (b + g)]
    for i in range(n * c):
        w[wX + i] = w[wY + i]
    _solve(w, wL, n, w, wX, c, True)  # X = A⁻¹ [J_cᵀ J_mᵀ (b + g)]
    for i in range(m + k):  # G = [J_c; J_m] A⁻¹ [J_cᵀ J_mᵀ (b + g)]
        for j in range(c):
            s = 0.0
            for p in range(n):
                s += w[wY + p * c + i] * w[wY + p * c + j]
            w[wG + i * c + j] = s

    # ---- contact level, eqs. (6)–(11)
    for i in range(m):
        for j in range(m):
            out[oLci + i * m + j] = w[wG + i * c + j]
    if m and not _chol(out, oLci, w, wK, m, shift_c):
        return 1
    # thin QR of W = L⁻¹ J_cᵀ by Gram–Schmidt with reorthogonalisation: W = Q R
    for j in range(m):
        for p in range(n):
            w[wQ + p * m + j] = w[wY + p * c + j]
        for i in range(j):
            w[wR + i * m + j] = 0.0
        for _ in range(2):
            for i in range(j):
                s = 0.0
                for p in range(n):
                    s += w[wQ + p * m + i] * w[wQ + p * m + j]
                w[wR + i * m + j] += s
                for p in range(n):
                    w[wQ + p * m + j] -= s * w[wQ + p * m + i]
        s = 0.0
        for p in range(n):
            s += w[wQ + p * m + j] * w[wQ + p * m + j]
        s = math.sqrt(s)
        w[wR + j * m + j] = s
        for p in range(n):
            w[wQ + p * m + j] /= s
    # R⁻¹ (upper triangular) and Λ_c = R⁻¹ R⁻ᵀ (eq. 6)
    for j in range(m):
        w[wRi + j * m + j] = 1.0 / w[wR + j * m + j]
        for i in range(j - 1, -1, -1):
            s = 0.0
            for p in range(i + 1, j + 1):
                s += w[wR + i * m + p] * w[wRi + p * m + j]
            w[wRi + i * m + j] = -s / w[wR + i * m + i]
    for i in range(m):
        for j in range(m):
            s = 0.0
            for p in range(max(i, j), m):
                s += w[wRi + i * m + p] * w[wRi + j * m + p]
            out[oLc + i * m + j] = s
    # F_c = Λ_c (f_c* − J̇_c q̇ + J_c A⁻¹ (b + g)) + f̂_c: eqs. (9)–(11)
    for i in range(m):
        out[otc + i] = fstar_c[i] - drift_c[i]
        w[wu + i] = out[otc + i] + w[wG + i * c + m + k]
    for i in range(m):
        s = 0.0
        for j in range(m):
            s += out[oLc + i * m + j] * w[wu + j]
        out[oFc + i] = s + fhat[i]
    for p in range(n):
        sh = bias[p]
        sg = 0.0
        for i in range(m):
            sh += Jc[i, p] * fhat[i]
            sg += Jc[i, p] * out[oFc + i]
        out[oh + p] = sh
        out[oGam + p] = sg
        for j in range(m):
            out[oXc + p * m + j] = w[wX + p * c + j]
        for j in range(k):
            out[oXm + p * k + j] = w[wX + p * c + m + j]

    # ---- motion level in the null space, eqs. (19)–(25)
    if k:
        for i in range(m):  # Q_m = Qᵀ L⁻¹ J_mᵀ
            for j in range(k):
                s = 0.0
                for p in range(n):
                    s += w[wQ + p * m + i] * w[wY + p * c + m + j]
                w[wQm + i * k + j] = s
        for p in range(n):  # L⁻¹ J_mᵀ projected off the contact rows
            for j in range(k):
                s = w[wY + p * c + m + j]
                for i in range(m):
                    s -= w[wQ + p * m + i] * w[wQm + i * k + j]
                w[wYm + p * k + j] = s
        for i in range(k):  # CL = (J_m A⁻¹ J_cᵀ) Λ_c = Q_mᵀ R⁻ᵀ
            for j in range(m):
                s = 0.0
                for p in range(j, m):
                    s += w[wQm + p * k + i] * w[wRi + j * m + p]
                w[wCL + i * m + j] = s
        for i in range(k):  # (19): J_m A⁻¹ N_cᵀ J_mᵀ
            for j in range(k):
                s = 0.0
                for p in range(n):
                    s += w[wYm + p * k + i] * w[wYm + p * k + j]
                out[oLmi + i * k + j] = s
        if not _chol(out, oLmi, w, wK, k, shift_m):
            return 2
        _chol(out, oLmi, w, wLm, k, 0.0)
        for i in range(k):  # Λ_m|c = (Λ_m|c⁻¹)⁻¹ from its Cholesky factor
            for j in range(k):
                out[oLm + i * k + j] = 1.0 if i == j else 0.0
        _solve(w, wLm, k, out, oLm, k, False)
        _solve(w, wLm, k, out, oLm, k, True)
        for i in range(k):  # t_m − a0_m, a0_m = CL (t_c + J_c A⁻¹ (b + g)) − J_m A⁻¹ (b + g)
            out[otm + i] = fstar_m[i] - drift_m[i]
            s = 0.0
            for j in range(m):
                s += w[wCL + i * m + j] * w[wu + j]
            w[we + i] = out[otm + i] - (s - w[wG + (m + i) * c + m + k])
        for i in range(k):  # (23)
            s = 0.0
            for j in range(k):
                s += out[oLm + i * k + j] * w[we + j]
            out[oFm + i] = s
        for p in range(n):  # (25): Γ += N_cᵀ J_mᵀ F_m, N_cᵀ J_mᵀ = J_mᵀ − J_cᵀ CLᵀ
            s = 0.0
            for i in range(k):
                col = Jm[i, p]
                for j in range(m):
                    col -= Jc[j, p] * w[wCL + i * m + j]
                s += col * out[oFm + i]
            out[oGam + p] += s

    # ---- q̈ = A⁻¹ (Γ − h) and the residuals over every row
    for p in range(n):
        w[wB + p] = out[oGam + p] - out[oh + p]
    _solve(w, wL, n, w, wB, 1, False)
    _solve(w, wL, n, w, wB, 1, True)
    for p in range(n):
        out[oqdd + p] = w[wB + p]
    s = 0.0
    for i in range(m):
        r = drift_c[i] - fstar_c[i]
        for p in range(n):
            r += Jc[i, p] * out[oqdd + p]
        s += r * r
    out[ores] = math.sqrt(s)
    s = 0.0
    for i in range(k):
        r = drift_m[i] - fstar_m[i]
        for p in range(n):
            r += Jm[i, p] * out[oqdd + p]
        s += r * r
    out[ores + 1] = math.sqrt(s)
    return 0


def signatures() -> dict[str, tuple[object, tuple[object, ...]]]:
    """Each kernel of this module and its one signature: read-only inputs, C-contiguous outputs."""
    from numba import types

    f8 = types.float64

    def ro(nd: int) -> object:
        return types.Array(f8, nd, "A", readonly=True)

    def rw(nd: int) -> object:
        return types.Array(f8, nd, "C")

    return {
        "analytic_fixed": (analytic_fixed, (
            ro(2), ro(1), ro(2), ro(1), ro(1), ro(1), ro(2), ro(1), ro(1), f8, f8, rw(1)
        )),
        "contact_rows": (contact_rows, (
            ro(2), ro(2), ro(1), ro(2), ro(3), ro(2), ro(2), rw(2), rw(1), rw(1), rw(2)
        )),
        "snapshot": (snapshot, (
            ro(1), ro(1), ro(2), ro(1), ro(1), ro(2), ro(2), ro(2), f8, f8, rw(1)
        )),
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
    import importlib

    t0 = time.perf_counter()
    fns = []
    for module in KERNEL_MODULES:
        for fn, sig in importlib.import_module(module).signatures().values():
            fn.compile(sig)
            fn.disable_compile()
            fns.append(fn)
    misses = sum(sum(f.stats.cache_misses.values()) for f in fns)
    if misses:
        print(
            f"wbc: compiled the numba kernels in {time.perf_counter() - t0:.1f} s "
            "(cached for later runs)",
            file=sys.stderr,
        )
