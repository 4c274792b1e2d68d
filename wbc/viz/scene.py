"""What the viewer draws: a frozen description built from a robot, surfaces and a run log.

The viewer (:mod:`wbc.viz.viewer`) and the offline replay (:mod:`wbc.viz.replay`) take a
:class:`Scene` and nothing else. A scene is built from read-only inputs only: the robot's pinocchio
model and visual model, draw-only surface descriptions (:class:`SurfaceVisual`), per-channel colours
and the arrays of a run log (DESIGN §1 sign convention: ``f_c = nᵀF`` with ``F`` the force the
robot exerts on the environment, so pressing is negative).

Force arrows show ``F = f_c · n`` [N], the force the robot exerts on the environment, starting at
the contact point: a press (``f_c < 0``) points into the (semi-transparent) surface, a pull
(``f_c > 0``) out of it. The arrow length is ``|f_c| · force_scale`` [m].
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from enum import Enum
from typing import Any, Protocol

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from wbc.errors import ConfigError, InvalidState

RGB = tuple[float, float, float]

#: Surface colours (RGB in [0, 1]) used by :func:`surface_visual`, in surface order.
SURFACE_PALETTE: tuple[RGB, ...] = (
    (0.62, 0.48, 0.34),  # wood
    (0.35, 0.55, 0.68),  # slate blue
    (0.55, 0.62, 0.45),  # sage
    (0.60, 0.60, 0.62),  # grey
)

#: Colour of a floor surface (RGB in [0, 1]), drawn opaque.
FLOOR_COLOR: RGB = (0.894, 0.902, 0.918)

#: Channel colours (RGB in [0, 1]) used when the caller does not choose one, in channel order.
PALETTE: tuple[RGB, ...] = (
    (0.90, 0.30, 0.10),  # orange-red
    (0.10, 0.45, 0.85),  # blue
    (0.15, 0.65, 0.25),  # green
    (0.60, 0.25, 0.75),  # purple
    (0.85, 0.65, 0.05),  # amber
    (0.05, 0.65, 0.70),  # teal
)


class SurfaceKind(Enum):
    """How a surface is drawn."""

    PLANE = "plane"  #: a thin slab whose top face is the contact plane (surface z = outward normal)
    BOX = "box"  #: a box centred on the surface frame


class RobotLike(Protocol):
    """What the scene needs from a robot (``wbc.model.RobotModel`` satisfies it)."""

    name: str
    model: pin.Model
    visual_model: pin.GeometryModel | None


def node_name(name: str) -> str:
    """A meshcat path component for ``name``: ``[A-Za-z0-9_.-]`` kept, the rest as ``_``."""
    cleaned = re.sub(r"[^A-Za-z0-9_.\-]+", "_", name)
    return cleaned or "_"


def _rgb(value: Sequence[float], what: str) -> RGB:
    rgb = tuple(float(c) for c in value)
    if len(rgb) != 3 or not all(0.0 <= c <= 1.0 for c in rgb):
        raise ConfigError(f"{what}: expected an RGB triple in [0, 1], got {tuple(value)!r}")
    return (rgb[0], rgb[1], rgb[2])


def _frozen(array: ArrayLike, shape: tuple[int | None, ...], what: str) -> NDArray[np.float64]:
    out = np.array(array, dtype=np.float64, copy=True)
    if out.ndim != len(shape) or any(
        s is not None and s != d for s, d in zip(shape, out.shape, strict=True)
    ):
        want = "(" + ", ".join("·" if s is None else str(s) for s in shape) + ")"
        raise InvalidState(f"{what}: expected shape {want}, got {out.shape}")
    out.flags.writeable = False
    return out


@dataclass(frozen=True, eq=False)  # holds arrays: identity equality
class SurfaceVisual:
    """A draw-only environment surface (table, board, link-3 surface, wall).

    Attributes:
        name: unique name, used as the viewer path ``surfaces/<name>``.
        kind: :class:`SurfaceKind` (or its string value ``"plane"`` / ``"box"``).
        T_world_surface: (4, 4) homogeneous transform of the surface frame in the world [m]. For a
            plane, the surface frame's z axis is the outward normal n (out of the environment,
            toward the robot, DESIGN §1) and its origin lies on the contact plane.
        extents: full side lengths [m] — a plane takes ``(size_x, size_y)`` in the surface frame
            (drawn as a slab of ``thickness`` below the plane); a box takes ``(x, y, z)``.
        color: RGB in [0, 1].
        opacity: 0 (invisible) … 1 (opaque); surfaces are semi-transparent by default so contact
            points and arrows behind them stay visible.
        thickness: slab thickness of a plane [m] (ignored by a box).
    """

    name: str
    kind: SurfaceKind | str
    T_world_surface: NDArray[np.float64]
    extents: tuple[float, ...]
    color: RGB = (0.55, 0.45, 0.35)
    opacity: float = 0.35
    thickness: float = 0.02

    def __post_init__(self) -> None:
        try:
            kind = SurfaceKind(self.kind)
        except ValueError:
            allowed = ", ".join(k.value for k in SurfaceKind)
            raise ConfigError(
                f"surface '{self.name}': kind {self.kind!r} unknown; allowed: {allowed}"
            ) from None
        object.__setattr__(self, "kind", kind)
        T = _frozen(self.T_world_surface, (4, 4), f"surface '{self.name}' T_world_surface")
        R = T[:3, :3]
        if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or not np.allclose(T[3], [0, 0, 0, 1]):
            raise ConfigError(f"surface '{self.name}': T_world_surface is not a rigid transform")
        object.__setattr__(self, "T_world_surface", T)
        n_ext = 2 if kind is SurfaceKind.PLANE else 3
        ext = tuple(float(e) for e in self.extents)
        if len(ext) != n_ext or not all(e > 0.0 for e in ext):
            raise ConfigError(
                f"surface '{self.name}': a {kind.value} takes {n_ext} positive extents [m], "
                f"got {tuple(self.extents)!r}"
            )
        object.__setattr__(self, "extents", ext)
        object.__setattr__(self, "color", _rgb(self.color, f"surface '{self.name}' color"))
        if not 0.0 <= self.opacity <= 1.0:
            raise ConfigError(f"surface '{self.name}': opacity must be in [0, 1]")
        if self.thickness <= 0.0:
            raise ConfigError(f"surface '{self.name}': thickness must be > 0 [m]")

    @property
    def normal(self) -> NDArray[np.float64]:
        """Outward normal of the surface in the world (z axis of the surface frame), shape (3,)."""
        return self.T_world_surface[:3, 2].copy()


@dataclass(frozen=True)
class ChannelVisual:
    """A contact force channel to draw: its contact point, its arrows and its colour."""

    name: str
    color: RGB

    def __post_init__(self) -> None:
        object.__setattr__(self, "color", _rgb(self.color, f"channel '{self.name}' color"))


@dataclass(frozen=True, eq=False)  # holds arrays: identity equality
class MotionTargetVisual:
    """A motion target (desired world point) over the log's time.

    Attributes:
        name: unique name, viewer path ``targets/<name>``.
        points: (N, 3) desired world position at each log sample [m].
        color: RGB in [0, 1].
    """

    name: str
    points: NDArray[np.float64]
    color: RGB = (0.95, 0.75, 0.10)

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "points", _frozen(self.points, (None, 3), f"target '{self.name}' points")
        )
        object.__setattr__(self, "color", _rgb(self.color, f"target '{self.name}' color"))


@dataclass(frozen=True)
class CameraView:
    """Default camera: eye position and orbit target in the world [m]."""

    position: tuple[float, float, float]
    target: tuple[float, float, float]


@dataclass(frozen=True, eq=False)  # holds arrays: identity equality
class Scene:
    """Everything the viewer draws; immutable, arrays are read-only copies.

    Attributes:
        title: shown in the replay's page title and panel.
        robot_name: name of the robot.
        model: pinocchio model of the robot (a copy; never mutated).
        visual_model: visual geometry, or None → spheres at joints and cylinders between them.
        surfaces: environment surfaces.
        channels: force channels to draw, each with a colour; a subset of ``log_channels``.
        targets: motion targets.
        t: (N,) sample times [s], non-decreasing.
        q: (N, nq) joint configurations.
        f_measured: (N, m) measured contact forces f̂_c [N] (DESIGN §1 sign: press < 0).
        f_desired: (N, m) desired contact forces f_d [N].
        contact_points: (N, m, 3) world contact points [m] (controller's estimate).
        contact_normals: (N, m, 3) world unit normals n (out of the environment) [-].
        log_channels: (m,) names of the log's force channels, in log column order.
        force_scale: arrow length per newton [m/N].
        legend_force: force of the length-legend bar [N].
        camera: default camera view, or None → framed automatically from the scene's extent.
        support_names: (S,) supports (feet) whose wrench and centre of pressure are drawn.
        support_wrench: (N, S, 6) the wrench the environment exerts on the robot at each support
            [N, N·m] (the plant's truth, world axes); its force is drawn from the CoP.
        support_cop: (N, S, 3) centre of pressure of each support, world [m] (NaN: unloaded).
        support_wrench_cmd, support_cop_cmd: the same as the controller planned them (NaN where
            it gives none); drawn as a wide pale arrow and a pale marker.
        support_force_scale: support arrow length per newton [m/N] (a foot carries hundreds).
        mesh_resolution: vertex-clustering cell of the robot's STL meshes [m]
            (:mod:`wbc.viz.meshes`); None sends the meshes unchanged.
    """

    title: str
    robot_name: str
    model: pin.Model
    visual_model: pin.GeometryModel | None
    surfaces: tuple[SurfaceVisual, ...]
    channels: tuple[ChannelVisual, ...]
    targets: tuple[MotionTargetVisual, ...]
    t: NDArray[np.float64]
    q: NDArray[np.float64]
    f_measured: NDArray[np.float64]
    f_desired: NDArray[np.float64]
    contact_points: NDArray[np.float64]
    contact_normals: NDArray[np.float64]
    log_channels: tuple[str, ...]
    force_scale: float = 0.02
    legend_force: float = 10.0
    camera: CameraView | None = None
    support_names: tuple[str, ...] = ()
    support_wrench: NDArray[np.float64] | None = None
    support_cop: NDArray[np.float64] | None = None
    support_wrench_cmd: NDArray[np.float64] | None = None
    support_cop_cmd: NDArray[np.float64] | None = None
    support_force_scale: float = 0.001
    mesh_resolution: float | None = 0.003
    _column: dict[str, int] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        N = self.t.shape[0]
        m = len(self.log_channels)
        if N < 1:
            raise InvalidState("scene: the log holds no sample")
        if np.any(np.diff(self.t) < 0.0) or not np.all(np.isfinite(self.t)):
            raise InvalidState("scene: t must be finite and non-decreasing")
        checks: list[tuple[str, NDArray[np.float64], tuple[int, ...]]] = [
            ("q", self.q, (N, self.model.nq)),
            ("f_measured", self.f_measured, (N, m)),
            ("f_desired", self.f_desired, (N, m)),
            ("contact_points", self.contact_points, (N, m, 3)),
            ("contact_normals", self.contact_normals, (N, m, 3)),
        ]
        for what, array, shape in checks:
            if array.shape != shape:
                raise InvalidState(f"scene: {what} has shape {array.shape}, expected {shape}")
        if not np.all(np.isfinite(self.q)):
            raise InvalidState("scene: q contains NaN or inf")
        for kind, names in (
            ("surface", [s.name for s in self.surfaces]),
            ("target", [tg.name for tg in self.targets]),
            ("channel", [ch.name for ch in self.channels]),
        ):
            nodes = [node_name(n) for n in names]
            if len(set(nodes)) != len(nodes):
                raise ConfigError(
                    f"scene: {kind} names must be unique (after mapping characters other than "
                    f"[A-Za-z0-9_.-] to '_'), got {names}"
                )
        for tg in self.targets:
            if tg.points.shape[0] != N:
                raise InvalidState(
                    f"scene: target '{tg.name}' has {tg.points.shape[0]} samples, log has {N}"
                )
        column = {name: j for j, name in enumerate(self.log_channels)}
        for ch in self.channels:
            if ch.name not in column:
                raise ConfigError(
                    f"scene: channel '{ch.name}' not in the log; channels: "
                    + ", ".join(self.log_channels)
                )
        if not self.force_scale > 0.0 or not self.legend_force > 0.0:
            raise ConfigError("scene: force_scale [m/N] and legend_force [N] must be > 0")
        if not self.support_force_scale > 0.0:
            raise ConfigError("scene: support_force_scale [m/N] must be > 0")
        if self.mesh_resolution is not None and not self.mesh_resolution > 0.0:
            raise ConfigError("scene: mesh_resolution [m] must be > 0 or None")
        S = len(self.support_names)
        object.__setattr__(self, "support_names", tuple(str(n) for n in self.support_names))
        for what, width in (
            ("support_wrench", 6),
            ("support_cop", 3),
            ("support_wrench_cmd", 6),
            ("support_cop_cmd", 3),
        ):
            value = getattr(self, what)
            if value is None or S == 0:
                value = np.full((N, S, width), np.nan)
            value = _frozen(value, (N, S, width), f"scene {what}")
            object.__setattr__(self, what, value)
        object.__setattr__(self, "_column", column)

    @property
    def n_samples(self) -> int:
        """Number of log samples N."""
        return int(self.t.shape[0])

    def column(self, channel: str) -> int:
        """Column of ``channel`` in the log's (N, m) force arrays."""
        return self._column[channel]

    def default_camera(self) -> CameraView:
        """The camera view: ``camera`` if given, else one framing robot, surfaces and contacts.

        The automatic view looks at the point half-way between the centre of the scene's bounding
        box and the mean contact point, from +x, −y and above (world +z up), far enough to hold
        the box in meshcat's 75° vertical field of view.
        """
        if self.camera is not None:
            return self.camera
        if self.model.njoints > 1 and self.model.joints[1].shortname() == "JointModelFreeFlyer":
            return self._humanoid_camera()
        points = [self._robot_points(), self.contact_points.reshape(-1, 3)]
        for s in self.surfaces:
            points.append(_surface_corners(s))
        pts = np.concatenate([p for p in points if p.size], axis=0)
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        target = 0.5 * (lo + hi)
        contacts = self.contact_points.reshape(-1, 3)
        contacts = contacts[np.all(np.isfinite(contacts), axis=1)]
        if contacts.size:  # look half-way toward where the robot touches its environment
            target = 0.5 * (target + contacts.mean(axis=0))
        radius = max(0.5 * float(np.linalg.norm(hi - lo)), 0.3)
        direction = np.array([1.5, -0.9, 0.8])
        direction /= np.linalg.norm(direction)
        distance = 1.05 * radius / math.tan(math.radians(75.0) / 2.0)
        eye = target + distance * direction
        return CameraView(
            position=(float(eye[0]), float(eye[1]), float(eye[2])),
            target=(float(target[0]), float(target[1]), float(target[2])),
        )

    def _humanoid_camera(self) -> CameraView:
        """A view framing a standing (floating-base) robot and what it touches.

        The robot's joints over the run and its contact points give the box; the floor and other
        large surfaces do not (they would push the camera metres away). The camera looks at the
        robot's right side from slightly behind and above (−y, −x, +z): a wall in front (a plane
        x = const) is seen edge-on and never stands between the camera and the robot, a table
        in front stays in view; the box fits meshcat's 75° vertical field of view with a margin.
        """
        contacts = self.contact_points.reshape(-1, 3)
        pts = np.concatenate([self._robot_points(), self._mesh_points(), contacts], axis=0)
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        lo[2] = min(lo[2], 0.0)  # down to the floor
        target = 0.5 * (lo + hi)
        height = float(hi[2] - lo[2])
        width = float(np.linalg.norm((hi - lo)[:2]))
        half = 0.5 * max(height, 0.75 * width, 0.5) + 0.15  # view half-height [m]
        target[2] += 0.08 * half  # the replay's panel covers the top of the view: frame lower
        distance = half / math.tan(math.radians(75.0) / 2.0) + 0.5 * width
        direction = np.array([-0.15, -1.0, 0.3])
        direction /= np.linalg.norm(direction)
        eye = target + distance * direction
        return CameraView(
            position=(float(eye[0]), float(eye[1]), float(eye[2])),
            target=(float(target[0]), float(target[1]), float(target[2])),
        )

    @property
    def has_floor(self) -> bool:
        """Whether a surface is a floor (an upward plane through z = 0)."""
        return any(
            s.kind is SurfaceKind.PLANE
            and s.normal[2] > 1.0 - 1e-9
            and abs(float(s.T_world_surface[2, 3])) < 1e-6
            for s in self.surfaces
        )

    def _mesh_points(self) -> NDArray[np.float64]:
        """Corners of the robot's STL meshes' bounding boxes at the first sample, world [m]."""
        if self.visual_model is None:
            return np.zeros((0, 3))
        from wbc.viz.meshes import simplified_mesh

        data = self.model.createData()
        gdata = pin.GeometryData(self.visual_model)
        pin.updateGeometryPlacements(self.model, data, self.visual_model, gdata, self.q[0])
        signs = np.array([[a, b, c] for a in (0, 1) for b in (0, 1) for c in (0, 1)], dtype=float)
        out = []
        for k, g in enumerate(self.visual_model.geometryObjects):
            if not str(g.meshPath).lower().endswith(".stl"):
                continue
            vertices = simplified_mesh(str(g.meshPath), self.mesh_resolution or 0.003)[0]
            scale = np.asarray(g.meshScale, dtype=float)
            lo, hi = vertices.min(axis=0) * scale, vertices.max(axis=0) * scale
            corners = lo + signs * (hi - lo)
            M = gdata.oMg[k]
            out.append(corners @ M.rotation.T + M.translation)
        return np.concatenate(out, axis=0) if out else np.zeros((0, 3))

    def _robot_points(self) -> NDArray[np.float64]:
        data = self.model.createData()
        samples = np.unique(np.linspace(0, self.n_samples - 1, min(self.n_samples, 20)).astype(int))
        out = []
        for i in samples:
            pin.forwardKinematics(self.model, data, self.q[i])
            out.extend(np.array(data.oMi[j].translation) for j in range(self.model.njoints))
        return np.array(out)


def _surface_corners(surface: SurfaceVisual) -> NDArray[np.float64]:
    if surface.kind is SurfaceKind.PLANE:
        sx, sy = surface.extents
        half = np.array([sx / 2, sy / 2, 0.0])
    else:
        half = 0.5 * np.array(surface.extents)
    signs = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)], dtype=float)
    local = signs * half
    T = surface.T_world_surface
    return local @ T[:3, :3].T + T[:3, 3]


