"""Study files: which scenario to run, what to vary, what to collect and what counts as success.

YAML → :func:`load_study` → a frozen :class:`StudySpec` (pydantic, ``schema_version: 1``), with
every error naming the study file, the line and the field, like a scenario file. A study::

    schema_version: 1
    name: stiffness_mismatch
    scenario: puma560_two_contacts          # a bundled name, a path, or a list of them
    overrides: {duration: 5.0}              # the same change in every variant
    parameters:                             # the variables; a value replaces the field whole
      - {name: stiffness_ratio, field: plant.stiffness_scale, values: [0.25, 1, 5]}
      - name: controller
        field: contacts.*.force_controller  # '*': every item of a list; 0, 1 …: one item
        values: {AOB: {type: aob}, PI: {type: pi}}   # a mapping gives each value a label
      - {name: mass, field: plant.mass_scale, range: {low: 0.7, high: 1.3, steps: 5}}
    seeds: {first: 1, count: 3}             # plant.seed of each variant (default: the scenario's)
    sampling: {type: grid}                  # or {type: random, samples: 200, seed: 0}
    metrics: [settling_time_max_s, peak_coupling_percent_of_step]
    success: {settling_time_max_s: 0.5}     # upper bounds, on every force channel
    plots: {x: stiffness_ratio, y: mass, by: controller}

Whether each value fits its scenario field is checked when the variants are made
(:mod:`wbc.sweep.variants`), against the scenario's own schema.
"""

from __future__ import annotations

import re
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal

from pydantic import Field, field_validator, model_validator

from wbc.config import (
    FieldError,
    Integer,
    Label,
    Located,
    Name,
    Real,
    Spec,
    Text,
    read_yaml,
    resolve_path,
    tasks_dir,
    validate_yaml,
)

SCHEMA_VERSION = 1

#: Metrics of each force channel (keys of ``compute_metrics(log)["channels"][name]``).
CHANNEL_METRICS = (
    "settling_time_max_s",
    "overshoot_max_percent",
    "steady_state_error_max_N",
    "rms_error_N",
    "rms_error_measured_N",
    "rms_error_true_normal_N",
    "peak_coupling_N",
    "peak_coupling_percent_of_step",
    "contact_lost_ticks",
)
#: Metrics of the whole run (top-level keys of ``compute_metrics(log)``).
RUN_METRICS = ("saturated_ticks", "rank_events", "duration_s", "ticks")
DEFAULT_METRICS = (
    "settling_time_max_s",
    "overshoot_max_percent",
    "peak_coupling_percent_of_step",
    "rms_error_N",
)
#: Columns every variant has besides its parameters, which plots may use as axes.
BUILT_IN_AXES = ("scenario", "seed")
#: Most variants in one study.
MAX_VARIANTS = 1_000_000

_FIELD_RE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*|\d+|\*")

# The bounded numbers of the fields. Real(…) and Integer(…) build Annotated types by a call,
# which pydantic reads and a type checker cannot: the checker sees the plain number types.
if typing.TYPE_CHECKING:
    _Bound = float
    _NonNegative = float
    _Count = int
    _Seed = int
    _Samples = int
else:
    _Bound = Real(-1e12, 1e12)  # the ends of a range
    _NonNegative = Real(0.0, 1e12)  # a success bound
    _Count = Integer(1, 100_000)  # grid steps, seeds
    _Seed = Integer(0, 2**32 - 1)
    _Samples = Integer(1, MAX_VARIANTS)  # draws of a random study


def _field_path(v: str) -> str:
    parts = v.split(".")
    if not 1 <= len(parts) <= 20 or not all(_FIELD_RE.fullmatch(p) for p in parts):
        raise ValueError(
            "must be a dotted scenario field: names, list indices (0, 1 …) or '*' (every item) "
            f"separated by dots, e.g. plant.stiffness_scale or contacts.*.stiffness; got {v!r}"
        )
    return v


