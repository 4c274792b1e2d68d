"""wbc.outputs without the command line: the output folder's rules, signals, what a run writes."""

from __future__ import annotations

import json
import re
import signal

import numpy as np
import pytest

from wbc.errors import ConfigError
from wbc.log import RunLog
from wbc.outputs import OUTPUT_FILES, Interrupts, OutputFolder, write_outputs
from wbc.report import compute_metrics
from wbc.scenario import build_scenario
from wbc.simulation import Simulation


def _staged(folder: OutputFolder, files: dict[str, str]) -> None:
    assert folder.staging is not None
    for name, text in files.items():
        (folder.staging / name).write_text(text)


def test_a_new_target_is_created_on_commit_and_nothing_is_left_beside_it(tmp_path):
    target = tmp_path / "deep" / "run"
    folder = OutputFolder(target)
    staging = folder.staging
    assert staging is not None
    assert staging.parent == target.parent
    assert staging.name.startswith(".run.partial-")
    assert not target.exists()  # nothing appears before the commit
    _staged(folder, {"metrics.json": "{}"})
    assert folder.commit() == target
    assert (target / "metrics.json").read_text() == "{}"
    assert sorted(p.name for p in target.parent.iterdir()) == ["run"]
    with pytest.raises(ConfigError, match="already committed"):
        folder.commit()
    folder.discard()  # after a commit: nothing to do, the target stays
    assert target.is_dir()


def test_an_earlier_run_is_replaced_whole(tmp_path):
    target = tmp_path / "run"
    target.mkdir()
    for name in OUTPUT_FILES:
        (target / name).write_text("old")
    folder = OutputFolder(target)
    _staged(folder, {"metrics.json": "new", "log.npz": "new"})
    folder.commit()
    assert sorted(p.name for p in target.iterdir()) == ["log.npz", "metrics.json"]
    assert (target / "metrics.json").read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_discard_keeps_the_earlier_run(tmp_path):
    target = tmp_path / "run"
    target.mkdir()
    (target / "metrics.json").write_text("old")
    folder = OutputFolder(target)
    _staged(folder, {"metrics.json": "new"})
    folder.discard()
    assert folder.staging is None
    assert (target / "metrics.json").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_an_empty_folder_is_accepted(tmp_path):
    (tmp_path / "run").mkdir()
    folder = OutputFolder(tmp_path / "run")
    _staged(folder, {"log.npz": "x"})
    folder.commit()
    assert [p.name for p in (tmp_path / "run").iterdir()] == ["log.npz"]


def _file(path):
    path.write_text("a file")


def _foreign(path):
    path.mkdir()
    (path / "notes.txt").write_text("mine")


@pytest.mark.parametrize(
    ("make", "target", "message"),
    [
        (_file, "run", "exists and is not a folder"),
        (_foreign, "run", r"holds files that are not outputs of a wbc run \(notes.txt\)"),
        (_file, "run/deeper", "is a file, not a folder"),
    ],
    ids=["target-is-a-file", "foreign-files", "parent-is-a-file"],
)
def test_unusable_targets_are_refused_before_anything_is_written(tmp_path, make, target, message):
    make(tmp_path / "run")
    before = sorted(str(p) for p in tmp_path.rglob("*"))
    with pytest.raises(ConfigError, match=message) as exc:
        OutputFolder(tmp_path / target)
    assert exc.value.field == "--out"
    assert sorted(str(p) for p in tmp_path.rglob("*")) == before  # no staging folder left


def test_the_root_folder_is_refused():
    with pytest.raises(ConfigError, match="root folder"):
        OutputFolder("/")


def test_interrupts_exit_codes_and_the_writing_phase():
    interrupts = Interrupts()
    assert not interrupts.requested()
    assert (interrupts.exit_code, interrupts.name) == (130, "SIGINT")  # a KeyboardInterrupt
    interrupts._handle(signal.SIGTERM, None)  # the first signal only asks to stop
    assert interrupts.requested()
    assert (interrupts.exit_code, interrupts.name) == (143, "SIGTERM")
    writing = Interrupts()
    writing.writing = True  # while the outputs are written, a first signal already raises
    with pytest.raises(KeyboardInterrupt):
        writing._handle(signal.SIGINT, None)


@pytest.mark.slow
def test_write_outputs_writes_every_file_consistently(tmp_path):
    sc = build_scenario("puma560_two_contacts_ideal")
    log = Simulation(sc).run(0.2)
    written = write_outputs(sc, log, tmp_path / "out")
    assert set(written) == {"log", "metrics", "forces", "noise", "replay"}
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == sorted(OUTPUT_FILES)
    metrics = json.loads(written["metrics"].read_text())
    assert metrics == json.loads(json.dumps(compute_metrics(log)))
    back = RunLog.load(written["log"])
    np.testing.assert_array_equal(back.f_measured, log.f_measured)
    assert back.meta["run_id"] == metrics["run_id"]
    for kind in ("forces", "noise"):
        assert written[kind].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    html = written["replay"].read_text()
    assert html.startswith("<!DOCTYPE html>")
    assert html.rstrip().endswith("</html>")
    assert not re.search(r"<(?:script|link|img)[^>]*(?:src|href)=", html)  # self-contained
    # without a replay
    written = write_outputs(sc, log, tmp_path / "bare", replay=False)
    assert "replay" not in written
    assert not (tmp_path / "bare" / "replay.html").exists()


def test_the_log_axis_labels_are_matplotlibs_as_plain_text():
    """The labels of a log axis (decades and, within a decade, minor ticks) as Unicode text."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from wbc.plots import _plain, _plain_log_labels

    def labels(ylim: tuple[float, float], plain: bool) -> list[str]:
        fig = Figure()
        FigureCanvasAgg(fig)
        ax = fig.subplots()
        ax.semilogy([0.0, 1.0], [1e-3, 1e3])
        ax.set_ylim(*ylim)
        if plain:
            _plain_log_labels(ax.yaxis)
        fig.canvas.draw()
        return [t.get_text() for t in ax.yaxis.get_ticklabels(which="both") if t.get_text()]

    for ylim in ((1e-3, 1e3), (0.015, 0.06), (0.5, 20.0)):
        default, plain = labels(ylim, False), labels(ylim, True)
        assert plain == [_plain(t) for t in default], ylim
        assert not any("$" in t for t in plain)
    assert "10⁻²" in labels((1e-3, 1e3), True)
    assert "2×10⁻²" in labels((0.015, 0.06), True)
    assert _plain("") == ""


def test_the_noise_plot_draws_no_mathtext(tmp_path):
    """Its log axes label in plain text: matplotlib's mathtext parser is never built for it."""
    import subprocess
    import sys

    sc = build_scenario("puma560_two_contacts")
    Simulation(sc).run(0.2).save(tmp_path / "log.npz")
    code = (
        "import sys\n"
        "from matplotlib.mathtext import MathTextParser\n"
        "from wbc.log import RunLog\n"
        "from wbc.plots import plot_noise\n"
        f"log = RunLog.load({str(tmp_path / 'log.npz')!r})\n"
        f"plot_noise(log, {str(tmp_path / 'noise.png')!r})\n"
        "assert getattr(MathTextParser, '_parser', None) is None, 'mathtext was parsed'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
    assert (tmp_path / "noise.png").stat().st_size > 0
