"""Headless Chromium for screenshots of replays (docs, tests), driven with the stdlib only.

Chromium is the distribution's package (``apt-get install -y chromium``); nothing is downloaded.
It renders WebGL through SwiftShader (``--use-angle=swiftshader --enable-unsafe-swiftshader``)
and is driven by the Chrome DevTools Protocol over ``--remote-debugging-pipe`` (fd 3 in, fd 4 out,
NUL-terminated JSON), so no websocket client or extra Python package is needed. Name resolution is
switched off except for 127.0.0.1, so a page that needs the network fails instead of fetching.

    from wbc.viz.browser import screenshot_replay
    screenshot_replay("out/run/replay.html", "docs/puma560_two_contacts_replay.png", at=3.0)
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
from types import TracebackType
from typing import Any

from wbc.errors import ConfigError, WbcError

#: resolves after two animation frames: the renderer has drawn the current state
RENDERED = "new Promise(r => requestAnimationFrame(() => requestAnimationFrame(() => r(true))))"

#: true once a replay page has its WebGL canvas, its scene and a few rendered frames
REPLAY_READY = """(() => {
  const canvas = document.querySelector('#meshcat-pane canvas');
  if (!canvas || !window.wbcReplay || !window.viewer) return false;
  const gl = viewer.renderer.getContext();
  return !!gl && !gl.isContextLost() && viewer.renderer.info.render.frame > 3;
})()"""


def find_chromium() -> str | None:
    """The Chromium binary: ``$WBC_CHROMIUM``, Debian's real binary, or chromium on PATH."""
    for candidate in (os.environ.get("WBC_CHROMIUM"), "/usr/lib/chromium/chromium"):
        if candidate and Path(candidate).is_file():
            return candidate
    return shutil.which("chromium") or shutil.which("chromium-browser")


