"""The closed loop on a floating base: a falling base stops the run; support wrenches in the log.

A TALOS scenario with CoM and posture tasks and nothing holding it up (no support in the plant)
falls; the run must stop at the stated fraction of the start height, say why, keep its partial
log, and every output (plots with zero force rows included) must be written; the CLI exits 1.
The support wrench and centre-of-pressure arithmetic is checked against hand-made corner forces.
"""

from __future__ import annotations

import dataclasses
import json
import textwrap
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from wbc import cli
from wbc.controllers.base import ControlOutput
from wbc.log import RunLog, center_of_pressure
from wbc.plant import PinocchioPlant, Plane, expand_robot_info
from wbc.scenario import build_scenario
from wbc.simulation import FALL_FRACTION, Simulation

FALLING = textwrap.dedent(
    """\
    schema_version: 1
    name: talos_falls
    description: TALOS with CoM and posture tasks and no support in the plant
    robot: talos
    initial_pose: standing
    duration: 2.0
    control_rate: 500
    environment:
      surfaces:
        - {name: floor, point: [0, 0, 0], normal: [0, 0, 1], stiffness: 200000.0}
    # the controller believes in its feet, the plant simulates none (no geometry): a free fall
    supports:
      - {name: left_foot, frame: left_sole_link, surface: floor, half_size: [0.09, 0.05]}
      - {name: right_foot, frame: right_sole_link, surface: floor, half_size: [0.09, 0.05]}
    motion:
      - {name: com, type: com, kp: 100.0}
      - {name: posture, type: posture, kp: 100.0}
    controller: {type: hqp}
    """
)


