"""A tour of the library API: robot, contacts, tasks, both controllers, one tick, checked by ABA.

What you see (text only): the torques of one tick of the PUMA560's two-contact pose through
``wbc.Controller`` (one call), then the same tick built by hand: the contact and motion rows, the
torques of the analytic controller (eq. 25) and of the hierarchical QP, their difference, and the
per-level status table; then pinocchio's ABA confirms ϑ̇_c = f_c* and ẍ_m = f_m*.

    python examples/api_tour.py
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
import pinocchio as pin

import wbc


def main(argv: list[str] | None = None) -> int:
    """One controller tick in one call, then built by hand; print what each piece gives."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--headless", action="store_true", help="accepted for symmetry (no viewer)")
    p.add_argument("--duration", type=float, default=0.0, help="accepted for symmetry [s]")
    p.add_argument("--out", help="accepted for symmetry (nothing is written)")
    p.parse_args(argv)

    robot = wbc.robots.load("puma560")  # pinocchio model + robot.yaml metadata
    q = robot.pose("two_contacts")  # both tool tips touch their surfaces here
    v = np.zeros(robot.nv)
    radius = robot.info.tools["table_tip"][1]
    contacts = [  # rows nᵀJ at the tip points, normals out of the environment (docs/design.md §1)
        wbc.Contact("table", robot, "table_tip", [0, 0, 0], [0, 0, 1], 6000.0, priority=0),
        wbc.Contact("board", robot, "board_tip", [0, 0, 0], [0, -1, 0], 6000.0, priority=1),
    ]
    kin = robot.kinematics(q, v)  # A, b, g, Jacobians and drifts, once per tick
    R, _ = kin.frame_pose(robot.frame_id("table_tip"))
    contacts[0].update(point=R.T @ np.array([0.0, 0.0, -radius]))  # lowest point of the sphere
    R, _ = kin.frame_pose(robot.frame_id("board_tip"))
    contacts[1].update(point=R.T @ np.array([0.0, radius, 0.0]))
    tasks = [
        wbc.FrameOrientation("orientation", robot, "tool_flange", kp=400.0),
        wbc.FramePosition(
            "wrist_x", robot, "wrist_center", axes="x", target=[0.01], relative=True, kp=400.0
        ),
    ]
    f_star_c = {"table": -0.3, "board": 0.2}  # commanded ϑ̇_c [m/s²] (from the force controllers)
    f_hat = {"table": -8.0, "board": -6.0}  # measured contact forces [N], pressing is negative

    # one call: kinematics, stacked rows, the problem and the torques (the tasks bind here)
    ctl = wbc.Controller(robot, contacts, tasks, solver=wbc.AnalyticController)
    short = ctl.step(q, v, 0.0, f_star_c=f_star_c, f_hat=f_hat)
    np.set_printoptions(precision=4, suppress=True)
    print(f"Controller.step Γ [N·m]: {short.tau}")

    # the same tick by hand, one public function per step, on a snapshot taken now that the
    # tasks exist (it holds the poses of the frames they track, as Controller.step's does)
    kin = robot.kinematics(q, v)
    contact_space = wbc.stack_contacts(contacts, kin)  # in priority order already
    motion_space = wbc.stack_tasks(tasks, kin, t=0.0)
    f_star = np.array([f_star_c[name] for name in contact_space.channels])
    f_meas = np.array([f_hat[name] for name in contact_space.channels])
    problem = wbc.build_problem(kin, contact_space, motion_space, f_star, f_meas)

    analytic = wbc.AnalyticController(robot).solve(problem)
    hqp = wbc.HierarchicalQPController(robot).solve(problem)
    print(f"contact rows J_c ({contact_space.channels}):\n{contact_space.J}")
    print(f"motion rows J_m ({len(motion_space.names)}): {', '.join(motion_space.names)}")
    print(f"analytic Γ [N·m]: {analytic.tau}")
    print(f"hqp      Γ [N·m]: {hqp.tau}")
    diff = np.linalg.norm(hqp.tau - analytic.tau) / max(1.0, np.linalg.norm(analytic.tau))
    print(f"relative difference: {diff:.1e}")
    same = np.array_equal(short.tau, analytic.tau)
    print(f"Controller.step == the long-hand analytic Γ: {'yes, bit for bit' if same else 'NO'}")
    print(f"{'level':<10}{'residual':>12}  unit            active inequalities")
    for level in hqp.levels:
        active = ", ".join(level.active) or "-"
        print(f"{level.name:<10}{level.residual:>12.2e}  {level.unit:<15} {active}")

    # close the loop through pinocchio's ABA: the environment pushes back with f̂
    data = robot.model.createData()
    qdd = pin.aba(robot.model, data, q, v, analytic.tau - contact_space.J.T @ f_meas)
    contact_err = contact_space.J @ qdd + contact_space.drift - f_star
    motion_err = motion_space.J @ qdd + motion_space.drift - motion_space.f_star
    print(
        f"ABA: |ϑ̇_c − f_c*| = {np.abs(contact_err).max():.1e}, "
        f"|ẍ_m − f_m*| = {np.abs(motion_err).max():.1e}"
    )
    return 0 if same and diff < 1e-6 and np.abs(contact_err).max() < 1e-9 else 1


if __name__ == "__main__":
    sys.exit(main())
