"""The loop needs only a controller's ``solve``; reset, name and supports are optional."""

from __future__ import annotations

import numpy as np

from wbc.scenario import build_scenario
from wbc.simulation import Named, Resettable, Simulation, WithSupports


class _SolveOnly:
    """A controller with nothing but ``solve`` (what WholeBodyController requires)."""

    def __init__(self, inner) -> None:
        self.inner = inner

    def solve(self, problem):
        return self.inner.solve(problem)


class _Counting(_SolveOnly):
    name = "counting"

    def __init__(self, inner) -> None:
        super().__init__(inner)
        self.resets = 0

    def reset(self) -> None:
        self.resets += 1


def test_a_solve_only_controller_runs_and_is_logged_by_its_class_name():
    sc = build_scenario("puma560_two_contacts_ideal")
    reference = Simulation(sc).run(0.01)
    inner = sc.controller
    sc.controller = _SolveOnly(inner)
    assert not isinstance(sc.controller, Resettable | Named | WithSupports)
    log = Simulation(sc).run(0.01)
    assert log.meta["controller"] == "_SolveOnly"
    np.testing.assert_array_equal(log.tau, reference.tau)


def test_the_optional_capabilities_are_used_when_present():
    sc = build_scenario("puma560_two_contacts_ideal")
    ctrl = _Counting(sc.controller)
    sc.controller = ctrl
    sim = Simulation(sc)
    sim.run(0.01)
    sim.run(0.01)
    assert ctrl.resets == 2  # once per run
    assert sim.run(0.01).meta["controller"] == "counting"
