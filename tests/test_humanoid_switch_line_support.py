"""Line supports (a forearm resting along a line): rows by finite differences, cone vs two points.

The line's cone (friction pyramid on the force, ``|m_a| ≤ L f_n``) must admit exactly the
wrenches two end-point supports with friction pyramids can make: checked against an independent
linear program on random wrenches, inside and outside the cone.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import linprog

from wbc.errors import ConfigError
from wbc.robots import load
from wbc.supports import Support

MU, L = 0.5, 0.06


@pytest.fixture(scope="module")
def talos():
    return load("talos", visuals=False)


def _line() -> Support:
    return Support(
        "forearm",
        "arm_left_5_link",
        kind="line",
        friction=MU,
        normal=(0.0, 0.0, 1.0),
        offset=(0.0, 0.0, 0.09),
        line_axis=(0.0, 0.0, 1.0),  # the forearm's long axis
        half_length=L,
    )


def _two_points_can_make(f: np.ndarray, m_a: float) -> bool:
    """LP: end-point forces f1 (at +L d), f2 (at −L d) in their pyramids with sum f, moment m_a.

    With n = z, d = x in the cone axes, a = n × d = y: m_a = a·Σ r_i × f_i = −L f1z + L f2z.
    """
    A_eq = np.zeros((4, 6))
    A_eq[:3, :3] = np.eye(3)
    A_eq[:3, 3:] = np.eye(3)
    A_eq[3, 2], A_eq[3, 5] = -L, L
    b_eq = np.append(f, m_a)
    pyr = np.array([[1, 0, -MU], [-1, 0, -MU], [0, 1, -MU], [0, -1, -MU], [0, 0, -1]], float)
    A_ub = np.zeros((10, 6))
    A_ub[:5, :3] = pyr
    A_ub[5:, 3:] = pyr
    res = linprog(
        np.zeros(6), A_ub=A_ub, b_ub=np.zeros(10), A_eq=A_eq, b_eq=b_eq, bounds=[(None, None)] * 6
    )
    return res.status == 0


def test_line_cone_is_the_two_end_points_cone():
    K, lower, upper, names = _line().local_rows()
    assert K.shape == (7, 4)
    assert names[-2:] == ("cop[forearm/+]", "cop[forearm/-]")
    rng = np.random.default_rng(3)
    inside = outside = 0
    for _ in range(400):
        w = rng.normal(size=4) * [20.0, 20.0, 30.0, 2.0]
        w[2] = abs(w[2]) + 1.0
        y = K @ w
        ok = bool(np.all(y >= lower - 1e-9) and np.all(y <= upper + 1e-9))
        margin = np.min(np.concatenate([y - lower, upper - y]))
        if abs(margin) < 1e-6:
            continue  # on the boundary: either answer
        assert ok == _two_points_can_make(w[:3], w[3]), w
        inside += ok
        outside += not ok
    assert inside > 50
    assert outside > 50


def test_line_rows_match_finite_differences(talos):
    sup = _line()
    fid = sup.frame_id(talos)
    rng = np.random.default_rng(5)
    q = pin.randomConfiguration(talos.model, -np.ones(talos.nq), np.ones(talos.nq))
    q[3:7] = pin.Quaternion(pin.SE3.Random().rotation).coeffs()
    v = rng.normal(size=talos.nv)
    kin = talos.kinematics(q, v)
    J, _drift, vel, p = sup.terms(kin, fid)
    assert J.shape == (4, talos.nv)
    assert np.allclose(J @ v, vel)
    h = 1e-6
    kin2 = talos.kinematics(pin.integrate(talos.model, q, v * h), v)
    _, _, _, p2 = sup.terms(kin2, fid)
    assert np.allclose((p2 - p) / h, vel[:3], atol=1e-4)
    # the angular row: the rotation about the blocked axis a
    a = sup.blocked_axis(kin, fid)
    R1 = np.array(kin.placement(fid).rotation)
    R2 = np.array(kin2.placement(fid).rotation)
    assert a @ pin.log3(R2 @ R1.T) / h == pytest.approx(vel[3], abs=1e-4)
    assert abs(a @ np.array([0.0, 0.0, 1.0])) < 1e-12  # a lies in the surface
    d = R1 @ np.array(sup.line_axis)
    assert abs(a @ d) < 1e-9  # and across the line
    # the pose error about a (with feedback): the small rotation past the held pose
    stiff = replace(sup, kp=1.0)
    _, e = stiff.acceleration_target(kin2, fid, stiff.reference(kin, fid))
    assert e[3] == pytest.approx(-(a @ pin.log3(R2 @ R1.T)), rel=1e-3, abs=1e-12)


def test_line_along_the_normal_is_refused(talos):
    kin = talos.kinematics(pin.neutral(talos.model), np.zeros(talos.nv))
    fid = talos.frame_id("arm_left_5_link")
    R = np.array(kin.placement(fid).rotation)
    along = Support(
        "f", "arm_left_5_link", kind="line", normal=tuple(R[:, 0]), line_axis=(1.0, 0.0, 0.0)
    )
    with pytest.raises(ConfigError, match="line_axis"):
        along.blocked_axis(kin, fid)
    with pytest.raises(ConfigError, match="half_length"):
        Support("f", "arm_left_5_link", kind="line", half_length=0.0)


@pytest.mark.slow
def test_line_support_from_yaml_holds_in_closed_loop(tmp_path):
    from wbc.config import load_scenario
    from wbc.scenario import build_scenario
    from wbc.simulation import Simulation

    path = tmp_path / "line.yaml"
    path.write_text(
        "schema_version: 1\n"
        "extends: talos_hand_on_wall_switch\n"
        "name: line\n"
        "duration: 0.1\n"
        "schedule: []\n"
        "supports:\n"
        "  - {name: left_foot, frame: left_sole_link, geometry: left_foot, surface: floor}\n"
        "  - {name: right_foot, frame: right_sole_link, geometry: right_foot, surface: floor}\n"
        "  - name: forearm\n"
        "    frame: arm_left_5_link\n"
        "    surface: floor\n"
        "    type: line\n"
        "    offset: [0.0, 0.0, 0.09]\n"
        "    line_axis: [0.0, 0.0, 1.0]\n"
        "    half_length: 0.06\n"
        "    friction: 0.5\n"
    )
    sc = build_scenario(str(path))
    line = sc.supports[-1]
    assert (line.kind, line.dim, line.half_length) == ("line", 4, 0.06)
    log = Simulation(sc).run()
    assert log.meta.get("aborted") is None
    w = sc.controller.support_wrenches()["forearm"]
    assert w.shape == (4,)
    _, lo, hi, _ = line.local_rows()
    kin = sc.robot.kinematics(np.asarray(log.q[-1]), np.asarray(log.v[-1]))
    y = line.world_rows(kin, line.frame_id(sc.robot)) @ w
    assert np.all(y >= lo - 1e-6)
    assert np.all(y <= hi + 1e-6)
    bad = path.read_text().replace("[0.0, 0.0, 1.0]", "[0.0, 0.0, 0.0]")
    path.write_text(bad)
    with pytest.raises(ConfigError, match="line_axis"):
        load_scenario(path)
