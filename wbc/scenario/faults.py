"""The plant's injected faults from the ``faults:`` list, through a registry keyed by ``type``."""

from __future__ import annotations

from wbc.config import LoadedScenario
from wbc.errors import ConfigError
from wbc.plant import (
    FaultSchedule,
    SensorDropout,
    SensorSpike,
    SensorStuck,
    SurfaceMoved,
    SurfaceRemoved,
)

__all__ = ["FAULTS", "build_faults"]


#: fault ``type`` → the plant's fault value type
FAULTS: dict[str, type] = {
    "surface_moved": SurfaceMoved,
    "surface_removed": SurfaceRemoved,
    "sensor_dropout": SensorDropout,
    "sensor_stuck": SensorStuck,
    "sensor_spike": SensorSpike,
}


def build_faults(loaded: LoadedScenario) -> FaultSchedule | None:
    """The plant's fault schedule from the ``faults:`` list (None without faults).

    Surfaces must be surfaces of the environment, channels the names of contacts; errors name the
    file, line and field.
    """
    spec = loaded.spec
    if not spec.faults:
        return None
    surfaces = [s.name for s in spec.environment.surfaces]
    channels = [c.name for c in spec.contacts]
    faults = []
    for i, f in enumerate(spec.faults):
        field = f"faults.{i}"
        if hasattr(f, "surface") and f.surface not in surfaces:
            raise loaded.error(
                f"{field}.surface",
                f"unknown surface '{f.surface}'; surfaces: {', '.join(surfaces) or '(none)'}",
            )
        if hasattr(f, "channel") and f.channel not in channels:
            raise loaded.error(
                f"{field}.channel",
                f"unknown force channel '{f.channel}'; channels (contact names): "
                f"{', '.join(channels) or '(none)'}",
            )
        cls = FAULTS[f.type]
        try:
            faults.append(cls(**f.model_dump(exclude={"type"})))
        except ConfigError as exc:
            raise loaded.error(f"{field}.{exc.field or 'type'}", exc.reason) from None
    return FaultSchedule(faults, surfaces, channels, 1.0 / spec.control_rate)
