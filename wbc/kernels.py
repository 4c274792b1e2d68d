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

import ctypes
import math
import os
import sys
import time
from typing import Any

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
    "wbc.qp.kernels",
    "wbc.controllers.floating_kernels",
    "wbc.plant.kernels",
    "wbc.force_control.kernels",
)


def jit(fn):
    """Compile ``fn`` with numba (cached on disk, no GIL); without numba, return it unchanged."""
    if njit is None:  # pragma: no cover
        return fn
    return njit(cache=True, nogil=True)(fn)


# --------------------------------------------------------------------------- small linear algebra
@jit
def cholesky(A, L):
    """Lower Cholesky factor of the symmetric matrix ``A`` into ``L`` (A's lower triangle read).

    Returns False, with ``L`` incomplete, if A is not positive definite.
    """
    n = A.shape[0]
    for j in range(n):
        s = A[j, j]
        for p in range(j):
            s -= L[j, p] * L[j, p]
        if not (s > 0.0):
            return False
        d = math.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, n):
            t = A[i, j]
            for p in range(j):
                t -= L[i, p] * L[j, p]
            L[i, j] = t / d
    return True


# The kernels of this module keep their matrices as row-major blocks of flat arrays (an offset
# and a size): one workspace allocation per call and no reshaped views, which keeps the compile
# time short.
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


# --------------------------------------------------------------------------- placements
def placements_view(placements: Any) -> NDArray[np.float64] | None:
    """Pinocchio's placement vector (``data.oMi`` or ``data.oMf``) as one read-only flat view.

    12 floats per placement, as pinocchio stores it: the rotation (column-major), then the
    translation. It is live (pinocchio's calls update it in place) and lives as long as the Data
    that holds it; None when the vector is not one contiguous block of that layout (checked by
    address, element by element) or is empty.
    """
    n = len(placements)
    if n == 0:
        return None
    base = placements[0].rotation.__array_interface__["data"][0]
    for i in range(n):
        M = placements[i]
        R, p = M.rotation, M.translation
        if (
            R.__array_interface__["data"][0] != base + 96 * i
            or p.__array_interface__["data"][0] != base + 96 * i + 72
            or R.strides != (8, 24)
            or p.strides != (8,)
        ):
            return None
    view = np.ctypeslib.as_array((ctypes.c_double * (12 * n)).from_address(base))
    view.setflags(write=False)
    return view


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


def snapshot_layout(nq: int, nv: int, ng: int, nt: int = 0) -> dict[str, tuple[int, int]]:
    """Offsets (start, stop) of each block of :func:`snapshot`'s output buffer.

    ``R`` holds the rotation R_world_frame of each of the nt tracked frames (row-major, 9 each),
    ``o`` its origin p_world_frame (3 each) [m].
    """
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
        ("R", 9 * nt),
        ("o", 3 * nt),
    )
    return _offsets(sizes)


def dynamics_layout(nj: int, nv: int) -> dict[str, tuple[int, int]]:
    """Offsets of the blocks of :func:`snapshot`'s ``body`` array (a model's constant data).

    Per joint j = 1 … nj−1 (14 each): its parent joint, the body's mass [kg], its centre of mass
    in the joint frame (3) [m] and its rotational inertia about the centre of mass in the joint
    frame (9, row-major) [kg·m²]; then the support mask of each joint's body (nj, nv), the joint
    of each velocity column (nv), the armature (nv) [kg·m²] and the gravity vector (3) [m/s²].
    """
    return _offsets(
        (
            ("bodies", 14 * (nj - 1)),
            ("masks", nj * nv),
            ("column_joint", nv),
            ("armature", nv),
            ("gravity", 3),
        )
    )


