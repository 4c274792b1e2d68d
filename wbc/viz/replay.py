"""Offline replay: one self-contained HTML file that plays a whole run, with no server.

:func:`write_replay_html` draws the scene with the same code as the live viewer, but into a
recorder instead of a server; the recorded meshcat commands and a meshcat animation (one track per
moving node, resampled at ``fps``) are embedded in the page together with meshcat's viewer script
(``main.min.js`` from the meshcat package), so the file opens from disk with no network access.
A side panel shows, per contact channel, the measured and desired forces at the current time.
"""

from __future__ import annotations

import base64
import html
import json
import math
from pathlib import Path
from typing import Any

import meshcat
import numpy as np
import pinocchio as pin
import umsgpack
from numpy.typing import NDArray

from wbc.errors import ConfigError
from wbc.viz._draw import SUPPORT_COLOR, SceneDrawer, rgb_int
from wbc.viz.scene import Scene

_FLOAT32_EXT = 0x17  # meshcat's msgpack extension code for a Float32Array


class _RecordingWindow:
    """Stands in for meshcat's ``ViewerWindow``: keeps every command, packed, in order."""

    def __init__(self) -> None:
        self.packed: list[bytes] = []

    def send(self, command: Any) -> None:
        self.packed.append(umsgpack.packb(command.lower()))


class _SetAnimation:
    """meshcat ``set_animation`` command with tracks given as flat float32 ``times``/``values``.

    three.js accepts ``times``/``values`` arrays in place of a list of keys, which makes the tracks
    about four times smaller than meshcat's own ``Animation`` encoding.
    """

    def __init__(self, clips: list[dict[str, Any]], loop: bool) -> None:
        self.clips = clips
        self.loop = loop

    def lower(self) -> dict[str, Any]:
        return {
            "type": "set_animation",
            "path": "",
            "animations": self.clips,
            "options": {"play": True, "repetitions": math.inf if self.loop else 1},
        }


def _f32(a: NDArray[np.float64]) -> umsgpack.Ext:
    return umsgpack.Ext(_FLOAT32_EXT, np.ascontiguousarray(a, dtype="<f4").tobytes())


