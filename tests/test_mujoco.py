"""The MuJoCo plant against independent references.

Pinocchio's inertia, Hooke's law, the energy of a bouncing ball, Coulomb's sliding ball, MuJoCo's
own body forces, and the designed closed-loop response.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

mujoco = pytest.importorskip("mujoco")

from wbc import robots  # noqa: E402
from wbc.config import load_scenario, with_overrides  # noqa: E402
from wbc.errors import ConfigError  # noqa: E402
from wbc.model import RobotModel  # noqa: E402
from wbc.plant import (  # noqa: E402
    EnvironmentForceSensor,
    ForceChannel,
    Plane,
    PlantState,
    Sphere,
    from_robot_info,
)
from wbc.plant.mujoco import FRICTION_LAWS, MujocoPlant, contact_solref  # noqa: E402
from wbc.report import compute_metrics  # noqa: E402
from wbc.scenario import build_scenario  # noqa: E402
from wbc.simulation import Simulation  # noqa: E402

G = 9.81
MASS = 2.0  # [kg] of the test ball
RADIUS = 0.05  # [m]

BALL_URDF = f"""<robot name="ball"><link name="ball"><inertial><origin xyz="0 0 0"/>
<mass value="{MASS}"/><inertia ixx="0.002" iyy="0.002" izz="0.002" ixy="0" ixz="0" iyz="0"/>
</inertial></link></robot>"""


@pytest.fixture(scope="module")
def ball_urdf(tmp_path_factory):
    path = tmp_path_factory.mktemp("ball") / "ball.urdf"
    path.write_text(BALL_URDF)
    return path


def ball_plant(urdf, stiffness, damping=0.0, friction=0.0, static_friction=None, **kwargs):
    """A free 2 kg ball of radius 5 cm over the floor z = 0, one environment force channel."""
    model = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    floor = Plane(
        name="floor",
        point=[0.0, 0.0, 0.0],
        normal=[0.0, 0.0, 1.0],
        stiffness=stiffness,
        damping=damping,
        friction=friction,
        static_friction=static_friction,
    )
    return MujocoPlant(
        RobotModel(model, name="ball"),
        urdf=urdf,
        geometries=[Sphere("sphere", "ball", [0.0, 0.0, 0.0], RADIUS)],
        surfaces=[floor],
        channels=[ForceChannel("floor", "sphere", "floor", "env")],
        sensors=[EnvironmentForceSensor("env", "floor")],
        **kwargs,
    )


def ball_at(plant, height, v=None):
    q = pin.neutral(plant.model)
    q[2] = RADIUS + height
    plant.reset(PlantState.initial(q, v))


# --------------------------------------------------------------------------- the robot
def test_mujocos_inertia_of_the_puma_is_pinocchios():
    """MuJoCo's URDF import (link 3's excess inertia in a tendon) gives pinocchio's M(q)."""
    robot = robots.load("puma560")
    plant = MujocoPlant.from_robot(robot, geometries=[], surfaces=[], pairs=[])
    assert plant.tendon_excess.keys() == {"link3"}  # 0.086 > 0.066 + 0.0125
    assert plant.tendon_excess["link3"] == pytest.approx(0.0075, rel=1e-6)
    data = robot.model.createData()
    rng = np.random.default_rng(0)
    for _ in range(10):
        q = rng.uniform(-np.pi, np.pi, robot.nq)
        A = pin.crba(robot.model, data, q)
        A = np.triu(A) + np.triu(A, 1).T
        assert np.abs(plant.mass_matrix(q) - A).max() <= 1e-12 * np.abs(A).max()


def test_mass_scale_scales_the_inertia():
    robot = robots.load("puma560")
    nominal = MujocoPlant.from_robot(robot, geometries=[], surfaces=[], pairs=[])
    heavy = MujocoPlant.from_robot(robot, geometries=[], surfaces=[], pairs=[], mass_scale=1.1)
    q = robot.pose("three_contacts")
    armature = np.diag(robot.model.armature)
    links = nominal.mass_matrix(q) - armature
    assert np.allclose(heavy.mass_matrix(q) - armature, 1.1 * links, rtol=1e-12, atol=1e-14)


