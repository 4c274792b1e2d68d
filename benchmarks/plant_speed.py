"""Speed of the plant: simulated seconds per wall second (real-time factor, RTF ≥ 1 = real time).

The PUMA560 three-contact world of paper §4.2 (forearm on its surface, two tool tips on table and
board; surfaces 3 × stiffer than the controller's k̂_s, friction 0.3, force noise 0.6 → 100 N²),
physics at 5 kHz under a 500 Hz controller. Two modes:

- ``plant`` (default): the bundled plant with a simple torque controller written here (gravity
  compensation + J_cᵀ f_cmd on the three contact normals, joint damping, joint 4 on a sinusoid so
  all contacts slide, link-3 point re-estimated every tick). Any controller can be passed to
  :func:`run` as a callable ``controller(reading, f_measured) -> tau``.
- ``scenario``: the project's closed loop (:mod:`wbc.simulation`) on a bundled scenario with the
  analytic or hierarchical-QP controller, e.g. ``--scenario puma560_three_contacts_moving
  --controller hqp``.

Reports medians over ``--repeats`` runs (speed shifts ≈ 1.3×: docs/performance.md §3.5) and the
split of a tick: in the plant mode plant vs controller; in the scenario mode the plant's physics
substeps (``plant.step``), the whole-body controller's solve, the loop's own per-tick work inside
the controller time (kinematics, contact trackers, six-axis contact-force estimation, fusion,
force controllers, problem stacking) and the rest of the tick (the run log, the plant's
readings, the loss events).

Each mode runs on the bundled plant or on MuJoCo (``--plant mujoco``, ``pip install
wbc[mujoco]``). ``--compare`` runs every bundled PUMA scenario over its whole duration on both
plants (same scenario, same seed, same controller) and prints a markdown table of the metrics and
of the whole-process speed, the README's plant comparison.

    python benchmarks/plant_speed.py
    python benchmarks/plant_speed.py --plant mujoco
    python benchmarks/plant_speed.py --scenario puma560_three_contacts_moving --controller hqp
    python benchmarks/plant_speed.py --compare
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from wbc import robots
from wbc.estimation import CapsulePlaneEstimator
from wbc.plant import (
    EnvironmentForceSensor,
    ForceChannel,
    ForceNoise,
    JointReading,
    PinocchioPlant,
    Plane,
    PlantState,
    WristForceSensor,
    from_robot_info,
)

Controller = Callable[[JointReading, NDArray[np.float64]], NDArray[np.float64]]
TOOLS = ("table_tip", "board_tip")


PLANTS = ("bundled", "mujoco")
PUMA_SCENARIOS = (
    "puma560_two_contacts_ideal",
    "puma560_three_contacts_static_ideal",
    "puma560_three_contacts_moving_ideal",
    "puma560_two_contacts",
    "puma560_three_contacts_static",
    "puma560_three_contacts_moving",
)


def three_contact_plant(
    physics_rate: float = 5000.0, control_rate: float = 500.0, engine: str = "bundled"
):
    """The §4.2 world: the plant, the controller's robot model, and the pair list."""
    robot = robots.load("puma560")
    exp = robot.info.experiments["three_contacts"]
    surfaces = [
        Plane(
            name=s["name"],
            point=s["point"],
            normal=s["normal"],
            stiffness=3.0 * s["stiffness_paper"],
            damping=30.0,
            friction=0.3,
        )
        for s in exp["surfaces"]
    ]
    pairs = [(c["geometry"], c["surface"]) for c in exp["contacts"]]
    noise = ForceNoise(variance=0.6, sliding_variance=100.0, sliding_speed_ref=0.01)
    channels = [
        ForceChannel(s, g, s, "wrist" if g in TOOLS else "env", noise=noise) for g, s in pairs
    ]
    if engine == "mujoco":
        from wbc.plant.mujoco import MujocoPlant

        factory = MujocoPlant.from_robot
    else:
        factory = PinocchioPlant.from_robot
    plant = factory(
        robot,
        mass_scale=1.1,
        geometries=[from_robot_info(dict(g)) for g in robot.info.contact_geometry],
        surfaces=surfaces,
        pairs=pairs,
        channels=channels,
        sensors=[WristForceSensor("wrist", TOOLS), EnvironmentForceSensor("env", "link3_surface")],
        physics_rate=physics_rate,
        control_rate=control_rate,
        seed=1,
    )
    plant.reset(PlantState.initial(robot.pose("three_contacts")))
    return plant, robot.copy(), pairs, surfaces


