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


def _meshcat_processes() -> list[str]:
    procs = []
    for stat in Path("/proc").glob("[0-9]*/cmdline"):
        try:
            cmd = stat.read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if "meshcat" in cmd and "pytest" not in cmd:
            procs.append(cmd)
    return procs


def test_cli_run_with_live_viewer_streams_and_cleans_up(tmp_path, capsys):
    from wbc.cli import main

    before = _meshcat_processes()
    code = main(
        [
            "run",
            "puma560_two_contacts_ideal",
            "--viz",
            "--duration",
            "0.2",
            "--speed",
            "4",
            "--quiet",
            "--no-replay",
            "--out",
            str(tmp_path),
        ]
    )
    assert code == 0
    out = capsys.readouterr().out
    assert "meshcat: open http://127.0.0.1:" in out
    assert "meshcat: replaying the run" in out
    assert (tmp_path / "forces.png").is_file()
    assert _meshcat_processes() == before
