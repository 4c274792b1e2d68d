r"""Per-tick time of the whole-body controllers, split by stage, with a peer and a machine floor.

A tick is everything a controller step costs from a new state: the kinematics snapshot
(pinocchio), stacking contacts and tasks, building the problem, and the solve. Everything that is
compared runs interleaved on the same state sequence in one process (a machine's speed can shift by
~1.3× every second or so, docs/performance.md §3.5: only same-run comparisons mean anything);
medians in µs.

Sections:

* ``puma560_three_contacts`` — the static three-contact scenario: the analytic controller and the
  hierarchical QP (its default: eq. (25) when no bound binds, the exact torque-box solver when one
  does), each tick split into kinematics / stack_contacts /
  stack_tasks / build_problem / solve; ``floor_us`` is one ``pinocchio.computeAllTerms`` on the
  same model in the same loop (a machine-speed anchor: it is what one call of pinocchio's largest
  batch costs here).
* ``talos_standing_hand`` — TALOS on two rigid feet with one hand force row at the top (a point
  contact on the left gripper, normal +z, measured force −20 N, f* = 0), CoM and posture tasks,
  torque limits: the project's hierarchical QP against PlaCo's ``DynamicsSolver`` on the closest
  equivalent problem — the feet as planar contacts, the hand as a hard z-position task (the force
  row's acceleration) plus the measured force as an external wrench, CoM and posture as soft tasks
  of weight 1 each (PlaCo's posture weight is 1, the weight of every row of the project's single
  motion level), torque limits on. Same states, PlaCo's own kinematics update included. ``hqp``
  is the default τ-eliminated formulation, ``hqp_full`` the (q̈, τ, f_s) one (every other tick);
  printed: median, p10, p90, the median per-tick ratio to PlaCo, QP levels per tick and the
  proxsuite cold restarts (warm solves that failed and were redone cold).
* ``closed_loop`` — every bundled scenario, both controllers, a short run each: the median of
  ``log.controller_time_us`` as the simulation loop logs it.
* ``--compare REV`` — the three-contact tick of this tree against the package as it was at git
  revision REV (extracted to a temporary folder and imported as ``wbc_ref``), interleaved state by
  state, stage by stage, with a check that both build the same problem (1e-12).

Run (one core, BLAS threads = 1)::

    OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 taskset -c 1 \
        .venv/bin/python benchmarks/controller_tick.py --ticks 3000 --json out/tick.json

"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
import pinocchio as pin

from wbc.contacts import Contact
from wbc.controllers.analytic import AnalyticController
from wbc.errors import ConfigError
from wbc.problem import build_problem, stack_contacts, stack_tasks
from wbc.qp import HierarchicalQPController, Support
from wbc.robots import example_robot_data_dir, load
from wbc.scenario import build_scenario
from wbc.tasks import CoMTask, PostureTask

STAGES = ("kinematics", "stack_contacts", "stack_tasks", "build_problem", "solve")
THREE_CONTACTS = "puma560_three_contacts_static"
HAND_FORCE_N = -20.0  # measured hand force (pressing on a table) [N]


def _sinusoid(n: int, size: int, amp: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Offsets and their rates for n ticks at 1 kHz: a small smooth motion, shape (n, size)."""
    rng = np.random.default_rng(seed)
    a = amp * rng.uniform(0.5, 1.0, size)
    w = 2 * np.pi * rng.uniform(0.3, 1.0, size)
    t = np.arange(n)[:, None] * 1e-3
    return a * np.sin(w * t), a * w * np.cos(w * t)


def _timed_tick(robot, contacts, tasks, solve, q, v, t, f_star_c, f_hat, out: np.ndarray) -> None:
    """One tick, stage times [µs] into ``out`` (len(STAGES),)."""
    t0 = time.perf_counter()
    kin = robot.kinematics(q, v)
    t1 = time.perf_counter()
    cs = stack_contacts(contacts, kin)
    t2 = time.perf_counter()
    ms = stack_tasks(tasks, kin, t)
    t3 = time.perf_counter()
    problem = build_problem(kin, cs, ms, f_star_c, f_hat)
    t4 = time.perf_counter()
    solve(problem)
    t5 = time.perf_counter()
    out[:] = (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4)
    out *= 1e6


def _medians(x: np.ndarray, skip: int) -> dict[str, float]:
    x = x[skip:]
    res = {f"{s}_us": float(np.median(x[:, i])) for i, s in enumerate(STAGES)}
    total = x.sum(axis=1)
    res["tick_us"] = float(np.median(total))
    res["tick_p10_us"] = float(np.percentile(total, 10))
    res["tick_p90_us"] = float(np.percentile(total, 90))
    res["tick_p99_us"] = float(np.percentile(total, 99))
    return res


