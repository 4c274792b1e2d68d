"""Hierarchical QP controller (wbc.qp) against independent references.

References: the analytic controller of eq. (25) (docs/design.md §7.1: the lexicographic optimum
*is* eq. 25), pinocchio's ABA for the equation of motion, hand-solved small QPs, and least-squares
optimality conditions. After every solve the torque, the equation of motion and each level's
claimed residual are recomputed here, independently of the solver.
"""

from __future__ import annotations

from dataclasses import fields, replace

import numpy as np
import pinocchio as pin
import pytest

from wbc import kernels
from wbc.contacts import Contact
from wbc.controllers.analytic import AnalyticController
from wbc.errors import QPInfeasible
from wbc.problem import build_problem, stack_contacts, stack_tasks
from wbc.qp import (
    Equality,
    ForceRateBounds,
    HierarchicalQPController,
    HierarchicalSolver,
    Inequality,
    Layout,
    Level,
    Objective,
    make_backend,
)
from wbc.rank import RankPolicy, RankSettings
from wbc.tasks import FrameOrientation, FramePosition, JointTask
from wbc.testing import (
    line_and_plane_contacts,
    random_state,
    spatial_arm,
    three_contacts_two_links,
    two_contacts_one_link,
)

BACKENDS = ("proxqp", "daqp", "quadprog")
# damping effectively off: equivalence with eq. (25) is exact only without damping
NO_DAMPING = RankSettings(tolerance=1e-7, threshold=1e-6, damping_max=1e-6)


@pytest.fixture(scope="module")
def arm():
    return spatial_arm()


def _scenario(robot, name):
    """(contacts, tasks) of a bundled contact set; tasks leave the effort level some freedom."""
    if name == "two_contacts_one_link":
        return two_contacts_one_link(robot), [FramePosition("wrist", robot, "link6", axes="x")]
    if name == "three_contacts_two_links":
        return three_contacts_two_links(robot), [
            FramePosition("wrist", robot, "link6", axes="x"),
            JointTask("j4", robot, "joint4"),
        ]
    return line_and_plane_contacts(robot), [JointTask("j1", robot, "joint1")]


def _problem(robot, contacts, tasks, rng, *, q=None, v=None, f_m_scale=1.0, v_scale=1.0):
    """A problem at a random (or given) state with random f_c*, f_m*, f̂_c."""
    if q is None:
        q, v = random_state(robot, rng, v_scale=v_scale)
    kin = robot.kinematics(q, v)
    for t in tasks:
        t.reset(kin)
    cs = stack_contacts(contacts, kin)
    ms = stack_tasks(tasks, kin, 0.0)
    if ms.k:
        ms = replace(ms, f_star=f_m_scale * rng.normal(size=ms.k))
    return build_problem(kin, cs, ms, rng.normal(size=cs.m), rng.normal(-10.0, 5.0, size=cs.m))


def check_solution(robot, problem, out, tau_max=None):
    """Equation of motion (ABA), torque limits and each level's claimed residual, recomputed."""
    kin = problem.kin
    J_c = problem.J_c
    tau = out.tau
    assert np.all(np.isfinite(tau))
    data = robot.model.createData()
    qdd_aba = pin.aba(robot.model, data, kin.q, kin.v, tau - J_c.T @ problem.f_hat)
    scale = max(1.0, float(np.abs(qdd_aba).max()))
    np.testing.assert_allclose(out.qdd, qdd_aba, atol=1e-8 * scale)
    if tau_max is not None:
        assert np.all(np.abs(tau) <= tau_max + 1e-6 * np.maximum(1.0, tau_max))
    status = {lv.name: lv for lv in out.levels}
    e_c = J_c @ qdd_aba + problem.contact.drift - problem.f_star_c
    e_m = problem.J_m @ qdd_aba + problem.motion.drift - problem.motion.f_star
    for name, e in (("contact", e_c), ("motion", e_m)):
        claimed = status[name].residual
        assert abs(claimed - np.linalg.norm(e)) <= 1e-6 * max(1.0, claimed), name
    if "effort" in status:
        effort = np.sqrt(tau @ np.linalg.solve(kin.A, tau))
        assert abs(status["effort"].residual - effort) <= 1e-6 * max(1.0, effort)
    return qdd_aba


