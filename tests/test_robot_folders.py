"""Lint every robot folder in robots/: files present, robot.yaml consistent with its URDF.

Each folder must hold a README.md (sources and licence of every parameter) and a robot.yaml that
validates; the URDF it names must exist and parse; every joint named in armature, torque_limits
and poses must be an actuated joint of that URDF; pose angles must respect the joint limits; tool
and contact-geometry frames must exist; experiments must reference existing poses, geometry and
surfaces. Fixed-base robots are also held for 1 s under gravity compensation (no NaN).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml

import wbc.robots

ROBOTS = Path(__file__).resolve().parent.parent / "robots"
FOLDERS = sorted(p for p in ROBOTS.iterdir() if p.is_dir() and not p.name.startswith((".", "_")))


def _ids(folders: list[Path]) -> list[str]:
    return [p.name for p in folders]


@pytest.fixture(scope="module", params=FOLDERS, ids=_ids(FOLDERS))
def folder(request) -> Path:
    return request.param


@pytest.fixture(scope="module")
def spec(folder):
    parsed, _ = wbc.robots.read_robot_yaml(folder.name)
    return parsed


@pytest.fixture(scope="module")
def urdf_model(folder, spec) -> pin.Model:
    urdf, _ = wbc.robots.resolve_urdf(spec, folder)
    if spec.base == "floating":
        return pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    return pin.buildModelFromUrdf(str(urdf))


def _actuated(model: pin.Model, floating: bool) -> dict[str, int]:
    """Actuated joint name → index in q (1-dof joints only)."""
    first = 2 if floating else 1
    return {model.names[j]: model.joints[j].idx_q for j in range(first, model.njoints)}


def test_there_are_robot_folders():
    assert FOLDERS, "robots/ holds no robot folder"
    assert set(wbc.robots.available()) == {p.name for p in FOLDERS}, (
        "every folder in robots/ needs a robot.yaml (and nothing else belongs there)"
    )


def test_readme_present(folder):
    readme = folder / "README.md"
    assert readme.is_file(), f"{folder.name}: README.md missing"
    text = readme.read_text()
    assert len(text.strip()) > 100, f"{folder.name}: README.md is nearly empty"
    assert "licen" in text.lower(), f"{folder.name}: README.md says nothing about the licence"


def test_robot_yaml_valid_and_named_after_folder(folder, spec):
    raw = yaml.safe_load((folder / "robot.yaml").read_text())
    assert isinstance(raw, dict)
    assert spec.name == folder.name


def test_urdf_exists_and_parses(folder, spec, urdf_model):
    urdf, _ = wbc.robots.resolve_urdf(spec, folder)
    assert urdf.is_file()
    assert urdf_model.nv >= 1
    if spec.base == "floating":
        assert urdf_model.joints[1].shortname() == "JointModelFreeFlyer"


def test_joint_names_exist_in_urdf(folder, spec, urdf_model):
    joints = _actuated(urdf_model, spec.base == "floating")
    for key in ("armature", "torque_limits"):
        unknown = set(getattr(spec, key)) - set(joints)
        assert not unknown, f"{folder.name}: {key} names joints not in the URDF: {unknown}"
    for name, pose in spec.poses.items():
        unknown = set(pose) - set(joints)
        assert not unknown, f"{folder.name}: pose {name} names joints not in the URDF: {unknown}"


def test_values_are_physical(folder, spec):
    for joint, value in spec.armature.items():
        assert value >= 0.0, f"{folder.name}: armature of {joint} is negative"
    for joint, value in spec.torque_limits.items():
        assert value > 0.0, f"{folder.name}: torque limit of {joint} is not positive"


def test_poses_respect_joint_limits(folder, spec, urdf_model):
    joints = _actuated(urdf_model, spec.base == "floating")
    lo, hi = urdf_model.lowerPositionLimit, urdf_model.upperPositionLimit
    for name, pose in spec.poses.items():
        for joint, value in pose.items():
            i = joints[joint]
            assert lo[i] - 1e-9 <= value <= hi[i] + 1e-9, (
                f"{folder.name}: pose {name}: {joint} = {value:.4f} rad outside "
                f"[{lo[i]:.4f}, {hi[i]:.4f}]"
            )


def _frames(urdf_model, spec) -> set[str]:
    """The URDF's frames and those robot.yaml adds (``added_frames``, on URDF frames)."""
    frames = {f.name for f in urdf_model.frames}
    for f in spec.added_frames:
        assert f.parent in frames, f"added frame {f.name}: parent {f.parent} not in the URDF"
        frames.add(f.name)
    return frames


