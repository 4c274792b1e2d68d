"""Six-axis sensing on the MuJoCo plant against MuJoCo's own contact forces and the bundled plant.

References: MuJoCo's external body wrench ``cfrc_ext`` (its own sum of the contact forces it
applies), a direct sum over MuJoCo's contacts, and the bundled plant's sensor frames and noise
draws on the same state.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

mujoco = pytest.importorskip("mujoco")

from wbc.config import load_scenario, with_overrides  # noqa: E402
from wbc.model import RobotModel  # noqa: E402
from wbc.plant import (  # noqa: E402
    Capsule,
    EnvironmentForceSensor,
    ForceChannel,
    ForceNoise,
    Plane,
    PlantState,
)
from wbc.plant.mujoco import MujocoPlant  # noqa: E402
from wbc.scenario import build_scenario  # noqa: E402

NOISE_OFF = {
    "plant.noise.variance": ("test", 0.0),
    "plant.noise.sliding_variance": ("test", None),
}


def puma(name: str, engine: str, **overrides):
    loaded = with_overrides(load_scenario(name), {"plant.engine": ("test", engine), **overrides})
    return build_scenario(loaded)


def world_wrench_on(plant: MujocoPlant, body: str, origin: np.ndarray) -> np.ndarray:
    """[F; M] the environment exerts on ``body``, moment about ``origin``.

    MuJoCo's cfrc_ext (its own sum of its contact forces: normal only, the scenario's friction
    law being a generalised force) plus the law's friction force at each of the body's pairs.
    """
    m, d = plant.mj_model, plant.mj_data
    mujoco.mj_rnePostConstraint(m, d)
    b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, body)
    torque, force = d.cfrc_ext[b, :3], d.cfrc_ext[b, 3:]
    c = d.subtree_com[m.body_rootid[b]]  # cfrc_ext is about the subtree CoM of the tree's root
    wrench = np.concatenate([force, torque + np.cross(c - origin, force)])
    for i, idx in enumerate(plant._pair_index):
        if idx.body == b and plant._anchor_active[i]:
            F = plant._friction_now[i]
            wrench += np.concatenate([F, np.cross(plant._friction_point[i] - origin, F)])
    return wrench


def in_axes(R: np.ndarray, w: np.ndarray) -> np.ndarray:
    return np.concatenate([R.T @ w[:3], R.T @ w[3:]])


@pytest.fixture(scope="module")
def static_mujoco():
    """The realistic static three-contact scenario on MuJoCo, noise off, after 40 ms pressing."""
    sc = puma("puma560_three_contacts_static", "mujoco", **NOISE_OFF)
    tau = sc.robot.kinematics(sc.q0, np.zeros(sc.robot.nv)).g
    for _ in range(20):
        sc.plant.step(tau)
    return sc


def test_the_six_axis_readings_are_mujocos_own_contact_wrenches(static_mujoco):
    """Wrist (tool tips on link 6) and link-3 sensor: −cfrc_ext about the sensor origin, 1e-9."""
    plant = static_mujoco.plant
    assert plant.wrench_sensor_names == ("link3_surface_sensor", "wrist")
    measured = plant.measured_wrenches()
    (R_env, o_env), (R_wrist, o_wrist) = plant._sensor_poses()
    expected = [
        in_axes(R_env, -world_wrench_on(plant, "link3", o_env)),  # robot on the environment
        in_axes(R_wrist, -world_wrench_on(plant, "link6", o_wrist)),
    ]
    assert np.abs(measured - np.array(expected)).max() <= 1e-9
    assert np.abs(measured[:, 3:]).max() > 0.1  # the moments are not trivially zero [N·m]
    assert np.allclose(plant.wrench_noise_variances(), 0.0)
    # a channel of a six-axis sensor reads its sensor's force on its normal (world axes)
    normals = plant.sensors.normals
    assert np.allclose(
        plant.measured_forces(),
        [normals[0] @ measured[0, :3], *(normals[1:] @ (R_wrist @ measured[1, :3]))],
        atol=1e-12,
    )


def test_the_wrist_frame_is_pinocchios(static_mujoco):
    """MuJoCo's site of the wrist sensor sits where pinocchio puts the tool flange."""
    plant, robot = static_mujoco.plant, static_mujoco.robot
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, plant.q)
    M = data.oMf[robot.model.getFrameId("tool_flange")]
    _, (R, o) = plant._sensor_poses()
    assert np.abs(R - M.rotation).max() <= 1e-12
    assert np.abs(o - M.translation).max() <= 1e-12


