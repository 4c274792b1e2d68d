"""QP back ends: the only module that imports proxsuite (and qpsolvers).

Every back end solves ``min ½ zᵀ P z + qᵀ z  s.t.  l ≤ C z ≤ u`` for a *key* (one per hierarchy
level), so per-level solver objects persist across ticks:

- :class:`ProxQPBackend` keeps one ``proxsuite.proxqp.dense.QP`` per key, initialised once with
  the level's dimensions and afterwards ``update`` + ``solve`` warm-started from the previous
  tick's primal and dual solution (docs/performance.md §3.4). Tolerance ``eps_abs = 1e-10``.
- :class:`QpsolversBackend` goes through ``qpsolvers.solve_problem`` by solver name (daqp,
  quadprog, proxqp, …). Solvers that need a positive-definite P get its near-zero eigenvalues
  lifted to a small floor, which leaves the least-squares part of a level untouched.

Failures raise :class:`wbc.errors.SolverError` carrying the problem and the raw solver result; the
hierarchy decides whether the cause is an infeasible physics level (:class:`QPInfeasible`).
"""

from __future__ import annotations

import functools
from collections.abc import Hashable
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol

import numpy as np
from numpy.typing import NDArray
from proxsuite import proxqp
from scipy.linalg.lapack import dpotrf as _dpotrf

from wbc.errors import ConfigError, SolverError

Array = NDArray[np.float64]

_SOLVED = proxqp.QPSolverOutput.PROXQP_SOLVED


@dataclass(frozen=True)
class QPData:
    """One QP as handed to a back end: ``min ½ zᵀPz + qᵀz, l ≤ Cz ≤ u``.

    Attributes:
        P: shape (n, n), symmetric positive semi-definite.
        q: shape (n,).
        C: shape (m, n).
        l: shape (m,), −inf allowed.
        u: shape (m,), +inf allowed.

    """

    P: Array
    q: Array
    C: Array
    l: Array
    u: Array


@dataclass(frozen=True)
class QPResult:
    """Solution of one QP.

    Attributes:
        z: primal solution, shape (n,).
        iterations: solver iterations.
        status: the solver's status, as text.
        raw: the solver's own result object (for post-mortems).

    """

    z: Array
    iterations: int
    status: str
    raw: Any


class QPBackend(Protocol):
    """What the hierarchy needs from a QP solver."""

    name: str

    def solve(self, key: Hashable, qp: QPData) -> QPResult:
        """Solve ``qp``; solver state (warm start) is kept per ``key``. Raises SolverError."""
        ...

    def reset(self) -> None:
        """Forget all warm starts."""
        ...


@functools.cache
def _has_avx512() -> bool:
    """Whether the CPU reports AVX-512 (Linux /proc/cpuinfo; False elsewhere)."""
    try:
        with open("/proc/cpuinfo") as fh:
            return any("avx512f" in line for line in fh if line.startswith("flags"))
    except OSError:
        return False


