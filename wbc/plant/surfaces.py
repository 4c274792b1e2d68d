"""Environment surfaces of the plant: half-spaces (planes) and boxes, with contact material.

Every surface is rigidly fixed in the world. Its material gives the compliant-contact law of
:mod:`wbc.plant.contact_model`: a normal spring ``stiffness`` [N/m] and damper ``damping``
[N·s/m], and Coulomb friction with coefficient ``friction`` (and an optional larger static
coefficient), realised with a tangential stiction spring.

Normals point out of the environment toward the robot (docs/design.md §1).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from wbc.errors import ConfigError

__all__ = ["Box", "Plane", "Surface", "tangent_axes"]


def _vec3(name: str, field: str, value: object) -> NDArray[np.float64]:
    arr = np.asarray(value, dtype=np.float64).reshape(-1)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ConfigError(
            f"surface '{name}': expected a finite 3-vector, got {value!r}", field=field
        )
    arr = arr.copy()
    arr.setflags(write=False)
    return arr


def tangent_axes(normal: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Two unit tangent axes (u, w) with (u, w, normal) right-handed, chosen deterministically.

    This is not :func:`wbc.contacts.tangent_basis` (the controller's friction directions): that
    basis is (w, −u), these axes turned by 90° about the normal, and a patch's ``size`` is laid
    along (u, w), so sharing it would turn every unrotated bounded patch's rectangle.

    Args:
        normal: unit normal, world, shape (3,).
    """
    helper = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = helper - (helper @ normal) * normal
    u /= np.linalg.norm(u)
    w = np.cross(normal, u)
    return u, w  # type: ignore[return-value]  # np.cross of float64


@dataclass(frozen=True, eq=False, kw_only=True)
class _Material:
    """Contact material shared by every surface type.

    Attributes:
        name: unique surface name.
        stiffness: normal contact stiffness k [N/m] (> 0).
        damping: normal contact damping c [N·s/m] (≥ 0); the normal force k δ + c δ̇ is clipped at
            zero, so a contact never pulls.
        friction: kinetic Coulomb coefficient μ (≥ 0); 0 switches friction off.
        static_friction: static coefficient μ_s ≥ μ; ``None`` means μ_s = μ.
        tangential_stiffness: stiffness of the stiction spring [N/m]; ``None`` means ``stiffness``.
        tangential_damping: damping of the stiction spring [N·s/m]; ``None`` means ``damping``.
    """

    name: str
    stiffness: float
    damping: float = 0.0
    friction: float = 0.0
    static_friction: float | None = None
    tangential_stiffness: float | None = None
    tangential_damping: float | None = None

    def _check_material(self) -> None:
        if not self.name:
            raise ConfigError("a surface needs a non-empty name", field="name")
        if not (np.isfinite(self.stiffness) and self.stiffness > 0.0):
            raise ConfigError(
                f"surface '{self.name}': stiffness must be > 0 [N/m], got {self.stiffness}",
                field="stiffness",
            )
        if not (np.isfinite(self.damping) and self.damping >= 0.0):
            raise ConfigError(
                f"surface '{self.name}': damping must be ≥ 0 [N·s/m], got {self.damping}",
                field="damping",
            )
        if not (np.isfinite(self.friction) and self.friction >= 0.0):
            raise ConfigError(
                f"surface '{self.name}': friction must be ≥ 0, got {self.friction}",
                field="friction",
            )
        if self.static_friction is not None and not self.static_friction >= self.friction:
            raise ConfigError(
                f"surface '{self.name}': static_friction must be ≥ friction ({self.friction}), "
                f"got {self.static_friction}",
                field="static_friction",
            )
        for fname in ("tangential_stiffness", "tangential_damping"):
            val = getattr(self, fname)
            if val is not None and not (np.isfinite(val) and val >= 0.0):
                raise ConfigError(
                    f"surface '{self.name}': {fname} must be ≥ 0, got {val}", field=fname
                )

    @property
    def mu_static(self) -> float:
        """Static friction coefficient μ_s (defaults to μ)."""
        return self.friction if self.static_friction is None else float(self.static_friction)

    @property
    def k_tangential(self) -> float:
        """Stiction-spring stiffness [N/m]."""
        return (
            self.stiffness
            if self.tangential_stiffness is None
            else float(self.tangential_stiffness)
        )

    @property
    def c_tangential(self) -> float:
        """Stiction-spring damping [N·s/m]."""
        return self.damping if self.tangential_damping is None else float(self.tangential_damping)

    def scaled(
        self, stiffness: float = 1.0, damping: float = 1.0, friction: float = 1.0
    ) -> _Material:
        """A copy with stiffness, damping and friction scaled (model mismatch as a setting).

        Args:
            stiffness: factor on ``stiffness`` and ``tangential_stiffness``.
            damping: factor on ``damping`` and ``tangential_damping``.
            friction: factor on ``friction`` and ``static_friction``.
        """

        def opt(x: float | None, s: float) -> float | None:
            return None if x is None else x * s

        return dataclasses.replace(
            self,
            stiffness=self.stiffness * stiffness,
            damping=self.damping * damping,
            friction=self.friction * friction,
            static_friction=opt(self.static_friction, friction),
            tangential_stiffness=opt(self.tangential_stiffness, stiffness),
            tangential_damping=opt(self.tangential_damping, damping),
        )


