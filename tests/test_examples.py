"""Every example runs headless for 0.5 s and writes its outputs."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

EXAMPLES = sorted((Path(__file__).resolve().parent.parent / "examples").glob("*.py"))


def _load(path: Path):
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_bundled_scenario_family_has_an_example():
    stems = {p.stem for p in EXAMPLES}
    for name in (
        "puma560_two_contacts",
        "puma560_three_contacts_static",
        "puma560_three_contacts_moving",
    ):
        assert name in stems


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_example_runs_headless(path, tmp_path, capsys):
    module = _load(path)
    assert module.main(["--headless", "--duration", "0.5", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    if path.stem != "api_tour":
        assert "controller step" in out
        for name in ("metrics.json", "log.npz", "forces.png", "noise.png", "replay.html"):
            assert (tmp_path / name).is_file(), name