def test_free_joint_state_round_trip(ball_urdf):
    """Pinocchio's (q, v) of a free flyer (local linear velocity) ↔ MuJoCo's (world linear)."""
    plant = ball_plant(ball_urdf, 6000.0)
    q = pin.neutral(plant.model)
    q[:3] = (0.1, -0.2, 0.7)
    q[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(0.3, -0.5, 1.1)).coeffs()
    v = np.array([0.4, -0.1, 0.2, 1.0, -2.0, 0.5])
    plant.reset(PlantState.initial(q, v))
    assert np.allclose(plant.q, q, atol=1e-15)
    assert np.allclose(plant.v, v, atol=1e-15)
    # free fall: after 0.1 s the world velocity has gained −g·t along z, whatever the rotation
    R0 = pin.Quaternion(q[3:7]).toRotationMatrix()
    v_world0 = R0 @ v[:3]
    for _ in range(50):
        plant.step(np.zeros(0))
    R = pin.Quaternion(plant.q[3:7]).toRotationMatrix()
    assert np.allclose(R @ plant.v[:3], v_world0 + np.array([0.0, 0.0, -G * 0.1]), atol=1e-9)


# --------------------------------------------------------------------------- contact softness
@pytest.mark.parametrize("stiffness", [3000.0, 18000.0, 60000.0])
def test_static_penetration_obeys_the_stiffness(ball_urdf, stiffness):
    """A ball at rest on the floor sinks by δ = m g / k (f = k δ within 5 %, measured ≈ 1e-9)."""
    damping = 2.0 * math.sqrt(stiffness * MASS)  # critically damped: at rest within 0.5 s
    plant = ball_plant(ball_urdf, stiffness, damping)
    ball_at(plant, 0.0)
    for _ in range(500):  # 1 s
        plant.step(np.zeros(0))
    (contact,) = plant.true_contact_forces()
    assert -contact.normal_force == pytest.approx(MASS * G, rel=1e-6)
    k_measured = -contact.normal_force / contact.penetration
    assert k_measured == pytest.approx(stiffness, rel=0.05)
    assert abs(k_measured / stiffness - 1.0) < 1e-6  # the mapping is exact at rest


def test_solref_mapping_is_the_documented_one():
    assert contact_solref(6000.0, 100.0, 0.5, 0.01) == pytest.approx((-2970.0, -49.5))


def rebound_reference(k, c, m, v_in):
    """Rebound/impact speed ratio of a ball on a spring–damper floor.

    Force k δ + c δ̇ ≥ 0, gravity on, integrated finely by scipy until the ball leaves the floor.
    """
    from scipy.integrate import solve_ivp

    def rhs(t, y):
        delta, rate = y
        force = max(k * delta + c * rate, 0.0) if delta > 0.0 else 0.0
        return [rate, G - force / m]

    def leaves(t, y):
        return y[0] if t > 1e-4 else 1.0

    leaves.terminal, leaves.direction = True, -1
    sol = solve_ivp(rhs, (0.0, 1.0), [0.0, -v_in], events=leaves, max_step=1e-5, rtol=1e-10)
    return sol.y[1, -1] / v_in


def test_a_dropped_ball_keeps_its_energy(ball_urdf):
    """Elastic floor: the energy is kept through the bounce and the ball returns to its height.

    Kinetic + gravity + ½ k δ² (measured within 0.8 %: the apparent contact mass holds the rest
    while pressed).
    """
    plant = ball_plant(ball_urdf, 20000.0)
    ball_at(plant, 0.05)
    e0 = plant.mechanical_energy()
    energies, heights = [], []
    for _ in range(250):  # 0.5 s: fall (0.1 s), bounce, rise
        plant.step(np.zeros(0))
        energies.append(plant.mechanical_energy())
        heights.append(plant.q[2] - RADIUS)
    assert np.abs(np.array(energies) - e0).max() / e0 < 0.01
    assert max(heights[100:]) == pytest.approx(0.05, rel=0.002)  # measured 8e-5


