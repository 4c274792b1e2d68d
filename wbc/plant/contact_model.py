"""Compliant contact law of the plant: normal spring-damper and Coulomb friction with stiction.

Normal force (per active pair, penetration δ ≥ 0, penetration rate δ̇ = −nᵀ v_p)::

    f_n = max(0, k δ + c δ̇)                      [N], never pulling

Friction: a *stiction-anchor* (single-bristle) model. When a pair comes into contact an anchor
point is dropped on the surface. While the contact sticks, the tangential force is a spring-damper
towards the anchor::

    F_trial = −k_t e_t − c_t v_t,   e_t = P_t (p − a),   P_t = I − n nᵀ

If |F_trial| ≤ μ_s f_n the contact sticks and F_t = F_trial (the tip moves only by the elastic
pre-sliding |F_t|/k_t, a few µm to mm). Otherwise it slides: F_t = μ f_n F_trial/|F_trial| and
the anchor is dragged so that the spring alone carries the slip force, e_t ← −F_t/k_t. This model
really sticks below μ_s f_n (no creep: the velocity decays to zero, unlike a velocity-regularised
Coulomb model, which creeps at any push) and slides above it; kinetic friction is exactly μ f_n.
Its stiffness must be resolved by the integrator (k_t ≈ k is fine at 5 kHz for link masses
≥ 0.01 kg, see :mod:`wbc.plant.simulator`).

The sphere– and capsule–plane rules are :mod:`wbc.geometry`'s (shared with the controller's
estimators); the box helpers here return, for one pair, the signed distance (negative =
penetration), the normal (world, out of the surface toward the robot) and the contact point on
the robot body.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from wbc.plant.surfaces import Box

__all__ = [
    "capsule_box",
    "normal_force",
    "sphere_box",
    "stiction_friction",
]

_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


def normal_force(penetration: float, penetration_rate: float, k: float, c: float) -> float:
    """Normal force magnitude f_n = max(0, k δ + c δ̇) [N].

    Args:
        penetration: δ [m] (≥ 0 when in contact).
        penetration_rate: δ̇ [m/s] (positive when pressing in).
        k: stiffness [N/m].
        c: damping [N·s/m].
    """
    f = k * penetration + c * penetration_rate
    return f if f > 0.0 else 0.0


def stiction_friction(
    e_t: NDArray[np.float64],
    v_t: NDArray[np.float64],
    f_n: float,
    k_t: float,
    c_t: float,
    mu: float,
    mu_s: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64], bool]:
    """Friction force of the stiction-anchor model (module docstring).

    Args:
        e_t: tangential displacement of the contact point from its anchor [m], world, shape (3,).
        v_t: tangential velocity of the contact point [m/s], world, shape (3,).
        f_n: normal force magnitude [N] (≥ 0).
        k_t: stiction spring stiffness [N/m].
        c_t: stiction spring damping [N·s/m].
        mu: kinetic coefficient μ.
        mu_s: static coefficient μ_s ≥ μ.

    Returns:
        (F_t, e_t_new, sticking): the tangential force the ENVIRONMENT exerts ON the robot [N]
        (world, shape (3,)), the displacement from the (possibly dragged) anchor [m], and whether
        the contact sticks.
    """
    F_trial = -k_t * e_t - c_t * v_t
    mag = math.sqrt(float(F_trial @ F_trial))
    if mag <= mu_s * f_n:
        return F_trial, e_t, True
    F_t = (mu * f_n / mag) * F_trial
    e_new = F_t * (-1.0 / k_t) if k_t > 0.0 else np.zeros(3)
    return F_t, e_new, False


def sphere_box(
    c: NDArray[np.float64], r: float, box: Box
) -> tuple[float, NDArray[np.float64], NDArray[np.float64]]:
    """Sphere (centre ``c`` world, radius ``r``) against a solid box.

    Returns:
        (distance [m], outward normal (3,), deepest sphere point (3,) world).
    """
    d, n = box.closest(c)
    return d - r, n, c - r * n


def capsule_box(
    a: NDArray[np.float64], b: NDArray[np.float64], r: float, box: Box, iterations: int = 30
) -> tuple[float, NDArray[np.float64], NDArray[np.float64], float]:
    """Capsule (axis a–b world, radius ``r``) against a solid box.

    The signed distance of a convex set is a convex function, so its restriction to the axis is
    convex in s (the search uses a monotone transform of it: squared distance outside, minus the
    depth inside, both unimodal along a line); golden-section search finds the deepest axis point
    (to 0.618^iterations of the length) in plain floats, ≈ 10× the cost of the plane case. The
    contact point is the deepest point (no line-contact smoothing).

    Returns:
        (distance [m], outward normal (3,), point on the capsule (3,) world, s ∈ [0, 1]).
    """
    R = box.T_world_box[:3, :3]
    c = box.T_world_box[:3, 3]
    a0, a1, a2 = (R.T @ (a - c)).tolist()  # axis ends in box coordinates
    b0, b1, b2 = (R.T @ (b - c)).tolist()
    d0, d1, d2 = b0 - a0, b1 - a1, b2 - a2
    h0, h1, h2 = box.half_extents.tolist()

    def sd2(s: float) -> float:
        # a monotone stand-in for the signed distance: squared outside, −depth inside
        x, y, z = a0 + s * d0, a1 + s * d1, a2 + s * d2
        ex, ey, ez = abs(x) - h0, abs(y) - h1, abs(z) - h2
        if ex <= 0.0 and ey <= 0.0 and ez <= 0.0:
            return max(ex, ey, ez)
        ex, ey, ez = max(ex, 0.0), max(ey, 0.0), max(ez, 0.0)
        return ex * ex + ey * ey + ez * ez

    lo, hi = 0.0, 1.0
    x1 = hi - _GOLDEN * (hi - lo)
    x2 = lo + _GOLDEN * (hi - lo)
    f1, f2 = sd2(x1), sd2(x2)
    for _ in range(iterations):
        if f1 <= f2:
            hi, x2, f2 = x2, x1, f1
            x1 = hi - _GOLDEN * (hi - lo)
            f1 = sd2(x1)
        else:
            lo, x1, f1 = x1, x2, f2
            x2 = lo + _GOLDEN * (hi - lo)
            f2 = sd2(x2)
    best = min((0.0, 0.5 * (lo + hi), 1.0), key=sd2)
    axis_point = a + best * (b - a)
    d, n = box.closest(axis_point)
    return d - r, n, axis_point - r * n, best