def _decompose(
    T: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Position (K, 3), quaternion xyzw (K, 4), scale (K, 3) of transforms T (K, 4, 4)."""
    position = T[:, :3, 3]
    M = T[:, :3, :3]
    scale = np.linalg.norm(M, axis=1)
    R = M / np.where(scale > 0.0, scale, 1.0)[:, None, :]
    quat = np.array([pin.Quaternion(r).coeffs() for r in R])  # x, y, z, w
    # keep consecutive quaternions in the same hemisphere (smooth interpolation)
    for k in range(1, len(quat)):
        if np.dot(quat[k], quat[k - 1]) < 0.0:
            quat[k] = -quat[k]
    return position, quat, scale


def replay_sample_indices(t: NDArray[np.float64], fps: float) -> NDArray[np.int_]:
    """Log samples shown by a replay at ``fps``: the last sample at or before t₀ + k/fps."""
    duration = float(t[-1] - t[0])
    K = math.floor(duration * fps + 1e-9) + 1
    times = t[0] + np.arange(K) / fps
    idx = np.searchsorted(t, times + 1e-12, side="right") - 1
    return np.clip(idx, 0, len(t) - 1)


def write_replay_html(
    scene: Scene, path: str | Path, *, fps: float = 30.0, loop: bool = True
) -> Path:
    """Write a self-contained replay of ``scene`` to ``path`` (an ``.html`` file).

    Args:
        scene: what to draw, with the whole log.
        path: output file; its directory must exist.
        fps: animation frame rate [Hz]; the log is resampled to it (a 10 s run at 30 fps is
            301 frames, about 1–2 MB of page beside meshcat's 0.85 MB viewer script; a humanoid
            adds its simplified meshes, :mod:`wbc.viz.meshes`: 10 s of TALOS 6.1 MB, of the
            G1 5.0 MB). Lower it to shrink a long run's page.
        loop: replay in a loop (True) or once.

    Returns:
        The path written.

    Raises:
        ConfigError: ``fps`` is not positive or the directory does not exist.
    """
    if not fps > 0.0:
        raise ConfigError(f"replay fps must be > 0 [Hz], got {fps}")
    path = Path(path)
    if not path.parent.is_dir():
        raise ConfigError(f"replay: directory {path.parent} does not exist")
    drawer = SceneDrawer(scene)
    window = _RecordingWindow()
    vis = meshcat.Visualizer(window=window)
    drawer.draw_static(vis)
    idx = replay_sample_indices(scene.t, fps)
    frames = np.array([drawer.frame(int(i)) for i in idx])  # (K, nodes, 4, 4)
    for node, T in zip(drawer.nodes, frames[0], strict=True):
        vis[node.path].set_transform(T)
    if len(idx) > 1:
        times = np.arange(len(idx), dtype=float)  # in frames; three.js divides by the clip's fps
        clips = []
        for j, node in enumerate(drawer.nodes):
            T = frames[:, j]
            if np.ptp(T, axis=0).max() < 1e-9:
                continue  # never moves: the initial transform is enough
            position, quat, scale = _decompose(T)
            tracks = [
                {"name": name, "type": kind, "times": _f32(times), "values": _f32(values)}
                for name, kind, values in (
                    (".position", "vector3", position),
                    (".quaternion", "quaternion", quat),
                    (".scale", "vector3", scale),
                )
                # a property that never changes keeps its initial value: no track
                if np.ptp(values, axis=0).max() > 1e-7
            ]
            if not tracks:
                continue
            clips.append(
                {
                    "path": f"/meshcat/{node.path}",
                    "clip": {"fps": float(fps), "name": "default", "tracks": tracks},
                }
            )
        window.send(_SetAnimation(clips, loop))
    panel = _panel_data(scene, idx, fps)
    path.write_text(_html(scene.title, window.packed, panel, [n.path for n in drawer.nodes]))
    return path


def _panel_data(scene: Scene, idx: NDArray[np.int_], fps: float) -> dict[str, Any]:
    channels = []
    for ch in scene.channels:
        c = scene.column(ch.name)
        channels.append(
            {
                "name": ch.name,
                "color": f"#{rgb_int(ch.color):06x}",
                "fm": [
                    None if not np.isfinite(v) else round(float(v), 2)
                    for v in scene.f_measured[idx, c]
                ],
                "fd": [
                    None if not np.isfinite(v) else round(float(v), 2)
                    for v in scene.f_desired[idx, c]
                ],
            }
        )
    for k, name in enumerate(scene.support_names):  # a foot: its normal force, true vs planned
        channels.append(
            {
                "name": f"{name} F_z",
                "color": f"#{SUPPORT_COLOR:06x}",
                "fm": [
                    None if not np.isfinite(v) else round(float(v), 1)
                    for v in scene.support_wrench[idx, k, 2]
                ],
                "fd": [
                    None if not np.isfinite(v) else round(float(v), 1)
                    for v in scene.support_wrench_cmd[idx, k, 2]
                ],
            }
        )
    legend = (
        f"arrow = force on the environment, {scene.legend_force:g} N ↔ "
        f"{100 * scene.legend_force * scene.force_scale:g} cm; solid measured, wide pale desired"
    )
    if scene.support_names:
        legend += (
            f"; green: support force on the robot from its CoP (disc), 100 N ↔ "
            f"{100 * 100 * scene.support_force_scale:g} cm, pale = planned"
        )
    return {
        "fps": float(fps),
        "t": [round(float(v), 4) for v in scene.t[idx]],
        "channels": channels,
        "legend": legend,
        "robot": scene.robot_name,
    }


def _viewer_script() -> str:
    script = (Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js").read_text()
    return script.replace("</script", "<\\/script")


_PAGE = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title} — wbc replay</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden;
  background: linear-gradient(#fbfbfb, #c9ced8); }}
#wbc-panel {{ position: absolute; left: 8px; top: 8px; padding: 6px 10px;
  background: rgba(255, 255, 255, 0.85); border-radius: 4px;
  font: 13px/1.35 monospace; color: #222; pointer-events: none; }}
#wbc-panel .sw {{ display: inline-block; width: 10px; height: 10px; margin-right: 6px; }}
#wbc-panel .legend {{ color: #555; font-size: 11px; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="wbc-panel"><b>{title}</b> <span id="wbc-time"></span><div id="wbc-rows"></div>
<div class="legend" id="wbc-legend"></div></div>
<script>
{script}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
var wbcCommands = {commands};
for (var i = 0; i < wbcCommands.length; i++) {{
  var bin = atob(wbcCommands[i]);
  var bytes = new Uint8Array(bin.length);
  for (var k = 0; k < bin.length; k++) bytes[k] = bin.charCodeAt(k);
  viewer.handle_command_bytearray(bytes);
}}
var wbcPanel = {panel};
window.wbcReplay = {{ready: true, nodes: {nodes}, frames: wbcPanel.t.length, panel: wbcPanel}};
(function () {{
  var rows = document.getElementById("wbc-rows");
  document.getElementById("wbc-legend").textContent = wbcPanel.legend;
  var cells = wbcPanel.channels.map(function (ch) {{
    var row = document.createElement("div");
    var sw = document.createElement("span");
    sw.className = "sw"; sw.style.background = ch.color;
    var txt = document.createElement("span");
    row.appendChild(sw); row.appendChild(txt); rows.appendChild(row);
    return txt;
  }});
  function fmt(v) {{ return v === null ? "   —  " : (v >= 0 ? "+" : "") + v.toFixed(1); }}
  function update() {{
    var actions = (viewer.animator && viewer.animator.actions) || [];
    var time = actions.reduce(function (acc, a) {{ return Math.max(acc, a.time); }}, 0);
    var k = Math.max(0, Math.min(wbcPanel.t.length - 1, Math.round(time * wbcPanel.fps)));
    document.getElementById("wbc-time").textContent = "t = " + wbcPanel.t[k].toFixed(2) + " s";
    wbcPanel.channels.forEach(function (ch, j) {{
      cells[j].textContent =
        ch.name + ": f\\u0302 " + fmt(ch.fm[k]) + " N, f_d " + fmt(ch.fd[k]) + " N";
    }});
    requestAnimationFrame(update);
  }}
  update();
}})();
</script>
</body>
</html>
"""


def _html(title: str, packed: list[bytes], panel: dict[str, Any], nodes: list[str]) -> str:
    commands = json.dumps([base64.b64encode(p).decode("ascii") for p in packed])
    return _PAGE.format(
        title=html.escape(title),
        script=_viewer_script(),
        commands=commands,
        panel=json.dumps(panel, ensure_ascii=True).replace("</", "<\\/"),
        nodes=json.dumps(nodes),
    )
