r"""Fuzz of the two controllers on random PUMA560 states: robustness, torque limits, equivalence.

Each state has 1–3 contacts on random links (with duplicates, parallel normals, contacts on link 1
that the arm can hardly or not at all move), 0–2 motion tasks, singular elbows and wrists, states
near the joint limits, and commanded accelerations over four decades, so the torque limits bind
in a good share of the states. For every rank policy (damped, drop, remove_singular) it solves
with the analytic controller and the hierarchical QP (its default: closed form first, the exact
torque-box solver when a limit binds; and every level a QP with proxsuite, daqp and quadprog,
started from a generic feasible point), and counts:

- ``SolverError`` (any exception) per controller — the torque box is always feasible;
- the largest torque-limit violation [N·m] of the returned torques;
- where the analytic torque is within the limits (no inequality active): the largest relative
  difference ‖Γ_hqp − Γ_analytic‖ / max(1, ‖Γ_analytic‖), per policy and variant;
- where the limits bind, on every ``--reference-every``-th such state: the largest relative
  difference to the exact lexicographic optimum within the box (active-set enumeration over the
  3⁶ faces of the box, level by level);
- the median solve time per variant.

Run::

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/qp_fuzz.py --states 20000

"""

from __future__ import annotations

import argparse
import itertools
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
from numpy.typing import NDArray

from wbc.contacts import Contact
from wbc.controllers.analytic import AnalyticController, cholesky, resolve_priorities
from wbc.model import RobotModel
from wbc.problem import ControlProblem, build_problem, stack_contacts, stack_tasks
from wbc.qp import HierarchicalQPController
from wbc.rank import RankPolicy, RankSettings
from wbc.robots import load
from wbc.tasks import FrameOrientation, FramePosition, JointTask

Array = NDArray[np.float64]

POLICIES = (RankPolicy.DAMPED, RankPolicy.DROP, RankPolicy.REMOVE_SINGULAR)
LINKS = ("link1", "link2", "link3", "link4", "link5", "link6")


def puma() -> RobotModel:
    """The bundled PUMA560 (no meshes)."""
    return load("puma560", visuals=False)


def _unit(rng: np.random.Generator) -> list[float]:
    n = rng.normal(size=3)
    return (n / np.linalg.norm(n)).tolist()


def random_contacts(robot: RobotModel, rng: np.random.Generator) -> list[Contact]:
    """1–3 contacts, with duplicates, parallel normals and weak or immovable link-1 rows."""
    out: list[Contact] = []
    for i in range(int(rng.integers(1, 4))):
        kind = rng.random()
        name = f"c{i}"
        if out and kind < 0.12:  # exact duplicate of an earlier contact
            c = out[int(rng.integers(len(out)))]
            out.append(Contact(name, robot, c.frame, c.point, c.normal, 5000.0, priority=i))
            continue
        if out and kind < 0.24:  # parallel normal, other point on the same link
            c = out[int(rng.integers(len(out)))]
            p = (np.asarray(c.point) + rng.normal(scale=0.03, size=3)).tolist()
            out.append(Contact(name, robot, c.frame, p, c.normal, 5000.0, priority=i))
            continue
        if kind < 0.36:  # link 1: vertical normal (immovable) or slightly tilted (weak)
            tilt = 0.0 if rng.random() < 0.5 else 10 ** rng.uniform(-4, -1)
            n = np.array([tilt, 0.0, 1.0])
            n /= np.linalg.norm(n)
            p = [0.1, 0.05, 0.0]
            out.append(Contact(name, robot, "link1", p, n.tolist(), 5000.0, priority=i))
            continue
        link = LINKS[int(rng.integers(2, 6))]
        p = rng.uniform(-0.12, 0.12, 3).tolist()
        out.append(Contact(name, robot, link, p, _unit(rng), 5000.0, priority=i))
    return out