@pytest.mark.parametrize("zeta", [0.1, 0.4])
def test_a_dropped_ball_loses_the_spring_dampers_energy(ball_urdf, zeta):
    """Damped floor: the rebound speed is the spring–damper's (measured within 0.3 %)."""
    k = 20000.0
    c = 2.0 * zeta * math.sqrt(k * MASS)  # a free ball: its contact's effective mass is MASS
    plant = ball_plant(ball_urdf, k, c)
    v_in = -3.0
    ball_at(plant, 0.0, np.array([0.0, 0.0, v_in, 0.0, 0.0, 0.0]))
    plant.step(np.zeros(0))
    while plant.true_contact_forces():
        plant.step(np.zeros(0))
    ratio = plant.v[2] / -v_in  # (gravity acts on it up to one tick after leaving: ≤ 0.7 %)
    assert ratio == pytest.approx(rebound_reference(k, c, MASS, v_in), rel=0.01)


def launched_ball(urdf, mu, **kwargs):
    """The ball resting on a μ floor, then launched along x at 1 m/s without spin."""
    plant = ball_plant(urdf, 20000.0, 2.0 * math.sqrt(20000.0 * MASS), friction=mu, **kwargs)
    assert plant.mj_model.pair_dim[0] == 3
    ball_at(plant, -MASS * G / 20000.0)  # its resting depth
    for _ in range(50):
        plant.step(np.zeros(0))
    q, v = plant.q, plant.v
    v[0] = 1.0
    plant.reset(PlantState.initial(q, v))
    return plant


def world_speed(plant):
    return (pin.Quaternion(plant.q[3:7]).toRotationMatrix() @ plant.v[:3])[0]


def test_a_sliding_ball_decelerates_at_mu_g_then_rolls(ball_urdf):
    """With MuJoCo's no-slip pass (the default) a ball slides at μ g, then rolls at 5/7 its speed.

    Coulomb exactly: a solid ball (I = 2/5 m r²) launched without spin decelerates at μ g until
    it rolls; the slip (1 m/s) does not lift the normal force above the spring's m g.
    """
    mu = 0.5
    plant = launched_ball(ball_urdf, mu, friction_law="mujoco")
    assert plant.mj_model.opt.noslip_iterations > 0
    for _ in range(20):  # 0.04 s, sliding the whole time (rolling starts at 0.058 s)
        plant.step(np.zeros(0))
    (c,) = plant.true_contact_forces()
    assert not c.sticking
    assert -c.normal_force == pytest.approx(MASS * G, rel=1e-6)
    assert np.linalg.norm(c.force[:2]) == pytest.approx(mu * MASS * G, rel=1e-6)
    assert world_speed(plant) == pytest.approx(1.0 - mu * G * 0.04, rel=1e-3)
    for _ in range(60):
        plant.step(np.zeros(0))
    assert world_speed(plant) == pytest.approx(5.0 / 7.0, rel=0.01)
    assert plant.v[4] * RADIUS == pytest.approx(5.0 / 7.0, rel=0.01)  # rolling: v = ω r


def test_default_friction_is_regularised_coulomb_within_the_cone(ball_urdf):
    """Without the no-slip pass friction is c_s·v_slip, bounded by μ F_n.

    A slip demand over the cone lifts the normal force (MuJoCo's soft-contact coupling), which is
    why c_s is kept small (MujocoPlant._set_stiction).
    """
    mu = 0.5
    plant = launched_ball(
        ball_urdf, mu, stiction_damping=5.0, noslip_iterations=0, friction_law="mujoco"
    )
    plant.step(np.zeros(0))
    (c,) = plant.true_contact_forces()
    F_t = np.linalg.norm(c.force[:2])
    slip = 1.0  # v − ω r just after the launch
    assert F_t == pytest.approx(5.0 * slip, rel=0.05)
    assert F_t <= mu * -c.normal_force
    assert -c.normal_force == pytest.approx(MASS * G, rel=1e-6)
    lifted = launched_ball(
        ball_urdf, mu, stiction_damping=100.0, noslip_iterations=0, friction_law="mujoco"
    )
    lifted.step(np.zeros(0))
    (c,) = lifted.true_contact_forces()
    assert -c.normal_force > 1.5 * MASS * G


