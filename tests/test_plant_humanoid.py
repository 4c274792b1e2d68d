"""Plant on a floating-base humanoid (Talos): generalised contact forces and standing."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from wbc import robots
from wbc.plant import PinocchioPlant, Plane, PlantState, Sphere


@pytest.fixture(scope="module")
def talos():
    robot = robots.load("talos")
    model, data = robot.model, robot.model.createData()
    q0 = robot.pose("half_sitting").copy()
    pin.framesForwardKinematics(model, data, q0)
    z = min(data.oMf[model.getFrameId(f"{s}_sole_link")].translation[2] for s in ("left", "right"))
    q0[2] -= z
    corners = [(0.1, 0.05), (0.1, -0.05), (-0.1, 0.05), (-0.1, -0.05)]
    feet = [
        Sphere(f"{side}{i}", f"{side}_sole_link", [x, y, 0.005], 0.005)
        for side in ("left", "right")
        for i, (x, y) in enumerate(corners)
    ]
    return robot, q0, feet


def floor(**kw: float) -> Plane:
    params = {"stiffness": 2e5, "damping": 2000.0, "friction": 0.8}
    params.update(kw)
    return Plane(name="floor", point=[0, 0, 0], normal=[0, 0, 1], **params)


def test_floating_base_contact_force_is_minus_energy_gradient(talos) -> None:
    """τ_ext (base rows in the base's local frame) = −∂U/∂q along pin.integrate, by central FD."""
    robot, q0, feet = talos
    q = q0.copy()
    q[2] -= 1e-3  # both feet 1 mm into the floor
    q[7] += 0.05  # a hip roll, so the two feet differ
    plant = PinocchioPlant.from_robot(
        robot, geometries=feet, surfaces=[floor(friction=0.0, damping=0.0)]
    )
    plant.reset(PlantState.initial(q))
    assert len(plant.true_contact_forces()) >= 4
    tau = plant.contact_generalized_force()

    def spring_energy(dq: np.ndarray) -> float:
        qq = pin.integrate(plant.model, q, dq)
        plant.reset(PlantState.initial(qq))
        return plant.mechanical_energy(synchronized=False) - pin.computePotentialEnergy(
            plant.model, plant.data, qq
        )

    eps = 1e-7
    grad = np.zeros(plant.model.nv)
    for i in range(plant.model.nv):
        dq = np.zeros(plant.model.nv)
        dq[i] = eps
        grad[i] = (spring_energy(dq) - spring_energy(-dq)) / (2 * eps)
    np.testing.assert_allclose(tau, -grad, rtol=1e-5, atol=1e-6 * np.abs(tau).max())


def test_talos_stands_on_its_feet(talos) -> None:
    """Joint PD at half-sitting on 8 sole-corner contacts, 0.4 s: the floor carries ≈ m g.

    (A joint PD alone does not balance a humanoid for long; 0.4 s is enough to exercise the
    floating base, two feet on non-contiguous supports and 8 frictional contacts.)
    """
    robot, q0, feet = talos
    plant = PinocchioPlant.from_robot(robot, geometries=feet, surfaces=[floor()])
    reading = plant.reset(PlantState.initial(q0))
    assert plant.nu == robot.nu == plant.model.nv - 6
    mass = sum(inertia.mass for inertia in plant.model.inertias)
    Fz = []
    for _ in range(200):
        tau = 300.0 * (q0[7:] - reading.q[7:]) - 20.0 * reading.v[6:]
        reading = plant.step(tau)
        Fz.append(sum(-c.force[2] for c in plant.true_contact_forces()))
    assert len(plant.true_contact_forces()) == 8
    assert np.mean(Fz[50:]) == pytest.approx(mass * 9.81, rel=0.05)
    assert reading.q[2] > q0[2] - 0.04  # crouches a little under the PD
