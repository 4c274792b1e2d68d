"""Task configs (scenarios): the YAML schema, validated into frozen specs.

YAML → :func:`load_scenario` → a frozen :class:`ScenarioSpec` (pydantic, ``schema_version: 1``).
Unknown keys and unknown ``type`` values are errors listing what is allowed; every error names
the file, the line and the field. Nothing here builds robots or controllers: that is
:mod:`wbc.scenario`, which maps specs to objects through explicit registries.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
import types
import typing
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Annotated, Any, Literal, Union

import yaml
from pydantic import (
    AfterValidator,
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
from wbc.force_control.wrench_estimation import WrenchEstimatorDesign

SCHEMA_VERSION = 1

# --------------------------------------------------------------------------- limits
#: Longest simulated run [s].
MAX_DURATION_S = 3600.0
#: Highest control rate [Hz] (the paper's servo runs at 500 Hz).
MAX_CONTROL_RATE_HZ = 10_000.0
#: Highest plant integration rate [Hz].
MAX_PHYSICS_RATE_HZ = 100_000.0
#: Most plant integration steps in one run, duration × physics_rate (≈ 90 µs each for the PUMA:
#: about 75 minutes of computing).
MAX_PHYSICS_STEPS = 50_000_000
#: Largest scenario file [bytes].
MAX_FILE_BYTES = 1_000_000
#: Deepest nesting of mappings and lists in a scenario file (aliases expanded).
MAX_DEPTH = 40
#: Most YAML nodes in a scenario file once its aliases are expanded (a bundled file has ~300).
MAX_NODES = 50_000


class _Spec(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class _OutOfRange(ValueError):
    """A value outside its allowed range; the message says the range and the value.

    ``sub`` names the field inside the value when the value is a nested record.
    """

    def __init__(self, message: str, sub: str | None = None) -> None:
        self.sub = sub
        super().__init__(message)


def _show(v: Any) -> str:
    text = repr(v)
    return text if len(text) <= 60 else text[:57] + "..."


def _interval(lo: float, hi: float, unit: str, lo_open: bool, integer: bool) -> str:
    left = "(" if lo_open else "["
    span = f"{left}{lo:g}, {hi:g}]" if not integer else f"[{int(lo)}, {int(hi)}]"
    return f"{span} {unit}".rstrip() if unit else span


def _range_check(
    lo: float, hi: float, unit: str, lo_open: bool, integer: bool
) -> Callable[[Any], Any]:
    what = "an integer" if integer else "a finite number"

    def check(v: Any) -> Any:
        low_ok = v > lo if lo_open else v >= lo
        if not (math.isfinite(v) and low_ok and v <= hi):
            raise _OutOfRange(
                f"must be {what} in {_interval(lo, hi, unit, lo_open, integer)}, got {_show(v)}"
            )
        return v

    return check


def Real(lo: float, hi: float, unit: str = "", *, lo_open: bool = False) -> Any:
    """A float type accepting only finite values in [lo, hi] (lo excluded with ``lo_open``)."""
    return Annotated[
        float, Field(allow_inf_nan=True), AfterValidator(_range_check(lo, hi, unit, lo_open, False))
    ]


def Integer(lo: int, hi: int, unit: str = "") -> Any:
    """An int type accepting only values in [lo, hi]."""
    return Annotated[int, AfterValidator(_range_check(lo, hi, unit, False, True))]


_NAME_RE = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,99}")


def _name(v: str) -> str:
    if not _NAME_RE.fullmatch(v):
        raise _OutOfRange(
            "must be 1 to 100 characters from A-Z a-z 0-9 _ . - (not starting with '.' or '-'), "
            f"got {_show(v)}"
        )
    return v


def _label(v: str) -> str:
    if not 1 <= len(v) <= 200 or any(ord(c) < 32 or ord(c) == 127 for c in v):
        raise _OutOfRange(
            f"must be 1 to 200 printable characters (no control characters), got {_show(v)}"
        )
    return v


def _text(v: str) -> str:
    if len(v) > 10_000 or any((ord(c) < 32 and c not in "\n\t") or ord(c) == 127 for c in v):
        raise _OutOfRange(
            f"must be at most 10000 characters, no control characters but newlines and tabs, "
            f"got {_show(v)}"
        )
    return v


#: A name used in paths or looked up by other fields (scenario, robot, surface, contact, task).
Name = Annotated[str, AfterValidator(_name)]
#: A frame, joint, geometry or pose name of the robot model.
Label = Annotated[str, AfterValidator(_label)]
#: Free text (descriptions).
Text = Annotated[str, AfterValidator(_text)]

Length = Real(-100.0, 100.0, "m")  # a coordinate of a point
Component = Real(-1e3, 1e3)  # a component of a direction (normalised where used)
Time = Real(-MAX_DURATION_S, MAX_DURATION_S, "s")
Level = Real(-1e5, 1e5, "(N, m or rad)")  # a reference value: a force, a position, an angle
Angle = Real(-100.0, 100.0, "rad (or m for a prismatic joint)")
Gain = Real(0.0, 1e6, "1/s²")
Stiffness = Real(0.0, 1e9, "N/m", lo_open=True)

Vec3 = tuple[Length, Length, Length]
Direction = tuple[Component, Component, Component]


def _nonzero(v: Direction | None, what: str) -> Direction | None:
    if v is not None and sum(x * x for x in v) < 1e-18:
        raise ValueError(f"{what} has zero length")
    return v


# --------------------------------------------------------------------------- reference signals
class ConstantRef(_Spec):
    """r(t) = value."""

    type: Literal["constant"]
    value: Level


class StepRef(_Spec):
    """r = initial before ``time`` [s], final after."""

    type: Literal["step"]
    time: Time
    initial: Level
    final: Level


class SquareRef(_Spec):
    """Square wave between ``first`` and ``second`` with ``period`` [s], starting at ``start``."""

    type: Literal["square"]
    first: Level
    second: Level
    period: Real(0.0, MAX_DURATION_S, "s", lo_open=True)
    duty: Real(0.0, 0.999, lo_open=True) = 0.5
    start: Time = 0.0


class SineRef(_Spec):
    """offset + amplitude·sin(2π·frequency·(t − start) + phase) for t ≥ start, offset before."""

    type: Literal["sine"]
    amplitude: Level
    frequency: Real(0.0, 1e3, "Hz", lo_open=True)
    offset: Level = 0.0
    phase: Real(-1e3, 1e3, "rad") = 0.0
    start: Time = 0.0


class RampRef(_Spec):
    """Linear ramp from ``initial`` at ``start`` to ``final`` at ``end`` [s]."""

    type: Literal["ramp"]
    initial: Level
    final: Level
    start: Time
    end: Time


class SegmentSpec(_Spec):
    """One segment of a sequence: from ``at`` [s] on, a value or a signal in local time."""

    at: Time
    value: Level | None = None
    signal: ReferenceSpec | None = None

    @model_validator(mode="after")
    def _one_of(self) -> SegmentSpec:
        if (self.value is None) == (self.signal is None):
            raise ValueError("a segment needs exactly one of 'value' or 'signal'")
        return self


class SequenceRef(_Spec):
    """Piecewise reference: segments in increasing ``at``."""

    type: Literal["sequence"]
    segments: tuple[SegmentSpec, ...] = Field(min_length=1, max_length=1000)


ReferenceSpec = Annotated[
    Union[ConstantRef, StepRef, SquareRef, SineRef, RampRef, SequenceRef],  # noqa: UP007
    Field(discriminator="type"),
]
SegmentSpec.model_rebuild()
RefOrNumber = Level | ReferenceSpec


# --------------------------------------------------------------------------- force controllers
#: Allowed range of the design fields, by name: (low, high, unit, low excluded).
DESIGN_RANGES: dict[str, tuple[float, float, str, bool]] = {
    "t_s": (0.0, 100.0, "s", True),
    "criterion": (0.0, 0.5, "", True),
    "K_v": (0.0, 1e4, "1/s", False),
    "K_p": (0.0, 1e6, "", False),
    "K_i": (0.0, 1e7, "", False),
    "order": (1, 8, "", False),
    "q": (0.0, 1e6, "", False),
    "R0": (0.0, 1e6, "N²", True),
    "R_floor": (0.0, 1e6, "N²", True),
    "noise_window": (2, 100_000, "samples", False),
    "offset_time_constant": (0.0, 1e4, "s", True),
    "parameter_time_constant": (0.0, 1e4, "s", True),
    "force_scale": (0.0, 1e5, "N", True),
    "reference_variance": (0.0, 1e6, "N²", True),
    "stiffness_ratio_std": (0.0, 1e3, "", True),
    "damping_time_std": (0.0, 100.0, "s", True),
    "contact_offset_std": (0.0, 1e4, "N", True),
    "friction_std": (0.0, 100.0, "", True),
    "presliding": (0.0, 100.0, "", True),
    "window": (2, 100_000, "samples", False),
    "initial_variance": (0.0, 1e6, "N²", True),
    "noise_floor": (0.0, 1e6, "N²", True),
    # ContactLossDesign
    "threshold": (-1e4, 1e4, "N", False),
    "ticks": (1, 1_000_000, "ticks", False),
    "approach_speed": (0.0, 10.0, "m/s", True),
    "approach_gain": (0.0, 1e4, "1/s", True),
    "max_accel": (0.0, 1e4, "m/s²", True),
}
_ANY_REAL = (-1e12, 1e12, "", False)  # a design field without its own range: finite, bounded


def _bounded(hint: Any, name: str) -> Any:
    """``hint`` with every float and int in it restricted to the range of field ``name``."""
    lo, hi, unit, lo_open = DESIGN_RANGES.get(name, _ANY_REAL)
    if hint is float:
        return Real(lo, hi, unit, lo_open=lo_open)
    if hint is int:
        return Integer(int(lo), int(hi), unit)
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (Union, types.UnionType):
        return Union[tuple(_bounded(a, name) for a in args)]  # noqa: UP007
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return Annotated[tuple[_bounded(args[0], name), ...], Field(max_length=64)]
        return tuple[tuple(_bounded(a, name) for a in args)]
    if dataclasses.is_dataclass(hint):
        return Annotated[hint, AfterValidator(_check_dataclass)]
    return hint


def _check_dataclass(value: Any) -> Any:
    """The ranges of DESIGN_RANGES on the fields of a nested design dataclass."""
    for f in dataclasses.fields(value):
        v = getattr(value, f.name)
        if isinstance(v, int | float) and not isinstance(v, bool):
            lo, hi, unit, lo_open = DESIGN_RANGES.get(f.name, _ANY_REAL)
            try:
                _range_check(lo, hi, unit, lo_open, isinstance(v, int))(v)
            except _OutOfRange as exc:
                raise _OutOfRange(str(exc), sub=f.name) from None
    return value


def _design_model(name: str, design: type, tag: str) -> type[BaseModel]:
    """A pydantic model mirroring a force-controller design dataclass (kept in sync by code).

    Every number of the design gets its range from :data:`DESIGN_RANGES`.
    """
    hints = typing.get_type_hints(design)
    fields: dict[str, Any] = {"type": (Literal[tag], ...)}  # type: ignore[valid-type]
    for f in dataclasses.fields(design):
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
        else:
            default = ...
        fields[f.name] = (_bounded(hints[f.name], f.name), default)
    return create_model(  # type: ignore[call-overload]
        name,
        __config__=ConfigDict(
            extra="forbid", frozen=True, arbitrary_types_allowed=True, allow_inf_nan=False
        ),
        __doc__=f"YAML form of {design.__name__}: {(design.__doc__ or '').strip().splitlines()[0]}",
        **fields,
    )


PIForceSpec = _design_model("PIForceSpec", PIDesign, "pi")
StateFeedbackForceSpec = _design_model(
    "StateFeedbackForceSpec", StateFeedbackDesign, "state_feedback"
)
AOBForceSpec = _design_model("AOBForceSpec", AOBDesign, "aob")
FusionSpec = _design_model("FusionSpec", FusionDesign, "deflection")
WrenchEstimatorSpec = _design_model("WrenchEstimatorSpec", WrenchEstimatorDesign, "wrench")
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

    name: Name
    type: Literal["plane"] = "plane"
    point: Vec3
    normal: Direction
    stiffness: Stiffness = Field(description="plant contact stiffness [N/m]")
    damping: Real(0.0, 1e6, "N·s/m") = Field(default=0.0, description="[N·s/m]")
    friction: Real(0.0, 10.0) = Field(default=0.0, description="kinetic Coulomb coefficient μ")
    static_friction: Real(0.0, 10.0) | None = None
    size: tuple[Real(0.0, 100.0, "m", lo_open=True), Real(0.0, 100.0, "m", lo_open=True)] = Field(
        default=(0.6, 0.6), description="drawn extent [m]"
    )

    @field_validator("normal")
    @classmethod
    def _normal(cls, v: Direction) -> Direction:
        return _nonzero(v, "normal")  # type: ignore[return-value]


class EnvironmentSpec(_Spec):
    """Surfaces the robot can touch."""

    surfaces: tuple[SurfaceSpec, ...] = Field(default=(), max_length=100)


# --------------------------------------------------------------------------- contacts
class ContactSpec(_Spec):
    """A controlled contact: rows nᵀJ on ``frame``, a force controller and a force reference."""

    name: Name
    frame: Label
    surface: Name
    geometry: Label | None = Field(
        default=None, description="robot contact geometry (robot.yaml) the plant simulates"
    )
    point: Vec3 | Literal["auto"] = "auto"
    normal: Direction | None = None
    type: Literal["point", "line", "plane"] = "point"
    moment_axes: tuple[Direction, ...] | None = Field(default=None, max_length=3)
    stiffness: Stiffness = Field(description="model stiffness k̂_s [N/m]")
    priority: Integer(0, 100) = 0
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
    def _normal(cls, v: Direction | None) -> Direction | None:
        return _nonzero(v, "normal")


# --------------------------------------------------------------------------- supports
class SupportSpec(_Spec):
    """A rigid support of a floating base: a foot on the floor, a hand or forearm resting.

    The controllers hold it in place (``J_s q̈ + J̇_s q̇ = K_p e − K_d ė``) and keep its wrench
    in the contact-wrench cone; the plant simulates its ``geometry`` against ``surface``.
    """

    name: Name
    frame: Label = Field(description="plane: the sole frame (z = surface normal); point: the link")
    surface: Name
    geometry: Label | None = Field(
        default=None, description="robot contact geometry (robot.yaml) the plant simulates"
    )
    type: Literal["plane", "point", "line"] = "plane"
    friction: Real(0.0, 10.0, lo_open=True) = Field(default=0.6, description="μ of the cone")
    half_size: (
        tuple[Real(0.0, 10.0, "m", lo_open=True), Real(0.0, 10.0, "m", lo_open=True)] | None
    ) = Field(default=None, description="[m] sole half-lengths; default: from a sole geometry")
    min_normal_force: Real(0.0, 1e6, "N") = Field(default=0.0, description="[N]")
    max_normal_force: Real(0.0, 1e7, "N", lo_open=True) | None = Field(
        default=None, description="[N]; none: unbounded"
    )
    normal: Direction | None = Field(
        default=None, description="point: surface normal (world); default: the surface's"
    )
    offset: Vec3 = Field(
        default=(0.0, 0.0, 0.0), description="point: contact point; line: its centre (frame)"
    )
    line_axis: Direction = Field(
        default=(1.0, 0.0, 0.0), description="line: the line's direction in the frame"
    )
    half_length: Real(0.0, 10.0, "m", lo_open=True) = Field(
        default=0.1, description="line: half its length [m] (centre-of-pressure bound)"
    )
    kp: Gain = Field(default=100.0, description="[1/s²] pose feedback")
    kd: Real(0.0, 1e4, "1/s") | None = Field(default=None, description="[1/s]; default 2√kp")

    @field_validator("normal")
    @classmethod
    def _normal(cls, v: Direction | None) -> Direction | None:
        return _nonzero(v, "normal")

    @field_validator("line_axis")
    @classmethod
    def _line_axis(cls, v: Direction) -> Direction:
        return _nonzero(v, "line_axis")


# --------------------------------------------------------------------------- motion tasks
class _Task(_Spec):
    name: Name
    kp: Gain = Field(default=100.0, description="[1/s²]")
    kd: Real(0.0, 1e4, "1/s") | None = Field(
        default=None, description="[1/s]; default critical 2√kp"
    )
    level: Integer(0, 100) = Field(
        default=0,
        description="priority among the motion tasks, 0 highest; equal levels share one "
        "least-squares level (the contact forces are always above)",
    )
    weight: Real(0.0, 1e6, lo_open=True) = Field(
        default=1.0, description="weight of the task's rows inside its level"
    )


class FramePositionSpec(_Task):
    """Position of a point on a frame along world axes."""

    type: Literal["frame_position"]
    frame: Label
    point: Vec3 = (0.0, 0.0, 0.0)
    axes: Label = "xyz"
    reference: tuple[RefOrNumber | None, ...] | None = Field(
        default=None, max_length=3, description="per axis, offsets from the start position [m]"
    )


class FrameOrientationSpec(_Task):
    """Orientation of a frame, held at its start value."""

    type: Literal["frame_orientation"]
    frame: Label


class LinkPointAxisSpec(_Task):
    """A point on a link along a link-fixed axis (the paper's contact position along Z3)."""

    type: Literal["link_point_axis"]
    frame: Label
    point: Vec3 | Literal["contact"] = "contact"
    contact: Name | None = Field(default=None, description="follow this contact's point")
    axis: Direction = (0.0, 0.0, 1.0)
    reference: RefOrNumber = 0.0


class JointSpec(_Task):
    """One joint (e.g. joint 4 on a sinusoid); reference offsets from the start angle [rad]."""

    type: Literal["joint"]
    joint: Label
    reference: RefOrNumber = 0.0


class PostureSpec(_Task):
    """Posture of the named joints (all actuated by default); targets keyed by joint name."""

    type: Literal["posture"]
    joints: tuple[Label, ...] | None = Field(default=None, max_length=1000)
    target: dict[Label, Angle] = Field(default_factory=dict, max_length=1000)


class CoMSpec(_Task):
    """Centre of mass along world axes; references are offsets from the start [m]."""

    type: Literal["com"]
    axes: Label = "xyz"
    reference: tuple[RefOrNumber | None, ...] | None = Field(
        default=None, max_length=3, description="per axis, offsets from the start position [m]"
    )


TaskSpec = Annotated[
    Union[  # noqa: UP007
        FramePositionSpec, FrameOrientationSpec, LinkPointAxisSpec, JointSpec, PostureSpec, CoMSpec
    ],
    Field(discriminator="type"),
]


# --------------------------------------------------------------------------- faults
FaultTime = Real(0.0, MAX_DURATION_S, "s")


class _Fault(_Spec):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class SurfaceMovedFault(_Fault):
    """A surface translates by ``displacement`` [m] (world) at ``time`` [s], over ``duration``."""

    type: Literal["surface_moved"]
    surface: Label
    time: FaultTime = Field(description="[s]")
    displacement: Vec3 = Field(description="[m], world axes")
    duration: FaultTime = Field(default=0.0, description="[s]; 0 is a jump")


class SurfaceRemovedFault(_Fault):
    """A surface is gone from ``time`` [s] on."""

    type: Literal["surface_removed"]
    surface: Label
    time: FaultTime = Field(description="[s]")


class _SensorInterval(_Fault):
    channel: Label = Field(description="force channel (contact) name")
    start: FaultTime = Field(description="[s]")
    end: FaultTime = Field(description="[s], after start")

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
    channel: Label = Field(description="force channel (contact) name")
    times: tuple[FaultTime, ...] = Field(min_length=1, max_length=10_000, description="[s]")
    value: Real(-1e300, 1e300, "N") = Field(description="[N], e.g. 1e200")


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


# --------------------------------------------------------------------------- schedule
class SwitchSpec(_Spec):
    """One contact switch: a support or a force-controlled contact released or engaged.

    At ``at`` [s] its force starts a ramp of ``ramp`` [s] (no jump in torque).

    A contact's desired force ramps to (from) zero; a support's normal-force bound ramps down to
    ``load`` × its full bound (its max_normal_force, or the robot's weight when unbounded; 0: no
    load) or back up to it.
    """

    at: Real(0.0, MAX_DURATION_S, "s") = Field(description="[s] start of the ramp")
    release: Name | None = Field(default=None, description="support or contact to release")
    engage: Name | None = Field(default=None, description="support or contact to engage")
    ramp: Real(0.0, 60.0, "s", lo_open=True) = Field(default=0.5, description="[s] > 0")
    load: Real(0.0, 1.0) = Field(
        default=0.0,
        description="support release: the normal-force bound left, a fraction of the full bound "
        "(max_normal_force, or the robot's weight when unbounded)",
    )

    @model_validator(mode="after")
    def _one_of(self) -> SwitchSpec:
        if (self.release is None) == (self.engage is None):
            raise _OutOfRange("give exactly one of release: <name> or engage: <name>")
        if self.engage is not None and self.load != 0.0:
            raise _OutOfRange("only a release sets a load; an engage restores the bound", "load")
        return self

    @property
    def target(self) -> str:
        """The support or contact switched."""
        return self.release if self.release is not None else str(self.engage)


# --------------------------------------------------------------------------- controller, plant
class RankSpec(_Spec):
    """Rank-deficiency handling (docs/design.md §6)."""

    policy: Literal["damped", "drop", "remove_singular"] = "damped"
    tolerance: Real(0.0, 10.0, "1/√kg", lo_open=True) = 1e-4
    threshold: Real(0.0, 10.0, "1/√kg", lo_open=True) = 2e-2
    damping_max: Real(0.0, 10.0, lo_open=True) = 2e-2


class ControllerSpec(_Spec):
    """Whole-body controller: the analytic eq. (25) or the hierarchical QP."""

    type: Literal["analytic", "hqp"] = "hqp"
    contact_rank: RankSpec = RankSpec()
    motion_rank: RankSpec = RankSpec()
    qp_backend: Literal["proxqp", "daqp", "quadprog"] = "proxqp"
    torque_limits: bool = True
    joint_limit_horizon: Real(0.0, 100.0, "s", lo_open=True) | None = Field(
        default=None, description="[s]"
    )
    force_feedforward: Literal["estimate", "measured"] = Field(
        default="estimate",
        description="f̂_c of eq. (11): each channel's force estimate (the AOB's Kalman f̂) or "
        "the raw sensor reading",
    )
    friction_compensation: bool = Field(
        default=False,
        description="feed the contacts' estimated friction forward as known external forces "
        "(J_tᵀ f_t beside J_cᵀ f̂_c); needs plant.sensors.type: six_axis",
    )
    wrench_estimator: WrenchEstimatorSpec = Field(  # type: ignore[valid-type]
        default_factory=lambda: WrenchEstimatorSpec(type="wrench"),
        description="resolves a six-axis sensor's wrench into each contact's force "
        "(used with plant.sensors.type: six_axis)",
    )


class NoiseSpec(_Spec):
    """Force-sensor noise: static variance, growing toward ``sliding_variance`` when sliding."""

    variance: Real(0.0, 1e6, "N²") = Field(default=0.0, description="[N²] (paper ≈ 0.6)")
    sliding_variance: Real(0.0, 1e6, "N²") | None = Field(
        default=None, description="[N²] (paper ≈ 100)"
    )
    sliding_speed: Real(0.0, 100.0, "m/s", lo_open=True) = Field(
        default=0.01, description="[m/s] at full sliding variance"
    )
    bias: Real(-1e4, 1e4, "N") = Field(default=0.0, description="[N]")
    delay_ticks: Integer(0, 10_000, "ticks") = 0


class ForceSensorsSpec(_Spec):
    """The force sensors: force sums (each channel its normal projection) or six-axis F/T."""

    type: Literal["force", "six_axis"] = Field(
        default="force",
        description="force: the 3-D force sum per sensor; six_axis: forces and moments",
    )
    wrist_frame: Label | None = Field(
        default=None, description="frame of the wrist sensor (six_axis with wrist contacts)"
    )
    moment_arm: Real(0.0, 10.0, "m", lo_open=True) = Field(
        default=0.05, description="[m] moment-axis noise std over force-axis noise std"
    )


class FrictionSpec(_Spec):
    """Joint friction of the plant: from robot.yaml ('robot'), none, or explicit per joint."""

    source: Literal["none", "robot", "explicit"] = "none"
    scale: Real(0.0, 100.0) = 1.0
    viscous: dict[Label, Real(0.0, 1e4, "N·m·s/rad")] = Field(
        default_factory=dict, max_length=1000, description="[N·m·s/rad]"
    )
    coulomb: dict[Label, Real(0.0, 1e4, "N·m")] = Field(
        default_factory=dict, max_length=1000, description="[N·m]"
    )


class PlantSpec(_Spec):
    """The simulated world: rates, model mismatch, friction, sensor noise, seed.

    ``ideal: true`` makes the plant what the controller believes: each surface as stiff as the
    k̂_s of the contact touching it, no contact damping, no friction, no noise, no mass error.
    """

    ideal: bool = False
    engine: Literal["bundled", "mujoco"] = Field(
        default="bundled",
        description="simulator: the bundled pinocchio plant, or MuJoCo (pip install wbc[mujoco])",
    )
    physics_rate: Real(1.0, MAX_PHYSICS_RATE_HZ, "Hz") = Field(default=5000.0, description="[Hz]")
    mass_scale: Real(0.01, 100.0) = 1.0
    stiffness_scale: Real(0.01, 100.0) = Field(
        default=1.0, description="factor on every surface stiffness (mismatch vs k̂_s)"
    )
    joint_friction: FrictionSpec = FrictionSpec()
    torque_noise: Real(0.0, 1e4, "N·m") = Field(default=0.0, description="std [N·m]")
    noise: NoiseSpec = NoiseSpec()
    sensors: ForceSensorsSpec = ForceSensorsSpec()
    seed: Integer(0, 2**32 - 1) = 0


class ScenarioSpec(_Spec):
    """A whole scenario: robot, environment, contacts, motion, controller, plant, duration."""

    schema_version: Literal[1]
    extends: Label | None = Field(
        default=None, description="a bundled scenario or a path this one overrides"
    )
    name: Name = Field(description="also the default output folder, out/<name>")
    description: Text = ""
    robot: Name
    initial_pose: Label | dict[Label, Angle]
    base_pose: (
        tuple[
            Real(-1e3, 1e3, "m"),
            Real(-1e3, 1e3, "m"),
            Real(-1e3, 1e3, "m"),
            Real(-1.0, 1.0),
            Real(-1.0, 1.0),
            Real(-1.0, 1.0),
            Real(-1.0, 1.0),
        ]
        | None
    ) = Field(
        default=None,
        description="floating base: [x, y, z] [m] and quaternion [qx, qy, qz, qw] of the base; "
        "default: the pose's base pose in robot.yaml",
    )
    supports: tuple[SupportSpec, ...] = Field(
        default=(), max_length=20, description="floating base: rigid supports (feet, hands)"
    )
    fall_fraction: Real(0.0, 1.0, lo_open=True) | None = Field(
        default=None,
        description="floating base: the run stops (exit 1) when the base height falls below "
        "this fraction of its start height",
    )
    preload: bool = Field(
        default=True,
        description="start pressed: move q0 so each contact already carries its force at t = 0",
    )
    duration: Real(0.0, MAX_DURATION_S, "s", lo_open=True) = Field(description="[s]")
    control_rate: Real(1.0, MAX_CONTROL_RATE_HZ, "Hz") = Field(default=500.0, description="[Hz]")
    environment: EnvironmentSpec = EnvironmentSpec()
    contacts: tuple[ContactSpec, ...] = Field(default=(), max_length=100)
    motion: tuple[TaskSpec, ...] = Field(default=(), max_length=100)
    controller: ControllerSpec = ControllerSpec()
    plant: PlantSpec = PlantSpec()
    faults: tuple[FaultSpec, ...] = Field(
        default=(), description="surfaces that move or vanish, readings that fail (plant side)"
    )
    schedule: tuple[SwitchSpec, ...] = Field(
        default=(),
        max_length=1000,
        description="contact switches during the run: supports and contacts released or engaged "
        "with a force ramp",
    )

    @model_validator(mode="after")
    def _budget(self) -> ScenarioSpec:
        rate = self.plant.physics_rate
        if rate < self.control_rate:
            raise _FieldError(
                "plant.physics_rate",
                f"must be ≥ control_rate ({self.control_rate:g} Hz), got {rate:g} Hz",
            )
        ratio = rate / self.control_rate
        if abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise _FieldError(
                "plant.physics_rate",
                f"must be a whole multiple of control_rate ({self.control_rate:g} Hz): "
                f"got {rate:g} Hz, {ratio:.6g} substeps per control tick",
            )
        steps = self.duration * rate
        if steps > MAX_PHYSICS_STEPS:
            raise _FieldError(
                "duration",
                f"duration × plant.physics_rate = {self.duration:g} s × {rate:g} Hz = "
                f"{steps:.3g} integration steps, over the limit of {MAX_PHYSICS_STEPS:.3g} "
                "(about 75 minutes of computing): shorten the run or lower the rate",
            )
        return self

    @model_validator(mode="after")
    def _sensing(self) -> ScenarioSpec:
        six_axis = self.plant.sensors.type == "six_axis"
        if self.controller.friction_compensation and not six_axis:
            raise _FieldError(
                "controller.friction_compensation",
                "needs the contacts' friction, which only a six-axis sensor gives: set "
                "plant.sensors.type: six_axis",
            )
        wrist = any(c.sensor == "wrist" for c in self.contacts)
        if six_axis and wrist and self.plant.sensors.wrist_frame is None:
            raise _FieldError(
                "plant.sensors.wrist_frame",
                "a six-axis wrist sensor needs the frame it is mounted on (e.g. tool_flange)",
            )
        if six_axis and self.plant.noise.delay_ticks:
            raise _FieldError(
                "plant.noise.delay_ticks",
                "six-axis sensors are read undelayed: use 0 with plant.sensors.type: six_axis",
            )
        return self

    @model_validator(mode="after")
    def _names(self) -> ScenarioSpec:
        surfaces = [s.name for s in self.environment.surfaces]
        for key, items in (("contacts", self.contacts), ("supports", self.supports)):
            for i, c in enumerate(items):
                if c.surface not in surfaces:
                    raise _FieldError(
                        f"{key}.{i}.surface",
                        f"unknown surface '{c.surface}'; surfaces: "
                        f"{', '.join(surfaces) or '(none)'}",
                    )
        if self.base_pose is not None:
            norm = math.sqrt(sum(x * x for x in self.base_pose[3:]))
            if abs(norm - 1.0) > 1e-3:
                raise _FieldError(
                    "base_pose",
                    f"the quaternion [qx, qy, qz, qw] must have unit norm, got {norm:.6g}",
                )
        for kind, names in (
            ("surface", surfaces),
            ("contact", [c.name for c in self.contacts]),
            ("support", [c.name for c in self.supports]),
            ("task", [t.name for t in self.motion]),
        ):
            dup = {n for n in names if names.count(n) > 1}
            if dup:
                raise ValueError(f"{kind} names must be unique; repeated: {', '.join(sorted(dup))}")
        return self

    @model_validator(mode="after")
    def _switches(self) -> ScenarioSpec:
        contacts = [c.name for c in self.contacts]
        supports = [c.name for c in self.supports]
        known = contacts + supports
        firsts: dict[str, str] = {}
        busy: dict[str, float] = {}  # name → end of its last ramp [s]
        for i, sw in enumerate(self.schedule):
            field = f"schedule.{i}"
            name, verb = sw.target, "release" if sw.release is not None else "engage"
            if name not in known:
                raise _FieldError(
                    f"{field}.{verb}",
                    f"unknown support or contact '{name}'; supports: "
                    f"{', '.join(supports) or '(none)'}; "
                    f"contacts: {', '.join(contacts) or '(none)'}",
                )
            if sw.load and name not in supports:
                raise _FieldError(f"{field}.load", f"'{name}' is a contact: load is for supports")
            if not sw.at + sw.ramp <= self.duration + 1e-9:
                raise _FieldError(
                    f"{field}.at",
                    f"the switch must end inside the run: at + ramp = {sw.at + sw.ramp:g} s, "
                    f"duration {self.duration:g} s",
                )
            if name in busy and sw.at < busy[name] - 1e-9:
                raise _FieldError(
                    f"{field}.at",
                    f"'{name}' is still ramping until {busy[name]:g} s: switches of one name "
                    "must come in time order without overlapping",
                )
            firsts.setdefault(name, verb)
            busy[name] = sw.at + sw.ramp
        # walk the switches in time order: a name alternates release / engage, and a floating
        # base keeps something holding it up
        state = {n: firsts.get(n) != "engage" for n in known}  # True: engaged
        holding = dict(state)  # True: engaged, or a support released to a load > 0
        for i, sw in sorted(enumerate(self.schedule), key=lambda p: (p[1].at, p[0])):
            name = sw.target
            engage = sw.engage is not None
            if state[name] == engage:
                raise _FieldError(
                    f"schedule.{i}.{'engage' if engage else 'release'}",
                    f"'{name}' is already {'engaged' if engage else 'released'} at {sw.at:g} s",
                )
            state[name] = engage
            holding[name] = engage or (sw.load > 0.0 and name in supports)
            if supports and not engage and not any(holding.values()):
                raise _FieldError(
                    f"schedule.{i}.release",
                    f"releasing '{name}' at {sw.at:g} s leaves no support nor contact holding "
                    "the floating base: it would fall. Keep one support engaged (or release "
                    "it to a load > 0)",
                )
        if any(sw.target in supports for sw in self.schedule) and self.controller.type != "hqp":
            raise _FieldError(
                "controller.type",
                "a schedule that switches supports needs the hqp controller (it ramps the "
                "supports' normal-force bounds; the analytic controller has no force bounds)",
            )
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


def _node_lines(node: yaml.Node, prefix: str, out: dict[str, int], where: str | None) -> None:
    """Record the line of every field path; refuse a key repeated in one mapping.

    Call only on a tree whose expanded size :func:`_check_expansion` has bounded.
    """
    if isinstance(node, yaml.MappingNode):
        first: dict[tuple[str, str], int] = {}
        for key, value in node.value:
            path = f"{prefix}.{key.value}" if prefix else str(key.value)
            line = key.start_mark.line + 1
            if isinstance(key, yaml.ScalarNode) and key.tag != "tag:yaml.org,2002:merge":
                seen = first.get((key.tag, key.value))
                if seen is not None:
                    raise ConfigError(
                        f"duplicate key '{_show(key.value)[1:-1]}' (first given at line {seen}); "
                        "a key may appear once per mapping",
                        file=where,
                        line=line,
                        field=path,
                    )
                first[key.tag, key.value] = line
            out[path] = line
            _node_lines(value, path, out, where)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            path = f"{prefix}.{i}" if prefix else str(i)
            out[path] = item.start_mark.line + 1
            _node_lines(item, path, out, where)


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    return []


def _check_expansion(root: yaml.Node, where: str | None) -> None:
    """Refuse a node graph whose aliases expand beyond MAX_NODES nodes or MAX_DEPTH levels.

    Each distinct node is visited once (sizes memoised), so an alias bomb of a few hundred bytes
    that would expand to billions of nodes is refused in microseconds; a recursive alias (a node
    containing itself) is refused too.
    """
    size: dict[int, int] = {}
    depth: dict[int, int] = {}
    on_path = {id(root)}
    stack = [(root, iter(_children(root)))]
    while stack:
        node, kids = stack[-1]
        child = next(kids, None)
        if child is None:
            stack.pop()
            on_path.discard(id(node))
            kids_done = _children(node)
            size[id(node)] = 1 + sum(size[id(c)] for c in kids_done)
            depth[id(node)] = 1 + max((depth[id(c)] for c in kids_done), default=0)
            if depth[id(node)] > MAX_DEPTH:
                raise ConfigError(
                    f"nested deeper than {MAX_DEPTH} levels once its aliases (*name) are expanded",
                    file=where,
                    line=node.start_mark.line + 1,
                )
            if size[id(node)] > MAX_NODES:
                raise ConfigError(
                    f"the file expands to more than {MAX_NODES} YAML nodes once its aliases "
                    "(*name) are expanded: refused (a scenario needs a few hundred)",
                    file=where,
                    line=node.start_mark.line + 1,
                )
        elif id(child) in size:
            continue
        elif id(child) in on_path:
            raise ConfigError(
                "recursive alias: a node contains itself",
                file=where,
                line=child.start_mark.line + 1,
            )
        else:
            if len(stack) >= MAX_DEPTH:
                raise ConfigError(
                    f"nested deeper than {MAX_DEPTH} levels (aliases expanded)",
                    file=where,
                    line=child.start_mark.line + 1,
                )
            on_path.add(id(child))
            stack.append((child, iter(_children(child))))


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


_RANK = {
    "extra_forbidden": 0,
    "union_tag_invalid": 1,
    "union_tag_not_found": 1,
    "value_error": 1,
    "missing": 1,
}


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
        msg = f"got {_show(err.get('input'))}; {err['msg'].lower()}"
    elif kind == "value_error" and err.get("ctx", {}).get("error") is not None:
        cause = err["ctx"]["error"]
        msg = getattr(cause, "reason", None) or str(cause)
        sub = getattr(cause, "sub", None) or getattr(cause, "field", None)
        if sub:
            field = f"{field}.{sub}" if field else str(sub)
        if not isinstance(cause, _OutOfRange):
            msg += f" (got {_show(err.get('input'))})"
    elif kind == "finite_number":
        known = DESIGN_RANGES.get(str(loc[-1]) if loc else "")
        span = f" in {_interval(*known, False)}" if known else ""
        msg = f"must be a finite number{span}, got {_show(err.get('input'))}"
    else:
        msg = f"{err['msg']} (got {_show(err.get('input'))})"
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
        field, msg = _field_message(exc)
        more = len(exc.errors()) - 1
        if more:
            msg += f" (and {more} more problem{'s' if more > 1 else ''})"
        raise ConfigError(msg, file=where, line=line_of(lines, field), field=field) from None
    return LoadedScenario(spec, path, lines)


def _field_message(exc: ValidationError) -> tuple[str, str]:
    """The dotted field and the message of the most telling error of a failed validation."""
    err = _most_telling(exc.errors())
    ctx_err = err.get("ctx", {}).get("error")
    if isinstance(ctx_err, _FieldError) and not isinstance(ctx_err, ConfigError):
        return ctx_err.field, str(ctx_err)
    return _format(err)


def with_overrides(
    loaded: LoadedScenario, overrides: Mapping[str, tuple[str, Any]]
) -> LoadedScenario:
    """The scenario with some fields replaced, validated again like the file.

    Args:
        loaded: a validated scenario.
        overrides: dotted field path ("plant.seed") → (where the value comes from, e.g. the
            command-line flag "--seed", the value).

    Raises:
        ConfigError: a value the schema refuses; the message names the field and its source.

    """
    if not overrides:
        return loaded
    data = loaded.spec.model_dump()
    for dotted, (_, value) in overrides.items():
        *parents, last = dotted.split(".")
        node = data
        for part in parents:
            node = node[part]
        node[last] = value
    try:
        spec = ScenarioSpec.model_validate(data)
    except ValidationError as exc:
        field, msg = _field_message(exc)
        sources = [src for path, (src, _) in overrides.items() if field.startswith(path)]
        given = f" (given by {', '.join(sources)} on the command line)" if sources else ""
        raise ConfigError(msg + given, field=field) from None
    return dataclasses.replace(loaded, spec=spec)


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
    try:
        if p.suffix in (".yaml", ".yml") or p.is_file():
            if not p.is_file():
                raise ConfigError(f"scenario file not found: {p}", file=str(p))
            return p
        candidate = tasks_dir() / f"{name_or_path}.yaml"
        if candidate.is_file():
            return candidate
    except (OSError, ValueError) as exc:  # a name too long for the system, a NUL in it
        if isinstance(exc, ConfigError):
            raise
        reason = getattr(exc, "strerror", None) or exc
        raise ConfigError(f"not a usable scenario path {_show(str(p))}: {reason}") from None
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


def _decode(path: Path) -> str:
    """The file's text: at most MAX_FILE_BYTES of UTF-8."""
    where = str(path)
    try:
        with path.open("rb") as fh:
            data = fh.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f"cannot read the file: {exc.strerror or exc}", file=where) from None
    if len(data) > MAX_FILE_BYTES:
        raise ConfigError(f"larger than {MAX_FILE_BYTES} bytes: not a scenario file", file=where)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise ConfigError(
            f"not UTF-8 text: byte 0x{data[exc.start]:02x} at offset {exc.start} ({exc.reason})",
            file=where,
            line=line,
        ) from None


