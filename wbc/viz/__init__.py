"""Meshcat visualisation of wbc runs: live viewer and self-contained offline replay.

The viewer only reads: robot models, draw-only surface descriptions and run logs
(DESIGN: one-way data flow, robot model → … → log → viewer).
"""

from wbc.viz.replay import write_replay_html
from wbc.viz.scene import (
    CameraView,
    ChannelVisual,
    MotionTargetVisual,
    Scene,
    SurfaceKind,
    SurfaceVisual,
    build_scene,
    surface_visual,
    surface_visuals,
)
from wbc.viz.viewer import MeshcatViewer

__all__ = [
    "CameraView",
    "ChannelVisual",
    "MeshcatViewer",
    "MotionTargetVisual",
    "Scene",
    "SurfaceKind",
    "SurfaceVisual",
    "build_scene",
    "surface_visual",
    "surface_visuals",
    "write_replay_html",
]
