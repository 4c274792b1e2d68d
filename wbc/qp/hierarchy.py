"""The generic lexicographic (hierarchical) least-squares solver.

Levels are solved one after another. Level k minimises its objective (least-squares rows
``‖A x − b‖²`` plus an optional quadratic ``½xᵀHx + gᵀx``) subject to

- the hard inequalities (the torque box; support cones of a floating base), at every level;
- the kept results of levels 1…k−1: their least-squares rows as equalities ``A_j x = A_j x*_j``,
  and their own inequalities with the optimal slacks fixed (shifted bounds);
- its own inequalities ``l ≤ C x − w ≤ u`` with slacks w, adding ``‖w‖²`` to the objective, so a
  level whose inequalities cannot hold is solved in the least-squares sense and never fails.

Kept equalities are eliminated by a null-space parametrisation ``x = x*_k + Z_k z`` (Z_k an
orthonormal basis of the null space of the stacked kept rows, from the SVD of a small matrix):
each back-end QP has only inequalities and few variables, and redundant rows are harmless.

Robustness, in this order, for each level: the back end (which retries cold itself), each
fallback back end, the same chain with every bound widened by 1e-9 (degenerate vertices), and
finally, if the level's starting point satisfies the constraints (always so after a ``start``
point or a solved higher level), that point is kept and the level says so in its status. Only
an inconsistent set of hard constraints raises :class:`wbc.errors.QPInfeasible`. After a QP, a
primal active-set refinement started at its answer removes the back end's tolerance.

With ``closed_form=True`` a level is first solved without inequalities (SVD / Cholesky); if that
point satisfies every inequality it is the exact constrained optimum of the level (a feasible
unconstrained minimiser of a convex problem), and the QP is skipped.
"""

from __future__ import annotations

import time
from collections.abc import Hashable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import qr as _qr
from scipy.linalg import solve_triangular as _trsv
from scipy.linalg.lapack import dgesdd as _dgesdd

from wbc.errors import ConfigError, QPInfeasible, SolverError
from wbc.qp.backends import QPBackend, QPData, QPResult
from wbc.qp.terms import Equality, Inequality, Objective, _bound_name, active_rows

Array = NDArray[np.float64]

_EMPTY = np.zeros(0)
_EMPTY.setflags(write=False)


def _active_rows_lists(
    y: list[float], l: list[float], u: list[float], names: Sequence[str], tol: float
) -> list[str]:
    """:func:`wbc.qp.terms.active_rows` on float lists (a few rows: cheaper than numpy)."""
    hi = [names[i] for i, (yi, ui) in enumerate(zip(y, u, strict=True)) if yi >= ui - tol]
    lo = [names[i] for i, (yi, li) in enumerate(zip(y, l, strict=True)) if yi <= li + tol]
    if not (hi or lo):
        return []
    return [_bound_name(nm, "max") for nm in hi] + [_bound_name(nm, "min") for nm in lo]


@dataclass(frozen=True)
class Level:
    """One priority level.

    Attributes:
        name: level name, used in status and errors.
        objective: least-squares rows and/or quadratic term; None for a level made only of
            inequalities.
        inequalities: the level's own inequalities (soft at this level through slacks, hard for
            every lower level), or None.
        slack_weight: weight of ``‖w‖²`` against the objective.

    """

    name: str
    objective: Objective | None = None
    inequalities: Inequality | None = None
    slack_weight: float = 1.0


@dataclass(frozen=True)
class LevelSolution:
    """What one level achieved.

    Attributes:
        name: level name.
        x: the solution after this level, shape (n,).
        residual: least-squares residual ``A x − b`` of the level at ``x``, shape (m,).
        slack: optimal slacks of the level's own inequalities (0 where they hold), shape (m_in,).
        active: names of the inequalities active at ``x`` (hard, kept and own).
        iterations: back-end iterations (0 when solved in closed form or trivially).
        time_us: wall time of the level [µs].
        n_vars: free variables of the level (dimension of the null space it searched).
        closed_form: whether the level was solved without a QP.
        status: how the level was solved: "closed form", "qp", "qp (polished)",
            "qp (<back end>)" after a retry with another back end, or "failed: kept the higher
            levels' solution" when every back end failed.

    """

    name: str
    x: Array
    residual: Array
    slack: Array
    active: tuple[str, ...]
    iterations: int
    time_us: float
    n_vars: int
    closed_form: bool
    status: str = ""


