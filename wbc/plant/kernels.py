"""Compiled kernels of the bundled plant's physics substep and sensors (numba).

One physics substep of :class:`wbc.plant.PinocchioPlant` is the forward dynamics at (q, v), the
contact law on every pair and the semi-implicit Euler update; from Python the contact law alone
is thousands of interpreter operations per substep, and pinocchio's ABA binding costs more than
CRBA, RNEA and the solve together. On the compiled path a substep is two pinocchio calls and one
kernel:

- ``pin.crba`` at q (WORLD convention: it also leaves the joint placements and the WORLD joint
  Jacobians) and ``pin.nonLinearEffects`` at (q, v): M and b = C q̇ + g;
- :func:`substep`: from those, every pair's gap, normal spring-damper and stiction-anchor
  friction (the laws of :mod:`wbc.plant.contact_model`, the same operations in the same order
  as the plant's Python evaluation, which stays as the reference path); τ_ext = Σ J⁰ᵀ [F; p × F];
  the joint friction; q̈ = M⁻¹ (τ − b) by the tree's sparse factorisation (the forward dynamics
  ABA computes); v ← v + h q̈ and, when every joint integrates additively (revolute and prismatic
  joints), q ← q + h v (``pin.integrate`` otherwise, by the caller);
- :func:`sensors`, once per control tick: the true channel readings, the six-axis wrenches and
  the noisy readings from the normal draws the caller made with the plant's generator.

The buffers are flat float64 arrays laid out by :func:`plant_layout` and :func:`sensor_layout`
(the header of the constants array holds the offsets), so each kernel has one signature.
Results equal the Python path's to rounding: q̈ is computed in another order than pinocchio's
ABA, and the sums of the link twists J⁰ v, of J⁰ᵀ w and of the sensors' projections
are sequential here, BLAS or einsum there; tests/test_plant_kernels.py states the tolerances.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from wbc.kernels import _offsets, jit

__all__ = [
    "ADVANCE",
    "COMMIT_EVAL",
    "EVAL",
    "NO",
    "NS",
    "STORE",
    "plant_layout",
    "sensor_layout",
    "sensors",
    "signatures",
    "substep",
]

Array = NDArray[np.float64]

# kinds of pairs (the plant's PairKind values)
_REMOVED, _SPHERE_PLANE, _CAPSULE_PLANE, _SPHERE_BOX, _CAPSULE_BOX = -1, 0, 1, 2, 3

#: columns of one pair's constants row: kind, contact slot, joint id, p0 (3), p1 (3), radius,
#: plane normal (3), offset, k, c, μ, μ_s, k_t, c_t, bounded, u (3), w (3), patch centre (3),
#: half sizes (2), box rotation (9, row-major), box centre (3), box half extents (3)
NS = 47
#: columns of one pair's result row: force of the robot on the environment (3), contact point
#: (3), normal (3), penetration, sliding speed, in contact, sticking, anchor set, anchor (3)
NO = 17

#: header slots of the constants array (the rest are offsets, filled by plant_layout)
_H = 48
_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


def plant_layout(nq: int, nv: int, n_pairs: int, n_slots: int) -> dict[str, tuple[int, int]]:
    """Offsets (start, stop) of the blocks of the constants and work arrays of :func:`substep`.

    Constants: header, pair rows (P × NS), support masks (slots × nv), −b_v (nv), τ_c (nv), and
    every velocity coordinate's count of ancestors in the tree (nv) and their list, nearest
    first (nv × nv, row k for coordinate k).
    Work: energy, max |v|, q finite (and spare scalars), q, v, τ_cmd, τ_ext, τ of the
    substep, anchors in use (P × 4: set, x, y, z), results (P × NO), link twists and wrenches
    (slots × 6 each), which slots carry a wrench, the mass matrix M (nv × nv, row-major) and
    b = C q̇ + g at the current state (copied from pinocchio's), the Cholesky factor of M and q̈.
    """
    const = _offsets(
        (
            ("header", _H),
            ("spec", n_pairs * NS),
            ("mask", n_slots * nv),
            ("visc", nv),
            ("coul", nv),
            ("nanc", nv),
            ("anc", nv * nv),
        )
    )
    work = _offsets(
        (
            ("scalars", 8),
            ("q", nq),
            ("v", nv),
            ("tau_cmd", nv),
            ("tau_ext", nv),
            ("tau", nv),
            ("anchors", n_pairs * 4),
            ("out", n_pairs * NO),
            ("twist", n_slots * 6),
            ("wrench", n_slots * 6),
            ("active", n_slots),
            ("M", nv * nv),
            ("b", nv),
            ("L", nv * nv),
            ("a", nv),
        )
    )
    out = {f"c_{k}": v for k, v in const.items()}
    out.update({f"w_{k}": v for k, v in work.items()})
    return out


# header of the constants array: sizes, friction, flags, then the work offsets
_P, _NV, _NSLOT, _ACT0, _HAS_VISC, _HAS_COUL, _INV_VC, _BAND, _FULL, _NQ, _H_STEP, _SIMPLE = range(
    12
)
_O_SPEC, _O_MASK, _O_VISC, _O_COUL = 12, 13, 14, 15
_O_Q, _O_V, _O_TCMD, _O_TEXT, _O_TAU, _O_ANC, _O_OUT, _O_TW, _O_WR, _O_ACT = range(16, 26)
_O_M, _O_B, _O_L, _O_A = range(26, 30)
_O_NANC, _O_ANCS = 30, 31  # the tree: ancestor counts and lists

#: modes of :func:`substep` (bits): commit the anchors of the last evaluation and evaluate the
#: contacts at (q, v); evaluate with the anchors as they are (a reset); copy pinocchio's M and
#: b of the current state; advance one substep
COMMIT_EVAL, EVAL, STORE, ADVANCE = 1, 2, 4, 8


@jit
def _box_closest(c, s0, px, py, pz):
    """Signed distance of a world point to the box of pair row ``s0`` and the outward normal."""
    R = c[s0 + 32 : s0 + 41]
    dx, dy, dz = px - c[s0 + 41], py - c[s0 + 42], pz - c[s0 + 43]
    b0 = R[0] * dx + R[3] * dy + R[6] * dz  # Rᵀ (p − c)
    b1 = R[1] * dx + R[4] * dy + R[7] * dz
    b2 = R[2] * dx + R[5] * dy + R[8] * dz
    h0, h1, h2 = c[s0 + 44], c[s0 + 45], c[s0 + 46]
    e0 = b0 - min(max(b0, -h0), h0)
    e1 = b1 - min(max(b1, -h1), h1)
    e2 = b2 - min(max(b2, -h2), h2)
    dist = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
    if dist > 0.0:
        e0, e1, e2 = e0 / dist, e1 / dist, e2 / dist
        n0 = R[0] * e0 + R[1] * e1 + R[2] * e2
        n1 = R[3] * e0 + R[4] * e1 + R[5] * e2
        n2 = R[6] * e0 + R[7] * e1 + R[8] * e2
        return dist, n0, n1, n2
    d0, d1, d2 = h0 - abs(b0), h1 - abs(b1), h2 - abs(b2)
    i, depth, b = 0, d0, b0
    if d1 < depth:
        i, depth, b = 1, d1, b1
    if d2 < depth:
        i, depth, b = 2, d2, b2
    sgn = 1.0 if b >= 0.0 else -1.0
    return -depth, sgn * R[i], sgn * R[3 + i], sgn * R[6 + i]


@jit
def _box_sd2(c, s0, a0, a1, a2, d0, d1, d2, s):
    """Monotone stand-in for the signed distance of the axis point at ``s`` (box coordinates)."""
    x, y, z = a0 + s * d0, a1 + s * d1, a2 + s * d2
    ex, ey, ez = abs(x) - c[s0 + 44], abs(y) - c[s0 + 45], abs(z) - c[s0 + 46]
    if ex <= 0.0 and ey <= 0.0 and ez <= 0.0:
        return max(ex, ey, ez)
    ex, ey, ez = max(ex, 0.0), max(ey, 0.0), max(ez, 0.0)
    return ex * ex + ey * ey + ez * ez


@jit
def _capsule_box_s(c, s0, ax, ay, az, bx, by, bz):
    """Deepest axis parameter s ∈ [0, 1] of a capsule against a box (golden-section search)."""
    R = c[s0 + 32 : s0 + 41]
    dx, dy, dz = ax - c[s0 + 41], ay - c[s0 + 42], az - c[s0 + 43]
    a0 = R[0] * dx + R[3] * dy + R[6] * dz
    a1 = R[1] * dx + R[4] * dy + R[7] * dz
    a2 = R[2] * dx + R[5] * dy + R[8] * dz
    dx, dy, dz = bx - c[s0 + 41], by - c[s0 + 42], bz - c[s0 + 43]
    e0 = R[0] * dx + R[3] * dy + R[6] * dz - a0
    e1 = R[1] * dx + R[4] * dy + R[7] * dz - a1
    e2 = R[2] * dx + R[5] * dy + R[8] * dz - a2
    lo, hi = 0.0, 1.0
    x1 = hi - _GOLDEN * (hi - lo)
    x2 = lo + _GOLDEN * (hi - lo)
    f1 = _box_sd2(c, s0, a0, a1, a2, e0, e1, e2, x1)
    f2 = _box_sd2(c, s0, a0, a1, a2, e0, e1, e2, x2)
    for _ in range(30):
        if f1 <= f2:
            hi, x2, f2 = x2, x1, f1
            x1 = hi - _GOLDEN * (hi - lo)
            f1 = _box_sd2(c, s0, a0, a1, a2, e0, e1, e2, x1)
        else:
            lo, x1, f1 = x1, x2, f2
            x2 = lo + _GOLDEN * (hi - lo)
            f2 = _box_sd2(c, s0, a0, a1, a2, e0, e1, e2, x2)
    best, fb = 0.0, _box_sd2(c, s0, a0, a1, a2, e0, e1, e2, 0.0)
    mid = 0.5 * (lo + hi)
    fm = _box_sd2(c, s0, a0, a1, a2, e0, e1, e2, mid)
    if fm < fb:
        best, fb = mid, fm
    if _box_sd2(c, s0, a0, a1, a2, e0, e1, e2, 1.0) < fb:
        best = 1.0
    return best


@jit
def substep(c, J, poses, M, nle, w, mode):
    """The compiled part of one physics substep, in place in ``w`` (``mode``: its bits).

    ``J`` is pinocchio's WORLD joint Jacobian (6, nv) at q of ``w``, ``poses`` its joint
    placements (njoints, 12: rotation column-major, then translation), ``M`` (upper triangle)
    and ``nle`` its mass matrix and b = C q̇ + g, all from one WORLD ``crba`` at q and one
    ``nonLinearEffects`` at (q, v). ``COMMIT_EVAL`` / ``EVAL``: every pair's contact force and
    τ_ext at (q, v). ``STORE``: M and b of (q, v) into ``w``, and the state check (max |v| into
    ``w[1]``, NaN if any is; whether q is finite into ``w[2]``).
    ``ADVANCE``: τ = τ_cmd + τ_ext + τ_friction(v), q̈ = M⁻¹ (τ − b) (the tree's sparse
    factorisation M = Lᵀ L) with the stored M and b, v ← v + h q̈ and, when every joint
    integrates additively, q ← q + h v. Returns 0, or 1 when M is not positive definite.
    """
    P, nv, ns = int(c[_P]), int(c[_NV]), int(c[_NSLOT])
    o_spec, o_mask = int(c[_O_SPEC]), int(c[_O_MASK])
    ov, ote, otau = int(c[_O_V]), int(c[_O_TEXT]), int(c[_O_TAU])
    oanc, oout = int(c[_O_ANC]), int(c[_O_OUT])
    otw, owr, oact = int(c[_O_TW]), int(c[_O_WR]), int(c[_O_ACT])
    band = c[_BAND]
    nq = int(c[_NQ])
    if mode & STORE:  # M (pinocchio fills its upper triangle) and b = nle of the state
        om, ob = int(c[_O_M]), int(c[_O_B])
        for a in range(nv):
            for b_ in range(nv):
                w[om + a * nv + b_] = M[a, b_] if a <= b_ else M[b_, a]
            w[ob + a] = nle[a]
    if mode & (COMMIT_EVAL | EVAL):
        if mode & COMMIT_EVAL:
            for i in range(P):
                r = oout + i * NO
                a = oanc + i * 4
                w[a] = w[r + 13]
                w[a + 1] = w[r + 14]
                w[a + 2] = w[r + 15]
                w[a + 3] = w[r + 16]
        for s in range(ns):
            w[oact + s] = 0.0
        energy = 0.0
        for i in range(P):
            s0 = o_spec + i * NS
            r = oout + i * NO
            for k in range(NO):
                w[r + k] = 0.0
            w[r + 8] = 1.0  # the default normal (0, 0, 1)
            kind = int(c[s0])
            if kind == _REMOVED:
                continue
            slot, joint = int(c[s0 + 1]), int(c[s0 + 2])
            r00, r10, r20 = poses[joint, 0], poses[joint, 1], poses[joint, 2]
            r01, r11, r21 = poses[joint, 3], poses[joint, 4], poses[joint, 5]
            r02, r12, r22 = poses[joint, 6], poses[joint, 7], poses[joint, 8]
            o0, o1, o2 = poses[joint, 9], poses[joint, 10], poses[joint, 11]
            x, y, z = c[s0 + 3], c[s0 + 4], c[s0 + 5]
            ax = r00 * x + r01 * y + r02 * z + o0
            ay = r10 * x + r11 * y + r12 * z + o1
            az = r20 * x + r21 * y + r22 * z + o2
            rad = c[s0 + 9]
            n0, n1, n2, off = c[s0 + 10], c[s0 + 11], c[s0 + 12], c[s0 + 13]
            bounded = c[s0 + 20] > 0.0
            u0, u1, u2 = c[s0 + 21], c[s0 + 22], c[s0 + 23]
            w0, w1, w2 = c[s0 + 24], c[s0 + 25], c[s0 + 26]
            c0, c1, c2 = c[s0 + 27], c[s0 + 28], c[s0 + 29]
            hu, hw = c[s0 + 30], c[s0 + 31]
            if kind == _SPHERE_PLANE:
                d = n0 * ax + n1 * ay + n2 * az - off - rad
                px, py, pz = ax - rad * n0, ay - rad * n1, az - rad * n2
                if bounded:
                    dx, dy, dz = ax - c0, ay - c1, az - c2
                    if (
                        abs(u0 * dx + u1 * dy + u2 * dz) > hu
                        or abs(w0 * dx + w1 * dy + w2 * dz) > hw
                    ):
                        d = math.inf
            elif kind == _CAPSULE_PLANE:
                x, y, z = c[s0 + 6], c[s0 + 7], c[s0 + 8]
                bx = r00 * x + r01 * y + r02 * z + o0
                by = r10 * x + r11 * y + r12 * z + o1
                bz = r20 * x + r21 * y + r22 * z + o2
                lo, hi = 0.0, 1.0
                if bounded:  # Liang–Barsky clipping of the axis to the patch
                    dx, dy, dz = ax - c0, ay - c1, az - c2
                    ex, ey, ez = bx - c0, by - c1, bz - c2
                    ua = u0 * dx + u1 * dy + u2 * dz
                    wa = w0 * dx + w1 * dy + w2 * dz
                    ub = u0 * ex + u1 * ey + u2 * ez
                    wb = w0 * ex + w1 * ey + w2 * ez
                    for axis in range(2):
                        p0 = ua if axis == 0 else wa
                        dp = (ub - ua) if axis == 0 else (wb - wa)
                        half = hu if axis == 0 else hw
                        if dp == 0.0:
                            if p0 > half or p0 < -half:
                                lo = hi = -1.0
                                break
                            continue
                        t1 = (-half - p0) / dp
                        t2 = (half - p0) / dp
                        if t1 > t2:
                            t1, t2 = t2, t1
                        if t1 > lo:
                            lo = t1
                        if t2 < hi:
                            hi = t2
                        if lo > hi:
                            lo = hi = -1.0
                            break
                if lo < 0.0:  # the bounded patch is missed
                    d, sp = math.inf, 0.0
                else:
                    da = n0 * ax + n1 * ay + n2 * az - off - rad
                    db = n0 * bx + n1 * by + n2 * bz - off - rad
                    if bounded:
                        da, db = da + lo * (db - da), da + hi * (db - da)
                    hh = 0.5 * (da - db)  # wbc.geometry.line_contact
                    root = math.sqrt(hh * hh + band * band)
                    d = 0.5 * (da + db) - root + band
                    sp = 0.5 if root <= 0.0 else 0.5 + 0.5 * hh / root
                    sp = lo + sp * (hi - lo)
                px = ax + sp * (bx - ax) - rad * n0
                py = ay + sp * (by - ay) - rad * n1
                pz = az + sp * (bz - az) - rad * n2
            else:  # boxes
                if kind == _SPHERE_BOX:
                    qx, qy, qz = ax, ay, az
                else:
                    x, y, z = c[s0 + 6], c[s0 + 7], c[s0 + 8]
                    bx = r00 * x + r01 * y + r02 * z + o0
                    by = r10 * x + r11 * y + r12 * z + o1
                    bz = r20 * x + r21 * y + r22 * z + o2
                    sp = _capsule_box_s(c, s0, ax, ay, az, bx, by, bz)
                    qx = ax + sp * (bx - ax)
                    qy = ay + sp * (by - ay)
                    qz = az + sp * (bz - az)
                d, n0, n1, n2 = _box_closest(c, s0, qx, qy, qz)
                d = d - rad
                px, py, pz = qx - rad * n0, qy - rad * n1, qz - rad * n2
            w[r + 3], w[r + 4], w[r + 5] = px, py, pz
            w[r + 6], w[r + 7], w[r + 8] = n0, n1, n2
            if d >= 0.0:
                continue
            w[r + 11] = 1.0
            delta = -d
            w[r + 9] = delta
            tw = otw + slot * 6
            if w[oact + slot] == 0.0:  # spatial velocity of the link at the world origin
                w[oact + slot] = 1.0
                m0 = o_mask + slot * nv
                for k in range(6):
                    acc = 0.0
                    for col in range(nv):
                        if c[m0 + col] > 0.0:
                            acc += J[k, col] * w[ov + col]
                    w[tw + k] = acc
                    w[owr + slot * 6 + k] = 0.0
            vx = w[tw] + w[tw + 4] * pz - w[tw + 5] * py
            vy = w[tw + 1] + w[tw + 5] * px - w[tw + 3] * pz
            vz = w[tw + 2] + w[tw + 3] * py - w[tw + 4] * px
            vn = n0 * vx + n1 * vy + n2 * vz
            k_n, c_n = c[s0 + 14], c[s0 + 15]
            f_n = k_n * delta - c_n * vn  # δ̇ = −nᵀ v_p
            if f_n < 0.0:
                f_n = 0.0
            energy += 0.5 * k_n * delta * delta
            Fx, Fy, Fz = f_n * n0, f_n * n1, f_n * n2  # environment on robot
            vtx, vty, vtz = vx - vn * n0, vy - vn * n1, vz - vn * n2
            w[r + 10] = math.sqrt(vtx * vtx + vty * vty + vtz * vtz)
            mu = c[s0 + 16]
            if mu > 0.0:
                mu_s, k_t, c_t = c[s0 + 17], c[s0 + 18], c[s0 + 19]
                a = oanc + i * 4
                if w[a] == 0.0:
                    ex = ey = ez = 0.0
                else:
                    ex, ey, ez = px - w[a + 1], py - w[a + 2], pz - w[a + 3]
                    en = n0 * ex + n1 * ey + n2 * ez
                    ex, ey, ez = ex - en * n0, ey - en * n1, ez - en * n2
                Tx = -k_t * ex - c_t * vtx
                Ty = -k_t * ey - c_t * vty
                Tz = -k_t * ez - c_t * vtz
                mag = math.sqrt(Tx * Tx + Ty * Ty + Tz * Tz)
                if mag <= mu_s * f_n:
                    w[r + 12] = 1.0
                    w[r + 10] = 0.0  # a sticking contact does not slide
                else:  # slide: kinetic force along the trial direction, drag the anchor
                    scale = mu * f_n / mag
                    Tx, Ty, Tz = scale * Tx, scale * Ty, scale * Tz
                    if k_t > 0.0:
                        ex, ey, ez = -Tx / k_t, -Ty / k_t, -Tz / k_t
                    else:
                        ex = ey = ez = 0.0
                w[r + 13] = 1.0
                w[r + 14], w[r + 15], w[r + 16] = px - ex, py - ey, pz - ez
                energy += 0.5 * k_t * (ex * ex + ey * ey + ez * ez)
                Fx, Fy, Fz = Fx + Tx, Fy + Ty, Fz + Tz
            w[r], w[r + 1], w[r + 2] = -Fx, -Fy, -Fz
            wr = owr + slot * 6  # wrench about the world origin: (F, p × F)
            w[wr] += Fx
            w[wr + 1] += Fy
            w[wr + 2] += Fz
            w[wr + 3] += py * Fz - pz * Fy
            w[wr + 4] += pz * Fx - px * Fz
            w[wr + 5] += px * Fy - py * Fx
        w[0] = energy
        # τ_ext = Σ_slots J⁰ᵀ w over each slot's supporting columns; the slot supported by every
        # column first when at most two slots carry a wrench (the Python path's order)
        for col in range(nv):
            w[ote + col] = 0.0
        full = int(c[_FULL])
        n_act = 0
        for s in range(ns):
            if w[oact + s] > 0.0:
                n_act += 1
        first = full if (full >= 0 and w[oact + full] > 0.0 and n_act <= 2) else -1
        for step in range(ns + 1):
            if step == 0:
                s = first
            else:
                s = step - 1
                if s == first:
                    continue
            if s < 0 or w[oact + s] == 0.0:
                continue
            m0 = o_mask + s * nv
            wr = owr + s * 6
            for col in range(nv):
                if c[m0 + col] > 0.0:
                    acc = 0.0
                    for k in range(6):
                        acc += J[k, col] * w[wr + k]
                    w[ote + col] += acc
    if mode & STORE:  # the state check of the period's end: max |v| (NaN if any), q finite
        speed = 0.0
        for i in range(nv):
            x = abs(w[ov + i])
            if x > speed or x != x:
                speed = x
                if x != x:
                    break
        w[1] = speed
        oq = int(c[_O_Q])
        finite = 1.0
        for i in range(nq):
            if not math.isfinite(w[oq + i]):
                finite = 0.0
        w[2] = finite
    if not mode & ADVANCE:
        return 0
    # the substep's torque: τ_cmd + τ_ext + joint friction at v
    otc = int(c[_O_TCMD])
    for col in range(nv):
        w[otau + col] = w[otc + col] + w[ote + col]
    act0 = int(c[_ACT0])
    has_visc, has_coul = c[_HAS_VISC] > 0.0, c[_HAS_COUL] > 0.0
    if has_visc or has_coul:
        o_visc, o_coul = int(c[_O_VISC]), int(c[_O_COUL])
        inv_vc = c[_INV_VC]
        for col in range(act0, nv):
            vc = w[ov + col]
            f = c[o_visc + col] * vc if has_visc else 0.0
            if has_coul:
                f -= c[o_coul + col] * math.tanh(vc * inv_vc)
            w[otau + col] += f
    # q̈ = M⁻¹ (τ − b) by the tree's sparse factorisation M = Lᵀ L (L lower triangular, its row
    # k nonzero only at k's ancestors in the tree: Featherstone's LTL), then two tree solves
    om, ob, ol, oa = int(c[_O_M]), int(c[_O_B]), int(c[_O_L]), int(c[_O_A])
    onanc, oancs = int(c[_O_NANC]), int(c[_O_ANCS])
    for k in range(nv):
        w[ol + k * nv + k] = w[om + k * nv + k]
        for t in range(int(c[onanc + k])):
            i = int(c[oancs + k * nv + t])
            w[ol + k * nv + i] = w[om + k * nv + i]
    for k in range(nv - 1, -1, -1):
        dkk = w[ol + k * nv + k]
        if not (dkk > 0.0):
            return 1
        dkk = math.sqrt(dkk)
        w[ol + k * nv + k] = dkk
        nk = int(c[onanc + k])
        ak = oancs + k * nv
        for t in range(nk):
            w[ol + k * nv + int(c[ak + t])] /= dkk
        for t in range(nk):  # the ancestors of i = anc[k, t] are anc[k, t + 1:]
            i = int(c[ak + t])
            lki = w[ol + k * nv + i]
            for s_ in range(t, nk):
                j = int(c[ak + s_])
                w[ol + i * nv + j] -= lki * w[ol + k * nv + j]
    for i in range(nv):
        w[oa + i] = w[otau + i] - w[ob + i]
    for i in range(nv - 1, -1, -1):  # Lᵀ z = τ − b
        zi = w[oa + i] / w[ol + i * nv + i]
        w[oa + i] = zi
        for t in range(int(c[onanc + i])):
            j = int(c[oancs + i * nv + t])
            w[oa + j] -= w[ol + i * nv + j] * zi
    for i in range(nv):  # L q̈ = z
        acc = w[oa + i]
        for t in range(int(c[onanc + i])):
            j = int(c[oancs + i * nv + t])
            acc -= w[ol + i * nv + j] * w[oa + j]
        w[oa + i] = acc / w[ol + i * nv + i]
    h = c[_H_STEP]
    for i in range(nv):
        w[ov + i] = w[ov + i] + h * w[oa + i]
    if c[_SIMPLE] > 0.0:
        oq = int(c[_O_Q])
        for i in range(nq):
            w[oq + i] = w[oq + i] + h * w[ov + i]
    return 0


def sensor_layout(m: int, n_pairs: int, n_wrench: int) -> dict[str, tuple[int, int]]:
    """Offsets of the constants and work arrays of :func:`sensors`.

    Constants: header (m, P, S, then the block starts below), per channel (pair, bias, normal
    (3), sliding variance, 1/sliding speed ref, has sliding growth, its six-axis sensor or −1),
    the channel projection (m × P), per six-axis sensor (moment arm², has sliding growth,
    sliding variance, 1/speed ref, fixed to the environment, frame id, origin (3), unused) and
    its projection (S × P). Work: the base variance of every channel and six-axis sensor at t
    (from the caller), the normal draws (m + 6 S, from the caller), then the outputs: true
    readings (m), readings (m), variances (m), wrenches (6 S), their variances (6 S) and the
    sensor poses (S × 12: rotation row-major, origin).
    """
    const = _offsets(
        (
            ("header", 16),
            ("chan", m * 9),
            ("proj", m * n_pairs),
            ("sens", n_wrench * 10),
            ("wproj", n_wrench * n_pairs),
        )
    )
    work = _offsets(
        (
            ("base", m + n_wrench),
            ("z", m + 6 * n_wrench),
            ("true", m),
            ("sample", m),
            ("var", m),
            ("wrench", 6 * n_wrench),
            ("wvar", 6 * n_wrench),
            ("poses", 12 * n_wrench),
        )
    )
    out = {f"c_{k}": v for k, v in const.items()}
    out.update({f"w_{k}": v for k, v in work.items()})
    return out


#: the blocks whose starts follow (m, P, S) in the header of :func:`sensors`' constants
SENSOR_HEADER = (
    "c_chan", "c_proj", "c_sens", "c_wproj",
    "w_base", "w_z", "w_true", "w_sample", "w_var", "w_wrench", "w_wvar", "w_poses",
)  # fmt: skip


@jit
def _variance(base, sliding, sv, inv_ref, speed):
    """:meth:`wbc.plant.sensors.ForceNoise.variance_at` from the base variance at t."""
    if sliding == 0.0:
        return base
    ratio = speed * inv_ref
    return base + (sv - base) * (ratio if ratio < 1.0 else 1.0)


@jit
def sensors(c, table, frames, w):
    """One tick's true and noisy force readings and six-axis wrenches, in place in ``w``.

    ``table`` is the contact results (P × NO flat: :data:`NO` columns per pair), ``frames``
    pinocchio's frame placements (nframes, 12: rotation column-major, translation), read for
    the wrist sensors' poses (the caller updates their frames).
    """
    m, P, S = int(c[0]), int(c[1]), int(c[2])
    oc, op, osn, owp = int(c[3]), int(c[4]), int(c[5]), int(c[6])
    ob, oz, otr, osa = int(c[7]), int(c[8]), int(c[9]), int(c[10])
    ova, owr, owv, ops = int(c[11]), int(c[12]), int(c[13]), int(c[14])
    # true readings nᵢᵀ Σⱼ proj[i, j] Fⱼ, and the noisy, biased ones
    for i in range(m):
        ch = oc + i * 9
        n0, n1, n2 = c[ch + 2], c[ch + 3], c[ch + 4]
        acc = 0.0
        for j in range(P):
            pj = c[op + i * P + j]
            if pj != 0.0:
                r = j * NO
                acc += pj * (table[r] * n0 + table[r + 1] * n1 + table[r + 2] * n2)
        w[otr + i] = acc
        speed = table[int(c[ch]) * NO + 10]
        var = _variance(w[ob + i], c[ch + 7], c[ch + 5], c[ch + 6], speed)
        w[ova + i] = var
        w[osa + i] = acc + c[ch + 1] + w[oz + i] * math.sqrt(var)
    # six-axis sensors: the wrench of the carried contacts about the sensor origin, sensor axes
    for k in range(S):
        s0 = osn + k * 10
        pk = ops + k * 12
        if c[s0 + 4] > 0.0:  # fixed to the environment: world axes
            for e in range(9):
                w[pk + e] = 1.0 if e % 4 == 0 else 0.0
            w[pk + 9], w[pk + 10], w[pk + 11] = c[s0 + 6], c[s0 + 7], c[s0 + 8]
        else:
            f = int(c[s0 + 5])
            for a in range(3):
                for b in range(3):
                    w[pk + 3 * a + b] = frames[f, 3 * b + a]
            w[pk + 9], w[pk + 10], w[pk + 11] = frames[f, 9], frames[f, 10], frames[f, 11]
        ox, oy, oz_ = w[pk + 9], w[pk + 10], w[pk + 11]
        F0 = F1 = F2 = M0 = M1 = M2 = 0.0
        speed = 0.0
        carried = False
        for j in range(P):
            pj = c[owp + k * P + j]
            if pj == 0.0:
                continue
            r = j * NO
            f0, f1, f2 = table[r], table[r + 1], table[r + 2]
            r0, r1, r2 = table[r + 3] - ox, table[r + 4] - oy, table[r + 5] - oz_
            F0 += pj * f0
            F1 += pj * f1
            F2 += pj * f2
            M0 += pj * (r1 * f2 - r2 * f1)
            M1 += pj * (r2 * f0 - r0 * f2)
            M2 += pj * (r0 * f1 - r1 * f0)
            sj = table[r + 10]
            if not carried or sj > speed:
                speed = sj
            carried = True
        var = _variance(w[ob + m + k], c[s0 + 1], c[s0 + 2], c[s0 + 3], speed)
        mvar = var * c[s0]
        wk = owr + 6 * k
        zk = oz + m + 6 * k
        for a in range(3):  # Rᵀ F, Rᵀ M
            ra0, ra1, ra2 = w[pk + a], w[pk + 3 + a], w[pk + 6 + a]
            w[wk + a] = (ra0 * F0 + ra1 * F1 + ra2 * F2) + w[zk + a] * math.sqrt(var)
            w[wk + 3 + a] = (ra0 * M0 + ra1 * M1 + ra2 * M2) + w[zk + 3 + a] * math.sqrt(mvar)
            w[owv + 6 * k + a] = var
            w[owv + 6 * k + 3 + a] = mvar
    # a channel of a six-axis sensor reads its sensor's noisy force on its normal
    for i in range(m):
        ch = oc + i * 9
        k = int(c[ch + 8])
        if k < 0:
            continue
        pk = ops + k * 12
        wk = owr + 6 * k
        g0 = w[pk] * w[wk] + w[pk + 1] * w[wk + 1] + w[pk + 2] * w[wk + 2]
        g1 = w[pk + 3] * w[wk] + w[pk + 4] * w[wk + 1] + w[pk + 5] * w[wk + 2]
        g2 = w[pk + 6] * w[wk] + w[pk + 7] * w[wk + 1] + w[pk + 8] * w[wk + 2]
        w[osa + i] = c[ch + 2] * g0 + c[ch + 3] * g1 + c[ch + 4] * g2 + c[ch + 1]
        w[ova + i] = w[owv + 6 * k]
    return 0


def signatures() -> dict[str, tuple[object, tuple[object, ...]]]:
    """Each kernel of this module and its one signature."""
    from numba import types

    f8, i8 = types.float64, types.int64

    def ro(nd: int) -> object:
        return types.Array(f8, nd, "A", readonly=True)

    def rw(nd: int) -> object:
        return types.Array(f8, nd, "C")

    return {
        "substep": (substep, (ro(1), ro(2), ro(2), ro(2), ro(1), rw(1), i8)),
        "sensors": (sensors, (ro(1), ro(1), ro(2), rw(1))),
    }
