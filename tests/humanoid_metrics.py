"""The humanoid scenarios' acceptance figures from a run's log, and the README table's rows.

Beside the force metrics of :func:`wbc.report.compute_metrics` (settling, overshoot, coupling),
the humanoid scenarios are judged on the supports and the balance:

- feet slide: the largest horizontal displacement of a support frame's origin from where it
  started [m];
- feet tilt: the largest angle between a support frame's z axis (the sole normal) and its start
  direction [rad];
- CoM error: the largest norm of the CoM task's error after the first 0.5 s [m];
- cone violation: the largest amount by which a planned support wrench leaves its
  contact-wrench cone (:meth:`wbc.supports.Support.local_rows`) [N or N·m], 0 inside.

Run as a script on the output directories of ``wbc run <name> --out DIR`` to print the README
"Humanoids" table:

    python tests/humanoid_metrics.py out/talos_hand_on_wall out/talos_hand_on_wall_ideal …
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin

from wbc import robots
from wbc.log import RunLog
from wbc.supports import Support

#: the first part of a run the CoM error skips: the supports settle on the compliant floor [s]
TRANSIENT_S = 0.5


def support_motion(log: RunLog) -> dict[str, dict[str, float]]:
    """Per support of the log (``meta["supports"]``): its largest slide [m] and tilt [rad]."""
    robot = robots.load(log.meta["robot"])
    model = robot.model
    data = model.createData()
    frames = [(s["name"], robot.frame_id(s["frame"])) for s in log.meta.get("supports", [])]
    start: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    out = {name: {"slide_m": 0.0, "tilt_rad": 0.0} for name, _ in frames}
    for k in range(log.n):
        pin.framesForwardKinematics(model, data, log.q[k])
        for name, fid in frames:
            T = data.oMf[fid]
            p, z = np.array(T.translation), np.array(T.rotation[:, 2])
            p0, z0 = start.setdefault(name, (p, z))
            slide = float(np.linalg.norm((p - p0)[:2]))
            tilt = math.acos(max(-1.0, min(1.0, float(z @ z0))))
            out[name]["slide_m"] = max(out[name]["slide_m"], slide)
            out[name]["tilt_rad"] = max(out[name]["tilt_rad"], tilt)
    return out


def com_error_max(log: RunLog, transient_s: float = TRANSIENT_S) -> float:
    """Largest norm of the CoM task's error after ``transient_s`` [m] (0 without a CoM task)."""
    cols = [i for i, name in enumerate(log.motion_names) if name.startswith("com/")]
    after = log.t >= transient_s
    if not cols or not after.any():
        return 0.0
    return float(np.linalg.norm(log.motion_error[np.ix_(after, cols)], axis=1).max())


def cone_violation(log: RunLog, supports: list[Support]) -> float:
    """Largest violation of the planned support wrenches' cones over the run (0: inside)."""
    if log.support_wrench_cmd is None or not supports:
        return 0.0
    robot = robots.load(log.meta["robot"])
    model = robot.model
    data = model.createData()
    index = {name: i for i, name in enumerate(log.support_names)}
    worst = 0.0
    for k in range(log.n):
        pin.framesForwardKinematics(model, data, log.q[k])
        for s in supports:
            w = log.support_wrench_cmd[k, index[s.name]]
            if not np.all(np.isfinite(w)):
                continue
            K, lo, hi, _ = s.local_rows()
            R = np.array(data.oMf[robot.frame_id(s.frame)].rotation)
            local = np.concatenate([R.T @ w[:3], R.T @ w[3:]]) if s.dim == 6 else R.T @ w[:3]
            y = K @ local
            worst = max(worst, float(np.max(lo - y)), float(np.max(y - hi)))
    return worst


def acceptance(log: RunLog, metrics: dict) -> dict:
    """The figures of the README table for one run (module docstring), units in the keys."""
    designed = log.meta.get("designed_settling_time_s") or {}
    steps = [
        (name, s)
        for name, ch in metrics["channels"].items()
        for s in ch["steps"]
        if name in designed
    ]
    ratios = [
        math.inf if s["settling_time_s"] is None else s["settling_time_s"] / designed[name]
        for name, s in steps
    ]
    feet = support_motion(log)
    settled = [r for r in ratios if math.isfinite(r)]
    return {
        "scenario": log.meta.get("scenario"),
        "duration_s": float(log.n * float(log.meta.get("dt", 0.002))),
        "steps": len(steps),
        "settling_ratio_max": max(ratios, default=None),
        "settled_ratio_max": max(settled, default=None),
        "unsettled": len(ratios) - len(settled),
        "settling_max_s": max(
            (math.inf if s["settling_time_s"] is None else s["settling_time_s"] for _, s in steps),
            default=None,
        ),
        "designed_s": sorted(set(designed.values())),
        "overshoot_max_percent": max(
            (abs(s["overshoot_percent"] or 0.0) for _, s in steps), default=0.0
        ),
        "coupling_max_percent": max(
            (ch["peak_coupling_percent_of_step"] for ch in metrics["channels"].values()),
            default=0.0,
        ),
        "com_error_max_m": com_error_max(log),
        "feet_slide_max_m": max((f["slide_m"] for f in feet.values()), default=0.0),
        "feet_tilt_max_rad": max((f["tilt_rad"] for f in feet.values()), default=0.0),
        "fell": bool(log.meta.get("aborted")),
    }


def table_row(a: dict) -> str:
    """One markdown row of :func:`acceptance`'s figures."""
    designed = "/".join(f"{d:g}" for d in a["designed_s"])
    settling = f"{a['settled_ratio_max']:.2f}× of {designed}"
    if a["unsettled"]:
        settling += f"; {a['unsettled']} of {a['steps']} steps not settled"
    return (
        f"| {a['scenario']} | {settling} | {a['overshoot_max_percent']:.1f} | "
        f"{a['coupling_max_percent']:.1f} | "
        f"{1e3 * a['com_error_max_m']:.2f} | {1e3 * a['feet_slide_max_m']:.3f} | "
        f"{a['feet_tilt_max_rad']:.4f} | {'yes' if a['fell'] else 'no'} |"
    )


HEADER = (
    "| scenario | slowest step (× designed t_s [s]) | overshoot max [%] | coupling max [% of step] "
    "| CoM error after 0.5 s [mm] | feet slide [mm] | feet tilt [rad] | fall |\n"
    "|---|---|---|---|---|---|---|---|"
)


def main(argv: list[str]) -> int:
    """Print the table of the run directories ``argv`` (each with log.npz and metrics.json)."""
    print(HEADER)
    for d in argv:
        log = RunLog.load(Path(d) / "log.npz")
        metrics = json.loads((Path(d) / "metrics.json").read_text())
        print(table_row(acceptance(log, metrics)))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