@jit
def _dynamics(v, Jw, dJw, joints, body, nj, out, oA, ob):
    """A(q) (CRBA with composite inertias) and b, g, b + g (world-frame RNEA) into ``out``.

    Every body's spatial inertia is taken to the world origin from the joint placements
    ``joints`` (12 floats per joint, as pinocchio stores them); velocities and accelerations at
    q̈ = 0 of each body come from the world joint Jacobians and their time variation.
    """
    nv = v.shape[0]
    om = 14 * (nj - 1)
    ocol = om + nj * nv
    oarm = ocol + nv
    og = oarm + nv
    # one workspace: P (nj × 13) the world inertia parameters of each body at the origin
    # (m, h = m c (3), I_O (9)), C (nj × 13) the composite ones, then F, G (6 each)
    w = np.zeros(26 * nj + 12)
    oC = 13 * nj
    oF = 26 * nj
    oG = oF + 6
    for j in range(1, nj):
        b0 = 14 * (j - 1)
        mass = body[b0 + 1]
        o = 12 * j
        cx, cy, cz = body[b0 + 2], body[b0 + 3], body[b0 + 4]
        # c = p + R c_j  (R column-major: R[i, k] = joints[o + i + 3 k])
        c0 = joints[o + 9] + joints[o] * cx + joints[o + 3] * cy + joints[o + 6] * cz
        c1 = joints[o + 10] + joints[o + 1] * cx + joints[o + 4] * cy + joints[o + 7] * cz
        c2 = joints[o + 11] + joints[o + 2] * cx + joints[o + 5] * cy + joints[o + 8] * cz
        p = 13 * j
        w[p] = mass
        w[p + 1] = mass * c0
        w[p + 2] = mass * c1
        w[p + 3] = mass * c2
        cc = c0 * c0 + c1 * c1 + c2 * c2
        for a in range(3):
            ca = c0 if a == 0 else (c1 if a == 1 else c2)
            for e in range(3):
                ce = c0 if e == 0 else (c1 if e == 1 else c2)
                s = 0.0  # (R I_c Rᵀ)[a, e]
                for k in range(3):
                    t = 0.0
                    for l in range(3):
                        t += body[b0 + 5 + 3 * k + l] * joints[o + e + 3 * l]
                    s += joints[o + a + 3 * k] * t
                s += mass * ((cc if a == e else 0.0) - ca * ce)  # + m([c]ᵀ[c])
                w[p + 4 + 3 * a + e] = s
    for i in range(13 * nj):
        w[oC + i] = w[i]
    # composite inertias (children after their parents in pinocchio's order)
    for j in range(nj - 1, 0, -1):
        parent = int(body[14 * (j - 1)])
        if parent > 0:
            for a in range(13):
                w[oC + 13 * parent + a] += w[oC + 13 * j + a]
    # A = Jᵀ I^C J on the supported column pairs, plus the armature
    for d in range(nv):
        jd = int(body[ocol + d])
        _inertia_times(
            w, oC + 13 * jd, Jw[0, d], Jw[1, d], Jw[2, d], Jw[3, d], Jw[4, d], Jw[5, d], oF
        )
        for c in range(d + 1):
            s = 0.0
            if body[om + jd * nv + c] != 0.0:
                for a in range(6):
                    s += Jw[a, c] * w[oF + a]
            out[oA + c * nv + d] = s
            out[oA + d * nv + c] = s
        out[oA + d * nv + d] += body[oarm + d]
    # RNEA: f_j = I_j (A_j − a_g) + V_j ×* I_j V_j,  τ_c = Σ_j mask_j[c] J_cᵀ f_j
    g0, g1, g2 = body[og], body[og + 1], body[og + 2]
    for c in range(nv):
        out[ob + c] = 0.0
        out[ob + nv + c] = 0.0
    for j in range(1, nj):
        V0 = V1 = V2 = V3 = V4 = V5 = 0.0
        A0 = A1 = A2 = A3 = A4 = A5 = 0.0
        for c in range(nv):
            mv = body[om + j * nv + c] * v[c]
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
        p = 13 * j
        _inertia_times(w, p, V0, V1, V2, V3, V4, V5, oF)  # I V
        F0, F1, F2, F3, F4, F5 = w[oF], w[oF + 1], w[oF + 2], w[oF + 3], w[oF + 4], w[oF + 5]
        # V ×* (I V) = [ω × f_lin; v × f_lin + ω × f_ang]
        x0 = V4 * F2 - V5 * F1
        x1 = V5 * F0 - V3 * F2
        x2 = V3 * F1 - V4 * F0
        y0 = V1 * F2 - V2 * F1 + V4 * F5 - V5 * F4
        y1 = V2 * F0 - V0 * F2 + V5 * F3 - V3 * F5
        y2 = V0 * F1 - V1 * F0 + V3 * F4 - V4 * F3
        _inertia_times(w, p, A0, A1, A2, A3, A4, A5, oF)  # I A
        _inertia_times(w, p, -g0, -g1, -g2, 0.0, 0.0, 0.0, oG)  # I (−a_g)
        w[oF] += x0
        w[oF + 1] += x1
        w[oF + 2] += x2
        w[oF + 3] += y0
        w[oF + 4] += y1
        w[oF + 5] += y2
        for c in range(nv):
            if body[om + j * nv + c] != 0.0:
                sb = 0.0
                sg = 0.0
                for a in range(6):
                    sb += Jw[a, c] * w[oF + a]
                    sg += Jw[a, c] * w[oG + a]
                out[ob + c] += sb
                out[ob + nv + c] += sg
    for c in range(nv):
        out[ob + 2 * nv + c] = out[ob + c] + out[ob + nv + c]


