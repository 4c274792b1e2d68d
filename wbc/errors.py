"""The exception tree of wbc: every error the library raises derives from :class:`WbcError`."""

from __future__ import annotations

from typing import Any


class WbcError(Exception):
    """Root of every error raised by wbc."""


class ConfigError(WbcError, ValueError):
    """A configuration (YAML file, spec or constructor argument) is invalid.

    The message names the file, the line and the field when they are known, what was expected and
    what was found.
    """

    def __init__(
        self,
        message: str,
        *,
        file: str | None = None,
        line: int | None = None,
        field: str | None = None,
    ) -> None:
        self.file = file
        self.line = line
        self.field = field
        self.reason = message
        where = []
        if file is not None:
            where.append(f"{file}" + (f":{line}" if line is not None else ""))
        if field is not None:
            where.append(f"field '{field}'")
        prefix = ", ".join(where)
        super().__init__(f"{prefix}: {message}" if prefix else message)


class FrameNotFound(WbcError, KeyError):
    """A frame or joint name does not exist in a robot model; the message lists what exists."""

    def __init__(self, name: str, robot: str, available: list[str], kind: str = "frame") -> None:
        self.name = name
        self.robot = robot
        self.available = list(available)
        self.kind = kind
        shown = ", ".join(self.available[:60])
        more = f", … ({len(self.available) - 60} more)" if len(self.available) > 60 else ""
        super().__init__(f"{kind} '{name}' not in {robot}; {kind}s: {shown}{more}")

    def __str__(self) -> str:  # KeyError would quote the whole message
        return str(self.args[0])


class InvalidState(WbcError, ValueError):
    """A robot state (q, v) or a measured input has the wrong shape or contains NaN/inf."""


class RankDeficient(WbcError):
    """A task or contact space lost rank and the chosen policy cannot resolve it."""


class SolverError(WbcError):
    """A QP back end failed for a reason other than infeasibility; carries the raw result."""

    def __init__(self, message: str, *, problem: Any = None, result: Any = None) -> None:
        self.problem = problem
        self.result = result
        super().__init__(message)


class QPInfeasible(SolverError):
    """The hard constraints of the physics level are inconsistent; carries problem and result."""


class UnstableSimulation(WbcError):
    """The plant's state diverged (NaN, inf or a velocity beyond any physical meaning)."""
