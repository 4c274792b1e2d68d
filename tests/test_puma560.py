"""PUMA560 (robots/puma560): kinematics and dynamics against independent references.

The references in this file are written from the published parameter tables (source ids of
robots/puma560/README.md: AKB modified DH [C-akb], AKB inertias with Izz3 = 0.086, reflected rotor
inertias ``inertia_gc`` of SCL-akb, Corke's standard DH [C-std-py]), not from
robots/puma560/build.py and not with pinocchio's algorithms: a product of modified-DH transforms,
a recursive Newton–Euler in Craig's outward/inward form, and hand-derived gravity torques at qz.
"""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml

import wbc.robots
from wbc.errors import ConfigError

ROOT = Path(__file__).resolve().parent.parent
FOLDER = ROOT / "robots" / "puma560"
G0 = 9.81

# ---- the independent parameter table ([C-akb], [SCL-akb]) ----------------------------------------
# modified DH: (alpha_{i-1} [rad], a_{i-1} [m], d_i [m])  [C-akb]
MDH = [
    (0.0, 0.0, 0.0),
    (-math.pi / 2, 0.0, 0.2435),
    (0.0, 0.4318, -0.0934),
    (math.pi / 2, -0.0203, 0.4331),
    (-math.pi / 2, 0.0, 0.0),
    (math.pi / 2, 0.0, 0.0),
]
PEDESTAL = 0.672  # [C-std-py 078064de] d1: mounting surface to shoulder axis [m]
MASS = [0.0, 17.4, 4.8, 0.82, 0.34, 0.09]
COM = [
    (0.0, 0.0, 0.0),
    (0.068, 0.006, -0.016),
    (0.0, -0.070, 0.014),
    (0.0, 0.0, -0.019),
    (0.0, 0.0, 0.0),
    (0.0, 0.0, 0.032),
]
INERTIA = [
    (0.0, 0.0, 0.35),
    (0.13, 0.524, 0.539),
    (0.066, 0.0125, 0.086),
    (1.8e-3, 1.8e-3, 1.3e-3),
    (0.3e-3, 0.3e-3, 0.4e-3),
    (0.15e-3, 0.15e-3, 0.04e-3),
]
ARMATURE = [1.14, 4.71, 0.83, 0.200, 0.179, 0.193]  # SCL-akb inertia_gc [kg·m²]
TORQUE_LIMIT = [97.6, 186.4, 89.4, 24.2, 20.1, 21.3]  # SCL-akb = SAI2 [N·m]
JOINTS = [f"joint{i}" for i in range(1, 7)]
QZ = np.zeros(6)
QR = np.array([0.0, -math.pi / 2, math.pi / 2, 0.0, 0.0, 0.0])
QSTRETCH = np.array([0.0, 0.0, math.pi / 2, 0.0, 0.0, 0.0])


