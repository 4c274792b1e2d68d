"""Pydantic's validation errors in the words of the YAML file: the field, and what was wrong.

A failed validation holds many errors, most of them from the members of a union the value did not
match. :func:`field_message` picks the one a person should read first and says it as the dotted
field path they wrote (``contacts.0.force_controller.K_v``) and a message: an unknown key with the
allowed ones and the closest spelling, an unknown ``type`` with the allowed types, a value outside
its range with the range. The loader (:mod:`wbc.config.loader`) adds the file and the line.
Works on any schema rooted at a pydantic model (scenarios, and the studies of
:mod:`wbc.sweep.study`).
"""

from __future__ import annotations

import difflib
import types
import typing
from collections.abc import Mapping
from typing import Annotated, Any, Union

from pydantic import BaseModel, ValidationError

from wbc.config.schema import (
    DESIGN_RANGES,
    FieldError,
    ScenarioSpec,
    _interval,
    _OutOfRange,
    _show,
)
from wbc.errors import ConfigError

__all__ = ["field_message"]


def _allowed_keys(loc: tuple[Any, ...], root: type[BaseModel]) -> list[str] | None:
    """Field names allowed at the parent of ``loc`` (for 'extra key' errors)."""
    tp: Any = root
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


def _format(err: Mapping[str, Any], root: type[BaseModel]) -> tuple[str, str]:
    """(dotted field, message) of one pydantic error of a model rooted at ``root``."""
    loc = tuple(err["loc"])
    # pydantic puts union-member names, discriminator tags and validator markers into loc;
    # keep only what a person wrote in the YAML: field names, list indices and mapping keys
    parts: list[str] = []
    tp: Any = root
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
        allowed = _allowed_keys(loc, root)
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


def field_message(exc: ValidationError, root: type[BaseModel] = ScenarioSpec) -> tuple[str, str]:
    """The dotted field and the message of the most telling error of a failed validation.

    Args:
        exc: the error of ``root.model_validate``.
        root: the model that was validated (default: a scenario).

    Returns:
        (field, message): the field as written in the YAML ("plant.noise.variance"; "" for the
        whole file) and what is wrong with it.

    """
    err = _most_telling(exc.errors())
    ctx_err = err.get("ctx", {}).get("error")
    if isinstance(ctx_err, FieldError) and not isinstance(ctx_err, ConfigError):
        return ctx_err.field, str(ctx_err)
    return _format(err, root)
