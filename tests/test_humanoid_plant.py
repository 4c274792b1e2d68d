"""The bundled plant on the humanoids: standing on compliant sole corners at the default 5 kHz.

Each robot stands for 2 s on its eight sole corners (robot.yaml ``sole`` geometry, each corner a
compliant point contact with friction) under a passive controller: a joint PD on the standing
posture plus the gravity torques that the feet can balance (the least-norm corner forces that
cancel gravity on the floating base, mapped to the joints). What is checked is the plant, not a
whole-body controller: no divergence at the default rate, the floor carries the weight, the feet
neither slide nor tilt. Energy: with the floor's damping and friction off and the torques zero, a
robot dropped on the floor keeps its mechanical energy (kinetic with armature, gravity, springs).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from wbc import robots
from wbc.plant import PinocchioPlant, Plane, PlantState, expand_robot_info

#: Floor per sole corner: stiffness [N/m] and damping [N·s/m] (TALOS: 0.7 mm static sinkage).
FLOOR = {"stiffness": 2.0e5, "damping": 2000.0, "friction": 0.8}
#: Joint PD of the passive controller [N·m/rad, N·m·s/rad], per robot. The G1's damping is
#: bounded by the 500 Hz zero-order hold: kd T / I < 1 with its lightest joint inertia (wrist
#: pitch, armature 0.00425 kg·m²), kd < 2.
GAINS = {"talos": (300.0, 20.0), "g1": (100.0, 2.0)}


def _feet(robot):
    return [
        p
        for g in robot.info.contact_geometry
        if g["shape"] == "sole"
        for p in expand_robot_info(dict(g))
    ]


def _floor(**kw: float) -> Plane:
    return Plane(name="floor", point=[0, 0, 0], normal=[0, 0, 1], **(FLOOR | kw))


def _stand(name: str, duration: float = 2.0, *, armature: bool = True):
    """Run the passive stand; return (robot, plant, q0, per-tick total normal force)."""
    robot = robots.load(name, visuals=False)
    if not armature:
        robot.model.armature[:] = 0.0
    feet = _feet(robot)
    plant = PinocchioPlant.from_robot(robot, geometries=feet, surfaces=[_floor()])
    assert plant.n_substeps == 10  # the default rates: 5 kHz physics, 500 Hz control
    mass = sum(i.mass for i in plant.model.inertias)
    q0 = robot.pose("standing")
    q0[2] -= mass * 9.81 / (len(feet) * FLOOR["stiffness"])  # the static sinkage
    reading = plant.reset(PlantState.initial(q0))
    model, data = robot.model, robot.model.createData()
    soles = [robot.frame_id(f) for f in robot.info.extra["frames"]["soles"]]
    kp, kd = GAINS[name]
    fz = []
    for _ in range(round(duration / plant.control_period)):
        q, v = reading.q, reading.v
        g = pin.computeGeneralizedGravity(model, data, q)
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        lwa = pin.LOCAL_WORLD_ALIGNED
        J = np.vstack([pin.getFrameJacobian(model, data, f, lwa) for f in soles])
        w = np.linalg.lstsq(J[:, :6].T, g[:6], rcond=None)[0]  # feet wrenches holding the base
        tau = g[6:] - J[:, 6:].T @ w + kp * (q0[7:] - q[7:]) - kd * v[6:]
        reading = plant.step(tau)
        fz.append(sum(-c.force[2] for c in plant.true_contact_forces()))
    return robot, plant, q0, np.array(fz)


@pytest.fixture(scope="module", params=["talos", "g1"])
def stood(request):
    return _stand(request.param)


def test_stands_two_seconds_without_divergence(stood) -> None:
    _, plant, q0, fz = stood
    mass = sum(i.mass for i in plant.model.inertias)
    assert plant.t == pytest.approx(2.0)
    assert np.all(np.isfinite(plant.q))
    assert len(plant.true_contact_forces()) == 8  # every corner still touches
    np.testing.assert_allclose(fz[250:], mass * 9.81, rtol=0.02)  # after the first 0.5 s
    assert abs(plant.q[2] - q0[2]) < 0.01  # the base neither falls nor rises


def test_feet_neither_slide_nor_tilt(stood) -> None:
    robot, plant, q0, _ = stood
    model = robot.model
    d0, d1 = model.createData(), model.createData()
    pin.framesForwardKinematics(model, d0, q0)
    pin.framesForwardKinematics(model, d1, plant.q)
    for sole in robot.info.extra["frames"]["soles"]:
        f = robot.frame_id(sole)
        slide = np.linalg.norm((d1.oMf[f].translation - d0.oMf[f].translation)[:2])
        tilt = np.linalg.norm(pin.log3(d0.oMf[f].rotation.T @ d1.oMf[f].rotation))
        assert slide < 1e-3, f"{sole} slid {slide * 1e3:.3f} mm"
        assert tilt < 0.01, f"{sole} tilted {tilt:.4f} rad"


@pytest.mark.parametrize("name", ["talos", "g1"])
def test_energy_is_conserved_without_damping(name: str) -> None:
    """τ = 0, frictionless undamped floor, dropped from 5 mm: E drifts < 0.5 % of m g · 5 mm.

    Measured: 2.4 mJ (TALOS) and 1.5 mJ (G1) of 4.4 J and 1.6 J; the staggered velocity's
    energy is 60× worse (0.15 J, 0.06 J).

    Semi-implicit Euler is symplectic on the conservative part, so the energy error oscillates
    (first order in h) instead of drifting; the synchronized velocity makes it second order.
    """
    robot = robots.load(name, visuals=False)
    plant = PinocchioPlant.from_robot(
        robot, geometries=_feet(robot), surfaces=[_floor(damping=0.0, friction=0.0)]
    )
    q0 = robot.pose("standing")
    q0[2] += 0.005
    plant.reset(PlantState.initial(q0))
    e0 = plant.mechanical_energy()
    mass = sum(i.mass for i in plant.model.inertias)
    scale = mass * 9.81 * 0.005
    worst, touching = 0.0, 0
    for _ in range(100):  # 0.2 s: the drop, the impacts (elastic: it bounces), the legs folding
        plant.step(np.zeros(plant.nu))
        worst = max(worst, abs(plant.mechanical_energy() - e0))
        touching = max(touching, len(plant.true_contact_forces()))
    assert touching == 8
    assert worst < 0.005 * scale + 1e-3, f"energy error {worst:.3e} J vs scale {scale:.3e} J"


def test_g1_armature_is_what_keeps_it_stable() -> None:
    """The same stand without the G1's rotor inertias diverges (measured: at t ≈ 1.1 s)."""
    from wbc.errors import UnstableSimulation

    with pytest.raises(UnstableSimulation):
        _stand("g1", armature=False)


