"""Studies on real executors: the local process pool, Ray, an interrupt and a dying worker.

The variants are short (0.3 s of simulated time), so each study here takes seconds.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path
from typing import Any

import pytest

from wbc.cli import main
from wbc.sweep import read_table, run_study
from wbc.sweep.executors import LocalPool
from wbc.sweep.runner import Task
from wbc.sweep.store import RUN_FACTS

STUDY = """\
schema_version: 1
name: short
scenario: puma560_two_contacts
overrides: {duration: 0.3}
parameters:
  - {name: stiffness_ratio, field: plant.stiffness_scale, values: [1.0, 3.0]}
  - name: controller
    field: contacts.*.force_controller
    values: {AOB: {type: aob, t_s: 0.23, K_v: 100.0, q: [0.0, 0.0, 0.03]}, PI: {type: pi}}
seeds: {first: 1, count: SEEDS}
metrics: [peak_coupling_N, overshoot_max_percent, saturated_ticks]
success: {overshoot_max_percent: 50.0}
"""


def study(tmp_path: Path, seeds: int = 1) -> Path:
    path = tmp_path / "short.yaml"
    path.write_text(STUDY.replace("SEEDS", str(seeds)))
    return path


def results(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The rows without how they were computed (wall time, worker)."""
    return [{k: v for k, v in r.items() if k not in RUN_FACTS} for r in rows]


def test_the_local_pool_and_ray_give_the_same_table(tmp_path):
    ray = pytest.importorskip("ray")
    path = study(tmp_path)
    local = run_study(path, tmp_path / "local", workers=2, plots=False)
    assert local.counts == {"ok": 4}
    workers = {r["worker"] for r in local.rows}
    assert all(w.split(":")[1] != str(os.getpid()) for w in workers)  # not in this process
    on_ray = run_study(path, tmp_path / "ray", workers=2, engine="ray", plots=False)
    assert not ray.is_initialized()  # the single-node cluster it started is shut down
    assert results(on_ray.rows) == results(local.rows)
    assert results(read_table(on_ray.table)) == results(read_table(local.table))
    # the result columns are byte for byte the same file (the run facts are the last two)
    strip = [",".join(line.split(",")[:-2]) for line in local.table.read_text().splitlines()]
    assert strip == [",".join(x.split(",")[:-2]) for x in on_ray.table.read_text().splitlines()]


def test_an_interrupted_study_resumes_without_rerunning_finished_variants(tmp_path):
    path = study(tmp_path, seeds=3)  # 12 variants
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "wbc.cli", "sweep", str(path), "--workers", "1", "--out", str(out)]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    table = out / "results.csv"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if table.exists() and len(table.read_text().splitlines()) >= 1 + 3:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted by SIGINT" in err
    assert "run the same command again to resume" in err
    before = {r["key"]: r for r in read_table(table)}
    assert 3 <= len(before) < 12
    assert not list(out.glob("*.png"))  # no plots of a partial study

    again = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert again.returncode == 0, again.stderr
    assert f"resumed: {len(before)} of 12 variants were already done" in again.stdout
    assert f"12 variants (12 ok); {12 - len(before)} run now" in again.stdout
    after = read_table(table)
    assert [r["index"] for r in after] == list(range(12))
    for r in after:  # a finished variant keeps its row: same worker process, same wall time
        if r["key"] in before:
            assert r == before[r["key"]]
    old_workers = {r["worker"] for r in before.values()}
    new_rows = [r for r in after if r["key"] not in before]
    assert not {r["worker"] for r in new_rows} & old_workers  # the rest ran in the new pool
    assert (out / "success_map.png").exists()
    assert (out / "settling.png").exists() is False  # no settling metric collected


def crash_on_one(task: Task) -> dict[str, Any]:
    """A worker function that kills its process on variant 1 (a crash in native code)."""
    if task.index == 1:
        os._exit(11)
    return {"status": "ok", "reason": None, "worker": str(os.getpid())}


def test_a_dying_worker_costs_only_its_variant():
    pool = LocalPool(2, fn=crash_on_one)
    rows: dict[int, dict[str, Any]] = {}
    tasks = [Task(i, f"k{i}", {}, None, (), ()) for i in range(6)]
    try:
        pool.run(tasks, lambda task, row: rows.setdefault(task.index, row))
    finally:
        pool.close()
    assert sorted(rows) == list(range(6))
    assert rows[1]["status"] == "crashed"
    assert "worker process died" in rows[1]["reason"]
    assert all(rows[i]["status"] == "ok" for i in (0, 2, 3, 4, 5))


def test_the_command_line(tmp_path, capsys):
    path = study(tmp_path)
    assert main(["sweep", str(path), "--engine", "local", "--address", "auto"]) == 2
    assert "--address is for --engine ray" in capsys.readouterr().err
    assert main(["sweep", str(path), "--workers", "0"]) == 2
    assert "field '--workers': must be in [1, 4096], got 0" in capsys.readouterr().err
    bad = tmp_path / "bad.yaml"
    bad.write_text(
        textwrap.dedent(STUDY.replace("SEEDS", "1")).replace("values: [1.0", "valus: [1.0")
    )
    assert main(["sweep", str(bad)]) == 2
    err = capsys.readouterr().err
    assert f"{bad}:6, field 'parameters.0.valus': unknown key 'valus'" in err
    assert main(["sweep", "no_such_study"]) == 2
    known = "seeds, stiffness_mismatch, talos_wall_stiffness"
    assert f"unknown study 'no_such_study'; bundled studies: {known}" in capsys.readouterr().err
    assert main(["list"]) == 0
    assert "stiffness_mismatch" in capsys.readouterr().out
