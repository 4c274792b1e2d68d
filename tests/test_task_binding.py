"""Motion tasks bind their references on first use (docs/design.md §5), the same as reset(kin).

A task that was never reset binds itself to the snapshot of its first ``terms`` /
``term_lists``: the terms then equal, to the bit, those of a twin reset explicitly on the same
snapshot, at that tick and at later ones. Asking for ``references(t)`` before any binding is an
ordering mistake, reported as :class:`InvalidState` with the fix, not as a configuration error.
"""

from __future__ import annotations

import numpy as np
import pytest

import wbc
from wbc.errors import ConfigError, InvalidState
from wbc.problem import stack_tasks
from wbc.signals import Sine
from wbc.tasks import (
    CoMTask,
    FrameOrientation,
    FramePosition,
    JointTask,
    LinkPointAxis,
    PostureTask,
)
from wbc.testing import random_state


@pytest.fixture(scope="module")
def puma():
    return wbc.robots.load("puma560")


def _makers(robot):
    joint = robot.actuated_joint_names[3]
    return {
        "position": lambda: FramePosition(
            "wx", robot, "wrist_center", axes="xz", target=[0.01, None], relative=True
        ),
        "orientation": lambda: FrameOrientation("o", robot, "tool_flange", kp=400.0),
        "link_point": lambda: LinkPointAxis("lp", robot, "link3", point=[0.0, -0.2, 0.0]),
        "joint_sine": lambda: JointTask(
            "j4", robot, joint, target=Sine(amplitude=0.3, frequency=0.5), relative=True
        ),
        "posture": lambda: PostureTask("p", robot, target={joint: 0.1}),
        "com": lambda: CoMTask("com", robot, axes="xy"),
    }


@pytest.mark.parametrize(
    "kind", ["position", "orientation", "link_point", "joint_sine", "posture", "com"]
)
def test_first_use_binds_like_reset(puma, kind):
    make = _makers(puma)[kind]
    rng = np.random.default_rng(11)
    states = [random_state(puma, rng) for _ in range(3)]
    kin0 = puma.kinematics(*states[0])
    lazy, eager = make(), make()
    eager.reset(kin0)
    for i, (q, v) in enumerate(states):
        kin = kin0 if i == 0 else puma.kinematics(q, v)
        t = 0.37 * i
        a, b = lazy.terms(kin, t), eager.terms(kin, t)
        for name in ("J", "drift", "f_star", "error"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    # bound to the first snapshot, not re-bound on later ones: a held reference gives an error
    # once the state has moved
    if kind in ("orientation", "link_point", "com"):
        assert np.abs(lazy.terms(puma.kinematics(*states[2]), 0.0).error).max() > 1e-6


def test_held_reference_of_an_unreset_task_is_its_first_state(puma):
    q = puma.pose("two_contacts")
    kin = puma.kinematics(q, np.zeros(puma.nv))
    task = FrameOrientation("o", puma, "tool_flange")
    terms = task.terms(kin, 0.0)
    np.testing.assert_allclose(terms.error, 0.0, atol=1e-12)
    np.testing.assert_allclose(terms.f_star, 0.0, atol=1e-12)


def test_stack_tasks_binds_unreset_tasks(puma):
    q = puma.pose("two_contacts")
    kin = puma.kinematics(q, np.zeros(puma.nv))
    tasks = [JointTask("j1", puma, puma.actuated_joint_names[0]), CoMTask("com", puma)]
    motion = stack_tasks(tasks, kin, 0.0)
    np.testing.assert_allclose(motion.error, 0.0, atol=1e-12)
    assert motion.k == 4


def test_references_before_binding_is_an_ordering_error_with_the_fix(puma):
    task = JointTask("j1", puma, puma.actuated_joint_names[0], target=0.2)
    with pytest.raises(InvalidState, match=r"task 'j1'.*call reset\(kin\) or terms\(kin, t\)") as e:
        task.references(0.0)
    assert not isinstance(e.value, ConfigError)
    task.terms(puma.kinematics(puma.pose("two_contacts"), np.zeros(puma.nv)), 0.0)
    x, xd, xdd = task.references(1.0)
    assert (x.tolist(), xd.tolist(), xdd.tolist()) == ([0.2], [0.0], [0.0])
