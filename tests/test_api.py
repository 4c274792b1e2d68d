"""wbc.Controller, one tick in one call, against the long-hand path of the same tick.

The long-hand path is the public functions one by one: kinematics, ``stack_contacts``,
``stack_tasks``, ``build_problem`` and the controller's ``solve``. Each side gets its own fresh
contacts, tasks and controller, so nothing is shared but the state; the torques must be the same
bits, for both controllers, on the PUMA's contacts and on TALOS standing on its feet.
"""

from __future__ import annotations

import numpy as np
import pytest

import wbc
from wbc.errors import ConfigError, InvalidState
from wbc.problem import order_contacts

F_STAR = {"table": -0.3, "board": 0.2}
F_HAT = {"table": -8.0, "board": -6.0}


@pytest.fixture(scope="module")
def puma():
    return wbc.robots.load("puma560")


def _puma_objects(robot, board_first=False):
    contacts = [
        wbc.Contact("table", robot, "table_tip", [0, 0, -0.015], [0, 0, 1], 6000.0, priority=0),
        wbc.Contact("board", robot, "board_tip", [0, 0.015, 0], [0, -1, 0], 6000.0, priority=1),
    ]
    if board_first:
        contacts.reverse()
    tasks = [
        wbc.FrameOrientation("orientation", robot, "tool_flange", kp=400.0),
        wbc.FramePosition(
            "wrist_x", robot, "wrist_center", axes="x", target=[0.01], relative=True, kp=400.0
        ),
    ]
    return contacts, tasks


def _states(robot, n=6, seed=0):
    rng = np.random.default_rng(seed)
    q0 = robot.pose("two_contacts")
    return [(q0 + 0.05 * rng.standard_normal(robot.nq), 0.1 * rng.standard_normal(robot.nv))
            for _ in range(n)]  # fmt: skip


def _long_hand(robot, contacts, tasks, solver, q, v, t, f_star, f_hat):
    kin = robot.kinematics(q, v)
    space = wbc.stack_contacts(order_contacts(contacts), kin)
    problem = wbc.build_problem(
        kin,
        space,
        wbc.stack_tasks(tasks, kin, t),
        np.array([f_star[n] for n in space.channels]),
        np.array([f_hat[n] for n in space.channels]),
    )
    return solver.solve(problem)


@pytest.mark.parametrize("solver", [wbc.AnalyticController, wbc.HierarchicalQPController])
def test_the_facade_gives_the_long_hand_torques(puma, solver):
    contacts, tasks = _puma_objects(puma)
    ctl = wbc.Controller(puma, contacts, tasks, solver=solver)
    ref_contacts, ref_tasks = _puma_objects(puma)
    ref_solver = solver(puma)
    for k, (q, v) in enumerate(_states(puma)):
        t = 0.002 * k
        out = ctl.step(q, v, t, f_star_c=F_STAR, f_hat=F_HAT)
        ref = _long_hand(puma, ref_contacts, ref_tasks, ref_solver, q, v, t, F_STAR, F_HAT)
        assert np.array_equal(out.tau, ref.tau)
        assert np.array_equal(out.qdd, ref.qdd)
        assert [lv.residual for lv in out.levels] == [lv.residual for lv in ref.levels]


def test_the_default_solver_is_the_hierarchical_qp(puma):
    contacts, tasks = _puma_objects(puma)
    ctl = wbc.Controller(puma, contacts, tasks)
    assert isinstance(ctl.solver, wbc.HierarchicalQPController)
    q, v = _states(puma, n=1)[0]
    ref = _long_hand(puma, *_puma_objects(puma), wbc.HierarchicalQPController(puma), q, v, 0.0,
                     F_STAR, F_HAT)  # fmt: skip
    assert np.array_equal(ctl.step(q, v, f_star_c=F_STAR, f_hat=F_HAT).tau, ref.tau)


def test_commands_by_name_or_in_channel_order_and_contacts_in_priority_order(puma):
    contacts, tasks = _puma_objects(puma, board_first=True)
    ctl = wbc.Controller(puma, contacts, tasks, solver=wbc.AnalyticController(puma))
    assert ctl.channels == ("table", "board")  # priority order, whatever the list order
    q, v = _states(puma, n=1)[0]
    by_name = ctl.step(q, v, f_star_c=F_STAR, f_hat=F_HAT).tau
    ctl2 = wbc.Controller(puma, *_puma_objects(puma), solver=wbc.AnalyticController)
    as_array = ctl2.step(q, v, f_star_c=[-0.3, 0.2], f_hat=np.array([-8.0, -6.0])).tau
    assert np.array_equal(by_name, as_array)
    # a row left out of a mapping is 0, as is a command not given
    zero = ctl.step(q, v, f_star_c={"table": 0.0}).tau
    assert np.array_equal(zero, ctl.step(q, v, f_star_c=[0.0, 0.0], f_hat=[0.0, 0.0]).tau)


def test_bad_commands_are_refused_with_what_exists(puma):
    ctl = wbc.Controller(puma, *_puma_objects(puma), solver=wbc.AnalyticController)
    q, v = _states(puma, n=1)[0]
    with pytest.raises(
        InvalidState, match="f_hat: unknown contact row 'tabel'; rows: table, board"
    ):
        ctl.step(q, v, f_hat={"tabel": -8.0})
    with pytest.raises(InvalidState):
        ctl.step(q, v, f_star_c=[0.0, 0.0, 0.0])
    with pytest.raises(InvalidState):
        ctl.step(q, v, f_hat={"table": float("nan")})
    with pytest.raises(ConfigError, match="a solver instance brings its own"):
        wbc.Controller(puma, solver=wbc.AnalyticController(puma), supports=[object()])


def test_tasks_and_contacts_can_change_between_ticks(puma):
    contacts, tasks = _puma_objects(puma)
    ctl = wbc.Controller(puma, contacts[:1], tasks[:1], solver=wbc.AnalyticController)
    q, v = _states(puma, n=1)[0]
    assert ctl.problem(q, v).contact.channels == ("table",)
    ctl.contacts.append(contacts[1])
    ctl.tasks.append(tasks[1])
    problem = ctl.problem(q, v, f_star_c=F_STAR)
    assert problem.contact.channels == ("table", "board")
    assert problem.motion.names == (*tasks[0].row_names, *tasks[1].row_names)


def test_a_floating_base_on_its_supports_gives_the_long_hand_torques():
    scn = wbc.build_scenario("talos_hand_on_wall_ideal", controller="analytic")
    robot = scn.robot
    contacts = [ch.contact for ch in scn.channels]
    names = [n for c in order_contacts(contacts) for n in c.channels]
    f_star = dict.fromkeys(names, -0.1)
    f_hat = dict.fromkeys(names, -20.0)
    rng = np.random.default_rng(1)
    v = 0.01 * rng.standard_normal(robot.nv)
    fresh = wbc.build_scenario("talos_hand_on_wall_ideal", controller="analytic")
    ctl = wbc.Controller(
        robot, contacts, scn.tasks, solver=wbc.AnalyticController, supports=scn.supports
    )
    out = ctl.step(scn.q0, v, 0.0, f_star_c=f_star, f_hat=f_hat)
    ref = _long_hand(
        robot,
        [ch.contact for ch in fresh.channels],
        fresh.tasks,
        fresh.controller,
        fresh.q0,
        v,
        0.0,
        f_star,
        f_hat,
    )
    assert np.array_equal(out.tau, ref.tau)
    assert out.support_wrenches.keys() == ref.support_wrenches.keys() != set()
