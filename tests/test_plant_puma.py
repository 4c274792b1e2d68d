"""Plant tests on the PUMA560 of the paper.

Contact forces as energy gradients, a gravity-compensated press against the table, and the link-3
contact estimator while the link slides.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from wbc import robots
from wbc.estimation import CapsulePlaneEstimator
from wbc.plant import (
    EnvironmentForceSensor,
    ForceChannel,
    ForceNoise,
    JointEncoders,
    PinocchioPlant,
    Plane,
    PlantState,
    WristForceSensor,
    from_robot_info,
)

TOOLS = ("table_tip", "board_tip")


@pytest.fixture(scope="module")
def robot():
    return robots.load("puma560")


def surfaces(robot, scale: float = 3.0, friction: float = 0.3, damping: float = 30.0):
    """The three_contacts surfaces, `scale` × stiffer than the paper's k̂_s (docs/design.md §13)."""
    exp = robot.info.experiments["three_contacts"]
    return [
        Plane(
            name=s["name"],
            point=s["point"],
            normal=s["normal"],
            stiffness=scale * s["stiffness_paper"],
            damping=damping,
            friction=friction,
        )
        for s in exp["surfaces"]
    ]


def puma_plant(robot, pairs, surfs, noise: ForceNoise | None = None, **kw) -> PinocchioPlant:
    geoms = [from_robot_info(dict(g)) for g in robot.info.contact_geometry]
    noise = noise or ForceNoise()
    channels = [
        ForceChannel(s, g, s, "wrist" if g in TOOLS else "env", noise=noise) for g, s in pairs
    ]
    sensors = [WristForceSensor("wrist", TOOLS), EnvironmentForceSensor("env", "link3_surface")]
    return PinocchioPlant.from_robot(
        robot, geometries=geoms, surfaces=surfs, pairs=pairs, channels=channels, sensors=sensors,
        **kw,
    )  # fmt: skip


def three_pairs(robot):
    return [
        (c["geometry"], c["surface"]) for c in robot.info.experiments["three_contacts"]["contacts"]
    ]


def test_contact_generalized_force_is_minus_energy_gradient(robot) -> None:
    """τ_ext = −∂U/∂q for the conservative part (no damping, no friction), by central FD."""
    surfs = [
        dataclasses.replace(s, point=s.point + 1e-3 * s.normal)  # 1 mm into the robot
        for s in surfaces(robot, friction=0.0, damping=0.0)
    ]
    plant = puma_plant(robot, three_pairs(robot), surfs)
    q0 = robot.pose("three_contacts")
    plant.reset(PlantState.initial(q0))
    assert len(plant.true_contact_forces()) == 3
    tau = plant.contact_generalized_force()

    def energy(q: np.ndarray) -> float:
        plant.reset(PlantState.initial(q))
        U = plant.mechanical_energy(synchronized=False)  # v = 0: the spring energy only
        return U - pin.computePotentialEnergy(plant.model, plant.data, q)

    eps = 1e-7
    grad = np.zeros(6)
    for i in range(6):
        dq = np.zeros(6)
        dq[i] = eps
        grad[i] = (energy(pin.integrate(plant.model, q0, dq)) - energy(q0 - dq)) / (2 * eps)
    np.testing.assert_allclose(tau, -grad, rtol=1e-5, atol=1e-6 * np.abs(tau).max())
    assert np.abs(tau).max() > 1.0  # a real load, 6–18 N per contact


