"""Fuzzing the scenario loader and the command line with mutations of the bundled scenarios.

Every mutated file must either load or be refused with a :class:`ConfigError` naming the file (and
the line and field where there is one); ``wbc validate`` and ``wbc run`` on it exit 0 or 2,
never with a traceback. Hypothesis runs derandomized (the same cases every time), a few hundred
cases per test, about a minute in all; ``WBC_FUZZ_SCALE=10`` runs ten times as many.
"""

from __future__ import annotations

import copy
import math
import os
import tempfile
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from wbc import cli
from wbc.config import bundled_scenarios, load_scenario, tasks_dir
from wbc.errors import ConfigError

SCALE = float(os.environ.get("WBC_FUZZ_SCALE", "1"))
BASES = {name: (tasks_dir() / f"{name}.yaml").read_text() for name in bundled_scenarios()}
STANDALONE = [n for n, text in BASES.items() if "extends:" not in text]


def _settings(n: int) -> Any:
    return settings(
        max_examples=max(1, int(n * SCALE)),
        derandomize=True,
        deadline=None,
        database=None,
        suppress_health_check=[
            HealthCheck.too_slow,
            HealthCheck.data_too_large,
            HealthCheck.function_scoped_fixture,  # capsys is read, monkeypatch re-set, each case
        ],
    )


BAD_VALUES = st.one_of(
    st.sampled_from(
        [
            math.nan,
            math.inf,
            -math.inf,
            1e308,
            -1e308,
            1e9,
            -1.0,
            0.0,
            -0.0,
            10**30,
            -(10**30),
            2**63,
            True,
            None,
            "",
            "x" * 300,
            "a\0b",
            "../../etc",
            "/abs/path",
            [],
            {},
            [1, 2, 3],
            {"type": "nope"},
            {"type": "step"},
            [math.nan, 0.0, 1.0],
        ]
    ),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(10**40), max_value=10**40),
    st.text(max_size=20),
).map(copy.deepcopy)  # never share one list or mapping between cases


def _paths(node: Any, prefix: tuple = ()) -> list[tuple]:
    """Every path to a value inside parsed YAML."""
    out = [prefix]
    if isinstance(node, dict):
        for k, v in node.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += _paths(v, (*prefix, i))
    return out


def _set(root: Any, path: tuple, value: Any) -> Any:
    if not path:
        return value
    node = root
    for part in path[:-1]:
        node = node[part]
    node[path[-1]] = value
    return root


@st.composite
def mutated_data(draw: Any) -> tuple[str, Any]:
    """A bundled scenario, parsed, with one to three values replaced, keys added or removed."""
    name = draw(st.sampled_from(sorted(BASES)))
    data = copy.deepcopy(yaml.safe_load(BASES[name]))
    for _ in range(draw(st.integers(1, 3))):
        paths = _paths(data)[1:] or [()]  # the root itself only when there is nothing else
        path = draw(st.sampled_from(paths))
        action = draw(st.sampled_from(["replace", "replace", "replace", "unknown_key", "delete"]))
        parent = data
        for part in path[:-1]:
            parent = parent[part]
        if action == "replace" or not path:
            data = _set(data, path, draw(BAD_VALUES))
        elif action == "unknown_key" and isinstance(parent, dict):
            parent[draw(st.sampled_from(["stifness", "x", "type", "name", "1", "__class__"]))] = 1
        elif action == "delete" and isinstance(parent, dict) and path[-1] in parent:
            del parent[path[-1]]
    return name, data


def _dump(data: Any) -> str:
    return yaml.safe_dump(data, sort_keys=False, allow_unicode=True)


@st.composite
def mutated_text(draw: Any) -> bytes:
    """A bundled scenario's text with a textual mutation: bytes, aliases, duplicates, nesting."""
    name = draw(st.sampled_from(STANDALONE))
    text = BASES[name]
    lines = text.splitlines(keepends=True)
    kind = draw(
        st.sampled_from(
            ["bytes", "truncate", "duplicate", "alias", "nesting", "swap_lines", "insert_yaml"]
        )
    )
    if kind == "bytes":
        data = bytearray(text.encode())
        for _ in range(draw(st.integers(1, 4))):
            data.insert(draw(st.integers(0, len(data))), draw(st.integers(0, 255)))
        return bytes(data)
    if kind == "truncate":
        return text.encode()[: draw(st.integers(0, len(text.encode())))]
    if kind == "duplicate":
        i = draw(st.integers(0, len(lines) - 1))
        return "".join([*lines[: i + 1], lines[i], *lines[i + 1 :]]).encode()
    if kind == "alias":
        depth, width = draw(st.integers(2, 12)), draw(st.integers(2, 12))
        bomb = [f"l0: &l0 [{','.join(['x'] * width)}]\n"]
        bomb += [f"l{k}: &l{k} [{','.join([f'*l{k - 1}'] * width)}]\n" for k in range(1, depth)]
        at = draw(st.integers(0, len(lines)))
        return "".join([*lines[:at], *bomb, *lines[at:]]).encode()
    if kind == "nesting":
        n = draw(st.sampled_from([10, 39, 41, 100, 5_000, 50_000]))
        opener, closer = draw(st.sampled_from([("[", "]"), ("{a: ", "}")]))
        return (text + f"deep: {opener * n}1{closer * n}\n").encode()
    if kind == "swap_lines":
        i, j = draw(st.integers(0, len(lines) - 1)), draw(st.integers(0, len(lines) - 1))
        lines[i], lines[j] = lines[j], lines[i]
        return "".join(lines).encode()
    snippet = draw(
        st.sampled_from(
            [
                "duration: .inf\n",
                "duration: !!python/object:os.system ls\n",
                "? [a, b]\n: 1\n",
                "<<: {duration: 1.0}\n",
                "name: &n x\nrobot: *n\n",
                "extends: puma560_two_contacts\n",
                "extends: /etc/passwd\n",
                "extends: ../../../../etc/hostname.yaml\n",
                "plant: {seed: 1e400}\n",
                "duration: 0x10\n",
                "duration: 1_0.0\n",
                "duration: !!binary aGVsbG8=\n",
                "duration: 2001-12-14\n",
                "%YAML 1.1\n---\n",
                "--- \n...\n",
                "\ufeffx: 1\n",
            ]
        )
    )
    at = draw(st.integers(0, len(lines)))
    return "".join([*lines[:at], snippet, *lines[at:]]).encode()


