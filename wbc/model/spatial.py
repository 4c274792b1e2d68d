"""Spatial kinematics of frames and points fixed on them, as plain floats and small arrays."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def _skew(r: Array) -> Array:
    x, y, z = r.tolist()
    return np.array(((0.0, -z, y), (z, 0.0, -x), (-y, x, 0.0)))


def cross(a: Array, b: Array) -> Array:
    """Cross product of two 3-vectors, in Python floats (cheaper than np.cross for one pair)."""
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    return np.array((a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0))


@dataclass(frozen=True)
class PointKinematics:
    """Kinematics of a point fixed on a link, world axes (LOCAL_WORLD_ALIGNED).

    Attributes:
        position: world position [m], shape (3,).
        J: linear Jacobian, shape (3, nv).
        velocity: world velocity J q̇ [m/s], shape (3,).
        drift: J̇ q̇, the classical acceleration at q̈ = 0 [m/s²], shape (3,).

    """

    position: Array
    J: Array
    velocity: Array
    drift: Array


class FrameKinematics:
    """Everything about one frame at one snapshot, as plain floats for scalar arithmetic.

    The hot path (contact rows, point tasks) works on a handful of 3-vectors per frame, where a
    numpy call costs more than the arithmetic; these lists are read once per frame and tick.
    All quantities are LOCAL_WORLD_ALIGNED (world axes, at the frame origin).

    Attributes:
        R: R_world_frame, row-major nested list, shape (3, 3).
        o: p_world_frame [m], shape (3,).
        velocity: spatial velocity of the origin [m/s; rad/s], shape (6,).
        drift: J̇q̇ of the origin (classical acceleration at q̈ = 0) [m/s²; rad/s²], shape (6,).
        J: frame Jacobian [lin; ang], read-only array of shape (6, nv).

    """

    __slots__ = ("R", "_J", "_jacobian", "drift", "o", "velocity")

    def __init__(
        self,
        R: list[list[float]],
        o: list[float],
        velocity: list[float],
        drift: list[float],
        J: Array | None = None,
        *,
        jacobian: Callable[[], Array] | None = None,
    ) -> None:
        self.R = R
        self.o = o
        self.velocity = velocity
        self.drift = drift
        self._J = J
        self._jacobian = jacobian

    @property
    def J(self) -> Array:
        """Frame Jacobian [lin; ang], LOCAL_WORLD_ALIGNED, read-only, shape (6, nv)."""
        if self._J is None:
            if self._jacobian is None:
                raise AttributeError("FrameKinematics built without a Jacobian")
            self._J = self._jacobian()
        return self._J

    def rotate(self, p: list[float]) -> list[float]:
        """R_world_frame p for a 3-vector in frame coordinates, as a list."""
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = self.R
        x, y, z = p
        return [
            r00 * x + r01 * y + r02 * z,
            r10 * x + r11 * y + r12 * z,
            r20 * x + r21 * y + r22 * z,
        ]

    def position(self, p: list[float]) -> list[float]:
        """World position [m] of the point ``p`` given in frame coordinates, as a list."""
        r, o = self.rotate(p), self.o
        return [r[0] + o[0], r[1] + o[1], r[2] + o[2]]

    def to_frame(self, x: list[float]) -> list[float]:
        """Frame coordinates of the world point ``x`` [m]: R_world_frameᵀ (x − o), as a list."""
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = self.R
        d0, d1, d2 = x[0] - self.o[0], x[1] - self.o[1], x[2] - self.o[2]
        return [
            r00 * d0 + r10 * d1 + r20 * d2,
            r01 * d0 + r11 * d1 + r21 * d2,
            r02 * d0 + r12 * d1 + r22 * d2,
        ]

    def point_velocity(self, r: list[float]) -> list[float]:
        """World velocity [m/s] of the point at ``r`` from the origin (world axes): v_o + ω × r."""
        v0, v1, v2, w0, w1, w2 = self.velocity
        return [v0 + w1 * r[2] - w2 * r[1], v1 + w2 * r[0] - w0 * r[2], v2 + w0 * r[1] - w1 * r[0]]


def point_rows(
    ft: FrameKinematics, r: list[float], dirs: list[list[float]]
) -> tuple[list[list[float]], list[float], list[float]]:
    """Rows ``dᵀ J_p`` of a point fixed on a frame, as 6-vector weights on the frame's terms.

    For a world direction d and the point at ``r = p − o`` (world axes, from the frame origin),
    ``dᵀ J_p = [d; r × d]ᵀ J`` (J the frame Jacobian, LOCAL_WORLD_ALIGNED); the velocity of the
    row is ``[d; r × d]ᵀ v`` and its drift (classical acceleration at q̈ = 0)
    ``dᵀ(a_o + α × r + ω × (ω × r)) = [d; r × d]ᵀ a + (d·ω)(ω·r) − (d·r)|ω|²``.

    Args:
        ft: the frame's terms at the snapshot.
        r: R_world_frame p_frame [m], shape (3,).
        dirs: world unit directions d, shape (k, 3).

    Returns:
        (weights (k, 6), velocity [m/s] (k,), drift [m/s²] (k,)).

    """
    r0, r1, r2 = r
    v0, v1, v2, w0, w1, w2 = ft.velocity
    a0, a1, a2, al0, al1, al2 = ft.drift
    wr = w0 * r0 + w1 * r1 + w2 * r2
    ww = w0 * w0 + w1 * w1 + w2 * w2
    weights, vel, drift = [], [], []
    for d0, d1, d2 in dirs:
        c0, c1, c2 = r1 * d2 - r2 * d1, r2 * d0 - r0 * d2, r0 * d1 - r1 * d0  # r × d
        weights.append([d0, d1, d2, c0, c1, c2])
        vel.append(d0 * v0 + d1 * v1 + d2 * v2 + c0 * w0 + c1 * w1 + c2 * w2)
        drift.append(
            d0 * a0
            + d1 * a1
            + d2 * a2
            + c0 * al0
            + c1 * al1
            + c2 * al2
            + (d0 * w0 + d1 * w1 + d2 * w2) * wr
            - (d0 * r0 + d1 * r1 + d2 * r2) * ww
        )
    return weights, vel, drift


FrameState = tuple[list[list[float]], list[float], list[float], list[float]]
"""(R_world_frame (3, 3), p_world_frame [m] (3,), V, Ȧ) of one frame at one snapshot, as lists.

