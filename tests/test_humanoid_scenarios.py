"""Humanoid scenarios in closed loop (shortened runs) and their YAML schema.

The ideal variant runs with both controllers side by side on every tick: the HQP drives the
plant, the analytic controller solves the same problem, and their torques must agree to 1e-6
wherever no inequality binds. Physics checked from the log: force steps settle within 10 % of
the designed time, the CoM stays within 5 mm of its reference, the planned support wrenches stay
in their contact-wrench cones, the base does not fall.
"""

from __future__ import annotations

import json
import textwrap

import numpy as np
import pinocchio as pin
import pytest
from humanoid_metrics import com_error_max, cone_violation, support_motion

from wbc.cli import main
from wbc.config import load_scenario
from wbc.controllers.analytic import AnalyticController
from wbc.errors import ConfigError
from wbc.report import compute_metrics
from wbc.scenario import build_scenario
from wbc.simulation import Simulation

DESIGNED_S = 0.3  # t_s of the hand's force controller in talos_hand_on_wall


class _Both:
    """Drives the plant with the HQP and solves every problem with the analytic controller too."""

    name = "hqp"

    def __init__(self, hqp, analytic) -> None:
        self.hqp, self.analytic = hqp, analytic
        self.supports = hqp.supports
        self.free = self.bound = 0
        self.worst = 0.0
        self.cone_violation = 0.0

    def reset(self) -> None:
        self.hqp.reset()
        self.analytic.reset()

    def solve(self, problem):
        b = self.hqp.solve(problem)
        a = self.analytic.solve(problem)
        if all(lv.status == "closed form" for lv in b.levels):
            self.free += 1
            self.worst = max(
                self.worst, np.abs(a.tau - b.tau).max() / max(1.0, np.abs(a.tau).max())
            )
        else:
            self.bound += 1
        kin = problem.kin
        for s in self.supports:  # the HQP's wrenches inside the cone
            _K, lo, hi, _ = s.local_rows()
            y = s.world_rows(kin, s.frame_id(kin.robot)) @ b.support_wrenches[s.name]
            self.cone_violation = max(
                self.cone_violation, float(np.max(lo - y)), float(np.max(y - hi))
            )
        return b


def _settling(log):
    m = compute_metrics(log)
    return m, [s for ch in m["channels"].values() for s in ch["steps"]]


IDEAL = [  # (scenario, run [s] covering its first step, its other channels quiet or held)
    ("talos_hand_on_wall_ideal", 1.6),
    ("talos_forearm_and_hand_ideal", 1.6),
    ("g1_hands_on_table_ideal", 1.6),
]


def _supports_hold(log, slide_mm: float, tilt_rad: float) -> None:
    feet = support_motion(log)
    assert feet
    assert all(f["slide_m"] < 1e-3 * slide_mm for f in feet.values()), feet
    assert all(f["tilt_rad"] < tilt_rad for f in feet.values()), feet


@pytest.mark.parametrize(("name", "duration"), IDEAL)
def test_ideal_closed_loop(name, duration):
    """The first force step of each ideal variant (1.0 s) and what it does to the rest.

    The talos_hand_on_wall_ideal run drives the plant with the HQP and solves every problem with
    the analytic controller too (their torques agree where no inequality binds).
    """
    sc = build_scenario(name)
    both = None
    if name == "talos_hand_on_wall_ideal":
        hqp = sc.controller
        both = _Both(
            hqp,
            AnalyticController(
                sc.robot,
                supports=sc.supports,
                contact_rank=hqp.contact_rank,
                motion_rank=hqp.motion_rank,
            ),
        )
        sc.controller = both
    log = Simulation(sc).run(duration)
    assert log.meta.get("aborted") is None
    m, steps = _settling(log)
    assert len(steps) == 1
    for s in steps:
        assert s["settling_time_s"] is not None
        assert s["settling_time_s"] <= 1.1 * DESIGNED_S, s
        assert abs(s["overshoot_percent"]) <= 5.0, s
    for ch in m["channels"].values():  # the other channels move ≤ 1 % of a step
        assert ch["peak_coupling_percent_of_step"] <= 1.0, ch
    assert com_error_max(log) <= 5e-3
    assert m["rank_events"] == 0
    assert cone_violation(log, sc.supports) <= 1e-6
    _supports_hold(log, slide_mm=1.0, tilt_rad=0.01)
    assert log.q[-1, 2] > 0.98 * log.q[0, 2]
    if both is not None:
        assert both.free >= 0.2 * log.n, (both.free, both.bound)
        assert both.worst <= 1e-6, both.worst
        assert both.cone_violation <= 1e-6, both.cone_violation


REALISTIC = [  # (scenario, run [s]): the first step at 1.0 s with the CoM already moving
    ("talos_hand_on_wall", 1.6),
    ("talos_forearm_and_hand", 1.8),
    ("g1_hands_on_table", 1.6),
]


