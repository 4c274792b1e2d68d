"""``--plant`` and ``plant.engine``: the choice reaches the scenario; a missing MuJoCo exits 2.

A missing MuJoCo is bad input (exit 2) with the install command, whether it is installed here or
not (the tests hide it).
"""

from __future__ import annotations

import sys

import pytest

from wbc.cli import EXIT_BAD_INPUT, main
from wbc.config import load_scenario, with_overrides
from wbc.errors import ConfigError


@pytest.fixture
def no_mujoco(monkeypatch):
    """Make ``import mujoco`` fail as on a machine without it."""
    monkeypatch.setitem(sys.modules, "mujoco", None)


def test_plant_mujoco_without_mujoco_exits_2_with_the_install_command(no_mujoco, tmp_path, capsys):
    code = main(
        [
            "run",
            "puma560_two_contacts_ideal",
            "--plant",
            "mujoco",
            "--duration",
            "0.01",
            "--out",
            str(tmp_path / "out"),
            "--no-replay",
            "--quiet",
        ]
    )
    err = capsys.readouterr().err
    assert code == EXIT_BAD_INPUT
    assert "pip install 'wbc[mujoco]'" in err
    assert "plant.engine" in err
    assert "Traceback" not in err


def test_engine_in_the_yaml_without_mujoco_names_the_file(no_mujoco, tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(
        "schema_version: 1\nextends: puma560_two_contacts_ideal\nname: s\n"
        "plant: {ideal: true, engine: mujoco}\n"
    )
    from wbc.scenario import build_scenario

    with pytest.raises(ConfigError) as info:
        build_scenario(load_scenario(str(path)))
    assert str(path) in str(info.value)
    assert "pip install" in str(info.value)


def test_unknown_engine_lists_the_allowed_ones(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(
        "schema_version: 1\nextends: puma560_two_contacts_ideal\nname: s\nplant: {engine: bullet}\n"
    )
    with pytest.raises(ConfigError) as info:
        load_scenario(str(path))
    message = str(info.value)
    assert "plant.engine" in message
    assert "bundled" in message
    assert "mujoco" in message


def test_bundled_is_the_default_and_the_flag_overrides_it():
    loaded = load_scenario("puma560_two_contacts")
    assert loaded.spec.plant.engine == "bundled"
    loaded = with_overrides(loaded, {"plant.engine": ("--plant", "mujoco")})
    assert loaded.spec.plant.engine == "mujoco"


def test_the_cli_refuses_an_unknown_plant(capsys):
    assert main(["run", "puma560_two_contacts", "--plant", "bullet"]) == EXIT_BAD_INPUT
    assert "bundled" in capsys.readouterr().err