def _rel(a, b):
    return float(np.linalg.norm(a - b) / max(1.0, np.linalg.norm(b)))


# ---------------------------------------------------------------------------- value types
def test_terms_check_solutions():
    ineq = Inequality(np.eye(2), [-1.0, 0.0], [1.0, 2.0], ("tau[j1]", "tau[j2]"))
    x = np.array([1.0, 3.0])
    np.testing.assert_allclose(ineq.violation(x), [0.0, 1.0])
    assert ineq.active(x, 1e-9) == ("tau_max[j1]", "tau_max[j2]")
    assert ineq.active(np.array([-1.0, 1.0]), 1e-9) == ("tau_min[j1]",)
    eq = Equality(np.array([[1.0, 1.0]]), [2.0])
    np.testing.assert_allclose(eq.residual(x), [2.0])
    obj = Objective(A=np.eye(2), b=np.ones(2), H=2 * np.eye(2), g=np.ones(2))
    assert obj.value(x) == pytest.approx(0 + 4 + 0.5 * 2 * 10 + 4)


def test_layout_blocks():
    lay = Layout.floating_base(12, 6, [("left_foot", 6), ("right_foot", 6)])
    assert lay.n == 30
    assert lay["qdd"] == slice(0, 12)
    assert lay["tau"] == slice(12, 18)
    assert lay.force("right_foot") == slice(24, 30)
    assert Layout.fixed_base(6).names == ("qdd",)
    with pytest.raises(Exception, match="blocks"):
        lay.force("hand")


@pytest.mark.parametrize("backend", ["proxqp", "qpsolvers:proxqp", "daqp", "quadprog"])
def test_hierarchy_hard_equalities(backend):
    """Projection onto x0 + x1 + x2 = 1: x = c − (Σc − 1)/3; inconsistent rows raise."""
    solver = HierarchicalSolver(3, make_backend(backend))
    c = np.array([1.0, 2.0, 3.0])
    box = Inequality(np.eye(3), np.full(3, -10.0), np.full(3, 10.0), ("x[0]", "x[1]", "x[2]"))
    levels = [Level("target", Objective.least_squares(np.eye(3), c))]
    sol = solver.solve(levels, hard=box, hard_eq=Equality(np.ones((1, 3)), [1.0]))
    np.testing.assert_allclose(sol.x, c - 5.0 / 3.0, atol=1e-7)
    bad = Equality(np.array([[1.0, 0, 0], [2.0, 0, 0]]), [1.0, 1.0])
    with pytest.raises(QPInfeasible):
        solver.solve(levels, hard=box, hard_eq=bad)


def test_unknown_backend_lists_the_allowed_ones():
    with pytest.raises(Exception, match="allowed: proxqp"):
        make_backend("gurobi-ish")


@pytest.mark.parametrize("backend", ["proxqp", "qpsolvers:proxqp", "daqp", "quadprog"])
def test_hierarchy_slacks_and_kept_results(backend):
    """Hand-solved three-level problem with a slack.

    min (x0−1)² + w² s.t. x0 − w ≤ 0.5 gives x0 = 0.75, w = 0.25; level 2 (x0 → 0, x1 → 2)
    keeps x0 and the shifted bound, level 3 keeps level 2's rows.
    """
    solver = HierarchicalSolver(2, make_backend(backend))
    levels = [
        Level(
            "one",
            Objective.least_squares(np.array([[1.0, 0.0]]), [1.0]),
            Inequality(np.array([[1.0, 0.0]]), [-np.inf], [0.5], ("c[x0]",)),
        ),
        Level("two", Objective.least_squares(np.eye(2), [0.0, 2.0])),
        Level("three", Objective.least_squares(np.array([[0.0, 1.0]]), [-5.0])),
    ]
    hard = Inequality(np.array([[0.0, 1.0]]), [-10.0], [10.0], ("box[x1]",))
    sol = solver.solve(levels, hard=hard)
    np.testing.assert_allclose(sol.x, [0.75, 2.0], atol=1e-7)
    np.testing.assert_allclose(sol.levels[0].slack, [0.25], atol=1e-7)
    assert "c_max[x0]" in sol.levels[0].active
    assert np.all(sol.constraints.violation(sol.x) <= 1e-7)
    np.testing.assert_allclose(sol.levels[1].residual, [0.75, 0.0], atol=1e-7)


