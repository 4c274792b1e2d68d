"""Floating-base analytic controller (support-consistent, Park & Khatib 2006) vs the HQP on TALOS.

Independent references: the textbook formulas with explicit pseudo-inverses (Λ_s, J̄_s, N_s, Φ*,
(S N_s)‾, J*, Λ*), pinocchio's RNEA for the equation of motion, the generic QP solver (no closed
form), and the contact-wrench cone rebuilt from four corner friction pyramids.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from wbc import kernels
from wbc.contacts import Contact
from wbc.controllers.analytic import AnalyticController, cholesky
from wbc.errors import ConfigError
from wbc.problem import build_problem, stack_contacts, stack_tasks
from wbc.qp import HierarchicalQPController
from wbc.robots import load
from wbc.supports import Support
from wbc.tasks import CoMTask, PostureTask


@pytest.fixture(scope="module")
def talos():
    return load("talos", visuals=False)


def _feet():
    return [Support("left", "left_sole_link"), Support("right", "right_sole_link")]


def _tasks(robot, q0):
    tasks = [CoMTask("com", robot).prioritise(0), PostureTask("posture", robot).prioritise(1)]
    kin0 = robot.kinematics(q0, np.zeros(robot.nv))
    for t in tasks:
        t.reset(kin0)
    return tasks


def _random_problem(robot, tasks, hand, q0, rng):
    q = q0.copy()
    q[19:] += rng.normal(scale=0.05, size=robot.nu - 12)  # the legs keep the feet flat
    v = np.zeros(robot.nv)
    v[6:] = rng.normal(scale=0.05, size=robot.nu)
    kin = robot.kinematics(q, v)
    ms = stack_tasks(tasks, kin, 0.0)
    ms = replace(ms, f_star=ms.f_star + rng.normal(scale=0.2, size=ms.k))
    cs = stack_contacts([hand], kin)
    f_hat = np.array([rng.uniform(-30.0, 0.0)])
    return build_problem(kin, cs, ms, np.array([rng.normal(scale=0.5)]), f_hat)


def _hand(robot):
    return Contact("hand", robot, "gripper_left_base_link", [0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 5e3)


def test_textbook_formulas_and_physics(talos):
    """Factored chain = explicit Sentis/Park formulas; RNEA closes; the levels are met."""
    robot = talos
    ctrl = AnalyticController(robot, supports=_feet())
    q0 = robot.pose("half_sitting")
    tasks, hand = _tasks(robot, q0), _hand(robot)
    rng = np.random.default_rng(3)
    for _ in range(10):
        problem = _random_problem(robot, tasks, hand, q0, rng)
        kin = problem.kin
        out = ctrl.solve(problem)
        T = ctrl.floating.terms(problem, cholesky(kin.A))
        A_inv = np.linalg.inv(kin.A)
        J_s = np.vstack([kin.frame_jacobian(robot.frame_id(s.frame)) for s in _feet()])
        # identities of the support elimination
        assert np.abs(J_s @ T.N_s).max() <= 1e-9
        np.testing.assert_allclose(A_inv @ T.N_s.T, T.N_s @ A_inv, atol=1e-9)
        w = np.linalg.eigvalsh(T.Phi_star)
        assert w.min() >= -1e-12 * w.max()
        assert int(np.sum(w > 1e-9 * w.max())) == robot.nu - 6  # two feet: 6 internal forces
        scale = max(1.0, np.abs(out.tau).max())
        assert np.abs(T.Gamma - out.tau).max() <= 1e-8 * scale
        # equation of motion with RNEA, rigid soles
        lhs = pin.rnea(robot.model, robot.model.createData(), kin.q, kin.v, out.qdd)
        rhs = robot.S.T @ out.tau - problem.J_c.T @ problem.f_hat
        for s in _feet():
            fid = robot.frame_id(s.frame)
            rhs = rhs + kin.frame_jacobian(fid).T @ out.support_wrenches[s.name]
            acc = kin.frame_jacobian(fid) @ out.qdd + kin.frame_drift(fid)
            assert np.abs(acc).max() <= 1e-9
        np.testing.assert_allclose(lhs, rhs, atol=1e-8 * np.abs(lhs).max())
        # contact row and CoM exactly; posture (lowest) only in the least-squares sense
        c = problem.contact
        assert abs(c.J @ out.qdd + c.drift - problem.f_star_c).max() <= 1e-9
        m = problem.motion
        e = m.J @ out.qdd + m.drift - m.f_star
        assert np.abs(e[:3]).max() <= 1e-9
        assert [r.deficient for r in out.ranks] == [False, False, False]


def test_strict_levels(talos):
    """CoM above posture: CoM met exactly, posture least squares; one level mixes them."""
    robot = talos
    q0 = robot.pose("half_sitting")
    hand = _hand(robot)
    rng = np.random.default_rng(5)
    tasks = _tasks(robot, q0)
    problem = _random_problem(robot, tasks, hand, q0, rng)
    out = AnalyticController(robot, supports=_feet()).solve(problem)
    m = problem.motion
    e = m.J @ out.qdd + m.drift - m.f_star
    assert np.abs(e[:3]).max() <= 1e-9
    assert np.abs(e[3:]).max() > 1e-3
    assert [lv.name for lv in out.levels] == ["contact", "motion[0]", "motion[1]"]
    # the same rows at one level: a weighted compromise, CoM no longer exact
    flat = replace(m, levels=np.zeros(m.k, dtype=np.int64))
    p2 = build_problem(problem.kin, problem.contact, flat, problem.f_star_c, problem.f_hat)
    out2 = AnalyticController(robot, supports=_feet()).solve(p2)
    e2 = flat.J @ out2.qdd + flat.drift - flat.f_star
    assert np.abs(e2[:3]).max() > 1e-6
    assert np.linalg.norm(e2) < np.linalg.norm(e)  # one least-squares level: smaller total
    with pytest.raises(ConfigError, match="level"):
        CoMTask("c", robot).prioritise(-1)
    with pytest.raises(ConfigError, match="weight"):
        CoMTask("c", robot).prioritise(0, 0.0)


def test_hqp_reproduces_analytic_on_1000_states(talos):
    """Two feet, a hand force row, CoM above posture: HQP = analytic to 1e-6 where nothing binds.

    Measured: 4e-14 on the closed-form states, the generic QP path within its tolerance.
    """
    robot = talos
    analytic = AnalyticController(robot, supports=_feet())
    hqp = HierarchicalQPController(robot, supports=_feet())
    generic = HierarchicalQPController(robot, supports=_feet(), closed_form=False)
    q0 = robot.pose("half_sitting")
    tasks, hand = _tasks(robot, q0), _hand(robot)
    rng = np.random.default_rng(11)
    worst = worst_generic = worst_f = 0.0
    free = 0
    for i in range(1000):
        problem = _random_problem(robot, tasks, hand, q0, rng)
        a = analytic.solve(problem)
        b = hqp.solve(problem)
        if not all(lv.status == "closed form" for lv in b.levels):
            continue  # an inequality binds: the QP's answer differs by design
        free += 1
        scale = max(1.0, np.abs(a.tau).max())
        worst = max(worst, np.abs(a.tau - b.tau).max() / scale)
        fa = np.concatenate([a.support_wrenches[s] for s in ("left", "right")])
        fb = np.concatenate([b.support_wrenches[s] for s in ("left", "right")])
        worst_f = max(worst_f, np.abs(fa - fb).max() / max(1.0, np.abs(fa).max()))
        if i % 50 == 0:  # every level solved as a QP by the back end
            c = generic.solve(problem)
            worst_generic = max(worst_generic, np.abs(a.tau - c.tau).max() / scale)
    assert free >= 750, free  # measured 832: elsewhere a CoP or yaw bound binds
    assert worst <= 1e-6, worst
    assert worst_f <= 1e-6, worst_f
    assert worst_generic <= 1e-6, worst_generic


def test_contact_wrench_cone_matches_four_corner_pyramids():
    """Every wrench of four corner pyramids is in the cone, and every cone face is reached."""
    X, Y, mu = 0.1, 0.05, 0.7
    sup = Support("foot", "sole", half_size=(X, Y), friction=mu)
    K, lo, hi, names = sup.local_rows()
    assert K.shape == (17, 6)
    assert len(names) == 17
    generators = []
    for px in (X, -X):
        for py in (Y, -Y):
            p = np.array([px, py, 0.0])
            for f in ([mu, 0, 1], [-mu, 0, 1], [0, mu, 1], [0, -mu, 1]):
                f = np.array(f, dtype=float)
                generators.append(np.concatenate([f, np.cross(p, f)]))
    G = np.array(generators)
    rng = np.random.default_rng(0)
    for _ in range(2000):
        w = rng.exponential(size=len(G)) @ G
        y = K @ w
        assert np.all(y >= lo - 1e-12)
        assert np.all(y <= hi + 1e-12)
    # each face (rows 1…) is tight on some generator: the cone is not larger than needed
    Y_g = G @ K[1:].T
    assert np.all(Y_g <= 1e-12)
    assert np.all(np.abs(Y_g).min(axis=0) <= 1e-12)
    # a pure yaw moment with no normal force is outside
    assert np.any(K @ np.array([0, 0, 0, 0, 0, 1.0]) > 0)


def test_support_pose_feedback(talos):
    """A tilted and shifted sole is driven back: J_s q̈ + J̇_s q̇ = K_p e − K_d J_s q̇."""
    robot = talos
    q0 = robot.pose("half_sitting")
    kin = robot.kinematics(q0, np.zeros(robot.nv))
    s = Support("left", "left_sole_link", kp=100.0)
    fid = robot.frame_id(s.frame)
    p, R = s.reference(kin, fid)
    ref = (p + np.array([0.0, 0.0, 0.01]), R @ pin.exp3(np.array([0.02, 0.0, 0.0])))
    target, e = s.acceleration_target(kin, fid, ref)
    np.testing.assert_allclose(e[:3], [0.0, 0.0, 0.01], atol=1e-12)
    np.testing.assert_allclose(e[3:], R @ np.array([0.02, 0.0, 0.0]), atol=1e-9)
    np.testing.assert_allclose(target, 100.0 * e - kin.frame_drift(fid), atol=1e-9)


def test_point_support_and_bad_supports(talos):
    robot = talos
    sup = [*_feet(), Support("hand", "gripper_left_base_link", kind="point", normal=(0, 0, 1))]
    q0 = robot.pose("half_sitting")
    tasks = _tasks(robot, q0)
    kin = robot.kinematics(q0, np.zeros(robot.nv))
    problem = build_problem(
        kin, stack_contacts([], kin), stack_tasks(tasks, kin, 0.0), np.zeros(0), np.zeros(0)
    )
    a = AnalyticController(robot, supports=sup).solve(problem)
    b = HierarchicalQPController(robot, supports=sup, torque_limits=False).solve(problem)
    assert a.support_wrenches["hand"].shape == (3,)
    if all(lv.status == "closed form" for lv in b.levels):
        np.testing.assert_allclose(a.tau, b.tau, atol=1e-6 * np.abs(a.tau).max())
    with pytest.raises(ConfigError, match="kind"):
        Support("x", "f", kind="line2")
    with pytest.raises(ConfigError, match="max_normal_force"):
        Support("x", "f", min_normal_force=10.0, max_normal_force=5.0)


def test_weights_inside_a_level_and_three_levels(talos):
    """CoM | torso (weight 10) + posture (weight 1) | nothing: HQP = analytic, weights matter."""
    from wbc.tasks import FrameOrientation

    robot = talos
    q0 = robot.pose("half_sitting")
    hand = _hand(robot)
    kin0 = robot.kinematics(q0, np.zeros(robot.nv))

    def tasks(w_torso):
        ts = [
            CoMTask("com", robot).prioritise(0),
            FrameOrientation("torso", robot, "torso_2_link").prioritise(1, w_torso),
            PostureTask("posture", robot).prioritise(1, 1.0),
        ]
        for t in ts:
            t.reset(kin0)
        return ts

    analytic = AnalyticController(robot, supports=_feet())
    hqp = HierarchicalQPController(robot, supports=_feet(), torque_limits=False)
    rng = np.random.default_rng(21)
    heavy, light = tasks(100.0), tasks(0.01)
    checked = 0
    for _ in range(30):
        state = rng.bit_generator.state
        p_heavy = _random_problem(robot, heavy, hand, q0, rng)
        rng.bit_generator.state = state
        p_light = _random_problem(robot, light, hand, q0, rng)
        a = analytic.solve(p_heavy)
        b = hqp.solve(p_heavy)
        if all(lv.status == "closed form" for lv in b.levels):
            checked += 1
            np.testing.assert_allclose(a.tau, b.tau, atol=1e-6 * max(1.0, np.abs(a.tau).max()))
        assert [lv.name for lv in a.levels] == ["contact", "motion[0]", "motion[1]"]
        # the torso's share of the level-1 compromise grows with its weight
        e_heavy = p_heavy.motion.J @ a.qdd + p_heavy.motion.drift - p_heavy.motion.f_star
        a_light = analytic.solve(p_light)
        e_light = p_light.motion.J @ a_light.qdd + p_light.motion.drift - p_light.motion.f_star
        assert np.linalg.norm(e_heavy[3:6]) < np.linalg.norm(e_light[3:6])
        assert np.abs(e_heavy[:3]).max() <= 1e-9  # CoM above both, exact either way
    assert checked >= 10  # measured 18 of 30: elsewhere a cone binds


@pytest.mark.skipif(not kernels.compiled(), reason="numba kernels switched off")
@pytest.mark.parametrize("levels", ["one", "prioritised", "weighted", "point"])
def test_compiled_chain_equals_numpy_path(talos, levels):
    """The compiled chain and the numpy path: same torques, accelerations, wrenches (1e-10).

    Both controllers, 60 random states each: one motion level, CoM above posture, a weighted
    level of three tasks, and a point support on the right hand; the rank reports, the level
    statuses and the closed-form decision of the HQP (box and cones) agree as well.
    """
    from wbc.tasks import FrameOrientation

    robot = talos
    q0 = robot.pose("half_sitting")
    kin0 = robot.kinematics(q0, np.zeros(robot.nv))
    supports = _feet()
    if levels == "one":
        tasks = [CoMTask("com", robot), PostureTask("posture", robot)]
    elif levels == "prioritised":
        tasks = _tasks(robot, q0)
    else:
        tasks = [
            CoMTask("com", robot).prioritise(0),
            FrameOrientation("torso", robot, "torso_2_link").prioritise(1, 10.0),
            PostureTask("posture", robot).prioritise(1, 0.5),
        ]
    if levels == "point":
        hand = Support("hand", "gripper_right_base_link", kind="point", normal=(0, 0, 1))
        supports = [*supports, hand]
    for t in tasks:
        t.reset(kin0)
    fast = (
        AnalyticController(robot, supports=supports, compiled=True),
        HierarchicalQPController(robot, supports=supports),
    )
    ref = (
        AnalyticController(robot, supports=supports, compiled=False),
        HierarchicalQPController(robot, supports=supports),
    )
    rng = np.random.default_rng(31)
    hand = _hand(robot)
    compiled_ticks = 0
    for _ in range(60):
        problem = _random_problem(robot, tasks, hand, q0, rng)
        for a_ctrl, b_ctrl in zip(fast, ref, strict=True):
            a = a_ctrl.solve(problem)
            kernels.set_compiled(False)
            try:
                b = b_ctrl.solve(problem)
            finally:
                kernels.set_compiled(True)
            compiled_ticks += type(a).__name__ == "ChainOutput"
            scale = max(1.0, np.abs(b.tau).max())
            assert np.abs(a.tau - b.tau).max() <= 1e-10 * scale
            assert np.abs(a.qdd - b.qdd).max() <= 1e-10 * max(1.0, np.abs(b.qdd).max())
            fa = np.concatenate([a.support_wrenches[s.name] for s in supports])
            fb = np.concatenate([b.support_wrenches[s.name] for s in supports])
            assert np.abs(fa - fb).max() <= 1e-10 * max(1.0, np.abs(fb).max())
            for ra, rb in zip(a.ranks, b.ranks, strict=True):
                assert (ra.level, ra.n_rows, ra.rank, ra.available, ra.deficient) == (
                    rb.level, rb.n_rows, rb.rank, rb.available, rb.deficient
                )  # fmt: skip
                assert ra.sigma_min == pytest.approx(rb.sigma_min, rel=1e-9)
            assert [lv.name for lv in a.levels] == [lv.name for lv in b.levels]
            assert [lv.status for lv in a.levels] == [lv.status for lv in b.levels]
            for la, lb in zip(a.levels, b.levels, strict=True):
                assert la.residual == pytest.approx(lb.residual, rel=1e-8, abs=1e-10)
            assert a.rows_controlled == b.rows_controlled
    assert compiled_ticks >= 60, compiled_ticks  # at least every analytic tick


def test_compiled_chain_leaves_rank_policies_to_the_numpy_path(talos):
    """A level that needs its rank policy: the kernel declines, the controller applies it."""
    from wbc.controllers.floating import compiled_chain

    robot = talos
    q0 = robot.pose("half_sitting")
    tasks = [CoMTask("com", robot), PostureTask("posture", robot)]
    kin = robot.kinematics(q0, np.zeros(robot.nv))
    for t in tasks:
        t.reset(kin)
    hand = _hand(robot)
    twice = Contact("hand2", robot, "gripper_left_base_link", [0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 5e3)
    cs = stack_contacts([hand, twice], kin)  # two identical rows: rank 1
    problem = build_problem(kin, cs, stack_tasks(tasks, kin, 0.0), np.zeros(2), np.full(2, -5.0))
    ctrl = AnalyticController(robot, supports=_feet(), compiled=True)
    fl = ctrl.floating
    J_s, c_s, _ = fl.support_set.rows(kin)
    args = (problem, J_s, c_s, fl.contact_rank, fl.motion_rank, fl.support_set)
    assert compiled_chain(*args) is None
    out = ctrl.solve(problem)
    assert out.ranks[0].deficient
    assert out.ranks[0].rank == 1
    ref = AnalyticController(robot, supports=_feet(), compiled=False).solve(problem)
    np.testing.assert_allclose(out.tau, ref.tau, rtol=0, atol=1e-12)
    # the same rows, one of them only: the kernel solves it
    cs1 = stack_contacts([hand], kin)
    p1 = build_problem(kin, cs1, stack_tasks(tasks, kin, 0.0), np.zeros(1), np.full(1, -5.0))
    assert compiled_chain(p1, *args[1:]) is not None
