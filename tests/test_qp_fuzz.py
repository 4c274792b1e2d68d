"""Fuzzed PUMA560 states: both controllers under every rank policy, with the torque limits.

The states come from ``benchmarks/qp_fuzz.py`` (singular elbows and wrists, near-limit joints,
duplicate contacts, parallel normals, contacts on link 1 that the arm hardly or not at all moves,
commanded accelerations over four decades). Independent references: the analytic controller
(where its torque is inside the limits, the lexicographic optimum *is* eq. 25), the torque box
itself, and pinocchio's ABA for the equation of motion. The long version is the benchmark.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from wbc.controllers import AnalyticController
from wbc.qp import HierarchicalQPController
from wbc.rank import RankPolicy, RankSettings

_spec = importlib.util.spec_from_file_location(
    "qp_fuzz", Path(__file__).resolve().parent.parent / "benchmarks" / "qp_fuzz.py"
)
qp_fuzz = importlib.util.module_from_spec(_spec)
sys.modules.setdefault("qp_fuzz", qp_fuzz)  # its dataclasses look their module up
_spec.loader.exec_module(qp_fuzz)

POLICIES = [RankPolicy.DAMPED, RankPolicy.DROP, RankPolicy.REMOVE_SINGULAR]
FUZZ = settings(
    max_examples=500,
    derandomize=True,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)


@pytest.fixture(scope="module")
def puma():
    return qp_fuzz.puma()


@pytest.fixture(scope="module")
def controllers(puma):
    out = {}
    for policy in POLICIES:
        rs = RankSettings(policy=policy)
        out[policy] = (
            AnalyticController(puma, contact_rank=rs, motion_rank=rs),
            HierarchicalQPController(puma, contact_rank=rs, motion_rank=rs),
            HierarchicalQPController(
                puma,
                contact_rank=rs,
                motion_rank=rs,
                backend="daqp",
                closed_form=False,
                start_from_eq25=False,
            ),
        )
    return out


def _rel(a, b):
    return float(np.linalg.norm(a - b) / max(1.0, np.linalg.norm(b)))


def _check_physics(robot, problem, out, lim):
    """Finite torques inside the box (1e-6 N·m) and q̈ = ABA(τ) of the controller's model."""
    assert np.all(np.isfinite(out.tau))
    assert np.all(np.abs(out.tau) <= lim + 1e-6)
    kin = problem.kin
    qdd = pin.aba(
        robot.model, robot.model.createData(), kin.q, kin.v, out.tau - problem.J_c.T @ problem.f_hat
    )
    np.testing.assert_allclose(out.qdd, qdd, atol=1e-7 * max(1.0, float(np.abs(qdd).max())))


@FUZZ
@given(seed=st.integers(0, 2**32 - 1))
def test_fuzzed_states_every_policy(puma, controllers, seed):
    """No error, torques inside the limits, analytic = HQP (closed form and daqp QP path).

    Where the analytic torque is within the limits both HQP paths must reproduce it to 1e-6
    (relative); the QP path starts from a generic feasible point, not from eq. (25).
    """
    lim = puma.torque_limits
    problem = qp_fuzz.random_problem(puma, np.random.default_rng(seed))
    for policy in POLICIES:
        analytic, hqp, forced = controllers[policy]
        ref = analytic.solve(problem)
        assert np.all(np.isfinite(ref.tau))
        free = bool(np.all(np.abs(ref.tau) <= lim))
        for ctrl in (hqp, forced):
            out = ctrl.solve(problem)
            _check_physics(puma, problem, out, lim)
            assert [r.rank for r in out.ranks] == [r.rank for r in ref.ranks]
            assert out.rows_controlled == ref.rows_controlled
            if free:
                assert _rel(out.tau, ref.tau) <= 1e-6, (policy, ctrl.backend.name)
        if free:
            assert [lv.status for lv in hqp.solve(problem).levels] == ["closed form"] * 3


@settings(max_examples=60, derandomize=True, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
@pytest.mark.parametrize("backend", ["proxqp", "quadprog"])
def test_fuzzed_states_other_back_ends(puma, backend, seed):
    """The other back ends on the QP path: same checks, damped policy (the default)."""
    lim = puma.torque_limits
    problem = qp_fuzz.random_problem(puma, np.random.default_rng(seed))
    ref = AnalyticController(puma).solve(problem)
    out = HierarchicalQPController(
        puma, backend=backend, closed_form=False, start_from_eq25=False
    ).solve(problem)
    _check_physics(puma, problem, out, lim)
    if np.all(np.abs(ref.tau) <= lim):
        assert _rel(out.tau, ref.tau) <= 1e-6
