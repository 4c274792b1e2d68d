"""Contact switches during a run: a hand contact released and engaged, a foot unloaded and loaded.

The bundled ``talos_hand_on_wall_switch`` (ideal plant, CoM held still) is run shortened with its
schedule moved inside the shorter run. A switch must not step the torque: at most a few times the
per-tick change that its ramp implies (the smoothstep's steepest slope, 1.5 / ramp ticks, times
the torque change across the ramp), plus a floor of a few times the run's median per-tick change.
A hard switch (a ramp of one tick) breaks that bound, so the check can fail. Also the YAML checks.
"""

from __future__ import annotations

import textwrap

import numpy as np
import pytest

from wbc.config import load_scenario
from wbc.errors import ConfigError
from wbc.scenario import build_scenario
from wbc.schedule import SwitchSchedule, support_bound
from wbc.simulation import Simulation

SCENARIO = "talos_hand_on_wall_switch"


def _write(tmp_path, text: str, name: str = "s.yaml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def _run(tmp_path, schedule: str, duration: float, controller: str):
    text = f"""\
    schema_version: 1
    extends: {SCENARIO}
    name: switch_test
    duration: {duration}
    schedule:
    """
    text = textwrap.dedent(text) + textwrap.indent(textwrap.dedent(schedule), "  ")
    path = tmp_path / "run.yaml"
    path.write_text(text)
    sc = build_scenario(str(path), controller=controller)
    return sc, Simulation(sc).run()


def _jump_ratio(log, T: float, at: float, ramp: float, scale: float = 1.0) -> float:
    """Worst per-tick |Δτ| around one ramp over the bound its ramp implies (≤ 1 passes).

    ``scale``: how much more the ramped quantity moves than the force it changes (a support's
    bound sweeps its whole range, the sole's load follows only part of it).
    """
    tau = np.asarray(log.tau)
    d = np.abs(np.diff(tau, axis=0)).max(axis=1)
    k0, k1 = round(at / T), round((at + ramp) / T)
    lo, hi = max(k0 - 5, 0), min(k1 + 5, len(d))
    change = np.abs(tau[min(hi, len(tau) - 1)] - tau[lo]).max()
    implied = 1.5 * scale * change / max(k1 - k0, 1)
    return float(d[lo:hi].max() / (3.0 * implied + 3.0 * np.median(d)))


# ------------------------------------------------------------------ the ramp itself
def test_levels_are_smooth_and_alternate():
    sched = SwitchSchedule([("h", 1.0, 0.5, False, 0.0), ("h", 2.0, 0.5, True, 0.0)])
    assert sched.level("h", 0.0) == 1.0
    assert sched.level("h", 1.0) == 1.0
    assert sched.level("h", 1.25) == pytest.approx(0.5)
    assert sched.level("h", 1.5) == 0.0
    assert sched.level("h", 1.9) == 0.0
    assert sched.level("h", 2.5) == 1.0
    assert sched.level("other", 1.2) == 1.0
    ts = np.linspace(0.9, 2.6, 20001)
    w = np.array([sched.level("h", t) for t in ts])
    slope = np.diff(w) / np.diff(ts)
    assert np.abs(slope).max() == pytest.approx(1.5 / 0.5, rel=1e-3)  # smoothstep peak
    assert np.abs(np.diff(slope)).max() < 1e-2  # no kink: the rate is continuous too
    starts_released = SwitchSchedule([("f", 0.0, 0.2, True, 0.0)])
    assert starts_released.level("f", 0.0) == 0.0
    assert starts_released.level("f", 0.3) == 1.0
    part = SwitchSchedule([("s", 0.0, 1.0, False, 0.3)])
    assert part.level("s", 2.0) == pytest.approx(0.3)
    assert support_bound(np.inf, 900.0, 0.3) == pytest.approx(270.0)
    assert support_bound(500.0, 900.0, 0.5) == pytest.approx(250.0)


# ------------------------------------------------------------------ YAML
BASE = f"""\
schema_version: 1
extends: {SCENARIO}
name: bad
duration: 3.0
"""


@pytest.mark.parametrize(
    ("schedule", "field", "words"),
    [
        ("  - {at: 0.5, release: elbow}\n", "schedule.0.release", "unknown support or contact"),
        ("  - {at: 2.8, release: right_hand, ramp: 0.5}\n", "schedule.0.at", "inside the run"),
        ("  - {at: 0.5, release: right_hand, ramp: 0.0}\n", "schedule.0.ramp", "in (0, 60] s"),
        (
            "  - {at: 0.5, release: right_hand}\n  - {at: 1.5, release: right_hand}\n",
            "schedule.1.release",
            "already released",
        ),
        ("  - {at: 0.5}\n", "schedule.0", "exactly one of"),
        ("  - {at: 0.5, release: right_hand, load: 0.2}\n", "schedule.0.load", "supports"),
        (
            "  - {at: 0.5, release: left_foot}\n  - {at: 0.7, engage: left_foot}\n",
            "schedule.1.at",
            "still ramping",
        ),
    ],
)
def test_bad_schedules_name_file_line_field(tmp_path, schedule, field, words):
    path = _write(tmp_path, BASE + "schedule:\n" + schedule)
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    msg = str(info.value)
    assert f"{path}:" in msg, msg
    assert field in msg, msg
    assert words in msg, msg


def test_releasing_every_support_without_a_contact_is_refused(tmp_path):
    text = BASE + textwrap.dedent(
        """\
        contacts: []
        motion: [{name: com, type: com, level: 0, kp: 100.0}]
        schedule:
          - {at: 0.5, release: left_foot, load: 0.2}
          - {at: 1.0, release: right_foot}
        """
    )
    assert load_scenario(_write(tmp_path, text))  # the left foot still carries a load
    with pytest.raises(ConfigError, match=r"schedule\.1\.release.*fall"):
        load_scenario(_write(tmp_path, text.replace(", load: 0.2", "")))


def test_support_switches_need_the_qp(tmp_path):
    path = _write(tmp_path, BASE + "schedule:\n  - {at: 0.5, release: left_foot, load: 0.3}\n")
    analytic = _write(tmp_path, path.read_text() + "controller: {type: analytic}\n", "a.yaml")
    with pytest.raises(ConfigError, match=r"controller\.type"):
        load_scenario(analytic)
    with pytest.raises(ConfigError, match=r"schedule\.0\.release.*hqp"):
        build_scenario(load_scenario(path), controller="analytic")


def test_bundled_switch_scenario_validates():
    spec = load_scenario(SCENARIO).spec
    assert [sw.target for sw in spec.schedule] == ["right_hand"] * 2 + ["left_foot"] * 2


# ------------------------------------------------------------------ closed loop
HAND = """\
- {at: 0.3, release: right_hand, ramp: 0.6}
- {at: 1.3, engage: right_hand, ramp: 0.6}
"""


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["analytic", "hqp"])
def test_hand_released_and_engaged_without_a_torque_jump(tmp_path, controller):
    sc, log = _run(tmp_path, HAND, 2.4, controller)
    T = 1.0 / sc.spec.control_rate
    assert log.meta.get("aborted") is None
    for at in (0.3, 1.3):
        assert _jump_ratio(log, T, at, 0.6) <= 1.0, at
    f = np.asarray(log.f_sensor)[:, 0]
    f_des = np.asarray(log.f_desired)[:, 0]
    k = lambda t: round(t / T)  # noqa: E731
    assert f_des[k(0.2)] == pytest.approx(-30.0)
    assert f_des[k(1.0)] == 0.0
    assert abs(f[k(1.2)]) < 1.5  # the hand let go of the wall
    assert f[k(2.3)] == pytest.approx(-30.0, abs=1.5)  # and presses again
    assert not log.meta["contact_events"]  # no contact loss declared on the way