OUTCOMES: dict[str, int] = {}


def _check_load(path: Path) -> None:
    """load_scenario accepts the file or raises a ConfigError naming it (anything else fails)."""
    error = None
    try:
        load_scenario(path)
    except ConfigError as exc:
        error = exc
    OUTCOMES["refused" if error else "accepted"] = (
        OUTCOMES.get("refused" if error else "accepted", 0) + 1
    )
    if error is None:
        return
    message = str(error)
    assert error.file is not None, message
    assert message.startswith(error.file), message
    assert "\n" not in message.rstrip(), message


@pytest.fixture(scope="module")
def scratch():
    with tempfile.TemporaryDirectory() as d:
        yield Path(d)


@_settings(400)
@given(case=mutated_data())
def test_mutated_values_load_or_raise_config_error(scratch, case):
    name, data = case
    path = scratch / f"{name}.yaml"
    try:
        path.write_text(_dump(data))
    except UnicodeEncodeError:  # a lone surrogate from st.text(): not writable as UTF-8
        return
    _check_load(path)


@_settings(300)
@given(raw=mutated_text())
def test_mutated_text_loads_or_raises_config_error(scratch, raw):
    path = scratch / "mutated.yaml"
    path.write_bytes(raw)
    _check_load(path)


def _no_traceback(capsys, code: int, allowed: tuple[int, ...]) -> str:
    err = capsys.readouterr().err
    assert code in allowed, err
    assert "Traceback" not in err
    assert "unexpected" not in err, err
    return err


@_settings(80)
@given(case=mutated_data())
def test_validate_on_mutated_files_exits_0_or_2(scratch, capsys, case):
    name, data = case
    path = scratch / f"{name}.yaml"
    try:
        path.write_text(_dump(data))
    except UnicodeEncodeError:
        return
    _no_traceback(capsys, cli.main(["validate", str(path)]), (0, 2))


class _Stubbed(BaseException):
    """The simulation was reached: every argument was accepted (main catches Exception)."""


ARG_VALUES = st.one_of(
    st.sampled_from(["nan", "inf", "-inf", "1e9", "1e400", "-1", "0", "x", "", "1e-300", "3601"]),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(min_value=-(2**70), max_value=2**70).map(str),
    st.text(
        alphabet=st.characters(blacklist_categories=["Cs"], blacklist_characters="\0"), max_size=12
    ),
)


@_settings(120)
@given(
    flags=st.lists(
        st.tuples(st.sampled_from(["--duration", "--seed", "--speed", "--controller"]), ARG_VALUES),
        min_size=1,
        max_size=3,
    )
)
def test_run_arguments_exit_2_or_reach_the_simulation(scratch, capsys, monkeypatch, flags):
    def stub(*args, **kwargs):
        raise _Stubbed

    monkeypatch.setattr("wbc.outputs.run_and_report", stub)
    argv = ["run", "puma560_two_contacts", "--out", str(scratch / "out")]
    for flag, value in flags:
        argv += [flag, value] if not value.startswith("-") else [f"{flag}={value}"]
    try:
        code = cli.main(argv)
    except _Stubbed:
        return  # accepted: the values are in range
    _no_traceback(capsys, code, (2,))


OUT_PLACES = [
    "afile",
    "afile/below",
    "full",
    "/proc/wbc/out",
    "/",
    ".",
    "..",
    "new/deeper/still",
    "empty",
]


RELATIVE_NAMES = st.text(
    alphabet=st.characters(blacklist_categories=["Cs"]), min_size=1, max_size=300
).filter(lambda t: ".." not in t and not t.startswith(("/", "~")))  # stays inside the scratch


@_settings(60)
@given(place=st.one_of(st.sampled_from(OUT_PLACES), RELATIVE_NAMES))
def test_run_output_places_exit_2_or_reach_the_simulation(scratch, capsys, monkeypatch, place):
    (scratch / "afile").write_text("x")
    (scratch / "full").mkdir(exist_ok=True)
    (scratch / "full" / "notes.txt").write_text("keep")
    (scratch / "empty").mkdir(exist_ok=True)

    def stub(*args, **kwargs):
        raise _Stubbed

    monkeypatch.setattr("wbc.outputs.run_and_report", stub)
    monkeypatch.chdir(scratch)
    try:
        code = cli.main(["run", "puma560_two_contacts", "--out", place])
    except _Stubbed:
        return
    _no_traceback(capsys, code, (2,))
    assert (scratch / "full" / "notes.txt").read_text() == "keep"