def test_the_main_solvers_friction_cannot_lift_a_sliding_contact(ball_urdf):
    """The no-slip default: whatever the stiction rate, a 1 m/s slip leaves f_n = m g.

    With MuJoCo's default impratio (1) the main solver's friction demand of the same slip lifts
    the normal force above m g (the no-slip pass keeps the main solver's normal forces).
    """
    for rate in (500.0, 2500.0, 5000.0):
        plant = launched_ball(ball_urdf, 0.5, stiction_rate=rate, friction_law="mujoco")
        plant.step(np.zeros(0))
        (c,) = plant.true_contact_forces()
        assert not c.sticking
        assert -c.normal_force == pytest.approx(MASS * G, rel=1e-6)
        assert np.linalg.norm(c.force[:2]) == pytest.approx(0.5 * MASS * G, rel=1e-6)
    plant = launched_ball(ball_urdf, 0.5, friction_law="mujoco")
    plant.mj_model.opt.impratio = 1.0  # MuJoCo's default
    plant.step(np.zeros(0))
    (c,) = plant.true_contact_forces()
    assert -c.normal_force > 1.2 * MASS * G


def test_stiction_cancels_the_slip_at_the_set_rate(ball_urdf):
    """Below the cone a contact's slip decays by 1 − h r per physics step (r: stiction_rate)."""
    h = 1.0 / 5000.0
    for hr in (0.2, 0.5, 1.0):
        plant = launched_ball(ball_urdf, 0.5, stiction_rate=hr / h, friction_law="mujoco")
        d = plant.mj_data
        d.qvel[0] = 1e-4  # a slip far inside the cone: μ m g stops it in 2e-5 s
        d.qvel[3:] = 0.0
        slips = [1e-4]
        for _ in range(3):
            mujoco.mj_step(plant.mj_model, d)
            slips.append(d.qvel[0] - RADIUS * d.qvel[4])  # v − ω r (MuJoCo's ω_y is qvel[4])
        ratios = np.array(slips[1:]) / np.array(slips[:-1]) if hr < 1.0 else None
        if ratios is None:
            assert abs(slips[1]) < 1e-2 * slips[0]
        else:
            assert ratios == pytest.approx(1.0 - hr, abs=0.02)
    with pytest.raises(ConfigError, match="stiction_rate"):
        launched_ball(ball_urdf, 0.5, stiction_rate=6000.0, friction_law="mujoco")


def pushed_ball(urdf, push, law):
    """The ball at rest on a μ 0.25 / μ_s 0.35 floor, pushed along x at its contact point [N]."""
    plant = ball_plant(
        urdf,
        20000.0,
        2.0 * math.sqrt(20000.0 * MASS),
        friction=0.25,
        static_friction=0.35,
        friction_law=law,
    )
    ball_at(plant, -MASS * G / 20000.0)
    for _ in range(50):
        plant.step(np.zeros(0))
    body = plant._pair_index[0].body
    # the force where the friction acts, at the centre plus the couple (0, 0, −arm) × F, so that
    # friction alone balances it: MuJoCo's contact point is mid-penetration (r − δ/2 below the
    # centre), the scenario law's the sphere's deepest point (r below)
    arm = RADIUS if law == "scenario" else RADIUS - 0.5 * MASS * G / 20000.0
    plant.mj_data.xfrc_applied[body] = [push, 0.0, 0.0, 0.0, -arm * push, 0.0]
    return plant


@pytest.mark.parametrize("law", FRICTION_LAWS)
@pytest.mark.parametrize("ratio", [0.2, 0.3])
def test_a_contact_sticks_up_to_the_static_coefficient(ball_urdf, ratio, law):
    """Pushed below μ_s m g (0.2 below μ, 0.3 between μ and μ_s) the ball stays put.

    On either friction law: the scenario's stiction spring (a few µm of pre-sliding) or MuJoCo's
    cone switched between μ_s and μ.
    """
    plant = pushed_ball(ball_urdf, ratio * MASS * G, law)
    x0 = plant.q[0]
    for _ in range(100):
        plant.step(np.zeros(0))
    (c,) = plant.true_contact_forces()
    assert c.sticking
    # at rest, within the scenario law's pre-sliding F / k_t (0.2–0.3 mm; MuJoCo's: none)
    assert abs(plant.q[0] - x0) < 2.0 * ratio * MASS * G / 20000.0
    assert np.linalg.norm(c.force[:2]) == pytest.approx(ratio * MASS * G, rel=1e-2)


