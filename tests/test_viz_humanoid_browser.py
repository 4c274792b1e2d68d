"""Headless Chromium renders a humanoid replay offline with the robot visible.

As ``tests/test_browser.py`` does for the PUMA: the page loads nothing but itself, the scene tree
holds every mesh of the robot, its surfaces, the hand/forearm force arrows and the feet's support
arrows and CoP discs; hiding the robot, the surfaces, the forces and the supports in turn changes
many pixels of the screenshot (kept under ``test-artifacts/``).
"""

from __future__ import annotations

import os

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