class RangeSpec(Spec):
    """A numeric interval: grid points (``steps``) or random draws between ``low`` and ``high``."""

    low: _Bound
    high: _Bound
    scale: Literal["linear", "log"] = "linear"
    steps: _Count | None = Field(
        default=None, description="points of a grid study (low and high included)"
    )
    integer: bool = Field(default=False, description="round every value to an integer")

    @model_validator(mode="after")
    def _ordered(self) -> RangeSpec:
        if not self.high >= self.low:
            raise ValueError(f"high ({self.high:g}) must be ≥ low ({self.low:g})")
        if self.scale == "log" and not self.low > 0.0:
            raise ValueError(f"a log scale needs low > 0, got {self.low:g}")
        return self


class ParameterSpec(Spec):
    """One variable of the study: a scenario field and the values it takes."""

    name: Name = Field(description="the column of the table, and an axis of the plots")
    field: str = Field(description="dotted scenario field, e.g. plant.stiffness_scale")
    values: tuple[Any, ...] | dict[Label, Any] | None = Field(
        default=None, description="the values, or a mapping label → value"
    )
    range: RangeSpec | None = None

    @field_validator("field")
    @classmethod
    def _path(cls, v: str) -> str:
        return _field_path(v)

    @field_validator("values")
    @classmethod
    def _count(cls, v: Any) -> Any:
        if v is not None and not 1 <= len(v) <= 100_000:
            raise ValueError(f"must hold 1 to 100000 values, got {len(v)}")
        return v

    @model_validator(mode="after")
    def _one_of(self) -> ParameterSpec:
        if (self.values is None) == (self.range is None):
            raise ValueError("a parameter needs exactly one of 'values' or 'range'")
        return self


class SeedRange(Spec):
    """Seeds ``first``, ``first`` + 1, …, ``count`` of them."""

    first: _Seed = 0
    count: _Count


class SamplingSpec(Spec):
    """Every combination of the values (grid), or ``samples`` random draws seeded by ``seed``."""

    type: Literal["grid", "random"] = "grid"
    samples: _Samples | None = Field(default=None, description="draws of a random study")
    seed: _Seed = 0

    @model_validator(mode="after")
    def _samples(self) -> SamplingSpec:
        if self.type == "random" and self.samples is None:
            raise ValueError("a random study needs 'samples' (how many draws)")
        return self


class PlotsSpec(Spec):
    """Axes of the plots: parameter names, or 'scenario' / 'seed'."""

    x: Name | None = Field(default=None, description="success map: columns (default: 1st param)")
    y: Name | None = Field(default=None, description="success map: rows (default: 2nd param)")
    by: Name | None = Field(
        default=None, description="one panel per value (default: 3rd param) and settling groups"
    )


