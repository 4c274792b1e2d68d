"""Meshcat visualisation of wbc runs: live viewer and self-contained offline replay.

The viewer only reads: robot models, draw-only surface descriptions and run logs
(docs/design.md §2: one-way data flow, robot model → … → log → viewer)::

    from wbc.viz import MeshcatViewer, build_scene, write_replay_html

    scene = build_scene(robot, log, surfaces=plant.surfaces.values())  # plant surfaces or
    write_replay_html(scene, out_dir / "replay.html")                   # SurfaceVisual
    with MeshcatViewer(scene) as viewer:
        print(viewer.open())          # http://127.0.0.1:<free port>/static/
        viewer.animate(speed=1.0)     # real time; 0.5 = half speed

Force arrows show F = f_c·n, the force the robot exerts on the environment (docs/design.md §1),
from the contact point (a press points into the surface), length |f_c|·force_scale (default 2 cm/N):
measured solid, desired a wide translucent sleeve; both are drawn over everything.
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
