"""The loader shared by scenario and study files: reading, locating, validating, naming lines.

A study file goes through the same reading and validation as a scenario file, so the same
refusals (a repeated key, an alias bomb, a non-mapping) name the study's file, line and field,
and an unknown study key gets the same suggestion a scenario key gets.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from wbc.config import (
    MAX_NODES,
    LoadedScenario,
    Located,
    line_of,
    load_scenario,
    read_yaml,
    resolve_path,
    validate_yaml,
)
from wbc.errors import ConfigError
from wbc.sweep.study import LoadedStudy, StudySpec, load_study

HEAD = "schema_version: 1\nname: s\nscenario: puma560_two_contacts\n"


def _write(tmp_path: Path, text: str, name: str = "study.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_read_yaml_gives_the_line_of_every_field(tmp_path):
    path = _write(tmp_path, HEAD + "parameters:\n  - name: k\n    field: plant.seed\n")
    raw, lines = read_yaml(path)
    assert raw["parameters"][0]["field"] == "plant.seed"
    assert lines["scenario"] == 3
    assert lines["parameters.0"] == 5
    assert lines["parameters.0.field"] == 6
    assert line_of(lines, "parameters.0.values.3") == 5  # the closest parent with a line


def test_a_repeated_key_in_a_study_names_its_file_line_and_field(tmp_path):
    path = _write(tmp_path, HEAD + "seeds: [1]\nseeds: [2]\n")
    with pytest.raises(ConfigError) as err:
        load_study(path)
    assert (err.value.file, err.value.line, err.value.field) == (str(path), 5, "seeds")
    assert "duplicate key 'seeds' (first given at line 4)" in str(err.value)


def test_an_alias_bomb_in_a_study_is_refused_like_in_a_scenario(tmp_path):
    bomb = "a: &a [x, x, x, x, x, x, x, x, x, x]\n"
    for i in range(1, 8):
        bomb += f"{chr(97 + i)}: &{chr(97 + i)} [{', '.join(['*' + chr(96 + i)] * 10)}]\n"
    for name, load in (("study.yaml", load_study), ("scenario.yaml", load_scenario)):
        path = _write(tmp_path, bomb, name)
        with pytest.raises(ConfigError, match=f"more than {MAX_NODES} YAML nodes") as err:
            load(path)
        assert err.value.file == str(path)


def test_a_study_that_is_not_a_mapping_says_so(tmp_path):
    path = _write(tmp_path, "- 1\n- 2\n")
    with pytest.raises(ConfigError, match="a study must be a mapping of keys to values"):
        load_study(path)
    with pytest.raises(ConfigError, match="schema_version must be 1, got 2") as err:
        validate_yaml({"schema_version": 2}, StudySpec, what="study")
    assert err.value.field == "schema_version"


def test_a_mistyped_study_key_gets_the_scenario_files_suggestion(tmp_path):
    path = _write(tmp_path, HEAD + "sampling: {type: grid, sede: 3}\n")
    with pytest.raises(ConfigError) as err:
        load_study(path)
    assert (err.value.line, err.value.field) == (4, "sampling.sede")
    assert "unknown key 'sede' (did you mean 'seed'?); allowed keys: type, samples, seed" in str(
        err.value
    )


def test_resolve_path_finds_bundled_names_and_lists_them_when_unknown(tmp_path):
    (tmp_path / "alpha.yaml").write_text("x: 1\n")
    (tmp_path / "beta.yaml").write_text("x: 1\n")
    assert resolve_path("beta", tmp_path, "thing", "things") == tmp_path / "beta.yaml"
    with pytest.raises(ConfigError, match=r"unknown thing 'gamma'; bundled things: alpha, beta"):
        resolve_path("gamma", tmp_path, "thing", "things")
    with pytest.raises(ConfigError, match="thing file not found"):
        resolve_path(tmp_path / "nothing.yaml", tmp_path, "thing", "things")


def test_studies_and_scenarios_locate_their_errors_alike(tmp_path):
    study = load_study(_write(tmp_path, HEAD + "parameters:\n  - {name: k, field: plant.seed,"
                              " values: [1, 2]}\n"))  # fmt: skip
    scenario = load_scenario("puma560_two_contacts")
    assert isinstance(study, LoadedStudy)
    assert isinstance(study, Located)
    assert isinstance(scenario, LoadedScenario)
    assert isinstance(scenario, Located)
    err = study.error("parameters.0.values.1", "bad value")
    assert (err.file, err.line, err.field) == (str(study.path), 5, "parameters.0.values.1")
    err = scenario.error("contacts.0.frame", "bad frame")
    assert err.file == str(scenario.path)
    assert err.line == scenario.lines["contacts.0.frame"]
