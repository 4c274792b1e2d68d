"""Contact geometry attached to robot frames: spheres (tool tips) and capsules (links).

Coordinates are in the frame named by ``frame`` (a pinocchio frame of the plant's model).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from wbc.errors import ConfigError

__all__ = ["Capsule", "Geometry", "Sphere", "expand_robot_info", "from_robot_info"]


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
