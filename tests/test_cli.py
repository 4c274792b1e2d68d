"""The ``wbc`` command on bad input: exit 2, one message naming file, line and field, no traceback.

Also: the output folder is checked before simulating and replaced whole; a failure inside the
loop (an overflow, a singular matrix) stops the run with its partial results written (exit 1).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest

from wbc import cli, outputs
from wbc.cli import main
from wbc.config import MAX_NODES, load_scenario, tasks_dir
from wbc.errors import ConfigError
from wbc.simulation import Simulation

BASE = tasks_dir() / "puma560_two_contacts.yaml"
TEXT = BASE.read_text()


def _edit(old: str, new: str) -> str:
    assert old in TEXT, old
    return TEXT.replace(old, new, 1)


def _line(text: str, needle: str) -> int:
    return next(i for i, s in enumerate(text.splitlines(), 1) if needle in s)


# name → (file text, field named, text the message must hold, line holding this text or None)
BAD_FILES = {
    "duration inf": (_edit("duration: 10.0", "duration: .inf"), "duration", "(0, 3600] s", None),
    "duration huge": (_edit("duration: 10.0", "duration: 1e9"), "duration", "got 1000000000", None),
    "bias nan": (
        _edit("    variance: 0.6 ", "    bias: .nan\n    variance: 0.6 "),
        "plant.noise.bias",
        "got nan",
        "bias: .nan",
    ),
    "variance inf": (
        _edit("variance: 0.6 ", "variance: .inf "),
        "plant.noise.variance",
        "[0, 1e+06] N²",
        "variance: .inf",
    ),
    "mass_scale inf": (
        _edit("mass_scale: 1.03", "mass_scale: .inf"),
        "plant.mass_scale",
        "got inf",
        "mass_scale",
    ),
    "physics_rate 5e9": (
        _edit("physics_rate: 5000.0", "physics_rate: 5e9"),
        "plant.physics_rate",
        "[1, 100000] Hz",
        "physics_rate",
    ),
    "physics_rate not a multiple": (
        _edit("physics_rate: 5000.0", "physics_rate: 4999.0"),
        "plant.physics_rate",
        "whole multiple",
        "physics_rate",
    ),
    "control_rate huge": (
        _edit("control_rate: 500 ", "control_rate: 1e7 "),
        "control_rate",
        "[1, 10000] Hz",
        "control_rate",
    ),
    "compute budget": (
        _edit("duration: 10.0", "duration: 3600").replace(
            "physics_rate: 5000.0", "physics_rate: 1e5"
        ),
        "duration",
        "integration steps",
        None,
    ),
    "name ../../x": (
        _edit("name: puma560_two_contacts", "name: ../../x"),
        "name",
        "got '../../x'",
        "name: ../../x",
    ),
    "name /abs": (_edit("name: puma560_two_contacts", "name: /abs/x"), "name", "A-Z a-z 0-9", None),
    "name 300 chars": (
        _edit("name: puma560_two_contacts", "name: " + "n" * 300),
        "name",
        "1 to 100",
        None,
    ),
    "name NUL": (_edit("name: puma560_two_contacts", 'name: "a\\0b"'), "name", "a\\x00b", None),
    "robot path": (_edit("robot: puma560", "robot: ../robots/puma560"), "robot", "got '../", None),
    "seed negative": (
        _edit("  seed: 1", "  seed: -1"),
        "plant.seed",
        "[0, 4294967295]",
        "seed: -1",
    ),
    "stiffness huge": (
        _edit("    stiffness: 6000.0             # k̂_s", "    stiffness: 1e300  # k̂_s"),
        "contacts.0.stiffness",
        "(0, 1e+09] N/m",
        "stiffness: 1e300",
    ),
    "t_s huge": (
        _edit("t_s: 0.23", "t_s: 1e300"),
        "contacts.0.force_controller.t_s",
        "(0, 100] s",
        "t_s: 1e300",
    ),
    "contact_loss inf": (
        _edit("q: [0.0, 0.0, 0.03]}", "q: [0.0, 0.0, 0.03], contact_loss: {threshold: .inf}}"),
        "contacts.0.force_controller.contact_loss.threshold",
        "[-10000, 10000] N",
        None,
    ),
    "reference huge": (
        _edit("value: -15.0", "value: -1e300"),
        "contacts.0.reference",
        "got -1e+300",
        None,
    ),
    "duplicate key": (
        _edit("duration: 10.0", "duration: 10.0\nduration: 5.0"),
        "duration",
        "duplicate key 'duration' (first given at line",
        "duration: 5.0",
    ),
    "duplicate key in a flow mapping": (
        _edit("{type: aob, t_s: 0.23,", "{type: aob, t_s: 0.23, t_s: 0.3,"),
        "contacts.0.force_controller.t_s",
        "duplicate key 't_s'",
        "t_s: 0.3",
    ),
    "integer of 5000 digits": (_edit("  seed: 1", "  seed: " + "9" * 5000), None, "digits", None),
    "deep nesting": (
        "schema_version: 1\nx: " + "[" * 50_000 + "]" * 50_000 + "\n",
        None,
        "deeper",
        2,
    ),
    "recursive alias": ("schema_version: 1\na: &a [*a]\n", None, "recursive alias", 2),
    "tab": (
        _edit("schema_version: 1", "schema_version: 1\n\tx: 1"),
        None,
        "YAML syntax error",
        None,
    ),
    "extends a list": ("schema_version: 1\nextends: [a]\nname: e\n", "extends", "got ['a']", 2),
    "extends 300 chars": (
        "schema_version: 1\nextends: " + "x" * 300 + "\nname: e\n",
        "extends",
        "1 to 200",
        2,
    ),
    "python tag": (
        "schema_version: 1\nduration: !!python/object:os.system ls\n",
        None,
        "could not determine a constructor",
        2,
    ),
    "not a mapping": ("- 1\n- 2\n", None, "must be a mapping", 1),
    "empty file": ("", None, "must be a mapping", 1),
}

BILLION_LAUGHS = "\n".join(
    [
        'a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]',
        *(
            f"{b}: &{b} [{','.join([f'*{a}'] * 9)}]"
            for a, b in zip("abcdefgh", "bcdefghi", strict=True)
        ),
        "schema_version: 1",
        "",
    ]
)


def _check_exit_2(capsys, argv, *expected):
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err
    assert err.startswith("error: "), err
    for text in expected:
        assert text in err, (text, err)
    return err


@pytest.mark.parametrize("case", list(BAD_FILES))
def test_bad_file_exits_2_in_validate_and_run(tmp_path, capsys, monkeypatch, case):
    text, field, expected, line = BAD_FILES[case]
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    monkeypatch.setattr(Simulation, "run", lambda *a, **k: pytest.fail("simulated bad input"))
    for argv in (["validate", str(path)], ["run", str(path), "--out", str(tmp_path / "o")]):
        err = _check_exit_2(capsys, argv, f"error: {path}", expected)
        if field is not None:
            assert f"field '{field}" in err, err
        if isinstance(line, str):
            assert f"{path}:{_line(text, line)}," in err, err
        elif isinstance(line, int):
            assert f"{path}:{line}" in err, err
    assert not (tmp_path / "o").exists()


def test_alias_bomb_is_refused_fast(tmp_path, capsys):
    path = tmp_path / "bomb.yaml"
    path.write_text(BILLION_LAUGHS)
    assert len(BILLION_LAUGHS) < 700
    t0 = time.perf_counter()
    with pytest.raises(ConfigError, match=f"more than {MAX_NODES} YAML nodes"):
        load_scenario(path)
    assert time.perf_counter() - t0 < 1.0
    _check_exit_2(capsys, ["validate", str(path)], f"{path}:", "aliases")


def test_invalid_utf8_names_the_line(tmp_path, capsys):
    data = TEXT.encode()
    cut = data.index(b"robot:")
    path = tmp_path / "latin1.yaml"
    path.write_bytes(data[:cut] + b"\xe9" + data[cut:])
    line = data.count(b"\n", 0, cut) + 1
    _check_exit_2(capsys, ["validate", str(path)], f"{path}:{line}:", "not UTF-8", "0xe9")


def test_nul_byte_and_huge_file_are_refused(tmp_path, capsys):
    nul = tmp_path / "nul.yaml"
    nul.write_bytes(TEXT.encode().replace(b"robot:", b"\x00robot:", 1))
    _check_exit_2(capsys, ["validate", str(nul)], f"{nul}:", "not allowed")
    big = tmp_path / "big.yaml"
    big.write_text("a: " + "x" * 1_100_000)
    _check_exit_2(capsys, ["validate", str(big)], "larger than")


BAD_ARGS = {
    "--duration 1e9": (["--duration", "1e9"], "field 'duration'", "(0, 3600] s", "--duration"),
    "--duration inf": (["--duration", "inf"], "got inf"),
    "--duration nan": (["--duration", "nan"], "got nan"),
    "--duration -1": (["--duration", "-1"], "got -1.0"),
    "--duration 0": (["--duration", "0"], "got 0.0"),
    "--duration x": (["--duration", "x"], "invalid float value"),
    "--seed -1": (["--seed", "-1"], "field 'plant.seed'", "[0, 4294967295]", "--seed"),
    "--seed 2**40": (["--seed", str(2**40)], "plant.seed"),
    "--seed 1.5": (["--seed", "1.5"], "invalid int value"),
    "--speed 0": (["--speed", "0"], "--speed"),
    "--speed nan": (["--speed", "nan"], "--speed"),
    "--controller pid": (["--controller", "pid"], "invalid choice"),
    "unknown flag": (["--bogus"], "unrecognized arguments"),
}


@pytest.mark.parametrize("case", list(BAD_ARGS))
def test_bad_argument_exits_2_before_simulating(tmp_path, capsys, monkeypatch, case):
    args, *expected = BAD_ARGS[case]
    monkeypatch.setattr(Simulation, "run", lambda *a, **k: pytest.fail("simulated bad input"))
    out = tmp_path / "o"
    _check_exit_2(capsys, ["run", "puma560_two_contacts", "--out", str(out), *args], *expected)
    assert not out.exists()


def test_bad_output_place_exits_2_before_simulating(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(Simulation, "run", lambda *a, **k: pytest.fail("simulated bad input"))
    afile = tmp_path / "afile"
    afile.write_text("x")
    foreign = tmp_path / "thesis"
    foreign.mkdir()
    (foreign / "chapter1.tex").write_text("precious")
    cases = {
        str(afile): "is not a folder",
        str(afile / "sub"): "is a file, not a folder",
        "/proc/wbc-test/out": "cannot write the outputs",
        str(foreign): "not outputs of a wbc run (chapter1.tex)",
        "/": "root folder",
        "a\0b": "null byte",
        str(tmp_path / ("z" * 300)): "File name too long",
    }
    for out, expected in cases.items():
        _check_exit_2(capsys, ["run", "puma560_two_contacts", "--out", out], "'--out'", expected)
    assert (foreign / "chapter1.tex").read_text() == "precious"
    assert afile.read_text() == "x"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "thesis"]  # no staging left


def test_default_output_stays_inside_the_root(tmp_path):
    assert cli.default_output("demo", tmp_path) == tmp_path / "demo"
    for name in ("../x", "/abs", "a/../../b", "", ".."):
        with pytest.raises(ConfigError, match="inside"):
            cli.default_output(name, tmp_path)


def test_unexpected_failure_is_a_short_message_and_exit_1(capsys, monkeypatch):
    def broken(names):
        raise TypeError("something internal")

    monkeypatch.setattr(cli, "_cmd_validate", broken)
    monkeypatch.delenv("WBC_DEBUG", raising=False)
    assert main(["validate", "puma560_two_contacts"]) == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert "unexpected TypeError: something internal" in err
    assert "WBC_DEBUG=1" in err


def test_help_returns_0(capsys):
    assert main(["--help"]) == 0
    assert "validate" in capsys.readouterr().out


def _run_short(out: Path, *extra: str) -> int:
    return main(["run", "puma560_two_contacts", "--duration", "0.1", "--out", str(out), *extra])


def _outputs(out: Path) -> tuple[dict, dict]:
    metrics = json.loads((out / "metrics.json").read_text())
    with np.load(out / "log.npz") as data:
        meta = json.loads(str(data["meta"]))
    return metrics, meta


@pytest.mark.slow
def test_a_run_replaces_the_folder_whole(tmp_path, capsys):
    out = tmp_path / "run"
    assert _run_short(out) == 0
    first, meta = _outputs(out)
    assert first["complete"]
    assert first["run_id"] == meta["run_id"]
    assert (out / "replay.html").is_file()
    assert _run_short(out, "--no-replay", "--seed", "7") == 0
    second, meta = _outputs(out)
    assert second["run_id"] == meta["run_id"] != first["run_id"]
    assert meta["seed"] == 7
    assert not (out / "replay.html").exists()  # nothing left of the first run
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]
    capsys.readouterr()


@pytest.mark.slow
def test_failure_while_writing_keeps_the_previous_run(tmp_path, capsys, monkeypatch):
    out = tmp_path / "run"
    assert _run_short(out, "--no-replay") == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def cut(*args, **kwargs):
        raise KeyboardInterrupt  # as a second Ctrl-C while the plots are drawn

    monkeypatch.setattr(outputs, "plot_noise", cut)
    assert _run_short(out, "--no-replay", "--seed", "9") == 130
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert "keeps what it held" in err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


@pytest.mark.parametrize(
    "error",
    [
        OverflowError("math range error"),
        FloatingPointError("overflow encountered"),
        np.linalg.LinAlgError("Singular matrix"),
        ValueError("array must not contain infs or NaNs"),
    ],
    ids=lambda e: type(e).__name__,
)
def test_an_arithmetic_failure_in_the_loop_aborts_with_partial_results(error):
    from wbc.scenario import build_scenario

    sc = build_scenario("puma560_two_contacts")
    solve = sc.controller.solve
    ticks = {"n": 0}

    def failing(problem):
        ticks["n"] += 1
        if ticks["n"] > 5:
            raise error
        return solve(problem)

    sc.controller.solve = failing
    log = Simulation(sc).run(0.1)
    assert log.n == 5
    assert log.meta["aborted"].startswith(f"{type(error).__name__} at t = 0.010 s")
    assert np.all(np.isfinite(log.tau))


@pytest.mark.slow
def test_an_aborted_run_exits_1_with_its_outputs(tmp_path, capsys, monkeypatch):
    real = Simulation.run

    def spiking(self, *args, **kwargs):
        measured = self.plant.measured_forces
        calls = {"n": 0}

        def spike():
            calls["n"] += 1
            if calls["n"] > 10:
                raise OverflowError("(34, 'Numerical result out of range')")
            return measured()

        self.plant.measured_forces = spike
        return real(self, *args, **kwargs)

    monkeypatch.setattr(Simulation, "run", spiking)
    out = tmp_path / "run"
    assert _run_short(out, "--no-replay") == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert "the run stopped early: OverflowError" in err
    metrics, meta = _outputs(out)
    assert metrics["aborted"].startswith("OverflowError")
    assert not metrics["complete"]
    assert meta["ticks_done"] == 10


def test_a_non_finite_torque_aborts_with_partial_results():
    import dataclasses

    from wbc.scenario import build_scenario

    sc = build_scenario("puma560_two_contacts")
    solve = sc.controller.solve
    ticks = {"n": 0}

    def nan_torque(problem):
        ticks["n"] += 1
        out = solve(problem)
        return dataclasses.replace(out, tau=out.tau * np.nan) if ticks["n"] > 3 else out

    sc.controller.solve = nan_torque
    log = Simulation(sc).run(0.1)
    assert log.n == 4  # the NaN tick is logged, the plant refuses to integrate it
    assert log.meta["aborted"].startswith("InvalidState at t = 0.008 s: torque must be finite")
    assert np.all(np.isfinite(log.tau[:3]))


def test_unusable_scenario_paths_exit_2(capsys):
    _check_exit_2(capsys, ["validate", "y" * 300], "File name too long")
    _check_exit_2(capsys, ["validate", "a\0b"], "unknown scenario")
    _check_exit_2(capsys, ["validate", "/nonexistent/x.yaml"], "scenario file not found")
    _check_exit_2(capsys, ["run"], "required")


def test_a_run_loads_no_module_it_does_not_use(tmp_path):
    """`wbc run` leaves out scipy.optimize (the QP's infeasibility check loads it on use)."""
    import subprocess
    import sys

    out = tmp_path / "run"
    code = (
        "import sys\n"
        "from wbc.cli import main\n"
        f"rc = main(['run', 'puma560_three_contacts_moving', '--controller', 'hqp', "
        f"'--duration', '0.02', '--no-replay', '--quiet', '--out', {str(out)!r}])\n"
        "assert rc == 0, rc\n"
        "loaded = [m for m in ('scipy.optimize', 'scipy.signal', 'matplotlib.pyplot', 'meshcat', "
        "'wbc.sweep', 'wbc.viz') if m in sys.modules]\n"
        "assert not loaded, loaded\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
    assert (out / "metrics.json").is_file()


def test_a_run_leaves_the_garbage_collector_as_it_found_it(tmp_path, capsys):
    import gc

    assert gc.isenabled()
    code = main(["run", "puma560_two_contacts", "--duration", "0.02", "--no-replay", "--quiet",
                 "--out", str(tmp_path / "run")])  # fmt: skip
    assert code == 0
    assert gc.isenabled()
    assert gc.get_freeze_count() == 0


def test_the_console_script_keeps_start_up_frozen_to_the_exit(tmp_path, monkeypatch):
    """Called as the whole process (argv None), a run leaves start-up's objects frozen."""
    import gc

    argv = ["wbc", "run", "puma560_two_contacts", "--duration", "0.02", "--no-replay", "--quiet",
            "--out", str(tmp_path / "run")]  # fmt: skip
    monkeypatch.setattr("sys.argv", argv)
    try:
        assert main() == 0
        assert gc.isenabled()
        assert gc.get_freeze_count() > 0
    finally:
        gc.unfreeze()
