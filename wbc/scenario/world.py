"""What the specs name in the world: the start pose, the surfaces, the robot's contact geometry."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from wbc.config import ScenarioSpec
from wbc.errors import ConfigError
from wbc.geometry import Capsule, Sphere, from_robot_info
from wbc.model import RobotModel
from wbc.plant import Plane

__all__ = ["contact_geometry", "geometry_entry", "initial_configuration", "surface_plane"]

Array = NDArray[np.float64]


def initial_configuration(
    robot: RobotModel, pose: str | Mapping[str, float], base_pose: Any = None
) -> Array:
    """q0 from a named pose of robot.yaml or a mapping joint name → angle [rad].

    ``base_pose`` ([x, y, z] [m], [qx, qy, qz, qw]) replaces the floating base's pose (default:
    the named pose's base pose in robot.yaml, if it has one).
    """
    q = robot.pose(pose) if isinstance(pose, str) else robot.configuration(pose)
    if base_pose is not None:
        if not robot.floating_base:
            raise ConfigError(f"{robot.name} has a fixed base: base_pose does not apply")
        b = np.asarray(base_pose, dtype=float)
        q = q.copy()
        q[:3] = b[:3]
        q[3:7] = b[3:] / np.linalg.norm(b[3:])
    return q


def geometry_entry(robot: RobotModel, name: str) -> dict:
    """The ``contact_geometry`` entry ``name`` of the robot's robot.yaml, as a dict.

    Raises:
        ConfigError: no such entry (the message lists the robot's geometries).

    """
    for entry in robot.info.contact_geometry:
        if entry.get("name") == name:
            return dict(entry)
    names = [e.get("name") for e in robot.info.contact_geometry]
    raise ConfigError(
        f"unknown contact geometry '{name}' for {robot.name}; geometries: "
        f"{', '.join(map(str, names)) or '(none)'}",
        field="geometry",
    )


def contact_geometry(robot: RobotModel, name: str) -> Sphere | Capsule:
    """The sphere or capsule ``name`` of the robot's contact geometry (frame coordinates)."""
    return from_robot_info(geometry_entry(robot, name))


def surface_plane(spec: ScenarioSpec, name: str, stiffness_scale: float = 1.0) -> Plane:
    """The surface ``name`` of the scenario's environment, its stiffness scaled [N/m]."""
    s = next(s for s in spec.environment.surfaces if s.name == name)
    return Plane(
        name=s.name,
        point=np.asarray(s.point),
        normal=np.asarray(s.normal) / np.linalg.norm(s.normal),
        stiffness=s.stiffness * stiffness_scale,
        damping=s.damping,
        friction=s.friction,
        static_friction=s.static_friction,
        size=tuple(s.size),
    )