@jit
def _inertia_times(w, p, v0, v1, v2, w0, w1, w2, oF):
    """w[oF:oF+6] = I V for the spatial inertia (m, h, I_O) at w[p:p+13], V = [v; ω]."""
    m = w[p]
    h0, h1, h2 = w[p + 1], w[p + 2], w[p + 3]
    # linear: m v − h × ω ;  angular: h × v + I_O ω
    w[oF] = m * v0 - (h1 * w2 - h2 * w1)
    w[oF + 1] = m * v1 - (h2 * w0 - h0 * w2)
    w[oF + 2] = m * v2 - (h0 * w1 - h1 * w0)
    w[oF + 3] = h1 * v2 - h2 * v1 + w[p + 4] * w0 + w[p + 5] * w1 + w[p + 6] * w2
    w[oF + 4] = h2 * v0 - h0 * v2 + w[p + 7] * w0 + w[p + 8] * w1 + w[p + 9] * w2
    w[oF + 5] = h0 * v1 - h1 * v0 + w[p + 10] * w0 + w[p + 11] * w1 + w[p + 12] * w2


@jit
def snapshot(q, v, M, nle, g, Jw, dJw, gmasks, joints, track, body, q_max, v_max, out):
    """Copy one tick's pinocchio results into ``out`` (:func:`snapshot_layout`), check the state.

        A is the symmetric matrix of M's upper triangle; b = nle − g; V and Ad are the world spatial
        velocity and acceleration at q̈ = 0 of each group's body (``gmasks`` (ng, nv) its support).
        ``joints`` holds the joint placements as pinocchio stores them (12 floats each: the rotation
        column-major, then the translation); each of the nt tracked frames is given in ``track`` by
        13 floats — its parent joint, its placement in the joint frame (rotation row-major, then
        translation) — and its world pose goes into the ``R`` (row-major) and ``o`` blocks. With a
        non-empty
    ``body`` (:func:`dynamics_layout`) A, b, g and b + g are computed here from the joint
        placements and the Jacobians instead of read from M, nle and g (which are then not read).

        Returns:
            True when every q_i, v_i is finite with |q_i| ≤ q_max and |v_i| ≤ v_max.

    """
    nq = q.shape[0]
    nv = v.shape[0]
    ng = gmasks.shape[0]
    nt = track.shape[0] // 13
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
    if body.shape[0]:
        _dynamics(v, Jw, dJw, joints, body, (joints.shape[0]) // 12, out, o, o + nv * nv)
    else:
        for i in range(nv):
            for j in range(nv):
                out[o + i * nv + j] = M[i, j] if i <= j else M[j, i]
        for i in range(nv):
            out[o + nv * nv + i] = nle[i] - g[i]
            out[o + nv * nv + nv + i] = g[i]
            out[o + nv * nv + 2 * nv + i] = nle[i]
    o += nv * nv + 3 * nv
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
    o += 12 * ng
    for t in range(nt):  # T_world_frame = T_world_joint T_joint_frame
        f = 13 * t
        J = 12 * int(track[f])
        for i in range(3):
            for e in range(3):
                s = 0.0
                for k in range(3):
                    s += joints[J + i + 3 * k] * track[f + 1 + 3 * k + e]
                out[o + 9 * t + 3 * i + e] = s
            s = joints[J + 9 + i]
            for k in range(3):
                s += joints[J + i + 3 * k] * track[f + 10 + k]
            out[o + 9 * nt + 3 * t + i] = s
    return ok


# --------------------------------------------------------------------------- stacked rows
# Columns of a row of :func:`rows`'s ``params`` (then the support mask of the row's body, nv).
ROW_KIND, ROW_FRAME, ROW_GROUP, ROW_POINT, ROW_DIR, ROW_IQ, ROW_IV = 0, 1, 2, 3, 6, 9, 10
ROW_EXTRA, ROW_KP, ROW_KD, ROW_REF, ROW_MASK = 11, 14, 15, 16, 19
KIND_SKIP, KIND_POINT, KIND_ANGULAR, KIND_AXIS, KIND_ORIENTATION, KIND_JOINT = -1, 0, 1, 2, 3, 4
LOG3_MAX = math.pi - 0.01
"""Largest rotation angle [rad] :func:`rows` takes the logarithm of (beyond it: status 1)."""


def rows_width(nv: int) -> int:
    """Number of columns of :func:`rows`'s ``params`` for a robot with nv velocities."""
    return ROW_MASK + nv


@jit
def rows(snap, nq, nv, ng, nt, params, terms, out):
    """Rows, drifts, velocities (and task terms) of stacked contact or task rows over a snapshot.

    Args:
        snap: a snapshot buffer (:func:`snapshot_layout` with nq, nv, ng, nt).
        params: one row per stacked row (:func:`rows_width` columns): kind, tracked-frame
            index, group index (its body's V and Ad), the point in frame coordinates (3), a
            direction (3), iq, iv, three extra values, k_p, k_d, the references x_ref, ẋ_ref,
            ẍ_ref, then the support mask of the row's body (nv). Kinds:
            0 (point) ``dᵀ J_p`` of the point along the world direction d, x = dᵀ p;
            1 (angular) ``dᵀ J_ω`` along the world direction d (no position: e = x_ref);
            2 (axis) ``aᵀ J_p`` along the link-fixed axis a = R d, whose drift adds
            ``(ω × a)ᵀ ṗ``, e = aᵀ(p_ref − p) + x_ref with p_ref the extra values;
            3 (orientation) world axis ``iq`` of e = log3(R_ref R_world_frameᵀ), the extra
            values of the three rows of the block being R_ref's rows, d its world axis;
            4 (joint) e_ivᵀ, drift 0, e = x_ref − q_iq; −1: skipped (filled by the caller).
        terms: also write f* = ẍ_ref + k_d (ẋ_ref − ϑ) + k_p e and e.
        out: J (m, nv), drift (m,), ϑ = J q̇ (m,), then with ``terms`` f* (m,) and e (m,).

    Returns:
        0, or 1 when an orientation error is beyond LOG3_MAX (its rows are not meaningful).

    """
    m = params.shape[0]
    oV = nq + 4 * nv + nv * nv + 12 * nv
    oA = oV + 6 * ng
    oR = oA + 6 * ng
    oo = oR + 9 * nt
    oJ = nq + 4 * nv + nv * nv
    odr = m * nv
    ove = odr + m
    ofs = ove + m
    oer = ofs + m
    status = 0
    for r in range(m):
        kind = params[r, 0]
        if kind < 0.0:
            continue
        e = 0.0
        if kind == 4.0:
            iv = int(params[r, 10])
            for c in range(nv):
                out[r * nv + c] = 0.0
            out[r * nv + iv] = 1.0
            out[odr + r] = 0.0
            u = snap[nq + iv]
            out[ove + r] = u
            e = params[r, 16] - snap[int(params[r, 9])]
        else:
            f = int(params[r, 1])
            g = int(params[r, 2])
            # world spatial velocity (v_O, ω) and acceleration at q̈ = 0 (a_O, α) of the body
            V0, V1, V2 = snap[oV + 6 * g], snap[oV + 6 * g + 1], snap[oV + 6 * g + 2]
            V3, V4, V5 = snap[oV + 6 * g + 3], snap[oV + 6 * g + 4], snap[oV + 6 * g + 5]
            A0, A1, A2 = snap[oA + 6 * g], snap[oA + 6 * g + 1], snap[oA + 6 * g + 2]
            A3, A4, A5 = snap[oA + 6 * g + 3], snap[oA + 6 * g + 4], snap[oA + 6 * g + 5]
            R = oR + 9 * f
            d0, d1, d2 = params[r, 6], params[r, 7], params[r, 8]
            if kind == 2.0:  # a link-fixed axis: a = R a_frame
                a0 = snap[R] * d0 + snap[R + 1] * d1 + snap[R + 2] * d2
                a1 = snap[R + 3] * d0 + snap[R + 4] * d1 + snap[R + 5] * d2
                a2 = snap[R + 6] * d0 + snap[R + 7] * d1 + snap[R + 8] * d2
                d0, d1, d2 = a0, a1, a2
            if kind == 0.0 or kind == 2.0:
                x, y, z = params[r, 3], params[r, 4], params[r, 5]
                p0 = snap[oo + 3 * f] + snap[R] * x + snap[R + 1] * y + snap[R + 2] * z
                p1 = snap[oo + 3 * f + 1] + snap[R + 3] * x + snap[R + 4] * y + snap[R + 5] * z
                p2 = snap[oo + 3 * f + 2] + snap[R + 6] * x + snap[R + 7] * y + snap[R + 8] * z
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
                u = d0 * u0 + d1 * u1 + d2 * u2
                dr = d0 * b0 + d1 * b1 + d2 * b2
                if kind == 2.0:  # + (ω × a)ᵀ ṗ; e = aᵀ(p_ref − p) + r(t)
                    c0 = V4 * d2 - V5 * d1
                    c1 = V5 * d0 - V3 * d2
                    c2 = V3 * d1 - V4 * d0
                    dr += c0 * u0 + c1 * u1 + c2 * u2
                    e = (
                        d0 * (params[r, 11] - p0)
                        + d1 * (params[r, 12] - p1)
                        + d2 * (params[r, 13] - p2)
                        + params[r, 16]
                    )
                else:
                    e = params[r, 16] - (d0 * p0 + d1 * p1 + d2 * p2)
            else:
                w0 = w1 = w2 = 0.0
                w3, w4, w5 = d0, d1, d2
                u = d0 * V3 + d1 * V4 + d2 * V5
                dr = d0 * A3 + d1 * A4 + d2 * A5
                e = params[r, 16]
                if kind == 3.0 and terms:  # axis ax of log3(R_ref Rᵀ)
                    ax = int(params[r, 9])
                    r0 = r - ax
                    E = np.empty(9)
                    for i in range(3):
                        for j in range(3):
                            E[3 * i + j] = (
                                params[r0 + i, 11] * snap[R + 3 * j]
                                + params[r0 + i, 12] * snap[R + 3 * j + 1]
                                + params[r0 + i, 13] * snap[R + 3 * j + 2]
                            )
                    s0 = E[7] - E[5]
                    s1 = E[2] - E[6]
                    s2 = E[3] - E[1]
                    s = 0.5 * math.sqrt(s0 * s0 + s1 * s1 + s2 * s2)  # sin θ
                    th = math.atan2(s, 0.5 * (E[0] + E[4] + E[8] - 1.0))
                    if th > LOG3_MAX:
                        status = 1
                    k = 0.5 + th * th / 12.0 if th < 1e-6 else 0.5 * th / s
                    e = k * (s0 if ax == 0 else (s1 if ax == 1 else s2))
            out[odr + r] = dr
            out[ove + r] = u
            for c in range(nv):
                out[r * nv + c] = params[r, 19 + c] * (
                    w0 * snap[oJ + c]
                    + w1 * snap[oJ + nv + c]
                    + w2 * snap[oJ + 2 * nv + c]
                    + w3 * snap[oJ + 3 * nv + c]
                    + w4 * snap[oJ + 4 * nv + c]
                    + w5 * snap[oJ + 5 * nv + c]
                )
        if terms:
            u = out[ove + r]
            out[ofs + r] = params[r, 18] + params[r, 15] * (params[r, 17] - u) + params[r, 14] * e
            out[oer + r] = e
    return status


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
        0 solved; 3 solved but Γ is not finite; -1 A is not positive definite; 1 the contact
        level, 2 the motion level failed its rank test (nothing else in ``out`` is meaningful
        then).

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
    s = 0.0
    for p in range(n):
        s += out[oGam + p] * out[oGam + p]
    return 0 if s < math.inf else 3


def signatures() -> dict[str, tuple[object, tuple[object, ...]]]:
    """Each kernel of this module and its one signature: read-only inputs, C-contiguous outputs."""
    from numba import types

    f8 = types.float64
    i8 = types.int64

    def ro(nd: int) -> object:
        return types.Array(f8, nd, "A", readonly=True)

    def rw(nd: int) -> object:
        return types.Array(f8, nd, "C")

    return {
        "analytic_fixed": (analytic_fixed, (
            ro(2), ro(1), ro(2), ro(1), ro(1), ro(1), ro(2), ro(1), ro(1), f8, f8, rw(1)
        )),
        "rows": (rows, (ro(1), i8, i8, i8, i8, ro(2), types.boolean, rw(1))),
        "snapshot": (snapshot, (
            ro(1), ro(1), ro(2), ro(1), ro(1), ro(2), ro(2), ro(2), ro(1), ro(1), ro(1), f8, f8,
            rw(1)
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
