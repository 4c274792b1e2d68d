"""Headless Chromium renders a humanoid replay offline with the robot visible.

As ``tests/test_browser.py`` does for the PUMA: the page loads nothing but itself, the scene tree
holds every mesh of the robot, its surfaces, the hand/forearm force arrows and the feet's support
arrows and CoP discs; hiding the robot, the surfaces, the forces and the supports in turn changes
many pixels of the screenshot (kept under ``test-artifacts/``).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from humanoid_scenes import humanoid_scene
from test_browser import (  # the PUMA browser test's helpers
    ARTIFACTS,
    HEIGHT,
    SCENE_MESHES,
    WIDTH,
    changed_pixels,
    set_visible,
    shoot,
)

from wbc.viz import write_replay_html
from wbc.viz.browser import REPLAY_READY, HeadlessChromium, find_chromium


@pytest.fixture(scope="module")
def chromium() -> str:
    binary = find_chromium()
    if binary is None:
        message = "chromium not installed (apt-get install -y chromium)"
        if os.environ.get("WBC_REQUIRE_BROWSER"):  # CI sets it: a missing browser is a failure
            pytest.fail(message)
        pytest.skip(message)
    return binary


CASES = [("talos", "hand_on_wall"), ("g1", "hands_on_table")]


@pytest.mark.parametrize(("name", "experiment"), CASES, ids=[c[0] for c in CASES])
def test_humanoid_replay_renders_the_robot(
    name: str, experiment: str, chromium: str, tmp_path_factory: pytest.TempPathFactory
) -> None:
    ARTIFACTS.mkdir(exist_ok=True)
    scene, _ = humanoid_scene(name, experiment, duration=4.0)
    page = write_replay_html(scene, tmp_path_factory.mktemp("replay") / "replay.html")
    browser = HeadlessChromium(chromium, width=WIDTH, height=HEIGHT)
    try:
        browser.open(page.as_uri())
        browser.wait_for(REPLAY_READY)
        browser.evaluate("viewer.animator.pause(); viewer.animator.seek(3.0); true")
        urls = browser.requested_urls()
        assert all(u.split(":", 1)[0] in ("file", "data", "blob", "about") for u in urls), urls

        meshes = browser.evaluate(SCENE_MESHES)
        print("meshes per group:", meshes)
        assert meshes["robot/visuals"] == len(scene.visual_model.geometryObjects)
        for surface in scene.surfaces:
            assert meshes[f"surfaces/{surface.name}"] == 1
        for ch in scene.channels:
            assert meshes[f"forces/{ch.name}"] == 4
        for support in scene.support_names:
            assert meshes[f"supports/{support}"] == 6  # two discs, two arrows of two parts

        full = shoot(browser, f"replay_{name}_{experiment}.png")
        assert full.mean(axis=-1).var() > 1e-3, "screenshot is blank"
        for group, min_pixels in (
            (["meshcat", "robot"], 20_000),  # a white robot on a light floor: only its edges
            (["meshcat", "surfaces"], 20_000),
            (["meshcat", "forces"], 500),  # 60 N at t = 3 s: a thin 24 cm arrow
            (["meshcat", "supports"], 300),
        ):
            set_visible(browser, group, False)
            hidden = shoot(browser, f"replay_{name}_without_{group[-1]}.png")
            set_visible(browser, group, True)
            n = changed_pixels(full, hidden)
            print(f"{name}: hiding {'/'.join(group)} changes {n} pixels")
            assert n > min_pixels, f"{group[-1]} not visible"
    finally:
        browser.close()


def test_wbc_run_talos_hand_on_wall_replay_shows_the_robot(
    chromium: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``wbc run talos_hand_on_wall``: log with support wrenches and CoP, a replay with the robot.

    Skipped where the humanoid scenarios are not bundled (they come with the controller side).
    """
    from wbc import cli
    from wbc.config import resolve_scenario_path
    from wbc.errors import ConfigError
    from wbc.log import RunLog

    try:
        resolve_scenario_path("talos_hand_on_wall")
    except ConfigError:
        pytest.skip("talos_hand_on_wall is not bundled in this checkout")
    out = tmp_path / "out"
    code = cli.main(
        ["run", "talos_hand_on_wall", "--duration", "1.0", "--out", str(out), "--quiet"]
    )
    capsys.readouterr()
    assert code == 0
    log = RunLog.load(out / "log.npz")
    assert log.support_names == ("left_foot", "right_foot")
    mass_g = log.support_wrench[-1, :, 2].sum()
    assert 850.0 < mass_g < 950.0  # TALOS's weight (+ the hand's push has no vertical part)
    assert np.isfinite(log.support_cop[-1]).all()
    page = out / "replay.html"
    assert page.stat().st_size < 10e6
    ARTIFACTS.mkdir(exist_ok=True)
    browser = HeadlessChromium(chromium, width=WIDTH, height=HEIGHT)
    try:
        browser.open(page.resolve().as_uri())
        browser.wait_for(REPLAY_READY)
        browser.evaluate("viewer.animator.pause(); viewer.animator.seek(0.9); true")
        full = shoot(browser, "replay_wbc_run_talos_hand_on_wall.png")
        set_visible(browser, ["meshcat", "robot"], False)
        hidden = shoot(browser, "replay_wbc_run_talos_hand_on_wall_without_robot.png")
        assert changed_pixels(full, hidden) > 20_000
    finally:
        browser.close()


LIVE_READY = """(() => {
  if (!window.viewer || !document.querySelector('canvas')) return false;
  const root = viewer.scene_tree.children['meshcat'];
  return !!root && !!root.children['robot'] && !!root.children['supports'];
})()"""


def test_live_view_streams_a_humanoid_with_its_supports(chromium: str) -> None:
    """The live page gets the G1's meshes and the feet's support arrows over its websocket."""
    from wbc.viz import MeshcatViewer
    from wbc.viz.browser import RENDERED

    scene, log = humanoid_scene("g1", "hands_on_table", duration=0.5)
    browser = HeadlessChromium(chromium, width=WIDTH, height=HEIGHT)
    try:
        with MeshcatViewer(scene) as viewer:
            browser.open(viewer.open(quiet=True))
            browser.wait_for(LIVE_READY)
            k = scene.n_samples - 1
            viewer.show_sample(
                log.q[k], log.f_measured[k], log.f_desired[k], log.contact_points[k],
                log.contact_normals[k],
                supports=(log.support_wrench[k], log.support_cop[k], log.support_wrench_cmd[k],
                          log.support_cop_cmd[k]),
            )  # fmt: skip
            browser.evaluate(RENDERED)
            meshes = browser.evaluate(SCENE_MESHES)
            assert meshes["robot/visuals"] == len(scene.visual_model.geometryObjects)
            assert meshes["supports/left_foot"] == 6
            tip = browser.evaluate(
                "(() => { const o = viewer.scene_tree.find(['meshcat','supports','left_foot',"
                "'measured']).object; o.updateWorldMatrix(true, false);"
                "const v = o.getWorldPosition(new MeshCat.THREE.Vector3());"
                "return viewer.scene_tree.find(['meshcat']).object.worldToLocal(v).toArray();"
                " })()"
            )
            expected = (
                log.support_cop[k, 0] + scene.support_force_scale * log.support_wrench[k, 0, :3]
            )
            np.testing.assert_allclose(tip, expected, atol=1e-4)
            shot = shoot(browser, "live_g1_hands_on_table.png")
            assert shot.mean(axis=-1).var() > 1e-3
    finally:
        browser.close()