class ProxQPBackend:
    """proxsuite dense QPs, one per key, warm-started across ticks.

    Args:
        eps_abs: absolute tolerance on primal and dual residuals.
        max_iter: iteration limit; a feasible level of this size converges in far fewer.
        warm_start: start each solve from the key's previous primal/dual solution; False solves
            every QP cold (fresh init, no initial guess).
        avx_reset: after each solve run a cheap numpy op on a 64-element buffer, which
            restores full speed of the pinocchio calls that follow proxsuite's AVX-512 code
            (docs/performance.md §3.3); None (default) enables it when the CPU has AVX-512
            (``avx512f`` in /proc/cpuinfo).
        zero_primal_start: warm solves start from z = 0 with the previous tick's multipliers
            instead of the previous primal and dual solution. For a hierarchy whose level
            bases change from tick to tick (z = 0 is the higher levels' solution, feasible;
            the rows, hence the multipliers, keep their meaning while the basis does not).

    """

    name = "proxqp"

    def __init__(
        self,
        *,
        eps_abs: float = 1e-10,
        max_iter: int = 300,
        warm_start: bool = True,
        avx_reset: bool | None = None,
        zero_primal_start: bool = False,
    ) -> None:
        if not (eps_abs > 0 and max_iter > 0):
            raise ConfigError(f"eps_abs and max_iter must be > 0, got {eps_abs}, {max_iter}")
        self.eps_abs = float(eps_abs)
        self.max_iter = int(max_iter)
        self.warm_start = bool(warm_start)
        self.avx_reset = _has_avx512() if avx_reset is None else bool(avx_reset)
        self.zero_primal_start = bool(zero_primal_start)
        # key -> [solver, n, m, warm-start guess switched on, P of the last solve]
        self._qps: dict[Hashable, list[Any]] = {}
        self._buf = np.zeros(64)
        self.solves = 0  # calls of solve
        self.cold_restarts = 0  # warm solves that failed and were retried cold

    def reset(self) -> None:
        """Drop all per-key QPs (the next solve of each key is cold)."""
        self._qps.clear()

    def _new(self, n: int, m: int) -> Any:
        qp = proxqp.dense.QP(n, 0, m)
        s = qp.settings
        s.eps_abs = self.eps_abs
        s.eps_rel = 0.0
        s.max_iter = self.max_iter
        s.verbose = False
        # first solve cold (proxsuite's default equality-constrained initial guess); warm starts
        # are switched on after a successful solve
        s.initial_guess = proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
        return qp

    def solve(self, key: Hashable, qp: QPData) -> QPResult:
        """Solve with the key's persistent QP (init on first use or on a change of size)."""
        m, n = qp.C.shape
        C = qp.C if m else None  # proxsuite takes ±inf bounds as "no bound"
        l = qp.l if m else None
        u = qp.u if m else None
        entry = self._qps.get(key)
        warm = self.warm_start and entry is not None and entry[1] == n and entry[2] == m

        def cold() -> tuple[Any, list[Any]]:  # a new solver on this QP, stored for warm starts
            solver = self._new(n, m)
            solver.init(qp.P, qp.q, None, None, C, l, u)
            self._qps[key] = fresh = [solver, n, m, False, qp.P]
            return solver, fresh

        if warm:
            solver = entry[0]
            # a read-only P that is the very object of the previous solve cannot have changed:
            # proxsuite keeps its copy (update with H=None)
            P = None if qp.P is entry[4] and not qp.P.flags.writeable else qp.P
            solver.update(P, qp.q, None, None, C, l, u)
            entry[4] = qp.P
        else:
            solver, entry = cold()
        if warm and self.zero_primal_start and entry[3]:
            solver.solve(np.zeros(n), None, np.array(solver.results.z) if m else None)
        else:
            solver.solve()
        res = solver.results
        status = res.info.status
        self.solves += 1
        if warm and status != _SOLVED:
            # a warm start from a very different tick can mislead the infeasibility detection:
            # retry cold before reporting anything
            self.cold_restarts += 1
            solver, entry = cold()
            solver.solve()
            res = solver.results
            status = res.info.status
        if self.avx_reset:
            np.multiply(self._buf, 0.0, out=self._buf)
        if status != _SOLVED:
            self._qps.pop(key, None)  # never warm-start from a failed solve
            raise SolverError(
                f"proxqp: {status.name} after {res.info.iter} iterations (n={n}, m={m})",
                problem=qp,
                result=res,
            )
        if self.warm_start and not entry[3]:  # warm starts from the first successful solve on
            solver.settings.initial_guess = (
                proxqp.InitialGuess.WARM_START
                if self.zero_primal_start
                else proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            )
            entry[3] = True
        return QPResult(np.array(res.x), int(res.info.iter), status.name, res)


class DaqpBackend:
    """daqp (dual active set, exact to its tolerances), called directly.

    The hierarchy's levels have a positive-definite P (least-squares rows preconditioned with a
    small proximal weight on unseen directions, the effort, the identity of phase 1); a P whose
    Cholesky factorisation fails gets its near-zero eigenvalues lifted to ``eig_floor``
    relative, as :class:`QpsolversBackend` does. Infinite bounds are passed as ±1e30 (daqp's
    "no bound"). The working set of the previous solve of a key is not reused: daqp's cold
    solves of these sizes are already a few microseconds.

    Args:
        primal_tol: primal feasibility tolerance.
        dual_tol: dual feasibility tolerance.
        eig_floor: relative floor for the eigenvalues of a P that is not positive definite.

    """

    name = "daqp"

    def __init__(
        self, *, primal_tol: float = 1e-10, dual_tol: float = 1e-10, eig_floor: float = 1e-10
    ) -> None:
        import daqp

        self._daqp = daqp
        self.primal_tol = float(primal_tol)
        self.dual_tol = float(dual_tol)
        self.eig_floor = float(eig_floor)
        self.solves = 0

    def reset(self) -> None:
        """Nothing is kept between solves."""

    def solve(self, key: Hashable, qp: QPData) -> QPResult:
        """Solve with ``daqp.solve``; raises SolverError unless daqp reports an optimum."""
        P = qp.P
        n = P.shape[0]
        if n and lapack_dpotrf(P) != 0:
            P = 0.5 * (P + P.T)
            w, V = np.linalg.eigh(P)
            floor = self.eig_floor * max(1.0, float(w[-1]))
            lift = np.maximum(floor - w, 0.0)
            P = P + (V * lift) @ V.T
        m = qp.C.shape[0]
        u = np.minimum(qp.u, 1e30) if m else np.zeros(0)
        l = np.maximum(qp.l, -1e30) if m else np.zeros(0)
        x, _, flag, info = self._daqp.solve(
            _writable(P),
            _writable(qp.q),
            _writable(qp.C) if m else np.zeros((0, n)),
            u,
            l,
            np.zeros(m, dtype=np.intc),
            primal_tol=self.primal_tol,
            dual_tol=self.dual_tol,
        )
        self.solves += 1
        if flag not in (1, 2) or not np.all(np.isfinite(x)):
            raise SolverError(f"daqp: exit flag {flag} (n={n}, m={m})", problem=qp, result=info)
        return QPResult(np.array(x, dtype=float), int(info.get("iterations", 0)), "optimal", info)