def test_frames_of_tools_and_contact_geometry_exist(folder, spec, urdf_model):
    frames = _frames(urdf_model, spec)
    for tool, t in spec.tools.items():
        assert t.frame in frames, f"{folder.name}: tool {tool} frame {t.frame} not in URDF"
    for g in spec.contact_geometry:
        assert g.frame in frames, f"{folder.name}: contact geometry frame {g.frame}"
        assert g.shape in ("sphere", "capsule", "sole"), f"{folder.name}: shape {g.shape}"
        if g.shape == "sole":
            assert len(g.corners) >= 3
        else:
            assert g.radius > 0.0


def test_experiments_reference_what_exists(folder, spec, urdf_model):
    frames = _frames(urdf_model, spec)
    geometry = {g.name for g in spec.contact_geometry}
    for name, exp in spec.experiments.items():
        assert exp["pose"] in spec.poses, f"{folder.name}: experiment {name}: unknown pose"
        surfaces = {s["name"]: s for s in exp.get("surfaces", [])}
        for s in surfaces.values():
            assert len(s["point"]) == 3
            assert math.isclose(float(np.linalg.norm(s["normal"])), 1.0, abs_tol=1e-9)
        for c in exp.get("contacts", []):
            assert c["surface"] in surfaces, f"{folder.name}: {name}: surface {c['surface']}"
            assert c["geometry"] in geometry, f"{folder.name}: {name}: geometry {c['geometry']}"
            assert c["frame"] in frames, f"{folder.name}: {name}: frame {c['frame']}"


def test_loader_applies_robot_yaml(folder, spec):
    robot = wbc.robots.load(folder.name, visuals=False)
    for joint, value in spec.armature.items():
        assert robot.model.armature[robot.joint_v_index(joint)] == value
    for joint, value in spec.torque_limits.items():
        assert robot.torque_limits[robot.joint_v_index(joint) - robot.n_base] == value
    for name in spec.poses:
        q = robot.pose(name)
        assert q.shape == (robot.nq,)


def test_gravity_compensation_smoke(folder, spec):
    """1 s at 1 kHz under τ = g(q) from the first pose: no NaN, no drift.

    A floating-base robot cannot be held up by its joint torques alone, so its base is bolted
    to the world for this test (the URDF loaded without the free-flyer root): what is checked is
    that the robot folder gives a model whose own gravity compensation holds every joint.
    """
    robot = wbc.robots.load(folder.name, visuals=False)
    if spec.base == "fixed":
        model = robot.model
    else:
        urdf, _ = wbc.robots.resolve_urdf(spec, folder)
        model = pin.buildModelFromUrdf(str(urdf))
        for joint, value in spec.armature.items():
            model.armature[model.joints[model.getJointId(joint)].idx_v] = value
    data = model.createData()
    q = pin.neutral(model)
    if spec.poses:
        for joint, value in next(iter(spec.poses.values())).items():
            q[model.joints[model.getJointId(joint)].idx_q] = value
    q0 = q.copy()
    v = np.zeros(model.nv)
    for _ in range(1000):
        tau = pin.computeGeneralizedGravity(model, data, q)
        v = v + 1e-3 * pin.aba(model, data, q, v, tau)
        q = pin.integrate(model, q, 1e-3 * v)
    assert np.all(np.isfinite(q))
    assert np.abs(pin.difference(model, q0, q)).max() < 1e-6