# ---------------------------------------------------------------------------- equivalence
@pytest.mark.parametrize(
    "scenario", ["two_contacts_one_link", "three_contacts_two_links", "line_and_plane_contacts"]
)
def test_equivalence_with_analytic(arm, scenario):
    """1000 random states: Γ_hqp = Γ_analytic to 1e-6·max(1, ‖Γ‖) for every back end."""
    contacts, tasks = _scenario(arm, scenario)
    rng = np.random.default_rng(7)
    analytic = AnalyticController(arm, contact_rank=NO_DAMPING, motion_rank=NO_DAMPING)
    big = np.full(arm.nu, 1e6)  # present, never active
    hqps = [
        HierarchicalQPController(
            arm, backend=b, contact_rank=NO_DAMPING, motion_rank=NO_DAMPING, torque_limits=big
        )
        for b in BACKENDS
    ]
    worst = dict.fromkeys(BACKENDS, 0.0)
    compared = 0
    for _ in range(1000):
        problem = _problem(arm, contacts, tasks, rng)
        ref = analytic.solve(problem)
        if ref.rank_event:
            continue
        compared += 1
        for b, ctrl in zip(BACKENDS, hqps, strict=True):
            out = ctrl.solve(problem)
            assert not any(lv.active for lv in out.levels), [lv.active for lv in out.levels]
            worst[b] = max(worst[b], _rel(out.tau, ref.tau))
            check_solution(arm, problem, out, big)
            assert [r.rank for r in out.ranks] == [r.rank for r in ref.ranks]
    assert compared >= 990
    for b in BACKENDS:
        assert worst[b] <= 1e-6, (b, worst[b])


def test_equivalence_paper_tasks_and_closed_form(arm):
    """The paper's §4.1 tasks (orientation + wrist x, no freedom left for effort).

    The closed-form path and the proxsuite path give the same torques.
    """
    contacts = two_contacts_one_link(arm)
    tasks = [
        FrameOrientation("ori", arm, "link6"),
        FramePosition("wrist", arm, "link6", axes="x"),
    ]
    rng = np.random.default_rng(3)
    analytic = AnalyticController(arm, contact_rank=NO_DAMPING, motion_rank=NO_DAMPING)
    qp = HierarchicalQPController(
        arm, contact_rank=NO_DAMPING, motion_rank=NO_DAMPING, torque_limits=False
    )
    cf = HierarchicalQPController(
        arm, contact_rank=NO_DAMPING, motion_rank=NO_DAMPING, torque_limits=False, closed_form=True
    )
    for _ in range(200):
        problem = _problem(arm, contacts, tasks, rng)
        ref = analytic.solve(problem)
        if ref.rank_event:
            continue
        out = qp.solve(problem)
        check_solution(arm, problem, out)
        assert _rel(out.tau, ref.tau) <= 1e-6
        assert _rel(cf.solve(problem).tau, out.tau) <= 1e-7


def test_closed_form_matches_qp_with_active_limits(arm):
    """With binding torque limits the closed-form path falls back to the QP where needed."""
    contacts, tasks = _scenario(arm, "three_contacts_two_links")
    rng = np.random.default_rng(11)
    lim = np.array([60.0, 120.0, 50.0, 15.0, 12.0, 12.0])
    qp = HierarchicalQPController(arm, torque_limits=lim)
    cf = HierarchicalQPController(arm, torque_limits=lim, closed_form=True)
    n_active = 0
    for _ in range(100):
        problem = _problem(arm, contacts, tasks, rng, f_m_scale=30.0, v_scale=0.3)
        try:
            out = qp.solve(problem)
        except QPInfeasible:
            continue
        n_active += any(lv.active for lv in out.levels)
        check_solution(arm, problem, out, lim)
        out_cf = cf.solve(problem)
        check_solution(arm, problem, out_cf, lim)
        assert _rel(out_cf.tau, out.tau) <= 1e-6
    assert n_active >= 10


