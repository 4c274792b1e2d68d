"""A real browser opens a replay.html offline and shows the robot, the surfaces and the arrows.

Headless Chromium (the distribution's package, ``apt-get install -y chromium``; nothing is
downloaded) renders the page through SwiftShader's WebGL. The test drives it over the Chrome
DevTools Protocol on ``--remote-debugging-pipe`` (stdlib only), then:

- waits for the WebGL canvas and a few rendered frames;
- checks that the page loaded nothing but itself (no network, no external file);
- queries the three.js scene tree for the robot, the surfaces and the force arrows, and checks an
  arrow tip against the log (p + f̂·scale·n);
- takes screenshots: the replay (kept under ``test-artifacts/``), then with the robot, the
  surfaces and the arrows hidden in turn and with the whole scene hidden (the empty scene); each
  group must change many pixels, and the screenshot must not be blank (pixel variance).
"""

from __future__ import annotations

import base64
import contextlib
import json
import os
import select
import shutil
import signal
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

import matplotlib.image
import numpy as np
import pytest
from test_viz import NORMALS, puma_scene

from wbc.viz import write_replay_html
from wbc.viz.replay import replay_sample_indices

ARTIFACTS = Path(__file__).resolve().parents[1] / "test-artifacts"
WIDTH, HEIGHT = 1280, 800
SEEK_TIME = 0.5  # [s] replay time of the screenshots


def find_chromium() -> str | None:
    """The Chromium binary: $WBC_CHROMIUM, Debian's real binary, or chromium on PATH."""
    for candidate in (os.environ.get("WBC_CHROMIUM"), "/usr/lib/chromium/chromium"):
        if candidate and Path(candidate).is_file():
            return candidate
    return shutil.which("chromium") or shutil.which("chromium-browser")


class Browser:
    """Headless Chromium driven by CDP over ``--remote-debugging-pipe`` (fd 3 in, fd 4 out)."""

    def __init__(self, binary: str, timeout_s: float = 30.0) -> None:
        self.timeout_s = timeout_s
        self.profile = tempfile.TemporaryDirectory(prefix="wbc-chromium-")
        to_chrome_r, to_chrome_w = os.pipe()
        from_chrome_r, from_chrome_w = os.pipe()

        def child_fds() -> None:  # runs in the child between fork and exec
            a, b = os.dup(to_chrome_r), os.dup(from_chrome_w)  # out of the way of 3 and 4
            os.dup2(a, 3)  # dup2 leaves 3 and 4 inheritable
            os.dup2(b, 4)

        args = [
            binary,
            "--headless",
            "--no-sandbox",
            "--use-angle=swiftshader",
            "--enable-unsafe-swiftshader",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--disable-extensions",
            "--mute-audio",
            "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1",  # offline but localhost
            f"--user-data-dir={self.profile.name}",
            f"--window-size={WIDTH},{HEIGHT}",
            "--remote-debugging-pipe",
            "about:blank",
        ]
        self.proc = subprocess.Popen(
            args,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            preexec_fn=child_fds,
            close_fds=False,
            start_new_session=True,
        )
        os.close(to_chrome_r)
        os.close(from_chrome_w)
        self._w = to_chrome_w
        self._r = from_chrome_r
        self._buf = b""
        self._id = 0
        self.events: list[dict[str, Any]] = []
        self.session = ""

    def _message(self, deadline: float) -> dict[str, Any]:
        while b"\0" not in self._buf:
            remaining = deadline - time.monotonic()
            ready, _, _ = select.select([self._r], [], [], max(remaining, 0.0))
            if not ready:
                raise TimeoutError("chromium did not answer in time")
            chunk = os.read(self._r, 1 << 16)
            if not chunk:
                raise ConnectionError("chromium closed the debugging pipe")
            self._buf += chunk
        message, self._buf = self._buf.split(b"\0", 1)
        return json.loads(message)

    def call(self, method: str, *, session: bool = True, **params: Any) -> dict[str, Any]:
        self._id += 1
        request: dict[str, Any] = {"id": self._id, "method": method, "params": params}
        if session and self.session:
            request["sessionId"] = self.session
        os.write(self._w, json.dumps(request).encode() + b"\0")
        deadline = time.monotonic() + self.timeout_s
        while True:
            message = self._message(deadline)
            if message.get("id") == self._id:
                if "error" in message:
                    raise RuntimeError(f"{method}: {message['error']}")
                return message["result"]
            self.events.append(message)

    def open_page(self, url: str) -> None:
        target = self.call("Target.createTarget", session=False, url="about:blank")
        self.session = self.call(
            "Target.attachToTarget", session=False, targetId=target["targetId"], flatten=True
        )["sessionId"]
        for domain in ("Page", "Runtime", "Network"):
            self.call(f"{domain}.enable")
        self.call(
            "Emulation.setDeviceMetricsOverride",
            width=WIDTH,
            height=HEIGHT,
            deviceScaleFactor=1,
            mobile=False,
        )
        self.call("Page.navigate", url=url)

    def evaluate(self, expression: str) -> Any:
        result = self.call(
            "Runtime.evaluate", expression=expression, returnByValue=True, awaitPromise=True
        )
        if "exceptionDetails" in result:
            raise RuntimeError(f"page error: {result['exceptionDetails']}")
        return result["result"].get("value")

    def wait_for(self, expression: str, timeout_s: float = 30.0) -> None:
        deadline = time.monotonic() + timeout_s
        while not self.evaluate(expression):
            if time.monotonic() > deadline:
                raise TimeoutError(f"page never satisfied: {expression}")
            time.sleep(0.1)

    def screenshot(self, path: Path) -> np.ndarray:
        self.evaluate(RENDERED)  # a fresh frame is on the canvas
        data = self.call("Page.captureScreenshot", format="png")["data"]
        path.write_bytes(base64.b64decode(data))
        return matplotlib.image.imread(path)[..., :3]

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.call("Browser.close", session=False)
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(timeout=10)
        with contextlib.suppress(ProcessLookupError):  # helpers of our own session, if any
            os.killpg(self.proc.pid, signal.SIGKILL)
        os.close(self._w)
        os.close(self._r)
        self.profile.cleanup()


