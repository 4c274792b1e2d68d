"""The humanoids' robot data: initial poses (PlaCo IK) on their surfaces, added frames, schema.

Each pose stored in robot.yaml is checked on wbc's own model, independently of the solver that
found it: the soles flat on the floor, every contact geometry of the experiment tangent to its
surface, the CoM over the feet, the joints inside their limits. The G1's added sole frames are
compared with PlaCo's forward kinematics of the URDF with the same frame written as a fixed link.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml

from wbc import robots
from wbc.errors import ConfigError
from wbc.plant import Sphere, expand_robot_info

HUMANOIDS = ("talos", "g1")
ROBOTS = Path(__file__).resolve().parent.parent / "robots"


def _experiments(name: str) -> list[tuple[str, dict]]:
    robot = robots.load(name, visuals=False)
    return [(name, exp) for exp in robot.info.experiments.values()]


CASES = [c for name in HUMANOIDS for c in _experiments(name)]


def _distance(geom: dict, T: pin.SE3, surface: dict) -> list[float]:
    """Signed distance of a sphere/capsule to a plane [m] (each capsule end)."""
    n = np.asarray(surface["normal"], float)
    p0 = np.asarray(surface["point"], float)
    if geom["shape"] == "sphere":
        centres = [T.act(np.asarray(geom["center"], float))]
    else:
        centres = [T.act(np.asarray(geom["from"], float)), T.act(np.asarray(geom["to"], float))]
    return [float(n @ (c - p0)) - geom["radius"] for c in centres]


@pytest.mark.parametrize(("name", "exp"), CASES, ids=[f"{n}-{e['pose']}" for n, e in CASES])
def test_pose_rests_on_its_surfaces(name: str, exp: dict) -> None:
    robot = robots.load(name, visuals=False)
    model, data = robot.model, robot.model.createData()
    q = robot.pose(exp["pose"])
    assert np.all(q >= model.lowerPositionLimit - 1e-9)
    assert np.all(q <= model.upperPositionLimit + 1e-9)
    pin.framesForwardKinematics(model, data, q)
    geoms = {g["name"]: g for g in robot.info.contact_geometry}
    surfaces = {s["name"]: s for s in exp["surfaces"]}
    corners = []
    for sup in exp["supports"]:
        T = data.oMf[robot.frame_id(sup["frame"])]
        foot = geoms[sup["geometry"]]
        assert foot["shape"] == "sole"
        normal_world = T.rotation @ np.asarray(foot["normal"])
        assert math.acos(min(1.0, normal_world[2])) < 1e-6  # flat
        for c in foot["corners"]:
            p = T.act(np.asarray(c, float))
            assert abs(p[2]) < 1e-6  # on the floor
            corners.append(p[:2])
    for c in exp["contacts"]:
        geom, surface = geoms[c["geometry"]], surfaces[c["surface"]]
        T = data.oMf[robot.frame_id(geom["frame"])]
        gaps = _distance(geom, T, surface)
        assert np.abs(gaps).max() < 1e-6, f"{c['geometry']} on {c['surface']}: gaps {gaps}"
        if surface.get("bounded"):  # inside the table patch
            n = np.asarray(surface["normal"])
            for p in [T.act(np.asarray(geom.get("center", geom.get("from")), float))]:
                rel = p - np.asarray(surface["point"])
                rel -= (rel @ n) * n
                assert np.abs(rel[:2]).max() < 0.5 * max(surface["size"])
    # the CoM above the support polygon of the feet, ≥ 3 cm inside
    from scipy.spatial import ConvexHull

    com = pin.centerOfMass(model, data, q)[:2]
    hull = ConvexHull(np.array(corners))
    margin = -(hull.equations[:, :2] @ com + hull.equations[:, 2]).max()
    assert margin > 0.03


def test_no_geometry_penetrates_a_surface_it_does_not_touch() -> None:
    """The wall and the table leave a clearance to every hand and forearm not resting on them."""
    for name in HUMANOIDS:
        robot = robots.load(name, visuals=False)
        model, data = robot.model, robot.model.createData()
        geoms = {g["name"]: g for g in robot.info.contact_geometry if g["shape"] != "sole"}
        for exp in robot.info.experiments.values():
            pin.framesForwardKinematics(model, data, robot.pose(exp["pose"]))
            touching = {(c["geometry"], c["surface"]) for c in exp["contacts"]}
            for s in exp["surfaces"][1:]:  # not the floor
                for g in geoms.values():
                    if (g["name"], s["name"]) in touching:
                        continue
                    T = data.oMf[robot.frame_id(g["frame"])]
                    if s.get("bounded") and not _over_patch(g, T, s):
                        continue
                    assert min(_distance(g, T, s)) > -1e-6, (
                        f"{name} {exp['pose']}: {g['name']} penetrates {s['name']}"
                    )


def _over_patch(geom: dict, T: pin.SE3, surface: dict) -> bool:
    """Whether a geometry's centre (any capsule end) projects inside a bounded patch."""
    from wbc.plant.surfaces import tangent_axes

    n = np.asarray(surface["normal"], float)
    u, w = tangent_axes(n)
    ends = [geom["center"]] if geom["shape"] == "sphere" else [geom["from"], geom["to"]]
    for e in ends:
        rel = T.act(np.asarray(e, float)) - np.asarray(surface["point"], float)
        if abs(u @ rel) <= surface["size"][0] / 2 and abs(w @ rel) <= surface["size"][1] / 2:
            return True
    return False


