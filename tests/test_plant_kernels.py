"""The bundled plant's compiled substep and sensors (wbc.plant.kernels) against its Python path.

The compiled path evaluates the same contact law with the same operations in the same order, so
a contact evaluation at a given state agrees to the last bits of the sums whose order differs
(the link twists J⁰ v and the products J⁰ᵀ w: sequential here, BLAS in the Python path): a few
ulps, checked to 1e-12 relative. Its forward dynamics is the one ABA computes, q̈ = M⁻¹ (τ − b),
by a Cholesky factorisation of pinocchio's CRBA M with its non-linear effects b (one ABA call
through the bindings costs more than the CRBA, the RNEA and the kernel together); after whole
control periods the states differ by the rounding of that solve, ≈ 1e-15 relative per substep,
checked to 1e-9 over the short runs here.
The generator's stream is the same: after the same ticks its state is identical.
"""

from __future__ import annotations

import copy
from collections.abc import Iterator

import numpy as np
import pinocchio as pin
import pytest
from plant_models import free_ball, xyz_robot

from wbc import kernels, robots
from wbc.plant import (
    Actuation,
    Box,
    Capsule,
    EnvironmentForceSensor,
    FaultSchedule,
    ForceChannel,
    ForceNoise,
    PiecewiseVariance,
    PinocchioPlant,
    Plane,
    PlantState,
    Sphere,
    SurfaceMoved,
    SurfaceRemoved,
    WristForceSensor,
    expand_robot_info,
    from_robot_info,
)

pytestmark = pytest.mark.skipif(not kernels.compiled(), reason="compiled kernels switched off")


@pytest.fixture
def restore_compiled() -> Iterator[None]:
    was = kernels.compiled()
    yield
    kernels.set_compiled(was)


def _puma(**kw) -> PinocchioPlant:
    """The PUMA560's three contacts (forearm capsule, two tool tips) with both sensor kinds."""
    robot = robots.load("puma560", visuals=False)
    exp = robot.info.experiments["three_contacts"]
    surfaces = [
        Plane(
            name=s["name"], point=s["point"], normal=s["normal"],
            stiffness=3.0 * s["stiffness_paper"], damping=30.0, friction=0.3,
            static_friction=0.4,
        )
        for s in exp["surfaces"]
    ]  # fmt: skip
    pairs = [(c["geometry"], c["surface"]) for c in exp["contacts"]]
    tools = ("table_tip", "board_tip")
    noise = ForceNoise(variance=0.6, sliding_variance=100.0, sliding_speed_ref=0.01)
    scheduled = ForceNoise(
        variance=0.0, schedule=PiecewiseVariance((0.0, 0.05), (0.5, 2.0)), sliding_variance=50.0
    )
    channels = [
        ForceChannel(s, g, s, "wrist" if g in tools else "env", noise=noise, bias=0.1 * i)
        for i, (g, s) in enumerate(pairs)
    ]
    channels[0] = ForceChannel(channels[0].name, *pairs[0], "env", noise=scheduled, delay=2)
    link6 = robot.model.frames[robot.frame_id("table_tip")].name
    sensors = [
        WristForceSensor("wrist", tools, frame=link6, noise=noise),
        EnvironmentForceSensor("env", "link3_surface", point=np.array([0.3, 0.1, 0.2])),
    ]
    plant = PinocchioPlant.from_robot(
        robot,
        geometries=[from_robot_info(dict(g)) for g in robot.info.contact_geometry],
        surfaces=surfaces, pairs=pairs, channels=channels, sensors=sensors, seed=3,
        actuation=Actuation(viscous=0.3, coulomb=0.2, torque_noise_std=0.05), **kw,
    )  # fmt: skip
    plant.reset(PlantState.initial(robot.pose("three_contacts")))
    return plant


def _talos() -> PinocchioPlant:
    """TALOS on its sole corners, the right hand on the wall patch, the forearm on the table."""
    robot = robots.load("talos", visuals=False)
    exp = robot.info.experiments["forearm_and_hand"]
    geoms = {g["name"]: g for g in robot.info.contact_geometry}
    surfaces = [
        Plane(
            name=s["name"], point=s["point"], normal=s["normal"], size=tuple(s["size"]),
            bounded=s["bounded"], stiffness=2e5, damping=2000.0, friction=0.8,
        )
        for s in exp["surfaces"]
    ]  # fmt: skip
    feet = [g for g in robot.info.contact_geometry if g["shape"] == "sole"]
    feet = [p for g in feet for p in expand_robot_info(dict(g))]
    hand = expand_robot_info(dict(geoms["right_hand"]))[0]
    forearm = expand_robot_info(dict(geoms["left_forearm"]))[0]
    pairs = [(f.name, "floor") for f in feet] + [("right_hand", "wall"), ("left_forearm", "table")]
    plant = PinocchioPlant.from_robot(
        robot, geometries=[*feet, hand, forearm], surfaces=surfaces, pairs=pairs
    )
    q0 = robot.pose("forearm_and_hand")
    q0[2] -= sum(i.mass for i in plant.model.inertias) * 9.81 / (8 * 2e5)
    plant.reset(PlantState.initial(q0))
    return plant