# a promise resolved after two animation frames: the renderer has drawn the current state
RENDERED = "new Promise(r => requestAnimationFrame(() => requestAnimationFrame(() => r(true))))"

WEBGL_READY = """(() => {
  const canvas = document.querySelector('#meshcat-pane canvas');
  if (!canvas || !window.wbcReplay || !window.viewer) return false;
  const gl = viewer.renderer.getContext();
  return !!gl && !gl.isContextLost() && viewer.renderer.info.render.frame > 3;
})()"""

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


def set_visible(browser: Browser, path: list[str], visible: bool) -> None:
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
        pytest.skip("chromium not installed (apt-get install -y chromium)")
    return binary


def test_replay_renders_robot_surfaces_and_arrows_offline(
    chromium: str, tmp_path_factory: pytest.TempPathFactory
) -> None:
    ARTIFACTS.mkdir(exist_ok=True)
    scene, log = puma_scene(1.0)
    page = write_replay_html(scene, tmp_path_factory.mktemp("replay") / "replay.html")
    browser = Browser(chromium)
    try:
        browser.open_page(page.as_uri())
        browser.wait_for(WEBGL_READY)
        browser.evaluate(f"viewer.animator.pause(); viewer.animator.seek({SEEK_TIME}); true")

        # the page is self-contained: it loaded only itself and inline data
        urls = [
            e["params"]["request"]["url"]
            for e in browser.events
            if e.get("method") == "Network.requestWillBeSent"
        ]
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
                "return viewer.scene.worldToLocal(v).toArray(); })()"
            )
            expected = (
                log.contact_points[i, c] + scene.force_scale * log.f_measured[i, c] * NORMALS[c]
            )
            np.testing.assert_allclose(tip, expected, atol=1e-4)

        full = browser.screenshot(ARTIFACTS / "replay_puma560_two_contacts.png")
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
            hidden = browser.screenshot(ARTIFACTS / f"replay_without_{group[-1]}.png")
            set_visible(browser, group, True)
            n = changed_pixels(full, hidden)
            print(f"hiding {'/'.join(group)} changes {n} pixels")
            assert n > min_pixels, f"{group[-1]} not visible"
        set_visible(browser, ["meshcat"], False)
        empty = browser.screenshot(ARTIFACTS / "replay_empty_scene.png")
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
    browser = Browser(chromium)
    try:
        with MeshcatViewer(scene) as viewer:
            url = viewer.open(quiet=True)
            browser.open_page(url)
            browser.wait_for(LIVE_READY)
            viewer.show(scene.n_samples - 1)
            browser.evaluate(RENDERED)
            meshes = browser.evaluate(SCENE_MESHES)
            assert meshes["robot/visuals"] == len(scene.visual_model.geometryObjects)
            assert meshes["forces/table"] == 4
            shot = browser.screenshot(ARTIFACTS / "live_puma560_two_contacts.png")
            print(f"screenshot: {ARTIFACTS / 'live_puma560_two_contacts.png'}")
            assert shot.mean(axis=-1).var() > 2e-3
    finally:
        browser.close()
