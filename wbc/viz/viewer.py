"""Live Meshcat viewer: a meshcat server on localhost that shows a :class:`~wbc.viz.scene.Scene`.

The viewer only reads: the scene (robot model, surfaces, log arrays) or, while a run streams, the
samples passed to :meth:`MeshcatViewer.show_sample`. It never touches a controller or a plant.

Typical use::

    with MeshcatViewer(scene) as viewer:
        print(viewer.open())          # starts the server, draws the scene, returns the URL
        viewer.animate(speed=1.0)     # plays the log in real time (speed 0.5 = half speed)

:meth:`MeshcatViewer.close` terminates the server process (its own process group) and waits for
it, so no ``meshcat-server`` is left behind.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from types import TracebackType
from typing import Any

import meshcat
import numpy as np
import umsgpack
import zmq
from numpy.typing import NDArray

from wbc.errors import ConfigError, InvalidState, WbcError
from wbc.viz._draw import LIVE_LABEL_SIZE, SceneDrawer, draw_label
from wbc.viz.scene import Scene

# Runs in the server subprocess: meshcat's own ZMQ ↔ websocket bridge, bound to localhost only,
# on the ports we chose (meshcat's launcher cannot choose the web port).
_SERVER_CODE = """
import sys
from meshcat.servers.zmqserver import ZMQWebSocketBridge
bridge = ZMQWebSocketBridge(zmq_url=sys.argv[1], host="127.0.0.1", port=int(sys.argv[2]))
print("web_url=" + bridge.web_url, flush=True)
try:
    bridge.run()
except KeyboardInterrupt:
    pass
