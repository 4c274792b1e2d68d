"""Interrupted runs: SIGINT / SIGTERM stop the loop after its tick and leave a readable partial run.

The subprocess tests send the signal to a real ``wbc run`` about 3 s into the simulation; the
in-process ones check the pieces: the stop request, Ctrl-C inside the loop, a second signal while
the outputs are written (the folder keeps its previous run).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from wbc import outputs
from wbc.cli import main
from wbc.outputs import Interrupts
from wbc.scenario import build_scenario
from wbc.simulation import INTERRUPTED, Simulation


def _meta(out: Path) -> tuple[dict, dict, int]:
    with np.load(out / "log.npz") as data:
        meta = json.loads(str(data["meta"]))
        n = len(data["t"])
    return json.loads((out / "metrics.json").read_text()), meta, n


def _interrupt_cli(tmp_path: Path, signum: int) -> tuple[subprocess.CompletedProcess, Path]:
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "wbc.cli",
            "run",
            "puma560_two_contacts",
            "--no-replay",
            *("--duration", "60"),  # the loop is still running when the signal comes
            *("--out", str(out)),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None
    started = proc.stdout.readline()  # "running ...": the loop starts now
    assert started.startswith("running puma560_two_contacts"), started
    time.sleep(3.0)
    proc.send_signal(signum)
    stdout, stderr = proc.communicate(timeout=120)
    return subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr), out


@pytest.mark.slow
@pytest.mark.parametrize(
    ("signum", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)], ids=["SIGINT", "SIGTERM"]
)
def test_signal_leaves_a_readable_partial_run(tmp_path, signum, code):
    proc, out = _interrupt_cli(tmp_path, signum)
    assert proc.returncode == code, proc.stderr
    assert "Traceback" not in proc.stderr
    assert f"interrupted by {signal.Signals(signum).name}" in proc.stderr
    metrics, meta, n = _meta(out)
    assert meta["aborted"] == INTERRUPTED
    assert metrics["aborted"] == INTERRUPTED
    assert not metrics["complete"]
    assert meta["interrupted_by"] == signal.Signals(signum).name
    assert 0 < n == meta["ticks_done"] < meta["ticks_planned"] == 30000
    assert metrics["run_id"] == meta["run_id"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # no staging folder left


def test_stop_request_ends_the_run_after_a_whole_tick():
    sc = build_scenario("puma560_two_contacts")
    ticks = []

    def on_tick(log, k):
        ticks.append(k)

    log = Simulation(sc).run(0.1, on_tick=on_tick, stop=lambda: len(ticks) >= 7)
    assert log.n == 7
    assert log.meta["aborted"] == INTERRUPTED
    assert log.meta["ticks_done"] == 7
    assert np.all(log.t == np.arange(7) * 0.002)
    assert np.all(np.isfinite(log.tau))


def test_keyboard_interrupt_inside_the_loop_returns_the_partial_log():
    sc = build_scenario("puma560_two_contacts")

    def ctrl_c(log, k):
        if k == 4:
            raise KeyboardInterrupt

    log = Simulation(sc).run(0.1, on_tick=ctrl_c)
    assert log.n == 5
    assert log.meta["aborted"] == INTERRUPTED


def test_first_signal_asks_to_stop_a_second_raises():
    with Interrupts() as interrupts:
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.01)
        assert interrupts.requested()
        assert interrupts.exit_code == 143
        with pytest.raises(KeyboardInterrupt):  # noqa: PT012 - the signal arrives in the sleep
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.01)
        assert interrupts.exit_code == 130
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


@pytest.mark.slow
def test_signal_while_writing_keeps_the_previous_run(tmp_path, capsys, monkeypatch):
    out = tmp_path / "run"
    argv = ["run", "puma560_two_contacts", "--duration", "0.1", "--no-replay", "--out", str(out)]
    assert main(argv) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    plot = outputs.plot_noise

    def interrupted_plot(*args, **kwargs):
        os.kill(os.getpid(), signal.SIGINT)  # arrives while the outputs are being written
        time.sleep(0.05)
        return plot(*args, **kwargs)

    monkeypatch.setattr(outputs, "plot_noise", interrupted_plot)
    assert main([*argv, "--seed", "5"]) == 130
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert "nothing written" in err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


@pytest.mark.slow
def test_signal_during_the_loop_writes_the_partial_run_in_process(tmp_path, capsys, monkeypatch):
    real = Simulation.run

    def signalled(self, *args, **kwargs):
        def on_tick(log, k):
            if k == 10:
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.01)

        return real(self, *args, **{**kwargs, "on_tick": on_tick})

    monkeypatch.setattr(Simulation, "run", signalled)
    out = tmp_path / "run"
    code = main(
        ["run", "puma560_two_contacts", "--duration", "1", "--no-replay", "--out", str(out)]
    )
    assert code == 130
    assert "Traceback" not in capsys.readouterr().err
    metrics, meta, n = _meta(out)
    assert n == 11
    assert meta["aborted"] == metrics["aborted"] == INTERRUPTED
