"""Robot folders: ``robots/<name>/`` with a ``robot.yaml``, its URDF and a README.

``load("puma560")`` reads the folder's ``robot.yaml`` (validated), builds the pinocchio model
from the URDF (fixed or free-flyer root), adds the frames the URDF lacks (``added_frames``: a
humanoid's sole frame on its ankle link), applies the armature and torque limits that a URDF
cannot carry, and returns a :class:`wbc.model.RobotModel`.

robot.yaml keys beyond the URDF (every one validated; an error names file:line:field):

- ``added_frames``: ``{name, parent, translation [m], rpy [rad]}``, a frame fixed to the frame
  ``parent`` (placement parent → new frame, roll-pitch-yaw about the parent's fixed axes);
- ``frames``: named lists of frames the controllers use (``soles``, ``hands``, ``forearms``,
  ``wrist_sensors``); each must exist;
- ``contact_geometry``: shapes attached to frames, in frame coordinates [m]. ``sphere``
  (``center``, ``radius``), ``capsule`` (``from``, ``to``, ``radius``) and ``sole`` (``corners``:
  the corner points of the sole rectangle, ``normal``: the axis of the frame that coincides with
  the floor's normal when the foot is flat, +z). Contact normals are always the surface's, out of
  the environment toward the robot; round shapes need no normal of their own;
- ``poses``: joint name → angle [rad]; ``base_poses``: pose name → the free flyer's
  ``[x, y, z, qx, qy, qz, qw]`` (world, metres and a unit quaternion) for a floating base;
- ``experiments``: the surfaces, supports and contacts a pose was solved for.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import pinocchio as pin
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from wbc.errors import ConfigError
from wbc.model import RobotInfo, RobotModel

_ERD_PREFIX = "example-robot-data:"

#: The ``frames`` lists robot.yaml may name.
FRAME_ROLES = ("soles", "hands", "forearms", "wrist_sensors")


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


Vec3 = Annotated[list[float], Field(min_length=3, max_length=3)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", populate_by_name=True)

    @field_validator("*")
    @classmethod
    def _finite(cls, v: Any) -> Any:
        values = v if isinstance(v, list) else [v]
        for x in values:
            for y in x if isinstance(x, list) else [x]:
                if isinstance(y, float) and not math.isfinite(y):
                    raise ValueError(f"must be finite, got {y}")
        return v


class _Tool(_Strict):
    frame: str
    radius: float = Field(ge=0.0)


class _AddedFrame(_Strict):
    name: str = Field(min_length=1)
    parent: str = Field(min_length=1)
    translation: Vec3
    rpy: Vec3 = Field(default_factory=lambda: [0.0, 0.0, 0.0])
    description: str = ""


class _Sphere(_Strict):
    name: str = Field(min_length=1)
    frame: str
    shape: Literal["sphere"]
    radius: float = Field(gt=0.0)
    center: Vec3 = Field(default_factory=lambda: [0.0, 0.0, 0.0])
    description: str = ""


class _Capsule(_Strict):
    name: str = Field(min_length=1)
    frame: str
    shape: Literal["capsule"]
    radius: float = Field(gt=0.0)
    from_: Vec3 = Field(alias="from")
    to: Vec3
    description: str = ""


class _Sole(_Strict):
    name: str = Field(min_length=1)
    frame: str
    shape: Literal["sole"]
    corners: list[Vec3] = Field(min_length=3)
    normal: Vec3 = Field(default_factory=lambda: [0.0, 0.0, 1.0])
    description: str = ""

    @field_validator("normal")
    @classmethod
    def _unit(cls, v: list[float]) -> list[float]:
        if abs(math.sqrt(sum(x * x for x in v)) - 1.0) > 1e-9:
            raise ValueError(f"must be a unit vector, got {v}")
        return v


ContactGeometry = Annotated[_Sphere | _Capsule | _Sole, Field(discriminator="shape")]
_SHAPES = ("sphere", "capsule", "sole")


class RobotYaml(BaseModel):
    """Schema of ``robot.yaml``; unknown keys are errors."""

    model_config = ConfigDict(extra="forbid")
    name: str
    description: str = ""
    urdf: str
    base: Literal["fixed", "floating"] = "fixed"
    package_dirs: list[str] = Field(default_factory=list)
    armature: dict[str, Annotated[float, Field(ge=0.0)]] = Field(default_factory=dict)
    torque_limits: dict[str, Annotated[float, Field(gt=0.0)]] = Field(default_factory=dict)
    added_frames: list[_AddedFrame] = Field(default_factory=list)
    poses: dict[str, dict[str, float]] = Field(default_factory=dict)
    base_poses: dict[str, Annotated[list[float], Field(min_length=7, max_length=7)]] = Field(
        default_factory=dict
    )
    tools: dict[str, _Tool] = Field(default_factory=dict)
    contact_geometry: list[ContactGeometry] = Field(default_factory=list)
    experiments: dict[str, dict[str, Any]] = Field(default_factory=dict)
    frames: dict[str, Any] = Field(default_factory=dict)
    notes: Any = None

    @field_validator("base_poses")
    @classmethod
    def _unit_quaternions(cls, v: dict[str, list[float]]) -> dict[str, list[float]]:
        for name, base in v.items():
            norm = math.sqrt(sum(x * x for x in base[3:]))
            if not all(math.isfinite(x) for x in base) or abs(norm - 1.0) > 1e-6:
                raise ValueError(
                    f"base pose '{name}' must be [x, y, z, qx, qy, qz, qw] with a unit "
                    f"quaternion, got {base}"
                )
        return v


def available() -> list[str]:
    """Names of the robot folders (those holding a robot.yaml)."""
    root = robots_dir()
    if not root.is_dir():
        return []
    return sorted(p.name for p in root.iterdir() if (p / "robot.yaml").is_file())


def _lines(node: yaml.Node, prefix: str, out: dict[str, int]) -> None:
    """Line of every field path of a composed YAML tree."""
    if isinstance(node, yaml.MappingNode):
        for key, value in node.value:
            path = f"{prefix}.{key.value}" if prefix else str(key.value)
            out[path] = key.start_mark.line + 1
            _lines(value, path, out)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            path = f"{prefix}.{i}" if prefix else str(i)
            out[path] = item.start_mark.line + 1
            _lines(item, path, out)


def _line_of(lines: Mapping[str, int], field: str) -> int | None:
    parts = field.split(".")
    while parts:
        if ".".join(parts) in lines:
            return lines[".".join(parts)]
        parts.pop()
    return None


def read_robot_yaml(name: str) -> tuple[RobotYaml, Path]:
    """Parse and validate ``robots/<name>/robot.yaml``; return it and its folder."""
    folder = robots_dir() / name
    path = folder / "robot.yaml"
    if not path.is_file():
        raise ConfigError(
            f"unknown robot '{name}'; robots: {', '.join(available()) or '(none)'}",
            field="robot",
        )
    text = path.read_text()
    raw = _parsed(text, path)
    try:
        return RobotYaml.model_validate(raw), folder
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = [str(p) for p in err["loc"]]
        if len(loc) > 2 and loc[0] == "contact_geometry" and loc[2] in _SHAPES:
            del loc[2]  # the discriminator's tag is not a field of the file
        field = ".".join(loc)
        raise ConfigError(
            err["msg"], file=str(path), line=_line_of(_field_lines(text), field), field=field
        ) from None


#: libyaml's parser where PyYAML was built with it (the same YAML, ~30 × faster)
_LOADER: type = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def _parsed(text: str, path: Path) -> Any:
    """The data of a robot.yaml; a syntax error is a ConfigError with its file and line."""
    try:
        return yaml.load(text, Loader=_LOADER)  # a safe loader (no Python objects)
    except yaml.YAMLError:
        pass  # the pure-Python parser words the error (its problem and its line)
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        raise ConfigError(
            f"YAML syntax error: {exc}", file=str(path), line=mark.line + 1 if mark else None
        ) from None


def _field_lines(text: str) -> dict[str, int]:
    """Line of every field path of a robot.yaml (for the messages of its errors)."""
    lines: dict[str, int] = {}
    node = yaml.compose(text, Loader=_LOADER)
    if node is not None:
        _lines(node, "", lines)
    return lines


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


class _Where:
    """Turns a field path of robot.yaml into a ConfigError with its file and line."""

    def __init__(self, folder: Path) -> None:
        self.path = folder / "robot.yaml"
        self.file = str(self.path)

    def error(self, field: str, message: str) -> ConfigError:
        lines = _field_lines(self.path.read_text()) if self.path.is_file() else {}
        return ConfigError(message, file=self.file, line=_line_of(lines, field), field=field)


def _add_frames(model: pin.Model, spec: RobotYaml, where: _Where) -> None:
    names = {f.name for f in model.frames}
    for i, f in enumerate(spec.added_frames):
        if f.name in names:
            raise where.error(f"added_frames.{i}.name", f"frame '{f.name}' exists already")
        if f.parent not in names:
            raise where.error(
                f"added_frames.{i}.parent",
                f"frame '{f.parent}' not in {spec.name}; frames: {', '.join(sorted(names))}",
            )
        parent = model.frames[model.getFrameId(f.parent)]
        T_parent_new = pin.SE3(pin.rpy.rpyToMatrix(*f.rpy), np.asarray(f.translation, float))
        model.addFrame(
            pin.Frame(
                f.name,
                parent.parentJoint,
                model.getFrameId(f.parent),
                parent.placement * T_parent_new,
                pin.FrameType.OP_FRAME,
            )
        )
        names.add(f.name)


def _check_frames(model: pin.Model, spec: RobotYaml, where: _Where) -> None:
    names = {f.name for f in model.frames}
    listing = ", ".join(sorted(names))

    def need(frame: str, field: str) -> None:
        if frame not in names:
            raise where.error(field, f"frame '{frame}' not in {spec.name}; frames: {listing}")

    for role, frames in spec.frames.items():
        if role not in FRAME_ROLES:
            raise where.error(
                f"frames.{role}", f"unknown frame role; allowed: {', '.join(FRAME_ROLES)}"
            )
        if not isinstance(frames, list) or not all(isinstance(f, str) for f in frames):
            raise where.error(f"frames.{role}", f"expected a list of frame names, got {frames!r}")
        for i, frame in enumerate(frames):
            need(frame, f"frames.{role}.{i}")
    for tool, t in spec.tools.items():
        need(t.frame, f"tools.{tool}.frame")
    seen: set[str] = set()
    for i, g in enumerate(spec.contact_geometry):
        need(g.frame, f"contact_geometry.{i}.frame")
        if g.name in seen:
            raise where.error(f"contact_geometry.{i}.name", f"geometry '{g.name}' given twice")
        seen.add(g.name)
    for name in spec.base_poses:
        if name not in spec.poses:
            raise where.error(
                f"base_poses.{name}",
                f"no pose '{name}' in poses; poses: {', '.join(spec.poses) or '(none)'}",
            )
        if spec.base != "floating":
            raise where.error(f"base_poses.{name}", "a fixed-base robot has no base pose")


def build(spec: RobotYaml, folder: Path, *, visuals: bool = True) -> RobotModel:
    """The RobotModel of a validated robot.yaml ``spec`` whose files live in ``folder``.

    Raises:
        ConfigError: a frame, joint or pose of ``spec`` does not fit the URDF (file:line:field).

    """
    where = _Where(folder)
    urdf, package_dirs = resolve_urdf(spec, folder)
    root = pin.JointModelFreeFlyer() if spec.base == "floating" else None
    if root is None:
        model = pin.buildModelFromUrdf(str(urdf))
    else:
        model = pin.buildModelFromUrdf(str(urdf), root)
    _add_frames(model, spec, where)
    _check_frames(model, spec, where)
    visual = None
    if visuals:
        try:
            visual = pin.buildGeomFromUrdf(
                model, str(urdf), pin.GeometryType.VISUAL, package_dirs=package_dirs
            )
        except (RuntimeError, ValueError):
            visual = None
    robot = RobotModel(model, name=spec.name, visual_model=visual, info=_info(spec))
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


@functools.lru_cache(maxsize=16)
def _load_cached(name: str, with_visuals: bool) -> RobotModel:
    spec, folder = read_robot_yaml(name)
    return build(spec, folder, visuals=with_visuals)


def _v_index(robot: RobotModel, joint: str, where: _Where, field: str) -> int:
    if joint not in robot.actuated_joint_names:
        raise where.error(
            f"{field}.{joint}",
            f"joint '{joint}' not in {robot.name}; joints: {', '.join(robot.actuated_joint_names)}",
        )
    return robot.joint_v_index(joint)


def _info(spec: RobotYaml) -> RobotInfo:
    return RobotInfo(
        tools={k: (t.frame, t.radius) for k, t in spec.tools.items()},
        poses=spec.poses,
        contact_geometry=tuple(
            g.model_dump(by_alias=True, exclude={"description"}) for g in spec.contact_geometry
        ),
        experiments=spec.experiments,
        extra={
            "description": spec.description,
            "frames": spec.frames,
            "notes": spec.notes,
            "base_poses": {k: list(v) for k, v in spec.base_poses.items()},
            "added_frames": [f.model_dump() for f in spec.added_frames],
        },
    )


def load(name: str, *, visuals: bool = True) -> RobotModel:
    """Load robot ``name`` from its folder; a fresh copy each call (safe to mutate).

    Raises:
        ConfigError: the robot does not exist (the message lists those that do) or its
            robot.yaml is invalid.

    """
    return _load_cached(name, visuals).copy()