# ---------------------------------------------------------------------------- rank policies
@pytest.mark.parametrize("backend", BACKENDS)
def test_damped_levels_equal_the_analytic_controller(arm, backend):
    """Damped contact and motion levels, alone and together, give the analytic torques.

    Cases: damped contact level alone, damped motion under an exact contact level, and both
    damped (the case a damped Λ_c used to make impossible: motion now runs in the exact null
    space of the kept contact directions). Closed form and the QP path from a generic start.
    """
    strong = RankSettings(threshold=0.3, damping_max=0.1)
    rng = np.random.default_rng(5)
    contacts, tasks = _scenario(arm, "three_contacts_two_links")
    cases = [
        (strong, NO_DAMPING, []),  # contact damped, no motion
        (NO_DAMPING, strong, tasks),  # motion damped, contact exact
        (strong, strong, tasks),  # both damped
    ]
    for c_rank, m_rank, t in cases:
        analytic = AnalyticController(arm, contact_rank=c_rank, motion_rank=m_rank)
        kw = dict(contact_rank=c_rank, motion_rank=m_rank, torque_limits=False, backend=backend)
        closed = HierarchicalQPController(arm, **kw)
        qp = HierarchicalQPController(arm, closed_form=False, start_from_eq25=False, **kw)
        n_damped = 0
        for _ in range(40):
            problem = _problem(arm, contacts, t, rng)
            ref = analytic.solve(problem)
            for ctrl in (closed, qp):
                out = ctrl.solve(problem)
                check_solution(arm, problem, out)
                for r_q, r_a in zip(out.ranks, ref.ranks, strict=True):
                    assert r_q == r_a
                assert _rel(out.tau, ref.tau) <= 1e-6
            n_damped += ref.rank_event
        assert n_damped >= 8


@pytest.mark.parametrize("backend", ["proxqp", "daqp"])
def test_drop_policy_same_rows_as_analytic(arm, backend):
    """A duplicated contact makes J_c rank deficient.

    drop removes the same (lowest-priority) row in both controllers and the torques agree.
    """
    contacts = [
        *two_contacts_one_link(arm),
        Contact("table2", arm, "link6", [0.05, 0.0, 0.12], [0, 0, 1], 6000.0, priority=5),
    ]
    tasks = [FramePosition("wrist", arm, "link6", axes="x")]
    drop = RankSettings(policy=RankPolicy.DROP)
    analytic = AnalyticController(arm, contact_rank=drop, motion_rank=NO_DAMPING)
    qp = HierarchicalQPController(
        arm, contact_rank=drop, motion_rank=NO_DAMPING, backend=backend, torque_limits=False
    )
    rng = np.random.default_rng(9)
    for _ in range(50):
        problem = _problem(arm, contacts, tasks, rng)
        ref = analytic.solve(problem)
        out = qp.solve(problem)
        check_solution(arm, problem, out)
        assert out.ranks[0].rows_dropped == ("table2",) == ref.ranks[0].rows_dropped
        assert out.rows_controlled == ref.rows_controlled == ("table", "board")
        assert _rel(out.tau, ref.tau) <= 1e-6


