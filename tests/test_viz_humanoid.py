"""The viewer on humanoids: meshes resolve and shrink, supports drawn, camera, floor, replay size.

Scenes come from :mod:`humanoid_scenes` (a robot.yaml pose, its surfaces, a made-up log).
"""

from __future__ import annotations

import math
import os

import meshcat
import numpy as np
import pytest
import umsgpack
from humanoid_scenes import humanoid_scene
from test_viz import decode_replay

from wbc import robots
from wbc.viz import write_replay_html
from wbc.viz._draw import SceneDrawer
from wbc.viz.meshes import read_stl, simplified_mesh
from wbc.viz.replay import _RecordingWindow

CASES = [("talos", "forearm_and_hand"), ("g1", "hands_on_table")]


@pytest.fixture(scope="module", params=CASES, ids=[c[0] for c in CASES])
def scene_log(request):
    return humanoid_scene(*request.param, duration=10.0)


@pytest.mark.parametrize("name", ["talos", "g1"])
def test_meshes_resolve(name: str) -> None:
    """Every visual geometry of the humanoids is a mesh file that exists, or a primitive."""
    robot = robots.load(name)
    assert robot.visual_model is not None
    meshes = [g for g in robot.visual_model.geometryObjects if g.meshPath.lower().endswith(".stl")]
    assert len(meshes) >= 25
    for g in meshes:
        assert os.path.isfile(g.meshPath), g.meshPath


def test_vertex_clustering_keeps_the_shape() -> None:
    """The simplified G1 foot keeps its bounding box to a cell and loses most triangles."""
    robot = robots.load("g1")
    g = next(g for g in robot.visual_model.geometryObjects if "left_ankle_roll" in g.name)
    corners = read_stl(g.meshPath)
    vertices, faces, normals = simplified_mesh(g.meshPath, 0.003)
    np.testing.assert_allclose(vertices.min(0), corners.min(0), atol=0.003)
    np.testing.assert_allclose(vertices.max(0), corners.max(0), atol=0.003)
    assert len(faces) < 0.7 * len(corners) / 3
    assert faces.max() < len(vertices)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-5)
    # the sole faces down: the lowest vertices' normals point to −z
    low = vertices[:, 2] < corners[:, 2].min() + 1e-3
    assert np.median(normals[low, 2]) < -0.5


def test_ten_second_replay_is_under_10_mb(scene_log, tmp_path) -> None:
    scene, _ = scene_log
    assert scene.t[-1] == pytest.approx(10.0, abs=0.01)
    page = write_replay_html(scene, tmp_path / "replay.html")
    size = page.stat().st_size
    print(f"{scene.title}: {size / 1e6:.2f} MB")
    assert size < 10e6
    commands = decode_replay(page.read_text())
    robot_objects = [
        c for c in commands if c["type"] == "set_object" and "/robot/visuals/" in c["path"]
    ]
    assert len(robot_objects) == len(scene.visual_model.geometryObjects)
    # the STL meshes are sent as indexed buffer geometries, not as files
    stl = [c for c in robot_objects if c["object"]["geometries"][0]["type"] == "BufferGeometry"]
    assert len(stl) >= 25


def test_floor_surface_replaces_the_default_floor(scene_log) -> None:
    """Two coplanar floors would z-fight: with a floor surface, no default slab is drawn."""
    scene, _ = scene_log
    assert scene.has_floor
    window = _RecordingWindow()
    SceneDrawer(scene).draw_static(meshcat.Visualizer(window=window))
    commands = [umsgpack.unpackb(p) for p in window.packed]
    paths = [c["path"] for c in commands if c["type"] == "set_object"]
    assert "/meshcat/floor" not in paths
    assert "/meshcat/surfaces/floor" in paths
    floor = next(c for c in commands if c.get("path") == "/meshcat/surfaces/floor")
    assert floor["object"]["materials"][0].get("opacity", 1.0) == 1.0


def _in_view(camera, points: np.ndarray, aspect: float = 1280 / 800) -> np.ndarray:
    """Whether world points fall inside a 75° (vertical) perspective view of ``camera``."""
    eye, target = np.asarray(camera.position), np.asarray(camera.target)
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    rel = points - eye
    depth = rel @ forward
    tan_v = math.tan(math.radians(75.0) / 2)
    x = (rel @ right) / (depth * tan_v * aspect)
    y = (rel @ up) / (depth * tan_v)
    return (depth > 0) & (np.abs(x) < 1) & (np.abs(y) < 1)