def _default_surface_color(name: str, index: int) -> RGB:
    lowered = name.lower()
    for key, color in (("table", 0), ("board", 1), ("wall", 1), ("link", 2)):
        if key in lowered:
            return SURFACE_PALETTE[color]
    return SURFACE_PALETTE[index % len(SURFACE_PALETTE)]


def surface_visual(
    surface: Any,
    *,
    index: int = 0,
    center: ArrayLike | None = None,
    color: Sequence[float] | None = None,
    opacity: float = 0.35,
) -> SurfaceVisual:
    """Draw-only description of a plant surface (``wbc.plant.Plane`` or ``wbc.plant.Box``).

    A plane is drawn as a ``size[0]`` × ``size[1]`` patch [m] along the plant's tangent axes
    (:func:`wbc.plant.surfaces.tangent_axes`), the surface frame's z axis on the outward normal;
    a box as itself (pose ``T_world_box``, sides ``2·half_extents``).

    Args:
        surface: the plant surface (read only).
        index: position in the scene's surface list; picks the default colour.
        center: world point [m] whose projection on the plane centres the patch; default the
            plane's ``point`` (ignored for a box).
        color: RGB in [0, 1]; default by name (table wood, board/wall slate, link sage), else
            :data:`SURFACE_PALETTE` [index].
        opacity: 0 … 1.

    Raises:
        ConfigError: ``surface`` is neither a plane (``point``, ``normal``, ``size``) nor a box
            (``T_world_box``, ``half_extents``).
    """
    from wbc.plant.surfaces import tangent_axes

    name = str(getattr(surface, "name", f"surface{index}"))
    rgb = _default_surface_color(name, index) if color is None else color
    if "floor" in name.lower():  # the ground: opaque, light, like the viewer's own floor
        rgb = FLOOR_COLOR if color is None else color
        opacity = 1.0
    if hasattr(surface, "half_extents") and hasattr(surface, "T_world_box"):
        extents = tuple(2.0 * float(h) for h in np.asarray(surface.half_extents))
        T = np.asarray(surface.T_world_box, dtype=np.float64)
        return SurfaceVisual(name, SurfaceKind.BOX, T, extents, color=rgb, opacity=opacity)
    if all(hasattr(surface, a) for a in ("point", "normal", "size")):
        n = np.asarray(surface.normal, dtype=np.float64)
        n = n / np.linalg.norm(n)
        point = np.asarray(surface.point, dtype=np.float64)
        if center is not None:
            c = np.asarray(center, dtype=np.float64)
            point = c - float(n @ (c - point)) * n
        u, w = tangent_axes(n)
        T = np.eye(4)
        T[:3, :3] = np.column_stack([u, w, n])
        T[:3, 3] = point
        size = tuple(float(e) for e in surface.size)
        return SurfaceVisual(name, SurfaceKind.PLANE, T, size, color=rgb, opacity=opacity)
    raise ConfigError(
        f"surface_visual: {type(surface).__name__} '{name}' is neither a plane "
        "(point, normal, size) nor a box (T_world_box, half_extents)"
    )