# ---------------------------------------------------------------------------- inequalities
@pytest.mark.parametrize("backend", BACKENDS)
def test_priority_under_torque_saturation(arm, backend):
    """Tight torque limits: contact level stays exact, motion residual grows, limits hold."""
    contacts, tasks = _scenario(arm, "three_contacts_two_links")
    rng = np.random.default_rng(21)
    q, v = random_state(arm, rng, v_scale=0.2)
    problem = _problem(arm, contacts, tasks, rng, q=q, v=v, f_m_scale=200.0)
    free = HierarchicalQPController(arm, torque_limits=False, backend=backend).solve(problem)
    contact_only = replace(problem, motion=stack_tasks([], problem.kin, 0.0))
    tau_c = HierarchicalQPController(arm, torque_limits=False).solve(contact_only).tau
    lim = np.maximum(1.1 * np.abs(tau_c) + 0.5, 0.5 * np.abs(free.tau))
    assert np.any(lim < np.abs(free.tau))  # the limits bind
    out = HierarchicalQPController(arm, torque_limits=lim, backend=backend).solve(problem)
    check_solution(arm, problem, out, lim)
    status = {lv.name: lv for lv in out.levels}
    free_status = {lv.name: lv for lv in free.levels}
    assert status["contact"].residual <= 1e-6
    assert status["motion"].residual > free_status["motion"].residual + 1.0
    assert any(a.startswith(("tau_max", "tau_min")) for a in status["motion"].active)


def test_conflicting_motion_least_squares_both_controllers(arm):
    """A target for the table contact point inside the table.

    The contact level stays exact, the motion level is the least-squares optimum, and both
    controllers report it.
    """
    contacts = two_contacts_one_link(arm)
    rng = np.random.default_rng(4)
    q, v = random_state(arm, rng, v_scale=0.1)
    kin = arm.kinematics(q, v)
    p_table = contacts[0].world_point(kin)
    target = (p_table + np.array([0.0, 0.0, -0.05])).tolist()
    task = FramePosition("wrist", arm, "link6", point=[0.05, 0.0, 0.12], target=target)
    task.reset(kin)
    problem = build_problem(
        kin,
        stack_contacts(contacts, kin),
        stack_tasks([task], kin, 0.0),
        np.zeros(2),
        np.array([-10.0, -10.0]),
    )
    rs = RankSettings(policy=RankPolicy.REMOVE_SINGULAR)
    outs = [
        AnalyticController(arm, motion_rank=rs).solve(problem),
        HierarchicalQPController(arm, motion_rank=rs, torque_limits=False).solve(problem),
    ]
    # basis of the contact-consistent accelerations: null space of J_c
    N = np.linalg.svd(problem.J_c)[2][problem.contact.m :].T
    for out in outs:
        qdd = check_solution(arm, problem, out)
        status = {lv.name: lv for lv in out.levels}
        assert status["contact"].residual <= 1e-8
        assert status["motion"].residual > 1.0  # the conflict is visible
        assert out.ranks[1].directions_removed == 1
        e = problem.J_m @ qdd + problem.motion.drift - problem.motion.f_star
        # least-squares optimality: the residual is orthogonal to every feasible direction
        assert np.linalg.norm((problem.J_m @ N).T @ e) <= 1e-7 * max(1.0, np.linalg.norm(e))
    assert _rel(outs[1].tau, outs[0].tau) <= 1e-6


def test_joint_limit_avoidance(arm):
    contacts, tasks = _scenario(arm, "two_contacts_one_link")
    rng = np.random.default_rng(2)
    q, v = random_state(arm, rng, v_scale=0.1)
    q[1] = arm.q_upper[1] - 0.02
    v[1] = 1.0
    T = 0.1
    problem = _problem(arm, contacts, tasks, rng, q=q, v=v)
    ctrl = HierarchicalQPController(arm, torque_limits=False, joint_limit_horizon=T)
    out = ctrl.solve(problem)
    check_solution(arm, problem, out)
    q_pred = q + v * T + 0.5 * out.qdd * T**2
    assert np.all(q_pred <= arm.q_upper + 1e-9)
    assert np.all(q_pred >= arm.q_lower - 1e-9)
    assert "q_max[joint2]" in {a for lv in out.levels for a in lv.active}


