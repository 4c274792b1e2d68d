"""The scenario schema: pydantic models of every YAML field, validated into frozen specs.

A scenario file (``schema_version: 1``) validates into a :class:`ScenarioSpec`; each field's type
carries its range, and the model-level checks name the field they are about
(:class:`FieldError`). Unknown keys and unknown ``type`` values are errors. Reading the YAML is
:mod:`wbc.config.loader`; turning pydantic's errors into messages that name the file, the line
and the field is :mod:`wbc.config.errors`; nothing here builds robots or controllers (that is
:mod:`wbc.scenario`).
"""

from __future__ import annotations

import dataclasses
import math
import re
import types
import typing
from collections.abc import Callable
from typing import Annotated, Any, Literal, Union

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    create_model,
    field_validator,
    model_validator,
)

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


class Spec(BaseModel):
    """Base of every spec: unknown keys refused, frozen, no NaN or infinity."""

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
class ConstantRef(Spec):
    """r(t) = value."""

    type: Literal["constant"]
    value: Level


class StepRef(Spec):
    """r = initial before ``time`` [s], final after."""

    type: Literal["step"]
    time: Time
    initial: Level
    final: Level


class SquareRef(Spec):
    """Square wave between ``first`` and ``second`` with ``period`` [s], starting at ``start``."""

    type: Literal["square"]
    first: Level
    second: Level
    period: Real(0.0, MAX_DURATION_S, "s", lo_open=True)
    duty: Real(0.0, 0.999, lo_open=True) = 0.5
    start: Time = 0.0


class SineRef(Spec):
    """offset + amplitude·sin(2π·frequency·(t − start) + phase) for t ≥ start, offset before."""

    type: Literal["sine"]
    amplitude: Level
    frequency: Real(0.0, 1e3, "Hz", lo_open=True)
    offset: Level = 0.0
    phase: Real(-1e3, 1e3, "rad") = 0.0
    start: Time = 0.0


class RampRef(Spec):
    """Linear ramp from ``initial`` at ``start`` to ``final`` at ``end`` [s]."""

    type: Literal["ramp"]
    initial: Level
    final: Level
    start: Time
    end: Time


class SegmentSpec(Spec):
    """One segment of a sequence: from ``at`` [s] on, a value or a signal in local time."""

    at: Time
    value: Level | None = None
    signal: ReferenceSpec | None = None

    @model_validator(mode="after")
    def _one_of(self) -> SegmentSpec:
        if (self.value is None) == (self.signal is None):
            raise ValueError("a segment needs exactly one of 'value' or 'signal'")
        return self


class SequenceRef(Spec):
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
class SurfaceSpec(Spec):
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


class EnvironmentSpec(Spec):
    """Surfaces the robot can touch."""

    surfaces: tuple[SurfaceSpec, ...] = Field(default=(), max_length=100)


# --------------------------------------------------------------------------- contacts
class ContactSpec(Spec):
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
class SupportSpec(Spec):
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
class _Task(Spec):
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


class _Fault(Spec):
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
class SwitchSpec(Spec):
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
class RankSpec(Spec):
    """Rank-deficiency handling (docs/design.md §6)."""

    policy: Literal["damped", "drop", "remove_singular"] = "damped"
    tolerance: Real(0.0, 10.0, "1/√kg", lo_open=True) = 1e-4
    threshold: Real(0.0, 10.0, "1/√kg", lo_open=True) = 2e-2
    damping_max: Real(0.0, 10.0, lo_open=True) = 2e-2


class ControllerSpec(Spec):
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


class NoiseSpec(Spec):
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


class ForceSensorsSpec(Spec):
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


class FrictionSpec(Spec):
    """Joint friction of the plant: from robot.yaml ('robot'), none, or explicit per joint."""

    source: Literal["none", "robot", "explicit"] = "none"
    scale: Real(0.0, 100.0) = 1.0
    viscous: dict[Label, Real(0.0, 1e4, "N·m·s/rad")] = Field(
        default_factory=dict, max_length=1000, description="[N·m·s/rad]"
    )
    coulomb: dict[Label, Real(0.0, 1e4, "N·m")] = Field(
        default_factory=dict, max_length=1000, description="[N·m]"
    )


class PlantSpec(Spec):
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


class ScenarioSpec(Spec):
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
            raise FieldError(
                "plant.physics_rate",
                f"must be ≥ control_rate ({self.control_rate:g} Hz), got {rate:g} Hz",
            )
        ratio = rate / self.control_rate
        if abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise FieldError(
                "plant.physics_rate",
                f"must be a whole multiple of control_rate ({self.control_rate:g} Hz): "
                f"got {rate:g} Hz, {ratio:.6g} substeps per control tick",
            )
        steps = self.duration * rate
        if steps > MAX_PHYSICS_STEPS:
            raise FieldError(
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
            raise FieldError(
                "controller.friction_compensation",
                "needs the contacts' friction, which only a six-axis sensor gives: set "
                "plant.sensors.type: six_axis",
            )
        wrist = any(c.sensor == "wrist" for c in self.contacts)
        if six_axis and wrist and self.plant.sensors.wrist_frame is None:
            raise FieldError(
                "plant.sensors.wrist_frame",
                "a six-axis wrist sensor needs the frame it is mounted on (e.g. tool_flange)",
            )
        if six_axis and self.plant.noise.delay_ticks:
            raise FieldError(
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
                    raise FieldError(
                        f"{key}.{i}.surface",
                        f"unknown surface '{c.surface}'; surfaces: "
                        f"{', '.join(surfaces) or '(none)'}",
                    )
        if self.base_pose is not None:
            norm = math.sqrt(sum(x * x for x in self.base_pose[3:]))
            if abs(norm - 1.0) > 1e-3:
                raise FieldError(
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
                raise FieldError(
                    f"{field}.{verb}",
                    f"unknown support or contact '{name}'; supports: "
                    f"{', '.join(supports) or '(none)'}; "
                    f"contacts: {', '.join(contacts) or '(none)'}",
                )
            if sw.load and name not in supports:
                raise FieldError(f"{field}.load", f"'{name}' is a contact: load is for supports")
            if not sw.at + sw.ramp <= self.duration + 1e-9:
                raise FieldError(
                    f"{field}.at",
                    f"the switch must end inside the run: at + ramp = {sw.at + sw.ramp:g} s, "
                    f"duration {self.duration:g} s",
                )
            if name in busy and sw.at < busy[name] - 1e-9:
                raise FieldError(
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
                raise FieldError(
                    f"schedule.{i}.{'engage' if engage else 'release'}",
                    f"'{name}' is already {'engaged' if engage else 'released'} at {sw.at:g} s",
                )
            state[name] = engage
            holding[name] = engage or (sw.load > 0.0 and name in supports)
            if supports and not engage and not any(holding.values()):
                raise FieldError(
                    f"schedule.{i}.release",
                    f"releasing '{name}' at {sw.at:g} s leaves no support nor contact holding "
                    "the floating base: it would fall. Keep one support engaged (or release "
                    "it to a load > 0)",
                )
        if any(sw.target in supports for sw in self.schedule) and self.controller.type != "hqp":
            raise FieldError(
                "controller.type",
                "a schedule that switches supports needs the hqp controller (it ramps the "
                "supports' normal-force bounds; the analytic controller has no force bounds)",
            )
        return self


class FieldError(ValueError):
    """A model-level check that knows the exact field it is about."""

    def __init__(self, field: str, message: str) -> None:
        self.field = field
        super().__init__(message)
