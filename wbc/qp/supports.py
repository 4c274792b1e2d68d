"""Rigid supports of a floating-base robot: feet, a knee, a hand on a table.

A support holds its frame still, ``J_s q̈ + J̇_s q̇ = 0`` (6 rows, LOCAL_WORLD_ALIGNED at the frame
origin), and contributes a wrench ``f_s`` acting *on the robot* at the frame origin, world axes,
[force (N); moment (N·m)], to the dynamics ``A q̈ + h = Sᵀ τ + Σ J_sᵀ f_s``. The wrench is a block
of the QP's decision vector (``layout.force(name)``) under a linearised friction cone (pyramid),
unilaterality and centre-of-pressure bounds; the support normal is the frame's z axis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from wbc.errors import ConfigError
from wbc.model import Kinematics, RobotModel
from wbc.qp.layout import Layout
from wbc.qp.terms import Inequality

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Support:
    """A rigid support on frame ``frame`` with a rectangular sole.

    Attributes:
        name: support name (its force block is ``force:<name>``).
        frame: frame whose origin is the sole centre and whose z axis is the surface normal
            (pointing from the ground into the robot).
        friction: Coulomb coefficient μ of the friction pyramid, > 0.
        half_size: sole half-lengths (x, y) in the frame [m] for the CoP bounds; None disables
            them (point support: the moment is then free, use only for a hand or a knee).
        min_normal_force: lower bound of the normal force [N] (0: unilateral).

    """

    name: str
    frame: str
    friction: float = 0.6
    half_size: tuple[float, float] | None = (0.1, 0.05)
    min_normal_force: float = 0.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.friction) and self.friction > 0):
            raise ConfigError(f"support '{self.name}': friction must be > 0", field="friction")
        if self.half_size is not None and not all(h > 0 for h in self.half_size):
            raise ConfigError(
                f"support '{self.name}': half_size must be > 0 [m]", field="half_size"
            )

    def frame_id(self, robot: RobotModel) -> int:
        """Frame index; raises FrameNotFound listing the frames."""
        return robot.frame_id(self.frame)

    def local_rows(self) -> tuple[Array, Array, Array, tuple[str, ...]]:
        """The rows of :meth:`inequalities` in the sole frame: (K, lower, upper, names).

        ``K`` is (k, 6) on the wrench expressed in the sole frame; the world rows are
        ``[K_f Rᵀ, K_m Rᵀ]`` with R the sole's rotation. Computed once, read-only.
        """
        cached = self.__dict__.get("_local")
        if cached is None:
            mu = self.friction
            e1, e2, e3 = np.eye(3)
            z3 = np.zeros(3)
            rows = [
                np.concatenate([e3, z3]),
                np.concatenate([e1 - mu * e3, z3]),
                np.concatenate([-e1 - mu * e3, z3]),
                np.concatenate([e2 - mu * e3, z3]),
                np.concatenate([-e2 - mu * e3, z3]),
            ]
            names = [
                f"fn[{self.name}]",
                *(f"friction[{self.name}/{k}]" for k in ("t1+", "t1-", "t2+", "t2-")),
            ]
            if self.half_size is not None:
                X, Y = self.half_size
                rows += [
                    np.concatenate([-Y * e3, e1]),
                    np.concatenate([-Y * e3, -e1]),
                    np.concatenate([-X * e3, e2]),
                    np.concatenate([-X * e3, -e2]),
                ]
                names += [f"cop[{self.name}/{k}]" for k in ("x+", "x-", "y+", "y-")]
            k = len(rows)
            lower = np.full(k, -np.inf)
            upper = np.zeros(k)
            lower[0], upper[0] = self.min_normal_force, np.inf
            K = np.vstack(rows)
            for a in (K, lower, upper):
                a.setflags(write=False)
            cached = (K, lower, upper, tuple(names))
            object.__setattr__(self, "_local", cached)
        return cached

    def inequalities(self, kin: Kinematics, frame_id: int, layout: Layout) -> Inequality:
        """Friction pyramid, unilaterality and CoP rows on the support's wrench block."""
        R = kin.placement(frame_id).rotation
        t1, t2, n = R[:, 0], R[:, 1], R[:, 2]
        mu = self.friction
        z3 = np.zeros(3)
        rows = [
            np.concatenate([n, z3]),  # f_n ≥ f_min
            np.concatenate([t1 - mu * n, z3]),  # t1·F ≤ μ f_n
            np.concatenate([-t1 - mu * n, z3]),
            np.concatenate([t2 - mu * n, z3]),
            np.concatenate([-t2 - mu * n, z3]),
        ]
        names = [
            f"fn[{self.name}]",
            *(f"friction[{self.name}/{k}]" for k in ("t1+", "t1-", "t2+", "t2-")),
        ]
        if self.half_size is not None:
            X, Y = self.half_size
            rows += [
                np.concatenate([-Y * n, t1]),  # |m_x| ≤ Y f_n (local moment about x)
                np.concatenate([-Y * n, -t1]),
                np.concatenate([-X * n, t2]),  # |m_y| ≤ X f_n
                np.concatenate([-X * n, -t2]),
            ]
            names += [f"cop[{self.name}/{k}]" for k in ("x+", "x-", "y+", "y-")]
        k = len(rows)
        lower = np.full(k, -np.inf)
        upper = np.zeros(k)
        lower[0], upper[0] = self.min_normal_force, np.inf
        C = layout.embed(f"force:{self.name}", np.vstack(rows))
        return Inequality.trusted(C, lower, upper, tuple(names))
