"""The variants of a study: every grid point or random draw, times every seed, per scenario.

A variant is the scenario with some fields replaced: the study's ``overrides``, one value of each
parameter and the plant seed. Each replaced value must pass the scenario's own schema on its own
(else the study is refused, naming the line of the value); a combination the schema refuses
(two values that do not fit together) is a variant marked invalid, which becomes a row of the
table with the reason. Every variant has a key: a hash of everything that decides its result (the
whole scenario it runs, the metrics collected), by which a resumed study finds what is done.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
from collections.abc import Iterator, Mapping, Sequence
from typing import Any

import numpy as np
from pydantic import ValidationError

import wbc
from wbc.config import LoadedScenario, ScenarioSpec, field_message, load_scenario
from wbc.errors import ConfigError
from wbc.sweep.study import MAX_VARIANTS, LoadedStudy, ParameterSpec


@dataclasses.dataclass(frozen=True)
class Variant:
    """One run of a study.

    Attributes:
        index: its place in the study (0-based; the order of the table).
        key: hash of what decides its result (see the module docstring).
        scenario: the scenario as the study names it.
        labels: parameter name → the label of its value in this variant.
        seed: the plant seed [-].
        data: the variant's whole scenario (``ScenarioSpec.model_dump(mode="json")``), or None
            when the scenario refuses the combination.
        invalid: why the scenario refuses it, or None.
        source: the scenario file (for the messages of a failed run), or None.

    """

    index: int
    key: str
    scenario: str
    labels: Mapping[str, Any]
    seed: int
    data: Mapping[str, Any] | None
    invalid: str | None
    source: str | None


def _thaw(x: Any) -> Any:
    """A deep copy with every tuple a list (so items can be replaced)."""
    if isinstance(x, Mapping):
        return {k: _thaw(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_thaw(v) for v in x]
    return x


def assign(data: Any, dotted: str, value: Any) -> None:
    """Set ``dotted`` (names, list indices and '*' for every item) to ``value`` in ``data``.

    Raises:
        KeyError: a part of the path that is not there; its message says what is.

    """
    parts = dotted.split(".")
    nodes = [data]
    for depth, part in enumerate(parts):
        last = depth == len(parts) - 1
        here = ".".join(parts[:depth]) or "the scenario"
        nxt: list[Any] = []
        for node in nodes:
            if isinstance(node, list):
                if part == "*":
                    idx = list(range(len(node)))
                elif part.isdigit() and int(part) < len(node):
                    idx = [int(part)]
                else:
                    raise KeyError(
                        f"{here} is a list of {len(node)} items: use an index 0 to "
                        f"{len(node) - 1} or '*', not {part!r}"
                    )
                if last:
                    for i in idx:
                        node[i] = _thaw(value)
                else:
                    nxt.extend(node[i] for i in idx)
            elif isinstance(node, dict):
                if part == "*" or part.isdigit():
                    raise KeyError(f"{here} is a mapping, not a list: name one of its keys")
                if last:
                    node[part] = _thaw(value)  # an unknown key is the schema's to refuse
                elif part in node and isinstance(node[part], dict | list):
                    nxt.append(node[part])
                else:
                    keys = ", ".join(node) or "(none)"
                    raise KeyError(f"{here} has no field {part!r} holding more; its keys: {keys}")
            else:
                raise KeyError(f"{here} is a value, not a mapping or list")
        nodes = nxt


def apply(base: Mapping[str, Any], assignments: Mapping[str, Any]) -> dict[str, Any]:
    """The scenario data with the assignments (field → value) made and validated again.

    Raises:
        KeyError: a field path that is not in the scenario.
        ConfigError: a value the scenario's schema refuses (field = the scenario's field).

    """
    data = json.loads(json.dumps(base))  # a deep copy with lists for tuples, in C
    for dotted, value in assignments.items():
        assign(data, dotted, value)
    try:
        spec = ScenarioSpec.model_validate(data)
    except ValidationError as exc:
        field, msg = field_message(exc)
        raise ConfigError(msg, field=field) from None
    return spec.model_dump(mode="json")


def _label(value: Any) -> Any:
    """A table cell for an unlabelled value: itself when scalar, else its compact JSON."""
    if value is None or isinstance(value, bool | int | float | str):
        return value
    text = json.dumps(value, separators=(",", ":"), sort_keys=True)
    return text if len(text) <= 60 else text[:57] + "..."


def _grid_values(p: ParameterSpec) -> list[tuple[Any, Any]]:
    """(label, value) pairs of a parameter on a grid."""
    if isinstance(p.values, dict):
        return list(p.values.items())
    if p.values is not None:
        return [(_label(v), v) for v in p.values]
    r = p.range
    if r is None or r.steps is None:  # pragma: no cover - StudySpec refuses both
        raise ConfigError(f"parameter {p.name!r} has no grid values")
    if r.scale == "log":
        xs = np.geomspace(r.low, r.high, r.steps)
    else:
        xs = np.linspace(r.low, r.high, r.steps)
    vals = [round(float(x)) if r.integer else float(x) for x in xs]
    return [(v, v) for v in vals]


def _draw(p: ParameterSpec, rng: np.random.Generator) -> tuple[Any, Any]:
    """One random (label, value) of a parameter."""
    if p.values is not None:
        pairs = _grid_values(p)
        return pairs[int(rng.integers(len(pairs)))]
    r = p.range
    if r is None:  # pragma: no cover - StudySpec refuses a parameter without values or range
        raise ConfigError(f"parameter {p.name!r} has no values")
    if r.scale == "log":
        x = math.exp(rng.uniform(math.log(r.low), math.log(r.high)))
    else:
        x = float(rng.uniform(r.low, r.high))
    v = round(x) if r.integer else x
    return v, v


def points(study: LoadedStudy) -> Iterator[list[tuple[Any, Any]]]:
    """The study's parameter points: per point, one (label, value) per parameter."""
    spec = study.spec
    if spec.sampling.type == "grid":
        yield from (list(c) for c in itertools.product(*map(_grid_values, spec.parameters)))
        return
    rng = np.random.default_rng(spec.sampling.seed)
    for _ in range(spec.sampling.samples or 0):
        yield [_draw(p, rng) for p in spec.parameters]