def random_tasks(robot: RobotModel, rng: np.random.Generator) -> list:
    """0–2 motion tasks (position rows, orientation, a joint)."""
    tasks: list = []
    for i in range(int(rng.integers(0, 3))):
        kind = int(rng.integers(3))
        if kind == 0:
            axes = "".join(a for a in "xyz" if rng.random() < 0.6) or "x"
            frame = ("link6", "link5", "wrist_center")[int(rng.integers(3))]
            tasks.append(FramePosition(f"pos{i}", robot, frame, axes=axes))
        elif kind == 1:
            tasks.append(FrameOrientation(f"ori{i}", robot, "link6"))
        else:
            tasks.append(JointTask(f"j{i}", robot, f"joint{int(rng.integers(1, 7))}"))
    return tasks


def random_state(robot: RobotModel, rng: np.random.Generator) -> tuple[Array, Array]:
    """A state (q, q̇): q within the limits, with singular wrists and elbows, near-limit joints."""
    lo, hi = robot.q_lower, robot.q_upper
    q = rng.uniform(lo, hi)
    if rng.random() < 0.2:
        q[4] = 10 ** rng.uniform(-8, -2) * rng.choice([-1.0, 1.0])  # wrist singular
    if rng.random() < 0.2:
        q[2] = np.pi / 2 + 10 ** rng.uniform(-8, -2)  # elbow stretched (the qstretch pose)
    if rng.random() < 0.15:
        j = int(rng.integers(6))
        q[j] = hi[j] - 10 ** rng.uniform(-4, -1) if rng.random() < 0.5 else lo[j] + 1e-3
    v = rng.normal(scale=0.5, size=robot.nv)
    return q, v


def random_problem(robot: RobotModel, rng: np.random.Generator) -> ControlProblem:
    """One fuzzed problem: state, contacts, tasks, f_c*, f̂_c, f_m* over four decades."""
    q, v = random_state(robot, rng)
    kin = robot.kinematics(q, v)
    contacts = random_contacts(robot, rng)
    tasks = random_tasks(robot, rng)
    for t in tasks:
        t.reset(kin)
    cs = stack_contacts(contacts, kin)
    ms = stack_tasks(tasks, kin, 0.0)
    scale = 10 ** rng.uniform(-1, 3)
    if ms.k:
        ms = replace(ms, f_star=scale * rng.normal(size=ms.k))
    f_star_c = scale * rng.normal(size=cs.m)
    f_hat = rng.normal(-10.0, 5.0, size=cs.m)
    return build_problem(kin, cs, ms, f_star_c, f_hat)


# ------------------------------------------------------------------------- exact reference
def box_levels(
    problem: ControlProblem, settings: RankSettings, tau_max: Array | None
) -> list[tuple[Array, Array]]:
    """The HQP's levels as least squares ``‖M Γ − r‖²`` in the torque Γ (fixed base).

    Contact and motion rows after the rank policy, ``J' A⁻¹ Γ = t' + J' A⁻¹ h``, then the effort
    ``‖L⁻¹(Γ − Γ_fix)‖²`` with A = L Lᵀ.
    """
    A = problem.kin.A
    cA = cholesky(A)
    pr = resolve_priorities(problem, cA, settings, settings, tau_max)
    Ainv = np.linalg.inv(A)
    L = np.linalg.cholesky(A)
    out = []
    for rows in (pr.contact, pr.motion):
        if rows.J.shape[0]:
            M = rows.J @ Ainv
            out.append((M, rows.target + M @ pr.h))
    Linv = np.linalg.inv(L)
    out.append((Linv, Linv @ (pr.h - pr.h_kept)))
    return out