class HeadlessChromium:
    """One headless Chromium process with one page, driven over the DevTools pipe.

    Args:
        binary: Chromium executable; None → :func:`find_chromium`.
        width, height: viewport [px].
        timeout_s: longest wait for one protocol answer [s].

    Raises:
        ConfigError: no Chromium is installed.
    """

    def __init__(
        self,
        binary: str | None = None,
        *,
        width: int = 1280,
        height: int = 800,
        timeout_s: float = 30.0,
    ) -> None:
        binary = binary or find_chromium()
        if binary is None:
            raise ConfigError(
                "no chromium found: install it (apt-get install -y chromium) or set WBC_CHROMIUM"
            )
        self.width, self.height, self.timeout_s = width, height, timeout_s
        self.events: list[dict[str, Any]] = []
        self.session = ""
        self._buf = b""
        self._id = 0
        self._profile = tempfile.TemporaryDirectory(prefix="wbc-chromium-")
        to_chrome_r, to_chrome_w = os.pipe()
        from_chrome_r, from_chrome_w = os.pipe()

        def child_fds() -> None:  # in the child, between fork and exec
            a, b = os.dup(to_chrome_r), os.dup(from_chrome_w)  # out of the way of 3 and 4
            os.dup2(a, 3)  # dup2 makes 3 and 4 inheritable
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
            "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1",
            f"--user-data-dir={self._profile.name}",
            f"--window-size={width},{height}",
            "--remote-debugging-pipe",
            "about:blank",
        ]
        self.proc = subprocess.Popen(
            args,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            preexec_fn=child_fds,  # only dup2: safe between fork and exec
            close_fds=False,
            start_new_session=True,
        )
        os.close(to_chrome_r)
        os.close(from_chrome_w)
        self._w, self._r = to_chrome_w, from_chrome_r

    # ----------------------------------------------------------------- protocol
    def _message(self, deadline: float) -> dict[str, Any]:
        while b"\0" not in self._buf:
            ready, _, _ = select.select([self._r], [], [], max(deadline - time.monotonic(), 0.0))
            if not ready:
                raise WbcError(f"chromium did not answer within {self.timeout_s} s")
            chunk = os.read(self._r, 1 << 16)
            if not chunk:
                raise WbcError("chromium closed its debugging pipe (did it crash?)")
            self._buf += chunk
        message, self._buf = self._buf.split(b"\0", 1)
        return dict(json.loads(message))

    def call(self, method: str, *, browser: bool = False, **params: Any) -> dict[str, Any]:
        """Send one DevTools command (to the page, or to the browser) and return its result.

        Events that arrive meanwhile are kept in :attr:`events`.
        """
        self._id += 1
        request: dict[str, Any] = {"id": self._id, "method": method, "params": params}
        if self.session and not browser:
            request["sessionId"] = self.session
        os.write(self._w, json.dumps(request).encode() + b"\0")
        deadline = time.monotonic() + self.timeout_s
        while True:
            message = self._message(deadline)
            if message.get("id") == self._id:
                if "error" in message:
                    raise WbcError(f"chromium: {method} failed: {message['error']}")
                return dict(message["result"])
            self.events.append(message)

    def open(self, url: str) -> None:
        """Open ``url`` in a fresh page with the viewport size (network events recorded)."""
        target = self.call("Target.createTarget", browser=True, url="about:blank")
        self.session = self.call(
            "Target.attachToTarget", browser=True, targetId=target["targetId"], flatten=True
        )["sessionId"]
        for domain in ("Page", "Runtime", "Network"):
            self.call(f"{domain}.enable")
        self.call(
            "Emulation.setDeviceMetricsOverride",
            width=self.width,
            height=self.height,
            deviceScaleFactor=1,
            mobile=False,
        )
        self.call("Page.navigate", url=url)

    def evaluate(self, expression: str) -> Any:
        """Value of a JavaScript expression in the page (promises are awaited)."""
        result = self.call(
            "Runtime.evaluate", expression=expression, returnByValue=True, awaitPromise=True
        )
        if "exceptionDetails" in result:
            details = result["exceptionDetails"]
            text = details.get("exception", {}).get("description", details.get("text"))
            raise WbcError(f"page error: {text}")
        return result["result"].get("value")

    def wait_for(self, expression: str, timeout_s: float = 30.0) -> None:
        """Poll ``expression`` every 0.1 s until it is truthy."""
        deadline = time.monotonic() + timeout_s
        while not self.evaluate(expression):
            if time.monotonic() > deadline:
                raise WbcError(f"page never satisfied {expression!r} within {timeout_s} s")
            time.sleep(0.1)

    def requested_urls(self) -> list[str]:
        """Every URL the page requested so far."""
        return [
            e["params"]["request"]["url"]
            for e in self.events
            if e.get("method") == "Network.requestWillBeSent"
        ]

    def screenshot(self, path: str | Path) -> Path:
        """Write a PNG of the viewport after a fresh frame has been drawn."""
        self.evaluate(RENDERED)
        data = self.call("Page.captureScreenshot", format="png")["data"]
        path = Path(path)
        path.write_bytes(base64.b64decode(data))
        return path

    # ----------------------------------------------------------------- lifecycle
    def close(self) -> None:
        """Close the browser and wait for it; kill its process group if it does not quit."""
        if self.proc.poll() is None:
            with contextlib.suppress(WbcError, OSError):
                self.call("Browser.close", browser=True)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(timeout=10)
        with contextlib.suppress(ProcessLookupError):  # helpers left in its own session
            os.killpg(self.proc.pid, signal.SIGKILL)
        for fd in (self._w, self._r):
            with contextlib.suppress(OSError):
                os.close(fd)
        self._profile.cleanup()

    def __enter__(self) -> HeadlessChromium:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def screenshot_replay(
    html: str | Path,
    png: str | Path,
    *,
    at: float | None = None,
    width: int = 1280,
    height: int = 800,
    binary: str | None = None,
) -> Path:
    """Screenshot of a replay written by :func:`wbc.viz.write_replay_html`.

    Args:
        html: the replay file.
        png: output PNG.
        at: replay time [s] to show (the animation is paused there); None → the first frame.
        width, height: viewport [px].
        binary: Chromium executable; None → :func:`find_chromium`.

    Returns:
        The PNG path.
    """
    with HeadlessChromium(binary, width=width, height=height) as browser:
        browser.open(Path(html).resolve().as_uri())
        browser.wait_for(REPLAY_READY)
        seek = 0.0 if at is None else float(at)
        browser.evaluate(f"viewer.animator.pause(); viewer.animator.seek({seek}); true")
        return browser.screenshot(png)
