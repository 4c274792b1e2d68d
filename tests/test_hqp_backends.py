"""QP back ends against an exact reference: active-set enumeration on small random QPs.

Random strictly convex QPs with 3 variables and 4 two-sided rows (``l ≤ C x ≤ u``, some sides
infinite, some rows nearly parallel): the exact optimum is the best point among the minimisers on
every face (every row free, at its lower or at its upper bound) that is feasible. A back end's
answer must match it, not only report "solved".
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from wbc.errors import SolverError
from wbc.qp.backends import DaqpBackend, ProxQPBackend, QPData


def exact_qp(P, q, C, l, u):
    """The optimum of ``min ½xᵀPx + qᵀx, l ≤ Cx ≤ u`` by enumeration of the active faces.

    A face (each row free, at its lower or at its upper bound) whose equality-constrained
    minimiser is feasible and whose multipliers have the right signs is a KKT point, hence the
    unique optimum of the strictly convex problem.
    """
    n, m = P.shape[0], C.shape[0]
    for sides in itertools.product((0, -1, 1), repeat=m):
        rows = [i for i, s in enumerate(sides) if s]
        if len(rows) > n:
            continue
        bounds = np.array([l[i] if sides[i] < 0 else u[i] for i in rows])
        if not np.all(np.isfinite(bounds)):
            continue
        E = C[rows]
        K = np.block([[P, E.T], [E, np.zeros((len(rows), len(rows)))]])
        try:
            sol = np.linalg.solve(K, np.concatenate([-q, bounds]))
        except np.linalg.LinAlgError:
            continue
        x, lam = sol[:n], sol[n:]
        y = C @ x
        tol = 1e-10 * max(1.0, float(np.abs(y).max()))
        if np.any(y < l - tol) or np.any(y > u + tol):
            continue
        sign = np.array([sides[i] for i in rows], dtype=float)  # +1 upper, −1 lower
        if np.all(sign * lam >= -1e-10 * max(1.0, float(np.abs(lam).max(initial=0.0)))):
            return x
    return None


def random_qps(n_qps, seed):
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n_qps:
        M = rng.normal(size=(3, 3))
        P = M @ M.T + np.eye(3)
        q = rng.normal(size=3)
        C = rng.normal(size=(4, 3))
        C[3] = C[2] + 1e-2 * rng.normal(size=3)  # nearly parallel rows
        mid = rng.normal(scale=0.5, size=4)
        half = rng.uniform(0.05, 1.0, size=4)
        l, u = mid - half, mid + half
        l[rng.random(4) < 0.2] = -np.inf
        u[rng.random(4) < 0.2] = np.inf
        ref = exact_qp(P, q, C, l, u)
        if ref is not None:
            out.append((QPData(P, q, C, l, u), ref))
    return out


def _gap(data, x, ref):
    """(relative distance to the reference, relative violation, relative objective excess)."""
    scale = max(1.0, float(np.abs(ref).max()))
    y = data.C @ x
    viol = max(float(np.max(data.l - y, initial=0.0)), float(np.max(y - data.u, initial=0.0)))

    def f(z):
        return 0.5 * z @ data.P @ z + data.q @ z

    excess = (f(x) - f(ref)) / max(1.0, abs(f(ref)))
    return float(np.abs(x - ref).max()) / scale, viol / scale, excess


def test_daqp_matches_the_exact_optimum():
    backend = DaqpBackend()
    worst = np.zeros(3)
    for data, ref in random_qps(1500, 0):
        worst = np.maximum(worst, _gap(data, backend.solve(0, data).z, ref))
    # measured: 3e-7, 7e-15, 6e-7; the first and last on long thin wedges between nearly
    # parallel rows, where the reference's own KKT solve is about that inaccurate
    assert worst[0] <= 1e-6, worst
    assert worst[1] <= 1e-10, worst
    assert worst[2] <= 1e-6, worst


@pytest.mark.parametrize("warm", [False, True])
def test_proxsuite_answers_checked_not_trusted(warm):
    """The "solved" points of proxsuite: counted against the reference (it is not the default)."""
    backend = ProxQPBackend(warm_start=warm)
    off = failed = 0
    qps = random_qps(300, 1)
    for data, ref in qps:
        try:
            x = backend.solve(0, data).z
        except SolverError:
            failed += 1
            continue
        if np.abs(x - ref).max() > 1e-6 * max(1.0, float(np.abs(ref).max())):
            off += 1
    # every QP here is feasible; most answers are right, but not all of them
    assert off + failed < len(qps) // 2, (off, failed)
