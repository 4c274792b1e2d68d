"""Closed-loop runs of the bundled scenarios (shortened where that proves the same).

The ideal variants (plant = controller model) must show the decoupling the theory promises:
each force follows its designed 0.23 s response, the others do not move, the motion is not
disturbed; and the hierarchical QP must give the analytic torques at every tick.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from wbc.config import load_scenario
from wbc.controllers import AnalyticController
from wbc.report import compute_metrics, find_steps
from wbc.scenario import build_scenario
from wbc.simulation import Simulation

T_S = 0.23  # designed settling time [s]


def _force_sum_sensing(name: str):
    """The scenario with its wrist sensor as a 3-axis force sum (no six-axis resolution)."""
    loaded = load_scenario(name)
    spec = loaded.spec
    plant = spec.plant.model_copy(
        update={"sensors": spec.plant.sensors.model_copy(update={"type": "force"})}
    )
    controller = spec.controller.model_copy(update={"friction_compensation": False})
    spec = spec.model_copy(update={"plant": plant, "controller": controller})
    return dataclasses.replace(loaded, spec=spec)


# (scenario, duration [s]): long enough for every channel of interest to step at least once
IDEAL = [
    ("puma560_two_contacts_ideal", 3.0),
    ("puma560_three_contacts_static_ideal", 3.4),
    ("puma560_three_contacts_moving_ideal", 3.4),
]


@pytest.fixture(scope="module", params=["analytic", "hqp"])
def controller(request):
    return request.param


@pytest.mark.slow
@pytest.mark.parametrize(("name", "duration"), IDEAL, ids=[n for n, _ in IDEAL])
def test_ideal_variant_decouples(name, duration, controller):
    sc = build_scenario(name, controller=controller)
    log = Simulation(sc).run(duration)
    assert "aborted" not in log.meta
    assert np.all(np.isfinite(log.tau))
    m = compute_metrics(log)
    stepped = 0
    for channel, c in m["channels"].items():
        for step in c["steps"]:
            size = abs(step["to_N"] - step["from_N"])
            assert step["settling_time_s"] is not None, (channel, step)
            # README: every step settles in 0.228–0.232 s, overshoot ≤ 0.5 %
            assert abs(step["settling_time_s"] - T_S) <= 0.0025, (channel, step)
            assert step["overshoot_percent"] <= 0.55, (channel, step)
            assert abs(step["steady_state_error_N"]) <= 0.01 * size, (channel, step)
            stepped += 1
        assert c["peak_coupling_percent_of_step"] <= 0.55, (channel, c)  # README: ≤ 0.5 %
    assert stepped >= 2
    # the motion is not disturbed by the force steps: README, RMS errors ≤ 4e-4 m or rad
    for task, mo in m["motion"].items():
        assert mo["rms_error"] <= 4e-4, (task, mo)
    assert m["rank_events"] == 0
    assert m["saturated_ticks"] == 0


class _Both:
    """Runs the hierarchical QP and, on the same problem, the analytic controller."""

    def __init__(self, hqp, analytic):
        self.hqp, self.analytic = hqp, analytic
        self.rel = []
        self.name = "hqp"

    def solve(self, problem):
        out = self.hqp.solve(problem)
        ref = self.analytic.solve(problem)
        scale = max(1.0, float(np.linalg.norm(ref.tau)))
        self.rel.append(float(np.linalg.norm(out.tau - ref.tau)) / scale)
        return out


@pytest.mark.slow
@pytest.mark.parametrize(
    "name", ["puma560_two_contacts_ideal", "puma560_three_contacts_static_ideal"]
)
def test_hqp_gives_the_analytic_torques_at_every_tick(name):
    sc = build_scenario(name, controller="hqp")
    both = _Both(sc.controller, AnalyticController(sc.robot))
    sc.controller = both
    log = Simulation(sc).run(1.5)
    assert "aborted" not in log.meta
    assert not log.saturated.any()  # no inequality binds in the ideal run
    assert len(both.rel) == log.n
    assert max(both.rel) <= 1e-6


@pytest.mark.slow
def test_realistic_two_contacts_meets_the_targets_and_survives_sliding():
    """Stiffer plant, friction, the paper's noise: the true force meets the targets.

    Steps settle ≤ 0.35 s, coupling ≤ 5 %, every constant segment within 0.3 N of its command.
    """
    sc = build_scenario("puma560_two_contacts")
    log = Simulation(sc).run(7.5)  # both channels step, then 1.5 s of sliding (wrist sine)
    assert "aborted" not in log.meta
    m = compute_metrics(log)
    for channel, c in m["channels"].items():
        tf = c["true_force"]
        assert tf["settling_time_max_s"] is not None, channel
        assert tf["settling_time_max_s"] <= 0.35, (channel, tf)
        assert tf["peak_coupling_percent_of_step"] <= 5.0, (channel, tf)
        # the last segment runs into the sliding (wrist sine from 6 s): its quiet half alone
        for seg in tf["segments"][:-1]:
            assert abs(seg["steady_state_error_N"]) <= 0.3, (channel, seg)
        i = log.channels.index(channel)
        quiet = (log.t >= 5.0) & (log.t < 6.0)
        assert abs(np.mean(log.f_true[quiet, i] - log.f_desired[quiet, i])) <= 0.3, channel
    sliding = log.t >= 6.0
    # the readings carry the sliding noise (≈ 100 N²); the contact-force estimator leans on the
    # deflection model then, so what the force controllers see stays quiet
    assert np.var(log.f_measured[sliding] - log.f_true[sliding], axis=0).min() > 30.0
    assert log.noise_variance[sliding].max() < 1.0
    assert not log.contact_lost[sliding].any()
    assert np.abs(log.f_true[sliding] - log.f_desired[sliding]).max() < 10.0


@pytest.mark.slow
def test_realistic_three_sliding_contacts_stay_stable():
    """All three contacts slide (joint 4 sinusoid): no lost contact, no saturation, bounded."""
    sc = build_scenario("puma560_three_contacts_moving")
    log = Simulation(sc).run(3.0)
    assert "aborted" not in log.meta
    after = log.t >= 0.5
    assert not log.contact_lost[after].any()
    assert not log.saturated.any()
    # the force follows its reference: within 2 N except in the 0.5 s after each step
    calm = after.copy()
    for s in find_steps(log):
        calm &= ~((log.t >= s.t) & (log.t < s.t + 0.5))
    assert calm.sum() >= 250  # at least 0.5 s to judge
    assert np.abs(log.f_true[calm] - log.f_desired[calm]).max() < 2.0
    assert np.abs(log.motion_error[after]).max() < 0.02


@pytest.mark.slow
@pytest.mark.parametrize("name", ["puma560_three_contacts_static", "puma560_three_contacts_moving"])
def test_realistic_three_contacts_meet_the_true_force_targets(name):
    """The whole square-wave sequence on a stiffer, rubbing, noisy plant, on the true force.

    Static: every segment within 0.3 N, all steps settle within 0.35 s, coupling ≤ 5 %; moving:
    within 0.5 N, ≥ 11 of 12 steps settle within 0.35 s, coupling ≤ 10 %.
    """
    sc = build_scenario(name)
    log = Simulation(sc).run()
    assert "aborted" not in log.meta
    m = compute_metrics(log)
    static = name.endswith("static")
    settled = 0
    for channel, c in m["channels"].items():
        tf = c["true_force"]
        assert tf["steady_state_error_max_N"] <= (0.3 if static else 0.5), (channel, tf)
        assert tf["peak_coupling_percent_of_step"] <= (5.0 if static else 10.0), (channel, tf)
        settled += sum(
            r["settling_time_s"] is not None and r["settling_time_s"] <= 0.35 for r in tf["steps"]
        )
        assert c["contact_lost_ticks"] == 0, channel
    assert settled >= (12 if static else 11)
    # the readings carry the paper's noise, 0.6 N² still (plus micro-slip bursts), ≈ 100 N²
    # sliding; resolved per contact and fused, what the force controllers see stays quiet
    after = log.t >= 0.5
    var = np.var(log.f_measured[after] - log.f_true[after], axis=0)
    if name.endswith("moving"):
        assert np.median(var) > 30.0
    else:
        assert np.median(var) < 6.0
    assert np.median(log.noise_variance[after]) < 1.0


def test_fusion_mates_are_the_contacts_on_the_same_sensor():
    sc = build_scenario(_force_sum_sensing("puma560_three_contacts_static"))
    names = [ch.contact.name for ch in sc.channels]
    mates = {ch.contact.name: [names[j] for j in ch.mates] for ch in sc.channels}
    assert mates == {"link3": [], "table": ["board"], "board": ["table"]}
    assert all(ch.fusion is not None for ch in sc.channels)
    # a six-axis wrist sensor is resolved per contact first: no mate's friction is left
    six = build_scenario("puma560_three_contacts_static")
    assert all(ch.mates == () for ch in six.channels)
    assert [len(g.channels) for g in six.wrench_groups] == [1, 2]
    assert build_scenario("puma560_two_contacts").channels[0].fusion is None


def test_fusion_regressors_match_the_kinematics(monkeypatch):
    """Slip velocities from cached frame terms = pinocchio's; gaps = the plant's penetration.

    The loop builds the mates' velocities from the frame terms the contact rows cached; the
    trackers' gaps at the preloaded pose are the plant's spring compressions.
    """
    sc = build_scenario(_force_sum_sensing("puma560_three_contacts_moving"))
    seen = []
    import wbc.simulation as simulation

    class Spy(simulation.SlipDirection):
        def update(self, velocity, normal, depth, dt):
            seen.append((list(velocity), depth))
            return super().update(velocity, normal, depth, dt)

    monkeypatch.setattr(simulation, "SlipDirection", Spy)
    sim = Simulation(sc)
    log = sim.run(0.05)
    kin = sc.robot.kinematics(log.q[-1], log.v[-1])
    assert len(sim._slip) == 2
    for j, (velocity, _) in zip(sorted(sim._slip), seen[-len(sim._slip) :], strict=True):
        c = sc.channels[j].contact
        assert np.allclose(velocity, kin.point_velocity(c.frame_id, c.point), atol=1e-12)
    kin0 = sc.robot.kinematics(sc.q0, np.zeros(sc.robot.nv))
    sc.plant.reset(simulation.PlantState.initial(sc.q0))
    penetration = {f.geometry: f.penetration for f in sc.plant.true_contact_forces()}
    geometry = {c.name: c.geometry for c in sc.spec.contacts}
    for ch in sc.channels:
        expected = penetration[geometry[ch.contact.name]]
        assert expected > 0.0  # preloaded
        assert -ch.tracker(kin0) == pytest.approx(expected, rel=1e-6, abs=1e-9)


def test_seed_sweep_benchmark_runs_and_counts_the_steps(capsys, benchmark_script):
    mod = benchmark_script("scenario_seeds")
    args = ["puma560_two_contacts_ideal", "--seeds", "1", "2", "--duration", "1.6"]
    assert mod.main(args) == 0
    out = capsys.readouterr().out
    assert out.count("seed ") == 2
    assert "all seeds: 2 of 2 steps settle within 0.35 s" in out  # the table step at 1 s


def test_seed_sweep_sensing_bounds_replace_what_the_controller_reads(benchmark_script):
    """noise-free: no noise and no fusion; true-model: fused = noise-free reading + L[noise]."""
    mod = benchmark_script("scenario_seeds")
    name = "puma560_three_contacts_static"
    quiet = mod.build(name, "analytic", 1, "noise-free")
    assert all(ch.fusion is None for ch in quiet.channels)
    assert quiet.spec.plant.noise.variance == 0.0
    log = Simulation(quiet).run(0.1)
    # a six-axis sensor's channel reads the projection of its (noise-free) wrench
    assert np.allclose(log.f_measured, log.f_reading, rtol=0.0, atol=1e-9)
    exact = mod.build(name, "analytic", 1, "true-model", offset_time_constant=30.0)
    assert all(isinstance(ch.fusion, mod.TrueModelFusion) for ch in exact.channels)
    log = Simulation(exact).run(0.4)
    # the first reading's noise (σ ≈ 0.8 N) is averaged out: the running mean of 200 samples;
    # the exact model of a channel resolved from a six-axis wrench is its own normal force
    assert np.abs(log.f_fused[-50:] - log.f_true[-50:]).max() < 0.25
    assert np.abs(log.f_measured[-50:] - log.f_reading[-50:]).max() > 1.0  # the raw noise


def test_a_second_run_starts_from_the_same_contact_points():
    """run() re-estimates every sliding contact point at q0, so a rerun repeats the first run."""
    sc = build_scenario("puma560_three_contacts_moving")
    sim = Simulation(sc)
    first = sim.run(0.3)
    second = sim.run(0.3)
    assert np.array_equal(first.contact_points, second.contact_points)
    assert np.array_equal(first.tau, second.tau)