@pytest.mark.parametrize("law", FRICTION_LAWS)
def test_past_the_static_coefficient_a_contact_slides_at_the_kinetic_one(ball_urdf, law):
    """Pushed at 0.4 m g (μ_s 0.35): it breaks away and slides, resisted by μ m g (μ 0.25)."""
    push = 0.4 * MASS * G
    plant = pushed_ball(ball_urdf, push, law)
    for _ in range(50):
        plant.step(np.zeros(0))
    (c,) = plant.true_contact_forces()
    assert not c.sticking
    assert np.linalg.norm(c.force[:2]) == pytest.approx(0.25 * MASS * G, rel=1e-6)
    v0 = world_speed(plant)
    plant.step(np.zeros(0))
    # the centre accelerates at (push − μ m g) / m
    assert (world_speed(plant) - v0) / plant.control_period == pytest.approx(
        (push - 0.25 * MASS * G) / MASS, rel=1e-3
    )


# --------------------------------------------------------------------------- sensors
def test_the_floor_sensor_reads_mujocos_own_body_force(ball_urdf):
    plant = ball_plant(ball_urdf, 18000.0, 2.0 * math.sqrt(18000.0 * MASS))
    ball_at(plant, 0.0)
    for _ in range(300):
        plant.step(np.zeros(0))
    mujoco.mj_rnePostConstraint(plant.mj_model, plant.mj_data)
    body = plant._pair_index[0].body
    f_on_ball = plant.mj_data.cfrc_ext[body, 3:]  # [torque, force], world axes
    reading = plant.true_sensor_readings()
    assert reading[0] == pytest.approx(-f_on_ball[2], abs=1e-9)  # robot on floor: −(floor on ball)
    assert reading[0] == pytest.approx(-MASS * G, rel=1e-6)


def test_the_wrist_sensor_reads_mujocos_force_on_the_tool_link():
    """PUMA two contacts: each channel reads n_iᵀ of minus the external force on link 6.

    MuJoCo's contact forces on link 6 (normal only: the scenario's friction law is applied as a
    generalised force) plus the law's friction. Both tips are on link 6, so each channel
    carries the other tip's friction too.
    """
    loaded = with_overrides(
        load_scenario("puma560_two_contacts"), {"plant.engine": ("test", "mujoco")}
    )
    sc = build_scenario(loaded)
    plant = sc.plant
    robot = sc.robot
    kin_tau = robot.kinematics(sc.q0, np.zeros(robot.nv)).g
    for _ in range(20):
        plant.step(kin_tau)
    mujoco.mj_rnePostConstraint(plant.mj_model, plant.mj_data)
    link6 = mujoco.mj_name2id(plant.mj_model, mujoco.mjtObj.mjOBJ_BODY, "link6")
    friction = plant._friction_now.sum(axis=0)  # both tips: environment on link 6
    assert np.linalg.norm(friction) > 0.1
    F_tool_on_env = -(plant.mj_data.cfrc_ext[link6, 3:] + friction)
    normals = plant.sensors.normals
    assert np.allclose(plant.true_sensor_readings(), normals @ F_tool_on_env, atol=1e-9)
    assert all(c.normal_force < 0.0 for c in plant.true_contact_forces())  # both press


def test_noise_comes_from_the_same_draws_as_the_bundled_plant():
    """Same seed, same sensor suite: the noise of a reading is the bundled plant's.

    Force-sum sensors: a six-axis sensor's channel reads its wrench's noise through the sensor's
    rotation, which differs between plants once the robots move apart (the wrench draws
    themselves are compared in ``tests/test_mujoco_wrench.py``).
    """
    runs = {}
    for engine in ("bundled", "mujoco"):
        loaded = with_overrides(
            load_scenario("puma560_two_contacts"),
            {
                "plant.engine": ("test", engine),
                "plant.sensors.type": ("test", "force"),
                "controller.friction_compensation": ("test", False),
            },
        )
        plant = build_scenario(loaded).plant
        noise = []
        for _ in range(5):
            plant.step(np.zeros(6))
            error = plant.measured_forces() - plant.true_sensor_readings()
            noise.append(error / np.sqrt(plant.noise_variances()))  # the standard normal draws
        runs[engine] = np.array(noise)
    # torque noise off: the draws are the sensors' only; the variances differ with the sliding
    assert np.allclose(runs["bundled"], runs["mujoco"], atol=1e-9)


