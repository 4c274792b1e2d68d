"""The contact switches of ``schedule:``, checked against the controller."""

from __future__ import annotations

from wbc.config import LoadedScenario
from wbc.schedule import SwitchSchedule
from wbc.schedule import from_spec as schedule_from_spec

__all__ = ["build_schedule"]


def build_schedule(loaded: LoadedScenario, controller: str | None = None) -> SwitchSchedule | None:
    """The contact switches of ``schedule:`` (None without any), checked against the controller.

    The spec has checked names, times and order; a controller override (``--controller``) is
    checked here: switching supports needs the QP's normal-force bounds.
    """
    spec = loaded.spec
    if not spec.schedule:
        return None
    kind = controller or spec.controller.type
    supports = {s.name for s in spec.supports}
    for i, sw in enumerate(spec.schedule):
        if sw.target in supports and kind != "hqp":
            raise loaded.error(
                f"schedule.{i}.{'release' if sw.release is not None else 'engage'}",
                f"switching the support '{sw.target}' needs controller hqp (it ramps the "
                f"support's normal-force bound), got '{kind}'",
            )
    return schedule_from_spec(spec.schedule)