def _writable(a: Array) -> Array:
    """``a`` itself if daqp can take it (C-contiguous, writable float64), else a copy."""
    if a.flags.c_contiguous and a.flags.writeable and a.dtype == np.float64:
        return a
    return np.array(a, dtype=np.float64, order="C")


def lapack_dpotrf(P: Array) -> int:
    """LAPACK's info of the Cholesky factorisation of P (0: positive definite)."""
    return int(_dpotrf(P, lower=1)[1])


class QpsolversBackend:
    """Any solver known to qpsolvers, by name.

    Args:
        solver: qpsolvers solver name (``daqp``, ``quadprog``, ``proxqp``, …).
        eig_floor: relative floor for the eigenvalues of P, applied for solvers that need a
            positive-definite P (daqp, quadprog): eigenvalues below ``eig_floor·max(1, λ_max)``
            are lifted to it. It acts only on directions the objective does not see.
        settings: extra keyword arguments passed to the solver.

    """

    _needs_pd = frozenset({"daqp", "quadprog", "qpoases", "cvxopt"})
    _defaults: ClassVar[dict[str, dict[str, Any]]] = {
        "proxqp": {"eps_abs": 1e-10, "eps_rel": 0.0},
        "daqp": {"primal_tol": 1e-10, "dual_tol": 1e-10},
    }

    def __init__(
        self, solver: str, *, eig_floor: float = 1e-10, settings: dict[str, Any] | None = None
    ) -> None:
        import qpsolvers

        if solver not in qpsolvers.available_solvers:
            raise ConfigError(
                f"QP solver '{solver}' is not available; available: "
                f"{', '.join(sorted(qpsolvers.available_solvers))}",
                field="backend",
            )
        self.solver = solver
        self.name = f"qpsolvers:{solver}"
        self.eig_floor = float(eig_floor)
        self.settings = {**self._defaults.get(solver, {}), **(settings or {})}
        self._prev: dict[Hashable, Array] = {}
        self._qpsolvers = qpsolvers

    def reset(self) -> None:
        """Forget the previous solutions used as initial values."""
        self._prev.clear()

    def solve(self, key: Hashable, qp: QPData) -> QPResult:
        """Solve through ``qpsolvers.solve_problem``; raises SolverError if nothing is found."""
        P = 0.5 * (qp.P + qp.P.T)
        n = P.shape[0]
        if self.solver in self._needs_pd and n:
            w, V = np.linalg.eigh(P)
            floor = self.eig_floor * max(1.0, float(w[-1]))
            lift = np.maximum(floor - w, 0.0)
            if np.any(lift > 0):
                P = P + (V * lift) @ V.T
        up = np.isfinite(qp.u)
        lo = np.isfinite(qp.l)
        G = np.vstack([qp.C[up], -qp.C[lo]])
        h = np.concatenate([qp.u[up], -qp.l[lo]])
        problem = self._qpsolvers.Problem(P, qp.q, G if len(h) else None, h if len(h) else None)
        init = self._prev.get(key)
        if init is not None and init.shape != (n,):
            init = None
        sol = self._qpsolvers.solve_problem(
            problem, solver=self.solver, initvals=init, **self.settings
        )
        if init is not None and not (sol.found and sol.x is not None):
            # a misleading initial value: retry cold before reporting anything
            sol = self._qpsolvers.solve_problem(problem, solver=self.solver, **self.settings)
        if not sol.found or sol.x is None or not np.all(np.isfinite(sol.x)):
            self._prev.pop(key, None)
            raise SolverError(
                f"{self.name}: no solution found (n={n}, m={qp.C.shape[0]})",
                problem=qp,
                result=sol,
            )
        x = np.asarray(sol.x, dtype=float)
        self._prev[key] = x
        iters = 0
        for k in ("iter", "iterations", "iter_count", "nb_iter"):
            value = sol.extras.get(k) if isinstance(sol.extras, dict) else None
            if value is not None:
                iters = int(np.asarray(value).reshape(-1)[0])
                break
        return QPResult(x, iters, "found", sol)


def make_backend(backend: str | QPBackend, *, warm_start: bool = True) -> QPBackend:
    """Back end by name, or ``backend`` itself if it is already a back-end object.

    Names: ``proxqp`` (direct proxsuite, default), ``daqp`` (direct daqp), ``qpsolvers:<solver>``,
    or a bare qpsolvers solver name (``quadprog``).
    """
    if not isinstance(backend, str):
        return backend
    if backend == "proxqp":
        return ProxQPBackend(warm_start=warm_start)
    if backend == "daqp":
        return DaqpBackend()
    solver = backend.removeprefix("qpsolvers:")
    try:
        return QpsolversBackend(solver)
    except ConfigError:
        import qpsolvers

        allowed = ["proxqp"] + [f"qpsolvers:{s}" for s in sorted(qpsolvers.available_solvers)]
        raise ConfigError(
            f"unknown QP back end '{backend}'; allowed: {', '.join(allowed)}", field="backend"
        ) from None