def _key(payload: Any) -> str:
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def _count(study: LoadedStudy) -> int:
    spec = study.spec
    n = (spec.sampling.samples or 0) if spec.sampling.type == "random" else 1
    if spec.sampling.type == "grid":
        for p in spec.parameters:
            n *= len(_grid_values(p)) if p.range is None else (p.range.steps or 1)
    return n * len(spec.seed_list or (None,)) * len(spec.scenarios)


def base_scenarios(study: LoadedStudy) -> dict[str, LoadedScenario]:
    """Each scenario of the study, loaded and with the study's ``overrides`` made."""
    out = {}
    spec = study.spec
    for i, name in enumerate(spec.scenarios):
        field = "scenario" if isinstance(spec.scenario, str) else f"scenario.{i}"
        try:
            loaded = load_scenario(study.scenario_target(name))
        except ConfigError as exc:
            if exc.file is None:
                raise study.error(field, exc.reason) from None
            raise
        try:
            data = apply(loaded.spec.model_dump(mode="json"), spec.overrides)
        except KeyError as exc:
            raise study.error("overrides", f"{exc.args[0]} (scenario {name})") from None
        except ConfigError as exc:
            key = next((k for k in spec.overrides if (exc.field or "").startswith(k)), None)
            where = f"overrides.{key}" if key else "overrides"
            raise study.error(where, f"{exc.reason} (scenario {name}, field {exc.field})") from None
        out[name] = dataclasses.replace(loaded, spec=ScenarioSpec.model_validate(data))
    return out


def channel_names(bases: Mapping[str, LoadedScenario]) -> list[str]:
    """The force channels (contact names) over all scenarios of a study, first seen first."""
    names: list[str] = []
    for loaded in bases.values():
        for c in loaded.spec.contacts:
            if c.name not in names:
                names.append(c.name)
    return names


def _check_values(study: LoadedStudy, bases: Mapping[str, LoadedScenario]) -> None:
    """Refuse a parameter value the scenario's schema refuses on its own, at the value's line."""
    for name, loaded in bases.items():
        base = loaded.spec.model_dump(mode="json")
        for i, p in enumerate(study.spec.parameters):
            pairs = [(lab, v) for lab, v in _grid_values(p)] if p.range is None else []
            if p.range is not None:  # the two ends stand for the interval
                pairs = [(p.range.low, p.range.low), (p.range.high, p.range.high)]
            keys = list(p.values) if isinstance(p.values, dict) else range(len(pairs))
            for k, (_, value) in zip(keys, pairs, strict=True):
                if p.range is not None and p.range.integer:
                    value = round(value)
                try:
                    apply(base, {p.field: value})
                except KeyError as exc:
                    raise study.error(f"parameters.{i}.field", exc.args[0]) from None
                except ConfigError as exc:
                    where = f"parameters.{i}.range" if p.range else f"parameters.{i}.values.{k}"
                    raise study.error(
                        where, f"{exc.reason} (scenario {name}, field '{exc.field}')"
                    ) from None


def make_variants(study: LoadedStudy, metrics_id: Any = None) -> list[Variant]:
    """Every variant of ``study``, in table order (scenario, point, seed).

    Args:
        study: the loaded study.
        metrics_id: what else decides a result (the metrics collected), folded into the keys.

    Raises:
        ConfigError: a scenario, override or parameter value that the scenario schema refuses,
            or more than MAX_VARIANTS variants.

    """
    n = _count(study)
    if n > MAX_VARIANTS:
        raise study.error("parameters", f"{n} variants, over the limit of {MAX_VARIANTS}")
    bases = base_scenarios(study)
    _check_values(study, bases)
    spec = study.spec
    seeds: Sequence[int | None] = spec.seed_list or (None,)
    out: list[Variant] = []
    seen: dict[str, int] = {}
    for name, loaded in bases.items():
        base = loaded.spec.model_dump(mode="json")
        source = str(loaded.path) if loaded.path else None
        for point in points(study):
            for seed in seeds:
                assignments = {p.field: v for p, (_, v) in zip(spec.parameters, point, strict=True)}
                if seed is not None:
                    assignments["plant.seed"] = seed
                labels = {p.name: lab for p, (lab, _) in zip(spec.parameters, point, strict=True)}
                try:
                    data: dict[str, Any] | None = apply(base, assignments)
                    invalid = None
                except ConfigError as exc:
                    data, invalid = None, f"invalid combination: field {exc.field}: {exc.reason}"
                if data is not None:
                    used_seed = data["plant"]["seed"]
                else:
                    used_seed = seed if seed is not None else base["plant"]["seed"]
                run = data if data is not None else {"base": base, "set": assignments}
                key = _key({"run": run, "metrics": metrics_id, "wbc": wbc.__version__})
                seen[key] = seen.get(key, -1) + 1
                if seen[key]:  # the same run twice in one study (a value given twice)
                    key = _key({"key": key, "repeat": seen[key]})
                out.append(Variant(len(out), key, name, labels, used_seed, data, invalid, source))
    return out
