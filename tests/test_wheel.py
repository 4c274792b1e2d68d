"""A wheel built with `pip wheel .` carries robots/ and tasks/ and works from any directory."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


@pytest.mark.slow
def test_wheel_bundles_robots_and_tasks_and_runs_outside_the_checkout(tmp_path):
    dist = tmp_path / "dist"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "-w", str(dist), str(REPO)],
        check=True,
        capture_output=True,
    )
    (wheel,) = dist.glob("wbc-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert "wbc/_bundled/robots/puma560/puma560.urdf" in names
    assert "wbc/_bundled/robots/puma560/robot.yaml" in names
    assert "wbc/_bundled/tasks/puma560_two_contacts.yaml" in names
    assert "wbc/_bundled/tasks/studies/stiffness_mismatch.yaml" in names  # `wbc sweep` studies
    site = tmp_path / "site"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "--quiet",
            "--no-deps",
            "--target",
            str(site),
            str(wheel),
        ],
        check=True,
        capture_output=True,
    )
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    script = (
        "import wbc, wbc.robots, wbc.config; "
        f"assert wbc.__file__.startswith({str(site)!r}), wbc.__file__; "
        "r = wbc.robots.load('puma560'); "
        "print(r.nv, len(wbc.config.bundled_scenarios()), wbc.robots.robots_dir())"
    )
    env = {**os.environ, "PYTHONPATH": str(site)}
    out = subprocess.run(
        [sys.executable, "-c", script],
        cwd=elsewhere,
        env=env,
        check=True,
        capture_output=True,
        text=True,
    )
    nv, n_scenarios, robots_dir = out.stdout.split()
    assert nv == "6"
    assert int(n_scenarios) >= 6
    assert robots_dir.startswith(str(site))
    run = subprocess.run(
        [sys.executable, "-m", "wbc.cli", "validate", "puma560_two_contacts"],
        cwd=elsewhere,
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )
    assert run.returncode == 0, run.stderr