class StudySpec(Spec):
    """A Monte-Carlo study over a scenario (see the module docstring)."""

    schema_version: Literal[1]
    name: Name = Field(description="also the default output folder, out/<name>")
    description: Text = ""
    scenario: Label | tuple[Label, ...] = Field(description="bundled name(s) or path(s)")
    overrides: dict[str, Any] = Field(default_factory=dict, max_length=1000)
    parameters: tuple[ParameterSpec, ...] = Field(default=(), max_length=20)
    seeds: tuple[_Seed, ...] | SeedRange | None = None
    sampling: SamplingSpec = SamplingSpec()
    metrics: tuple[str, ...] = Field(default=DEFAULT_METRICS, min_length=1, max_length=50)
    success: dict[str, _NonNegative] = Field(default_factory=dict, max_length=50)
    plots: PlotsSpec = PlotsSpec()

    @field_validator("scenario")
    @classmethod
    def _scenarios(cls, v: Any) -> Any:
        if isinstance(v, tuple) and not 1 <= len(v) <= 100:
            raise ValueError(f"must name 1 to 100 scenarios, got {len(v)}")
        return v

    @field_validator("overrides")
    @classmethod
    def _override_paths(cls, v: dict[str, Any]) -> dict[str, Any]:
        for key in v:
            _field_path(key)
        return v

    @field_validator("metrics")
    @classmethod
    def _metrics(cls, v: tuple[str, ...]) -> tuple[str, ...]:
        allowed = CHANNEL_METRICS + RUN_METRICS
        for name in v:
            if name not in allowed:
                raise ValueError(f"unknown metric {name!r}; metrics: {', '.join(allowed)}")
        if len(set(v)) != len(v):
            raise ValueError("a metric may be named once")
        return v

    @field_validator("success")
    @classmethod
    def _criteria(cls, v: dict[str, float]) -> dict[str, float]:
        for name in v:
            if name not in CHANNEL_METRICS:
                raise ValueError(
                    f"unknown success metric {name!r}; per-channel metrics: "
                    f"{', '.join(CHANNEL_METRICS)}"
                )
        return v

    @model_validator(mode="after")
    def _names(self) -> StudySpec:
        names = [p.name for p in self.parameters]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            repeated = ", ".join(dup)
            raise FieldError("parameters", f"parameter names must be unique; repeated: {repeated}")
        clash = sorted(set(names) & {*BUILT_IN_AXES, "status", "reason", "success", "index"})
        if clash:
            raise FieldError(
                "parameters", f"parameter name {clash[0]!r} is a column of its own: pick another"
            )
        axes = [*names, *BUILT_IN_AXES]
        for which in ("x", "y", "by"):
            axis = getattr(self.plots, which)
            if axis is not None and axis not in axes:
                raise FieldError(
                    f"plots.{which}", f"unknown axis {axis!r}; axes: {', '.join(axes)}"
                )
        if self.sampling.type == "grid":
            for i, p in enumerate(self.parameters):
                if p.range is not None and p.range.steps is None:
                    raise FieldError(
                        f"parameters.{i}.range",
                        "a grid study needs 'steps' (how many points from low to high)",
                    )
        return self

    @property
    def scenarios(self) -> tuple[str, ...]:
        """The scenario names or paths, as a tuple."""
        return (self.scenario,) if isinstance(self.scenario, str) else self.scenario

    @property
    def seed_list(self) -> tuple[int, ...] | None:
        """The plant seeds of each point, or None to keep each scenario's own."""
        if self.seeds is None:
            return None
        if isinstance(self.seeds, SeedRange):
            return tuple(range(self.seeds.first, self.seeds.first + self.seeds.count))
        return self.seeds


def study_from_mapping(
    raw: Any, *, path: Path | None = None, lines: Mapping[str, int] | None = None
) -> StudySpec:
    """Validate parsed YAML into a :class:`StudySpec`; errors name the file, line and field."""
    return validate_yaml(
        raw, StudySpec, path=path, lines=lines, what="study", version=SCHEMA_VERSION
    )


def studies_dir() -> Path:
    """Folder of the bundled studies: in the wheel, or ``tasks/studies/`` of the checkout."""
    return tasks_dir() / "studies"


def bundled_studies() -> list[str]:
    """Names of the bundled studies."""
    root = studies_dir()
    return sorted(p.stem for p in root.glob("*.yaml")) if root.is_dir() else []


def resolve_study_path(name_or_path: str | Path) -> Path:
    """A study file from a path, or from a bundled name; unknown names list what exists."""
    return resolve_path(name_or_path, studies_dir(), "study", "studies")


class LoadedStudy(Located):
    """A validated study with where it came from (for error messages and relative paths).

    Attributes:
        spec: the validated spec.
        path: the YAML file, or None when built from a mapping.
        lines: field path ("parameters.0.values.2") → line number in the file (1-based).

    """

    def __init__(self, spec: StudySpec, path: Path | None, lines: Mapping[str, int]) -> None:
        self.spec = spec
        self.path = path
        self.lines = dict(lines)

    def scenario_target(self, name: str) -> str | Path:
        """A scenario of the study: a path relative to the study file, else a bundled name."""
        if self.path is not None and name.endswith((".yaml", ".yml")):
            beside = self.path.parent / name
            if beside.is_file():
                return beside
        return name


def load_study(name_or_path: str | Path) -> LoadedStudy:
    """Read and validate a study file (a path or a bundled name)."""
    path = resolve_study_path(name_or_path)
    raw, lines = read_yaml(path)
    return LoadedStudy(study_from_mapping(raw, path=path, lines=lines), path, lines)