def test_force_rate_bounds(arm):
    contacts, tasks = _scenario(arm, "two_contacts_one_link")
    rng = np.random.default_rng(8)
    problem = _problem(arm, contacts, tasks, rng, v_scale=0.01)
    problem = replace(problem, f_star_c=np.array([5.0, -5.0]))
    bounds = ForceRateBounds(max_rate=20.0, horizon=0.002)
    out = HierarchicalQPController(arm, torque_limits=False, force_rate_bounds=bounds).solve(
        problem
    )
    qdd = check_solution(arm, problem, out)
    c = problem.contact
    fdot = c.stiffness * (c.velocity + bounds.horizon * (c.J @ qdd + c.drift))
    assert np.all(np.abs(fdot) <= 20.0 + 1e-6)
    status = {lv.name: lv for lv in out.levels}
    assert status["contact_rate"].residual <= 1e-6
    assert status["contact_rate"].unit == "N/s"
    assert status["contact"].residual > 0.1  # the bound limits how fast ϑ̇ follows f_c*


@pytest.mark.parametrize("backend", ["proxqp", "daqp"])
def test_joint_limits_the_box_cannot_meet_are_least_squares(arm, backend):
    """Joint-limit avoidance needing far more torque than the box allows.

    The box is the only hard constraint: the solve does not raise, the torques stay within the
    limits, and the joint-limit level reports the violation it could not remove.
    """
    contacts, tasks = _scenario(arm, "two_contacts_one_link")
    rng = np.random.default_rng(1)
    q, v = random_state(arm, rng, v_scale=0.1)
    q[1] = arm.q_upper[1] - 0.01
    v[1] = 5.0  # needs ~ −1000 rad/s² on joint 2 within the horizon: impossible with 1 N·m
    problem = _problem(arm, contacts, tasks, rng, q=q, v=v)
    lim = np.ones(arm.nu)
    ctrl = HierarchicalQPController(
        arm, backend=backend, torque_limits=lim, joint_limit_horizon=0.1
    )
    out = ctrl.solve(problem)
    qdd = check_solution(arm, problem, out, lim)
    status = {lv.name: lv for lv in out.levels}
    assert status["joint_limits"].residual > 10.0
    # joint 2 decelerates as hard as the box allows: its torque sits at a bound
    assert any(a.startswith(("tau_max", "tau_min")) for a in status["joint_limits"].active)
    assert qdd[1] < 0.0


# ---------------------------------------------------------------------------- compiled path
@pytest.mark.skipif(not kernels.compiled(), reason="compiled kernels switched off")
def test_compiled_tick_equals_the_numpy_path(arm):
    """The compiled fixed-base tick against the plain-numpy path.

    The eq. (25) kernel, the box check and the compiled box solver: torques and q̈ to 1e-10,
    the same statuses, active rows, iterations and rank reports, residuals and effort to 1e-9;
    inside the box and with the limits binding.
    """
    contacts, tasks = _scenario(arm, "three_contacts_two_links")
    rng = np.random.default_rng(17)
    lim = np.array([60.0, 120.0, 50.0, 15.0, 12.0, 12.0])
    fast = HierarchicalQPController(arm, torque_limits=lim)
    ref = HierarchicalQPController(arm, torque_limits=lim, compiled=False)
    assert fast.compiled
    assert not ref.compiled
    seen = set()
    for _ in range(200):
        problem = _problem(arm, contacts, tasks, rng, f_m_scale=30.0, v_scale=0.3)
        a, b = fast.solve(problem), ref.solve(problem)
        scale = max(1.0, float(np.abs(b.tau).max()))
        np.testing.assert_allclose(a.tau, b.tau, rtol=0, atol=1e-10 * scale)
        np.testing.assert_allclose(a.qdd, b.qdd, rtol=0, atol=1e-10 * max(1.0, np.abs(b.qdd).max()))
        for r_a, r_b in zip(a.ranks, b.ranks, strict=True):
            for f in fields(r_b):
                x, y = getattr(r_a, f.name), getattr(r_b, f.name)
                assert x == (pytest.approx(y, rel=1e-9) if f.name == "sigma_min" else y)
        assert a.rows_controlled == b.rows_controlled
        assert a.clipped == b.clipped
        for x, y in zip(a.levels, b.levels, strict=True):
            assert (x.name, x.unit, x.active, x.iterations, x.status) == (
                y.name,
                y.unit,
                y.active,
                y.iterations,
                y.status,
            )
            assert abs(x.residual - y.residual) <= 1e-9 * max(1.0, y.residual)
        seen.add(a.levels[0].status)
        check_solution(arm, problem, a, lim)
    assert seen == {"closed form", "active set"}