def simple_controller(plant: Any, robot, pairs, surfaces) -> Controller:
    """Gravity compensation + J_cᵀ f_cmd (−8 N per contact) + damping + joint 4 sinusoid."""
    capsule = next(
        from_robot_info(dict(g)) for g in robot.info.contact_geometry if g["name"] == "forearm"
    )
    by_name = {s.name: s for s in surfaces}
    estimator = CapsulePlaneEstimator(capsule, by_name["link3_surface"], plant.line_contact_band)
    link3 = robot.frame_id(capsule.frame)
    tips = {g: robot.frame_id(g) for g in TOOLS}
    q0 = robot.pose("three_contacts")
    T = plant.control_period
    tick = [0]

    def controller(reading: JointReading, f_measured: NDArray[np.float64]) -> NDArray:
        kin = robot.kinematics(reading.q, reading.v)
        est = estimator.estimate_from_kinematics(kin, link3)
        tau = kin.g - 3.0 * reading.v
        for g, s in pairs:
            if g == "forearm":
                J = kin.point_jacobian(link3, est.point_frame)
            else:
                J = kin.point_jacobian(tips[g], np.zeros(3))
            tau += (by_name[s].normal @ J) * -8.0
        q4 = q0[3] + 0.15 * np.sin(2 * np.pi * 0.25 * tick[0] * T)
        tau[3] += 100.0 * (q4 - reading.q[3]) - 10.0 * reading.v[3]
        tick[0] += 1
        return tau

    return controller


def run(plant: Any, controller: Controller, duration: float = 2.0) -> tuple[float, float, float]:
    """Closed loop for ``duration`` [s]: (RTF, plant µs per tick, controller µs per tick)."""
    n = round(duration / plant.control_period)
    reading = plant.joint_reading()
    t_plant = t_ctrl = 0.0
    clock = time.perf_counter
    start = clock()
    for _ in range(n):
        t0 = clock()
        tau = controller(reading, plant.measured_forces())
        t1 = clock()
        reading = plant.step(tau)
        t2 = clock()
        t_ctrl += t1 - t0
        t_plant += t2 - t1
    wall = clock() - start
    return n * plant.control_period / wall, 1e6 * t_plant / n, 1e6 * t_ctrl / n


def build(name: str, controller: str | None, engine: str) -> Any:
    """A bundled scenario with ``plant.engine`` set to ``engine``."""
    from wbc.config import load_scenario, with_overrides
    from wbc.scenario import build_scenario

    loaded = with_overrides(load_scenario(name), {"plant.engine": ("--plant", engine)})
    return build_scenario(loaded, controller=controller)


def run_scenario(
    name: str, controller: str | None, duration: float | None, engine: str = "bundled"
) -> tuple[float, float, float]:
    """The project's closed loop on a bundled scenario: (RTF, plant µs/tick, controller µs/tick).

    The plant time is measured by wrapping ``plant.step``; the controller time is the log's
    median ``controller_time_us``; the rest of the tick is the loop's own work.
    """
    rtf, us_plant, us_ctrl, _ = run_scenario_log(name, controller, duration, engine)
    return rtf, us_plant, us_ctrl


def run_scenario_log(
    name: str, controller: str | None, duration: float | None, engine: str = "bundled"
) -> tuple[float, float, float, Any]:
    """:func:`run_scenario` and the run's log (``duration`` None: the scenario's own)."""
    rtf, split, log = run_scenario_split(name, controller, duration, engine)
    return rtf, split["plant"], float(np.median(log.controller_time_us)), log


#: the parts of a closed-loop tick :func:`run_scenario_split` reports, in µs per tick
SPLIT = ("plant", "solve", "loop_in_controller_time", "rest", "tick")


