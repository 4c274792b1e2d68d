"""Motion tasks from their specs, through a registry keyed by the YAML ``type``."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from wbc.config import CoMSpec, FramePositionSpec, LoadedScenario
from wbc.contacts import Contact
from wbc.errors import ConfigError, FrameNotFound
from wbc.model import RobotModel
from wbc.scenario.contacts import ContactChannel
from wbc.scenario.signals import build_signal
from wbc.tasks import (
    CoMTask,
    FrameOrientation,
    FramePosition,
    JointTask,
    LinkPointAxis,
    MotionTask,
    PostureTask,
)

__all__ = ["TASK_BUILDERS", "build_tasks"]


def build_tasks(
    loaded: LoadedScenario, robot: RobotModel, channels: list[ContactChannel]
) -> list[MotionTask]:
    """Motion tasks through the registry keyed by ``type``."""
    tasks = []
    contacts = {ch.contact.name: ch.contact for ch in channels}
    for i, t in enumerate(loaded.spec.motion):
        field = f"motion.{i}"
        builder = TASK_BUILDERS.get(t.type)
        if builder is None:  # pragma: no cover - the schema forbids unknown types
            raise loaded.error(f"{field}.type", f"unknown task type {t.type!r}")
        try:
            tasks.append(builder(t, robot, contacts).prioritise(t.level, t.weight))
        except FrameNotFound as exc:
            key = "joint" if exc.kind == "joint" else "frame"
            raise loaded.error(f"{field}.{key}", str(exc)) from None
        except ConfigError as exc:
            raise loaded.error(f"{field}.{exc.field or 'type'}", exc.reason) from None
    return tasks


def _axis_references(t: FramePositionSpec | CoMSpec) -> list[Any] | None:
    """One reference signal per task axis (None: hold that axis), or None for no reference."""
    if t.reference is None:
        return None
    if len(t.reference) != len(t.axes):
        raise ConfigError(
            f"reference needs one entry per axis of '{t.axes}', got {len(t.reference)}",
            field="reference",
        )
    return [None if r is None else build_signal(r) for r in t.reference]


def _frame_position(
    t: FramePositionSpec, robot: RobotModel, contacts: Mapping[str, Contact]
) -> MotionTask:
    refs = _axis_references(t)
    return FramePosition(
        t.name,
        robot,
        t.frame,
        point=t.point,
        axes=t.axes,
        target=refs,
        relative=True,
        kp=t.kp,
        kd=t.kd,
    )


def _link_point_axis(t: Any, robot: RobotModel, contacts: Mapping[str, Contact]) -> MotionTask:
    follow = None
    point = t.point
    if t.contact is not None:
        if t.contact not in contacts:
            raise ConfigError(
                f"unknown contact '{t.contact}'; contacts: {', '.join(contacts)}", field="contact"
            )
        follow = contacts[t.contact]
        if follow.frame != t.frame:
            raise ConfigError(
                f"contact '{t.contact}' is on frame '{follow.frame}', not '{t.frame}'",
                field="contact",
            )
        point = follow.point
    elif point == "contact":
        raise ConfigError("point: contact needs 'contact: <name>'", field="point")
    return LinkPointAxis(
        t.name,
        robot,
        t.frame,
        point=point,
        axis=t.axis,
        target=build_signal(t.reference),
        kp=t.kp,
        kd=t.kd,
        follow=follow,
    )


def _com(t: CoMSpec, robot: RobotModel) -> MotionTask:
    refs = _axis_references(t)
    return CoMTask(t.name, robot, axes=t.axes, target=refs, relative=True, kp=t.kp, kd=t.kd)


TASK_BUILDERS: dict[str, Callable[[Any, RobotModel, Mapping[str, Contact]], MotionTask]] = {
    "frame_position": _frame_position,
    "frame_orientation": lambda t, r, c: FrameOrientation(t.name, r, t.frame, kp=t.kp, kd=t.kd),
    "link_point_axis": _link_point_axis,
    "joint": lambda t, r, c: JointTask(
        t.name, r, t.joint, target=build_signal(t.reference), relative=True, kp=t.kp, kd=t.kd
    ),
    "posture": lambda t, r, c: PostureTask(
        t.name, r, joints=t.joints, target=dict(t.target) or None, kp=t.kp, kd=t.kd
    ),
    "com": lambda t, r, c: _com(t, r),
}