def lexicographic_box(levels: Sequence[tuple[Array, Array]], lo: Array, hi: Array) -> Array:
    """Exact lexicographic least squares in a box, by enumerating the faces of the box.

    Level by level: over every face (each coordinate free, at its lower or at its upper bound)
    the minimiser on the face's affine hull, under the equalities that keep the higher levels'
    optimal values; the best feasible one is the level's optimum (an extreme point of the
    optimal set lies in the relative interior of a face and is the unique minimiser on its
    hull). The last level must be strictly convex (unique answer).
    """
    n = len(lo)
    E = np.zeros((0, n))
    e = np.zeros(0)
    eye = np.eye(n)
    best_x = np.zeros(n)
    tol = 1e-9 * max(1.0, float(np.abs(np.concatenate([lo, hi])).max()))
    for M, r in levels:
        best = np.inf
        for face in itertools.product((0, 1, 2), repeat=n):
            fixed = [i for i, f in enumerate(face) if f]
            vals = np.array([lo[i] if face[i] == 1 else hi[i] for i in fixed])
            Aeq = np.vstack([E, eye[fixed]])
            beq = np.concatenate([e, vals])
            if Aeq.shape[0]:
                U, S, Vt = np.linalg.svd(Aeq)
                rank = int(np.sum(1e-10 * max(1.0, S[0]) < S))
                xp = Vt[:rank].T @ ((U[:, :rank].T @ beq) / S[:rank])
                if np.linalg.norm(Aeq @ xp - beq) > 1e-8 * max(1.0, np.abs(beq).max()):
                    continue
                N = Vt[rank:].T
            else:
                xp, N = np.zeros(n), eye
            if N.shape[1]:
                y = np.linalg.lstsq(M @ N, r - M @ xp, rcond=None)[0]
                x = xp + N @ y
            else:
                x = xp
            if np.any(x < lo - tol) or np.any(x > hi + tol):
                continue
            f = float(np.sum((M @ x - r) ** 2))
            if f < best - 1e-12 * max(1.0, abs(best) if np.isfinite(best) else 1.0):
                best, best_x = f, x
        E = np.vstack([E, M])
        e = np.concatenate([e, M @ best_x])
    return best_x


def lexicographic_gap(levels: Sequence[tuple[Array, Array]], x: Array, ref: Array) -> float:
    """How much worse ``x`` is than ``ref`` at the first level where they differ.

    Level objectives are compared relative to max(1, f_ref); the first level whose values
    differ by more than 1e-12 decides: its relative excess is returned (≤ 0 when ``x`` is the
    better one there — the reference is then the suboptimal one; 0 when all levels tie).
    """
    for M, r in levels:
        f_x = float(np.sum((M @ x - r) ** 2))
        f_r = float(np.sum((M @ ref - r) ** 2))
        gap = (f_x - f_r) / max(1.0, f_r)
        if abs(gap) > 1e-12:
            return gap
    return 0.0


# ------------------------------------------------------------------------- the fuzz
@dataclass
class Tally:
    """Counts and maxima of one variant."""

    errors: int = 0
    solves: int = 0
    max_violation: float = 0.0
    max_rel_free: float = 0.0  # vs analytic where nothing binds
    compared: int = 0
    max_rel_ref: float = 0.0  # vs the exact reference where the box binds
    referenced: int = 0
    lex_worse: int = 0  # reference lexicographically better by > 1e-9 (relative) at a level
    max_lex_gap: float = 0.0
    clipped: int = 0
    failed_levels: int = 0
    times: list[float] | None = None


def _rel(a: Array, b: Array) -> float:
    return float(np.linalg.norm(a - b) / max(1.0, float(np.linalg.norm(b))))


def controllers(robot: RobotModel, policy: RankPolicy) -> dict[str, object]:
    """The variants compared for one rank policy."""
    rs = RankSettings(policy=policy)
    kw = dict(contact_rank=rs, motion_rank=rs)
    return {
        "analytic": AnalyticController(robot, **kw),
        "hqp": HierarchicalQPController(robot, **kw),
        "hqp_qp_proxqp": HierarchicalQPController(
            robot, backend="proxqp", closed_form=False, start_from_eq25=False, **kw
        ),
        "hqp_qp_daqp": HierarchicalQPController(
            robot, backend="daqp", closed_form=False, start_from_eq25=False, **kw
        ),
        "hqp_qp_quadprog": HierarchicalQPController(
            robot, backend="quadprog", closed_form=False, start_from_eq25=False, **kw
        ),
    }


