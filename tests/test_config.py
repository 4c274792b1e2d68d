"""Task configs: every bundled scenario validates; broken ones exit 2 with a clear message."""

from __future__ import annotations

import copy
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from wbc.cli import main
from wbc.config import bundled_scenarios, load_scenario, tasks_dir
from wbc.errors import ConfigError
from wbc.scenario import build_scenario

BASE = tasks_dir() / "puma560_two_contacts.yaml"


def test_bundled_scenarios_exist_and_validate():
    names = bundled_scenarios()
    for stem in ("two_contacts", "three_contacts_static", "three_contacts_moving"):
        assert f"puma560_{stem}" in names
        assert f"puma560_{stem}_ideal" in names
    for name in names:
        sc = build_scenario(name)
        assert sc.spec.schema_version == 1
        assert sc.channels, name


def test_ideal_variant_extends_its_base():
    ideal = load_scenario("puma560_two_contacts_ideal").spec
    base = load_scenario("puma560_two_contacts").spec
    assert ideal.plant.ideal
    assert not base.plant.ideal
    assert ideal.contacts == base.contacts
    assert ideal.motion == base.motion


def _write(tmp_path: Path, data: dict, name: str = "broken.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _base() -> dict:
    return copy.deepcopy(yaml.safe_load(BASE.read_text()))


def _unknown_key(d):
    d["contacts"][0]["stifness"] = d["contacts"][0].pop("stiffness")


def _wrong_type(d):
    d["duration"] = "ten seconds"


def _missing_field(d):
    del d["robot"]


def _unknown_frame(d):
    d["contacts"][1]["frame"] = "board_tipp"


def _zero_normal(d):
    d["contacts"][0]["normal"] = [0.0, 0.0, 0.0]


def _negative_stiffness(d):
    d["contacts"][1]["stiffness"] = -3000.0


def _unreachable_force(d):
    # link 1 turns about the vertical axis: it cannot push along the vertical table normal
    d["contacts"][1].update({"frame": "link1", "geometry": None, "point": [0.1, 0.0, 0.0]})
    d["contacts"][1]["surface"] = "table"


def _unknown_type(d):
    d["contacts"][0]["force_controller"]["type"] = "pid"


def _unknown_surface(d):
    d["contacts"][0]["surface"] = "floor"


def _fusion_without_geometry(d):
    d["contacts"][1].update({"geometry": None, "point": [0.0, 0.0, 0.0]})
    d["contacts"][1]["fusion"] = {"type": "deflection"}


def _bad_fusion_design(d):
    d["contacts"][0]["fusion"] = {"type": "deflection", "offset_time_constant": -1.0}


BROKEN = {
    "unknown key": (_unknown_key, ["stifness", "did you mean 'stiffness'", "contacts.0"]),
    "wrong type": (_wrong_type, ["duration", "valid number", "ten seconds"]),
    "missing field": (_missing_field, ["robot", "missing"]),
    "unknown frame": (_unknown_frame, ["board_tipp", "contacts.1.frame", "frames:", "board_tip"]),
    "zero normal": (_zero_normal, ["contacts.0.normal", "zero length"]),
    "negative stiffness": (
        _negative_stiffness,
        ["contacts.1.stiffness", "(0, 1e+09] N/m", "-3000"],
    ),
    "unreachable force": (_unreachable_force, ["contacts.1", "cannot produce a force"]),
    "unknown controller type": (_unknown_type, ["pid", "allowed types", "'aob'"]),
    "unknown surface": (_unknown_surface, ["floor", "surfaces: table, board"]),
    "fusion without geometry": (_fusion_without_geometry, ["contacts.1.fusion", "geometry"]),
    "bad fusion design": (
        _bad_fusion_design,
        ["contacts.0.fusion.offset_time_constant", "(0, 10000] s", "got -1.0"],
    ),
}


@pytest.mark.parametrize("case", list(BROKEN))
def test_broken_config_exits_2_with_a_message_naming_the_problem(tmp_path, capsys, case):
    edit, expected = BROKEN[case]
    data = _base()
    edit(data)
    path = _write(tmp_path, data)
    code = main(["validate", str(path)])
    err = capsys.readouterr().err
    assert code == 2
    assert "Traceback" not in err
    assert err.startswith(f"error: {path}")
    assert err.count("\n") == 1  # one paragraph
    for text in expected:
        assert text in err, (text, err)


def test_error_names_the_line_of_the_field(tmp_path):
    original = "    stiffness: 6000.0             # k̂_s"
    text = BASE.read_text().replace(original, "    stiffness: -1  # k̂_s", 1)
    path = tmp_path / "neg.yaml"
    path.write_text(text)
    line = next(i for i, s in enumerate(text.splitlines(), 1) if "stiffness: -1" in s)
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    assert info.value.line == line
    assert f"{path}:{line}" in str(info.value)


def test_yaml_syntax_error_exits_2_through_the_console_script(tmp_path):
    path = tmp_path / "syntax.yaml"
    text = BASE.read_text().replace("initial_pose: two_contacts", "initial_pose: [oops", 1)
    path.write_text(text)
    proc = subprocess.run(
        [sys.executable, "-m", "wbc.cli", "validate", str(path)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2
    assert "YAML syntax error" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert f"{path}:" in proc.stderr


def test_unknown_scenario_name_lists_the_bundled_ones(capsys):
    assert main(["validate", "puma560_four_contacts"]) == 2
    err = capsys.readouterr().err
    assert "puma560_two_contacts" in err


def test_schema_version_is_required(tmp_path, capsys):
    data = _base()
    data["schema_version"] = 2
    assert main(["validate", str(_write(tmp_path, data))]) == 2
    assert "schema_version must be 1" in capsys.readouterr().err


def test_list_shows_robots_and_scenarios(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert "puma560" in out
    assert "talos" in out
    assert "puma560_three_contacts_moving_ideal" in out
