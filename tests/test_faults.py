"""Faults: the schema, the plant's fault schedule, and the closed loop through them.

Closed-loop runs are short (≤ 4.2 s simulated) and each compares with physics: the true contact
force from the plant, the torque limits, the time the surface moved.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from wbc.config import load_scenario, validate_mapping
from wbc.errors import ConfigError
from wbc.plant import FaultSchedule, SensorDropout, SensorSpike, SensorStuck, SurfaceMoved
from wbc.scenario import build_scenario
from wbc.simulation import Simulation

T = 0.002


def _loaded(name: str, faults: list[dict], duration: float, **contact_updates: dict):
    """A bundled scenario with ``faults`` and a shorter ``duration``; optional per-contact keys."""
    raw = load_scenario(name).spec.model_dump(exclude={"extends"})
    raw["faults"] = faults
    raw["duration"] = duration
    # the loss handling is judged on the force-sum wrist sensor (as in the table-drop scenario)
    raw["plant"]["sensors"] = {"type": "force"}
    raw["controller"]["friction_compensation"] = False
    for c in raw["contacts"]:
        for key, value in contact_updates.get(c["name"], {}).items():
            c["force_controller"][key] = value
    return validate_mapping(raw)


def _run(loaded, controller: str = "hqp"):
    sc = build_scenario(loaded, controller=controller)
    return sc, Simulation(sc).run()


# ------------------------------------------------------------------ schema


def _write(tmp_path: Path, faults: str) -> Path:
    path = tmp_path / "faulty.yaml"
    path.write_text(
        "schema_version: 1\nextends: puma560_two_contacts\nname: faulty\nfaults:\n" + faults
    )
    return path


@pytest.mark.parametrize(
    ("faults", "line", "field", "message"),
    [
        (
            "  - {type: surface_moved, surface: tabel, time: 1.0, displacement: [0, 0, -0.05]}\n",
            5,
            "faults.0.surface",
            "unknown surface 'tabel'; surfaces: table, board",
        ),
        (
            "  - type: sensor_dropout\n    channel: table\n    start: 1.0\n    end: 0.5\n",
            8,
            "faults.0.end",
            "end must be after start",
        ),
        (
            "  - {type: sensor_spike, channel: wrist, times: [1.0], value: 1e200}\n",
            5,
            "faults.0.channel",
            "unknown force channel 'wrist'; channels (contact names): table, board",
        ),
        (
            "  - {type: sensor_glitch, channel: table}\n",
            5,
            "faults.0",
            "unknown type 'sensor_glitch'",
        ),
        (
            "  - {type: surface_removed, surface: board, time: 1.0, at: 2.0}\n",
            5,
            "faults.0.at",
            "unknown key 'at'",
        ),
        (
            "  - {type: sensor_spike, channel: table, times: [1.0], value: .inf}\n",
            5,
            "faults.0.value",
            "finite",
        ),
        (
            "  - {type: sensor_stuck, channel: table, start: -1.0, end: 1.0}\n",
            5,
            "faults.0.start",
            "must be a finite number in [0, 3600] s, got -1.0",
        ),
    ],
)
def test_fault_schema_errors_name_file_line_and_field(tmp_path, faults, line, field, message):
    path = _write(tmp_path, faults)
    with pytest.raises(ConfigError) as info:
        build_scenario(load_scenario(path))
    err = info.value
    assert err.file == str(path)
    assert err.line == line
    assert err.field == field
    assert message in err.reason


def test_fault_schema_accepts_every_type(tmp_path):
    path = _write(
        tmp_path,
        "  - {type: surface_moved, surface: table, time: 1.0, displacement: [0, 0, -0.05],"
        " duration: 0.1}\n"
        "  - {type: surface_removed, surface: board, time: 2.0}\n"
        "  - {type: sensor_dropout, channel: table, start: 1.0, end: 1.1}\n"
        "  - {type: sensor_stuck, channel: board, start: 1.0, end: 1.1}\n"
        "  - {type: sensor_spike, channel: table, times: [0.5, 0.7], value: -1e300}\n",
    )
    faults = build_scenario(load_scenario(path)).plant.faults
    assert isinstance(faults, FaultSchedule)
    assert len(faults.faults) == 5
    assert faults.surfaces == ("board", "table")


# ------------------------------------------------------------------ the plant's schedule


def test_schedule_corrupts_readings_as_specified():
    sched = FaultSchedule(
        [
            SensorDropout("a", 0.010, 0.014),
            SensorSpike("b", (0.006,), 1e200),
            SensorStuck("b", 0.020, 0.026),
        ],
        surfaces=[],
        channels=["a", "b"],
        control_period=T,
    )
    out = np.array([sched.corrupt(k * T, np.array([-1.0 - k, -2.0 - k])) for k in range(16)])
    dropped = np.isnan(out[:, 0])
    np.testing.assert_array_equal(np.flatnonzero(dropped), [5, 6])  # 10 ms ≤ t < 14 ms
    assert out[3, 1] == pytest.approx(1e200)  # the tick nearest 6 ms, once
    assert np.sum(out[:, 1] > 0.0) == 1
    np.testing.assert_array_equal(out[10:13, 1], out[9, 1])  # held from the tick before 20 ms
    assert out[13, 1] == -2.0 - 13  # free again at 26 ms


def test_surface_move_is_linear_over_its_duration():
    move = SurfaceMoved("table", 1.0, (0.0, 0.0, -0.05), duration=0.5)
    sched = FaultSchedule([move], surfaces=["table"], channels=[], control_period=T)
    assert sched.surface_state("table", 0.9) == ((0.0, 0.0, 0.0), False)
    d, removed = sched.surface_state("table", 1.25)
    assert d[2] == pytest.approx(-0.025)
    assert not removed
    assert sched.surface_state("table", 2.0)[0][2] == pytest.approx(-0.05)


def test_plant_moves_and_removes_surfaces():
    faults = [
        {"type": "surface_removed", "surface": "board", "time": 0.1},
        {
            "type": "surface_moved",
            "surface": "table",
            "time": 0.1,
            "displacement": [0, 0, 0.001],
            "duration": 0.05,
        },
    ]
    _, log = _run(_loaded("puma560_two_contacts", faults, 0.2))
    table, board = log.channels.index("table"), log.channels.index("board")
    before, after = log.t < 0.1, log.t > 0.1
    assert np.all(log.f_true[before, board] < -4.0)
    np.testing.assert_array_equal(log.f_true[after, board], 0.0)
    # the table rises 1 mm into the pressed tip over 50 ms (18 N at k = 18 000 N/m if the tip
    # stood still): the force builds beyond what the loop held, which gives way meanwhile
    rising = (log.t > 0.1) & (log.t < 0.15)
    assert np.min(log.f_true[rising, table]) < -8.0
    assert np.all(log.f_true[before, table] > -6.0)


# ------------------------------------------------------------------ closed loop: contact loss


def _loss_checks(sc, log, channel: str, t_fault: float):
    """Detection latency [s], re-contact peak ratio (true force / commanded), torque ratio."""
    i = log.channels.index(channel)
    events = [e for e in log.meta["contact_events"] if e["channel"] == channel]
    assert events, "the loss was never reported"
    latency = events[0]["lost_s"] - t_fault
    back = events[-1]["regained_s"]
    assert back is not None, "the contact was never re-acquired"
    after = log.t >= back
    f_d = log.f_desired[after, i]
    peak_ratio = float(np.max(-log.f_true[after, i]) / np.max(-f_d))
    torque_ratio = float(np.max(np.abs(log.tau_requested) / sc.robot.torque_limits))
    return latency, peak_ratio, torque_ratio


def test_two_contacts_table_drop_is_reported_and_reacquired_softly():
    loaded = load_scenario("puma560_two_contacts_table_drop")
    sc, log = _run(loaded)
    assert "aborted" not in log.meta
    latency, peak_ratio, torque_ratio = _loss_checks(sc, log, "table", 1.1)
    assert 0.0 < latency <= 0.05
    assert peak_ratio <= 1.5
    assert torque_ratio <= 1.0 + 1e-9
    assert np.abs(log.v).max() < 0.5  # [rad/s]: no joint runs away
    i = log.channels.index("table")
    lost = log.contact_lost[:, i]
    assert not log.contact_lost[:, log.channels.index("board")].any()
    # while lost: braked from what the fading force left (< 5 cm/s) to v_approach (2 cm/s)
    pos = np.einsum("ij,ij->i", log.contact_points[:, i], log.contact_normals[:, i])
    speed = -np.gradient(pos, log.t)
    assert np.max(speed[lost]) < 0.05
    settled = lost & (log.t > log.t[lost][0] + 0.3)
    np.testing.assert_allclose(speed[settled], 0.02, atol=0.005)
    # after re-contact the reading comes back to its reference (−10 N from 3 s on); the wrist
    # sensor's reading also carries the board's friction, the true table force is less
    assert np.mean(log.f_reading[-100:, i]) == pytest.approx(log.f_desired[-1, i], abs=1.0)


def test_three_contacts_table_drop_is_reported_without_runaway():
    faults = [
        {"type": "surface_moved", "surface": "table", "time": 1.0, "displacement": [0, 0, -0.05]},
        {"type": "surface_moved", "surface": "table", "time": 1.3, "displacement": [0, 0, 0.04]},
    ]
    loaded = _loaded("puma560_three_contacts_static", faults, 2.5)
    sc, log = _run(loaded)
    assert "aborted" not in log.meta
    latency, peak_ratio, torque_ratio = _loss_checks(sc, log, "table", 1.0)
    # the table channel is fused: its deflection model keeps claiming −5 N after the table has
    # gone, the raw wrist reading does not (the deflection test; 8 ms here, the pulling test
    # alone took 50 ms through the noise and the board's cross-talk)
    assert 0.0 < latency <= 0.02
    assert log.meta["contact_events"][0]["cause"] == "deflection"
    # the re-contact at 5 N commanded lands with the tip sliding (the wrist turns as the tip
    # searches), so its reading carries the sliding noise (σ ≈ 10 N); the force loop restarts
    # bumpless (p̂ from the held-contact command, the reference ramped from the landing force),
    # so that noise does not set it ringing (it rang to 2.6× when restarted on its state at
    # the loss with a step back to f_d)
    assert peak_ratio <= 1.5
    assert torque_ratio <= 1.0 + 1e-9
    assert np.abs(log.v).max() < 1.0  # [rad/s] (the QA saw 8 rad/s on joint 5)
    for other in ("link3", "board"):
        assert not log.contact_lost[:, log.channels.index(other)].any()


# ------------------------------------------------------------------ closed loop: bad readings


@pytest.mark.parametrize("controller", ["hqp", "analytic"])
def test_absurd_spikes_are_refused_and_the_run_recovers(controller):
    faults = [
        {"type": "sensor_spike", "channel": "table", "times": [0.3], "value": -1e300},
        {"type": "sensor_spike", "channel": "board", "times": [0.4], "value": 1e200},
    ]
    clean = _run(_loaded("puma560_two_contacts", [], 0.7), controller)[1]
    sc, log = _run(_loaded("puma560_two_contacts", faults, 0.7), controller)
    assert "aborted" not in log.meta
    np.testing.assert_array_equal(np.flatnonzero(log.reading_rejected[:, 0]), [150])
    np.testing.assert_array_equal(np.flatnonzero(log.reading_rejected[:, 1]), [200])
    for name in ("f_measured", "f_star", "tau"):
        assert np.all(np.isfinite(getattr(log, name)))
    assert not log.contact_lost.any()
    # one refused reading changes the force by a fraction of a newton, and not for good
    assert np.max(np.abs(log.f_true - clean.f_true)) < 0.5
    assert np.max(np.abs(log.f_true[-50:] - clean.f_true[-50:])) < 0.1
    assert np.max(np.abs(log.tau) / sc.robot.torque_limits) < 0.5


def test_dropout_holds_force_control_on_the_estimate():
    faults = [{"type": "sensor_dropout", "channel": "table", "start": 0.3, "end": 0.5}]
    clean = _run(_loaded("puma560_two_contacts", [], 0.8))[1]
    _, log = _run(_loaded("puma560_two_contacts", faults, 0.8))
    i = log.channels.index("table")
    assert int(log.reading_rejected[:, i].sum()) == 100
    assert np.isnan(log.f_sensor[150:250, i]).all()
    assert np.all(np.isfinite(log.f_measured))
    assert not log.contact_lost.any()
    # 0.2 s on the AOB's open-loop prediction (the plant is 3× stiffer than its model): the
    # force wanders by a few newtons, and comes back once the readings do
    dev = np.abs(log.f_true[:, i] - clean.f_true[:, i])
    assert np.max(dev) < 3.0
    assert np.max(dev[-25:]) < 0.3
    assert log.meta["rejected_readings"]["table"] == 100


def test_stuck_reading_is_refused_when_the_guard_checks_for_it():
    # the table steps from −5 to −15 N at 1.0 s while its reading is frozen (0.9 … 1.2 s)
    faults = [{"type": "sensor_stuck", "channel": "table", "start": 0.9, "end": 1.2}]
    guard = {"reading_guard": {"max_abs": 1000.0, "stuck_ticks": 10}}
    clean = _run(_loaded("puma560_two_contacts", [], 1.4))[1]
    blind = _run(_loaded("puma560_two_contacts", faults, 1.4))[1]
    _, log = _run(_loaded("puma560_two_contacts", faults, 1.4, table=guard))
    i = log.channels.index("table")
    stuck = (log.t >= 0.9) & (log.t < 1.2)
    assert np.all(log.f_sensor[stuck, i] == log.f_sensor[np.flatnonzero(stuck)[0], i])
    assert log.reading_rejected[stuck, i].sum() >= 140  # all but the first 10 ticks
    assert not log.contact_lost.any()
    err_guarded = np.max(np.abs(log.f_true[:, i] - clean.f_true[:, i]))
    err_blind = np.max(np.abs(blind.f_true[:, i] - clean.f_true[:, i]))
    assert err_guarded < 0.5 * err_blind
    assert math.isfinite(err_guarded)


def test_run_log_keeps_the_fault_fields_and_reads_older_logs(tmp_path):
    from wbc.log import RunLog

    log = RunLog.allocate(
        3, nq=1, nv=1, nu=1, channels=("a",), motion_names=(), level_names=(), meta={}
    )
    log.reading_rejected[1, 0] = True
    log.loss_cause[2, 0] = 2
    log.f_sensor[0, 0] = np.nan
    back = RunLog.load(log.save(tmp_path / "log.npz"))
    np.testing.assert_array_equal(back.reading_rejected[:, 0], [False, True, False])
    np.testing.assert_array_equal(back.loss_cause[:, 0], [0, 0, 2])
    assert np.isnan(back.f_sensor[0, 0])
    older = {k: v for k, v in np.load(tmp_path / "log.npz").items()}
    for name in ("reading_rejected", "loss_cause", "f_sensor"):
        del older[name]
    np.savez(tmp_path / "old.npz", **older)
    old = RunLog.load(tmp_path / "old.npz")
    assert old.reading_rejected is None
    assert old.n == 3