def run(n_states: int, seed: int, reference_every: int, variants: Sequence[str] | None = None):
    """Fuzz ``n_states`` states; returns {(policy, variant): Tally}."""
    robot = puma()
    lim = np.asarray(robot.torque_limits, dtype=float)
    rng = np.random.default_rng(seed)
    ctrls = {p: controllers(robot, p) for p in POLICIES}
    if variants is not None:
        ctrls = {p: {k: c for k, c in cs.items() if k in variants} for p, cs in ctrls.items()}
    tallies = {(p, k): Tally(times=[]) for p in POLICIES for k in ctrls[p]}
    n_binding = 0
    for _ in range(n_states):
        problem = random_problem(robot, rng)
        for policy in POLICIES:
            ref = ctrls[policy]["analytic"].solve(problem) if "analytic" in ctrls[policy] else None
            free = ref is not None and bool(np.all(np.abs(ref.tau) <= lim))
            exact = None
            if ref is not None and not free and policy is RankPolicy.DAMPED:
                n_binding += 1
                if reference_every and n_binding % reference_every == 0:
                    levels = box_levels(problem, RankSettings(policy=policy), lim)
                    exact = lexicographic_box(levels, -lim, lim)
            for name, ctrl in ctrls[policy].items():
                t = tallies[(policy, name)]
                t.solves += 1
                t0 = time.perf_counter()
                try:
                    out = ctrl.solve(problem)
                except Exception:  # counted: the fuzz must see every failure
                    t.errors += 1
                    continue
                t.times.append(time.perf_counter() - t0)
                if name == "analytic":
                    continue
                t.max_violation = max(t.max_violation, float((np.abs(out.tau) - lim).max()))
                t.clipped += out.clipped > 0
                t.failed_levels += sum(lv.status.startswith("failed") for lv in out.levels)
                if free:
                    t.compared += 1
                    t.max_rel_free = max(t.max_rel_free, _rel(out.tau, ref.tau))
                if exact is not None:
                    t.referenced += 1
                    t.max_rel_ref = max(t.max_rel_ref, _rel(out.tau, exact))
                    gap = lexicographic_gap(levels, out.tau, exact)
                    t.max_lex_gap = max(t.max_lex_gap, gap)
                    t.lex_worse += gap > 1e-9
    return tallies


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--states", type=int, default=20000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--reference-every", type=int, default=25)
    ap.add_argument(
        "--variants",
        default="analytic,hqp,hqp_qp_proxqp,hqp_qp_daqp,hqp_qp_quadprog",
        help="comma-separated subset of the variants (analytic is the reference of 'free')",
    )
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    tallies = run(args.states, args.seed, args.reference_every, args.variants.split(","))
    print(f"{args.states} fuzzed PUMA560 states, torque limits {puma().torque_limits.tolist()}")
    head = (
        f"{'policy':<16}{'variant':<17}{'errors':>7}{'max viol [N·m]':>16}{'free cmp':>9}"
        f"{'max rel (free)':>15}{'ref cmp':>8}{'max rel (ref)':>14}{'lex worse':>10}"
        f"{'max lex gap':>12}{'clipped':>8}"
        f"{'failed lv':>10}{'median µs':>10}"
    )
    print(head)
    print("-" * len(head))
    for (policy, name), t in tallies.items():
        med = 1e6 * float(np.median(t.times)) if t.times else float("nan")
        print(
            f"{policy.value:<16}{name:<17}{t.errors:>7}{t.max_violation:>16.2e}{t.compared:>9}"
            f"{t.max_rel_free:>15.2e}{t.referenced:>8}{t.max_rel_ref:>14.2e}{t.lex_worse:>10}"
            f"{t.max_lex_gap:>12.1e}{t.clipped:>8}"
            f"{t.failed_levels:>10}{med:>10.0f}"
        )
    errors = sum(t.errors for t in tallies.values())
    worst = max(t.max_violation for t in tallies.values())
    print(f"total SolverError/exceptions: {errors}; max torque-limit violation: {worst:.2e} N·m")
    print(f"wall time {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
