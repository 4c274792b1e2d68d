"""Task configs (scenarios): the YAML schema, validated into frozen specs.

YAML → :func:`load_scenario` → a frozen :class:`ScenarioSpec` (pydantic, ``schema_version: 1``).
Unknown keys and unknown ``type`` values are errors listing what is allowed; every error names
the file, the line and the field. Nothing here builds robots or controllers: that is
:mod:`wbc.scenario`, which maps specs to objects through explicit registries.
"""

from __future__ import annotations

import dataclasses
import difflib
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, Literal, Union

import yaml
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    create_model,
    field_validator,
    model_validator,
)

from wbc.errors import ConfigError
from wbc.force_control import AOBDesign, FusionDesign, PIDesign, StateFeedbackDesign

SCHEMA_VERSION = 1


class _Spec(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


Vec3 = tuple[float, float, float]


def _nonzero(v: Vec3 | None, what: str) -> Vec3 | None:
    if v is not None and sum(x * x for x in v) < 1e-18:
        raise ValueError(f"{what} has zero length")
    return v


# --------------------------------------------------------------------------- reference signals
class ConstantRef(_Spec):
    """r(t) = value."""

    type: Literal["constant"]
    value: float


class StepRef(_Spec):
    """r = initial before ``time`` [s], final after."""

    type: Literal["step"]
    time: float
    initial: float
    final: float


class SquareRef(_Spec):
    """Square wave between ``first`` and ``second`` with ``period`` [s], starting at ``start``."""

    type: Literal["square"]
    first: float
    second: float
    period: float = Field(gt=0)
    duty: float = Field(default=0.5, gt=0, lt=1)
    start: float = 0.0


class SineRef(_Spec):
    """offset + amplitude·sin(2π·frequency·(t − start) + phase) for t ≥ start, offset before."""

    type: Literal["sine"]
    amplitude: float
    frequency: float = Field(gt=0, description="[Hz]")
    offset: float = 0.0
    phase: float = 0.0
    start: float = 0.0


class RampRef(_Spec):
    """Linear ramp from ``initial`` at ``start`` to ``final`` at ``end`` [s]."""

    type: Literal["ramp"]
    initial: float
    final: float
    start: float
    end: float


class SegmentSpec(_Spec):
    """One segment of a sequence: from ``at`` [s] on, a value or a signal in local time."""

    at: float
    value: float | None = None
    signal: ReferenceSpec | None = None

    @model_validator(mode="after")
    def _one_of(self) -> SegmentSpec:
        if (self.value is None) == (self.signal is None):
            raise ValueError("a segment needs exactly one of 'value' or 'signal'")
        return self


class SequenceRef(_Spec):
    """Piecewise reference: segments in increasing ``at``."""

    type: Literal["sequence"]
    segments: tuple[SegmentSpec, ...] = Field(min_length=1)


ReferenceSpec = Annotated[
    Union[ConstantRef, StepRef, SquareRef, SineRef, RampRef, SequenceRef],  # noqa: UP007
    Field(discriminator="type"),
]
SegmentSpec.model_rebuild()
RefOrNumber = float | ReferenceSpec


# --------------------------------------------------------------------------- force controllers
def _design_model(name: str, design: type, tag: str) -> type[BaseModel]:
    """A pydantic model mirroring a force-controller design dataclass (kept in sync by code)."""
    hints = typing.get_type_hints(design)
    fields: dict[str, Any] = {"type": (Literal[tag], ...)}  # type: ignore[valid-type]
    for f in dataclasses.fields(design):
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
        else:
            default = ...
        fields[f.name] = (hints[f.name], default)
    return create_model(  # type: ignore[call-overload]
        name,
        __config__=ConfigDict(extra="forbid", frozen=True, arbitrary_types_allowed=True),
        __doc__=f"YAML form of {design.__name__}: {(design.__doc__ or '').strip().splitlines()[0]}",
        **fields,
    )


PIForceSpec = _design_model("PIForceSpec", PIDesign, "pi")
StateFeedbackForceSpec = _design_model(
    "StateFeedbackForceSpec", StateFeedbackDesign, "state_feedback"
)
AOBForceSpec = _design_model("AOBForceSpec", AOBDesign, "aob")
FusionSpec = _design_model("FusionSpec", FusionDesign, "deflection")
FORCE_DESIGNS: dict[str, type] = {
    "pi": PIDesign,
    "state_feedback": StateFeedbackDesign,
    "aob": AOBDesign,
}

ForceControllerSpec = Annotated[
    Union[PIForceSpec, StateFeedbackForceSpec, AOBForceSpec],  # noqa: UP007  # type: ignore[valid-type]
    Field(discriminator="type"),
]


# --------------------------------------------------------------------------- environment
class SurfaceSpec(_Spec):
    """A plane (half-space) of the environment; the normal points toward the robot."""

    name: str
    type: Literal["plane"] = "plane"
    point: Vec3
    normal: Vec3
    stiffness: float = Field(gt=0, description="plant contact stiffness [N/m]")
    damping: float = Field(default=0.0, ge=0, description="[N·s/m]")
    friction: float = Field(default=0.0, ge=0, description="kinetic Coulomb coefficient μ")
    static_friction: float | None = Field(default=None, ge=0)
    size: tuple[float, float] = Field(default=(0.6, 0.6), description="drawn extent [m]")

    @field_validator("normal")
    @classmethod
    def _normal(cls, v: Vec3) -> Vec3:
        return _nonzero(v, "normal")  # type: ignore[return-value]


class EnvironmentSpec(_Spec):
    """Surfaces the robot can touch."""

    surfaces: tuple[SurfaceSpec, ...] = ()


# --------------------------------------------------------------------------- contacts
class ContactSpec(_Spec):
    """A controlled contact: rows nᵀJ on ``frame``, a force controller and a force reference."""

    name: str
    frame: str
    surface: str
    geometry: str | None = Field(
        default=None, description="robot contact geometry (robot.yaml) the plant simulates"
    )
    point: Vec3 | Literal["auto"] = "auto"
    normal: Vec3 | None = None
    type: Literal["point", "line", "plane"] = "point"
    moment_axes: tuple[Vec3, ...] | None = None
    stiffness: float = Field(gt=0, description="model stiffness k̂_s [N/m]")
    priority: int = Field(default=0, ge=0)
    sensor: Literal["wrist", "environment"] = "wrist"
    estimate_point: bool = Field(
        default=False, description="re-estimate the contact point every tick from the geometry"
    )
    force_controller: ForceControllerSpec = Field(default_factory=lambda: AOBForceSpec(type="aob"))
    fusion: FusionSpec | None = Field(  # type: ignore[valid-type]
        default=None,
        description="fuse the reading with the contact deflection (needs 'geometry'); none: raw",
    )
    reference: RefOrNumber = -5.0

    @field_validator("normal")
    @classmethod
    def _normal(cls, v: Vec3 | None) -> Vec3 | None:
        return _nonzero(v, "normal")


# --------------------------------------------------------------------------- motion tasks
class _Task(_Spec):
    name: str
    kp: float = Field(default=100.0, ge=0, description="[1/s²]")
    kd: float | None = Field(default=None, ge=0, description="[1/s]; default critical 2√kp")


class FramePositionSpec(_Task):
    """Position of a point on a frame along world axes."""

    type: Literal["frame_position"]
    frame: str
    point: Vec3 = (0.0, 0.0, 0.0)
    axes: str = "xyz"
    reference: tuple[RefOrNumber | None, ...] | None = Field(
        default=None, description="per axis, offsets from the start position [m]"
    )


class FrameOrientationSpec(_Task):
    """Orientation of a frame, held at its start value."""

    type: Literal["frame_orientation"]
    frame: str


class LinkPointAxisSpec(_Task):
    """A point on a link along a link-fixed axis (the paper's contact position along Z3)."""

    type: Literal["link_point_axis"]
    frame: str
    point: Vec3 | Literal["contact"] = "contact"
    contact: str | None = Field(default=None, description="follow this contact's point")
    axis: Vec3 = (0.0, 0.0, 1.0)
    reference: RefOrNumber = 0.0


class JointSpec(_Task):
    """One joint (e.g. joint 4 on a sinusoid); reference offsets from the start angle [rad]."""

    type: Literal["joint"]
    joint: str
    reference: RefOrNumber = 0.0


class PostureSpec(_Task):
    """Posture of the named joints (all actuated by default); targets keyed by joint name."""

    type: Literal["posture"]
    joints: tuple[str, ...] | None = None
    target: dict[str, float] = Field(default_factory=dict)


class CoMSpec(_Task):
    """Centre of mass along world axes."""

    type: Literal["com"]
    axes: str = "xyz"


TaskSpec = Annotated[
    Union[  # noqa: UP007
        FramePositionSpec, FrameOrientationSpec, LinkPointAxisSpec, JointSpec, PostureSpec, CoMSpec
    ],
    Field(discriminator="type"),
]


# --------------------------------------------------------------------------- faults
class _Fault(_Spec):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class SurfaceMovedFault(_Fault):
    """A surface translates by ``displacement`` [m] (world) at ``time`` [s], over ``duration``."""

    type: Literal["surface_moved"]
    surface: str
    time: float = Field(ge=0, description="[s]")
    displacement: Vec3 = Field(description="[m], world axes")
    duration: float = Field(default=0.0, ge=0, description="[s]; 0 is a jump")


class SurfaceRemovedFault(_Fault):
    """A surface is gone from ``time`` [s] on."""

    type: Literal["surface_removed"]
    surface: str
    time: float = Field(ge=0, description="[s]")


class _SensorInterval(_Fault):
    channel: str = Field(description="force channel (contact) name")
    start: float = Field(ge=0, description="[s]")
    end: float = Field(description="[s], after start")

    @field_validator("end")
    @classmethod
    def _after_start(cls, end: float, info: Any) -> float:
        start = info.data.get("start")
        if start is not None and not end > start:
            raise ValueError(f"end must be after start ({start} s)")
        return end


class SensorDropoutFault(_SensorInterval):
    """A force channel delivers no reading (NaN) for start ≤ t < end [s]."""

    type: Literal["sensor_dropout"]


class SensorStuckFault(_SensorInterval):
    """A force channel repeats its last reading before ``start`` until ``end`` [s]."""

    type: Literal["sensor_stuck"]


class SensorSpikeFault(_Fault):
    """``value`` [N] is added to a force channel on the tick nearest each of ``times`` [s]."""

    type: Literal["sensor_spike"]
    channel: str = Field(description="force channel (contact) name")
    times: tuple[float, ...] = Field(min_length=1, description="[s]")
    value: float = Field(description="[N], e.g. 1e200")


FaultSpec = Annotated[
    Union[  # noqa: UP007
        SurfaceMovedFault,
        SurfaceRemovedFault,
        SensorDropoutFault,
        SensorStuckFault,
        SensorSpikeFault,
    ],
    Field(discriminator="type"),
]


# --------------------------------------------------------------------------- controller, plant
class RankSpec(_Spec):
    """Rank-deficiency handling (DESIGN §5)."""

    policy: Literal["damped", "drop", "remove_singular"] = "damped"
    tolerance: float = Field(default=1e-4, gt=0)
    threshold: float = Field(default=2e-2, gt=0)
    damping_max: float = Field(default=2e-2, gt=0)


class ControllerSpec(_Spec):
    """Whole-body controller: the analytic eq. (25) or the hierarchical QP."""

    type: Literal["analytic", "hqp"] = "hqp"
    contact_rank: RankSpec = RankSpec()
    motion_rank: RankSpec = RankSpec()
    qp_backend: Literal["proxqp", "daqp", "quadprog"] = "proxqp"
    torque_limits: bool = True
    joint_limit_horizon: float | None = Field(default=None, gt=0, description="[s]")
    force_feedforward: Literal["estimate", "measured"] = Field(
        default="estimate",
        description="f̂_c of eq. (11): each channel's force estimate (the AOB's Kalman f̂) or "
        "the raw sensor reading",
    )


class NoiseSpec(_Spec):
    """Force-sensor noise: static variance, growing toward ``sliding_variance`` when sliding."""

    variance: float = Field(default=0.0, ge=0, description="[N²] (paper ≈ 0.6)")
    sliding_variance: float | None = Field(default=None, ge=0, description="[N²] (paper ≈ 100)")
    sliding_speed: float = Field(default=0.01, gt=0, description="[m/s] at full sliding variance")
    bias: float = Field(default=0.0, description="[N]")
    delay_ticks: int = Field(default=0, ge=0)


class FrictionSpec(_Spec):
    """Joint friction of the plant: from robot.yaml ('robot'), none, or explicit per joint."""

    source: Literal["none", "robot", "explicit"] = "none"
    scale: float = Field(default=1.0, ge=0)
    viscous: dict[str, float] = Field(default_factory=dict, description="[N·m·s/rad]")
    coulomb: dict[str, float] = Field(default_factory=dict, description="[N·m]")


class PlantSpec(_Spec):
    """The simulated world: rates, model mismatch, friction, sensor noise, seed.

    ``ideal: true`` makes the plant what the controller believes: each surface as stiff as the
    k̂_s of the contact touching it, no contact damping, no friction, no noise, no mass error.
    """

    ideal: bool = False
    physics_rate: float = Field(default=5000.0, gt=0, description="[Hz]")
    mass_scale: float = Field(default=1.0, gt=0)
    stiffness_scale: float = Field(
        default=1.0, gt=0, description="factor on every surface stiffness (mismatch vs k̂_s)"
    )
    joint_friction: FrictionSpec = FrictionSpec()
    torque_noise: float = Field(default=0.0, ge=0, description="std [N·m]")
    noise: NoiseSpec = NoiseSpec()
    seed: int = 0


class ScenarioSpec(_Spec):
    """A whole scenario: robot, environment, contacts, motion, controller, plant, duration."""

    schema_version: Literal[1]
    extends: str | None = Field(
        default=None, description="a bundled scenario or a path this one overrides"
    )
    name: str
    description: str = ""
    robot: str
    initial_pose: str | dict[str, float]
    preload: bool = Field(
        default=True,
        description="start pressed: move q0 so each contact already carries its force at t = 0",
    )
    duration: float = Field(gt=0, description="[s]")
    control_rate: float = Field(default=500.0, gt=0, description="[Hz]")
    environment: EnvironmentSpec = EnvironmentSpec()
    contacts: tuple[ContactSpec, ...] = ()
    motion: tuple[TaskSpec, ...] = ()
    controller: ControllerSpec = ControllerSpec()
    plant: PlantSpec = PlantSpec()
    faults: tuple[FaultSpec, ...] = Field(
        default=(), description="surfaces that move or vanish, readings that fail (plant side)"
    )

    @model_validator(mode="after")
    def _names(self) -> ScenarioSpec:
        surfaces = [s.name for s in self.environment.surfaces]
        for i, c in enumerate(self.contacts):
            if c.surface not in surfaces:
                raise _FieldError(
                    f"contacts.{i}.surface",
                    f"unknown surface '{c.surface}'; surfaces: {', '.join(surfaces) or '(none)'}",
                )
        for kind, names in (
            ("surface", surfaces),
            ("contact", [c.name for c in self.contacts]),
            ("task", [t.name for t in self.motion]),
        ):
            dup = {n for n in names if names.count(n) > 1}
            if dup:
                raise ValueError(f"{kind} names must be unique; repeated: {', '.join(sorted(dup))}")
        return self


class _FieldError(ValueError):
    """A model-level check that knows the exact field it is about."""

    def __init__(self, field: str, message: str) -> None:
        self.field = field
        super().__init__(message)


# --------------------------------------------------------------------------- loading
@dataclasses.dataclass(frozen=True)
class LoadedScenario:
    """A validated scenario with where it came from (for error messages).

    Attributes:
        spec: the validated spec.
        path: the YAML file, or None when built from a mapping.
        lines: field path ("contacts.0.frame") → line number in the file (1-based).

    """

    spec: ScenarioSpec
    path: Path | None
    lines: Mapping[str, int]

    def error(self, field: str, message: str) -> ConfigError:
        """A ConfigError about ``field`` with the file and the closest known line."""
        return ConfigError(
            message,
            file=str(self.path) if self.path else None,
            line=line_of(self.lines, field),
            field=field,
        )


def line_of(lines: Mapping[str, int], field: str) -> int | None:
    """Line of ``field`` or of its closest parent that has one."""
    parts = field.split(".")
    while parts:
        key = ".".join(parts)
        if key in lines:
            return lines[key]
        parts.pop()
    return None


def _node_lines(node: yaml.Node, prefix: str, out: dict[str, int]) -> None:
    if isinstance(node, yaml.MappingNode):
        for key, value in node.value:
            path = f"{prefix}.{key.value}" if prefix else str(key.value)
            out[path] = key.start_mark.line + 1
            _node_lines(value, path, out)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            path = f"{prefix}.{i}" if prefix else str(i)
            out[path] = item.start_mark.line + 1
            _node_lines(item, path, out)


def _allowed_keys(loc: tuple[Any, ...]) -> list[str] | None:
    """Field names allowed at the parent of ``loc`` (for 'extra key' errors)."""
    tp: Any = ScenarioSpec
    for part in loc[:-1]:
        if _is_marker(part):
            continue
        tp = _descend(tp, part)
        if tp is None:
            return None
    model = _as_model(tp)
    return list(model.model_fields) if model else None


def _as_model(tp: Any) -> type[BaseModel] | None:
    if isinstance(tp, type) and issubclass(tp, BaseModel):
        return tp
    return None


_UNIONS = (Union, types.UnionType)
_SCALAR_NAMES = {"float", "int", "str", "bool", "none", "tuple", "list", "dict"}


def _strip(tp: Any) -> Any:
    while True:
        origin = typing.get_origin(tp)
        if origin is Annotated:
            tp = typing.get_args(tp)[0]
        elif origin in (Union, types.UnionType):
            args = [a for a in typing.get_args(tp) if a is not type(None)]
            if len(args) == 1:
                tp = args[0]
            else:
                return tp
        else:
            return tp


def _descend(tp: Any, part: Any) -> Any:
    tp = _strip(tp)
    model = _as_model(tp)
    if model is not None:
        field = model.model_fields.get(str(part))
        return field.annotation if field else None
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (tuple, list) and isinstance(part, int):
        return args[0] if args else None
    if origin is dict:
        return args[1] if len(args) == 2 else None
    if origin in _UNIONS:
        for a in args:  # a discriminated-union tag names the variant
            member = _strip(a)
            m = _as_model(member)
            if m is not None and "type" in m.model_fields:
                tag = typing.get_args(m.model_fields["type"].annotation)
                if tag and tag[0] == part:
                    return m
            elif typing.get_origin(member) in _UNIONS:
                found = _descend(member, part)
                if found is not None:
                    return found
    return None


def _is_marker(part: Any) -> bool:
    """Whether ``part`` is one of pydantic's union-member or validator names in a location."""
    return isinstance(part, str) and ("[" in part or part.startswith("function-"))


_RANK = {"extra_forbidden": 0, "union_tag_invalid": 1, "union_tag_not_found": 1}


def _most_telling(errors: list[Any]) -> Any:
    """The error a person should read first.

    A mistyped key first, then a bad type tag, then the deepest location (inside a union, the
    member that got furthest).
    """
    return min(errors, key=lambda e: (_RANK.get(e["type"], 2), -len(e["loc"])))


def _format(err: Mapping[str, Any]) -> tuple[str, str]:
    loc = tuple(err["loc"])
    # pydantic puts union-member names, discriminator tags and validator markers into loc;
    # keep only what a person wrote in the YAML: field names, list indices and mapping keys
    parts: list[str] = []
    tp: Any = ScenarioSpec
    for part in loc:
        here = _strip(tp) if tp is not None else None
        in_union = _as_model(here) is None and typing.get_origin(here) in _UNIONS
        if _is_marker(part) or (in_union and part in _SCALAR_NAMES):
            continue
        if not in_union:
            parts.append(str(part))
        tp = _descend(tp, part) if tp is not None else None
    field = ".".join(parts)
    kind = err["type"]
    if kind == "extra_forbidden":
        allowed = _allowed_keys(loc)
        msg = f"unknown key '{loc[-1]}'"
        if allowed:
            close = difflib.get_close_matches(str(loc[-1]), allowed, n=1)
            if close:
                msg += f" (did you mean '{close[0]}'?)"
            msg += f"; allowed keys: {', '.join(allowed)}"
    elif kind == "union_tag_invalid":
        ctx = err.get("ctx", {})
        msg = f"unknown type {ctx.get('tag')!r}; allowed types: {ctx.get('expected_tags', '')}"
    elif kind == "union_tag_not_found":
        msg = f"missing 'type'; allowed types: {err.get('ctx', {}).get('discriminator', '')}"
    elif kind == "missing":
        msg = "missing required field"
    elif kind == "literal_error":
        msg = f"got {err.get('input')!r}; {err['msg'].lower()}"
    else:
        msg = f"{err['msg']} (got {err.get('input')!r})"
    return field, msg


def validate_mapping(
    raw: Any, *, path: Path | None = None, lines: Mapping[str, int] | None = None
) -> LoadedScenario:
    """Validate a mapping (parsed YAML) into a :class:`LoadedScenario`."""
    lines = dict(lines or {})
    where = str(path) if path else None
    if not isinstance(raw, Mapping):
        raise ConfigError("a scenario must be a mapping of keys to values", file=where, line=1)
    version = raw.get("schema_version")
    if version != SCHEMA_VERSION:
        raise ConfigError(
            f"schema_version must be {SCHEMA_VERSION}, got {version!r}",
            file=where,
            line=line_of(lines, "schema_version") or 1,
            field="schema_version",
        )
    try:
        spec = ScenarioSpec.model_validate(raw)
    except ValidationError as exc:
        err = _most_telling(exc.errors())
        ctx_err = err.get("ctx", {}).get("error")
        if isinstance(ctx_err, _FieldError):
            field, msg = ctx_err.field, str(ctx_err)
        else:
            field, msg = _format(err)
        more = len(exc.errors()) - 1
        if more:
            msg += f" (and {more} more problem{'s' if more > 1 else ''})"
        raise ConfigError(msg, file=where, line=line_of(lines, field), field=field) from None
    return LoadedScenario(spec, path, lines)


def tasks_dir() -> Path:
    """Folder of the bundled scenarios: in the wheel, or ``tasks/`` of the checkout."""
    bundled = Path(__file__).resolve().parent / "_bundled" / "tasks"
    return bundled if bundled.is_dir() else Path(__file__).resolve().parent.parent / "tasks"


def bundled_scenarios() -> list[str]:
    """Names of the bundled scenarios."""
    root = tasks_dir()
    return sorted(p.stem for p in root.glob("*.yaml")) if root.is_dir() else []


def resolve_scenario_path(name_or_path: str | Path) -> Path:
    """A scenario file from a path, or from a bundled name; unknown names list what exists."""
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or p.is_file():
        if not p.is_file():
            raise ConfigError(f"scenario file not found: {p}", file=str(p))
        return p
    candidate = tasks_dir() / f"{name_or_path}.yaml"
    if candidate.is_file():
        return candidate
    raise ConfigError(
        f"unknown scenario '{name_or_path}'; bundled scenarios: "
        f"{', '.join(bundled_scenarios()) or '(none)'} (or give a path to a .yaml file)"
    )


def _merge(base: Any, over: Any) -> Any:
    """Deep merge of mappings; any other value (lists included) in ``over`` replaces ``base``."""
    if isinstance(base, Mapping) and isinstance(over, Mapping):
        out = dict(base)
        for k, v in over.items():
            out[k] = _merge(base[k], v) if k in base else v
        return out
    return over


def _read(path: Path) -> tuple[Any, dict[str, int]]:
    text = path.read_text()
    try:
        node = yaml.compose(text)
        raw = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        problem = getattr(exc, "problem", None) or str(exc)
        raise ConfigError(
            f"YAML syntax error: {problem}", file=str(path), line=mark.line + 1 if mark else None
        ) from None
    lines: dict[str, int] = {}
    if node is not None:
        _node_lines(node, "", lines)
    return raw, lines


def load_scenario(name_or_path: str | Path, _seen: tuple[Path, ...] = ()) -> LoadedScenario:
    """Read and validate a scenario file (a path or a bundled name).

    A scenario with ``extends: <name or path>`` is the base scenario deep-merged with this file's
    keys (mappings merge, lists and values replace).
    """
    path = resolve_scenario_path(name_or_path)
    raw, lines = _read(path)
    if isinstance(raw, Mapping) and raw.get("extends") is not None:
        base_name = str(raw["extends"])
        base_path = path.parent / base_name
        target = base_path if base_path.suffix in (".yaml", ".yml") else base_name
        if path.resolve() in _seen:
            raise ConfigError(
                "extends forms a cycle", file=str(path), line=lines.get("extends"), field="extends"
            )
        try:
            base = load_scenario(
                target if Path(target).exists() else base_name, (*_seen, path.resolve())
            )
        except ConfigError as exc:
            if exc.file is None:
                raise ConfigError(
                    exc.reason, file=str(path), line=lines.get("extends"), field="extends"
                ) from None
            raise
        merged = _merge(base.spec.model_dump(exclude={"extends"}), dict(raw))
        merged["extends"] = base_name
        return validate_mapping(merged, path=path, lines=lines)
    return validate_mapping(raw, path=path, lines=lines)