def test_puma_gravity_compensated_press_measures_commanded_force(robot) -> None:
    """τ = g(q) + J_cᵀ f_cmd − K_d q̇ against the table: measured ≈ commanded, within noise."""
    pairs = [("table_tip", "table")]
    noise = ForceNoise(variance=0.6)
    plant = puma_plant(robot, pairs, surfaces(robot), noise=noise, seed=4)
    ctrl = robot.copy()  # the controller's own model
    q0 = robot.pose("three_contacts")
    reading = plant.reset(PlantState.initial(q0))
    tip = ctrl.frame_id("table_tip")
    n = np.array([0.0, 0.0, 1.0])
    Kd = 10.0 * np.ones(6)  # joint damping settles the free (null-space) motion in ≈ 0.4 s
    samples = []
    for k in range(1000):  # 2 s
        kin = ctrl.kinematics(reading.q, reading.v)
        J_c = n @ kin.point_jacobian(tip, np.zeros(3))  # row nᵀJ_p at the tip centre
        f_cmd = -10.0 if k < 500 else -15.0
        tau = kin.g + J_c * f_cmd - Kd * reading.v
        reading = plant.step(tau)
        if 300 <= k < 500 or k >= 800:
            samples.append((f_cmd, plant.measured_forces()[0], plant.true_channel_forces()[0]))
    samples = np.array(samples)
    for f_cmd in (-10.0, -15.0):
        sel = samples[samples[:, 0] == f_cmd]
        err = sel[:, 1] - f_cmd
        sigma = np.sqrt(0.6)
        assert abs(err.mean()) < 4 * sigma / np.sqrt(len(sel))  # unbiased
        assert np.std(err) == pytest.approx(sigma, rel=0.25)  # only the sensor noise
        np.testing.assert_allclose(sel[:, 2], f_cmd, atol=0.02)  # true force settled


def test_link3_estimate_follows_true_contact_while_sliding(robot) -> None:
    """The link-3 estimate follows the plant's contact point within 1 mm while sliding.

    The estimate uses the controller's own kinematics on the (quantised) encoder readings and
    the known surface, as on the paper's PUMA (§4.2).
    """
    pairs = three_pairs(robot)
    plant = puma_plant(
        robot, pairs, surfaces(robot), mass_scale=1.1, encoders=JointEncoders(resolution=1e-5)
    )  # mismatched masses, quantised encoders (the estimate uses the readings)
    ctrl = robot.copy()
    capsule = next(
        from_robot_info(dict(g)) for g in robot.info.contact_geometry if g["name"] == "forearm"
    )
    plane = next(s for s in surfaces(robot, scale=1.0) if s.name == "link3_surface")
    estimator = CapsulePlaneEstimator(capsule, plane, band=plant.line_contact_band)
    link3 = ctrl.frame_id(capsule.frame)
    q0 = robot.pose("three_contacts")
    reading = plant.reset(PlantState.initial(q0))
    # press all three contacts (−8 N each) with damping; swing joint 1 so the forearm slides
    frames = {"forearm": None, "table_tip": ctrl.frame_id("table_tip"),
              "board_tip": ctrl.frame_id("board_tip")}  # fmt: skip
    normals = {s.name: s.normal for s in surfaces(robot)}
    errors, points = [], []
    for k in range(750):  # 1.5 s
        kin = ctrl.kinematics(reading.q, reading.v)
        est = estimator.estimate_from_kinematics(kin, link3)
        tau = kin.g - 3.0 * reading.v
        for g, s in pairs:
            if g == "forearm":
                J = kin.point_jacobian(link3, est.point_frame)
            else:
                J = kin.point_jacobian(frames[g], np.zeros(3))
            tau = tau + (normals[s] @ J) * -8.0
        q1_ref = q0[0] + 0.05 * np.sin(2 * np.pi * 1.0 * k * 0.002)
        tau[0] += 400.0 * (q1_ref - reading.q[0]) - 40.0 * reading.v[0]
        reading = plant.step(tau)
        kin = ctrl.kinematics(reading.q, reading.v)
        est = estimator.estimate_from_kinematics(kin, link3)
        true_point = plant.contact_point("forearm", "link3_surface")
        errors.append(np.linalg.norm(est.point_world - true_point))
        points.append(true_point)
    in_contact = {(c.geometry, c.surface) for c in plant.true_contact_forces()}
    assert ("forearm", "link3_surface") in in_contact
    travel = np.ptp(np.array(points), axis=0)
    assert np.linalg.norm(travel) > 0.01  # it really slid (cm)
    assert max(errors) < 1e-3