def _boxes() -> PinocchioPlant:
    """The XYZ robot's tip sphere and a capsule on a tilted box, and a bounded patch."""
    box = Box(
        name="box", T_world_box=pin.SE3(pin.rpy.rpyToMatrix(0.1, -0.2, 0.3), np.zeros(3)),
        half_extents=np.array([0.3, 0.2, 0.05]), stiffness=9000.0, damping=20.0, friction=0.5,
    )  # fmt: skip
    patch = Plane(
        name="patch", point=[0.03, 0.0, 0.048], normal=[0.1, 0.0, 1.0], size=(0.1, 0.08),
        bounded=True, stiffness=5000.0, damping=10.0, friction=0.3,
    )  # fmt: skip
    geometries = [
        Sphere("tip", "tip", [0, 0, 0], 0.02),
        Capsule("rod", "tip", [-0.05, 0.0, 0.0], [0.05, 0.02, 0.01], 0.01),
    ]
    plant = PinocchioPlant(xyz_robot(1.0), geometries=geometries, surfaces=[box, patch])
    plant.reset(PlantState.initial(np.array([0.0, 0.0, 0.062])))
    return plant


PLANTS = {"puma": _puma, "talos": _talos, "boxes": _boxes}


def _random_state(plant: PinocchioPlant, rng: np.random.Generator):
    q = pin.integrate(plant.model, plant.q, rng.normal(scale=0.003, size=plant.model.nv))
    v = rng.normal(scale=0.2, size=plant.model.nv)
    ev = plant._eval
    anchors = [
        None if rng.random() < 0.3 else tuple(np.add(p, rng.normal(scale=2e-4, size=3)))
        for p in ev.points_l
    ]
    return q, v, anchors


