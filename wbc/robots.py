"""Robot folders: ``robots/<name>/`` with a ``robot.yaml``, its URDF and a README.

``load("puma560")`` reads the folder's ``robot.yaml`` (validated), builds the pinocchio model
from the URDF (fixed or free-flyer root), applies the armature and torque limits that a URDF
cannot carry, and returns a :class:`wbc.model.RobotModel`.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pinocchio as pin
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from wbc.errors import ConfigError
from wbc.model import RobotInfo, RobotModel

_ERD_PREFIX = "example-robot-data:"


def _repo_root() -> Path:
    return Path(__file__).resolve().parent.parent


def robots_dir() -> Path:
    """Folder holding the robot folders: bundled in the wheel, or ``robots/`` of the checkout."""
    bundled = Path(__file__).resolve().parent / "_bundled" / "robots"
    return bundled if bundled.is_dir() else _repo_root() / "robots"


def example_robot_data_dir() -> Path:
    """Where example-robot-data (version 6, data only) keeps its robots folder."""
    import sysconfig

    for key in ("purelib", "platlib", "data"):
        base = Path(sysconfig.get_paths()[key])
        for candidate in (
            base / "cmeel.prefix" / "share" / "example-robot-data" / "robots",
            base.parent.parent.parent / "share" / "example-robot-data" / "robots",
        ):
            if candidate.is_dir():
                return candidate
    raise ConfigError("example-robot-data is not installed: pip install example-robot-data")


class _Tool(BaseModel):
    model_config = ConfigDict(extra="forbid")
    frame: str
    radius: float = Field(ge=0.0)


class RobotYaml(BaseModel):
    """Schema of ``robot.yaml``; unknown keys are errors."""

    model_config = ConfigDict(extra="forbid")
    name: str
    description: str = ""
    urdf: str
    base: Literal["fixed", "floating"] = "fixed"
    package_dirs: list[str] = Field(default_factory=list)
    armature: dict[str, float] = Field(default_factory=dict)
    torque_limits: dict[str, float] = Field(default_factory=dict)
    poses: dict[str, dict[str, float]] = Field(default_factory=dict)
    tools: dict[str, _Tool] = Field(default_factory=dict)
    contact_geometry: list[dict[str, Any]] = Field(default_factory=list)
    experiments: dict[str, dict[str, Any]] = Field(default_factory=dict)
    frames: dict[str, Any] = Field(default_factory=dict)
    notes: Any = None


def available() -> list[str]:
    """Names of the robot folders (those holding a robot.yaml)."""
    root = robots_dir()
    if not root.is_dir():
        return []
    return sorted(p.name for p in root.iterdir() if (p / "robot.yaml").is_file())


def read_robot_yaml(name: str) -> tuple[RobotYaml, Path]:
    """Parse and validate ``robots/<name>/robot.yaml``; return it and its folder."""
    folder = robots_dir() / name
    path = folder / "robot.yaml"
    if not path.is_file():
        raise ConfigError(
            f"unknown robot '{name}'; robots: {', '.join(available()) or '(none)'}",
            field="robot",
        )
    try:
        raw = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        raise ConfigError(
            f"YAML syntax error: {exc}", file=str(path), line=mark.line + 1 if mark else None
        ) from None
    try:
        return RobotYaml.model_validate(raw), folder
    except ValidationError as exc:
        err = exc.errors()[0]
        field = ".".join(str(p) for p in err["loc"])
        raise ConfigError(err["msg"], file=str(path), field=field) from None


def resolve_urdf(spec: RobotYaml, folder: Path) -> tuple[Path, list[str]]:
    """Absolute URDF path and the package directories needed to find its meshes."""
    if spec.urdf.startswith(_ERD_PREFIX):
        erd = example_robot_data_dir()
        urdf = erd / spec.urdf[len(_ERD_PREFIX) :]
        package_dirs = [str(erd.parent.parent), str(erd), str(erd.parent)]
    else:
        urdf = folder / spec.urdf
        package_dirs = [str(folder), str(folder.parent)]
    package_dirs += [str((folder / p).resolve()) for p in spec.package_dirs]
    if not urdf.is_file():
        raise ConfigError(f"URDF not found: {urdf}", file=str(folder / "robot.yaml"), field="urdf")
    return urdf, package_dirs


@functools.lru_cache(maxsize=16)
def _load_cached(name: str, with_visuals: bool) -> RobotModel:
    spec, folder = read_robot_yaml(name)
    urdf, package_dirs = resolve_urdf(spec, folder)
    root = pin.JointModelFreeFlyer() if spec.base == "floating" else None
    if root is None:
        model = pin.buildModelFromUrdf(str(urdf))
    else:
        model = pin.buildModelFromUrdf(str(urdf), root)
    visual = None
    if with_visuals:
        try:
            visual = pin.buildGeomFromUrdf(
                model, str(urdf), pin.GeometryType.VISUAL, package_dirs=package_dirs
            )
        except (RuntimeError, ValueError):
            visual = None
    robot = RobotModel(model, name=spec.name, visual_model=visual, info=_info(spec))
    where = str(folder / "robot.yaml")
    for joint, value in spec.armature.items():
        robot.model.armature[_v_index(robot, joint, where, "armature")] = value
    if spec.torque_limits:
        limits = np.array(robot.torque_limits, dtype=float)
        for joint, value in spec.torque_limits.items():
            limits[_v_index(robot, joint, where, "torque_limits") - robot.n_base] = value
        robot = RobotModel(
            robot.model, name=spec.name, visual_model=visual, torque_limits=limits, info=robot.info
        )
    for pose_name, joints in spec.poses.items():
        for joint in joints:
            _v_index(robot, joint, where, f"poses.{pose_name}")
    return robot


def _v_index(robot: RobotModel, joint: str, file: str, field: str) -> int:
    if joint not in robot.actuated_joint_names:
        raise ConfigError(
            f"joint '{joint}' not in {robot.name}; joints: {', '.join(robot.actuated_joint_names)}",
            file=file,
            field=f"{field}.{joint}",
        )
    return robot.joint_v_index(joint)


def _info(spec: RobotYaml) -> RobotInfo:
    return RobotInfo(
        tools={k: (t.frame, t.radius) for k, t in spec.tools.items()},
        poses=spec.poses,
        contact_geometry=tuple(spec.contact_geometry),
        experiments=spec.experiments,
        extra={"description": spec.description, "frames": spec.frames, "notes": spec.notes},
    )


def load(name: str, *, visuals: bool = True) -> RobotModel:
    """Load robot ``name`` from its folder; a fresh copy each call (safe to mutate).

    Raises:
        ConfigError: the robot does not exist (the message lists those that do) or its
            robot.yaml is invalid.

    """
    return _load_cached(name, visuals).copy()
