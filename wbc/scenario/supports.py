"""The rigid supports of a floating base (feet, resting hands) from their specs."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from wbc.config import LoadedScenario
from wbc.errors import ConfigError, FrameNotFound
from wbc.model import RobotModel
from wbc.scenario.world import geometry_entry, surface_plane
from wbc.supports import Support

__all__ = ["build_supports"]

Array = NDArray[np.float64]


def build_supports(loaded: LoadedScenario, robot: RobotModel) -> list[Support]:
    """The rigid supports of a floating base (feet, resting hands), checked against the robot.

    A plane support on a ``sole`` geometry without ``half_size`` takes the largest sole
    rectangle centred on its frame that the sole's corners contain.
    """
    spec = loaded.spec
    if spec.supports and not robot.floating_base:
        raise loaded.error(
            "supports", f"{robot.name} has a fixed base: rigid supports need a floating base"
        )
    out = []
    for i, sp in enumerate(spec.supports):
        field = f"supports.{i}"
        try:
            robot.frame_id(sp.frame)
        except FrameNotFound as exc:
            raise loaded.error(f"{field}.frame", str(exc)) from None
        half = sp.half_size
        entry = None
        if sp.geometry is not None:
            try:
                entry = geometry_entry(robot, sp.geometry)
            except ConfigError as exc:
                raise loaded.error(f"{field}.geometry", exc.reason) from None
        if sp.type == "plane" and half is None:
            if entry is None or entry.get("shape") != "sole":
                raise loaded.error(
                    f"{field}.half_size",
                    "a plane support needs half_size [X, Y] [m] or a 'sole' geometry to take "
                    "it from",
                )
            c = np.asarray(entry["corners"], dtype=float)
            half = (
                float(min(c[:, 0].max(), -c[:, 0].min())),
                float(min(c[:, 1].max(), -c[:, 1].min())),
            )
            if not (half[0] > 0 and half[1] > 0):
                raise loaded.error(
                    f"{field}.half_size",
                    f"the sole '{sp.geometry}' does not surround the origin of '{sp.frame}': give "
                    "half_size",
                )
        normal: Array | tuple[float, ...] | None = sp.normal
        if sp.type in ("point", "line") and normal is None:
            normal = surface_plane(spec, sp.surface).normal
        try:
            out.append(
                Support(
                    sp.name,
                    sp.frame,
                    kind=sp.type,
                    friction=sp.friction,
                    half_size=half if sp.type == "plane" else None,
                    min_normal_force=sp.min_normal_force,
                    max_normal_force=np.inf if sp.max_normal_force is None else sp.max_normal_force,
                    normal=None if normal is None else tuple(np.asarray(normal, dtype=float)),
                    offset=tuple(sp.offset),
                    kp=sp.kp,
                    kd=sp.kd,
                    line_axis=tuple(sp.line_axis),
                    half_length=sp.half_length,
                )
            )
        except ConfigError as exc:
            raise loaded.error(f"{field}.{exc.field or 'type'}", exc.reason) from None
    return out