def surface_visuals(
    surfaces: Sequence[Any],
    contact_points: ArrayLike | None = None,
    *,
    near: float = 0.05,
    opacity: float = 0.35,
) -> tuple[SurfaceVisual, ...]:
    """Draw-only descriptions of plant surfaces, each plane patch centred where it is touched.

    Args:
        surfaces: plant surfaces (``wbc.plant.Plane`` / ``Box``), e.g. ``plant.surfaces.values()``.
        contact_points: logged contact points [m], any shape (…, 3) (e.g. the log's (N, m, 3)).
            A plane's patch is centred on the mean of the points within ``near`` of it; planes
            that no point touches are centred on their ``point``.
        near: distance to a plane under which a contact point counts as touching it [m].
        opacity: 0 … 1.
    """
    points = None
    if contact_points is not None:
        points = np.asarray(contact_points, dtype=np.float64).reshape(-1, 3)
        points = points[np.all(np.isfinite(points), axis=1)]
    out = []
    for k, surface in enumerate(surfaces):
        center = None
        if points is not None and points.size and hasattr(surface, "normal"):
            n = np.asarray(surface.normal, dtype=np.float64)
            n = n / np.linalg.norm(n)
            d = np.abs((points - np.asarray(surface.point, dtype=np.float64)) @ n)
            if np.any(d < near):
                center = points[d < near].mean(axis=0)
        out.append(surface_visual(surface, index=k, center=center, opacity=opacity))
    return tuple(out)


