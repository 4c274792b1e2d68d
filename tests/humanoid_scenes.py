"""Humanoid viewer scenes for the viewer tests: a robot.yaml pose, its surfaces, a made-up log.

The viewer only reads a log's arrays, so these tests build one by hand: the experiment's pose
with the base swaying ±3 cm sideways, each hand/forearm contact pressing with a square wave on
its surface normal (a force channel), each foot carrying its share of the weight with the CoP
following the sway (the truth) and the controller's plan 5 % off it.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from wbc import robots
from wbc.log import RunLog, center_of_pressure
from wbc.plant import Plane
from wbc.viz import build_scene


def surfaces(exp: dict) -> list[Plane]:
    """The plant planes of a robot.yaml experiment."""
    return [
        Plane(
            name=s["name"],
            point=s["point"],
            normal=s["normal"],
            size=tuple(s["size"]),
            bounded=bool(s.get("bounded", False)),
            stiffness=1e4,
        )
        for s in exp["surfaces"]
    ]


def humanoid_log(name: str, experiment: str, duration: float = 10.0, rate: float = 500.0):
    """(robot, RunLog, experiment) of a made-up run of ``experiment`` (module docstring)."""
    robot = robots.load(name)
    exp = robot.info.experiments[experiment]
    model, data = robot.model, robot.model.createData()
    geoms = {g["name"]: g for g in robot.info.contact_geometry}
    planes = {s["name"]: s for s in exp["surfaces"]}
    channels = tuple(c["geometry"] for c in exp["contacts"])
    supports = tuple(s["geometry"] for s in exp["supports"])
    n = round(duration * rate)
    log = RunLog.allocate(
        n, nq=robot.nq, nv=robot.nv, nu=robot.nu, channels=channels, motion_names=(),
        level_names=(), meta={"scenario": f"{name}_{experiment}", "robot": name},
        supports=supports,
    )  # fmt: skip
    q0 = robot.pose(exp["pose"])
    mass = sum(i.mass for i in model.inertias)
    t = np.arange(n) / rate
    log.t[:] = t
    for k in range(n):
        q = q0.copy()
        q[1] += 0.03 * np.sin(2 * np.pi * 0.25 * t[k])  # the base sways ±3 cm sideways
        log.q[k] = q
        pin.framesForwardKinematics(model, data, q)
        for c, contact in enumerate(exp["contacts"]):
            g, s = geoms[contact["geometry"]], planes[contact["surface"]]
            normal = np.asarray(s["normal"], float)
            T = data.oMf[robot.frame_id(g["frame"])]
            center = T.act(np.asarray(g.get("center", g.get("from")), float))
            log.contact_points[k, c] = center - g["radius"] * normal
            log.contact_normals[k, c] = normal
            square = -20.0 if (t[k] // 2.0) % 2 == 0 else -60.0
            log.f_desired[k, c] = square
            log.f_measured[k, c] = square * (1.0 - np.exp(-(t[k] % 2.0) / 0.1)) + 0.5
        origins, normals = [], []
        for i, s in enumerate(exp["supports"]):
            T = data.oMf[robot.frame_id(s["frame"])]
            share = 0.5 + 0.4 * np.sin(2 * np.pi * 0.25 * t[k]) * (1 if i == 0 else -1)
            wrench = np.zeros(6)
            wrench[2] = share * mass * 9.81
            wrench[3] = 0.02 * wrench[2]  # CoP 2 cm off the frame, along y … via M_x
            log.support_wrench[k, i] = wrench
            log.support_wrench_cmd[k, i] = 1.05 * wrench
            origins.append(T.translation)
            normals.append(T.rotation[:, 2])
        origins, normals = np.array(origins), np.array(normals)
        log.support_cop[k] = center_of_pressure(log.support_wrench[k], origins, normals)
        log.support_cop_cmd[k] = center_of_pressure(log.support_wrench_cmd[k], origins, normals)
    return robot, log, exp


def humanoid_scene(name: str, experiment: str, duration: float = 10.0):
    """(scene, log) of :func:`humanoid_log`, the experiment's surfaces drawn."""
    robot, log, exp = humanoid_log(name, experiment, duration)
    return build_scene(robot, log, surfaces=surfaces(exp)), log
