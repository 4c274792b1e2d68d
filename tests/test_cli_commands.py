"""The ``wbc`` command on good input and its error classes (tests/test_cli.py: bad input).

`list` and `validate` against what the bundled files say, the exit code of each class of failure,
the progress bar, the BLAS thread defaults set before numpy loads.
"""

from __future__ import annotations

import io
import os

import pytest

from wbc import cli, robots
from wbc.cli import main
from wbc.config import bundled_scenarios, load_scenario
from wbc.errors import RankDeficient, UnstableSimulation
from wbc.scenario import build_scenario


def test_list_names_every_robot_and_every_bundled_scenario(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "robots:"
    at = out.index("scenarios:")
    end = out.index("studies (wbc sweep):")
    listed_robots = [line.split()[0] for line in out[1:at]]
    listed_scenarios = [line.split()[0] for line in out[at + 1 : end]]
    assert listed_robots == list(robots.available())
    assert listed_scenarios == list(bundled_scenarios())
    assert "puma560_two_contacts" in listed_scenarios
    puma = next(line for line in out[1:at] if line.split()[0] == "puma560")
    assert puma.split()[1] == "fixed"


def test_validate_reports_what_each_file_holds(capsys):
    names = ["puma560_two_contacts", "puma560_three_contacts_static"]
    assert main(["validate", *names]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 2
    for name, line in zip(names, lines, strict=True):
        sc = build_scenario(load_scenario(name))
        rows = ", ".join(ch.contact.name for ch in sc.channels)
        assert line.startswith(f"ok: {name} — robot puma560, {len(sc.channels)} contact rows")
        assert f"({rows})" in line
        assert f"{sum(t.dim for t in sc.tasks)} motion rows" in line
        assert line.endswith(f"{sc.spec.duration:g} s")


def test_validate_stops_at_the_first_bad_file(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("schema_version: 1\nname: x\n")
    assert main(["validate", "puma560_two_contacts", str(bad), "puma560_two_contacts_ideal"]) == 2
    captured = capsys.readouterr()
    assert captured.out.count("ok: ") == 1
    assert str(bad) in captured.err
    assert "Traceback" not in captured.err


def test_a_library_error_while_building_is_bad_input(capsys, monkeypatch):
    import wbc.scenario

    def rank_lost(*args, **kwargs):
        raise RankDeficient("contact rows lost rank at the initial pose")

    monkeypatch.setattr(wbc.scenario, "build_scenario", rank_lost)
    assert main(["validate", "puma560_two_contacts"]) == 2
    err = capsys.readouterr().err
    assert "RankDeficient: contact rows lost rank" in err
    assert "puma560_two_contacts.yaml" in err  # the file is named


@pytest.mark.parametrize(
    ("error", "code", "message"),
    [
        (UnstableSimulation("the plant diverged"), 1, "error: UnstableSimulation: the plant"),
        (MemoryError(), 1, "error: out of memory"),
        (KeyboardInterrupt(), 130, "interrupted"),
    ],
    ids=["wbc-error", "memory", "keyboard-interrupt"],
)
def test_each_failure_class_has_its_exit_code(capsys, monkeypatch, error, code, message):
    def fail(names):
        raise error

    monkeypatch.setattr(cli, "_cmd_validate", fail)
    assert main(["validate", "puma560_two_contacts"]) == code
    err = capsys.readouterr().err
    assert message in err
    assert "Traceback" not in err


def test_wbc_debug_shows_the_traceback_of_an_unexpected_failure(monkeypatch):
    def broken(names):
        raise TypeError("something internal")

    monkeypatch.setattr(cli, "_cmd_validate", broken)
    monkeypatch.setenv("WBC_DEBUG", "1")
    with pytest.raises(TypeError, match="something internal"):
        main(["validate", "puma560_two_contacts"])


def test_a_missing_command_is_a_usage_error(capsys):
    assert main([]) == 2
    assert "see wbc --help" in capsys.readouterr().err


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_bar_draws_on_a_terminal_only(monkeypatch):
    tty = _Tty()
    monkeypatch.setattr("sys.stderr", tty)
    bar = cli._Progress(True)
    bar(5, 10)
    assert "[###############               ]  50.0 %" in tty.getvalue()
    assert bar.open
    bar.end()  # a run stopped before its last tick ends the line
    assert tty.getvalue().endswith("\n")
    assert not bar.open
    bar(10, 10)
    assert "100.0 %" in tty.getvalue()
    assert not bar.open
    plain = io.StringIO()
    monkeypatch.setattr("sys.stderr", plain)
    quiet = cli._Progress(True)  # not a terminal: nothing is drawn
    quiet(5, 10)
    quiet.end()
    assert plain.getvalue() == ""
    off = cli._Progress(False)
    assert not off.enabled


def test_blas_threads_default_to_one_unless_the_user_set_them(monkeypatch):
    from wbc._threads import THREAD_VARIABLES, default_to_one_thread

    for name in THREAD_VARIABLES:
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("OMP_NUM_THREADS", "3")
    default_to_one_thread()
    assert os.environ["OPENBLAS_NUM_THREADS"] == "1"
    assert os.environ["MKL_NUM_THREADS"] == "1"
    assert os.environ["OMP_NUM_THREADS"] == "3"