def _dropped_plant(name: str, **floor: float) -> tuple[PinocchioPlant, np.ndarray]:
    robot = robots.load(name, visuals=False)
    plant = PinocchioPlant.from_robot(robot, geometries=_feet(robot), surfaces=[_floor(**floor)])
    return plant, robot.pose("standing")


def test_damping_matrix_is_minus_the_velocity_gradient_of_the_contact_force() -> None:
    """D = −∂τ_ext/∂v, by central differences of the plant's own contact evaluation."""
    plant, q = _dropped_plant("talos", stiffness=2e5, damping=3000.0, friction=0.8)
    q = q.copy()
    q[2] -= 0.002  # 2 mm into the floor: every corner presses
    rng = np.random.default_rng(1)
    v = 1e-3 * rng.normal(size=plant.model.nv)
    plant.reset(PlantState.initial(q, v))
    anchors = [tuple(p) for p in plant._eval.points_l]  # anchored where they are: sticking
    ev = plant._evaluate(q, v, anchors)
    assert all(ev.in_contact)
    assert all(ev.sticking)
    D = plant.damping_matrix(ev)
    eps = 1e-6
    grad = np.zeros((plant.model.nv, plant.model.nv))
    for i in range(plant.model.nv):
        dv = np.zeros(plant.model.nv)
        dv[i] = eps
        hi = plant._evaluate(q, v + dv, anchors).tau_ext
        lo = plant._evaluate(q, v - dv, anchors).tau_ext
        grad[:, i] = (hi - lo) / (2 * eps)
    np.testing.assert_allclose(D, -grad, atol=1e-6 * np.abs(D).max())
    np.testing.assert_allclose(D, D.T, atol=1e-9 * np.abs(D).max())  # a damper is symmetric