def puma560_three_contacts(ticks: int) -> dict[str, object]:
    """Analytic and HQP ticks on the three-contact scenario, interleaved with the floor."""
    scn = build_scenario(THREE_CONTACTS, controller="analytic")
    robot = scn.robot
    contacts = [ch.contact for ch in scn.channels]
    tasks = scn.tasks
    kin0 = robot.kinematics(scn.q0, np.zeros(robot.nv))
    for task in tasks:
        task.reset(kin0)
    hqp = build_scenario(THREE_CONTACTS, controller="hqp").controller
    ctrls: dict[str, Callable] = {
        "analytic": AnalyticController(
            robot, contact_rank=hqp.contact_rank, motion_rank=hqp.motion_rank
        ).solve,
        "hqp": hqp.solve,
    }
    m = sum(c.n_rows for c in contacts)
    f_star_c = np.zeros(m)
    f_hat = np.full(m, -5.0)
    dq, dv = _sinusoid(ticks, robot.nv, 0.02, 0)
    model, data = robot.model, robot.model.createData()
    times = {k: np.empty((ticks, len(STAGES))) for k in ctrls}
    floor = np.empty(ticks)
    names = [*ctrls, "floor"]
    for i in range(ticks):
        q, v = scn.q0 + dq[i], dv[i]
        for k in names[i % 3 :] + names[: i % 3]:
            if k == "floor":
                t0 = time.perf_counter()
                pin.computeAllTerms(model, data, q, v)
                floor[i] = (time.perf_counter() - t0) * 1e6
            else:
                _timed_tick(robot, contacts, tasks, ctrls[k], q, v, i * 1e-3, f_star_c, f_hat,
                            times[k][i])  # fmt: skip
    skip = min(200, ticks // 10)
    out: dict[str, object] = {k: _medians(x, skip) for k, x in times.items()}
    out["floor_us"] = float(np.median(floor[skip:]))
    return out


def _placo_talos(robot, hand_frame: str):
    """PlaCo's DynamicsSolver on TALOS: planar feet, hand z task + wrench, CoM, posture."""
    import placo

    urdf = example_robot_data_dir() / "talos_data" / "robots" / "talos_reduced.urdf"
    text = urdf.read_text()
    # PlaCo loads every mesh it is given; the dynamics need none
    text = re.sub(r"<collision\b.*?</collision>", "", text, flags=re.S)
    text = re.sub(r"<visual\b.*?</visual>", "", text, flags=re.S)
    probot = placo.RobotWrapper(str(urdf.parent), placo.Flags.ignore_collisions, text)
    if list(probot.model.names) != list(robot.model.names):
        raise RuntimeError("PlaCo's TALOS model orders its joints differently from wbc's")
    return placo, probot


def talos_standing_hand(ticks: int, with_full: bool = True) -> dict[str, object]:
    """The project's HQP tick and PlaCo's DynamicsSolver on the same TALOS states.

    ``hqp`` is the default τ-eliminated formulation (variables q̈ and f_s); ``hqp_full``
    (``with_full``) the (q̈, τ, f_s) formulation, timed on every other tick only (it is slow).
    """
    robot = load("talos", visuals=False)
    hand = "gripper_left_base_link"
    q0 = robot.pose("half_sitting")
    supports = [Support("left", "left_sole_link"), Support("right", "right_sole_link")]
    ctrl = HierarchicalQPController(robot, supports=supports)
    full = HierarchicalQPController(robot, supports=supports, eliminate_tau=False)
    analytic = AnalyticController(robot, supports=supports)  # support-consistent, same metric
    contacts = [Contact("hand", robot, hand, [0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 5000.0)]
    tasks = [CoMTask("com", robot), PostureTask("posture", robot)]
    kin0 = robot.kinematics(q0, np.zeros(robot.nv))
    for task in tasks:
        task.reset(kin0)
    f_star_c = np.zeros(1)
    f_hat = np.full(1, HAND_FORCE_N)

    placo, probot = _placo_talos(robot, hand)
    solver = placo.DynamicsSolver(probot)
    solver.mask_fbase(False)
    solver.enable_torque_limits(True)
    probot.state.q = q0.copy()
    probot.state.qd = np.zeros(robot.nv)
    probot.update_kinematics()
    for sole in ("left_sole_link", "right_sole_link"):
        foot = solver.add_frame_task(sole, probot.get_T_world_frame(sole))
        foot.configure(sole, "hard", 1.0, 1.0)
        contact = solver.add_planar_contact(foot)
        contact.length, contact.width, contact.mu = 0.2, 0.1, 0.6
    hand_task = solver.add_position_task(hand, probot.get_T_world_frame(hand)[:3, 3])
    hand_task.mask.set_axises("z")
    hand_task.configure("hand", "hard", 1.0)
    wrench = solver.add_external_wrench_contact(hand, "world")
    wrench.w_ext = np.array([0.0, 0.0, -HAND_FORCE_N, 0.0, 0.0, 0.0])  # the force on the robot
    com = solver.add_com_task(probot.com_world())
    com.configure("com", "soft", 1.0)
    posture = solver.add_joints_task()
    posture.set_joints({name: float(q0[robot.joint_q_index(name)])
                        for name in robot.actuated_joint_names})  # fmt: skip
    posture.configure("posture", "soft", 1.0)

    dq, dv = _sinusoid(ticks, robot.nu, 0.02, 1)
    ours = np.empty((ticks, len(STAGES)))
    theirs = np.empty((ticks, len(STAGES)))  # the (q̈, τ, f_s) formulation, every other tick
    theirs[:] = np.nan
    peer = np.empty(ticks)
    closed = np.empty((ticks, len(STAGES)))  # the analytic controller on the same states
    qp_levels = 0
    n_full = 0
    for i in range(ticks):
        q = q0.copy()
        q[7:] += dq[i]
        v = np.zeros(robot.nv)
        v[6:] = dv[i]
        # every variant takes every place in the tick in turn (what runs right after PlaCo or
        # proxsuite pays for their cache and AVX state, docs/performance.md §3.3)
        order = [0, 1, 3] if not with_full or i % 2 else [0, 1, 2, 3]
        n_full += len(order) == 4
        shift = (i // 2) % len(order)
        for k in order[shift:] + order[:shift]:
            if k == 0:
                _timed_tick(robot, contacts, tasks, ctrl.solve, q, v, i * 1e-3, f_star_c, f_hat,
                            ours[i])  # fmt: skip
                sol = ctrl.last_solution
                levels = sol.levels if sol is not None else ()
                qp_levels += sum(not lv.status.startswith("closed") for lv in levels)
            elif k == 2:
                _timed_tick(robot, contacts, tasks, full.solve, q, v, i * 1e-3, f_star_c, f_hat,
                            theirs[i])  # fmt: skip
            elif k == 3:
                _timed_tick(robot, contacts, tasks, analytic.solve, q, v, i * 1e-3, f_star_c,
                            f_hat, closed[i])  # fmt: skip
            else:
                t0 = time.perf_counter()
                probot.state.q = q
                probot.state.qd = v
                probot.update_kinematics()
                solver.solve(False)
                peer[i] = (time.perf_counter() - t0) * 1e6
    skip = min(200, ticks // 10)
    res: dict[str, object] = {"hqp": _medians(ours, skip), "analytic": _medians(closed, skip)}
    if with_full:
        rows = theirs[skip:]
        res["hqp_full"] = _medians(rows[~np.isnan(rows[:, 0])], 0)
    res["placo_us"] = float(np.median(peer[skip:]))
    res["placo_p10_us"] = float(np.percentile(peer[skip:], 10))
    res["placo_p90_us"] = float(np.percentile(peer[skip:], 90))
    total = ours[skip:].sum(axis=1)
    res["ratio_to_placo"] = float(np.median(total / peer[skip:]))
    # on a loaded machine most ticks absorb a preemption somewhere: the ratio of the fast
    # tenths is the less disturbed comparison
    res["ratio_p10_to_placo"] = float(np.percentile(total, 10) / res["placo_p10_us"])
    res["qp_levels_per_tick"] = qp_levels / ticks
    be = ctrl.backend
    res["cold_restarts"] = int(getattr(be, "cold_restarts", 0))
    res["qp_solves"] = int(getattr(be, "solves", 0))
    res["posture_weight"] = 1.0
    return res


def closed_loop(duration: float) -> dict[str, dict[str, float | None]]:
    """Median controller time per tick [µs] of every bundled scenario, as the loop logs it."""
    from wbc.simulation import Simulation

    root = Path(__file__).resolve().parents[1] / "tasks"
    out: dict[str, dict[str, float | None]] = {}
    for path in sorted(root.glob("*.yaml")):
        res: dict[str, float | None] = {}
        for controller in ("analytic", "hqp"):
            try:
                scn = build_scenario(path.stem, controller=controller)
            except ConfigError as exc:  # e.g. a support switch, which only the hqp can ramp
                print(f"closed_loop {path.stem} --controller {controller}: not run ({exc})")
                res[f"{controller}_us"] = None
                continue
            log = Simulation(scn).run(duration=duration)
            res[f"{controller}_us"] = float(np.median(log.controller_time_us))
        out[path.stem] = res
    return out


def _import_revision(rev: str):
    """The ``wbc`` package of git revision ``rev``, importable as ``wbc_ref``."""
    import importlib
    import subprocess
    import tempfile

    repo = Path(__file__).resolve().parents[1]
    dest = Path(tempfile.mkdtemp(prefix="wbc_ref_"))
    archive = subprocess.run(
        ["git", "-C", str(repo), "archive", rev, "wbc"], check=True, capture_output=True
    ).stdout
    subprocess.run(["tar", "x", "-C", str(dest)], input=archive, check=True)
    (dest / "wbc").rename(dest / "wbc_ref")
    for path in (dest / "wbc_ref").rglob("*.py"):
        text = path.read_text()
        text = re.sub(r"\bfrom wbc\.", "from wbc_ref.", text)
        text = re.sub(r"\bfrom wbc import", "from wbc_ref import", text)
        text = re.sub(r"\bimport wbc\.", "import wbc_ref.", text)
        text = re.sub(r"\"wbc\.", '"wbc_ref.', text)  # module names in strings (KERNEL_MODULES)
        path.write_text(text)
    for data in ("robots", "tasks"):  # robots.py finds them next to the package
        (dest / data).symlink_to(repo / data)
    sys.path.insert(0, str(dest))
    return importlib.import_module("wbc_ref.scenario"), importlib.import_module("wbc_ref.problem")


def compare_with_revision(rev: str, ticks: int) -> dict[str, dict[str, dict[str, float]]]:
    """Stage times of this tree and of revision ``rev``, interleaved on the same states."""
    import wbc.problem
    import wbc.scenario

    ref_scenario, ref_problem = _import_revision(rev)
    setups = {}
    for label, scenario, problem in (
        ("this tree", wbc.scenario, wbc.problem),
        (rev, ref_scenario, ref_problem),
    ):
        scn = scenario.build_scenario(THREE_CONTACTS, controller="analytic")
        hqp = scenario.build_scenario(THREE_CONTACTS, controller="hqp")
        kin0 = scn.robot.kinematics(scn.q0, np.zeros(scn.robot.nv))
        for task in scn.tasks:
            task.reset(kin0)
        for task in hqp.tasks:
            task.reset(kin0)
        setups[label] = (scn, problem, {"analytic": scn.controller, "hqp": hqp.controller})
    scn0 = setups["this tree"][0]
    m = sum(ch.contact.n_rows for ch in scn0.channels)
    f_star_c, f_hat = np.zeros(m), np.full(m, -5.0)
    dq, dv = _sinusoid(ticks, scn0.robot.nv, 0.02, 0)
    runs = [(label, k) for label in setups for k in ("analytic", "hqp")]
    times = {r: np.empty((ticks, len(STAGES))) for r in runs}
    built: dict[str, object] = {}
    pc = time.perf_counter
    for i in range(ticks):
        q, v, t = scn0.q0 + dq[i], dv[i], i * 1e-3
        for label, k in runs[i % 4 :] + runs[: i % 4]:
            scn, problem, ctrls = setups[label]
            contacts = [ch.contact for ch in scn.channels]
            t0 = pc()
            kin = scn.robot.kinematics(q, v)
            t1 = pc()
            cs = problem.stack_contacts(contacts, kin)
            t2 = pc()
            ms = problem.stack_tasks(scn.tasks, kin, t)
            t3 = pc()
            p = problem.build_problem(kin, cs, ms, f_star_c, f_hat)
            t4 = pc()
            ctrls[k].solve(p)
            t5 = pc()
            times[label, k][i] = (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4)
            built[label] = p
        if i % 500 == 0:
            a, b = (built[label] for label in setups)
            for x, y in (
                (a.contact.J, b.contact.J),
                (a.contact.drift, b.contact.drift),
                (a.contact.velocity, b.contact.velocity),
                (a.motion.J, b.motion.J),
                (a.motion.drift, b.motion.drift),
                (a.motion.f_star, b.motion.f_star),
                (a.kin.A, b.kin.A),
                (a.kin.b, b.kin.b),
            ):
                np.testing.assert_allclose(x, y, rtol=0, atol=1e-12)
    skip = min(200, ticks // 10)
    out: dict[str, dict[str, dict[str, float]]] = {}
    for label, k in runs:
        out.setdefault(label, {})[k] = _medians(times[label, k] * 1e6, skip)
    return out


def _print_split(title: str, res: dict[str, dict[str, float]]) -> None:
    print(f"\n{title}: median µs per stage (same run, interleaved)")
    head = "".join(f"{s:>16}" for s in STAGES)
    print(f"{'variant':<10}{head}{'tick':>10}{'p10':>8}{'p90':>8}")
    for k, r in res.items():
        if isinstance(r, dict):
            cells = "".join(f"{r[s + '_us']:>16.1f}" for s in STAGES)
            print(f"{k:<10}{cells}{r['tick_us']:>10.1f}{r['tick_p10_us']:>8.1f}"
                  f"{r['tick_p90_us']:>8.1f}")  # fmt: skip


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark, print the tables and optionally write the JSON summary."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=3000, help="ticks per interleaved section")
    ap.add_argument("--closed-loop-s", type=float, default=1.5, help="simulated s per run")
    ap.add_argument("--skip", nargs="*", default=[], choices=["puma", "talos", "closed_loop"])
    ap.add_argument("--json", type=str, default=None, help="write the summary to this file")
    ap.add_argument("--compare", metavar="REV", default=None, help="also time wbc at git REV")
    args = ap.parse_args(argv)
    summary: dict[str, object] = {}
    if args.compare:
        res = compare_with_revision(args.compare, args.ticks)
        for k, r in res.items():
            _print_split(f"puma560_three_contacts, {k} ({args.ticks} ticks)", r)
        summary["compare"] = {"revision": args.compare, **res}
    if "puma" not in args.skip:
        res = puma560_three_contacts(args.ticks)
        _print_split(f"puma560_three_contacts ({args.ticks} ticks)", res)
        floor = res["floor_us"]
        ratios = {k: res[k]["tick_us"] / floor for k in ("analytic", "hqp")}
        print(f"floor (pinocchio.computeAllTerms): {floor:.1f} µs; tick / floor: analytic "
              f"{ratios['analytic']:.1f}, hqp {ratios['hqp']:.1f}")  # fmt: skip
        summary["puma560_three_contacts"] = {
            "analytic_us": res["analytic"]["tick_us"],
            "hqp_us": res["hqp"]["tick_us"],
            "floor_us": floor,
            "analytic_per_floor": ratios["analytic"],
            "hqp_per_floor": ratios["hqp"],
            "split_us": {k: res[k] for k in ("analytic", "hqp")},
        }
    if "talos" not in args.skip:
        res = talos_standing_hand(args.ticks)
        _print_split(f"talos_standing_hand ({args.ticks} ticks)", res)
        print(f"PlaCo DynamicsSolver (posture weight {res['posture_weight']:g}): "
              f"{res['placo_us']:.1f} µs (p90 {res['placo_p90_us']:.1f}); hqp p90 "
              f"{res['hqp']['tick_p90_us']:.1f} µs; median per-tick ratio hqp / PlaCo "
              f"{res['ratio_to_placo']:.2f}; QP levels per tick "
              f"{res['qp_levels_per_tick']:.3f}; proxsuite cold restarts "
              f"{res['cold_restarts']} of {res['qp_solves']} solves")  # fmt: skip
        summary["talos_standing_hand"] = {
            "hqp_us": res["hqp"]["tick_us"],
            "hqp_p90_us": res["hqp"]["tick_p90_us"],
            "hqp_full_us": res["hqp_full"]["tick_us"] if "hqp_full" in res else None,
            "placo_us": res["placo_us"],
            "placo_p90_us": res["placo_p90_us"],
            "ratio_to_placo": res["ratio_to_placo"],
            "qp_levels_per_tick": res["qp_levels_per_tick"],
            "cold_restarts": res["cold_restarts"],
            "qp_solves": res["qp_solves"],
            "posture_weight": res["posture_weight"],
            "split_us": {k: res[k] for k in ("hqp", "hqp_full") if k in res},
            "analytic_us": res["analytic"]["tick_us"],
        }
    if "closed_loop" not in args.skip:
        res = closed_loop(args.closed_loop_s)
        print(f"\nclosed loop ({args.closed_loop_s:g} s each): median controller time per tick")

        def cell(us: float | None) -> str:
            return f"{'not run':>10}" if us is None else f"{us:>10.1f}"

        for name, r in res.items():
            print(f"{name:<40}{cell(r['analytic_us'])} analytic{cell(r['hqp_us'])} hqp  [µs]")
        summary["closed_loop"] = res
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        with open(args.json, "w") as fh:
            json.dump(summary, fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