def test_g1_sole_frame_matches_placo_fixed_link() -> None:
    """The added sole frame (wbc) = PlaCo's FK of the URDF with that frame as a fixed link."""
    placo = pytest.importorskip("placo")
    spec, folder = robots.read_robot_yaml("g1")
    urdf, _ = robots.resolve_urdf(spec, folder)
    text = urdf.read_text()
    import re

    text = re.sub(r"<collision\b.*?</collision>", "", text, flags=re.S)
    text = re.sub(r"<visual\b.*?</visual>", "", text, flags=re.S)
    links = []
    for f in spec.added_frames:
        xyz = " ".join(map(str, f.translation))
        rpy = " ".join(map(str, f.rpy))
        links.append(
            f'<link name="{f.name}"/><joint name="{f.name}_j" type="fixed"><parent '
            f'link="{f.parent}"/><child link="{f.name}"/><origin xyz="{xyz}" rpy="{rpy}"/></joint>'
        )
    text = text.replace("</robot>", "".join(links) + "</robot>")
    probot = placo.RobotWrapper(str(urdf.parent), placo.Flags.ignore_collisions, text)
    robot = robots.load("g1", visuals=False)
    q = robot.pose("hands_on_table")
    probot.state.q = q.copy()
    probot.update_kinematics()
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    for f in spec.added_frames:
        T_wbc = data.oMf[robot.frame_id(f.name)].homogeneous
        np.testing.assert_allclose(probot.get_T_world_frame(f.name), T_wbc, atol=1e-12)


def test_g1_sole_frame_is_on_the_sole() -> None:
    """The sole frame lies on the plane of the URDF's foot collision spheres, mid-way."""
    robot = robots.load("g1", visuals=False)
    model, data = robot.model, robot.model.createData()
    q = robot.pose("standing")
    pin.framesForwardKinematics(model, data, q)
    T_ankle = data.oMf[robot.frame_id("left_ankle_roll_link")]
    T_sole = data.oMf[robot.frame_id("left_sole")]
    rel = T_ankle.inverse() * T_sole
    spheres = np.array([[-0.05, 0.025, -0.03], [-0.05, -0.025, -0.03], [0.12, 0.03, -0.03]])
    spheres = np.vstack([spheres, [0.12, -0.03, -0.03]])
    bottom = spheres - [0.0, 0.0, 0.005]  # radius 5 mm
    assert rel.translation[2] == pytest.approx(bottom[:, 2].mean(), abs=1e-12)
    assert rel.translation[0] == pytest.approx(bottom[:, 0].mean(), abs=1e-12)
    assert T_sole.translation[2] == pytest.approx(0.0, abs=1e-6)  # on the floor when standing


def test_sole_expands_to_corner_points() -> None:
    robot = robots.load("talos", visuals=False)
    foot = next(g for g in robot.info.contact_geometry if g["name"] == "left_foot")
    points = expand_robot_info(dict(foot))
    assert len(points) == 4
    assert all(isinstance(p, Sphere) and p.radius == 0.0 for p in points)
    np.testing.assert_allclose([p.center for p in points], foot["corners"])


def test_armature_from_robot_data() -> None:
    talos = robots.load("talos", visuals=False)
    assert talos.model.armature[talos.joint_v_index("leg_left_4_joint")] == pytest.approx(0.1)
    g1 = robots.load("g1", visuals=False)
    ankle = g1.model.armature[g1.joint_v_index("left_ankle_pitch_joint")]
    assert ankle == pytest.approx(2 * 0.003609725)
    assert np.all(g1.model.armature[6:] > 0.0)


def _broken_copy(tmp_path: Path, name: str, edit) -> Path:
    folder = tmp_path / name
    shutil.copytree(ROBOTS / name, folder)
    raw = yaml.safe_load((folder / "robot.yaml").read_text())
    edit(raw)
    (folder / "robot.yaml").write_text(yaml.safe_dump(raw, sort_keys=False))
    return folder


def test_robot_yaml_errors_name_file_line_field(tmp_path: Path) -> None:
    def bad_parent(raw: dict) -> None:
        raw["added_frames"][0]["parent"] = "no_such_link"

    folder = _broken_copy(tmp_path, "g1", bad_parent)
    spec = robots.RobotYaml.model_validate(yaml.safe_load((folder / "robot.yaml").read_text()))
    with pytest.raises(ConfigError) as err:
        robots.build(spec, folder, visuals=False)
    assert err.value.field == "added_frames.0.parent"
    assert err.value.line is not None
    assert err.value.file.endswith("robot.yaml")
    assert "no_such_link" in str(err.value)

    def bad_role(raw: dict) -> None:
        raw["frames"]["feet"] = ["left_sole"]

    folder = _broken_copy(tmp_path / "b", "g1", bad_role)
    spec = robots.RobotYaml.model_validate(yaml.safe_load((folder / "robot.yaml").read_text()))
    with pytest.raises(ConfigError, match="allowed: soles, hands, forearms"):
        robots.build(spec, folder, visuals=False)


def test_robot_yaml_schema_errors(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    def bad_quaternion(raw: dict) -> None:
        raw["base_poses"]["standing"][6] = 3.0

    def bad_corners(raw: dict) -> None:
        raw["contact_geometry"][0]["corners"] = [[0.0, 0.0, 0.0]]

    for edit, field in ((bad_quaternion, "base_poses"), (bad_corners, "contact_geometry.0")):
        root = tmp_path / edit.__name__
        _broken_copy(root, "g1", edit)
        monkeypatch.setattr(robots, "robots_dir", lambda root=root: root)
        with pytest.raises(ConfigError) as err:
            robots.read_robot_yaml("g1")
        assert err.value.field.startswith(field)
        assert err.value.line is not None