V = J_world v is the spatial velocity of the frame's body in world coordinates, taken at the
world origin [m/s; rad/s]; Ȧ = J̇_world v its spatial acceleration at q̈ = 0 [m/s²; rad/s²].
"""


def point_state(
    fr: FrameState, p_frame: list[float]
) -> tuple[list[float], list[float], list[float]]:
    """World position, velocity and classical acceleration at q̈ = 0 of a point fixed on a frame.

    With (v_O, ω) = V and (a_O, α) = Ȧ (world, at the origin): p = o + R p_frame,
    ṗ = v_O + ω × p, p̈ = a_O + α × p + ω × ṗ.

    Args:
        fr: the frame's state.
        p_frame: the point in frame coordinates [m], shape (3,).

    Returns:
        (p [m], ṗ [m/s], p̈ [m/s²]) in world coordinates, each a list of 3 floats.

    """
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = fr[0]
    o0, o1, o2 = fr[1]
    v0, v1, v2, w0, w1, w2 = fr[2]
    a0, a1, a2, b0, b1, b2 = fr[3]
    x, y, z = p_frame
    p0 = o0 + (r00 * x + r01 * y + r02 * z)
    p1 = o1 + (r10 * x + r11 * y + r12 * z)
    p2 = o2 + (r20 * x + r21 * y + r22 * z)
    u0 = v0 + (w1 * p2 - w2 * p1)
    u1 = v1 + (w2 * p0 - w0 * p2)
    u2 = v2 + (w0 * p1 - w1 * p0)
    return (
        [p0, p1, p2],
        [u0, u1, u2],
        [
            a0 + (b1 * p2 - b2 * p1) + (w1 * u2 - w2 * u1),
            a1 + (b2 * p0 - b0 * p2) + (w2 * u0 - w0 * u2),
            a2 + (b0 * p1 - b1 * p0) + (w0 * u1 - w1 * u0),
        ],
    )


def _lwa(fr: FrameState) -> tuple[list[float], list[float]]:
    """LOCAL_WORLD_ALIGNED velocity and classical acceleration of the frame origin, (6,) each."""
    o0, o1, o2 = fr[1]
    v0, v1, v2, w0, w1, w2 = fr[2]
    a0, a1, a2, b0, b1, b2 = fr[3]
    u0 = v0 + (w1 * o2 - w2 * o1)
    u1 = v1 + (w2 * o0 - w0 * o2)
    u2 = v2 + (w0 * o1 - w1 * o0)
    return [u0, u1, u2, w0, w1, w2], [
        a0 + (b1 * o2 - b2 * o1) + (w1 * u2 - w2 * u1),
        a1 + (b2 * o0 - b0 * o2) + (w2 * u0 - w0 * u2),
        a2 + (b0 * o1 - b1 * o0) + (w0 * u1 - w1 * u0),
        b0,
        b1,
        b2,
    ]


FrameTerms = FrameKinematics
"""Former name of :class:`FrameKinematics`."""
PointTerms = PointKinematics
"""Former name of :class:`PointKinematics`."""