# --------------------------------------------------------------------------- closed loop
@pytest.mark.slow
@pytest.mark.parametrize("engine", ["bundled", "mujoco"])
def test_a_short_closed_loop_settles_as_designed_on_each_plant(engine):
    """Ideal two contacts: the table's 10 N step at 1 s settles in 0.23 s ± 10 %, coupling ≤ 2 %."""
    loaded = with_overrides(
        load_scenario("puma560_two_contacts_ideal"), {"plant.engine": ("test", engine)}
    )
    sc = build_scenario(loaded, controller="analytic")
    assert type(sc.plant).__name__ == ("MujocoPlant" if engine == "mujoco" else "PinocchioPlant")
    log = Simulation(sc).run(1.8)
    assert "aborted" not in log.meta
    m = compute_metrics(log)
    (step,) = m["channels"]["table"]["steps"]
    assert abs(step["settling_time_s"] - 0.23) <= 0.023, step
    assert m["channels"]["board"]["peak_coupling_percent_of_step"] <= 2.0


@pytest.mark.slow
def test_realistic_two_contacts_on_mujoco_meets_the_bundled_bound():
    loaded = with_overrides(
        load_scenario("puma560_two_contacts"), {"plant.engine": ("test", "mujoco")}
    )
    sc = build_scenario(loaded)
    log = Simulation(sc).run(1.8)
    assert "aborted" not in log.meta
    assert not log.contact_lost.any()
    table = compute_metrics(log)["channels"]["table"]
    # the force really applied (measured 0.250; the noisy reading, as on the bundled plant, does
    # not stay in its 2 % band)
    (step,) = table["true_force"]["steps"]
    assert step["settling_time_s"] <= 0.35, step
    # the bundled plant's bounds on the true force (tests/test_scenarios.py): coupling ≤ 5 %,
    # every constant segment within 0.3 N
    for name, channel in compute_metrics(log)["channels"].items():
        tf = channel["true_force"]
        assert tf["peak_coupling_percent_of_step"] <= 5.0, (name, tf)
        assert tf["steady_state_error_max_N"] <= 0.3, (name, tf)


@pytest.mark.slow
def test_realistic_moving_three_contacts_on_mujoco_meet_the_bundled_bounds():
    """All three contacts slide from 0.3 s; the link-3 step at 1 s: the bundled plant's bounds.

    Settling ≤ 0.35 s, coupling ≤ 10 %, steady error ≤ 0.5 N (tests/test_scenarios.py). With
    MuJoCo's soft friction alone the sliding tips' normal forces were lifted by up to 1.4 N
    and the board's steady error was 1 N by 1 s.
    """
    loaded = with_overrides(
        load_scenario("puma560_three_contacts_moving"), {"plant.engine": ("test", "mujoco")}
    )
    log = Simulation(build_scenario(loaded)).run(1.6)
    assert "aborted" not in log.meta
    assert not log.contact_lost.any()
    channels = compute_metrics(log)["channels"]
    (step,) = channels["link3"]["true_force"]["steps"]
    assert step["settling_time_s"] is not None, step
    assert step["settling_time_s"] <= 0.35, step
    for name, channel in channels.items():
        tf = channel["true_force"]
        assert tf["peak_coupling_percent_of_step"] <= 10.0, (name, tf)
        assert tf["steady_state_error_max_N"] <= 0.5, (name, tf)