def _depth_checked(text: str, where: str) -> None:
    """Refuse nesting deeper than MAX_DEPTH before composing (the composer recurses)."""
    depth = 0
    for event in yaml.parse(text, Loader=yaml.SafeLoader):  # the parser itself is iterative
        if isinstance(event, yaml.CollectionStartEvent):
            depth += 1
            if depth > MAX_DEPTH:
                raise ConfigError(
                    f"nested deeper than {MAX_DEPTH} levels",
                    file=where,
                    line=event.start_mark.line + 1,
                )
        elif isinstance(event, yaml.CollectionEndEvent):
            depth -= 1


def _read(path: Path) -> tuple[Any, dict[str, int]]:
    """Parse a scenario file into plain data and the line of every field path.

    Refused with a ConfigError naming the file and line: unreadable or non-UTF-8 files, files over
    MAX_FILE_BYTES, YAML syntax errors, nesting deeper than MAX_DEPTH, aliases expanding beyond
    MAX_NODES nodes, and keys repeated in a mapping.
    """
    where = str(path)
    text = _decode(path)
    try:
        _depth_checked(text, where)
        node = yaml.compose(text, Loader=yaml.SafeLoader)
        lines: dict[str, int] = {}
        if node is None:
            return None, lines
        _check_expansion(node, where)
        _node_lines(node, "", lines, where)
        raw = yaml.SafeLoader("").construct_document(node)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        problem = getattr(exc, "problem", None) or str(exc)
        if isinstance(exc, yaml.reader.ReaderError):
            problem = f"character {exc.character!r} at offset {exc.position} is not allowed"
            line = text.count("\n", 0, exc.position) + 1
        else:
            line = mark.line + 1 if mark else None
        raise ConfigError(f"YAML syntax error: {problem}", file=where, line=line) from None
    except ConfigError:
        raise
    except (ValueError, OverflowError, RecursionError) as exc:  # e.g. an int of 10 000 digits
        raise ConfigError(f"YAML value cannot be read: {exc}", file=where) from None
    return raw, lines


