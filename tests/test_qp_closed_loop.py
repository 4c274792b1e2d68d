"""Closed loop with saturated torques: the HQP keeps running where it used to abort.

The PUMA560 two-contact scenario with a −200 N table reference: the torques the force loop asks
for exceed the limits, the QP saturates them (lexicographic optimum inside the box) and the run
goes to its end, as the analytic controller (clipped by the simulation) does.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from wbc import Simulation, build_scenario, load_scenario
from wbc.config import ConstantRef


@pytest.mark.parametrize("controller", ["hqp", "analytic"])
def test_two_contacts_minus_200_newton_runs_to_the_end(controller):
    loaded = load_scenario("puma560_two_contacts")
    spec = loaded.spec
    table = spec.contacts[0].model_copy(
        update={"reference": ConstantRef(type="constant", value=-200.0)}
    )
    spec = spec.model_copy(update={"contacts": (table, *spec.contacts[1:])})
    sc = build_scenario(dataclasses.replace(loaded, spec=spec), controller=controller)
    log = Simulation(sc).run(duration=2.0)
    assert not log.meta.get("aborted"), log.meta.get("aborted")
    assert log.n == round(2.0 * spec.control_rate)
    lim = sc.robot.torque_limits
    assert np.all(np.isfinite(log.tau_requested))
    if controller == "hqp":  # the QP's own torques are inside the box (no clipping needed)
        assert np.all(np.abs(log.tau_requested) <= lim + 1e-6)
        assert log.saturated.sum() == 0
    # the limits do bind: some joint sits at its limit for a good part of the run
    at_limit = np.any(np.abs(log.tau) >= lim - 1e-6, axis=1)
    assert at_limit.mean() > 0.1
