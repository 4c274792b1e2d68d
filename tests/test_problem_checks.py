"""wbc.problem beyond the row values (tests/test_problem.py): ordering, caching, input checks."""

from __future__ import annotations

import numpy as np
import pytest

from wbc.contacts import Contact, ContactType
from wbc.errors import InvalidState
from wbc.problem import build_problem, order_contacts, stack_contacts, stack_tasks
from wbc.robots import load
from wbc.tasks import JointTask
from wbc.testing import random_state


@pytest.fixture(scope="module")
def puma():
    return load("puma560", visuals=False)


def _contacts(robot):
    return [
        Contact("table", robot, "table_tip", [0, 0, 0], [0, 0, 1], 6000.0, priority=1),
        Contact(
            "link3",
            robot,
            "link3",
            [0.0, -0.2, 0.0],
            [1, 0, 0],
            3000.0,
            priority=0,
            type=ContactType.LINE,
            moment_axes=[[0.0, 0.0, 1.0]],
            moment_stiffness=40.0,
        ),
        Contact("board", robot, "board_tip", [0, 0, 0], [0, -1, 0], 6000.0, priority=1),
    ]


def test_order_contacts_sorts_by_priority_and_keeps_ties_in_order(puma):
    table, link3, board = _contacts(puma)
    assert order_contacts([table, link3, board]) == [link3, table, board]
    assert order_contacts([board, table, link3]) == [link3, board, table]


def test_stacked_metadata_follow_the_rows(puma):
    contacts = order_contacts(_contacts(puma))
    kin = puma.kinematics(*random_state(puma, np.random.default_rng(0)))
    space = stack_contacts(contacts, kin)
    assert space.m == 4
    assert space.channels[0] == "link3"  # the line contact's force row, then its moment row
    assert len(space.channels) == len(set(space.channels)) == 4
    assert space.channels[2:] == ("table", "board")
    np.testing.assert_array_equal(space.priority, [0, 0, 1, 1])
    np.testing.assert_array_equal(space.stiffness, [3000.0, 40.0, 6000.0, 6000.0])
    # ϑ_c = J_c q̇ (the velocities are computed separately from the rows)
    np.testing.assert_allclose(space.velocity, space.J @ kin.v, atol=1e-12)


def test_changing_a_contact_setting_is_seen_by_the_next_stack(puma):
    contacts = order_contacts(_contacts(puma))
    kin = puma.kinematics(*random_state(puma, np.random.default_rng(1)))
    first = stack_contacts(contacts, kin)
    contacts[1].stiffness = 9000.0  # the table
    contacts[2].priority = 5
    again = stack_contacts(contacts, kin)
    np.testing.assert_array_equal(again.stiffness, [3000.0, 40.0, 9000.0, 6000.0])
    np.testing.assert_array_equal(again.priority, [0, 0, 1, 5])
    np.testing.assert_array_equal(again.J, first.J)  # the rows are unchanged


def test_empty_stacks_have_the_right_shapes(puma):
    kin = puma.kinematics(*random_state(puma, np.random.default_rng(2)))
    space = stack_contacts([], kin)
    motion = stack_tasks([], kin, 0.0)
    assert space.J.shape == (0, puma.nv)
    assert motion.J.shape == (0, puma.nv)
    assert (space.m, motion.k) == (0, 0)
    problem = build_problem(kin, space, motion, [], [])
    assert problem.J_c.shape == (0, puma.nv)
    assert problem.J_m.shape == (0, puma.nv)


def test_build_problem_checks_shapes_and_accepts_sequences(puma):
    contacts = order_contacts(_contacts(puma))
    kin = puma.kinematics(*random_state(puma, np.random.default_rng(3)))
    space = stack_contacts(contacts, kin)
    task = JointTask("j4", puma, puma.actuated_joint_names[3])
    motion = stack_tasks([task], kin, 0.0)
    problem = build_problem(kin, space, motion, [0.1, 0.2, 0.3, 0.4], (-1, -2, -3, -4))
    assert problem.f_star_c.dtype == np.float64
    np.testing.assert_array_equal(problem.f_hat, [-1.0, -2.0, -3.0, -4.0])
    assert problem.J_c is space.J
    assert problem.J_m is motion.J
    with pytest.raises(InvalidState, match=r"f_star_c must have one entry per contact row"):
        build_problem(kin, space, motion, np.zeros(3), np.zeros(4))
    with pytest.raises(InvalidState, match=r"f_hat must have one entry .*'board'\), got \(5,\)"):
        build_problem(kin, space, motion, np.zeros(4), np.zeros(5))
    bad_motion = stack_tasks([task], kin, 0.0)
    object.__setattr__(bad_motion, "f_star", np.array([np.inf]))
    with pytest.raises(InvalidState, match=r"motion f_m\* contains NaN/inf for rows \['j4'\]"):
        build_problem(kin, space, bad_motion, np.zeros(4), np.zeros(4))
