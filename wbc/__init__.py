"""wbc: multi-contact force control and whole-body control (Park & Khatib, Robotica 2008)."""

from wbc.errors import (
    ConfigError,
    FrameNotFound,
    InvalidState,
    QPInfeasible,
    RankDeficient,
    SolverError,
    UnstableSimulation,
    WbcError,
)

__version__ = "0.1.0"

__all__ = [
    "ConfigError",
    "FrameNotFound",
    "InvalidState",
    "QPInfeasible",
    "RankDeficient",
    "SolverError",
    "UnstableSimulation",
    "WbcError",
    "__version__",
]