@pytest.fixture(scope="module")
def falling(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("fall") / "talos_falls.yaml"
    path.write_text(FALLING)
    return path


def test_a_falling_base_stops_the_run(falling: Path) -> None:
    sc = build_scenario(str(falling))
    log = Simulation(sc).run()
    z0 = float(sc.q0[2])
    assert log.meta["aborted"].startswith("BaseFell at t = ")
    assert "fell" in log.meta["aborted"]
    assert log.meta["fall_height_m"] == pytest.approx(FALL_FRACTION * z0)
    # free fall from rest: z0 (1 − f) = g t² / 2 (the legs' torques do not hold the base up)
    t_fall = np.sqrt(2 * (1 - FALL_FRACTION) * z0 / 9.81)
    assert log.meta["fell_at_s"] == pytest.approx(t_fall, abs=0.05)
    assert log.n == log.meta["ticks_done"] < 1000
    assert log.q[-1, 2] > FALL_FRACTION * z0  # the log stops at the last tick above the mark


def test_cli_exits_1_and_writes_the_partial_results(
    falling: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    code = cli.main(["run", str(falling), "--out", str(out), "--no-replay"])
    assert code == 1
    assert "the floating base fell" in capsys.readouterr().err
    for name in ("metrics.json", "log.npz", "forces.png", "noise.png"):
        assert (out / name).is_file(), name
    log = RunLog.load(out / "log.npz")
    assert log.channels == ()  # zero force rows: the plots did not crash on them
    assert json.loads((out / "metrics.json").read_text())


def test_center_of_pressure_of_corner_forces() -> None:
    """Four vertical corner forces: the CoP is their force-weighted mean point; and F = Σ f."""
    origin = np.array([0.3, -0.1, 0.0])
    corners = origin + np.array(
        [[0.1, 0.05, 0], [0.1, -0.05, 0], [-0.1, -0.05, 0], [-0.1, 0.05, 0]]
    )
    fz = np.array([100.0, 50.0, 20.0, 30.0])
    wrench = np.zeros(6)
    for p, f in zip(corners, fz, strict=True):
        F = np.array([0.3 * f, -0.1 * f, f])  # with friction: the CoP ignores the tangential part
        wrench[:3] += F
        wrench[3:] += np.cross(p - origin, F)
    cop = center_of_pressure(wrench, origin, np.array([0.0, 0.0, 1.0]))
    np.testing.assert_allclose(cop, (fz[:, None] * corners).sum(0) / fz.sum(), atol=1e-12)
    unloaded = center_of_pressure(np.zeros(6), origin, np.array([0.0, 0.0, 1.0]))
    assert np.all(np.isnan(unloaded))


@dataclass(frozen=True)
class _Planned(ControlOutput):
    support_wrenches: dict[str, np.ndarray] | None = None


class _PassiveStand:
    """Joint PD on the start posture plus the gravity torques the feet balance.

    It reports the feet's least-norm wrenches (keyed by sole frame) as its plan, the way a
    whole-body controller reports its support wrenches.
    """

    name = "passive"

    def __init__(self, robot, q0: np.ndarray) -> None:
        self.robot, self.q0 = robot, q0
        self.soles = robot.info.extra["frames"]["soles"]
        self.data = robot.model.createData()

    def solve(self, problem) -> ControlOutput:
        model, data = self.robot.model, self.data
        q, v = np.asarray(problem.kin.q), np.asarray(problem.kin.v)
        g = pin.computeGeneralizedGravity(model, data, q)
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        lwa = pin.LOCAL_WORLD_ALIGNED
        J = np.vstack(
            [pin.getFrameJacobian(model, data, self.robot.frame_id(f), lwa) for f in self.soles]
        )
        w = np.linalg.lstsq(J[:, :6].T, g[:6], rcond=None)[0]
        tau = g[6:] - J[:, 6:].T @ w + 300.0 * (self.q0[7:] - q[7:]) - 20.0 * v[6:]
        planned = {f: w[6 * i : 6 * i + 6] for i, f in enumerate(self.soles)}
        return _Planned(tau=tau, qdd=np.zeros(model.nv), support_wrenches=planned)


def test_log_carries_support_wrenches_and_cop(falling: Path, tmp_path: Path) -> None:
    """TALOS stood on its sole corners: the true support wrenches carry m g, CoPs in the soles."""
    sc = build_scenario(str(falling))
    robot = sc.robot
    feet = [p for g in robot.info.contact_geometry if g["shape"] == "sole"
            for p in expand_robot_info(dict(g))]  # fmt: skip
    floor = Plane(name="floor", point=[0, 0, 0], normal=[0, 0, 1], stiffness=2e5, damping=2e3,
                  friction=0.8)  # fmt: skip
    plant = PinocchioPlant.from_robot(robot, geometries=feet, surfaces=[floor])
    mass = sum(i.mass for i in plant.model.inertias)
    q0 = sc.q0.copy()
    q0[2] -= mass * 9.81 / (8 * 2e5)
    sc = dataclasses.replace(sc, plant=plant, q0=q0, controller=_PassiveStand(robot, q0))
    log = Simulation(sc).run(0.5)
    assert log.meta.get("aborted") is None
    assert log.support_names == ("left_foot", "right_foot")
    assert [s["frame"] for s in log.meta["supports"]] == ["left_sole_link", "right_sole_link"]
    total = log.support_wrench[:, :, 2].sum(axis=1)
    np.testing.assert_allclose(total[100:], mass * 9.81, rtol=0.01)
    # CoP inside each sole rectangle (x ∈ [−0.10, 0.09], |y| ≤ 0.055 about the sole frame)
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, log.q[-1])
    for i, frame in enumerate(("left_sole_link", "right_sole_link")):
        T = data.oMf[robot.frame_id(frame)]
        local = T.inverse().act(log.support_cop[-1, i])
        assert -0.10 <= local[0] <= 0.09
        assert abs(local[1]) <= 0.055
        assert abs(local[2]) < 1e-9  # on the sole plane
    # the controller's plan is logged in the same order; it carries the same weight
    np.testing.assert_allclose(log.support_wrench_cmd[:, :, 2].sum(axis=1), mass * 9.81, rtol=0.02)
    assert np.all(np.isfinite(log.support_cop_cmd[100:]))
    saved = RunLog.load(log.save(tmp_path / "log.npz"))
    assert saved.support_names == log.support_names
    np.testing.assert_array_equal(saved.support_cop, log.support_cop)
