"""Lexicographic least squares in a torque box against exact enumeration of the box's faces.

The reference (``lexicographic_box`` of ``benchmarks/qp_fuzz.py``) enumerates, level by level,
the 3ⁿ faces of the box and takes the best feasible face minimiser; on small, well-conditioned
problems it is exact. Checked against it: the active-set solver of :mod:`wbc.qp.box`, the
generic hierarchy with every back end, and the HQP controller on a 3-joint planar arm whose
torque limits bind (closed form first and the forced QP path, every back end).
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from wbc import kernels
from wbc.contacts import Contact
from wbc.problem import build_problem, stack_contacts, stack_tasks
from wbc.qp import (
    HierarchicalQPController,
    HierarchicalSolver,
    Inequality,
    Level,
    Objective,
    make_backend,
)
from wbc.qp import kernels as qp_kernels
from wbc.qp.box import solve_box_levels
from wbc.rank import RankSettings
from wbc.tasks import JointTask
from wbc.testing import planar_arm

_spec = importlib.util.spec_from_file_location(
    "qp_fuzz", Path(__file__).resolve().parent.parent / "benchmarks" / "qp_fuzz.py"
)
qp_fuzz = importlib.util.module_from_spec(_spec)
sys.modules.setdefault("qp_fuzz", qp_fuzz)  # its dataclasses look their module up
_spec.loader.exec_module(qp_fuzz)

BACKENDS = ("proxqp", "daqp", "quadprog")


def _random_levels(rng, n=3):
    """Two rank-deficient least-squares levels and a strictly convex last one, in a box."""
    levels = [
        (rng.normal(size=(1, n)), rng.normal(scale=5.0, size=1)),
        (rng.normal(size=(2, n)), rng.normal(scale=5.0, size=2)),
        (np.eye(n) + 0.3 * rng.normal(size=(n, n)), rng.normal(size=n)),
    ]
    hi = rng.uniform(0.5, 2.0, n)
    return levels, -hi, hi


def _rel(a, b):
    return float(np.linalg.norm(a - b) / max(1.0, np.linalg.norm(b)))


def test_active_set_solver_is_exact():
    rng = np.random.default_rng(0)
    n_bound = 0
    for _ in range(200):
        levels, lo, hi = _random_levels(rng)
        ref = qp_fuzz.lexicographic_box(levels, lo, hi)
        x, results = solve_box_levels(levels, lo, hi, np.zeros(3))
        assert all(r.converged for r in results)
        assert np.all(x >= lo)
        assert np.all(x <= hi)
        assert _rel(x, ref) <= 1e-9
        n_bound += bool(results[-1].upper or results[-1].lower)
    assert n_bound >= 60  # the box binds in most cases


@pytest.mark.skipif(not kernels.compiled(), reason="compiled kernels switched off")
@pytest.mark.parametrize("n", [3, 6])
def test_compiled_box_solver_is_the_numpy_one(n):
    """:func:`wbc.qp.kernels.box_levels` takes the numpy solver's steps.

    Same iterations, same held bounds, the same point to rounding (1e-12), from the origin and
    from a box corner.
    """
    rng = np.random.default_rng(2)
    for k in range(200):
        levels, lo, hi = _random_levels(rng, n)
        start = np.zeros(n) if k % 2 else hi.copy()
        ref, results = solve_box_levels(levels, lo, hi, start)
        M = np.ascontiguousarray(np.concatenate([M for M, _ in levels]))
        r = np.concatenate([r for _, r in levels])
        sizes = np.array([len(r) for _, r in levels], dtype=float)
        x = np.empty(n)
        info = np.empty((len(levels), n + 2))
        qp_kernels.box_levels(M, r, sizes, lo, hi, start, 4 * n + 8, x, info)
        assert _rel(x, ref) <= 1e-12
        for row, res in zip(info, results, strict=True):
            assert int(row[0]) == res.iterations
            assert bool(row[1]) == res.converged
            assert tuple(np.flatnonzero(row[2:] > 0)) == res.upper
            assert tuple(np.flatnonzero(row[2:] < 0)) == res.lower


@pytest.mark.parametrize("backend", BACKENDS)
def test_hierarchy_back_ends_are_exact(backend):
    """The generic hierarchy (null-space levels, back-end QPs, active-set polish)."""
    rng = np.random.default_rng(1)
    solver = HierarchicalSolver(3, make_backend(backend))
    for _ in range(80):
        levels, lo, hi = _random_levels(rng)
        ref = qp_fuzz.lexicographic_box(levels, lo, hi)
        hard = Inequality(np.eye(3), lo, hi, ("x[0]", "x[1]", "x[2]"))
        lv = [Level(f"l{k}", Objective.least_squares(M, r)) for k, (M, r) in enumerate(levels)]
        sol = solver.solve(lv, hard=hard, start=np.zeros(3))
        # measured: daqp 1e-12, proxsuite 3e-8, quadprog 3e-7 (after a bound-widened retry);
        # the controller clips the remaining tolerance into the box
        assert np.all(hard.violation(sol.x) <= 1e-6)
        assert _rel(sol.x, ref) <= (1e-10 if backend == "daqp" else 1e-6), [
            s.status for s in sol.levels
        ]


@pytest.fixture(scope="module")
def planar3():
    return planar_arm(3)


def _planar_problem(robot, rng):
    q = rng.uniform(-2.5, 2.5, 3)
    v = rng.normal(scale=0.5, size=3)
    kin = robot.kinematics(q, v)
    contact = Contact("wall", robot, "tip3", [0.0, 0.0, 0.0], [0.0, 1.0, 0.0], 5000.0)
    task = JointTask("j1", robot, "joint1")
    task.reset(kin)
    cs = stack_contacts([contact], kin)
    ms = stack_tasks([task], kin, 0.0)
    ms = type(ms)(ms.J, ms.drift, rng.normal(scale=30.0, size=1), ms.error, ms.names)
    return build_problem(kin, cs, ms, rng.normal(scale=30.0, size=1), rng.normal(-5.0, 2.0, 1))


@pytest.mark.parametrize("variant", ["closed_form", *BACKENDS])
def test_planar_arm_saturated_is_the_lexicographic_optimum(planar3, variant):
    """Tight limits on a 3-joint arm: the HQP torque is the exact optimum within the box."""
    robot = planar3
    lim = np.array([8.0, 5.0, 2.0])
    if variant == "closed_form":
        ctrl = HierarchicalQPController(robot, torque_limits=lim)
    else:
        ctrl = HierarchicalQPController(
            robot, torque_limits=lim, backend=variant, closed_form=False, start_from_eq25=False
        )
    rng = np.random.default_rng(3)
    n_bound = 0
    for _ in range(50):
        problem = _planar_problem(robot, rng)
        out = ctrl.solve(problem)
        levels = qp_fuzz.box_levels(problem, RankSettings(), robot.torque_limits)
        ref = qp_fuzz.lexicographic_box(levels, -lim, lim)
        assert np.all(np.abs(out.tau) <= lim + 1e-9)
        assert _rel(out.tau, ref) <= 1e-6, (out.tau, ref, [lv.status for lv in out.levels])
        n_bound += bool(np.any(np.abs(ref) >= lim - 1e-9))
    assert n_bound >= 15