@dataclass(frozen=True)
class HierarchySolution:
    """Result of a lexicographic solve.

    Attributes:
        x: final solution, shape (n,).
        levels: per-level results, in priority order.
        constraints: hard inequalities plus every level's own inequalities with the optimal
            slacks fixed; ``x`` satisfies them (to solver tolerance).

    """

    x: Array
    levels: tuple[LevelSolution, ...]
    constraints: Inequality


class HierarchicalSolver:
    """Lexicographic solver over a decision vector of dimension ``n``.

    Args:
        n: dimension of x.
        backend: QP back end; each level index is its warm-start key.
        null_rtol: relative tolerance on singular values when building null spaces.
        active_tol: distance to a bound under which an inequality is reported active.
        feas_tol: violation accepted for a closed-form candidate.
        closed_form: try the inequality-free solution of a level first (see module docstring).
        prox_reg: weight of ``‖z‖²`` on the directions a level without quadratic term does not
            see (its null space); keeps them at the higher level's solution unless an inequality
            needs them. Relative to the unit Hessian of the preconditioned least-squares rows.
        fallback: back end, or sequence of back ends, tried in turn when ``backend`` fails on a
            level (after its own cold retry); ``fallbacks`` counts their uses. When every one
            fails on a level whose starting point satisfies the constraints, that point is kept
            (the level reports it) and the lower levels go on from there; otherwise the hard
            constraints are checked with an LP to tell QPInfeasible from SolverError.
        polish: after a QP, re-solve the level exactly on the rows the QP found active (one
            small linear solve) and keep that point if it is feasible and no worse. It removes
            the solver's tolerance and the bias of ``prox_reg`` from the level's optimum.
        lazy_phase1: skip the phase-1 projection onto the hard inequalities when the start point
            violates them: each level's closed form or QP enforces them anyway, and the
            projection is only computed if a level's QP fails (to have a point to keep).

    """

    def __init__(
        self,
        n: int,
        backend: QPBackend,
        *,
        null_rtol: float = 1e-9,
        active_tol: float = 1e-7,
        feas_tol: float = 1e-9,
        closed_form: bool = False,
        prox_reg: float = 1e-10,
        fallback: QPBackend | Sequence[QPBackend] | None = None,
        polish: bool = True,
        lazy_phase1: bool = False,
    ) -> None:
        if n <= 0:
            raise ConfigError(f"decision vector dimension must be > 0, got {n}")
        self.n = n
        self.backend = backend
        self.null_rtol = float(null_rtol)
        self.active_tol = float(active_tol)
        self.feas_tol = float(feas_tol)
        self.closed_form = bool(closed_form)
        self.prox_reg = float(prox_reg)
        if fallback is None:
            fallback = ()
        elif not isinstance(fallback, Sequence):
            fallback = (fallback,)
        self.fallback: tuple[QPBackend, ...] = tuple(fallback)
        self.polish = bool(polish)
        self.lazy_phase1 = bool(lazy_phase1)
        self._orthonormal = True  # the current null-space basis has orthonormal columns
        self.fallbacks = 0
        self.failures = 0
        self._prox_cache: dict[tuple[int, int], Array] = {}
        self._eye = np.eye(n)
        self._eye.setflags(write=False)

    # ------------------------------------------------------------------ helpers
    def _eq_null(self, E: Array, e: Array) -> tuple[Array, Array]:
        """A solution of ``E x = e`` and an orthonormal basis of null(E), by one pivoted QR.

        ``Eᵀ P = Q R``: the first ``rank`` columns of Q span the row space of E, the others its
        null space; redundant rows (|R_ii| below ``null_rtol``) are left out of the solution
        (the caller checks the residual, so inconsistent rows are caught).
        """
        Q, R, piv = _qr(E.T, pivoting=True, mode="full", check_finite=False)
        d = np.abs(np.diag(R)).tolist()
        tol = self.null_rtol * max(1.0, d[0]) if d else 0.0
        rank = sum(1 for x in d if x > tol)
        if rank:
            # E[piv[:r]] = R[:r, :r]ᵀ Q[:, :r]ᵀ ⇒ x0 = Q[:, :r] R[:r, :r]⁻ᵀ e[piv[:r]]
            y = _trsv(R[:rank, :rank], e[piv[:rank]], trans="T", check_finite=False)
            x0 = Q[:, :rank] @ y
        else:
            x0 = np.zeros(E.shape[1])
        return x0, Q[:, rank:]

    def _phase1(self, hard: Inequality, x0: Array, Z: Array) -> Array | None:
        """A point ``x0 + Z z`` satisfying ``hard`` (nearest to x0), or None if none is found."""
        if not Z.shape[1]:
            return x0 if bool(np.all(hard.violation(x0) <= self.feas_tol)) else None
        y0 = hard.C @ x0
        p = Z.shape[1]
        data = QPData(np.eye(p), np.zeros(p), hard.C @ Z, hard.l - y0, hard.u - y0)
        try:
            res, _ = self._solve_qp("phase1", data)
        except SolverError:
            return None
        return x0 + Z @ res.z

    def _null(self, M: Array) -> tuple[Array, Array, Array, int]:
        """SVD of M (rows × p): (U, S, Vt) full and the numerical rank."""
        U, S, Vt, info = _dgesdd(M, full_matrices=1)
        if info != 0:  # pragma: no cover - LAPACK failure on a tiny matrix
            U, S, Vt = np.linalg.svd(M, full_matrices=True)
        s = S.tolist()
        tol = self.null_rtol * max(1.0, s[0]) if s else 0.0
        rank = sum(1 for x in s if tol < x)
        return U, S, Vt, rank

    def _infeasible(
        self,
        err: SolverError,
        level: str,
        hard: Inequality,
        context: Any,
        hard_eq: Equality | None = None,
    ) -> SolverError:
        """QPInfeasible if the hard constraints have no solution, else the original error."""
        feasible = True
        if hard.m:
            up = np.isfinite(hard.u)
            lo = np.isfinite(hard.l)
            G = np.vstack([hard.C[up], -hard.C[lo]])
            h = np.concatenate([hard.u[up], -hard.l[lo]])
            eq = hard_eq if hard_eq is not None and hard_eq.m else None
            from scipy.optimize import linprog  # on use: scipy.optimize costs every import

            lp = linprog(
                np.zeros(self.n),
                A_ub=G,
                b_ub=h,
                A_eq=None if eq is None else eq.A,
                b_eq=None if eq is None else eq.b,
                bounds=(None, None),
                method="highs",
            )
            feasible = lp.status != 2
        if not feasible:
            return QPInfeasible(
                f"hard constraints (physics level) are inconsistent; level '{level}' could not "
                f"be solved: {err}",
                problem=context if context is not None else err.problem,
                result=err.result,
            )
        return SolverError(
            f"level '{level}': {err}",
            problem=context if context is not None else err.problem,
            result=err.result,
        )

    def _solve_qp(self, key: Hashable, data: QPData) -> tuple[QPResult, str]:
        """The back end (cold again if warm failed), then each fallback in turn.

        Returns the result and the name of the back end that produced it; raises the first
        back end's SolverError when all fail.
        """
        try:  # each back end retries cold itself when a warm start fails
            return self.backend.solve(key, data), ""
        except SolverError as err:
            first = err
        for backend in self.fallback:
            try:
                res = backend.solve(key, data)
            except SolverError:
                continue
            self.fallbacks += 1
            return res, backend.name
        raise first

    def _solve_qp_relaxing(self, key: Hashable, data: QPData) -> tuple[QPResult, str]:
        """:meth:`_solve_qp`, then again with every bound widened by 1e-9 (relative).

        A level started at a vertex of the feasible set (more rows at their bounds than free
        variables, e.g. every torque saturated) is degenerate; active-set and proximal solvers
        alike can fail on it. The widened problem has an interior; its answer exceeds a bound
        by at most the widening (the controller clips that and reports it).
        """
        try:
            return self._solve_qp(key, data)
        except SolverError as err:
            first = err
        delta_l = 1e-9 * np.maximum(1.0, np.abs(data.l))
        delta_u = 1e-9 * np.maximum(1.0, np.abs(data.u))
        wide = QPData(data.P, data.q, data.C, data.l - delta_l, data.u + delta_u)
        try:
            res, used = self._solve_qp(("relaxed", key), wide)
        except SolverError:
            raise first from None
        return res, f"{used or self.backend.name}, bounds widened 1e-9"

    def _prox_hessian(self, p: int, rank: int) -> Array:
        """diag(2, …, 2, prox_reg, …) with ``rank`` twos, shape (p, p), cached read-only."""
        key = (p, rank)
        P = self._prox_cache.get(key)
        if P is None:
            d = np.full(p, self.prox_reg)
            d[:rank] = 2.0
            P = np.diag(d)
            P.setflags(write=False)
            self._prox_cache[key] = P
        return P

    def _polish(
        self,
        obj: Objective,
        has_ls: bool,
        has_q: bool,
        x: Array,
        x0: Array,
        Z: Array,
        C: Array,
        l: Array,
        u: Array,
    ) -> Array | None:
        """The level's exact optimum by a primal active-set method started at the QP's ``x``.

        Works on ``x = x0 + Z z`` with the rows within 1e-9 of a bound at ``x`` as the first
        working set: minimise the level objective with the working rows held at their bounds
        (among several minimisers the nearest one), step until a row blocks and add it, or, at
        the minimiser, drop the row whose multiplier has the wrong sign; stop when every
        multiplier has the right sign (KKT). This removes the back end's tolerance and the
        bias of ``prox_reg``. Returns None (keep ``x``) if the result is not feasible to
        ``feas_tol`` or not better than ``x``.
        """
        if Z.shape[1] == 0 or C.shape[0] == 0:
            return None  # nothing to refine: without rows the QP's answer is the minimiser
        Cz = C @ Z
        y0 = C @ x0
        lo = l - y0
        hi = u - y0
        # unit rows (as for the back end): rank decisions and multipliers stay meaningful for
        # rows the subspace barely moves; rows it does not move at all are left out
        row_scale = np.abs(Cz).max(axis=1)
        live = row_scale > 1e-12 * max(1.0, float(row_scale.max()))
        Cz = Cz[live] / row_scale[live, None]
        lo = lo[live] / row_scale[live]
        hi = hi[live] / row_scale[live]
        # x − x0 lies in the span of Z
        d = x - x0
        z = Z.T @ d if self._orthonormal else np.linalg.lstsq(Z, d, rcond=None)[0]
        if has_ls:
            M = obj.A @ Z
            r = obj.b - obj.A @ x0
        Q = np.zeros((Z.shape[1], Z.shape[1]))
        c_lin = np.zeros(Z.shape[1])
        if has_q:
            if obj.H is not None:
                HZ = obj.H @ Z
                Q += Z.T @ HZ
                c_lin += HZ.T @ x0
            if obj.g is not None:
                c_lin += Z.T @ obj.g

        def value(zz: Array) -> float:
            f = 0.0
            if has_ls:
                e = M @ zz - r
                f += float(e @ e)
            if has_q:
                f += 0.5 * float(zz @ Q @ zz) + float(c_lin @ zz)
            return f

        def gradient(zz: Array) -> Array:
            gr = Q @ zz + c_lin
            if has_ls:
                gr = gr + 2.0 * (M.T @ (M @ zz - r))
            return gr

        # finite tolerances also on infinite bounds (inf − inf would be nan)
        tol_lo = 1e-9 * np.clip(np.abs(lo), 1.0, 1e300)
        tol_hi = 1e-9 * np.clip(np.abs(hi), 1.0, 1e300)
        yz = Cz @ z
        near_hi = yz >= hi - tol_hi
        near_lo = ~near_hi & (yz <= lo + tol_lo)
        # first working set: a linearly independent subset of the rows at a bound (several
        # rows at one vertex are degenerate; Bland's rule below then avoids cycling)
        upper = np.zeros(len(yz), dtype=bool)
        lower = np.zeros(len(yz), dtype=bool)
        rows: list[int] = []
        for i in np.flatnonzero(near_hi | near_lo):
            trial = Cz[[*rows, int(i)]]
            if self._null(trial)[3] == len(rows) + 1:
                rows.append(int(i))
                upper[i] = near_hi[i]
                lower[i] = near_lo[i]
            if len(rows) == Z.shape[1]:
                break
        f_start = value(z)  # type: ignore[arg-type]  # z: float64 throughout
        for _ in range(4 * (C.shape[0] + Z.shape[1]) + 4):
            W = np.flatnonzero(upper | lower)
            E = Cz[W]
            e = np.where(upper[W], hi[W], lo[W]) - E @ z
            step = self._face_step(
                E,
                e,
                z,  # type: ignore[arg-type]  # float64 throughout
                M if has_ls else None,
                r if has_ls else None,
                Q,
                c_lin,
                has_ls,
                has_q,
            )
            if step is None:
                break  # inconsistent working rows: keep the (feasible) point reached so far
            if np.linalg.norm(step) <= 1e-9 * (1.0 + np.linalg.norm(z)):
                z = z + step  # onto the working rows' bounds, to rounding
                yz = Cz @ z
                if not len(W):
                    break
                lam = np.linalg.lstsq(E.T, -gradient(z), rcond=1e-12)[0]
                wrong = np.where(upper[W], -lam, lam)  # > 0: the row pulls the wrong way
                bad = np.flatnonzero(wrong > 1e-9 * max(1.0, float(np.abs(lam).max())))
                if not len(bad):
                    break  # KKT point: the level's optimum
                j = int(bad[0])  # Bland's rule: the first such row
                upper[W[j]] = lower[W[j]] = False
                continue
            d = Cz @ step
            alpha, block, block_upper = 1.0, -1, False
            free = ~(upper | lower)
            for i in np.flatnonzero(free & (d > 0.0)):
                a_i = (hi[i] - yz[i]) / d[i]
                if a_i < alpha:
                    alpha, block, block_upper = max(a_i, 0.0), int(i), True
            for i in np.flatnonzero(free & (d < 0.0)):
                a_i = (lo[i] - yz[i]) / d[i]
                if a_i < alpha:
                    alpha, block, block_upper = max(a_i, 0.0), int(i), False
            z = z + alpha * step
            yz = Cz @ z
            if block >= 0:
                upper[block] = block_upper
                lower[block] = not block_upper
        if np.any(yz > hi + tol_hi) or np.any(yz < lo - tol_lo):
            return None
        if value(z) > f_start + 1e-12 * max(1.0, abs(f_start)):  # type: ignore[arg-type]
            return None
        return x0 + Z @ z

    def _face_step(
        self,
        E: Array,
        e: Array,
        z: Array,
        M: Array | None,
        r: Array | None,
        Q: Array,
        c_lin: Array,
        has_ls: bool,
        has_q: bool,
    ) -> Array | None:
        """Shortest step p to a minimiser of the level objective with ``E (z + p) = E z + e``."""
        p_dim = z.shape[0]
        if E.shape[0]:
            U, S, Vt, rank = self._null(E)
            p0 = Vt[:rank].T @ ((U[:, :rank].T @ e) / S[:rank]) if rank else np.zeros(p_dim)
            if np.linalg.norm(E @ p0 - e) > 1e-9 * max(1.0, float(np.abs(e).max())):
                return None
            N = Vt[rank:].T
        else:
            p0, N = np.zeros(p_dim), np.eye(p_dim)
        if N.shape[1] == 0:
            return p0
        w = z + p0
        if has_ls and not has_q:
            K = M @ N
            c = np.linalg.lstsq(K, r - M @ w, rcond=1e-12)[0]
        else:
            Qt = Q + (2.0 * (M.T @ M) if has_ls else 0.0)
            grad = Qt @ w + c_lin - (2.0 * (M.T @ r) if has_ls else 0.0)
            c = -np.linalg.lstsq(N.T @ Qt @ N, N.T @ grad, rcond=1e-12)[0]
        return p0 + N @ c

    # ------------------------------------------------------------------ solve
    def solve(
        self,
        levels: Sequence[Level],
        *,
        hard: Inequality | None = None,
        hard_eq: Equality | None = None,
        context: Any = None,
        start: Array | None = None,
        eq_basis: tuple[Array, Array] | None = None,
    ) -> HierarchySolution:
        """Solve ``levels`` lexicographically under ``hard`` (and ``hard_eq``) constraints.

        Args:
            levels: levels in priority order.
            hard: hard inequalities on x, kept at every level.
            hard_eq: hard equalities on x (e.g. floating-base dynamics), eliminated first.
            context: attached to raised errors as ``problem`` (e.g. the ControlProblem).
            start: a point known to satisfy ``hard`` (no hard equalities then); replaces the
                phase-1 projection, so a level whose QP fails can keep it.
            eq_basis: ``(x0, Z)``, a solution of ``hard_eq`` and a basis of the null space of
                its rows (full column rank, not necessarily orthonormal), computed by the
                caller; replaces the QR of ``hard_eq``. The closed form of a least-squares
                level is the smallest ``‖z‖`` among its minimisers, so a basis orthonormal in
                a metric (e.g. the effort's) makes it the metric's smallest step from x0.

        Raises:
            QPInfeasible: the hard constraints are inconsistent.
            SolverError: a back end failed on a feasible problem.

        """
        n = self.n
        hard = (
            hard
            if hard is not None
            else Inequality.trusted(np.zeros((0, n)), np.zeros(0), np.zeros(0), ())
        )
        # Z = I and x0 = 0 until a level changes them: products with them are skipped
        # (exact: multiplying by the identity or adding zero changes no bit of a finite number)
        x0 = np.zeros(n)
        Z = self._eye
        eye = zero = True
        self._orthonormal = eq_basis is None
        if hard_eq is not None and hard_eq.m:
            if eq_basis is None:
                x0, Z = self._eq_null(hard_eq.A, hard_eq.b)
            else:
                x0, Z = eq_basis
            r = hard_eq.residual(x0)
            if np.linalg.norm(r) > 1e-8 * max(1.0, float(np.linalg.norm(hard_eq.b))):
                raise QPInfeasible(
                    f"hard equalities are inconsistent (residual {np.linalg.norm(r):.3g})",
                    problem=context if context is not None else hard_eq,
                    result=r,
                )
            eye = zero = False
        C_all, l_all, u_all = hard.C, hard.l, hard.u
        names_all = list(hard.names)
        bounds = (l_all.tolist(), u_all.tolist())  # float lists of l_all, u_all (active rows)
        out: list[LevelSolution] = []
        if start is not None:
            if hard_eq is not None and hard_eq.m:
                raise ConfigError("a start point cannot be combined with hard equalities")
            x0 = np.asarray(start, dtype=float)
            zero = False
        # phase 1: start from a point that satisfies the hard inequalities (projection of x0)
        if not hard.m:
            x0_feasible = True
        elif zero:  # violation at x = 0: max(l, 0) + max(−u, 0)
            tol = self.feas_tol
            x0_feasible = all(
                max(li, 0.0) + max(-ui, 0.0) <= tol for li, ui in zip(*bounds, strict=True)
            )
        else:
            x0_feasible = bool(np.all(hard.violation(x0) <= self.feas_tol))
        if not x0_feasible and Z.shape[1] and not self.lazy_phase1:
            Cz = hard.C @ Z
            y0 = hard.C @ x0
            data = QPData(np.eye(Z.shape[1]), np.zeros(Z.shape[1]), Cz, hard.l - y0, hard.u - y0)
            try:
                res, _ = self._solve_qp("phase1", data)
            except SolverError as err:
                raise self._infeasible(err, "phase1", hard, context, hard_eq) from err
            x0 = x0 + Z @ res.z
            zero = False
            x0_feasible = True
        n_levels = len(levels)
        kept_x = kept_C = None  # point and rows of the last active-set evaluation
        kept_active: list[str] = []
        for index, level in enumerate(levels):
            t0 = time.perf_counter()
            obj = level.objective
            own = level.inequalities
            m_own = own.m if own is not None else 0
            has_ls = obj is not None and obj.A is not None and obj.m > 0
            has_q = obj is not None and (obj.H is not None or obj.g is not None)
            p = Z.shape[1]
            iterations = 0
            closed = False
            status = "closed form"
            svd = None
            w = _EMPTY if not m_own else np.zeros(m_own)
            if p == 0 or not (has_ls or has_q or m_own):
                x = x0
                if m_own:
                    y = own.C @ x
                    w = y - np.clip(y, own.l, own.u)
                closed = True
            else:
                P = np.zeros((p, p))
                q = np.zeros(p)
                if has_ls:
                    M = obj.A if eye else obj.A @ Z
                    r = obj.b if zero else obj.b - obj.A @ x0
                    svd = self._null(M)
                    if has_q:  # LS-only levels are solved in the SVD basis below
                        P += 2.0 * (M.T @ M)
                        q -= 2.0 * (M.T @ r)
                if has_q:
                    if obj.H is not None:
                        HZ = obj.H if eye else obj.H @ Z
                        P += HZ if eye else Z.T @ HZ
                        if not zero:
                            q += HZ.T @ x0
                    if obj.g is not None:
                        q += obj.g if eye else Z.T @ obj.g
                x = None
                if self.closed_form:
                    if has_ls and not has_q:
                        U, S, Vt, rank = svd
                        z = Vt[:rank].T @ ((U[:, :rank].T @ r) / S[:rank])
                    else:
                        try:
                            z = -np.linalg.solve(P, q)  # type: ignore[assignment]  # float64
                        except np.linalg.LinAlgError:
                            z = -np.linalg.lstsq(P, q, rcond=None)[0]  # type: ignore[assignment]
                    cand = x0 + Z @ z
                    ok: bool | np.bool_ = not C_all.shape[0] or (
                        np.all(C_all @ cand <= u_all + self.feas_tol)
                        and np.all(C_all @ cand >= l_all - self.feas_tol)
                    )
                    if ok and m_own:
                        ok = bool(np.all(own.violation(cand) <= self.feas_tol))
                    if ok:
                        x, closed = cand, True
                if x is None:
                    # directions the level does not see would drift freely in a proximal
                    # solver: a tiny weight prox_reg pulls them to z = 0 (x stays at x*_{k-1})
                    Zq, Pq, qq = Z, P, q
                    if has_ls and not has_q:
                        # precondition: z = V_r S⁻¹ a + V_n c makes the Hessian diag(2I, reg·I)
                        U, S, Vt, rank = svd
                        if rank == p:
                            scale = 1.0 / S[:rank]
                        else:
                            scale = np.ones(p)
                            scale[:rank] = 1.0 / S[:rank]
                        Zq = Vt.T * scale if eye else Z @ (Vt.T * scale)
                        Pq = self._prox_hessian(p, rank)
                        if rank == p:
                            qq = -2.0 * (U[:, :rank].T @ r)
                        else:
                            qq = np.zeros(p)
                            qq[:rank] = -2.0 * (U[:, :rank].T @ r)
                    elif not has_q:
                        Pq = P + self.prox_reg * np.eye(p)
                    Cz = C_all @ Zq
                    if zero:
                        lz = l_all.copy()
                        uz = u_all.copy()
                    else:
                        y_all = C_all @ x0
                        lz = l_all - y_all
                        uz = u_all - y_all
                    if x0_feasible and len(lz):
                        # x0 solved a higher level, so z = 0 is feasible up to that solver's
                        # tolerance: widen by that much, and drop rows constant in this subspace
                        np.minimum(lz, 0.0, out=lz)
                        np.maximum(uz, 0.0, out=uz)
                        row_max = np.abs(Cz).max(axis=1).tolist()
                        cut = 1e-12 * max(1.0, max(row_max))
                        if min(row_max) <= cut:
                            live = np.array([v > cut for v in row_max])
                            Cz, lz, uz = Cz[live], lz[live], uz[live]
                    if len(lz):
                        # unit rows: a row the subspace barely moves (a torque a lower level
                        # hardly changes) would otherwise carry a huge multiplier and stall
                        # the back end
                        scale = np.abs(Cz).max(axis=1)
                        scale[scale == 0.0] = 1.0
                        Cz = Cz / scale[:, None]
                        lz = lz / scale
                        uz = uz / scale
                    if m_own:
                        nz = p + m_own
                        Pb = np.zeros((nz, nz))
                        Pb[:p, :p] = Pq
                        Pb[p:, p:] = 2.0 * level.slack_weight * np.eye(m_own)
                        qb = np.concatenate([qq, np.zeros(m_own)])
                        Cb = np.zeros((Cz.shape[0] + m_own, nz))
                        Cb[: Cz.shape[0], :p] = Cz
                        Cb[Cz.shape[0] :, :p] = own.C @ Zq
                        Cb[Cz.shape[0] :, p:] = -np.eye(m_own)
                        y0 = own.C @ x0
                        lb = np.concatenate([lz, own.l - y0])
                        ub = np.concatenate([uz, own.u - y0])
                        data = QPData(Pb, qb, Cb, lb, ub)
                    else:
                        data = QPData(Pq, qq, Cz, lz, uz)
                    try:
                        res, used = self._solve_qp_relaxing(index, data)
                    except SolverError as err:
                        kept = x0 if x0_feasible else None
                        if kept is None and self.lazy_phase1:
                            kept = self._phase1(hard, x0, Z)
                        if kept is None:
                            raise self._infeasible(err, level.name, hard, context, hard_eq) from err
                        # the higher levels' solution (or, lazily, a point of the hard set) is
                        # feasible: keep it, say so, go on
                        self.failures += 1
                        x = kept
                        status = (
                            "failed: kept the higher levels' solution"
                            if x0_feasible
                            else "failed: kept a feasible point"
                        )
                        if m_own:
                            y = own.C @ x
                            w = y - np.clip(y, own.l, own.u)
                    else:
                        w = res.z[p:]
                        iterations = res.iterations
                        x = Zq @ res.z[:p] if zero else x0 + Zq @ res.z[:p]
                        status = f"qp ({used})" if used else "qp"
                        if self.polish and not m_own:
                            x_p = self._polish(obj, has_ls, has_q, x, x0, Z, C_all, l_all, u_all)
                            if x_p is not None:
                                x = x_p
                                status += " (polished)"
            residual = obj.residual(x) if has_ls else _EMPTY
            # keep the level's own inequalities, with the optimal slacks fixed
            active: list[str] = []
            if C_all.shape[0]:
                if x is not kept_x or C_all is not kept_C:  # else: same point, same rows
                    kept_active = _active_rows_lists(
                        (C_all @ x).tolist(), *bounds, names_all, self.active_tol
                    )
                    kept_x, kept_C = x, C_all
                active.extend(kept_active)
            if m_own:
                y = own.C @ x
                l_k = np.minimum(own.l, y)
                u_k = np.maximum(own.u, y)
                active.extend(active_rows(y, l_k, u_k, own.names, self.active_tol))
                C_all = np.vstack([C_all, own.C])
                l_all = np.concatenate([l_all, l_k])
                u_all = np.concatenate([u_all, u_k])
                bounds = (l_all.tolist(), u_all.tolist())
                names_all.extend(own.names)
                w = y - np.clip(y, own.l, own.u)  # the optimal slack is the violation
            # keep the level's optimum: eliminate its rows from the search space
            if p and index < n_levels - 1:
                if has_ls:
                    _, _, Vt, rank = svd if svd is not None else self._null(obj.A @ Z)
                    Z = Vt[rank:].T if eye else Z @ Vt[rank:].T
                    eye = False
                elif has_q and obj.H is not None:
                    ev, EV = np.linalg.eigh(obj.H if eye else Z.T @ obj.H @ Z)
                    small = ev <= self.null_rtol * max(1.0, float(ev[-1]))
                    Z = EV[:, small] if eye else Z @ EV[:, small]
                    eye = False
            if not (p == 0 or not (has_ls or has_q or m_own)):
                x0_feasible = True
            if x is not x0:
                zero = False
            x0 = x
            out.append(
                LevelSolution(
                    level.name,
                    x.copy(),
                    residual,
                    w if w is _EMPTY else np.asarray(w, dtype=float),
                    tuple(active),
                    iterations,
                    (time.perf_counter() - t0) * 1e6,
                    p,
                    closed,
                    status,
                )
            )
        return HierarchySolution(
            x0.copy(), tuple(out), Inequality.trusted(C_all, l_all, u_all, tuple(names_all))
        )