def _is_force_channel(name: str) -> bool:
    """Force rows are named ``<contact>``; moment rows ``<contact>/m<k>`` (wbc.contacts)."""
    return re.search(r"/m\d+$", name) is None


def build_scene(
    robot: RobotLike,
    log: Any,
    *,
    surfaces: Iterable[Any] = (),
    targets: Sequence[MotionTargetVisual] = (),
    channel_colors: Mapping[str, Sequence[float]] | None = None,
    channels: Sequence[str] | None = None,
    force_scale: float | None = None,
    legend_force: float | None = None,
    camera: CameraView | None = None,
    title: str | None = None,
    support_force_scale: float = 0.001,
    mesh_resolution: float | None = 0.003,
) -> Scene:
    """Build a :class:`Scene` from a robot and a run log (read only; nothing is mutated).

    Args:
        robot: a ``wbc.model.RobotModel`` (or anything with ``name``, ``model``, ``visual_model``).
        log: a ``wbc.log.RunLog`` or any object with the arrays ``t`` (N,) [s], ``q`` (N, nq),
            ``f_measured``, ``f_desired`` (N, m) [N], ``channels`` (m,) str,
            ``contact_points``, ``contact_normals`` (N, m, 3) [m], [-]; an optional ``meta`` dict
            with ``scenario`` gives the default title.
        surfaces: environment surfaces to draw: :class:`SurfaceVisual` as given, plant surfaces
            (``wbc.plant.Plane`` / ``Box``, e.g. ``plant.surfaces.values()``) converted by
            :func:`surface_visuals` with their patches centred on the logged contact points.
        targets: motion targets to draw (points sampled at the log's times).
        channel_colors: RGB in [0, 1] per channel name; the others take :data:`PALETTE` colours.
        channels: which log channels get a contact point and force arrows; default every force
            row (moment rows ``<contact>/m<k>`` of line/plane contacts have no arrow).
        force_scale: arrow length per newton [m/N]; default 0.02 (10 N ↔ 20 cm), 0.004 for a
            floating-base robot (its hands press with tens of newtons: 50 N ↔ 20 cm).
        legend_force: force of the length-legend bar [N]; default 10 N (50 N floating base).
        camera: default camera; None frames the scene automatically.
        title: page/panel title; default the log's scenario name, else the robot's name.
        support_force_scale: support (foot) arrow length per newton [m/N]; default 1 mm/N.
        mesh_resolution: vertex-clustering cell of STL meshes [m]; None keeps them as they are.

    The log's ``support_names``, ``support_wrench``, ``support_cop`` (and the planned
    ``support_wrench_cmd``, ``support_cop_cmd``), when it has them, become the scene's supports.

    Raises:
        InvalidState: an array has the wrong shape or ``q`` holds NaN.
        ConfigError: unknown channel names, duplicate names, non-positive scales.
    """
    floating = (
        robot.model.njoints > 1 and robot.model.joints[1].shortname() == "JointModelFreeFlyer"
    )
    if force_scale is None:
        force_scale = 0.004 if floating else 0.02
    if legend_force is None:
        legend_force = 50.0 if floating else 10.0
    log_channels = tuple(str(c) for c in np.asarray(getattr(log, "channels", ()), dtype=object))
    if channels is None:
        chosen = tuple(c for c in log_channels if _is_force_channel(c))
    else:
        chosen = tuple(channels)
    colors = dict(channel_colors or {})
    visuals = []
    for k, name in enumerate(chosen):
        color = colors.get(name, PALETTE[k % len(PALETTE)])
        visuals.append(ChannelVisual(name=name, color=_rgb(color, f"channel '{name}' color")))
    t = _frozen(log.t, (None,), "log t")
    N = t.shape[0]
    m = len(log_channels)

    def arr(name: str, shape: tuple[int | None, ...]) -> NDArray[np.float64]:
        value = getattr(log, name, None)
        if value is None:
            if m == 0:
                return _frozen(np.zeros(tuple(N if s is None else s for s in shape)), shape, name)
            raise InvalidState(f"log has channels {log_channels} but no '{name}' array")
        return _frozen(value, shape, f"log {name}")

    meta = getattr(log, "meta", None)
    if title is None:
        scenario = meta.get("scenario") if isinstance(meta, Mapping) else None
        title = str(scenario) if scenario else str(robot.name)
    contact_points = arr("contact_points", (N, m, 3))
    given = list(surfaces)
    plant = [s for s in given if not isinstance(s, SurfaceVisual)]
    converted = iter(surface_visuals(plant, contact_points)) if plant else iter(())
    drawn = tuple(s if isinstance(s, SurfaceVisual) else next(converted) for s in given)
    visual_model = robot.visual_model
    return Scene(
        title=title,
        robot_name=str(robot.name),
        model=pin.Model(robot.model),
        visual_model=None if visual_model is None else visual_model.copy(),
        surfaces=drawn,
        channels=tuple(visuals),
        targets=tuple(targets),
        t=t,
        q=_frozen(log.q, (N, robot.model.nq), "log q"),
        f_measured=arr("f_measured", (N, m)),
        f_desired=arr("f_desired", (N, m)),
        contact_points=contact_points,
        contact_normals=arr("contact_normals", (N, m, 3)),
        log_channels=log_channels,
        force_scale=float(force_scale),
        legend_force=float(legend_force),
        camera=camera,
        support_names=tuple(getattr(log, "support_names", ()) or ()),
        support_wrench=getattr(log, "support_wrench", None),
        support_cop=getattr(log, "support_cop", None),
        support_wrench_cmd=getattr(log, "support_wrench_cmd", None),
        support_cop_cmd=getattr(log, "support_cop_cmd", None),
        support_force_scale=float(support_force_scale),
        mesh_resolution=mesh_resolution,
    )