def run_scenario_split(
    name: str, controller: str | None, duration: float | None, engine: str = "bundled"
) -> tuple[float, dict[str, float], Any]:
    """One closed-loop run: (RTF, the mean µs per tick of each part of :data:`SPLIT`, log).

    ``plant`` is ``plant.step`` (the physics substeps and the sensors); ``solve`` the whole-body
    controller's ``solve``; ``loop_in_controller_time`` the rest of the log's
    ``controller_time_us`` (kinematics, trackers, contact-force estimation, fusion, force
    controllers, stacking); ``rest`` what is left of the tick (the run log, the plant's
    readings); ``tick`` the whole tick.
    """
    from wbc.simulation import Simulation

    scenario = build(name, controller, engine)
    spent = {"plant": 0.0, "solve": 0.0}

    def timed(key: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        def call(*args: Any) -> Any:
            t0 = time.perf_counter()
            out = fn(*args)
            spent[key] += time.perf_counter() - t0
            return out

        return call

    plant, ctrl = scenario.plant, scenario.controller
    plant.step = timed("plant", plant.step)  # type: ignore[method-assign]
    ctrl.solve = timed("solve", ctrl.solve)
    sim = Simulation(scenario)
    start = time.perf_counter()
    log = sim.run(duration)
    wall = time.perf_counter() - start
    if log.meta.get("aborted"):
        print(f"  (run aborted: {log.meta['aborted']})")
    n = max(log.n, 1)
    simulated = n / scenario.spec.control_rate
    ctrl_time = float(np.sum(log.controller_time_us)) / n
    split = {key: 1e6 * value / n for key, value in spent.items()}
    split["loop_in_controller_time"] = ctrl_time - split["solve"]
    split["tick"] = 1e6 * wall / n
    split["rest"] = split["tick"] - split["plant"] - ctrl_time
    return simulated / wall, split, log


def _fmt(x: float | None, spec: str) -> str:
    return "—" if x is None else format(x, spec)


def _span(times: list[float | None]) -> str:
    settled = [t for t in times if t is not None]
    return f"{min(settled):.3f}–{max(settled):.3f}" if settled else "—"


def compare(controller: str | None, settle_bound_s: float = 0.35) -> str:
    """Both plants on every bundled PUMA scenario, whole runs: a markdown table of the metrics.

    The headline is the plant's true normal force (:func:`wbc.report.true_force_metrics`: 5 %
    band, 50-sample centred mean, steady error over the second half of every constant-force
    segment), the noise-free sensor reading's settling and coupling beside it.
    """
    from wbc.report import compute_metrics

    rows = [
        "| scenario | plant | true force: steps settled ≤ "
        f"{settle_bound_s:g} s | settling [s] | worst overshoot [%] | worst segment error [N] "
        "| worst coupling [% of step] | sensor reading: settling [s], worst coupling [%] "
        "| contact lost [ticks] | RTF |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name in PUMA_SCENARIOS:
        for engine in PLANTS:
            rtf, _, _, log = run_scenario_log(name, controller, None, engine)
            if log.meta.get("aborted"):
                rows.append(f"| `{name}` | {engine} | aborted: {log.meta['aborted'][:60]} ||||||||")
                continue
            channels = compute_metrics(log)["channels"].values()
            true = [c["true_force"] for c in channels]
            steps = [s for c in true for s in c["steps"]]
            times = [s["settling_time_s"] for s in steps]
            ok = sum(1 for t in times if t is not None and t <= settle_bound_s)
            overshoot = max((s["overshoot_percent"] or 0.0 for s in steps), default=None)
            errors = [c["steady_state_error_max_N"] for c in true]
            sse = max((e for e in errors if e is not None), default=None)
            coupling = max(c["peak_coupling_percent_of_step"] for c in true)
            reading = [s["settling_time_s"] for c in channels for s in c["steps"]]
            reading_coupling = max(c["peak_coupling_percent_of_step"] for c in channels)
            lost = int(np.asarray(log.contact_lost).any(axis=1).sum())
            rows.append(
                f"| `{name}` | {engine} | {ok} of {len(steps)} | {_span(times)} | "
                f"{_fmt(overshoot, '.1f')} | {_fmt(sse, '.2f')} | {coupling:.1f} | "
                f"{_span(reading)}, {reading_coupling:.1f} | {lost} | {rtf:.2f} |"
            )
            print(rows[-1], flush=True)
    return "\n".join(rows)


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--duration", type=float, default=2.0, help="simulated time per run [s]")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--physics-rate", type=float, default=5000.0, help="[Hz]")
    ap.add_argument("--control-rate", type=float, default=500.0, help="[Hz]")
    ap.add_argument("--scenario", default=None, help="bundled scenario (closed loop of wbc)")
    ap.add_argument("--controller", default=None, help="analytic | hqp (scenario mode)")
    ap.add_argument("--plant", choices=PLANTS, default="bundled", help="the simulator")
    ap.add_argument(
        "--compare", action="store_true", help="every PUMA scenario on both plants: a table"
    )
    ap.add_argument("--json", default=None, help="scenario mode: write the split to this file")
    args = ap.parse_args(argv)
    if args.compare:
        print(compare(args.controller))
        return 0
    if args.scenario:
        runs = [
            run_scenario_split(args.scenario, args.controller, args.duration, args.plant)
            for _ in range(args.repeats)
        ]
        rtf = float(np.median([r[0] for r in runs]))
        split = {key: float(np.median([r[1][key] for r in runs])) for key in SPLIT}
        print(
            f"{args.scenario} [{args.controller or 'default'}, {args.plant}]: "
            f"RTF median {rtf:.2f} simulated s per wall s "
            f"(runs: {', '.join(f'{r[0]:.2f}' for r in runs)})\n"
            f"  per tick (µs, median of the runs' means): plant substeps {split['plant']:.0f}, "
            f"controller solve {split['solve']:.0f}, loop work in the controller time "
            f"{split['loop_in_controller_time']:.0f}, rest {split['rest']:.0f}; "
            f"whole tick {split['tick']:.0f}"
        )
        if args.json:
            Path(args.json).write_text(json.dumps({"rtf": rtf, "us_per_tick": split}, indent=2))
        return 0
    rows = []
    for _ in range(args.repeats):
        plant, robot, pairs, surfaces = three_contact_plant(
            args.physics_rate, args.control_rate, args.plant
        )
        rows.append(run(plant, simple_controller(plant, robot, pairs, surfaces), args.duration))
    rtf, us_plant, us_ctrl = np.median(np.array(rows), axis=0)
    n_sub = round(args.physics_rate / args.control_rate)
    print(
        f"PUMA three contacts on the {args.plant} plant, {args.physics_rate:g} Hz physics / "
        f"{args.control_rate:g} Hz control, simple torque controller:\n"
        f"  RTF median {rtf:.2f} simulated s per wall s (runs: "
        f"{', '.join(f'{r[0]:.2f}' for r in rows)})\n"
        f"  plant {us_plant:.0f} µs per tick ({us_plant / n_sub:.1f} µs per substep), "
        f"controller {us_ctrl:.0f} µs per tick"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