def _load_module(name: str):
    key = f"puma560_{name}"
    if key in sys.modules:
        return sys.modules[key]
    spec = importlib.util.spec_from_file_location(key, FOLDER / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[key] = module
    spec.loader.exec_module(module)
    return module


build = _load_module("build")


# ---- independent references ---------------------------------------------------------------------
def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def homog(R: np.ndarray, p) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def mdh_link(alpha: float, a: float, theta: float, d: float) -> np.ndarray:
    """Craig's T_{i-1,i} = Rx(α)·Tx(a)·Rz(θ)·Tz(d)."""
    return (
        homog(rot_x(alpha), [0, 0, 0])
        @ homog(np.eye(3), [a, 0, 0])
        @ homog(rot_z(theta), [0, 0, 0])
        @ homog(np.eye(3), [0, 0, d])
    )


def fk_mdh(q: np.ndarray) -> list[np.ndarray]:
    """World placements of the six link frames (pedestal included)."""
    T = homog(np.eye(3), [0, 0, PEDESTAL])
    out = []
    for (alpha, a, d), qi in zip(MDH, q, strict=True):
        T = T @ mdh_link(alpha, a, qi, d)
        out.append(T)
    return out


def fk_corke_std(q: np.ndarray, d4: float = 0.4331) -> list[np.ndarray]:
    """Corke's standard DH ([C-std-py], d1 = 0), T = Rz(θ)·Tz(d)·Tx(a)·Rx(α)."""
    dh = [
        (0.0, 0.0, math.pi / 2),
        (0.0, 0.4318, 0.0),
        (0.15005, 0.0203, -math.pi / 2),
        (d4, 0.0, math.pi / 2),
        (0.0, 0.0, -math.pi / 2),
        (0.0, 0.0, 0.0),
    ]
    T = np.eye(4)
    out = []
    for (d, a, alpha), qi in zip(dh, q, strict=True):
        T = T @ homog(rot_z(qi), [0, 0, 0]) @ homog(np.eye(3), [0, 0, d])
        T = T @ homog(np.eye(3), [a, 0, 0]) @ homog(rot_x(alpha), [0, 0, 0])
        out.append(T)
    return out


def rne(
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    gravity: float = G0,
    mass=MASS,
    com=COM,
    armature=ARMATURE,
) -> np.ndarray:
    """Recursive Newton–Euler (Craig, modified DH): τ = M q̈ + b + g, armature on the diagonal.

    Gravity enters as an upward acceleration of the base, v̇_0 = (0, 0, gravity) in frame 0.
    """
    n = 6
    z = np.array([0.0, 0.0, 1.0])
    Rs, ps = [], []  # R_{i-1,i} and origin of frame i in frame i-1
    for (alpha, a, d), qi in zip(MDH, q, strict=True):
        T = mdh_link(alpha, a, qi, d)
        Rs.append(T[:3, :3])
        ps.append(T[:3, 3])
    w = np.zeros(3)
    wd = np.zeros(3)
    vd = np.array([0.0, 0.0, gravity])
    F, N = [], []
    for i in range(n):
        Rt = Rs[i].T
        vd = Rt @ (np.cross(wd, ps[i]) + np.cross(w, np.cross(w, ps[i])) + vd)
        wd = Rt @ wd + np.cross(Rt @ w, qd[i] * z) + qdd[i] * z
        w = Rt @ w + qd[i] * z
        c = np.array(com[i])
        Ic = np.diag(INERTIA[i])
        vdc = np.cross(wd, c) + np.cross(w, np.cross(w, c)) + vd
        F.append(mass[i] * vdc)
        N.append(Ic @ wd + np.cross(w, Ic @ w))
    tau = np.zeros(n)
    f = np.zeros(3)
    nn = np.zeros(3)
    for i in reversed(range(n)):
        if i + 1 < n:
            R_next, p_next = Rs[i + 1], ps[i + 1]
            f_out = R_next @ f
            n_out = R_next @ nn + np.cross(p_next, f_out)
        else:
            f_out = np.zeros(3)
            n_out = np.zeros(3)
        c = np.array(com[i])
        nn = N[i] + n_out + np.cross(c, F[i])
        f = F[i] + f_out
        tau[i] = nn @ z + armature[i] * qdd[i]
    return tau


def rne_mass_matrix(q: np.ndarray, armature=ARMATURE) -> np.ndarray:
    z6 = np.zeros(6)
    return np.column_stack(
        [rne(q, z6, np.eye(6)[j], gravity=0.0, armature=armature) for j in range(6)]
    )


def rne_gravity(q: np.ndarray, **kw) -> np.ndarray:
    z6 = np.zeros(6)
    return rne(q, z6, z6, **kw)


def random_configs(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(-math.pi, math.pi, size=(n, 6))


def crba(model: pin.Model, q: np.ndarray) -> np.ndarray:
    M = pin.crba(model, model.createData(), q)
    return np.triu(M) + np.triu(M, 1).T


def gravity(model: pin.Model, q: np.ndarray) -> np.ndarray:
    return pin.computeGeneralizedGravity(model, model.createData(), q).copy()


@pytest.fixture(scope="module")
def built() -> pin.Model:
    return build.build_model()


@pytest.fixture(scope="module")
def loaded():
    return wbc.robots.load("puma560")


# ---- the reference itself is sound --------------------------------------------------------------
def test_reference_rne_mass_matrix_is_symmetric_positive_definite():
    for q in random_configs(5, seed=11):
        M = rne_mass_matrix(q)
        np.testing.assert_allclose(M, M.T, atol=1e-12)
        assert np.linalg.eigvalsh(M).min() > 0.1


def test_reference_gravity_at_qz_matches_hand_derivation():
    """At qz the upper arm points along +x and the forearm up; joints 2, 3 rotate about +y.

    τ_j = ∂V/∂q_j = −g Σ_k m_k x_k (x_k measured from the joint axis), so
    g2 = −g (17.4·0.068 + 4.8·0.4318 + (0.82+0.34+0.09)·(0.4318−0.0203)),
    g3 = −g (4.8·0 + 1.25·(−0.0203)); the other joints carry no gravity load.
    """
    wrist_mass = 0.82 + 0.34 + 0.09
    g2 = -G0 * (17.4 * 0.068 + 4.8 * 0.4318 + wrist_mass * (0.4318 - 0.0203))
    g3 = -G0 * (wrist_mass * (-0.0203))
    np.testing.assert_allclose(rne_gravity(QZ), [0, g2, g3, 0, 0, 0], atol=1e-12)


# ---- kinematics ---------------------------------------------------------------------------------
@pytest.mark.parametrize("which", ["built", "loaded"])
def test_fk_equals_modified_dh_product(which, built, loaded):
    model = built if which == "built" else loaded.model
    data = model.createData()
    for q in random_configs(20, seed=1):
        pin.forwardKinematics(model, data, q)
        for i, T_ref in enumerate(fk_mdh(q)):
            T = data.oMi[i + 1].homogeneous
            np.testing.assert_allclose(T, T_ref, atol=1e-12, err_msg=f"joint {i + 1}")


def test_tool_frames_sit_where_the_readme_says(loaded):
    """table_tip / board_tip / tool_flange / wrist_center on link 6, link3_contact on link 3."""
    model = loaded.model
    data = model.createData()
    q = random_configs(1, seed=3)[0]
    pin.framesForwardKinematics(model, data, q)
    T = fk_mdh(q)
    T_flange = T[5] @ homog(np.eye(3), [0, 0, 0.05625])
    checks = {
        "wrist_center": T[5],
        "tool_flange": T_flange,
        "table_tip": T_flange @ homog(np.eye(3), [0, 0, 0.20]),
        "board_tip": T_flange @ homog(np.eye(3), [0, 0.20, 0.08]),
    }
    for name, T_ref in checks.items():
        np.testing.assert_allclose(
            data.oMf[model.getFrameId(name)].homogeneous, T_ref, atol=1e-12, err_msg=name
        )
    # link3_contact: on the forearm surface (radius 0.045 about the axis x3 = -0.0203, z3 = 0),
    # 0.22 m from the elbow; x = outward normal = -x3, z = along the forearm = -y3.
    T_c = np.linalg.inv(T[2]) @ data.oMf[model.getFrameId("link3_contact")].homogeneous
    np.testing.assert_allclose(T_c[:3, 3], [-0.0203 - 0.045, -0.22, 0.0], atol=1e-12)
    np.testing.assert_allclose(T_c[:3, 0], [-1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(T_c[:3, 2], [0, -1, 0], atol=1e-12)


def test_corke_standard_dh_maps_to_akb():
    """[C-std-py] to [C-akb]: q_AKB = q_Corke + (0, π, π, 0, 0, 0) with the base turned by Rz(π).

    Wrist centres agree to 0.05 mm (d3 = 0.15005 vs 0.1501), frame 6 differs by Rz(π).
    This is the mapping used for the joint limits (README).
    """
    base = homog(rot_z(math.pi), [0, 0, PEDESTAL])
    offset = np.array([0, math.pi, math.pi, 0, 0, 0])
    for q_c in random_configs(20, seed=2):
        T_a = fk_mdh(q_c + offset)[5]
        T_c = base @ fk_corke_std(q_c)[5]
        assert np.linalg.norm(T_a[:3, 3] - T_c[:3, 3]) < 6e-5
        np.testing.assert_allclose(T_a[:3, :3], T_c[:3, :3] @ rot_z(math.pi), atol=1e-12)


def _wrap_into(q: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    q = q.copy()
    for i in range(len(q)):
        while q[i] > hi[i] + 1e-12:
            q[i] -= 2 * math.pi
        while q[i] < lo[i] - 1e-12:
            q[i] += 2 * math.pi
    return q


def test_joint_limits_are_corke_limits_in_akb_angles(loaded):
    """Corke 078064de limits [deg] mapped with +180° on joints 2 and 3 (joint 1: base turned)."""
    corke_lo = np.radians([-160, -45, -225, -110, -100, -266])
    corke_hi = np.radians([160, 225, 45, 170, 100, 266])
    offset = np.radians([0, 180, 180, 0, 0, 0])
    width = loaded.q_upper - loaded.q_lower
    np.testing.assert_allclose(width, corke_hi - corke_lo, atol=1e-12)
    shift = (loaded.q_lower - (corke_lo + offset)) / (2 * math.pi)
    np.testing.assert_allclose(shift, np.round(shift), atol=1e-12)  # same interval modulo 2π
    # Corke's named poses, mapped to AKB angles, fall inside our limits, as do AKB's.
    corke_poses = {
        "qz": [0, 0, 0, 0, 0, 0],
        "qr": [0, math.pi / 2, -math.pi / 2, 0, 0, 0],
        "qs": [0, 0, -math.pi / 2, 0, 0, 0],
        "qn": [0, math.pi / 4, math.pi, 0, math.pi / 4, 0],
    }
    for name, q_c in corke_poses.items():
        q_a = _wrap_into(np.array(q_c) + offset, loaded.q_lower, loaded.q_upper)
        assert np.all(q_a >= loaded.q_lower), name
        assert np.all(q_a <= loaded.q_upper), name
    for name in ("qz", "qr", "qstretch"):
        q = loaded.pose(name)
        assert np.all(q >= loaded.q_lower), name
        assert np.all(q <= loaded.q_upper), name


# ---- dynamics -----------------------------------------------------------------------------------
@pytest.mark.parametrize("which", ["built", "loaded"])
def test_mass_matrix_equals_newton_euler(which, built, loaded):
    model = built if which == "built" else loaded.model
    for q in random_configs(20, seed=4):
        M_ref = rne_mass_matrix(q)
        M = crba(model, q)
        assert np.abs(M - M_ref).max() <= 1e-10 * np.abs(M_ref).max()


@pytest.mark.parametrize("which", ["built", "loaded"])
def test_gravity_equals_newton_euler(which, built, loaded):
    model = built if which == "built" else loaded.model
    for q in random_configs(20, seed=5):
        g_ref = rne_gravity(q)
        assert np.abs(gravity(model, q) - g_ref).max() <= 1e-10 * np.abs(g_ref).max()


def test_coriolis_equals_newton_euler(loaded):
    model = loaded.model
    rng = np.random.default_rng(6)
    for q in random_configs(10, seed=6):
        qd = rng.normal(size=6)
        b_ref = rne(q, qd, np.zeros(6))
        b = pin.nonLinearEffects(model, model.createData(), q, qd)
        assert np.abs(b - b_ref).max() <= 1e-10 * np.abs(b_ref).max()


def test_armature_is_in_the_mass_matrix(built):
    rigid = build.build_model(with_armature=False)
    for q in random_configs(5, seed=7):
        dM = crba(built, q) - crba(rigid, q)
        np.testing.assert_allclose(np.diag(dM), ARMATURE, rtol=0, atol=1e-12)
        np.testing.assert_allclose(dM - np.diag(np.diag(dM)), 0.0, atol=1e-12)
        # and the independent reference agrees on the rigid-body part
        M_ref = rne_mass_matrix(q, armature=[0.0] * 6)
        assert np.abs(crba(rigid, q) - M_ref).max() <= 1e-10 * np.abs(M_ref).max()


def test_loader_applies_armature_and_torque_limits(loaded):
    np.testing.assert_array_equal(loaded.model.armature, ARMATURE)
    np.testing.assert_array_equal(loaded.torque_limits, TORQUE_LIMIT)
    assert loaded.actuated_joint_names == tuple(JOINTS)


def test_gravity_does_not_depend_on_q1(loaded):
    for q in random_configs(10, seed=8):
        g0 = gravity(loaded.model, q)
        for q1 in (-2.5, -0.3, 1.0, 2.7):
            q2 = q.copy()
            q2[0] = q1
            np.testing.assert_allclose(gravity(loaded.model, q2), g0, atol=1e-12)
        assert abs(g0[0]) < 1e-12


@pytest.mark.parametrize(("pose", "q"), [("qz", QZ), ("qr", QR), ("qstretch", QSTRETCH)])
def test_gravity_at_named_poses(pose, q, loaded):
    np.testing.assert_allclose(loaded.pose(pose), q, atol=1e-12)
    np.testing.assert_allclose(gravity(loaded.model, q), rne_gravity(q), rtol=1e-10, atol=1e-12)


def test_gravity_at_qz_value(loaded):
    g = gravity(loaded.model, QZ)
    np.testing.assert_allclose(g[1], -36.9858, atol=1e-3)  # hand derivation, see above
    np.testing.assert_allclose(g[2], 0.24893, atol=1e-4)


def test_link4_com_sign_consequence(loaded):
    """Link-4 COM at z4 = −0.019 (AKB, chosen) vs +0.019 (Corke): Δg = m4·g·0.038·lever.

    At qstretch the forearm points along +x, so z4 = +x and the chosen COM sits 0.038 m nearer
    the elbow: g2 and g3 are larger (less negative) by 0.82·9.81·0.038 = 0.3057 N·m, the wrist
    joints are unaffected. At qz z4 is vertical: no lever, no difference.
    """
    alt = pin.Model(loaded.model)
    alt.inertias[4] = pin.Inertia(0.82, np.array([0.0, 0.0, 0.019]), np.diag(INERTIA[3]))
    expected = 0.82 * G0 * 0.038
    dg = gravity(loaded.model, QSTRETCH) - gravity(alt, QSTRETCH)
    np.testing.assert_allclose(dg, [0, expected, expected, 0, 0, 0], atol=1e-12)
    assert gravity(loaded.model, QSTRETCH)[2] < 0  # the forearm load: reduced, not reversed
    np.testing.assert_allclose(gravity(loaded.model, QZ) - gravity(alt, QZ), 0.0, atol=1e-12)
    # the independent reference agrees on the alternative too
    com_alt = list(COM)
    com_alt[3] = (0.0, 0.0, 0.019)
    np.testing.assert_allclose(
        gravity(alt, QSTRETCH), rne_gravity(QSTRETCH, com=com_alt), rtol=1e-10, atol=1e-12
    )


# ---- builder ↔ committed URDF ↔ robot.yaml ------------------------------------------------------
def test_committed_urdf_is_what_the_builder_writes():
    assert (FOLDER / "puma560.urdf").read_text() == build.urdf_text(), (
        "robots/puma560/puma560.urdf is stale: run python robots/puma560/build.py"
    )


def test_urdf_model_equals_builder(built, loaded):
    urdf_model = loaded.model
    for q in random_configs(20, seed=9):
        np.testing.assert_allclose(crba(urdf_model, q), crba(built, q), rtol=0, atol=1e-12)
        np.testing.assert_allclose(gravity(urdf_model, q), gravity(built, q), rtol=0, atol=1e-12)
    for field in ("lowerPositionLimit", "upperPositionLimit", "effortLimit", "armature"):
        np.testing.assert_array_equal(getattr(urdf_model, field), getattr(built, field))
    # the same frames, attached to the same joints at the same places
    names_b = {f.name: f for f in built.frames}
    names_u = {f.name: f for f in urdf_model.frames}
    assert set(names_b) == set(names_u)
    for name, fb in names_b.items():
        fu = names_u[name]
        assert (fu.parentJoint, fu.type) == (fb.parentJoint, fb.type), name
        np.testing.assert_allclose(fu.placement.homogeneous, fb.placement.homogeneous, atol=1e-15)


def test_robot_yaml_matches_the_parameter_table():
    spec = yaml.safe_load((FOLDER / "robot.yaml").read_text())
    assert spec["armature"] == dict(zip(JOINTS, ARMATURE, strict=True))
    assert spec["torque_limits"] == dict(zip(JOINTS, TORQUE_LIMIT, strict=True))
    assert spec["armature"] == build.armature()
    assert spec["tools"]["table_tip"] == {"frame": "table_tip", "radius": build.TIP_RADIUS}
    assert spec["tools"]["board_tip"] == {"frame": "board_tip", "radius": build.TIP_RADIUS}


def _assert_same_tree(a, b, path="robot.yaml"):
    if isinstance(a, dict):
        assert isinstance(b, dict), path
        assert list(a) == list(b), f"{path}: keys {list(a)} != {list(b)}"
        for k in a:
            _assert_same_tree(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list | tuple):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _assert_same_tree(x, y, f"{path}[{i}]")
    elif isinstance(a, float):
        assert math.isclose(a, b, rel_tol=0, abs_tol=1e-9), f"{path}: {a} != {b}"
    else:
        assert a == b, f"{path}: {a!r} != {b!r}"


def test_committed_robot_yaml_is_what_the_generator_writes():
    fip = _load_module("find_initial_poses")
    committed = yaml.safe_load((FOLDER / "robot.yaml").read_text())
    _assert_same_tree(fip.generate(), committed)


def test_unknown_robot_lists_what_exists():
    with pytest.raises(ConfigError, match="puma560"):
        wbc.robots.load("puma650")


# ---- experiment poses ---------------------------------------------------------------------------
def _geometry_gap(data, model, geom: dict, point, normal) -> float:
    """Signed gap between a sphere/capsule and a plane [m] (negative = penetration)."""
    T = data.oMf[model.getFrameId(geom["frame"])]
    if geom["shape"] == "sphere":
        centres = [T.translation]
    else:
        centres = [T.act(np.array(geom["from"])), T.act(np.array(geom["to"]))]
    n = np.array(normal)
    return min(float(n @ (c - np.array(point))) for c in centres) - geom["radius"]


@pytest.mark.parametrize("experiment", ["two_contacts", "three_contacts"])
def test_experiment_pose_touches_its_surfaces(experiment, loaded):
    exp = loaded.info.experiments[experiment]
    q = loaded.pose(exp["pose"])
    assert np.all(q > loaded.q_lower + math.radians(20)), "within 20° of a lower joint limit"
    assert np.all(q < loaded.q_upper - math.radians(20)), "within 20° of an upper joint limit"
    model = loaded.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    geoms = {g["name"]: g for g in loaded.info.contact_geometry}
    surfaces = {s["name"]: s for s in exp["surfaces"]}
    touching = {(c["geometry"], c["surface"]) for c in exp["contacts"]}
    assert len(touching) == (2 if experiment == "two_contacts" else 3)
    for gname, g in geoms.items():
        for sname, s in surfaces.items():
            gap = _geometry_gap(data, model, g, s["point"], s["normal"])
            if (gname, sname) in touching:
                assert abs(gap) < 1e-6, f"{gname} not tangent to {sname}: gap {gap:.2e} m"
            else:
                assert gap > 0.05, f"{gname} within 5 cm of {sname}: {gap:.3f} m"
    # the paper's contact directions: table normal +z, board normal along y
    np.testing.assert_allclose(surfaces["table"]["normal"], [0, 0, 1])
    np.testing.assert_allclose(np.abs(surfaces["board"]["normal"]), [0, 1, 0])
    if experiment == "three_contacts":
        # link-3 surface normal along the link-3 contact frame's x (paper X3), toward the robot
        R_c = data.oMf[model.getFrameId("link3_contact")].rotation
        np.testing.assert_allclose(surfaces["link3_surface"]["normal"], -R_c[:, 0], atol=1e-9)


@pytest.mark.parametrize("experiment", ["two_contacts", "three_contacts"])
def test_experiment_pose_is_well_conditioned(experiment, loaded):
    """Contact rows full rank; the paper's motion rows independent in their null space."""
    exp = loaded.info.experiments[experiment]
    q = loaded.pose(exp["pose"])
    kin = loaded.kinematics(q, np.zeros(6))
    normals = {s["name"]: np.array(s["normal"]) for s in exp["surfaces"]}
    rows = []
    for c in exp["contacts"]:
        fid = loaded.frame_id(c["frame"])
        n = normals[c["surface"]]
        R = kin.placement(fid).rotation
        p = np.zeros(3) if c["frame"] == "link3_contact" else -build.TIP_RADIUS * (R.T @ n)
        rows.append(n @ kin.point_jacobian(fid, p))
    J_c = np.array(rows)
    if experiment == "two_contacts":
        J_m = np.vstack(
            [
                kin.angular_jacobian(loaded.frame_id("tool_flange")),
                kin.frame_jacobian(loaded.frame_id("wrist_center"))[0],
            ]
        )
    else:
        fid = loaded.frame_id("link3_contact")
        z3 = kin.placement(fid).rotation[:, 2]
        J_m = np.vstack([z3 @ kin.point_jacobian(fid, np.zeros(3)), np.eye(6)[3]])
    sv_c = np.linalg.svd(J_c, compute_uv=False)
    N = np.eye(6) - np.linalg.pinv(J_c) @ J_c
    sv_m = np.linalg.svd(J_m @ N, compute_uv=False)
    assert sv_c.min() > 0.1, sv_c
    assert sv_m.min() > 0.1, sv_m
    Lambda_c_inv = J_c @ np.linalg.solve(kin.A, J_c.T)
    assert np.linalg.cond(Lambda_c_inv) < 10.0


@pytest.mark.parametrize("experiment", ["two_contacts", "three_contacts"])
def test_stored_pose_is_reproduced_by_the_ik(experiment, built):
    fip = _load_module("find_initial_poses")
    stored = yaml.safe_load((FOLDER / "robot.yaml").read_text())["poses"][experiment]
    q, res, _ = fip.solve_two_tip_pose(built, fip.WRIST_X[experiment], np.radians(fip.Q_GUESS_DEG))
    assert res < 1e-12
    np.testing.assert_allclose(q, [stored[j] for j in JOINTS], atol=1e-9)


# ---- smoke: gravity compensation holds the arm --------------------------------------------------
@pytest.mark.parametrize("start", ["qr", "random", "two_contacts"])
def test_gravity_compensation_holds_still(start, loaded, built):
    """1 s of ABA at 1 kHz (semi-implicit Euler), τ = g(q) from the builder's model."""
    plant = loaded.model
    pdata = plant.createData()
    cdata = built.createData()
    if start == "random":
        rng = np.random.default_rng(10)
        q = rng.uniform(loaded.q_lower + 0.3, loaded.q_upper - 0.3)
    else:
        q = loaded.pose(start)
    v = np.zeros(6)
    tip = plant.getFrameId("table_tip")
    pin.framesForwardKinematics(plant, pdata, q)
    p0 = pdata.oMf[tip].translation.copy()
    dt = 1e-3
    for _ in range(1000):
        tau = pin.computeGeneralizedGravity(built, cdata, q)
        a = pin.aba(plant, pdata, q, v, tau)
        v = v + dt * a
        q = q + dt * v
    assert np.all(np.isfinite(q))
    assert np.all(np.isfinite(v))
    pin.framesForwardKinematics(plant, pdata, q)
    assert np.linalg.norm(pdata.oMf[tip].translation - p0) < 1e-3