@dataclass(frozen=True, eq=False, kw_only=True)
class Plane(_Material):
    """A half-space bounded by a plane; the environment lies on the side opposite to ``normal``.

    Attributes:
        point: a point of the plane [m], world, shape (3,).
        normal: unit normal out of the environment toward the robot, world, shape (3,)
            (normalised on construction).
        size: extent of the patch [m] along the two tangent axes :attr:`axes`, centred on
            ``point``; used for drawing, and for contact when ``bounded``.
        bounded: if True, contact exists only over the ``size`` rectangle (a board or a strip
            with sharp edges: a sphere touches it while its centre projects inside; a capsule
            along the part of its axis that projects inside). Default: the infinite half-space.
        axis_u: first tangent axis of the rectangle (world; its component along the normal is
            removed); ``None`` uses :func:`tangent_axes`.
    """

    point: NDArray[np.float64]
    normal: NDArray[np.float64]
    size: tuple[float, float] = (1.0, 1.0)
    bounded: bool = False
    axis_u: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        self._check_material()
        object.__setattr__(self, "point", _vec3(self.name, "point", self.point))
        n = _vec3(self.name, "normal", self.normal)
        norm = float(np.linalg.norm(n))
        if norm < 1e-9:
            raise ConfigError(f"surface '{self.name}': normal must be non-zero", field="normal")
        n = n / norm
        n.setflags(write=False)
        object.__setattr__(self, "normal", n)
        size = tuple(float(x) for x in self.size)
        if len(size) != 2 or not all(np.isfinite(x) and x > 0.0 for x in size):
            raise ConfigError(
                f"surface '{self.name}': size must be two lengths > 0 [m], got {self.size!r}",
                field="size",
            )
        object.__setattr__(self, "size", size)
        if self.axis_u is not None:
            u = _vec3(self.name, "axis_u", self.axis_u)
            u = u - (u @ n) * n
            if np.linalg.norm(u) < 1e-9:
                raise ConfigError(
                    f"surface '{self.name}': axis_u must not be parallel to the normal",
                    field="axis_u",
                )
            u = u / np.linalg.norm(u)
            u.setflags(write=False)
            object.__setattr__(self, "axis_u", u)

    @property
    def axes(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Tangent axes (u, w) of the patch, world, (u, w, normal) right-handed."""
        if self.axis_u is None:
            return tangent_axes(self.normal)
        return self.axis_u, np.cross(self.normal, self.axis_u)  # type: ignore[return-value]  # np.cross of float64

    def signed_distance(self, p: NDArray[np.float64]) -> float:
        """Signed distance of world point ``p`` [m] to the plane (positive on the robot side)."""
        return float(self.normal @ (p - self.point))


@dataclass(frozen=True, eq=False, kw_only=True)
class Box(_Material):
    """A solid rectangular box fixed in the world.

    Attributes:
        T_world_box: pose of the box centre, a 4×4 homogeneous matrix or a ``pin.SE3``.
        half_extents: half sizes along the box axes [m], shape (3,), all > 0.
    """

    T_world_box: NDArray[np.float64]
    half_extents: NDArray[np.float64]

    def __post_init__(self) -> None:
        self._check_material()
        T = self.T_world_box
        T = np.asarray(T.homogeneous if hasattr(T, "homogeneous") else T, dtype=np.float64)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise ConfigError(
                f"surface '{self.name}': T_world_box must be a 4×4 matrix or pin.SE3",
                field="T_world_box",
            )
        R = T[:3, :3]
        if not np.allclose(R.T @ R, np.eye(3), atol=1e-8):
            raise ConfigError(
                f"surface '{self.name}': T_world_box rotation is not orthonormal",
                field="T_world_box",
            )
        T = T.copy()
        T.setflags(write=False)
        object.__setattr__(self, "T_world_box", T)
        h = _vec3(self.name, "half_extents", self.half_extents)
        if np.any(h <= 0.0):
            raise ConfigError(
                f"surface '{self.name}': half_extents must be > 0, got {h}", field="half_extents"
            )
        object.__setattr__(self, "half_extents", h)

    @property
    def R_world_box(self) -> NDArray[np.float64]:
        """Rotation of the box axes in world, shape (3, 3)."""
        return self.T_world_box[:3, :3]

    @property
    def p_world_box(self) -> NDArray[np.float64]:
        """Box centre [m], world, shape (3,)."""
        return self.T_world_box[:3, 3]

    def closest(self, p: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
        """Signed distance [m] of world point ``p`` to the box surface and the outward normal.

        Outside the box the normal points from the closest surface point to ``p``; inside it is
        the normal of the nearest face. Both in world axes.
        """
        R = self.T_world_box[:3, :3]
        p_box = R.T @ (p - self.T_world_box[:3, 3])
        h = self.half_extents
        clamped = np.clip(p_box, -h, h)
        diff = p_box - clamped
        dist = float(np.linalg.norm(diff))
        if dist > 0.0:
            return dist, R @ (diff / dist)
        depth = h - np.abs(p_box)
        i = int(np.argmin(depth))
        n_box = np.zeros(3)
        n_box[i] = 1.0 if p_box[i] >= 0.0 else -1.0
        return -float(depth[i]), R @ n_box


Surface = Plane | Box
"""Any environment surface type."""
