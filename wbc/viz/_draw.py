"""Drawing core shared by the live viewer and the offline replay.

:class:`SceneDrawer` turns a :class:`~wbc.viz.scene.Scene` into meshcat commands: the static objects
(robot geometry, surfaces, spheres, arrow parts, legend, labels, camera) once, then, per frame, one
homogeneous transform (4, 4) per moving node. The live viewer sends those transforms to a meshcat
server; the replay packs them into animation tracks. Both therefore draw exactly the same scene.

Viewer paths (under meshcat's root ``/meshcat``)::

    robot/visuals/<geometry>            robot visual geometry (or robot/joints/<joint> without one)
    surfaces/<name>                     environment surfaces
    contacts/<channel>/point            contact point sphere
    contacts/<channel>/label            channel name label (text)
    forces/<channel>/measured|desired   force arrows; children head, shaft
    supports/<name>/cop|cop_planned     centre-of-pressure markers of a support (a foot)
    supports/<name>/measured|planned    support force arrows from the CoP; children head, shaft
    targets/<name>                      motion target spheres
    legend/arrow, legend/label          length legend (a ``legend_force`` arrow and its text)
    floor                               a light floor slab, top at z = 0 (only when no surface
                                        of the scene is a floor: two coplanar faces would
                                        z-fight)
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Any

import meshcat
import meshcat.geometry as mg
import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from wbc.viz.meshes import IndexedMesh, simplified_mesh
from wbc.viz.scene import CameraView, Scene, SurfaceKind, node_name

SHAFT_RADIUS = 0.008  # measured-force arrow shaft radius [m]
HEAD_LENGTH = 0.035  # arrow head length [m]
DESIRED_RADIUS_FACTOR = 2.0  # desired-force arrow is a wider translucent sleeve
DESIRED_OPACITY = 0.3
POINT_RADIUS = 0.012  # contact point sphere radius [m]
TARGET_RADIUS = 0.015  # motion target sphere radius [m]
COP_RADIUS = 0.02  # centre-of-pressure disc radius [m]
COP_HEIGHT = 0.004  # … and thickness [m]
SUPPORT_SHAFT_RADIUS = 0.012  # support force arrow shaft radius [m]
SUPPORT_COLOR = 0x2E7D32  # support arrows and CoP markers (green)
LABEL_SIZE = 0.22  # side of the square text planes [m]
LIVE_LABEL_SIZE = 0.34  # live labels carry numbers: a longer line, shrunk to fit the canvas
RENDER_ORDER_DESIRED = 10  # force arrows and labels are drawn last, over everything
RENDER_ORDER_MEASURED = 11
RENDER_ORDER_LABEL = 12
_TINY = 1e-6  # scale of a hidden node (zero force, missing point)

_E_Y = np.array([0.0, 1.0, 0.0])


def rgb_int(color: tuple[float, float, float]) -> int:
    """RGB in [0, 1] → 0xRRGGBB."""
    r, g, b = (round(255 * c) for c in color)
    return (r << 16) | (g << 8) | b


class Plane(mg.Geometry):
    """A rectangle in its local xy plane, facing +z (three.js ``PlaneGeometry``)."""

    def __init__(self, width: float, height: float) -> None:
        super().__init__()
        self.width = width
        self.height = height

    def lower(self, object_data: Any) -> dict[str, Any]:
        """Serialise for meshcat."""
        return {
            "uuid": self.uuid,
            "type": "PlaneGeometry",
            "width": self.width,
            "height": self.height,
            "widthSegments": 1,
            "heightSegments": 1,
        }


class TextTexture(mg.Texture):
    """A texture drawn from text by the meshcat viewer (its ``_text`` texture type).

    The viewer draws one centred line of black text on a 256×256 transparent canvas and shrinks
    the font until the line fits.
    """

    def __init__(self, text: str, font_size: int = 44, font_face: str = "sans-serif") -> None:
        super().__init__()
        self.text = text
        self.font_size = font_size
        self.font_face = font_face

    def lower(self, object_data: Any) -> dict[str, Any]:
        """Serialise for meshcat."""
        return {
            "uuid": self.uuid,
            "type": "_text",
            "text": self.text,
            "font_size": self.font_size,
            "font_face": self.font_face,
        }


def text_object(
    text: str, size: float = LABEL_SIZE, *, on_top: bool = False
) -> tuple[Plane, mg.MeshBasicMaterial]:
    """Geometry and material of a square text plane of side ``size`` [m].

    ``on_top`` disables the depth test so that the text is never hidden by the robot (give its
    ``<object>`` a high ``renderOrder`` so that it is drawn last).
    """
    material = mg.MeshBasicMaterial(map=TextTexture(text), transparent=True, opacity=1.0)
    material.properties["depthWrite"] = False
    if on_top:
        material.properties["depthTest"] = False
    return Plane(size, size), material


class OrderedMesh(mg.Mesh):
    """A mesh with a three.js ``renderOrder`` (higher is drawn later among transparent objects).

    meshcat's ``set_property`` lower-cases property names, so ``renderOrder`` cannot be set after
    the fact; it goes into the object's JSON instead.
    """

    def __init__(self, geometry: mg.Geometry, material: mg.Material, render_order: int) -> None:
        super().__init__(geometry, material)
        self.render_order = render_order

    def lower(self) -> dict[str, Any]:
        """Serialise for meshcat."""
        data = super().lower()
        data["object"]["renderOrder"] = self.render_order
        return data


def draw_label(vis: meshcat.Visualizer, path: str, text: str, size: float = LABEL_SIZE) -> None:
    """(Re)draw the on-top text label at ``path``; ``size`` is the side of its square [m]."""
    vis[path].set_object(OrderedMesh(*text_object(text, size, on_top=True), RENDER_ORDER_LABEL))


def _translated(geometry_cls: type, offset: NDArray[np.float64]) -> type:
    """Subclass of a meshcat geometry whose object carries a fixed translation ``offset`` [m]."""
    T = np.eye(4)
    T[:3, 3] = offset
    # meshcat flattens the intrinsic matrix row-major while three.js reads it column-major:
    # hand it the transpose so that the translation lands where it belongs.
    T_colmajor = T.T.copy()
    return type(
        geometry_cls.__name__, (geometry_cls,), {"intrinsic_transform": lambda self: T_colmajor}
    )


def rotation_y_to(u: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation (3, 3) that maps the local +y axis onto the unit vector ``u``."""
    return pin.Quaternion.FromTwoVectors(_E_Y, u).toRotationMatrix()


