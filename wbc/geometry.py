"""Contact geometry: the robot's spheres and capsules, and their rules against a plane.

Spheres (tool tips) and capsules (links) are attached to robot frames; their coordinates are in
the frame named by ``frame`` (a pinocchio frame of the model). The sphere–plane and
capsule–plane rules (signed gap, contact point, the smoothed line contact of a capsule lying on
a plane) live here once: the plant's contact model (:mod:`wbc.plant.simulator`) and the
controller's estimators (:mod:`wbc.estimation`) both call them, so an exact model gives the
controller the plant's numbers. The gap of a point (x, y, z) padded by r to the plane
(unit normal n, offset nᵀp₀) is always :func:`plane_gap`, n·x − nᵀp₀ − r.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from wbc.errors import ConfigError

__all__ = [
    "Capsule",
    "Geometry",
    "PlaneLike",
    "Sphere",
    "capsule_plane",
    "clip_to_rectangle",
    "expand_robot_info",
    "from_robot_info",
    "line_contact",
    "plane_gap",
    "sphere_plane",
]


def _point(name: str, field: str, value: object) -> NDArray[np.float64]:
    arr = np.asarray(value, dtype=np.float64).reshape(-1)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ConfigError(
            f"geometry '{name}': expected a finite 3-vector, got {value!r}", field=field
        )
    arr = arr.copy()
    arr.setflags(write=False)
    return arr


def _radius(name: str, radius: float) -> float:
    if not (np.isfinite(radius) and radius >= 0.0):
        raise ConfigError(
            f"geometry '{name}': radius must be ≥ 0 [m], got {radius}", field="radius"
        )
    return float(radius)


@dataclass(frozen=True, eq=False)
class Sphere:
    """A sphere rigidly attached to a robot frame (e.g. a tool tip).

    Attributes:
        name: unique geometry name.
        frame: pinocchio frame it is attached to.
        center: sphere centre in ``frame`` coordinates [m], shape (3,).
        radius: sphere radius [m] (≥ 0).
    """

    name: str
    frame: str
    center: NDArray[np.float64]
    radius: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _point(self.name, "center", self.center))
        object.__setattr__(self, "radius", _radius(self.name, self.radius))


@dataclass(frozen=True, eq=False)
class Capsule:
    """A capsule (segment p0–p1 swept by a sphere of ``radius``) attached to a robot frame.

    Attributes:
        name: unique geometry name.
        frame: pinocchio frame it is attached to.
        p0: first end of the axis segment in ``frame`` coordinates [m], shape (3,).
        p1: second end of the axis segment in ``frame`` coordinates [m], shape (3,).
        radius: capsule radius [m] (≥ 0).
    """

    name: str
    frame: str
    p0: NDArray[np.float64]
    p1: NDArray[np.float64]
    radius: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "p0", _point(self.name, "p0", self.p0))
        object.__setattr__(self, "p1", _point(self.name, "p1", self.p1))
        object.__setattr__(self, "radius", _radius(self.name, self.radius))
        if np.linalg.norm(self.p1 - self.p0) < 1e-9:
            raise ConfigError(
                f"geometry '{self.name}': capsule ends coincide; use a Sphere", field="p1"
            )


Geometry = Sphere | Capsule
"""Any robot contact geometry."""


def from_robot_info(entry: dict) -> Geometry:
    """Build a geometry from one ``contact_geometry`` entry of a robot.yaml.

    Args:
        entry: mapping with ``name``, ``frame``, ``shape`` (``sphere`` | ``capsule``), ``radius``,
            and for a sphere an optional ``center`` (default origin), for a capsule ``from`` and
            ``to`` (frame coordinates [m]).
    """
    shape = entry.get("shape")
    name = str(entry.get("name", ""))
    if shape == "sphere":
        return Sphere(
            name=name,
            frame=str(entry["frame"]),
            center=np.asarray(entry.get("center", entry.get("from", [0.0, 0.0, 0.0]))),
            radius=float(entry["radius"]),
        )
    if shape == "capsule":
        return Capsule(
            name=name,
            frame=str(entry["frame"]),
            p0=np.asarray(entry["from"]),
            p1=np.asarray(entry["to"]),
            radius=float(entry["radius"]),
        )
    if shape == "sole":
        raise ConfigError(
            f"contact geometry '{name}' is a sole (several corner points): build it with "
            "expand_robot_info",
            field="shape",
        )
    raise ConfigError(
        f"contact geometry '{name}': shape must be one of sphere, capsule, sole; got {shape!r}",
        field="shape",
    )


def expand_robot_info(entry: dict) -> tuple[Geometry, ...]:
    """The plant geometries of one ``contact_geometry`` entry of a robot.yaml.

    A sphere or capsule gives itself; a ``sole`` gives one contact point per corner (a sphere of
    radius 0 named ``<name>_<i>``, i = 0, 1, … in the order of ``corners``): the compliant
    sole-corner model of a foot, each corner with its own spring and friction.

    Args:
        entry: mapping as for :func:`from_robot_info`; a sole has ``corners`` (frame
            coordinates [m]) instead of a radius.
    """
    if entry.get("shape") != "sole":
        return (from_robot_info(entry),)
    name = str(entry.get("name", ""))
    corners = entry.get("corners") or []
    if len(corners) < 3:
        raise ConfigError(
            f"contact geometry '{name}': a sole needs at least 3 corners, got {len(corners)}",
            field="corners",
        )
    return tuple(
        Sphere(name=f"{name}_{i}", frame=str(entry["frame"]), center=np.asarray(c), radius=0.0)
        for i, c in enumerate(corners)
    )


class PlaneLike(Protocol):
    """What the plane rules read of a surface (:class:`wbc.plant.surfaces.Plane` is one)."""

    @property
    def name(self) -> str:
        """The surface's name (for messages)."""
        ...

    @property
    def point(self) -> NDArray[np.float64]:
        """A point of the plane [m], world, shape (3,)."""
        ...

    @property
    def normal(self) -> NDArray[np.float64]:
        """Unit normal out of the environment toward the robot, world, shape (3,)."""
        ...

    @property
    def size(self) -> tuple[float, float]:
        """Extent of the patch [m] along :attr:`axes`, centred on :attr:`point`."""
        ...

    @property
    def bounded(self) -> bool:
        """Whether contact exists only over the ``size`` rectangle."""
        ...

    @property
    def axes(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Tangent axes (u, w) of the patch, world."""
        ...


def plane_gap(
    n0: float, n1: float, n2: float, off: float, x: float, y: float, z: float, r: float
) -> float:
    """Signed gap [m] of the point (x, y, z) padded by ``r`` to a plane: n·x − off − r.

    Args:
        n0, n1, n2: unit plane normal (world).
        off: the plane's offset nᵀp₀ [m] (p₀ a point of the plane).
        x, y, z: the point [m], world (a sphere centre, a capsule axis end).
        r: padding radius [m].
    """
    return n0 * x + n1 * y + n2 * z - off - r


def sphere_plane(
    c: NDArray[np.float64], r: float, plane: PlaneLike
) -> tuple[float, NDArray[np.float64], NDArray[np.float64]]:
    """Sphere (centre ``c`` world, radius ``r``) against a half-space.

    Returns:
        (distance [m], normal (3,), point on the sphere (3,) world): the deepest sphere point;
        the distance is inf when a bounded plane's patch is missed.
    """
    n = plane.normal
    n0, n1, n2 = n.tolist()
    c0, c1, c2 = c.tolist()
    d = plane_gap(n0, n1, n2, float(n @ plane.point), c0, c1, c2, r)
    if plane.bounded:
        u, w = plane.axes
        rc = c - plane.point
        if abs(float(u @ rc)) > 0.5 * plane.size[0] or abs(float(w @ rc)) > 0.5 * plane.size[1]:
            d = math.inf
    return d, n, c - r * n


def line_contact(da: float, db: float, band: float) -> tuple[float, float]:
    """Effective distance and contact parameter of a segment (capsule axis) facing a plane.

    The signed distances of the ends are da, db (penetrations δ_a = −da, δ_b = −db). The
    contact uses a smoothed maximum of the two penetrations::

        δ_eff = (δ_a + δ_b)/2 + √(h² + ε²) − ε,   h = (δ_b − δ_a)/2,   ε = band

    with the spring potential U = ½ k max(δ_eff, 0)². Since the penetration is linear along the
    axis, −∂U/∂q is exactly one force k δ_eff n applied at the axis point of parameter
    s = ∂δ_eff/∂δ_b = ½ + ½ h/√(h² + ε²): the model is conservative (no energy from geometry)
    and continuous. A segment parallel to the plane (h = 0) touches at its middle with the exact
    penetration; a tilted one (|h| ≫ ε) at its deepest end, with the penetration under-counted by
    at most ε (as if the end cap were ε smaller). The contact point runs from the middle to an end
    as the tilt makes |h| go from 0 to a few ε: a line contact's centre of pressure is
    intrinsically that sensitive.

    Args:
        da: signed distance of the first end [m].
        db: signed distance of the second end [m].
        band: smoothing ε [m] (≥ 0); 0 gives the exact maximum (deepest end, middle if parallel).

    Returns:
        (d_eff, s): effective signed distance [m] (= −δ_eff, negative in contact), s ∈ [0, 1].
    """
    h = 0.5 * (da - db)
    root = math.sqrt(h * h + band * band)
    d_eff = 0.5 * (da + db) - root + band
    if root <= 0.0:
        return d_eff, 0.5
    return d_eff, 0.5 + 0.5 * h / root


def clip_to_rectangle(
    ua: float, wa: float, ub: float, wb: float, half_u: float, half_w: float
) -> tuple[float, float] | None:
    """Parameter interval of a segment whose projection lies in a centred rectangle.

    The segment runs from (ua, wa) to (ub, wb) in the rectangle's (u, w) coordinates; the
    rectangle is |u| ≤ half_u, |w| ≤ half_w (Liang–Barsky clipping).

    Returns:
        (lo, hi) with 0 ≤ lo ≤ hi ≤ 1, or None when no part of the segment is inside.
    """
    lo, hi = 0.0, 1.0
    for p0, dp, half in ((ua, ub - ua, half_u), (wa, wb - wa, half_w)):
        if dp == 0.0:
            if p0 > half or p0 < -half:
                return None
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
            return None
    return lo, hi


def capsule_plane(
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    r: float,
    plane: PlaneLike,
    band: float = 5.0e-4,
) -> tuple[float, NDArray[np.float64], NDArray[np.float64], float]:
    """Capsule (axis a–b world, radius ``r``) against a half-space, by :func:`line_contact`.

    On a bounded plane only the part of the axis that projects inside the patch counts.

    Returns:
        (effective distance [m] (inf when the patch is missed), normal (3,), point on the capsule
        surface (3,) world, s ∈ [0, 1] on the axis).
    """
    n = plane.normal
    lo, hi = 0.0, 1.0
    if plane.bounded:
        u, w = plane.axes
        ra, rb = a - plane.point, b - plane.point
        clip = clip_to_rectangle(
            float(u @ ra), float(w @ ra), float(u @ rb), float(w @ rb),
            0.5 * plane.size[0], 0.5 * plane.size[1],
        )  # fmt: skip
        if clip is None:
            return math.inf, n, a - r * n, 0.0
        lo, hi = clip
    n0, n1, n2 = n.tolist()
    off = float(n @ plane.point)
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    da = plane_gap(n0, n1, n2, off, a0, a1, a2, r)
    db = plane_gap(n0, n1, n2, off, b0, b1, b2, r)
    if plane.bounded:  # the gap is linear along the axis: the gaps at the clipped ends
        da, db = da + lo * (db - da), da + hi * (db - da)
    d, s = line_contact(da, db, band)
    s = lo + s * (hi - lo)
    p = a + s * (b - a) - r * n
    return d, n, p, s