def test_implicit_damping_without_damping_is_the_explicit_step() -> None:
    """With c = 0 the implicit scheme solves M Δv = h (τ − b): ABA's step to rounding."""
    runs = []
    for implicit in (False, True):
        plant, q0 = _dropped_plant("g1", damping=0.0, friction=0.0)
        plant.implicit_damping = implicit
        plant.reset(PlantState.initial(q0 + np.r_[0, 0, 0.002, np.zeros(len(q0) - 3)]))
        for _ in range(50):
            plant.step(np.zeros(plant.nu))
        runs.append(plant.q)
    np.testing.assert_allclose(runs[0], runs[1], atol=1e-9)


def test_implicit_damping_holds_a_heavily_damped_floor() -> None:
    """A floor damping of 5000 N·s/m per corner bounces the G1 explicitly, not implicitly."""
    slides = {}
    for implicit in (False, True):
        robot = robots.load("g1", visuals=False)
        plant = PinocchioPlant.from_robot(
            robot, geometries=_feet(robot), surfaces=[_floor(damping=5000.0)],
            implicit_damping=implicit,
        )  # fmt: skip
        q0 = robot.pose("standing")
        reading = plant.reset(PlantState.initial(q0))
        model, data = robot.model, robot.model.createData()
        soles = [robot.frame_id(f) for f in robot.info.extra["frames"]["soles"]]
        for _ in range(150):
            q, v = reading.q, reading.v
            g = pin.computeGeneralizedGravity(model, data, q)
            pin.computeJointJacobians(model, data, q)
            pin.updateFramePlacements(model, data)
            J = np.vstack(
                [pin.getFrameJacobian(model, data, f, pin.LOCAL_WORLD_ALIGNED) for f in soles]
            )
            w = np.linalg.lstsq(J[:, :6].T, g[:6], rcond=None)[0]
            reading = plant.step(g[6:] - J[:, 6:].T @ w + 100.0 * (q0[7:] - q[7:]) - 2.0 * v[6:])
        d0, d1 = model.createData(), model.createData()
        pin.framesForwardKinematics(model, d0, q0)
        pin.framesForwardKinematics(model, d1, plant.q)
        slides[implicit] = max(
            np.linalg.norm((d1.oMf[f].translation - d0.oMf[f].translation)[:2]) for f in soles
        )
    print(f"feet slide in 0.3 s: explicit {slides[False] * 1e3:.1f} mm, implicit "
          f"{slides[True] * 1e3:.4f} mm")  # fmt: skip
    assert slides[False] > 5e-3
    assert slides[True] < 1e-4