def arrow_transforms(
    p: NDArray[np.float64], n: NDArray[np.float64], f: float, scale: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Transforms of an arrow node and of its shaft node for one force channel.

    The arrow is F = f_c·n, the force the robot exerts on the environment, drawn from the contact
    point: a press (f_c < 0) starts at p and points into the surface (seen through the
    semi-transparent surface, never hidden by the robot's own links); a pull points out of it.

    Args:
        p: contact point in the world (3,) [m].
        n: contact normal in the world (3,), out of the environment [-].
        f: contact force f_c = nᵀF [N] (DESIGN §1: F on the environment, press < 0).
        scale: arrow length per newton [m/N].

    Returns:
        ``T_world_arrow`` (4, 4): origin at the arrow tip p + |f_c|·scale·u (u = F/|F|), local +y
        along u, with a uniform scale below 1 for arrows shorter than two head lengths;
        ``T_arrow_shaft`` (4, 4): the shaft (a unit cylinder spanning y ∈ [−1, 0]) moved behind
        the head and stretched along y. A zero or non-finite input hides the arrow (scale 1e-6).
    """
    length = abs(f) * scale
    n_norm = float(np.linalg.norm(n)) if np.all(np.isfinite(n)) else 0.0
    T_shaft = np.eye(4)
    T_arrow = np.eye(4)
    if not (math.isfinite(length) and np.all(np.isfinite(p)) and n_norm > 1e-9) or length < 1e-5:
        T_arrow[:3, :3] *= _TINY
        T_arrow[:3, 3] = np.where(np.isfinite(p), p, 0.0)
        T_shaft[1, 1] = _TINY
        return T_arrow, T_shaft
    u = math.copysign(1.0, f) * n / n_norm
    if length >= 2.0 * HEAD_LENGTH:
        k, s = 1.0, length - HEAD_LENGTH
    else:
        k, s = length / (2.0 * HEAD_LENGTH), HEAD_LENGTH
    T_arrow[:3, :3] = k * rotation_y_to(u)
    T_arrow[:3, 3] = p + length * u
    T_shaft[1, 3] = -HEAD_LENGTH
    T_shaft[1, 1] = s
    return T_arrow, T_shaft


def billboard_rotation(camera: CameraView) -> NDArray[np.float64]:
    """Rotation (3, 3) turning a plane's +z toward the camera, its +y toward world up."""
    d = np.asarray(camera.position, dtype=float) - np.asarray(camera.target, dtype=float)
    d[2] = 0.0
    if np.linalg.norm(d) < 1e-9:
        d = np.array([1.0, 0.0, 0.0])
    z = d / np.linalg.norm(d)
    y = np.array([0.0, 0.0, 1.0])
    x = np.cross(y, z)
    return np.column_stack([x, y, z])


@dataclass(frozen=True)
class DynamicNode:
    """A viewer node whose transform changes over the run."""

    path: str  #: relative to /meshcat


@dataclass(frozen=True)
class LabelNode:
    """A text label that the live viewer rewrites with the channel's current forces."""

    path: str
    channel: str
    column: int


class SceneDrawer:
    """Draws a :class:`Scene` through a ``meshcat.Visualizer`` (live window or recorder)."""

    def __init__(self, scene: Scene) -> None:
        self.scene = scene
        self.camera = scene.default_camera()
        self._R_label = billboard_rotation(self.camera)
        self._data = scene.model.createData()
        self._visual_data = (
            None if scene.visual_model is None else pin.GeometryData(scene.visual_model)
        )
        self.nodes: list[DynamicNode] = []
        self.labels: list[LabelNode] = []
        # STL meshes drawn simplified carry their mesh scale in their vertices (a mirrored link,
        # scale (1, −1, 1), cannot be an animation track: position, quaternion, positive scale)
        cell = scene.mesh_resolution
        self._baked = [
            cell is not None and str(g.meshPath).lower().endswith(".stl")
            for g in (scene.visual_model.geometryObjects if scene.visual_model else ())
        ]
        self._build_node_list()

    # ----------------------------------------------------------------- static scene
    def draw_static(self, vis: meshcat.Visualizer) -> None:
        """Send every static object, the background, the camera, then frame 0."""
        # meshcat 0.3.2 draws its gradient with THREE.RGBFormat, which its three.js no longer
        # renders (a dark background): hide it; the page behind the canvas shows through.
        vis["/Background"].set_property("visible", False)
        vis["/Axes"].set_property("visible", False)
        vis["/Grid"].set_property("visible", False)  # replaced by a plain floor
        self._draw_floor(vis)
        self._draw_camera(vis)
        self._draw_robot(vis)
        self._draw_surfaces(vis)
        self._draw_channels(vis)
        self._draw_supports(vis)
        self._draw_targets(vis)
        self._draw_legend(vis)

    def _draw_floor(self, vis: meshcat.Visualizer) -> None:
        """A light 3 m × 3 m floor slab whose top is z = 0, under the camera target.

        Not drawn when the scene has its own floor surface (its top face would be coplanar).
        """
        if self.scene.has_floor:
            return
        T = np.eye(4)
        T[:2, 3] = np.asarray(self.camera.target[:2], dtype=float)
        T[2, 3] = -0.005
        vis["floor"].set_object(mg.Box([3.0, 3.0, 0.01]), mg.MeshLambertMaterial(color=0xE4E6EA))
        vis["floor"].set_transform(T)

    def _draw_camera(self, vis: meshcat.Visualizer) -> None:
        """Point the camera at the view's target.

        meshcat's orbit controls always look at the world origin (three.js ``lookAt`` of a
        target that stays at 0); a translated ``/Cameras/default`` moves the eye but not what it
        looks at. So the whole scene (everything under ``/meshcat``) is shifted by −target and the
        camera sits at ``position − target``: the origin it looks at is the target.
        """
        target = np.asarray(self.camera.target, dtype=float)
        d = np.asarray(self.camera.position, dtype=float) - target
        shift = np.eye(4)
        shift[:3, 3] = -target
        vis.set_transform(shift)
        vis["/Cameras/default"].set_transform(np.eye(4))
        # the camera lives in a frame rotated by Rx(90°): world (x, y, z) = local (x, −z, y)
        vis["/Cameras/default/rotated/<object>"].set_property(
            "position", [float(d[0]), float(d[2]), float(-d[1])]
        )

    def _draw_robot(self, vis: meshcat.Visualizer) -> None:
        scene = self.scene
        if scene.visual_model is not None:
            from pinocchio.visualize import MeshcatVisualizer

            loader = MeshcatVisualizer(scene.model, None, scene.visual_model)
            loader.viewer = vis
            loader.viewerRootNodeName = "robot"
            loader.viewerVisualGroupName = "robot/visuals"
            cell = scene.mesh_resolution
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)
                for k, g in enumerate(scene.visual_model.geometryObjects):
                    path = str(g.meshPath)
                    if self._baked[k]:
                        mesh = IndexedMesh(*_scaled(simplified_mesh(path, float(cell)), g))
                        vis[f"robot/visuals/{g.name}"].set_object(mesh, _mesh_material(g))
                    else:
                        loader.loadViewerGeometryObject(g, pin.GeometryType.VISUAL)
            return
        model = scene.model
        material = mg.MeshPhongMaterial(color=0x8C8C96)
        joint_material = mg.MeshPhongMaterial(color=0x3C3C46)
        for j in range(1, model.njoints):
            base = f"robot/joints/{node_name(model.names[j])}"
            vis[f"{base}/joint"].set_object(mg.Sphere(0.045), joint_material)
            for c in range(j + 1, model.njoints):
                if model.parents[c] != j:
                    continue
                offset = np.array(model.jointPlacements[c].translation)
                length = float(np.linalg.norm(offset))
                if length < 1e-4:
                    continue
                T = np.eye(4)
                T[:3, :3] = rotation_y_to(offset / length)
                T[:3, 3] = 0.5 * offset
                link = mg.Cylinder(length, 0.03)
                vis[f"{base}/link_{node_name(model.names[c])}"].set_object(link, material)
                vis[f"{base}/link_{node_name(model.names[c])}"].set_transform(T)

    def _draw_surfaces(self, vis: meshcat.Visualizer) -> None:
        for s in self.scene.surfaces:
            material = mg.MeshPhongMaterial(
                color=rgb_int(s.color), opacity=s.opacity, transparent=s.opacity < 1.0
            )
            material.properties["depthWrite"] = s.opacity >= 1.0
            T = np.array(s.T_world_surface)
            if s.kind is SurfaceKind.PLANE:
                sx, sy = s.extents
                box = mg.Box([sx, sy, s.thickness])
                T = T @ _translation([0.0, 0.0, -0.5 * s.thickness])
            else:
                box = mg.Box(list(s.extents))
            vis[f"surfaces/{node_name(s.name)}"].set_object(box, material)
            vis[f"surfaces/{node_name(s.name)}"].set_transform(T)

    def _draw_channels(self, vis: meshcat.Visualizer) -> None:
        for ch in self.scene.channels:
            color = rgb_int(ch.color)
            base = node_name(ch.name)
            vis[f"contacts/{base}/point"].set_object(
                mg.Sphere(POINT_RADIUS), mg.MeshPhongMaterial(color=color)
            )
            draw_label(vis, f"contacts/{base}/label", ch.name)
            for kind, radius, opacity, order in (
                ("measured", SHAFT_RADIUS, 1.0, RENDER_ORDER_MEASURED),
                (
                    "desired",
                    DESIRED_RADIUS_FACTOR * SHAFT_RADIUS,
                    DESIRED_OPACITY,
                    RENDER_ORDER_DESIRED,
                ),
            ):
                _draw_arrow_parts(vis, f"forces/{base}/{kind}", radius, color, opacity, order)

    def _draw_supports(self, vis: meshcat.Visualizer) -> None:
        disc = _translated(mg.Cylinder, np.zeros(3))(COP_HEIGHT, COP_RADIUS)
        for name in self.scene.support_names:
            base = f"supports/{node_name(name)}"
            for kind, opacity in (("cop", 1.0), ("cop_planned", DESIRED_OPACITY)):
                material = mg.MeshPhongMaterial(
                    color=SUPPORT_COLOR, opacity=opacity, transparent=opacity < 1.0
                )
                material.properties["depthTest"] = False  # seen through the sole
                vis[f"{base}/{kind}"].set_object(OrderedMesh(disc, material, RENDER_ORDER_LABEL))
            _draw_arrow_parts(vis, f"{base}/measured", SUPPORT_SHAFT_RADIUS, SUPPORT_COLOR, 1.0,
                              RENDER_ORDER_MEASURED)  # fmt: skip
            _draw_arrow_parts(vis, f"{base}/planned", DESIRED_RADIUS_FACTOR * SUPPORT_SHAFT_RADIUS,
                              SUPPORT_COLOR, DESIRED_OPACITY, RENDER_ORDER_DESIRED)  # fmt: skip

    def _draw_targets(self, vis: meshcat.Visualizer) -> None:
        for tg in self.scene.targets:
            material = mg.MeshPhongMaterial(color=rgb_int(tg.color), opacity=0.6, transparent=True)
            vis[f"targets/{node_name(tg.name)}"].set_object(mg.Sphere(TARGET_RADIUS), material)

    def _draw_legend(self, vis: meshcat.Visualizer) -> None:
        scene = self.scene
        origin = self.legend_origin()
        right = self._R_label[:, 0]  # screen-right direction of the default camera
        length = scene.legend_force * scene.force_scale
        _draw_arrow_parts(vis, "legend/arrow", SHAFT_RADIUS, 0x333333, 1.0)
        T_arrow, T_shaft = arrow_transforms(origin, right, scene.legend_force, scene.force_scale)
        vis["legend/arrow"].set_transform(T_arrow)
        vis["legend/arrow/shaft"].set_transform(T_shaft)
        text = f"{scene.legend_force:g} N"
        vis["legend/label"].set_object(*text_object(text, size=0.16))
        T = np.eye(4)
        T[:3, :3] = self._R_label
        T[:3, 3] = origin + 0.5 * length * right + np.array([0.0, 0.0, 0.035])
        vis["legend/label"].set_transform(T)

    def legend_origin(self) -> NDArray[np.float64]:
        """World point [m] where the legend arrow starts.

        On the most upward-facing surface (normal z > 0.7, e.g. the table): 2 cm above it, 12 cm
        inside its corner nearest to the camera. Without one, on the floor below the camera
        target, moved 40 % of the way toward the camera.
        """
        eye = np.asarray(self.camera.position, dtype=float)
        flat = [s for s in self.scene.surfaces if s.normal[2] > 0.7]
        if flat:
            s = max(flat, key=lambda surface: float(surface.normal[2]))
            T = s.T_world_surface
            if s.kind is SurfaceKind.PLANE:
                half = np.array([s.extents[0] / 2, s.extents[1] / 2, 0.0])
            else:
                half = 0.5 * np.array(s.extents)
            signs = np.array([[a, b, 1.0] for a in (-1.0, 1.0) for b in (-1.0, 1.0)])
            corners = (signs * half) @ T[:3, :3].T + T[:3, 3]
            corner = corners[np.argmin(np.linalg.norm(corners - eye, axis=1))]
            inward = np.asarray(T[:3, 3]) - corner
            inward[2] = 0.0
            inward /= max(float(np.linalg.norm(inward)), 1e-9)
            return corner + 0.12 * inward + np.array([0.0, 0.0, 0.02])
        target = np.asarray(self.camera.target, dtype=float)
        point = target + 0.4 * (eye - target)
        point[2] = 0.01
        return point

    # ----------------------------------------------------------------- dynamic nodes
    def _build_node_list(self) -> None:
        scene = self.scene
        if scene.visual_model is not None:
            for g in scene.visual_model.geometryObjects:
                self.nodes.append(DynamicNode(f"robot/visuals/{g.name}"))
        else:
            for j in range(1, scene.model.njoints):
                self.nodes.append(DynamicNode(f"robot/joints/{node_name(scene.model.names[j])}"))
        for ch in scene.channels:
            base = node_name(ch.name)
            self.nodes.append(DynamicNode(f"contacts/{base}/point"))
            self.nodes.append(DynamicNode(f"contacts/{base}/label"))
            self.labels.append(LabelNode(f"contacts/{base}/label", ch.name, scene.column(ch.name)))
            for kind in ("measured", "desired"):
                self.nodes.append(DynamicNode(f"forces/{base}/{kind}"))
                self.nodes.append(DynamicNode(f"forces/{base}/{kind}/shaft"))
        for name in scene.support_names:
            base = f"supports/{node_name(name)}"
            for kind in ("cop", "cop_planned"):
                self.nodes.append(DynamicNode(f"{base}/{kind}"))
            for kind in ("measured", "planned"):
                self.nodes.append(DynamicNode(f"{base}/{kind}"))
                self.nodes.append(DynamicNode(f"{base}/{kind}/shaft"))
        for tg in scene.targets:
            self.nodes.append(DynamicNode(f"targets/{node_name(tg.name)}"))

    def frame(self, i: int) -> list[NDArray[np.float64]]:
        """Transforms (4, 4) of every node of :attr:`nodes` at log sample ``i``."""
        scene = self.scene
        return self.frame_from(
            scene.q[i],
            scene.f_measured[i],
            scene.f_desired[i],
            scene.contact_points[i],
            scene.contact_normals[i],
            [tg.points[i] for tg in scene.targets],
            supports=(
                scene.support_wrench[i],
                scene.support_cop[i],
                scene.support_wrench_cmd[i],
                scene.support_cop_cmd[i],
            ),
        )

    def frame_from(
        self,
        q: NDArray[np.float64],
        f_measured: NDArray[np.float64],
        f_desired: NDArray[np.float64],
        contact_points: NDArray[np.float64],
        contact_normals: NDArray[np.float64],
        target_points: list[NDArray[np.float64]],
        supports: tuple[NDArray[np.float64], ...] | None = None,
    ) -> list[NDArray[np.float64]]:
        """Transforms (4, 4) of every node of :attr:`nodes` for one sample given as arrays.

        Args:
            q: (nq,) configuration.
            f_measured, f_desired: (m,) forces of the log's channels [N] (DESIGN §1 sign).
            contact_points, contact_normals: (m, 3) world points [m] and unit normals [-].
            target_points: one (3,) world point [m] per scene target.
            supports: (wrench (S, 6), CoP (S, 3), planned wrench (S, 6), planned CoP (S, 3)) of
                the scene's supports (the environment on the robot, world); None hides them.
        """
        scene = self.scene
        out: list[NDArray[np.float64]] = []
        model, data = scene.model, self._data
        pin.forwardKinematics(model, data, q)
        if scene.visual_model is not None:
            pin.updateGeometryPlacements(model, data, scene.visual_model, self._visual_data, q)
            for k, g in enumerate(scene.visual_model.geometryObjects):
                T = self._visual_data.oMg[k].homogeneous
                if self._baked[k]:
                    out.append(T)
                else:
                    out.append(T @ np.diag(np.append(np.asarray(g.meshScale, dtype=float), 1.0)))
        else:
            out.extend(data.oMi[j].homogeneous for j in range(1, model.njoints))
        for ch in scene.channels:
            c = scene.column(ch.name)
            p = np.asarray(contact_points[c], dtype=float)
            n = np.asarray(contact_normals[c], dtype=float)
            visible = bool(np.all(np.isfinite(p)))
            T_point = np.eye(4)
            if visible:
                T_point[:3, 3] = p
            else:
                T_point[:3, :3] *= _TINY
            out.append(T_point)
            T_label = np.eye(4)
            T_label[:3, :3] = self._R_label
            n_ok = bool(np.all(np.isfinite(n)) and np.linalg.norm(n) > 1e-9)
            n_unit = n / np.linalg.norm(n) if n_ok else np.zeros(3)
            if visible:
                T_label[:3, 3] = p + 0.06 * n_unit + np.array([0.0, 0.0, 0.04])
            else:
                T_label[:3, :3] *= _TINY
            out.append(T_label)
            for f in (f_measured[c], f_desired[c]):
                T_arrow, T_shaft = arrow_transforms(p, n, float(f), scene.force_scale)
                out.append(T_arrow)
                out.append(T_shaft)
        S = len(scene.support_names)
        if supports is None:
            nan6, nan3 = np.full((S, 6), np.nan), np.full((S, 3), np.nan)
            supports = (nan6, nan3, nan6, nan3)
        wrench, cop, wrench_cmd, cop_cmd = (np.asarray(a, dtype=float) for a in supports)
        for k in range(S):
            for p in (cop[k], cop_cmd[k]):
                T = np.eye(4)
                T[:3, :3] = rotation_y_to(np.array([0.0, 0.0, 1.0]))  # the disc lies flat
                if np.all(np.isfinite(p)):
                    T[:3, 3] = p
                else:
                    T[:3, :3] *= _TINY
                out.append(T)
            for w, p in ((wrench[k], cop[k]), (wrench_cmd[k], cop_cmd[k])):
                F = w[:3]
                magnitude = float(np.linalg.norm(F)) if np.all(np.isfinite(F)) else 0.0
                direction = F / magnitude if magnitude > 0.0 else np.zeros(3)
                T_arrow, T_shaft = arrow_transforms(
                    p, direction, magnitude, scene.support_force_scale
                )
                out.append(T_arrow)
                out.append(T_shaft)
        for p in target_points:
            T = np.eye(4)
            if np.all(np.isfinite(p)):
                T[:3, 3] = p
            else:
                T[:3, :3] *= _TINY
            out.append(T)
        return out

    def label_text(self, label: LabelNode, i: int) -> str:
        """Live label text of a channel at sample ``i``: measured and desired forces [N]."""
        f_m = self.scene.f_measured[i, label.column]
        f_d = self.scene.f_desired[i, label.column]
        return f"{label.channel} {f_m:+.1f} N ({f_d:+.1f})"


def _scaled(
    mesh: tuple[NDArray[np.float32], NDArray[np.uint32], NDArray[np.float32]],
    g: pin.GeometryObject,
) -> tuple[NDArray[np.float32], NDArray[np.uint32], NDArray[np.float32]]:
    """A mesh with the geometry's ``meshScale`` applied to its vertices (and normals).

    A mirroring scale (negative determinant) also reverses each face's winding, so that the
    faces keep facing outward (three.js culls back faces).
    """
    vertices, faces, normals = mesh
    scale = np.asarray(g.meshScale, dtype=np.float64)
    if np.all(scale == 1.0):
        return mesh
    v = (vertices * scale).astype(np.float32)
    n = normals / scale  # normals transform with the inverse transpose
    n = (n / np.linalg.norm(n, axis=1, keepdims=True)).astype(np.float32)
    f = faces[:, ::-1].copy() if np.prod(scale) < 0.0 else faces
    return v, f, n


def _mesh_material(g: pin.GeometryObject) -> mg.MeshPhongMaterial:
    """The Phong material of a visual geometry object, from its URDF colour."""
    rgba = np.asarray(g.meshColor, dtype=float)
    material = mg.MeshPhongMaterial(color=rgb_int(tuple(np.clip(rgba[:3], 0.0, 1.0))))
    if rgba[3] < 1.0:
        material.transparent = True
        material.opacity = float(rgba[3])
    return material


def _translation(p: list[float]) -> NDArray[np.float64]:
    T = np.eye(4)
    T[:3, 3] = p
    return T


def _draw_arrow_parts(
    vis: meshcat.Visualizer,
    path: str,
    radius: float,
    color: int,
    opacity: float,
    render_order: int | None = None,
) -> None:
    """Head (cone) and shaft (unit cylinder) of an arrow under ``path``.

    With ``render_order`` the arrow is drawn over everything (no depth test, drawn after the
    translucent surfaces in that order), so a force arrow inside a surface or behind a link stays
    visible.
    """
    material = mg.MeshPhongMaterial(
        color=color, opacity=opacity, transparent=opacity < 1.0 or render_order is not None
    )
    if opacity < 1.0 or render_order is not None:
        material.properties["depthWrite"] = False
    if render_order is not None:
        material.properties["depthTest"] = False
    head_cls = _translated(mg.Cylinder, np.array([0.0, -0.5 * HEAD_LENGTH, 0.0]))
    head = head_cls(HEAD_LENGTH, radiusTop=0.0, radiusBottom=2.2 * radius)
    shaft_cls = _translated(mg.Cylinder, np.array([0.0, -0.5, 0.0]))
    shaft = shaft_cls(1.0, radius)
    order = 0 if render_order is None else render_order
    vis[f"{path}/head"].set_object(OrderedMesh(head, material, order))
    vis[f"{path}/shaft"].set_object(OrderedMesh(shaft, material, order))