def test_both_plants_assemble_the_same_wrench_from_the_same_forces(static_mujoco):
    """MuJoCo's pair forces and points through the bundled plant's sensors, frames and state."""
    plant = static_mujoco.plant
    bundled = puma("puma560_three_contacts_static", "bundled", **NOISE_OFF).plant
    bundled.reset(PlantState.initial(plant.q, plant.v))
    assert bundled.sensors.wrench_names == plant.sensors.wrench_names
    F, P = plant._forces, plant._points
    ours = plant.sensors.true_wrenches(F, P, plant._sensor_poses())
    theirs = bundled.sensors.true_wrenches(F, P, bundled._sensor_poses())
    assert np.abs(ours - theirs).max() <= 1e-9
    # one MuJoCo contact per PUMA pair: the couples are the offset of MuJoCo's contact position
    # (the middle of the penetration) from the point on the robot, ½ δ n × F_t: tiny
    assert np.abs(plant.true_wrenches() - ours).max() <= 1e-3


def test_a_capsule_lying_flat_gives_the_moment_of_both_end_contacts(tmp_path):
    """Two MuJoCo contacts on one pair: the pair's couple keeps the moment exact."""
    urdf = tmp_path / "bar.urdf"
    urdf.write_text(
        '<robot name="bar"><link name="bar"><inertial><origin xyz="0.05 0 0"/>'
        '<mass value="1.5"/><inertia ixx="0.001" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/>'
        "</inertial></link></robot>"
    )
    model = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    floor = Plane(name="floor", point=[0, 0, 0], normal=[0, 0, 1], stiffness=20000.0,
                  damping=300.0, friction=0.5)  # fmt: skip
    origin = np.array([0.3, -0.2, -0.05])
    plant = MujocoPlant(
        RobotModel(model, name="bar"),
        urdf=urdf,
        geometries=[Capsule("bar", "bar", [-0.1, 0.0, 0.0], [0.2, 0.0, 0.0], 0.02)],
        surfaces=[floor],
        channels=[ForceChannel("floor", "bar", "floor", "env")],
        sensors=[EnvironmentForceSensor("env", "floor", point=origin, noise=ForceNoise())],
        friction_law="mujoco",  # MuJoCo's friction on both end contacts
    )
    q = pin.neutral(model)
    q[2] = 0.02 - 0.5e-3 - 1e-3  # both ends 1 mm into the floor (the capsule is ε thinner)
    v = np.zeros(model.nv)
    v[0], v[4] = 0.05, 0.3  # sliding and pitching: unequal end forces, friction
    plant.reset(PlantState.initial(q, v))
    for _ in range(3):
        plant.step(np.zeros(0))
    d = plant.mj_data
    assert d.ncon == 2
    expected = -world_wrench_on(plant, "bar", origin)
    assert np.abs(plant.measured_wrenches()[0] - expected).max() <= 1e-9
    # the pair's force at its one (weighted) point alone would miss the moment
    alone = plant.sensors.true_wrenches(plant._forces, plant._points, plant._sensor_poses())
    assert np.abs(alone[0, 3:] - expected[3:]).max() > 1e-4


def test_the_wrench_noise_comes_from_the_bundled_plants_draws():
    """Same seed, same suite: each axis's standard normal draw is the bundled plant's."""
    draws = {}
    for engine in ("bundled", "mujoco"):
        plant = puma("puma560_three_contacts_static", engine).plant
        rows = []
        for _ in range(4):
            plant.step(np.zeros(6))
            noise = plant.measured_wrenches() - plant.true_wrenches()
            rows.append(noise / np.sqrt(plant.wrench_noise_variances()))
        draws[engine] = np.array(rows)
    assert np.abs(draws["bundled"] - draws["mujoco"]).max() <= 1e-9


def test_a_saved_six_axis_state_resumes_the_wrenches(static_mujoco):
    plant = static_mujoco.plant
    saved = plant.save_state()
    before = plant.measured_wrenches()
    plant.step(np.zeros(6))
    plant.reset(saved)
    assert np.array_equal(plant.measured_wrenches(), before)
    assert plant.save_state().sensor_buffer.shape == saved.sensor_buffer.shape == (1, 3 + 12)


@pytest.mark.parametrize(
    "name",
    ["puma560_two_contacts", "puma560_three_contacts_static", "puma560_three_contacts_moving"],
)
def test_the_six_axis_scenarios_close_the_loop_on_mujoco(name):
    """Wrench estimation and friction compensation read MuJoCo's wrenches: 0.2 s, in contact.

    Each contact's force resolved from the wrench is the plant's true normal force as well as on
    the bundled plant: over 50 ticks the noise (σ ≈ 0.8 N) averages out, what remains is the
    estimator's own lag while the tips' friction builds up from the first contact (bundled:
    0.88 N on the two-contact table tip, MuJoCo 1.09 N).
    """
    from wbc.simulation import Simulation

    offsets = {}
    for engine in ("bundled", "mujoco"):
        sc = puma(name, engine)
        assert sc.spec.plant.sensors.type == "six_axis"
        assert sc.spec.controller.friction_compensation
        log = Simulation(sc).run(0.2)
        assert "aborted" not in log.meta
        assert not log.contact_lost.any()
        late = log.t > 0.1
        offsets[engine] = np.abs((log.f_measured[late] - log.f_true[late]).mean(axis=0))
    assert (offsets["mujoco"] <= offsets["bundled"] + 0.4).all(), offsets