# ---------------------------------------------------------------------------- warm start, status
def test_warm_start_does_not_change_the_answer(arm):
    contacts, tasks = _scenario(arm, "three_contacts_two_links")
    rng = np.random.default_rng(13)
    q0, v0 = random_state(arm, rng, v_scale=0.2)
    dq = rng.normal(size=arm.nv)
    lim = np.array([60.0, 120.0, 50.0, 15.0, 12.0, 12.0])
    warm = HierarchicalQPController(arm, torque_limits=lim)
    cold = HierarchicalQPController(arm, torque_limits=lim, warm_start=False)
    n_active = 0
    for k in range(60):
        problem = _problem(arm, contacts, tasks, rng, q=q0 + 0.005 * k * dq, v=v0, f_m_scale=20.0)
        a = warm.solve(problem)
        b = cold.solve(problem)
        check_solution(arm, problem, a, lim)
        n_active += any(lv.active for lv in a.levels)
        assert float(np.linalg.norm(a.tau - b.tau)) <= 1e-8 * max(1.0, np.linalg.norm(b.tau))
    assert n_active >= 5


def test_status_per_level(arm):
    contacts, tasks = _scenario(arm, "three_contacts_two_links")
    problem = _problem(arm, contacts, tasks, np.random.default_rng(0))
    out = HierarchicalQPController(arm, closed_form=False).solve(problem)
    check_solution(arm, problem, out, arm.torque_limits)
    assert [lv.name for lv in out.levels] == ["contact", "motion", "effort"]
    assert [lv.unit for lv in out.levels] == ["m/s²", "task units/s²", "N/√kg"]
    assert all(lv.time_us > 0 for lv in out.levels)
    assert all(lv.status.startswith("qp") for lv in out.levels)
    closed = HierarchicalQPController(arm).solve(problem)  # nothing binds: no QP at all
    assert [lv.status for lv in closed.levels] == ["closed form"] * 3
    assert _rel(closed.tau, out.tau) <= 1e-6


def test_infeasible_soft_level_is_least_squares(arm):
    """Rate bounds that torque limits cannot meet.

    The rate level keeps the least violation (slack > 0), never raises, and lower levels do not
    undo it.
    """
    contacts, tasks = _scenario(arm, "two_contacts_one_link")
    rng = np.random.default_rng(8)
    q, v = random_state(arm, rng, v_scale=0.01)
    kin = arm.kinematics(q, v)
    c = stack_contacts(contacts, kin)
    # a velocity into both surfaces whose force rate must be cancelled within 2 ms
    v = v + np.linalg.lstsq(c.J, np.array([-0.2, -0.2]), rcond=None)[0]
    problem = _problem(arm, contacts, tasks, rng, q=q, v=v)
    bounds = ForceRateBounds(max_rate=1.0, horizon=0.002)
    lim = np.full(arm.nu, 5.0) + np.abs(problem.kin.g)  # little authority beyond gravity
    ctrl = HierarchicalQPController(arm, torque_limits=lim, force_rate_bounds=bounds)
    out = ctrl.solve(problem)
    qdd = check_solution(arm, problem, out, lim)
    status = {lv.name: lv for lv in out.levels}
    assert status["contact_rate"].residual > 1.0  # cannot be met: least squares
    cs = problem.contact
    fdot = cs.stiffness * (cs.velocity + bounds.horizon * (cs.J @ qdd + cs.drift))
    excess = np.maximum(np.abs(fdot) - bounds.max_rate, 0.0)
    # the final solution keeps exactly the violation the rate level settled on
    assert np.linalg.norm(excess) == pytest.approx(status["contact_rate"].residual, rel=1e-5)
