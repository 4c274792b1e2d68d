"""Named blocks of the decision vector of the whole-body QP.

The fixed-base problem of the paper needs only q̈ (τ = A q̈ + h is recovered afterwards); a
floating base adds one force block per rigid support (τ is recovered from the actuated rows of
the dynamics), or, in the full formulation, also the actuated torques τ.
Code addresses blocks by name, never by offset arithmetic: ``x[layout["qdd"]]``,
``x[layout.force("left_foot")]``.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from wbc.errors import ConfigError

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Layout:
    """An ordered set of named, contiguous blocks of the decision vector x.

    Attributes:
        blocks: (name, size) pairs in order; force blocks are named ``force:<support>``.

    """

    blocks: tuple[tuple[str, int], ...]

    def __post_init__(self) -> None:
        names = [n for n, _ in self.blocks]
        if len(set(names)) != len(names):
            raise ConfigError(f"decision-vector blocks must have unique names, got {names}")
        for name, size in self.blocks:
            if size < 0:
                raise ConfigError(f"block '{name}' has negative size {size}")

    @classmethod
    def fixed_base(cls, nv: int) -> Layout:
        """Decision vector x = q̈ [rad/s²], shape (nv,)."""
        return cls((("qdd", nv),))

    @classmethod
    def floating_base(cls, nv: int, nu: int, supports: Sequence[tuple[str, int]] = ()) -> Layout:
        """Decision vector x = (q̈ (nv), τ (nu), f_s of each support (its force rows))."""
        return cls((("qdd", nv), ("tau", nu), *((f"force:{name}", m) for name, m in supports)))

    @property
    def n(self) -> int:
        """Dimension of x."""
        return sum(size for _, size in self.blocks)

    @property
    def names(self) -> tuple[str, ...]:
        """Block names in order."""
        return tuple(n for n, _ in self.blocks)

    def __contains__(self, name: object) -> bool:
        return any(n == name for n, _ in self.blocks)

    def __iter__(self) -> Iterator[str]:
        return iter(self.names)

    def __getitem__(self, name: str) -> slice:
        """Slice of block ``name`` in x; an unknown name lists the blocks that exist."""
        start = 0
        for n, size in self.blocks:
            if n == name:
                return slice(start, start + size)
            start += size
        raise ConfigError(f"no block '{name}' in the decision vector; blocks: {self.names}")

    def force(self, support: str) -> slice:
        """Slice of the force block of support ``support``."""
        return self[f"force:{support}"]

    def embed(self, name: str, M: Array) -> Array:
        """Rows acting on block ``name`` only, widened to the full x: shape (rows, n)."""
        M = np.atleast_2d(np.asarray(M, dtype=float))
        out = np.zeros((M.shape[0], self.n))
        out[:, self[name]] = M
        return out