def _exists(path: str | Path) -> bool:
    try:
        return Path(path).exists()
    except (OSError, ValueError):
        return False


def load_scenario(name_or_path: str | Path, _seen: tuple[Path, ...] = ()) -> LoadedScenario:
    """Read and validate a scenario file (a path or a bundled name).

    A scenario with ``extends: <name or path>`` is the base scenario deep-merged with this file's
    keys (mappings merge, lists and values replace).
    """
    path = resolve_scenario_path(name_or_path)
    raw, lines = _read(path)
    if isinstance(raw, Mapping) and raw.get("extends") is not None:
        where = {"file": str(path), "line": lines.get("extends"), "field": "extends"}
        if not isinstance(raw["extends"], str):
            got = _show(raw["extends"])
            raise ConfigError(f"must be a scenario name or path, got {got}", **where)
        try:
            base_name = _label(raw["extends"])
        except _OutOfRange as exc:
            raise ConfigError(str(exc), **where) from None
        base_path = path.parent / base_name
        target = base_path if base_path.suffix in (".yaml", ".yml") else base_name
        if path.resolve() in _seen:
            raise ConfigError(
                "extends forms a cycle", file=str(path), line=lines.get("extends"), field="extends"
            )
        try:
            base = load_scenario(target if _exists(target) else base_name, (*_seen, path.resolve()))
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