@pytest.mark.slow
def test_a_hard_switch_breaks_the_bound(tmp_path):
    sc, log = _run(tmp_path, "- {at: 0.3, release: right_hand, ramp: 0.002}\n", 1.0, "analytic")
    # the same window and bound as a 0.6 s ramp: a step of the desired force breaks it
    assert _jump_ratio(log, 1.0 / sc.spec.control_rate, 0.3, 0.6) > 1.0


FOOT = """\
- {at: 0.2, release: left_foot, ramp: 0.6, load: 0.3}
- {at: 1.1, engage: left_foot, ramp: 0.6}
"""


@pytest.mark.slow
def test_foot_unloaded_and_loaded_without_a_torque_jump(tmp_path):
    sc, log = _run(tmp_path, FOOT, 1.9, "hqp")
    T = 1.0 / sc.spec.control_rate
    assert log.meta.get("aborted") is None
    weight = sc.controller.support_set.weight
    left = list(log.support_names).index("left_foot")
    fz = np.asarray(log.support_wrench)[:, left, 2]  # the plant's floor force under the sole
    k = lambda t: round(t / T)  # noqa: E731
    moved = abs(fz[k(0.1)] - fz[k(1.0)])  # the load the sole gave up [N]
    for at in (0.2, 1.1):  # the bound sweeps (1 − 0.3) × the weight over the ramp
        assert _jump_ratio(log, T, at, 0.6, scale=0.7 * weight / moved) <= 1.0, at
    assert fz[k(0.1)] == pytest.approx(weight / 2, rel=0.05)
    assert fz[k(0.9) : k(1.1)].max() <= 0.3 * weight * 1.03  # unloaded to the bound
    assert fz[k(1.85)] == pytest.approx(weight / 2, rel=0.05)  # loaded again
