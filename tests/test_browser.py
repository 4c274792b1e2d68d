"""A real browser opens a replay.html offline and shows the robot, the surfaces and the arrows.

Headless Chromium (the distribution's package, ``apt-get install -y chromium``; nothing is
downloaded) renders the page through SwiftShader's WebGL, driven by the Chrome DevTools
Protocol over ``--remote-debugging-pipe`` (:mod:`wbc.viz.browser`, stdlib only). The test:

- waits for the WebGL canvas and a few rendered frames;
- checks that the page loaded nothing but itself (no network, no external file);
- queries the three.js scene tree for the robot, the surfaces and the force arrows, and checks an
  arrow tip against the log (p + f̂·scale·n);
- takes screenshots: the replay (kept under ``test-artifacts/``), then with the robot, the
  surfaces and the arrows hidden in turn and with the whole scene hidden (the empty scene); each
  group must change many pixels, and the screenshot must not be blank (pixel variance).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest
from test_viz import NORMALS, puma_scene

from wbc.viz import write_replay_html
from wbc.viz.browser import RENDERED, REPLAY_READY, HeadlessChromium, find_chromium
from wbc.viz.replay import replay_sample_indices

ARTIFACTS = Path(__file__).resolve().parents[1] / "test-artifacts"
WIDTH, HEIGHT = 1280, 800
SEEK_TIME = 0.5  # [s] replay time of the screenshots


SCENE_MESHES = """(() => {
  const out = {};
  function walk(node, path) {
    if (node.object.isMesh) {
      const group = path.slice(1, 3).join('/');
      out[group] = (out[group] || 0) + 1;
    }
    for (const [name, child] of Object.entries(node.children)) walk(child, path.concat([name]));
  }
  walk(viewer.scene_tree.find(['meshcat']), ['meshcat']);
  return out;
})()"""


def shoot(browser: HeadlessChromium, name: str) -> np.ndarray:
    path = browser.screenshot(ARTIFACTS / name)
    return matplotlib.image.imread(path)[..., :3]


def set_visible(browser: HeadlessChromium, path: list[str], visible: bool) -> None:
    js_path = json.dumps(path)
    browser.evaluate(
        f"viewer.scene_tree.find({js_path}).object.visible = {str(visible).lower()};"
        "viewer.set_dirty(); true"
    )


def changed_pixels(a: np.ndarray, b: np.ndarray) -> int:
    return int(np.count_nonzero(np.abs(a - b).max(axis=-1) > 0.06))


@pytest.fixture(scope="module")
def chromium() -> str:
    binary = find_chromium()
    if binary is None:
        message = "chromium not installed (apt-get install -y chromium)"
        if os.environ.get("WBC_REQUIRE_BROWSER"):  # CI sets it: a missing browser is a failure
            pytest.fail(message)
        pytest.skip(message)
    return binary


def test_replay_renders_robot_surfaces_and_arrows_offline(
    chromium: str, tmp_path_factory: pytest.TempPathFactory
) -> None:
    ARTIFACTS.mkdir(exist_ok=True)
    scene, log = puma_scene(1.0)
    page = write_replay_html(scene, tmp_path_factory.mktemp("replay") / "replay.html")
    browser = HeadlessChromium(chromium, width=WIDTH, height=HEIGHT)
    try:
        browser.open(page.as_uri())
        browser.wait_for(REPLAY_READY)
        browser.evaluate(f"viewer.animator.pause(); viewer.animator.seek({SEEK_TIME}); true")

        # the page is self-contained: it loaded only itself and inline data
        urls = browser.requested_urls()
        assert page.as_uri() in urls
        assert all(u.split(":", 1)[0] in ("file", "data", "blob", "about") for u in urls), urls

        # the scene tree holds the robot, both surfaces and the arrows of both channels
        meshes = browser.evaluate(SCENE_MESHES)
        print("meshes per group:", meshes)
        assert meshes["robot/visuals"] == len(scene.visual_model.geometryObjects)
        assert meshes["surfaces/table"] == 1
        assert meshes["surfaces/board"] == 1
        for ch in ("table", "board"):
            assert meshes[f"forces/{ch}"] == 4  # measured and desired: head and shaft each

        # the measured arrow's tip, animated by three.js, is at p + f̂·scale·n of the log
        k = round(SEEK_TIME * 30.0)
        i = int(replay_sample_indices(scene.t, 30.0)[k])
        for c, ch in enumerate(("table", "board")):
            tip = browser.evaluate(
                f"(() => {{ const o = viewer.scene_tree.find(['meshcat','forces','{ch}',"
                "'measured']).object; o.updateWorldMatrix(true, false);"
                "const v = o.getWorldPosition(new MeshCat.THREE.Vector3());"
                # three.js world is y-up; meshcat's scene root turns it z-up: our world frame
                # (and the scene is shifted so that the camera looks at its target: undo it)
                "return viewer.scene_tree.find(['meshcat']).object.worldToLocal(v).toArray();"
                " })()"
            )
            expected = (
                log.contact_points[i, c] + scene.force_scale * log.f_measured[i, c] * NORMALS[c]
            )
            np.testing.assert_allclose(tip, expected, atol=1e-4)

        full = shoot(browser, "replay_puma560_two_contacts.png")
        print(f"screenshot: {ARTIFACTS / 'replay_puma560_two_contacts.png'}")
        gray = full.mean(axis=-1)
        assert gray.var() > 2e-3, "screenshot is blank"
        assert len(np.unique((full * 255).astype(np.uint8).reshape(-1, 3), axis=0)) > 200

        # each group is on screen: hiding it changes many pixels
        for group, min_pixels in (
            (["meshcat", "robot"], 20_000),
            (["meshcat", "surfaces"], 20_000),
            (["meshcat", "forces"], 300),
        ):
            set_visible(browser, group, False)
            hidden = shoot(browser, f"replay_without_{group[-1]}.png")
            set_visible(browser, group, True)
            n = changed_pixels(full, hidden)
            print(f"hiding {'/'.join(group)} changes {n} pixels")
            assert n > min_pixels, f"{group[-1]} not visible"
        set_visible(browser, ["meshcat"], False)
        empty = shoot(browser, "replay_empty_scene.png")
        n = changed_pixels(full, empty)
        print(f"empty scene differs in {n} pixels")
        assert n > 50_000
    finally:
        browser.close()
    assert browser.proc.poll() is not None


LIVE_READY = """(() => {
  if (!window.viewer || !document.querySelector('canvas')) return false;
  const robot = viewer.scene_tree.children['meshcat'];
  return !!robot && !!robot.children['robot'] && !!robot.children['forces'];
})()"""


def test_live_viewer_page_shows_the_scene(chromium: str) -> None:
    """The live page (served by our meshcat server) receives the scene over its websocket."""
    from wbc.viz import MeshcatViewer

    ARTIFACTS.mkdir(exist_ok=True)
    scene, _ = puma_scene(0.5)
    browser = HeadlessChromium(chromium, width=WIDTH, height=HEIGHT)
    try:
        with MeshcatViewer(scene) as viewer:
            url = viewer.open(quiet=True)
            browser.open(url)
            browser.wait_for(LIVE_READY)
            viewer.show(scene.n_samples - 1)
            browser.evaluate(RENDERED)
            meshes = browser.evaluate(SCENE_MESHES)
            assert meshes["robot/visuals"] == len(scene.visual_model.geometryObjects)
            assert meshes["forces/table"] == 4
            shot = shoot(browser, "live_puma560_two_contacts.png")
            print(f"screenshot: {ARTIFACTS / 'live_puma560_two_contacts.png'}")
            assert shot.mean(axis=-1).var() > 2e-3
    finally:
        browser.close()


def test_screenshot_replay_for_docs(chromium: str, tmp_path: Path) -> None:
    """The docs helper: one call from a replay file to a PNG of the requested size."""
    from wbc.viz.browser import screenshot_replay

    scene, _ = puma_scene(0.4)
    page = write_replay_html(scene, tmp_path / "replay.html")
    png = screenshot_replay(page, tmp_path / "shot.png", at=0.2, width=640, height=400)
    image = matplotlib.image.imread(png)
    assert image.shape[:2] == (400, 640)
    assert image[..., :3].mean(axis=-1).var() > 2e-3
