"""Reading YAML configs: files, line numbers, ``extends``, bundled names, validation.

:func:`read_yaml` parses a file into plain data and the line of every field path, refusing what a
config file cannot be (not UTF-8, too large, too deep, an alias bomb, a repeated key) with a
:class:`~wbc.errors.ConfigError` naming the file and the line. :func:`validate_yaml` validates
that data against a schema (:mod:`wbc.config.schema` for scenarios; the studies of
:mod:`wbc.sweep.study` use the same path) and names the file, the line and the field of the first
problem. :func:`load_scenario` puts them together for a scenario: a bundled name or a path, with
``extends`` resolved.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ValidationError

from wbc.config.errors import field_message
from wbc.config.schema import SCHEMA_VERSION, ScenarioSpec, _label, _OutOfRange, _show
from wbc.errors import ConfigError

#: Largest config file [bytes].
MAX_FILE_BYTES = 1_000_000
#: Deepest nesting of mappings and lists in a config file (aliases expanded).
MAX_DEPTH = 40
#: Most YAML nodes in a config file once its aliases are expanded (a bundled scenario has ~300).
MAX_NODES = 50_000

_M = TypeVar("_M", bound=BaseModel)


# --------------------------------------------------------------------------- reading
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


#: libyaml's parser where PyYAML was built with it (the same YAML, ~30 × faster), else None
_FAST_LOADER: type | None = getattr(yaml, "CSafeLoader", None)


def _depth_checked(text: str, where: str, loader: type = yaml.SafeLoader) -> None:
    """Refuse nesting deeper than MAX_DEPTH before composing (the composer recurses)."""
    depth = 0
    for event in yaml.parse(text, Loader=loader):  # the parser itself is iterative
        if isinstance(event, yaml.CollectionStartEvent):
            depth += 1
            if depth > MAX_DEPTH:
                raise ConfigError(
                    f"nested deeper than {MAX_DEPTH} levels",
                    file=where,
                    line=event.start_mark.line + 1 if event.start_mark else None,
                )
        elif isinstance(event, yaml.CollectionEndEvent):
            depth -= 1


def read_yaml(path: Path) -> tuple[Any, dict[str, int]]:
    """Parse a YAML file (a scenario, a study) into plain data and the line of every field path.

    Refused with a ConfigError naming the file and line: unreadable or non-UTF-8 files, files over
    MAX_FILE_BYTES, YAML syntax errors, nesting deeper than MAX_DEPTH, aliases expanding beyond
    MAX_NODES nodes, and keys repeated in a mapping.
    """
    where = str(path)
    text = _decode(path)
    if _FAST_LOADER is not None:
        try:
            return _parsed(text, where, _FAST_LOADER)
        except (yaml.YAMLError, ValueError, OverflowError, RecursionError):
            pass  # the pure-Python parser words the error (its problem and its line)
    try:
        return _parsed(text, where, yaml.SafeLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        problem = getattr(exc, "problem", None) or str(exc)
        line: int | None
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


def _parsed(text: str, where: str, loader: type) -> tuple[Any, dict[str, int]]:
    """:func:`read_yaml` of ``text`` with the parser of ``loader``; its errors pass unchanged."""
    _depth_checked(text, where, loader)
    node = yaml.compose(text, Loader=loader)
    lines: dict[str, int] = {}
    if node is None:
        return None, lines
    _check_expansion(node, where)
    _node_lines(node, "", lines, where)
    return loader("").construct_document(node), lines


# --------------------------------------------------------------------------- finding, validating
def resolve_path(name_or_path: str | Path, folder: Path, what: str, plural: str) -> Path:
    """A config file from a path, or from a bundled name in ``folder``.

    Args:
        name_or_path: a path (``.yaml``/``.yml``, or an existing file) or a bundled name.
        folder: where the bundled files of this kind are.
        what: the kind of file in messages ("scenario", "study").
        plural: its plural ("scenarios", "studies").

    Raises:
        ConfigError: a path that does not exist or cannot be used; an unknown name (the message
            lists the bundled ones).

    """
    p = Path(name_or_path)
    try:
        if p.suffix in (".yaml", ".yml") or p.is_file():
            if not p.is_file():
                raise ConfigError(f"{what} file not found: {p}", file=str(p))
            return p
        candidate = folder / f"{name_or_path}.yaml"
        if candidate.is_file():
            return candidate
    except (OSError, ValueError) as exc:  # a name too long for the system, a NUL in it
        if isinstance(exc, ConfigError):
            raise
        reason = getattr(exc, "strerror", None) or exc
        raise ConfigError(f"not a usable {what} path {_show(str(p))}: {reason}") from None
    names = sorted(f.stem for f in folder.glob("*.yaml")) if folder.is_dir() else []
    raise ConfigError(
        f"unknown {what} '{name_or_path}'; bundled {plural}: "
        f"{', '.join(names) or '(none)'} (or give a path to a .yaml file)"
    )


def validate_yaml(
    raw: Any,
    model: type[_M],
    *,
    path: Path | None = None,
    lines: Mapping[str, int] | None = None,
    what: str = "scenario",
    version: int = SCHEMA_VERSION,
) -> _M:
    """Validate parsed YAML against ``model``; errors name the file, the line and the field.

    Args:
        raw: the parsed file (:func:`read_yaml`).
        model: the schema's root model.
        path: the file, for messages (None: built from a mapping).
        lines: field path → line (:func:`read_yaml`).
        what: the kind of file in messages ("scenario", "study").
        version: the ``schema_version`` the file must declare.

    Raises:
        ConfigError: not a mapping, another schema version, or a field the schema refuses (the
            first problem a person should read, and how many more there are).

    """
    lines = lines or {}
    where = str(path) if path else None
    if not isinstance(raw, Mapping):
        raise ConfigError(f"a {what} must be a mapping of keys to values", file=where, line=1)
    found = raw.get("schema_version")
    if found != version:
        raise ConfigError(
            f"schema_version must be {version}, got {found!r}",
            file=where,
            line=line_of(lines, "schema_version") or 1,
            field="schema_version",
        )
    try:
        return model.model_validate(raw)
    except ValidationError as exc:
        field, msg = field_message(exc, model)
        more = len(exc.errors()) - 1
        if more:
            msg += f" (and {more} more problem{'s' if more > 1 else ''})"
        raise ConfigError(msg, file=where, line=line_of(lines, field), field=field) from None


class Located:
    """A validated config with where it came from: errors about its fields name file and line.

    Attributes:
        path: the YAML file, or None when built from a mapping.
        lines: field path ("contacts.0.frame") → line number in the file (1-based).

    """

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


# --------------------------------------------------------------------------- scenarios
@dataclasses.dataclass(frozen=True)
class LoadedScenario(Located):
    """A validated scenario with where it came from (for error messages).

    Attributes:
        spec: the validated spec.
        path: the YAML file, or None when built from a mapping.
        lines: field path ("contacts.0.frame") → line number in the file (1-based).

    """

    spec: ScenarioSpec
    path: Path | None
    lines: Mapping[str, int]


def validate_mapping(
    raw: Any, *, path: Path | None = None, lines: Mapping[str, int] | None = None
) -> LoadedScenario:
    """Validate a mapping (parsed YAML) into a :class:`LoadedScenario`."""
    lines = dict(lines or {})
    return LoadedScenario(validate_yaml(raw, ScenarioSpec, path=path, lines=lines), path, lines)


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
        field, msg = field_message(exc)
        sources = [src for path, (src, _) in overrides.items() if field.startswith(path)]
        given = f" (given by {', '.join(sources)} on the command line)" if sources else ""
        raise ConfigError(msg + given, field=field) from None
    return dataclasses.replace(loaded, spec=spec)


def tasks_dir() -> Path:
    """Folder of the bundled scenarios: in the wheel, or ``tasks/`` of the checkout."""
    package = Path(__file__).resolve().parent.parent
    bundled = package / "_bundled" / "tasks"
    return bundled if bundled.is_dir() else package.parent / "tasks"


def bundled_scenarios() -> list[str]:
    """Names of the bundled scenarios."""
    root = tasks_dir()
    return sorted(p.stem for p in root.glob("*.yaml")) if root.is_dir() else []


def resolve_scenario_path(name_or_path: str | Path) -> Path:
    """A scenario file from a path, or from a bundled name; unknown names list what exists."""
    return resolve_path(name_or_path, tasks_dir(), "scenario", "scenarios")


def _merge(base: Any, over: Any) -> Any:
    """Deep merge of mappings; any other value (lists included) in ``over`` replaces ``base``."""
    if isinstance(base, Mapping) and isinstance(over, Mapping):
        out = dict(base)
        for k, v in over.items():
            out[k] = _merge(base[k], v) if k in base else v
        return out
    return over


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
    raw, lines = read_yaml(path)
    if isinstance(raw, Mapping) and raw.get("extends") is not None:
        where, line = str(path), lines.get("extends")
        if not isinstance(raw["extends"], str):
            got = _show(raw["extends"])
            raise ConfigError(
                f"must be a scenario name or path, got {got}",
                file=where,
                line=line,
                field="extends",
            )
        try:
            base_name = _label(raw["extends"])
        except _OutOfRange as exc:
            raise ConfigError(str(exc), file=where, line=line, field="extends") from None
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