@pytest.mark.parametrize(("name", "duration"), REALISTIC)
def test_realistic_closed_loop(name, duration):
    """Stiffer surfaces, heavier links, friction, sensor noise: settling ≤ 1.5× designed."""
    sc = build_scenario(name)
    log = Simulation(sc).run(duration)
    assert log.meta.get("aborted") is None
    m, steps = _settling(log)
    assert len(steps) == 1
    for s in steps:
        assert s["settling_time_s"] is not None
        assert s["settling_time_s"] <= 1.5 * DESIGNED_S, s
    for ch in m["channels"].values():
        assert ch["peak_coupling_percent_of_step"] <= 20.0, ch
    assert com_error_max(log) <= 1e-2
    _supports_hold(log, slide_mm=1.0, tilt_rad=0.01)
    assert log.q[-1, 2] > 0.98 * log.q[0, 2]


def _write(tmp_path, body: str):
    path = tmp_path / "s.yaml"
    path.write_text(body)
    return path


BASE = textwrap.dedent(
    """\
    schema_version: 1
    name: t
    robot: talos
    initial_pose: standing
    duration: 0.1
    environment:
      surfaces:
        - {name: floor, point: [0, 0, 0], normal: [0, 0, 1], stiffness: 200000.0}
    motion:
      - {name: com, type: com, level: 0}
      - {name: posture, type: posture, level: 1}
    """
)


def test_floating_base_without_support_or_contact_is_refused(tmp_path):
    path = _write(tmp_path, BASE)
    with pytest.raises(ConfigError) as info:
        build_scenario(load_scenario(path))
    msg = str(info.value)
    assert "neither a support nor a contact" in msg
    assert str(path) in msg
    assert "supports" in msg


def test_support_fields_are_checked(tmp_path):
    body = BASE + (
        "supports:\n"
        "  - {name: left, frame: left_sole_link, geometry: left_foot, surface: floor}\n"
        "  - {name: right, frame: no_such_frame, surface: floor, half_size: [0.1, 0.05]}\n"
    )
    with pytest.raises(ConfigError) as info:
        build_scenario(load_scenario(_write(tmp_path, body)))
    assert "supports.1.frame" in str(info.value)
    bad_level = BASE.replace("level: 1}", "level: -1}")
    with pytest.raises(ConfigError) as info:
        load_scenario(_write(tmp_path, bad_level))
    assert "motion.1.level" in str(info.value)
    bad_surface = BASE + "supports:\n  - {name: l, frame: left_sole_link, surface: sky}\n"
    with pytest.raises(ConfigError) as info:
        load_scenario(_write(tmp_path, bad_surface))
    assert "supports.0.surface" in str(info.value)


def test_puma_rejects_supports(tmp_path):
    loaded = load_scenario("puma560_two_contacts")
    spec = loaded.spec.model_copy(
        update={
            "supports": (
                load_scenario("talos_hand_on_wall")
                .spec.supports[0]
                .model_copy(update={"surface": "table"}),
            )
        }
    )
    from dataclasses import replace

    with pytest.raises(ConfigError, match="fixed base"):
        build_scenario(replace(loaded, spec=spec))


def test_wbc_run_talos_hand_on_wall_writes_its_outputs(tmp_path, capsys):
    out = tmp_path / "run"
    assert (
        main(["run", "talos_hand_on_wall", "--duration", "0.2", "--out", str(out), "--quiet"]) == 0
    )
    for name in ("metrics.json", "log.npz", "forces.png", "replay.html"):
        assert (out / name).stat().st_size > 0, name
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["aborted"] is None
    assert "right_hand" in metrics["channels"]
    from wbc.log import RunLog

    log = RunLog.load(out / "log.npz")
    assert log.meta["designed_settling_time_s"] == {"right_hand": DESIGNED_S}
    assert log.support_names == ("left_foot", "right_foot")  # the plant's soles, logged
    assert np.all(np.isfinite(log.support_wrench_cmd))  # the controller's planned wrenches
    # the plant's sole wrenches carry the robot's weight (and the hand's push), and each
    # centre of pressure lies under its sole (within 10 cm of the sole frame's origin)
    robot = build_scenario("talos_hand_on_wall").robot
    weight = 9.81 * sum(i.mass for i in robot.model.inertias)
    fz = log.support_wrench[:, :, 2].sum(axis=1)
    assert np.all(np.abs(fz - weight) < 0.1 * weight), (fz.min(), fz.max(), weight)
    assert np.all(np.isfinite(log.support_cop))
    assert np.all(np.isfinite(log.support_cop_cmd))
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, log.q[0])
    for j, sole in enumerate(("left_sole_link", "right_sole_link")):
        origin = data.oMf[robot.frame_id(sole)].translation
        assert np.linalg.norm(log.support_cop[:, j] - origin, axis=1).max() < 0.1