def test_hand_on_wall_and_forearm_on_table_carry_the_pushed_force() -> None:
    """TALOS in ``forearm_and_hand``: pushing with Jᵀ F, the plant's wall and table react with F.

    The right hand's sphere against the wall patch and the left forearm's capsule against the
    table patch (robot.yaml geometry and surfaces) are pushed by the joint torques Jᵀ F of a
    40 N (hand, into the wall) and a 30 N (forearm, down) force on top of the passive stand; after
    1 s each surface carries most of it along its normal (f_c = nᵀF, pressing < 0), and the
    contact forces balance gravity and each other (linear momentum of a robot at rest).
    """
    from wbc.plant import expand_robot_info as expand

    robot = robots.load("talos", visuals=False)
    exp = robot.info.experiments["forearm_and_hand"]
    geoms = {g["name"]: g for g in robot.info.contact_geometry}
    surfaces = {
        s["name"]: Plane(
            name=s["name"], point=s["point"], normal=s["normal"], size=tuple(s["size"]),
            bounded=s["bounded"], stiffness=2e5,
            damping=2000.0, friction=0.8,
        )
        for s in exp["surfaces"]
    }  # fmt: skip
    feet = _feet(robot)
    hand = expand(dict(geoms["right_hand"]))[0]
    forearm = expand(dict(geoms["left_forearm"]))[0]
    pairs = [(f.name, "floor") for f in feet] + [("right_hand", "wall"), ("left_forearm", "table")]
    plant = PinocchioPlant.from_robot(
        robot, geometries=[*feet, hand, forearm], surfaces=list(surfaces.values()), pairs=pairs
    )
    mass = sum(i.mass for i in plant.model.inertias)
    q0 = robot.pose("forearm_and_hand")
    q0[2] -= mass * 9.81 / (8 * 2e5)
    reading = plant.reset(PlantState.initial(q0))
    model, data = robot.model, robot.model.createData()
    soles = [robot.frame_id(f) for f in robot.info.extra["frames"]["soles"]]
    push = {  # world force the robot exerts on each surface [N]
        ("right_hand", "gripper_right_base_link"): np.array([40.0, 0.0, 0.0]),
        ("left_forearm", "arm_left_5_link"): np.array([0.0, 0.0, -30.0]),
    }
    lwa = pin.LOCAL_WORLD_ALIGNED
    net = []  # the environment's total force on the robot, per tick [N]
    pushed = []  # the normal force of the wall and of the table, per tick [N]
    for _ in range(500):
        q, v = reading.q, reading.v
        g = pin.computeGeneralizedGravity(model, data, q)
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        J = np.vstack([pin.getFrameJacobian(model, data, f, lwa) for f in soles])
        tau_push = np.zeros(model.nv)
        for (name, frame), F in push.items():
            p = plant.contact_point(name, "wall" if "hand" in name else "table")
            fid = robot.frame_id(frame)
            J_f = pin.getFrameJacobian(model, data, fid, lwa)
            r = p - data.oMf[fid].translation
            J_p = J_f[:3] - pin.skew(r) @ J_f[3:]
            tau_push += J_p.T @ F  # the robot pushes with F: the joints supply Jᵀ F
        # the feet balance gravity and the reaction of the pushes (−F on the robot)
        w = np.linalg.lstsq(J[:, :6].T, g[:6] + tau_push[:6], rcond=None)[0]
        tau = g[6:] + tau_push[6:] - J[:, 6:].T @ w + 300.0 * (q0[7:] - q[7:]) - 20.0 * v[6:]
        reading = plant.step(tau)
        contacts = plant.true_contact_forces()
        net.append(-sum(c.force for c in contacts))
        by_pair = {(c.geometry, c.surface): c.normal @ c.force for c in contacts}
        pushed.append(
            [by_pair.get(k, 0.0) for k in (("right_hand", "wall"), ("left_forearm", "table"))]
        )
    forces = {(c.geometry, c.surface): c for c in plant.true_contact_forces()}
    # the joint PD holding the posture takes a share of each push; the stand sways (the table's
    # force by ≈ 7 N std from tick to tick), so the mean over the last 0.2 s is what is checked
    wall_fn, table_fn = np.mean(pushed[-100:], axis=0)
    assert wall_fn == pytest.approx(-40.0, rel=0.2)
    assert table_fn == pytest.approx(-30.0, rel=0.2)
    assert sum(1 for k in forces if k[1] == "floor") == 8
    # linear momentum: over the last 0.5 s the environment's forces on the robot carry its weight
    # on average, m (v̇_com) averaging out while the passive stand sways
    print("mean net force on the robot [N]:", np.mean(net[250:], axis=0), "m g", mass * 9.81)
    print("base velocity at the end [m/s]:", plant.v[:3])
    np.testing.assert_allclose(
        np.mean(net[250:], axis=0), [0.0, 0.0, mass * 9.81], atol=0.01 * mass * 9.81
    )