def test_geometry_on_the_contact_frames(ball_urdf):
    """The PUMA's tip spheres sit where pinocchio puts the tip frames."""
    robot = robots.load("puma560")
    geoms = [from_robot_info(dict(g)) for g in robot.info.contact_geometry]
    plant = MujocoPlant.from_robot(robot, geometries=geoms, surfaces=[], pairs=[])
    q = robot.pose("two_contacts")
    plant.reset(PlantState.initial(q))
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    for name in ("table_tip", "board_tip"):
        gid = mujoco.mj_name2id(plant.mj_model, mujoco.mjtObj.mjOBJ_GEOM, name)
        expected = data.oMf[robot.model.getFrameId(name)].translation
        assert np.allclose(plant.mj_data.geom_xpos[gid], expected, atol=1e-12)


def test_talos_inertia_is_pinocchios_through_the_free_joint():
    """TALOS (example-robot-data): MuJoCo's M = Tᵀ M_pin T, T the free joint's velocity map.

    MuJoCo's free-joint linear velocity is in world axes, pinocchio's in the base frame: R × it.
    """
    robot = robots.load("talos")
    plant = MujocoPlant.from_robot(robot, geometries=[], surfaces=[], pairs=[])
    data = robot.model.createData()
    rng = np.random.default_rng(1)
    for _ in range(3):
        q = rng.uniform(-1.0, 1.0, robot.nq)
        q[3:7] = pin.Quaternion(pin.SE3.Random().rotation).coeffs()
        A = pin.crba(robot.model, data, q)
        A = np.triu(A) + np.triu(A, 1).T
        T = np.eye(robot.nv)
        T[:3, :3] = pin.Quaternion(q[3:7]).toRotationMatrix()
        M = plant.mass_matrix(q)
        assert np.abs(T.T @ M @ T - A).max() <= 1e-9 * np.abs(A).max()  # measured 4e-11


def test_each_pair_gets_its_own_surface_stiffness():
    """TALOS hand on wall: the preloaded hand presses with its 20 N on its 30 000 N/m wall.

    The 8 sole corners have another stiffness (the floor's), and MuJoCo stores the pairs in its
    own order: each pair must still get its surface's.
    """
    loaded = with_overrides(
        load_scenario("talos_hand_on_wall"), {"plant.engine": ("test", "mujoco")}
    )
    plant = build_scenario(loaded).plant
    (hand,) = [c for c in plant.true_contact_forces() if c.geometry == "right_hand"]
    assert hand.normal_force == pytest.approx(-20.0, rel=0.01)
    k_wall = plant.surfaces["wall"].stiffness
    assert -hand.normal_force / hand.penetration == pytest.approx(k_wall, rel=0.01)


def test_the_speed_benchmark_runs_on_mujoco(benchmark_script):
    bench = benchmark_script("plant_speed")
    plant, robot, pairs, surfaces = bench.three_contact_plant(engine="mujoco")
    assert type(plant).__name__ == "MujocoPlant"
    rtf, us_plant, us_ctrl = bench.run(
        plant, bench.simple_controller(plant, robot, pairs, surfaces), duration=0.05
    )
    assert min(rtf, us_plant, us_ctrl) > 0.0
    assert np.isfinite(plant.q).all()


def test_wbc_run_on_mujoco_writes_its_outputs(tmp_path, capsys):
    from wbc.cli import main

    out = tmp_path / "out"
    code = main(
        ["run", "puma560_two_contacts_ideal", "--plant", "mujoco", "--duration", "0.1",
         "--out", str(out), "--no-replay", "--quiet"]
    )  # fmt: skip
    assert code == 0, capsys.readouterr().err
    assert "mujoco plant" in capsys.readouterr().out
    assert (out / "metrics.json").is_file()


@pytest.mark.slow
def test_talos_hand_on_wall_stands_on_mujoco():
    """The humanoid on MuJoCo's floor (sole corners) pressing the wall: no fall, force tracked."""
    loaded = with_overrides(
        load_scenario("talos_hand_on_wall"), {"plant.engine": ("test", "mujoco")}
    )
    sc = build_scenario(loaded)
    log = Simulation(sc).run(0.5)
    assert "aborted" not in log.meta
    assert abs(log.q[-1, 2] - log.q[0, 2]) < 0.01  # the pelvis holds its height (±1 cm)
    assert np.abs(log.f_reading[:, 0] - log.f_desired[:, 0]).max() < 5.0
