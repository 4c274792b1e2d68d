"""Plant tests on small robots: static penetration, energy, friction, sensors, actuation, resume."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from plant_models import free_ball, xyz_robot

from wbc.errors import ConfigError, FrameNotFound, InvalidState, UnstableSimulation
from wbc.estimation import CapsulePlaneEstimator, SpherePlaneEstimator
from wbc.geometry import capsule_plane, clip_to_rectangle, line_contact, sphere_plane
from wbc.plant import (
    Actuation,
    Box,
    Capsule,
    EnvironmentForceSensor,
    ForceChannel,
    ForceNoise,
    JointEncoders,
    PiecewiseVariance,
    PinocchioPlant,
    Plane,
    Plant,
    PlantState,
    Sphere,
    WristForceSensor,
    scale_masses,
)
from wbc.plant.actuation import ActuationModel
from wbc.plant.contact_model import capsule_box

G = 9.81


def table(**kw: float) -> Plane:
    params = {"stiffness": 18000.0, "damping": 30.0, "friction": 0.0}
    params.update(kw)
    return Plane(name="table", point=[0, 0, 0], normal=[0, 0, 1], **params)


def ball_plant(mass: float = 1.0, surface: Plane | Box | None = None, **kw) -> PinocchioPlant:
    return PinocchioPlant(
        free_ball(mass),
        geometries=[Sphere("ball", "ball", [0, 0, 0], 0.05)],
        surfaces=[surface or table()],
        **kw,
    )


def xyz_plant(mass: float = 1.0, **kw) -> PinocchioPlant:
    kw.setdefault("geometries", [Sphere("tip", "tip", [0, 0, 0], 0.02)])
    kw.setdefault("surfaces", [table(friction=0.5)])
    return PinocchioPlant(xyz_robot(mass), **kw)


def ball_at(z: float, v: np.ndarray | None = None) -> PlantState:
    q = pin.neutral(free_ball())
    q[2] = z
    return PlantState.initial(q, v)


# ------------------------------------------------------------------------- normal contact


@pytest.mark.parametrize(("mass", "k"), [(1.0, 18000.0), (2.5, 6000.0)])
def test_sphere_settles_at_static_penetration(mass: float, k: float) -> None:
    plant = ball_plant(mass, table(stiffness=k, damping=40.0))
    plant.reset(ball_at(0.05 + 0.002))
    for _ in range(1000):  # 2 s
        plant.step(np.zeros(0))
    penetration = 0.05 - plant.q[2]
    assert penetration == pytest.approx(mass * G / k, rel=0.01)
    (contact,) = plant.true_contact_forces()
    assert contact.normal_force == pytest.approx(-mass * G, rel=1e-3)  # robot presses: negative
    np.testing.assert_allclose(contact.point, [0.0, 0.0, -penetration], atol=1e-9)


def test_sphere_settles_on_box_top_face() -> None:
    box = Box(
        name="block",
        T_world_box=pin.SE3(pin.utils.rpyToMatrix(0.0, 0.0, 0.3), np.array([0.0, 0.0, -0.1])),
        half_extents=[0.3, 0.3, 0.1],
        stiffness=10000.0,
        damping=40.0,
    )
    plant = ball_plant(1.0, box)
    plant.reset(ball_at(0.051))
    for _ in range(1000):
        plant.step(np.zeros(0))
    assert 0.05 - plant.q[2] == pytest.approx(G / 10000.0, rel=0.01)


def test_energy_conserved_without_damping_or_friction() -> None:
    """Free bouncing, 1 s, 3 impacts at 1.6 m/s into k = 18 000 N/m, with spin and drift.

    Measured (this test's state): max |E − E0| / E0 = 2.0e-4 with the synchronised velocity
    (second-order energy); the staggered velocity gives 8.8e-3 ≈ h ω / 2 (ω = √(k/m)). No
    secular drift: the error returns to ≤ 2e-4 J after each bounce.
    """
    plant = ball_plant(1.0, table(damping=0.0), control_rate=5000.0)
    v0 = np.array([0.3, 0.0, 0.0, 0.0, 2.0, 0.0])
    plant.reset(ball_at(0.15, v0))
    E0 = plant.mechanical_energy()
    errors, staggered, impacts, was_in = [], [], 0, False
    for _ in range(5000):
        plant.step(np.zeros(0))
        errors.append(plant.mechanical_energy() - E0)
        staggered.append(plant.mechanical_energy(synchronized=False) - E0)
        in_contact = bool(plant.true_contact_forces())
        impacts += in_contact and not was_in
        was_in = in_contact
    assert impacts >= 3
    rel = np.max(np.abs(errors)) / E0
    assert rel < 5e-4
    # the figure the symplectic scheme should give on the staggered velocity: ≈ h ω / 2
    h_omega = plant.dt_physics * np.sqrt(18000.0)
    assert 0.25 * h_omega < np.max(np.abs(staggered)) / E0 < h_omega


@pytest.mark.parametrize("damping", [2.0, 20.0])
def test_energy_decreases_monotonically_with_damping(damping: float) -> None:
    plant = ball_plant(1.0, table(damping=damping), control_rate=5000.0)
    plant.reset(ball_at(0.15, np.array([0.3, 0.0, 0.0, 0.0, 0.0, 0.0])))
    energy = [plant.mechanical_energy()]
    for _ in range(5000):
        plant.step(np.zeros(0))
        energy.append(plant.mechanical_energy())
    dE = np.diff(energy)
    assert dE.max() <= 1e-12 * energy[0]  # round-off only (free flight is exact)
    assert energy[-1] < energy[0] - 0.05


def test_contact_never_pulls() -> None:
    plant = ball_plant(1.0, table(damping=400.0))  # c·δ̇ ≫ k·δ on the way out
    plant.reset(ball_at(0.1))
    for _ in range(300):
        plant.step(np.zeros(0))
        for c in plant.true_contact_forces():
            assert c.normal_force <= 0.0


# ------------------------------------------------------------------------- friction


def press_and_push(
    push_ratio: float,
    mu: float = 0.5,
    mu_s: float | None = None,
    N: float = 10.0,
    mass: float = 1.0,
) -> tuple[PinocchioPlant, list[float]]:
    """XYZ robot, tip on the table pressed with normal force N, then pushed along x."""
    plant = xyz_plant(mass, surfaces=[table(friction=mu, static_friction=mu_s, damping=60.0)])
    r = 0.02
    q0 = np.array([0.0, 0.0, r - (N / 18000.0)])
    plant.reset(PlantState.initial(q0))
    press = np.array([0.0, 0.0, -(N - mass * G)])  # gravity gives m g of N, the actuator the rest
    for _ in range(250):  # settle 0.5 s
        plant.step(press)
    x = []
    push = press.copy()
    target = push_ratio * (mu if mu_s is None else mu_s) * N
    for k in range(300):  # push 0.6 s, ramped in over 0.2 s (no bristle overshoot)
        push[0] = target * min(1.0, (k + 1) / 100.0)
        plant.step(push)
        x.append(plant.q[0])
    return plant, x


def test_friction_sticks_below_mu_n() -> None:
    plant, x = press_and_push(0.9)
    (c,) = plant.true_contact_forces()
    assert c.sticking
    assert abs(x[-1]) < 0.9 * 0.5 * 10.0 / 18000.0 + 1e-5  # elastic pre-sliding only
    assert abs(plant.v[0]) < 1e-6
    # the environment holds the push: tangential reaction = push
    assert c.force[0] == pytest.approx(0.9 * 0.5 * 10.0, rel=1e-3)
    assert c.normal_force == pytest.approx(-10.0, rel=1e-3)


def test_friction_slides_above_mu_n_with_kinetic_force() -> None:
    plant, x = press_and_push(1.1)
    (c,) = plant.true_contact_forces()
    assert not c.sticking
    # sliding: a = (F − μN)/m = 0.5 m/s², measured on the second half of the push
    assert (x[299] - 2 * x[224] + x[149]) / 0.15**2 == pytest.approx(0.5, rel=0.03)
    assert x[-1] > 0.04
    assert c.force[0] == pytest.approx(0.5 * 10.0, rel=1e-2)  # kinetic μ N opposing motion
    assert c.sliding_speed == pytest.approx(plant.v[0], rel=1e-6)


def test_static_friction_breakaway_then_kinetic() -> None:
    # μ_s = 0.6: a push of 0.9 μ_s N = 5.4 N sticks although > μ N = 5 N ...
    _, x = press_and_push(0.9, mu=0.5, mu_s=0.6)
    assert abs(x[-1]) < 1e-3
    # ... a push of 1.05 μ_s N = 6.3 N breaks away and slides against μ N = 5 N: a = 1.3 m/s²
    _plant, x = press_and_push(1.05, mu=0.5, mu_s=0.6)
    assert (x[299] - 2 * x[224] + x[149]) / 0.15**2 == pytest.approx(1.3, rel=0.03)


def test_friction_off_slides_freely() -> None:
    plant, x = press_and_push(0.0, mu=0.0)
    assert abs(x[-1]) < 1e-12
    plant = xyz_plant(surfaces=[table(friction=0.0)])
    plant.reset(PlantState.initial(np.array([0.0, 0.0, 0.02])))
    for _ in range(250):
        plant.step(np.array([1.0, 0.0, 0.0]))
    assert plant.q[0] == pytest.approx(0.5 * 1.0 * 0.5**2, rel=1e-2)


# ------------------------------------------------------------------------- capsule contacts


def capsule_plant(tilt: float = 0.0) -> tuple[PinocchioPlant, Capsule, Plane]:
    cap = Capsule("bar", "tip", [-0.15, 0.0, 0.0], [0.15, 0.0, 0.0], 0.02)
    plane = Plane(
        name="floor",
        point=[0, 0, 0],
        normal=[np.sin(tilt), 0.0, np.cos(tilt)],
        stiffness=18000.0,
        damping=60.0,
        friction=0.3,
    )
    plant = PinocchioPlant(xyz_robot(1.0), geometries=[cap], surfaces=[plane])
    return plant, cap, plane


def test_line_contact_is_conservative_and_continuous() -> None:
    # s = ∂δ_eff/∂δ_b: compare with a central difference of δ_eff
    for da, db in [(-1e-3, -1e-3), (-1e-3, -1.3e-3), (-2e-3, 1e-3), (0.004, -0.001)]:
        d, s = line_contact(da, db, 5e-4)
        eps = 1e-9
        d_plus, _ = line_contact(da, db - eps, 5e-4)  # δ_b up by eps
        d_minus, _ = line_contact(da, db + eps, 5e-4)
        assert s == pytest.approx(-(d_plus - d_minus) / (2 * eps), rel=1e-5, abs=1e-7)
        assert 0.0 <= s <= 1.0
        assert d >= min(da, db) - 1e-15
    assert line_contact(-1e-3, -1e-3, 5e-4) == (pytest.approx(-1e-3), 0.5)
    assert line_contact(-1e-3, 0.05, 5e-4)[1] < 1e-3  # clearly tilted: the deeper end


@pytest.mark.parametrize("tilt", [0.0, 0.02])
def test_capsule_rests_and_estimator_matches_plant(tilt: float) -> None:
    plant, cap, plane = capsule_plant(tilt)
    q0 = np.array([0.0, 0.0, 0.02 + 0.15 * abs(np.sin(tilt)) + 1e-3])
    plant.reset(PlantState.initial(q0))
    push = np.array([0.0, 0.0, 0.0])
    estimator = CapsulePlaneEstimator(cap, plane)
    frame = plant.model.getFrameId("tip")
    data = plant.model.createData()
    errors = []
    for k in range(500):
        push[1] = 2.0 * np.sin(2 * np.pi * k / 250.0)  # slide sideways (friction 0.3·9.81 = 2.9 N)
        plant.step(push)
        pin.framesForwardKinematics(plant.model, data, plant.q)
        est = estimator.estimate(data.oMf[frame])
        errors.append(np.linalg.norm(est.point_world - plant.contact_point("bar", "floor")))
    assert max(errors) < 1e-9
    (c,) = plant.true_contact_forces()
    # the tilted plane (rising toward −x) pushes at the deeper x = −0.15 end, the flat one at
    # the middle
    s_expected = 0.5 if tilt == 0.0 else 0.0
    assert (c.point[0] + 0.15 - plant.q[0]) / 0.3 == pytest.approx(s_expected, abs=0.02)


# ------------------------------------------------------------------------- sensors


def two_tip_plant(
    noise: ForceNoise | None = None,
    delay: int = 0,
    seed: int = 0,
    actuation: Actuation | None = None,
) -> PinocchioPlant:
    """XYZ robot with two tool tips: one on the table (+z), one against a board (normal −y)."""
    tips = [Sphere("t_tip", "tip", [0, 0, 0], 0.02), Sphere("b_tip", "tip", [0, 0.1, 0.05], 0.02)]
    board = Plane(
        name="board", point=[0, 0.12, 0], normal=[0, -1, 0], stiffness=9000.0, damping=30.0,
        friction=0.4,
    )  # fmt: skip
    noise = noise or ForceNoise()
    channels = [
        ForceChannel("table", "t_tip", "table", "wrist", noise=noise, bias=0.3, delay=delay),
        ForceChannel("board", "b_tip", "board", "wrist", noise=noise, delay=delay),
        ForceChannel("board_env", "b_tip", "board", "board_jr3"),
    ]
    sensors = [
        WristForceSensor("wrist", ("t_tip", "b_tip")),
        EnvironmentForceSensor("board_jr3", "board"),
    ]
    return PinocchioPlant(
        xyz_robot(1.0),
        geometries=tips,
        surfaces=[table(friction=0.4, damping=60.0), board],
        pairs=[("t_tip", "table"), ("b_tip", "board")],
        channels=channels,
        sensors=sensors,
        seed=seed,
        actuation=actuation,
    )


def test_wrist_sensor_sums_tool_contacts_and_leaks_friction() -> None:
    plant = two_tip_plant()
    plant.reset(PlantState.initial(np.array([0.0, 0.0, 0.0195])))
    for _ in range(250):  # press table 10 N, board 6 N
        plant.step(np.array([0.0, 6.0, -10.0 + G]))
    for _ in range(250):  # press the table harder: the tip sinks, the board's stiction resists
        plant.step(np.array([0.0, 6.0, -15.0 + G]))
    forces = {(c.geometry, c.surface): c for c in plant.true_contact_forces()}
    F_table, F_board = forces["t_tip", "table"].force, forces["b_tip", "board"].force
    F_wrist = F_table + F_board
    expected = np.array([F_wrist[2], -F_wrist[1], -F_board[1]])
    np.testing.assert_allclose(plant.true_sensor_readings(), expected, rtol=1e-12)
    bias = np.array([0.3, 0.0, 0.0])
    np.testing.assert_allclose(plant.measured_forces(), expected + bias, rtol=1e-12)
    # the wrist sees the whole 15 N push; the table itself carries less, the board's friction
    # (up to μ·6 N = 2.4 N) the rest: the leak of the real robot's table channel
    assert expected[0] == pytest.approx(-15.0, abs=1e-3)
    true = plant.true_channel_forces()
    assert true[0] == pytest.approx(F_table[2])
    assert 0.3 < -F_board[2] <= 0.4 * 6.0 * (1 + 1e-9)
    assert true[0] == pytest.approx(expected[0] - F_board[2], rel=1e-9)
    # likewise the table's stiction carries part of the 6 N push toward the board
    assert expected[1] == pytest.approx(-6.0, abs=1e-3)
    assert true[1] == pytest.approx(-F_board[1], rel=1e-12)


def test_noise_variance_static_and_sliding() -> None:
    noise = ForceNoise(variance=0.6, sliding_variance=100.0, sliding_speed_ref=0.01)
    plant = two_tip_plant(noise)
    plant.reset(PlantState.initial(np.array([0.0, 0.0, 0.0195])))
    tau = np.array([0.0, 6.0, -10.0 + G])
    for _ in range(100):
        plant.step(tau)
    static = []
    for _ in range(2000):
        plant.step(tau)
        static.append(plant.measured_forces() - plant.true_sensor_readings())
    static = np.array(static)
    assert np.var(static[:, 0]) == pytest.approx(0.6, rel=0.1)
    assert np.mean(static[:, 0]) == pytest.approx(0.3, abs=0.1)  # bias
    assert np.all(static[:, 2] == 0.0)  # the environment channel is noise-free here
    sliding = []
    for k in range(2000):
        plant.step(tau + np.array([12.0 * np.sign(np.sin(k / 50.0)), 0.0, 0.0]))
        if np.all(plant.noise_variances()[:2] == 100.0):
            sliding.append(plant.measured_forces() - plant.true_sensor_readings())
    sliding = np.array(sliding)
    assert len(sliding) > 1000
    assert np.var(sliding[:, 1]) == pytest.approx(100.0, rel=0.1)


def test_variance_schedule_and_delay() -> None:
    schedule = PiecewiseVariance((0.0, 1.0), (0.0, 4.0))
    assert schedule(0.5) == 0.0
    assert schedule(1.0) == 4.0
    assert schedule(-1.0) == 0.0
    ref = two_tip_plant()
    delayed = two_tip_plant(delay=3)
    q0 = PlantState.initial(np.array([0.0, 0.0, 0.025]))  # falls onto the table
    ref.reset(q0)
    delayed.reset(q0)
    history = []
    for _ in range(40):
        tau = np.array([0.0, 6.0, -10.0 + G])
        ref.step(tau)
        delayed.step(tau)
        history.append(ref.measured_forces()[:2])
        if len(history) > 3:
            np.testing.assert_array_equal(delayed.measured_forces()[:2], history[-4])
    noisy = two_tip_plant(ForceNoise(schedule=schedule))
    noisy.reset(q0)
    for _ in range(10):
        noisy.step(np.zeros(3))
    assert np.all(noisy.noise_variances()[:2] == 0.0)


def test_encoder_quantisation() -> None:
    enc = JointEncoders(resolution=1e-3, velocity_resolution=None)
    q, v = enc.read(np.array([0.00049, 0.0012, -0.0031]), np.array([0.1234, 0.0, 0.0]))
    np.testing.assert_allclose(q, [0.0, 0.001, -0.003])
    assert v[0] == 0.1234


# ------------------------------------------------------------------------- actuation


def test_torque_limit_viscous_and_coulomb_friction() -> None:
    model = xyz_robot(1.0)
    model.gravity = pin.Motion.Zero()
    plant = PinocchioPlant(
        model,
        geometries=[],
        surfaces=[],
        actuation=Actuation(torque_limits=5.0, viscous=[2.0, 0.0, 0.0], coulomb=[0.0, 1.0, 0.0]),
    )
    plant.reset(PlantState.initial(np.zeros(3)))
    for _ in range(2000):  # 4 s ≫ time constant m / b = 0.5 s
        plant.step(np.array([100.0, 0.5, 3.0]))  # x clipped to 5 N
    v = plant.v
    assert v[0] == pytest.approx(5.0 / 2.0, rel=1e-3)  # terminal velocity F / b
    # Coulomb 1 N > 0.5 N push: creeps at v_c·atanh(0.5) only (smooth tanh model)
    assert v[1] == pytest.approx(0.01 * np.arctanh(0.5), rel=1e-2)
    assert v[2] == pytest.approx(3.0 * 4.0, rel=1e-3)  # no friction on z


# ------------------------------------------------------------------------- mismatch, resume


def test_torque_noise_statistics() -> None:
    model = ActuationModel(Actuation(torque_noise_std=[0.0, 0.5, 2.0]), 3, np.full(3, np.inf))
    rng = np.random.default_rng(0)
    samples = np.array([model.applied(np.array([1.0, 2.0, 3.0]), rng) for _ in range(4000)])
    np.testing.assert_allclose(samples.mean(axis=0), [1.0, 2.0, 3.0], atol=0.1)
    np.testing.assert_allclose(samples.std(axis=0), [0.0, 0.5, 2.0], rtol=0.05)


def test_mass_mismatch_and_stiffness_scaling() -> None:
    heavy = scale_masses(free_ball(1.0), 2.0)
    assert heavy.inertias[1].mass == pytest.approx(2.0)
    assert free_ball(1.0).inertias[1].mass == pytest.approx(1.0)
    stiff = table(stiffness=6000.0).scaled(stiffness=3.0)
    assert stiff.stiffness == pytest.approx(18000.0)
    assert stiff.k_tangential == 18000.0
    plant = PinocchioPlant(
        heavy, geometries=[Sphere("ball", "ball", [0, 0, 0], 0.05)], surfaces=[stiff]
    )
    plant.reset(ball_at(0.05))
    for _ in range(1000):
        plant.step(np.zeros(0))
    assert 0.05 - plant.q[2] == pytest.approx(2.0 * G / 18000.0, rel=0.01)


def noisy_plant(seed: int) -> PinocchioPlant:
    return two_tip_plant(
        ForceNoise(variance=0.6, sliding_variance=100.0),
        delay=2,
        seed=seed,
        actuation=Actuation(torque_noise_std=0.5, viscous=0.5, coulomb=0.2),
    )


def drive(plant: PinocchioPlant, ticks: range) -> list[np.ndarray]:
    out = []
    for k in ticks:
        r = plant.step(np.array([6.0 * np.sin(k / 20.0), 6.0, -10.0 + G]))
        out.append(np.concatenate([r.q, r.v, plant.measured_forces()]))
    return out


def test_deterministic_and_resumes_bit_for_bit() -> None:
    start = PlantState.initial(np.array([0.0, 0.0, 0.0195]))
    a, b = noisy_plant(7), noisy_plant(7)
    a.reset(start)
    b.reset(start)
    ra = drive(a, range(200))
    np.testing.assert_array_equal(ra, drive(b, range(200)))
    c = noisy_plant(8)
    c.reset(start)
    assert not np.array_equal(ra, drive(c, range(200)))
    # save mid-run, continue, restore into a different plant object, replay
    a.reset(start)
    drive(a, range(100))
    saved = a.save_state()
    tail = drive(a, range(100, 200))
    d = noisy_plant(123)  # the seed is irrelevant once an rng state is restored
    d.reset(saved)
    np.testing.assert_array_equal(tail, drive(d, range(100, 200)))
    np.testing.assert_array_equal(tail, ra[100:])
    assert saved.tick == 100
    assert saved.t == pytest.approx(0.2)


# ------------------------------------------------------------------------- protocol, errors


def test_protocol_and_input_errors() -> None:
    plant = ball_plant()
    assert isinstance(plant, Plant)
    assert plant.control_period == pytest.approx(0.002)
    assert plant.n_substeps == 10
    with pytest.raises(InvalidState):
        plant.step(np.zeros(1))
    with pytest.raises(InvalidState):
        plant.reset(PlantState.initial(np.zeros(3)))
    with pytest.raises(ConfigError):
        ball_plant(physics_rate=1234.0)
    with pytest.raises(ConfigError):
        Plane(name="p", point=[0, 0, 0], normal=[0, 0, 0], stiffness=1.0)
    with pytest.raises(ConfigError):
        Plane(name="p", point=[0, 0, 0], normal=[0, 0, 1], stiffness=-1.0)
    with pytest.raises(FrameNotFound):
        PinocchioPlant(free_ball(), geometries=[Sphere("s", "nope", [0, 0, 0], 0.1)], surfaces=[])
    with pytest.raises(ConfigError):
        PinocchioPlant(
            free_ball(),
            geometries=[Sphere("s", "ball", [0, 0, 0], 0.1)],
            surfaces=[table()],
            channels=[ForceChannel("c", "s", "table", "missing_sensor")],
        )


def test_unstable_simulation_is_reported() -> None:
    # k = 1e9 N/m on a 1 kg ball at 5 kHz: ω h = 6.3 > 2
    plant = ball_plant(1.0, table(stiffness=1e9, damping=0.0), max_velocity=50.0)
    plant.reset(ball_at(0.049))
    with pytest.raises(UnstableSimulation):
        plant.step(np.zeros(0))


# ------------------------------------------------------------------------- bounded planes


def test_clip_to_rectangle_matches_sampling() -> None:
    rng = np.random.default_rng(3)
    s = np.linspace(0.0, 1.0, 20001)
    for _ in range(200):
        ua, wa, ub, wb = rng.uniform(-2, 2, 4)
        inside = (np.abs(ua + s * (ub - ua)) <= 1.0) & (np.abs(wa + s * (wb - wa)) <= 0.5)
        clip = clip_to_rectangle(ua, wa, ub, wb, 1.0, 0.5)
        if not inside.any():
            assert clip is None or clip[1] - clip[0] < 1e-3
        else:
            assert clip is not None
            assert clip[0] == pytest.approx(s[inside][0], abs=1e-4)
            assert clip[1] == pytest.approx(s[inside][-1], abs=1e-4)


def test_sphere_falls_off_the_edge_of_a_bounded_plane() -> None:
    board = Plane(
        name="table", point=[0, 0, 0], normal=[0, 0, 1], stiffness=18000.0, damping=30.0,
        size=(0.2, 0.2), bounded=True,
    )  # fmt: skip
    plant = xyz_plant(surfaces=[board])
    plant.reset(PlantState.initial(np.array([0.0, 0.0, 0.0195])))
    for _ in range(250):
        plant.step(np.array([0.0, 0.0, 0.0]))
    assert plant.q[2] == pytest.approx(0.02 - G / 18000.0, rel=1e-3)  # held by the patch
    plant.reset(PlantState.initial(np.array([0.11, 0.0, 0.0195])))  # centre beyond the edge
    for _ in range(50):
        plant.step(np.zeros(3))
    assert plant.q[2] < 0.0  # nothing holds it: falls through the edge
    assert not plant.true_contact_forces()


def test_bounded_strip_localises_a_line_contact() -> None:
    """A capsule lying across a narrow strip touches it only over the strip, wherever it slides."""
    strip = Plane(
        name="floor", point=[0.05, 0, 0], normal=[0, 0, 1], stiffness=18000.0, damping=60.0,
        friction=0.0, size=(0.04, 1.0), bounded=True, axis_u=[1, 0, 0],
    )  # fmt: skip
    cap = Capsule("bar", "tip", [-0.15, 0.0, 0.0], [0.15, 0.0, 0.0], 0.02)
    plant = PinocchioPlant(xyz_robot(1.0), geometries=[cap], surfaces=[strip])
    plant.reset(PlantState.initial(np.array([0.0, 0.0, 0.0195])))
    estimator = CapsulePlaneEstimator(cap, strip)
    data = plant.model.createData()
    xs = []
    for k in range(500):  # slide the bar along its axis by ±8 cm
        x_ref = 0.08 * np.sin(2 * np.pi * k / 500)
        plant.step(np.array([200.0 * (x_ref - plant.q[0]) - 30.0 * plant.v[0], 0.0, 0.0]))
        (c,) = plant.true_contact_forces()
        assert abs(c.point[0] - 0.05) <= 0.02 + 1e-9  # on the strip
        pin.framesForwardKinematics(plant.model, data, plant.q)
        est = estimator.estimate(data.oMf[plant.model.getFrameId("tip")])
        np.testing.assert_allclose(est.point_world, c.point, atol=1e-9)
        xs.append(est.point_frame[0])
    assert np.ptp(xs) > 0.12  # the point moved along the bar (frame coordinates)


def test_fast_contact_loop_matches_reference_functions() -> None:
    """The plant's inlined contact geometry equals the reference functions of wbc.geometry."""
    cap = Capsule("bar", "tip", [-0.15, 0.01, 0.0], [0.12, -0.02, 0.01], 0.02)
    ball = Sphere("ball", "tip", [0.0, 0.03, -0.01], 0.025)
    planes = [
        Plane(name="tilted", point=[0, 0, 0], normal=[0.1, 0.05, 1.0], stiffness=1e4),
        Plane(
            name="strip", point=[0.03, 0.0, 0.002], normal=[0, 0.02, 1], stiffness=1e4,
            size=(0.05, 0.3), bounded=True, axis_u=[1, 0.2, 0],
        ),
    ]  # fmt: skip
    plant = PinocchioPlant(xyz_robot(1.0), geometries=[cap, ball], surfaces=planes)
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(200):
        q = np.array([*rng.uniform(-0.1, 0.1, 2), rng.uniform(0.0, 0.03)])
        plant.reset(PlantState.initial(q))
        forces = {(c.geometry, c.surface): c for c in plant.true_contact_forces()}
        for surf in planes:
            a, b = q + cap.p0, q + cap.p1
            d, _, p, _ = capsule_plane(a, b, cap.radius, surf, plant.line_contact_band)
            if np.isfinite(d):
                np.testing.assert_allclose(plant.contact_point("bar", surf.name), p, atol=1e-12)
            if d < 0:  # one gap formula (wbc.geometry.plane_gap): the same bits
                assert forces["bar", surf.name].penetration == -d
                checked += 1
            else:
                assert ("bar", surf.name) not in forces
            d, _, p = sphere_plane(q + ball.center, ball.radius, surf)
            np.testing.assert_allclose(plant.contact_point("ball", surf.name), p, atol=1e-12)
            assert (("ball", surf.name) in forces) == (d < 0)
            if d < 0:
                assert forces["ball", surf.name].penetration == -d
    assert checked > 50


def test_capsule_rests_on_a_box_at_its_deepest_point() -> None:
    box = Box(
        name="block",
        T_world_box=pin.SE3(np.eye(3), np.array([0.0, 0.0, -0.1])),  # top face at z = 0
        half_extents=[0.3, 0.3, 0.1],
        stiffness=10000.0,
        damping=40.0,
    )
    cap = Capsule("bar", "tip", [-0.15, 0.0, 0.0075], [0.15, 0.0, -0.0075], 0.02)  # tilted 2.9°
    plant = PinocchioPlant(xyz_robot(1.0), geometries=[cap], surfaces=[box])
    plant.reset(PlantState.initial(np.array([0.0, 0.0, 0.0281])))
    for _ in range(500):
        plant.step(np.zeros(3))
    (c,) = plant.true_contact_forces()
    assert c.penetration == pytest.approx(G / 10000.0, rel=0.01)
    np.testing.assert_allclose(c.point[:2], [0.15, 0.0], atol=1e-4)  # the lower end
    np.testing.assert_allclose(c.normal, [0.0, 0.0, 1.0], atol=1e-12)


def test_capsule_box_finds_the_deepest_axis_point() -> None:
    rng = np.random.default_rng(5)
    box = Box(
        name="b",
        T_world_box=pin.SE3(pin.utils.rpyToMatrix(0.3, -0.2, 0.7), np.array([0.1, -0.2, 0.05])),
        half_extents=[0.2, 0.1, 0.05],
        stiffness=1.0,
    )
    s = np.linspace(0.0, 1.0, 4001)
    for _ in range(100):
        a, b = rng.uniform(-0.4, 0.4, 3), rng.uniform(-0.4, 0.4, 3)
        d, n, _, _ = capsule_box(a, b, 0.02, box)
        pts = (a + s[:, None] * (b - a) - box.p_world_box) @ box.R_world_box  # box coordinates
        excess = np.abs(pts) - box.half_extents
        outside = np.linalg.norm(np.maximum(excess, 0.0), axis=1)
        dense = np.min(np.where(outside > 0.0, outside, excess.max(axis=1)))
        step = np.linalg.norm(b - a) / 4000  # the sampling misses kinks by ≤ one step
        assert dense - 0.02 - step <= d <= dense - 0.02 + 1e-9
        assert np.linalg.norm(n) == pytest.approx(1.0)


def test_sphere_estimator_matches_plant_contact_point() -> None:
    plant = two_tip_plant()
    plant.reset(PlantState.initial(np.array([0.01, -0.02, 0.0195])))
    data = plant.model.createData()
    pin.framesForwardKinematics(plant.model, data, plant.q)
    T = data.oMf[plant.model.getFrameId("tip")]
    for g, s in plant.pairs:
        est = SpherePlaneEstimator(plant.geometries[g], plant.surfaces[s]).estimate(T)
        np.testing.assert_allclose(est.point_world, plant.contact_point(g, s), atol=1e-12)
        np.testing.assert_allclose(T.act(est.point_frame), est.point_world, atol=1e-12)


def test_patch_axes_are_the_friction_basis_turned_a_quarter() -> None:
    """surfaces.tangent_axes is (u, w); contacts.tangent_basis is (w, −u) (surfaces docstring)."""
    from wbc.contacts import tangent_basis
    from wbc.plant.surfaces import tangent_axes

    rng = np.random.default_rng(3)
    for n in [np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]), *rng.normal(size=(20, 3))]:
        n = n / np.linalg.norm(n)
        u, w = tangent_axes(n)
        t1, t2 = tangent_basis(n)
        np.testing.assert_allclose(t1, w, atol=1e-15)
        np.testing.assert_allclose(t2, -u, atol=1e-15)