def test_camera_frames_the_standing_humanoid(scene_log) -> None:
    """Every mesh corner of the robot is in view, and the robot fills a good part of it."""
    scene, _ = scene_log
    cam = scene.default_camera()
    corners = scene._mesh_points()
    inside = _in_view(cam, corners)
    assert inside.all(), f"{(~inside).sum()} of {len(corners)} mesh corners out of view"
    height = corners[:, 2].max() - max(corners[:, 2].min(), 0.0)
    distance = np.linalg.norm(np.subtract(cam.position, cam.target))
    view_height = 2 * distance * math.tan(math.radians(75.0) / 2)
    assert height > 0.4 * view_height  # the robot is not a speck
    # the camera is not behind a wall the robot touches (x = const plane, normal −x)
    for s in scene.surfaces:
        if abs(s.normal[0]) > 0.99:
            wall_x = s.T_world_surface[0, 3]
            assert cam.position[0] < wall_x


def test_support_arrows_start_at_the_cop(scene_log) -> None:
    """The support arrow is the logged force, from the logged CoP; the CoP disc sits there."""
    scene, log = scene_log
    drawer = SceneDrawer(scene)
    paths = [n.path for n in drawer.nodes]
    i = 1234
    frame = drawer.frame(i)
    for k, name in enumerate(scene.support_names):
        T_cop = frame[paths.index(f"supports/{name}/cop")]
        np.testing.assert_allclose(T_cop[:3, 3], log.support_cop[i, k], atol=1e-12)
        T_arrow = frame[paths.index(f"supports/{name}/measured")]
        F = log.support_wrench[i, k, :3]
        tip = log.support_cop[i, k] + scene.support_force_scale * F
        np.testing.assert_allclose(T_arrow[:3, 3], tip, atol=1e-9)
        T_plan = frame[paths.index(f"supports/{name}/planned")]
        F_cmd = log.support_wrench_cmd[i, k, :3]
        tip = log.support_cop_cmd[i, k] + scene.support_force_scale * F_cmd
        np.testing.assert_allclose(T_plan[:3, 3], tip, atol=1e-9)


def test_unloaded_support_is_hidden(scene_log) -> None:
    scene, _ = scene_log
    drawer = SceneDrawer(scene)
    S = len(scene.support_names)
    nan = (np.full((S, 6), np.nan), np.full((S, 3), np.nan)) * 2
    frame = drawer.frame_from(
        scene.q[0], scene.f_measured[0], scene.f_desired[0], scene.contact_points[0],
        scene.contact_normals[0], [], supports=nan,
    )  # fmt: skip
    paths = [n.path for n in drawer.nodes]
    for name in scene.support_names:
        for kind in ("cop", "cop_planned", "measured", "planned"):
            T = frame[paths.index(f"supports/{name}/{kind}")]
            assert np.abs(T[:3, :3]).max() < 1e-5


def test_mirrored_links_are_drawn_as_rigid_motions(scene_log) -> None:
    """Mirrored meshes (TALOS's right limbs: the left meshes at scale (1, −1, 1)) move rigidly.

    The scale goes into the vertices (faces rewound), so every robot node's transform is a rigid
    motion, which an animation track (position, quaternion, positive scale) reproduces.
    """
    scene, _ = scene_log
    drawer = SceneDrawer(scene)
    frame = drawer.frame(0)
    for node, T in zip(drawer.nodes, frame, strict=False):
        if node.path.startswith("robot/visuals/"):
            R = T[:3, :3]
            np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
            assert np.linalg.det(R) == pytest.approx(1.0)
    mirrored = [g for g in scene.visual_model.geometryObjects if np.prod(g.meshScale) < 0]
    if scene.robot_name == "talos":
        assert len(mirrored) >= 10
    from wbc.viz._draw import _scaled

    for g in mirrored:
        raw = simplified_mesh(g.meshPath, 0.003)
        v, f, n = _scaled(raw, g)
        np.testing.assert_allclose(v, raw[0] * np.asarray(g.meshScale), atol=1e-6)
        np.testing.assert_array_equal(f, raw[1][:, ::-1])
        # outward normals stay outward: along (vertex − centroid) on average, as before
        c = v.mean(axis=0)
        assert np.mean(np.sum((v - c) * n, axis=1)) > 0
