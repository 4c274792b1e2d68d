"""Small frozen value types for the pieces of a QP; each can check a candidate solution.

Tests use them after every solve: an :class:`Equality` knows its residual, an
:class:`Inequality` its violation and its active rows, an :class:`Objective` its value.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from wbc.errors import ConfigError

Array = NDArray[np.float64]


def _as_matrix(M: Array, n: int | None, what: str) -> Array:
    M = np.atleast_2d(np.asarray(M, dtype=float))
    if M.ndim != 2 or (n is not None and M.shape[1] != n):
        raise ConfigError(f"{what} must have shape (rows, {n}), got {M.shape}")
    return M


def _as_vector(v: Array, m: int, what: str) -> Array:
    v = np.asarray(v, dtype=float).reshape(-1)
    if v.shape != (m,):
        raise ConfigError(f"{what} must have shape ({m},), got {v.shape}")
    return v


def _bound_name(name: str, side: str) -> str:
    """``tau[joint3]`` → ``tau_max[joint3]`` (side "max") or ``tau_min[joint3]``."""
    head, sep, tail = name.partition("[")
    return f"{head}_{side}{sep}{tail}"


@dataclass(frozen=True)
class Equality:
    """Linear equality rows ``A x = b``.

    Attributes:
        A: shape (m, n).
        b: shape (m,).
        names: one name per row.

    """

    A: Array
    b: Array
    names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        A = _as_matrix(self.A, None, "Equality.A")
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "b", _as_vector(self.b, A.shape[0], "Equality.b"))
        if self.names and len(self.names) != A.shape[0]:
            raise ConfigError(f"Equality has {A.shape[0]} rows but {len(self.names)} names")

    @property
    def m(self) -> int:
        """Number of rows."""
        return self.A.shape[0]

    def residual(self, x: Array) -> Array:
        """``A x − b``, shape (m,)."""
        return self.A @ x - self.b


@dataclass(frozen=True)
class Inequality:
    """Two-sided linear inequalities ``l ≤ C x ≤ u`` (±inf for a missing side).

    Attributes:
        C: shape (m, n).
        l: lower bounds, shape (m,).
        u: upper bounds, shape (m,).
        names: one name per row, like ``tau[joint3]``; :meth:`active` reports ``tau_max[joint3]``
            or ``tau_min[joint3]``.

    """

    C: Array
    l: Array
    u: Array
    names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        C = _as_matrix(self.C, None, "Inequality.C")
        m = C.shape[0]
        object.__setattr__(self, "C", C)
        object.__setattr__(self, "l", _as_vector(self.l, m, "Inequality.l"))
        object.__setattr__(self, "u", _as_vector(self.u, m, "Inequality.u"))
        if not self.names:
            object.__setattr__(self, "names", tuple(f"row[{i}]" for i in range(m)))
        elif len(self.names) != m:
            raise ConfigError(f"Inequality has {m} rows but {len(self.names)} names")
        if np.any(self.l > self.u):
            bad = [self.names[i] for i in np.flatnonzero(self.l > self.u)]
            raise ConfigError(f"inequality rows with lower bound > upper bound: {bad}")

    @property
    def m(self) -> int:
        """Number of rows."""
        return self.C.shape[0]

    @classmethod
    def trusted(cls, C: Array, l: Array, u: Array, names: tuple[str, ...]) -> Inequality:
        """Build without validation, for arrays a controller has just built (hot path)."""
        obj = object.__new__(cls)
        object.__setattr__(obj, "C", C)
        object.__setattr__(obj, "l", l)
        object.__setattr__(obj, "u", u)
        object.__setattr__(obj, "names", names)
        return obj

    @classmethod
    def stack(cls, parts: Sequence[Inequality], n: int) -> Inequality:
        """All rows of ``parts`` in order (an empty stack has shape (0, n))."""
        parts = [p for p in parts if p.m]
        if not parts:
            return cls(np.zeros((0, n)), np.zeros(0), np.zeros(0), ())
        return cls(
            np.vstack([p.C for p in parts]),
            np.concatenate([p.l for p in parts]),
            np.concatenate([p.u for p in parts]),
            tuple(name for p in parts for name in p.names),
        )

    def violation(self, x: Array) -> Array:
        """Amount by which each row is violated (0 when satisfied), shape (m,)."""
        y = self.C @ x
        return np.maximum(self.l - y, 0.0) + np.maximum(y - self.u, 0.0)

    def active(self, x: Array, tol: float) -> tuple[str, ...]:
        """Names of rows within ``tol`` of (or beyond) a bound, e.g. ``tau_max[joint3]``."""
        return active_rows(self.C @ x, self.l, self.u, self.names, tol)


def active_rows(
    y: Array,
    l: Array,
    u: Array,
    names: Sequence[str],
    tol: float,
) -> tuple[str, ...]:
    """Names of the rows of ``l ≤ y ≤ u`` within ``tol`` of a bound (``…_max[…]``/``…_min[…]``)."""
    hi = y >= u - tol
    lo = y <= l + tol
    if not (hi.any() or lo.any()):
        return ()
    out = [_bound_name(names[i], "max") for i in np.flatnonzero(hi)]
    out.extend(_bound_name(names[i], "min") for i in np.flatnonzero(lo))
    return tuple(out)


@dataclass(frozen=True)
class Objective:
    """``f(x) = ‖A x − b‖² + ½ xᵀ H x + gᵀ x``; either part may be absent.

    The least-squares rows are what a lower level keeps fixed (``A x = A x*``); the quadratic
    part regularises (damping) or is the whole objective (effort level).

    Attributes:
        A: least-squares rows, shape (m, n), or None.
        b: least-squares target, shape (m,), or None.
        H: symmetric positive semi-definite, shape (n, n), or None.
        g: shape (n,), or None (zero).
        names: one name per least-squares row.

    """

    A: Array | None = None
    b: Array | None = None
    H: Array | None = None
    g: Array | None = None
    names: tuple[str, ...] = ()

    @classmethod
    def least_squares(cls, A: Array, b: Array, names: tuple[str, ...] = ()) -> Objective:
        """``‖A x − b‖²``."""
        return cls(A=np.atleast_2d(A), b=np.asarray(b, dtype=float), names=names)

    @classmethod
    def quadratic(cls, H: Array, g: Array) -> Objective:
        """``½ xᵀ H x + gᵀ x``."""
        return cls(H=np.asarray(H, dtype=float), g=np.asarray(g, dtype=float))

    @property
    def m(self) -> int:
        """Number of least-squares rows."""
        return 0 if self.A is None else self.A.shape[0]

    def residual(self, x: Array) -> Array:
        """Least-squares residual ``A x − b``, shape (m,) (empty without rows)."""
        if self.A is None or self.b is None:
            return np.zeros(0)
        return self.A @ x - self.b

    def value(self, x: Array) -> float:
        """``f(x)``."""
        r = self.residual(x)
        f = float(r @ r)
        if self.H is not None:
            f += 0.5 * float(x @ self.H @ x)
        if self.g is not None:
            f += float(self.g @ x)
        return f