@pytest.mark.parametrize("name", list(PLANTS))
def test_contact_evaluation_matches_the_python_path(name: str) -> None:
    plant = PLANTS[name]()
    assert plant._compiled_off is None
    rng = np.random.default_rng(11)
    touching = np.zeros(len(plant.pairs))
    for _ in range(40):
        q, v, anchors = _random_state(plant, rng)
        a = plant._evaluate(q, v, anchors)
        b = plant._evaluate_compiled(q, v, anchors)
        assert a.in_contact == b.in_contact
        assert a.sticking == b.sticking
        touching += a.in_contact
        scale = max(1.0, float(np.abs(a.forces).max()))
        np.testing.assert_allclose(b.forces, a.forces, rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(b.points, a.points, rtol=0, atol=1e-14)
        np.testing.assert_allclose(b.normals, a.normals, rtol=0, atol=1e-15)
        np.testing.assert_allclose(b.pen_l, a.pen_l, rtol=0, atol=1e-15)
        np.testing.assert_allclose(b.speeds, a.speeds, rtol=1e-12, atol=1e-15)
        for x, y in zip(a.anchors, b.anchors, strict=True):
            assert (x is None) == (y is None)
            if x is not None:
                np.testing.assert_allclose(y, x, rtol=0, atol=1e-14)
        tau_scale = max(1.0, float(np.abs(a.tau_ext).max()))
        np.testing.assert_allclose(b.tau_ext, a.tau_ext, rtol=0, atol=1e-12 * tau_scale)
        assert b.spring_energy == pytest.approx(a.spring_energy, rel=1e-12, abs=1e-15)
    assert (touching >= 5).all()  # every pair touches: its law was exercised


@pytest.mark.parametrize("name", list(PLANTS))
def test_the_substep_reads_pinocchio_dynamics(name: str) -> None:
    """The kernel's M and b are pinocchio's (WORLD CRBA, non-linear effects), bit for bit.

    Its joint placements and Jacobians are those of ``computeJointJacobians``.
    """
    plant = PLANTS[name]()
    model, ref = plant.model, plant.model.createData()
    rng = np.random.default_rng(12)
    for _ in range(10):
        q, v, anchors = _random_state(plant, rng)
        plant._evaluate_compiled(q, v, anchors)
        M = pin.crba(model, ref, q, pin.Convention.WORLD)
        M = np.triu(M) + np.triu(M, 1).T
        np.testing.assert_array_equal(plant._w_M, M)
        M_local = pin.crba(model, model.createData(), q)  # the default convention: to rounding
        np.testing.assert_allclose(np.triu(plant._w_M), np.triu(M_local), rtol=0, atol=1e-13)
        np.testing.assert_array_equal(plant._w_b, pin.nonLinearEffects(model, ref, q, v))
        pin.computeJointJacobians(model, ref, q)
        np.testing.assert_array_equal(plant._J_world, ref.J)
        for i in range(model.njoints):
            np.testing.assert_array_equal(plant.data.oMi[i].homogeneous, ref.oMi[i].homogeneous)


def _drive(plant: PinocchioPlant, ticks: int, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(ticks):
        r = plant.step(rng.normal(scale=2.0, size=plant.nu))
        out.append(
            np.concatenate(
                [r.q, r.v, plant.measured_forces(), plant.measured_wrenches().ravel(),
                 plant.noise_variances(), plant.wrench_noise_variances().ravel(),
                 plant.true_sensor_readings(), plant.contact_generalized_force()]
            )
        )  # fmt: skip
    return out


@pytest.mark.parametrize("name", list(PLANTS))
def test_control_periods_match_the_python_path(name: str, restore_compiled: None) -> None:
    runs, states = [], []
    for on in (False, True):
        kernels.set_compiled(on)
        plant = PLANTS[name]()
        runs.append(np.array(_drive(plant, 40)))
        states.append(plant._rng.bit_generator.state)
    reference, compiled = runs
    scale = np.maximum(1.0, np.abs(reference).max(axis=0))
    np.testing.assert_allclose(compiled / scale, reference / scale, rtol=0, atol=1e-9)
    assert states[0] == states[1]  # the same draws from the generator


def test_faults_move_and_remove_surfaces_on_both_paths(restore_compiled: None) -> None:
    faults = FaultSchedule(
        [
            SurfaceMoved("board", time=0.02, displacement=(0.0, 0.004, 0.0), duration=0.03),
            SurfaceRemoved("table", time=0.06),
        ],
        surfaces=["link3_surface", "table", "board"],
        channels=["link3_surface", "table", "board"],
        control_period=0.002,
    )
    runs = []
    for on in (False, True):
        kernels.set_compiled(on)
        plant = _puma(faults=faults)
        runs.append(np.array(_drive(plant, 40)))
    scale = np.maximum(1.0, np.abs(runs[0]).max(axis=0))
    np.testing.assert_allclose(runs[1] / scale, runs[0] / scale, rtol=0, atol=1e-9)


def test_switching_paths_mid_run_and_resuming(restore_compiled: None) -> None:
    """A saved state resumes bit-for-bit on the compiled path; the paths can alternate."""
    kernels.set_compiled(True)
    plant = _puma()
    _drive(plant, 10)
    saved = plant.save_state()
    tail = _drive(plant, 10, seed=1)
    again = _puma()
    again.reset(saved)
    np.testing.assert_array_equal(_drive(again, 10, seed=1), tail)
    # alternate: Python, compiled, Python — the state carries over each time
    plant.reset(saved)
    mixed = []
    for k, on in enumerate((False, True, False, True)):
        kernels.set_compiled(on)
        mixed += _drive(plant, 3, seed=10 + k)
    kernels.set_compiled(False)
    plant.reset(saved)
    reference = []
    for k in range(4):
        reference += _drive(plant, 3, seed=10 + k)
    scale = np.maximum(1.0, np.abs(np.array(reference)).max(axis=0))
    np.testing.assert_allclose(
        np.array(mixed) / scale, np.array(reference) / scale, rtol=0, atol=1e-9
    )


def test_a_copied_plant_reads_its_own_pinocchio_data() -> None:
    plant = _puma()
    _drive(plant, 3)
    twin = copy.deepcopy(plant)
    assert twin._oMi_table is not None
    assert twin._oMi_table.ctypes.data != plant._oMi_table.ctypes.data
    np.testing.assert_array_equal(_drive(twin, 5), _drive(plant, 5))


def test_free_flyer_ball_and_no_contacts(restore_compiled: None) -> None:
    """A free-flying ball (pin.integrate, not additive) and a plant without pairs."""
    for geometries in ([Sphere("ball", "ball", [0, 0, 0], 0.05)], []):
        runs = []
        for on in (False, True):
            kernels.set_compiled(on)
            plant = PinocchioPlant(
                free_ball(), geometries=geometries, surfaces=[Plane(
                    name="table", point=[0, 0, 0], normal=[0, 0, 1], stiffness=18000.0,
                    damping=30.0, friction=0.5,
                )],
            )  # fmt: skip
            q = pin.neutral(plant.model)
            q[2] = 0.049
            plant.reset(PlantState.initial(q, np.array([0.1, 0.0, -0.2, 0.5, 0.0, 1.0])))
            assert plant._additive is False
            out = []
            for _ in range(30):
                r = plant.step(np.zeros(0))
                out.append(np.concatenate([r.q, r.v]))
            runs.append(np.array(out))
        np.testing.assert_allclose(runs[1], runs[0], rtol=0, atol=1e-12)


def test_implicit_damping_stays_on_the_python_path() -> None:
    plant = _boxes()
    assert plant._compiled_off is None
    implicit = PinocchioPlant(
        xyz_robot(1.0), geometries=[Sphere("tip", "tip", [0, 0, 0], 0.02)],
        surfaces=[Plane(name="t", point=[0, 0, 0], normal=[0, 0, 1], stiffness=1e4)],
        implicit_damping=True,
    )  # fmt: skip
    assert implicit._compiled_off is not None