"""


def free_port() -> int:
    """A TCP port on 127.0.0.1 that is free right now (the OS picks it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class _ZmqWindow:
    """meshcat ``ViewerWindow`` replacement: a REQ socket with timeouts to our own server."""

    def __init__(self, zmq_url: str, timeout_s: float) -> None:
        self.context = zmq.Context()
        self.socket = self.context.socket(zmq.REQ)
        self.socket.setsockopt(zmq.LINGER, 0)
        self.socket.setsockopt(zmq.RCVTIMEO, int(1000 * timeout_s))
        self.socket.setsockopt(zmq.SNDTIMEO, int(1000 * timeout_s))
        self.socket.connect(zmq_url)
        self.timeout_s = timeout_s

    def send(self, command: Any) -> None:
        data = command.lower()
        try:
            self.socket.send_multipart(
                [data["type"].encode(), data["path"].encode(), umsgpack.packb(data)]
            )
            self.socket.recv()
        except zmq.Again:
            raise WbcError(
                f"meshcat server did not answer a '{data['type']}' within {self.timeout_s} s"
            ) from None

    def request(self, message: bytes) -> bytes:
        """Send a one-frame request (``url``, ``get_scene``) and return the answer."""
        try:
            self.socket.send(message)
            return bytes(self.socket.recv())
        except zmq.Again:
            raise WbcError(
                f"meshcat server did not answer {message!r} within {self.timeout_s} s"
            ) from None

    def close(self) -> None:
        """Close the socket and its context."""
        self.socket.close(linger=0)
        self.context.term()


class MeshcatViewer:
    """Live browser view of a :class:`Scene` through a meshcat server on localhost.

    Args:
        scene: what to draw.
        timeout_s: how long to wait for the server to start or to answer a command [s].
        label_period: period of the live per-contact text labels (channel, f̂_c, f_d) during
            :meth:`animate` [s] (:meth:`show` always rewrites them); None keeps the static
            channel-name labels.
    """

    def __init__(
        self, scene: Scene, *, timeout_s: float = 10.0, label_period: float | None = 0.25
    ) -> None:
        self.scene = scene
        self.drawer = SceneDrawer(scene)
        self.timeout_s = timeout_s
        self.label_period = label_period
        self._proc: subprocess.Popen[bytes] | None = None
        self._window: _ZmqWindow | None = None
        self._vis: meshcat.Visualizer | None = None
        self._url: str | None = None
        self._stderr: Any = None
        self._drain: threading.Thread | None = None

    # ----------------------------------------------------------------- lifecycle
    @property
    def url(self) -> str | None:
        """URL of the viewer page, ``http://127.0.0.1:<port>/static/``; None before :meth:`open`."""
        return self._url

    @property
    def server_pid(self) -> int | None:
        """Process id of the meshcat server, None when it is not running."""
        return None if self._proc is None else self._proc.pid

    def open(self, port: int | None = None, *, quiet: bool = False) -> str:
        """Start a meshcat server on 127.0.0.1, draw the scene at sample 0, return the URL.

        Args:
            port: web port of the viewer page; None picks a free one (the ZMQ port is always
                picked free).
            quiet: do not print the URL.

        Raises:
            ConfigError: the viewer is already open or the port is not in 1…65535.
            WbcError: the server did not start within ``timeout_s``.
        """
        if self._proc is not None:
            raise ConfigError(f"viewer already open at {self._url}")
        if port is not None and not 0 < port < 65536:
            raise ConfigError(f"port must be in 1…65535, got {port}")
        web_port = free_port() if port is None else port
        zmq_url = f"tcp://127.0.0.1:{free_port()}"
        self._stderr = tempfile.TemporaryFile()  # noqa: SIM115 - closed in close()
        self._proc = subprocess.Popen(
            [sys.executable, "-u", "-c", _SERVER_CODE, zmq_url, str(web_port)],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=self._stderr,
            start_new_session=True,
        )
        try:
            self._url = self._read_url(self._proc)
            self._window = _ZmqWindow(zmq_url, self.timeout_s)
            self._vis = meshcat.Visualizer(window=self._window)
            self.drawer.draw_static(self._vis)
            self.show(0)
        except BaseException:
            self.close()
            raise
        if not quiet:
            print(f"meshcat viewer: {self._url}", flush=True)
        return self._url

    def _read_url(self, proc: subprocess.Popen[bytes]) -> str:
        stdout = proc.stdout
        if stdout is None:  # pragma: no cover - Popen was given stdout=PIPE
            raise WbcError("meshcat server started without a stdout pipe")
        line: list[str] = []
        reader = threading.Thread(
            target=lambda: line.append(stdout.readline().decode(errors="replace").strip()),
            daemon=True,
        )
        reader.start()
        reader.join(self.timeout_s)
        if not line or not line[0].startswith("web_url="):
            err = ""
            if self._stderr is not None:
                self._stderr.seek(0)
                err = self._stderr.read().decode(errors="replace")[-2000:]
            raise WbcError(f"meshcat server did not start within {self.timeout_s} s:\n{err}")
        # keep the pipe drained so that the server can never block on a full stdout
        self._drain = threading.Thread(target=stdout.read, daemon=True)
        self._drain.start()
        return line[0].removeprefix("web_url=")

    def close(self) -> None:
        """Shut the server down and wait for it (idempotent); no process is left behind."""
        if self._window is not None:
            self._window.close()
            self._window = None
        self._vis = None
        proc, self._proc = self._proc, None
        if proc is not None:
            if proc.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(proc.pid, signal.SIGTERM)
                try:
                    proc.wait(timeout=5.0)
                except subprocess.TimeoutExpired:
                    with contextlib.suppress(ProcessLookupError):
                        os.killpg(proc.pid, signal.SIGKILL)
                    proc.wait(timeout=5.0)
            if proc.stdout is not None:
                proc.stdout.close()
        if self._drain is not None:
            self._drain.join(1.0)
            self._drain = None
        if self._stderr is not None:
            self._stderr.close()
            self._stderr = None

    def __enter__(self) -> MeshcatViewer:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def __del__(self) -> None:
        with contextlib.suppress(Exception):
            self.close()

    # ----------------------------------------------------------------- drawing
    def _require_open(self) -> meshcat.Visualizer:
        if self._vis is None:
            raise InvalidState("viewer is not open; call open() first")
        return self._vis

    def _send(self, transforms: Sequence[NDArray[np.float64]]) -> None:
        vis = self._require_open()
        for node, T in zip(self.drawer.nodes, transforms, strict=True):
            vis[node.path].set_transform(T)

    def show(self, i: int) -> None:
        """Show log sample ``i`` (0 ≤ i < N; negative counts from the end).

        Raises:
            InvalidState: the viewer is not open or ``i`` is out of range.
        """
        N = self.scene.n_samples
        if not -N <= i < N:
            raise InvalidState(f"sample {i} out of range; the log has {N} samples")
        self._send(self.drawer.frame(i))
        if self.label_period is not None:
            self._update_labels(i)

    def show_sample(
        self,
        q: NDArray[np.float64],
        f_measured: NDArray[np.float64],
        f_desired: NDArray[np.float64],
        contact_points: NDArray[np.float64],
        contact_normals: NDArray[np.float64],
        target_points: Sequence[NDArray[np.float64]] = (),
        supports: tuple[NDArray[np.float64], ...] | None = None,
    ) -> None:
        """Show one sample given as arrays (to stream a run while it is simulated).

        Args:
            q: (nq,) configuration.
            f_measured, f_desired: (m,) forces of the log's channels [N] (docs/design.md §1 sign).
            contact_points, contact_normals: (m, 3) world points [m] and unit normals [-].
            target_points: one (3,) world point [m] per scene target (default: sample 0's).
            supports: (wrench (S, 6), CoP (S, 3), planned wrench (S, 6), planned CoP (S, 3)) of
                the scene's supports (a log's ``support_*`` rows of the tick); None hides them.
        """
        scene = self.scene
        m = len(scene.log_channels)
        q = np.asarray(q, dtype=float)
        if q.shape != (scene.model.nq,):
            raise InvalidState(f"q has shape {q.shape}, expected ({scene.model.nq},)")
        arrays = [np.asarray(a, dtype=float) for a in (f_measured, f_desired)]
        points = [np.asarray(a, dtype=float) for a in (contact_points, contact_normals)]
        if any(a.shape != (m,) for a in arrays) or any(a.shape != (m, 3) for a in points):
            raise InvalidState(f"forces must have shape ({m},) and points/normals ({m}, 3)")
        targets = list(target_points) or [tg.points[0] for tg in scene.targets]
        if len(targets) != len(scene.targets):
            raise InvalidState(f"expected {len(scene.targets)} target points, got {len(targets)}")
        if supports is not None:
            S = len(scene.support_names)
            supports = tuple(np.asarray(a, dtype=float) for a in supports)
            widths = (6, 3, 6, 3)
            shapes = [a.shape for a in supports]
            if shapes != [(S, w) for w in widths]:
                raise InvalidState(
                    f"supports must be (wrench ({S}, 6), CoP ({S}, 3), planned ({S}, 6), ({S}, 3))"
                )
        (f_m, f_d), (p, n) = arrays, points
        self._send(self.drawer.frame_from(q, f_m, f_d, p, n, targets, supports))

    def server_scene_html(self) -> str:
        """The scene as the server holds it, as meshcat's own static HTML export.

        Useful to check what the server received (the page is self-contained, but use
        :func:`wbc.viz.write_replay_html` for replays: it also holds the animation and the panel).
        """
        self._require_open()
        if self._window is None:  # pragma: no cover - open() sets both
            raise InvalidState("viewer is not open; call open() first")
        return self._window.request(b"get_scene").decode()

    def _update_labels(self, i: int) -> None:
        vis = self._require_open()
        for label in self.drawer.labels:
            draw_label(vis, label.path, self.drawer.label_text(label, i), LIVE_LABEL_SIZE)

    def animate(
        self,
        speed: float = 1.0,
        *,
        fps: float = 30.0,
        t_start: float | None = None,
        t_end: float | None = None,
    ) -> None:
        """Play the log in the browser at ``speed`` × real time (blocks until the end).

        Args:
            speed: playback rate (1 = real time, 0.5 = half speed) [-], > 0.
            fps: frames sent per second of wall time [Hz], > 0.
            t_start, t_end: log time window [s]; default the whole log.
        """
        if not speed > 0.0 or not fps > 0.0:
            raise ConfigError(f"speed and fps must be > 0, got speed={speed}, fps={fps}")
        self._require_open()
        t = self.scene.t
        t0 = float(t[0]) if t_start is None else float(t_start)
        t1 = float(t[-1]) if t_end is None else float(t_end)
        wall0 = time.perf_counter()
        next_label = -np.inf
        while True:
            log_time = t0 + speed * (time.perf_counter() - wall0)
            i = min(int(np.searchsorted(t, min(log_time, t1), side="right")) - 1, len(t) - 1)
            i = max(i, 0)
            self._send(self.drawer.frame(i))
            if self.label_period is not None and log_time >= next_label:
                self._update_labels(i)
                next_label = log_time + self.label_period * speed
            if log_time >= t1:
                break
            frame_end = wall0 + (log_time - t0) / speed + 1.0 / fps
            time.sleep(max(0.0, frame_end - time.perf_counter()))
