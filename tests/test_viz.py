"""wbc.viz: scene validation, arrow geometry, the offline replay's content and the live server."""

from __future__ import annotations

import base64
import json
import os
import re
import types
import urllib.request
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import umsgpack

from wbc.errors import ConfigError, InvalidState
from wbc.viz import (
    MeshcatViewer,
    MotionTargetVisual,
    SurfaceVisual,
    build_scene,
    surface_visual,
    surface_visuals,
    write_replay_html,
)
from wbc.viz._draw import HEAD_LENGTH, SceneDrawer, arrow_transforms
from wbc.viz.replay import replay_sample_indices
from wbc.viz.viewer import free_port

CHANNELS = ("table", "board")
NORMALS = np.array([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # robot.yaml experiments.two_contacts


def puma_log(duration: float, dt: float = 0.002) -> tuple[object, types.SimpleNamespace]:
    """A synthetic two-contact run of the PUMA: wrist joint swinging, force steps."""
    from wbc import robots

    robot = robots.load("puma560")
    model, data = robot.model, robot.model.createData()
    t = np.arange(0.0, duration + 1e-9, dt)
    q = np.tile(robot.pose("two_contacts"), (len(t), 1))
    q[:, 3] += 0.05 * np.sin(2 * np.pi * t)
    frames = [model.getFrameId("table_tip"), model.getFrameId("board_tip")]
    points = np.zeros((len(t), 2, 3))
    for i in range(len(t)):
        pin.framesForwardKinematics(model, data, q[i])
        for c, f in enumerate(frames):
            points[i, c] = data.oMf[f].translation
    f_desired = np.where(t[:, None] < duration / 2, [-10.0, -5.0], [-15.0, -10.0])
    f_measured = f_desired + np.sin(7.0 * t)[:, None]
    log = types.SimpleNamespace(
        t=t,
        q=q,
        f_measured=f_measured,
        f_desired=f_desired,
        channels=np.array(CHANNELS),
        contact_points=points,
        contact_normals=np.tile(NORMALS, (len(t), 1, 1)),
        meta={"scenario": "test_two_contacts"},
    )
    return robot, log


def puma_surfaces() -> list[SurfaceVisual]:
    T_table = np.eye(4)
    T_table[:3, 3] = [0.6, 0.0, 0.2]
    T_board = np.eye(4)
    T_board[:3, :3] = pin.utils.rotate("x", np.pi / 2)  # z → −y: the board faces the robot
    T_board[:3, 3] = [0.6, 0.35, 0.5]
    return [
        SurfaceVisual("table", "plane", T_table, (0.8, 1.0)),
        SurfaceVisual("board", "plane", T_board, (0.8, 0.6), color=(0.3, 0.5, 0.6)),
    ]


def puma_scene(duration: float = 1.0):
    robot, log = puma_log(duration)
    target = MotionTargetVisual("wrist", log.contact_points[:, 0] + [0.0, 0.0, 0.25])
    return build_scene(robot, log, surfaces=puma_surfaces(), targets=[target]), log


def decode_replay(html: str) -> list[dict]:
    match = re.search(r"var wbcCommands = (\[.*?\]);", html, re.S)
    assert match is not None
    return [umsgpack.unpackb(base64.b64decode(c)) for c in json.loads(match.group(1))]


def f32(ext: umsgpack.Ext) -> np.ndarray:
    assert ext.type == 0x17
    return np.frombuffer(ext.data, dtype="<f4")


# --------------------------------------------------------------------------- arrows


def _world(T: np.ndarray, p_local: list[float]) -> np.ndarray:
    return (T @ np.append(p_local, 1.0))[:3]


@pytest.mark.parametrize("f", [-15.0, -10.0, -0.5, 0.3, 7.0])
def test_arrow_starts_at_contact_and_draws_F(f: float) -> None:
    """Tail at the contact point, tip at p + f_c·scale·n: the arrow is F = f_c n."""
    rng = np.random.default_rng(3)
    p = rng.normal(size=3)
    n = rng.normal(size=3)
    n /= np.linalg.norm(n)
    scale = 0.02
    T_arrow, T_shaft = arrow_transforms(p, n, f, scale)
    tip = _world(T_arrow, [0.0, 0.0, 0.0])
    tail = _world(T_arrow @ T_shaft, [0.0, -1.0, 0.0])  # far end of the unit shaft
    np.testing.assert_allclose(tip, p + f * scale * n, atol=1e-12)
    np.testing.assert_allclose(tail, p, atol=1e-12)
    # the head (cone apex at the origin, base at y = −HEAD_LENGTH) points along F
    base = _world(T_arrow, [0.0, -HEAD_LENGTH, 0.0])
    direction = (tip - base) / np.linalg.norm(tip - base)
    np.testing.assert_allclose(direction, np.sign(f) * n, atol=1e-12)


def test_press_points_into_the_surface() -> None:
    """docs/design.md §1: pressing is f_c < 0, F points against n (into the table, −z)."""
    T_arrow, _ = arrow_transforms(np.zeros(3), np.array([0.0, 0.0, 1.0]), -10.0, 0.01)
    assert T_arrow[2, 3] == pytest.approx(-0.1)


@pytest.mark.parametrize("bad", [0.0, np.nan])
def test_zero_or_nan_force_hides_the_arrow(bad: float) -> None:
    T_arrow, _ = arrow_transforms(np.ones(3), np.array([0.0, 0.0, 1.0]), bad, 0.01)
    assert np.abs(T_arrow[:3, :3]).max() < 1e-5


# --------------------------------------------------------------------------- scene


def test_scene_arrays_are_read_only_copies() -> None:
    scene, log = puma_scene(0.1)
    assert not scene.q.flags.writeable
    log.q[0, 0] = 123.0
    assert scene.q[0, 0] != 123.0


def test_scene_rejects_wrong_shapes_and_unknown_names() -> None:
    robot, log = puma_log(0.1)
    log.f_measured = log.f_measured[:, :1]
    with pytest.raises(InvalidState, match="f_measured"):
        build_scene(robot, log)
    robot, log = puma_log(0.1)
    with pytest.raises(ConfigError, match="channels: table, board"):
        build_scene(robot, log, channels=["wall"])
    with pytest.raises(ConfigError, match="allowed: plane, box"):
        SurfaceVisual("x", "disc", np.eye(4), (1.0, 1.0))
    with pytest.raises(ConfigError, match="rigid"):
        SurfaceVisual("x", "plane", 2.0 * np.eye(4), (1.0, 1.0))


def test_default_camera_sees_the_contacts() -> None:
    """The automatic camera looks at the scene from outside its bounding box, toward it."""
    scene, log = puma_scene(0.2)
    cam = scene.default_camera()
    eye, target = np.array(cam.position), np.array(cam.target)
    to_contact = log.contact_points[0].mean(axis=0) - eye
    view = (target - eye) / np.linalg.norm(target - eye)
    angle = np.degrees(np.arccos(to_contact @ view / np.linalg.norm(to_contact)))
    assert angle < 75.0 / 2  # inside the vertical half field of view
    assert np.linalg.norm(eye - target) > 1.0


def test_surface_visuals_follow_the_plant_surfaces() -> None:
    """Plane patch: z axis on the normal, centred on the touching contacts; box: its own pose."""
    from wbc.plant.surfaces import Box, Plane, tangent_axes

    n = np.array([-0.9, 0.1, -0.4])
    n /= np.linalg.norm(n)
    plane = Plane(name="link3_surface", point=[0.5, 0.1, 0.6], normal=n, stiffness=1.0)
    T_box = np.eye(4)
    T_box[:3, 3] = [1.0, 2.0, 3.0]
    box = Box(name="crate", T_world_box=T_box, half_extents=[0.1, 0.2, 0.3], stiffness=1.0)
    touching = np.array([0.5, 0.1, 0.6]) + 0.2 * tangent_axes(n)[0] + 0.001 * n
    far = np.array([5.0, 5.0, 5.0])
    vis_plane, vis_box = surface_visuals([plane, box], np.array([[touching, far]]))
    np.testing.assert_allclose(vis_plane.normal, n, atol=1e-12)
    T = vis_plane.T_world_surface
    np.testing.assert_allclose(n @ (T[:3, 3] - plane.point), 0.0, atol=1e-12)  # on the plane
    np.testing.assert_allclose(T[:3, 3], touching - 0.001 * n, atol=1e-12)  # under the contact
    assert vis_plane.extents == plane.size
    np.testing.assert_allclose(vis_box.T_world_surface, T_box)
    assert vis_box.extents == (0.2, 0.4, 0.6)
    with pytest.raises(ConfigError, match="neither a plane"):
        surface_visual(object())
    # build_scene converts plant surfaces itself, keeping the given order
    robot, log = puma_log(0.1)
    scene = build_scene(robot, log, surfaces=[puma_surfaces()[0], plane])
    assert [s.name for s in scene.surfaces] == ["table", "link3_surface"]


def test_moment_channels_get_no_arrow_by_default() -> None:
    robot, log = puma_log(0.1)
    log.channels = np.array(["table", "table/m0"])
    scene = build_scene(robot, log)
    assert [c.name for c in scene.channels] == ["table"]


def test_robot_without_visual_model_gets_joint_spheres() -> None:
    robot, log = puma_log(0.1)
    bare = types.SimpleNamespace(name="bare", model=robot.model, visual_model=None)
    drawer = SceneDrawer(build_scene(bare, log))
    paths = [n.path for n in drawer.nodes]
    assert paths[: robot.model.njoints - 1] == [
        f"robot/joints/{robot.model.names[j]}" for j in range(1, robot.model.njoints)
    ]
    # joint nodes follow pinocchio's joint placements
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, log.q[5])
    frame = drawer.frame(5)
    for j in range(1, robot.model.njoints):
        np.testing.assert_allclose(frame[j - 1], data.oMi[j].homogeneous, atol=1e-12)


# --------------------------------------------------------------------------- replay


def test_replay_samples_are_the_last_at_or_before_each_frame_time() -> None:
    dt, fps = 0.002, 30.0
    t = np.arange(0.0, 1.0 + 1e-9, dt)
    idx = replay_sample_indices(t, fps)
    k = np.arange(len(idx))
    np.testing.assert_array_equal(idx, np.floor(k / fps / dt + 1e-6).astype(int))
    assert len(idx) == 31
    assert idx[-1] == len(t) - 1


def test_replay_is_self_contained_and_holds_the_scene(tmp_path: Path) -> None:
    scene, log = puma_scene(1.0)
    path = write_replay_html(scene, tmp_path / "replay.html", fps=30.0)
    html = path.read_text()
    # no external resource: no src/href attribute, the viewer script is inline
    assert not re.search(r"<(script|link|img)[^>]+(src|href)=", html)
    assert "MeshCat.Viewer" in html
    assert len(html) > 800_000
    commands = decode_replay(html)
    objects = {c["path"] for c in commands if c["type"] == "set_object"}
    for g in scene.visual_model.geometryObjects:
        assert f"/meshcat/robot/visuals/{g.name}" in objects
    for name in ("surfaces/table", "surfaces/board", "legend/arrow/head", "targets/wrist"):
        assert f"/meshcat/{name}" in objects
    for ch in CHANNELS:
        for part in ("measured/head", "measured/shaft", "desired/head", "desired/shaft"):
            assert f"/meshcat/forces/{ch}/{part}" in objects
        assert f"/meshcat/contacts/{ch}/point" in objects
    (animation,) = [c for c in commands if c["type"] == "set_animation"]
    clips = {a["path"]: a["clip"] for a in animation["animations"]}
    K = len(replay_sample_indices(scene.t, 30.0))
    assert K == 31
    # the measured table arrow's tip follows p + f̂·scale·n of the log, frame by frame
    clip = clips["/meshcat/forces/table/measured"]
    tracks = {tr["name"]: tr for tr in clip["tracks"]}
    times = f32(tracks[".position"]["times"])
    tip = f32(tracks[".position"]["values"]).reshape(-1, 3)
    np.testing.assert_array_equal(times, np.arange(K))  # one key per frame, in frames
    idx = replay_sample_indices(scene.t, 30.0)
    expected = (
        log.contact_points[idx, 0] + scene.force_scale * log.f_measured[idx, 0, None] * NORMALS[0]
    )
    np.testing.assert_allclose(tip, expected, atol=2e-6)
    # a robot link's animation matches pinocchio's frame placement of its parent joint
    g_id = scene.visual_model.getGeometryId("table_tip_0")
    g = scene.visual_model.geometryObjects[g_id]
    data = scene.model.createData()
    positions = f32(clips["/meshcat/robot/visuals/table_tip_0"]["tracks"][0]["values"])
    for k in (0, K // 2, K - 1):
        pin.forwardKinematics(scene.model, data, log.q[idx[k]])
        T = data.oMi[g.parentJoint] * g.placement
        np.testing.assert_allclose(positions.reshape(-1, 3)[k], T.translation, atol=2e-6)


def test_lost_contact_points_hide_their_point_label_and_arrows(tmp_path: Path) -> None:
    robot, log = puma_log(0.2)
    log.contact_points[40:60, 1] = np.nan  # the board contact is not estimated for a while
    scene = build_scene(robot, log, surfaces=puma_surfaces())
    drawer = SceneDrawer(scene)
    frame = dict(zip([n.path for n in drawer.nodes], drawer.frame(50), strict=True))
    for path in ("point", "label"):
        assert np.abs(frame[f"contacts/board/{path}"][:3, :3]).max() < 1e-5
    for kind in ("measured", "desired"):
        assert np.abs(frame[f"forces/board/{kind}"][:3, :3]).max() < 1e-5
        assert np.abs(frame[f"forces/table/{kind}"][:3, :3]).max() > 0.5  # the other is drawn
    assert all(np.all(np.isfinite(T)) for T in frame.values())
    html = write_replay_html(scene, tmp_path / "r.html").read_text()
    assert "NaN" not in html.split("var wbcCommands")[1].split("var wbcPanel")[0]


def test_a_run_without_contacts_replays(tmp_path: Path) -> None:
    robot, log = puma_log(0.2)
    log.channels = np.array([], dtype=str)
    for name in ("f_measured", "f_desired"):
        setattr(log, name, np.zeros((len(log.t), 0)))
    for name in ("contact_points", "contact_normals"):
        setattr(log, name, np.zeros((len(log.t), 0, 3)))
    scene = build_scene(robot, log)
    assert scene.channels == ()
    commands = decode_replay(write_replay_html(scene, tmp_path / "r.html").read_text())
    assert not any("/forces/" in c.get("path", "") for c in commands)


def test_replay_of_ten_seconds_stays_small(tmp_path: Path) -> None:
    scene, _ = puma_scene(10.0)
    size = write_replay_html(scene, tmp_path / "r.html").stat().st_size
    print(f"replay of a 10 s run at 30 fps: {size / 1e6:.2f} MB")
    assert size < 3e6


def test_replay_rejects_bad_arguments(tmp_path: Path) -> None:
    scene, _ = puma_scene(0.1)
    with pytest.raises(ConfigError, match="fps"):
        write_replay_html(scene, tmp_path / "r.html", fps=0.0)
    with pytest.raises(ConfigError, match="does not exist"):
        write_replay_html(scene, tmp_path / "missing" / "r.html")


# --------------------------------------------------------------------------- live viewer


def _processes_mentioning(text: str) -> list[int]:
    pids = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            cmdline = Path(f"/proc/{entry}/cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        if text in cmdline:
            pids.append(int(entry))
    return pids


def test_live_viewer_serves_frames_and_shuts_down_cleanly() -> None:
    scene, log = puma_scene(0.3)
    viewer = MeshcatViewer(scene, label_period=0.1)
    try:
        port = free_port()
        url = viewer.open(port=port, quiet=True)
        pid = viewer.server_pid
        assert pid is not None
        assert url == f"http://127.0.0.1:{port}/static/"
        proc = viewer._proc  # the Popen, to check poll() after close
        with urllib.request.urlopen(url, timeout=10) as page:  # the viewer page is served
            assert page.status == 200
            assert b"meshcat" in page.read().lower()
        for i in (0, 10, -1):
            viewer.show(i)
        viewer.show_sample(
            log.q[3], log.f_measured[3], log.f_desired[3], log.contact_points[3], NORMALS
        )
        viewer.animate(speed=4.0)
        with pytest.raises(InvalidState, match="out of range"):
            viewer.show(10_000)
        # the server holds what we sent: objects and the last transforms
        served = viewer.server_scene_html()
        blobs = re.findall(r"octet-binary;base64,([A-Za-z0-9+/=]+)", served)
        paths = {umsgpack.unpackb(base64.b64decode(b)).get("path") for b in blobs}
        assert "/meshcat/forces/table/measured/head" in paths
        assert "/meshcat/robot/visuals/table_tip_0" in paths
        assert any(p == f"/meshcat/contacts/{CHANNELS[0]}/label" for p in paths)
    finally:
        viewer.close()
    assert proc is not None
    assert proc.poll() is not None
    assert not Path(f"/proc/{pid}").exists()
    assert _processes_mentioning(f"127.0.0.1:{port}") == []
    viewer.close()  # idempotent


def test_viewer_requires_open_and_valid_speed() -> None:
    scene, _ = puma_scene(0.1)
    viewer = MeshcatViewer(scene)
    with pytest.raises(InvalidState, match="open"):
        viewer.show(0)
    with pytest.raises(ConfigError, match="speed"):
        viewer.animate(speed=0.0)
