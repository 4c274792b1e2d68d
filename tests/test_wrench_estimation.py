"""The contact-force estimator: each tip's 3-D force from a six-axis wrench; the plant's F/T."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import wbc
from wbc.errors import ConfigError, InvalidState
from wbc.force_control.wrench_estimation import (
    ContactForceEstimator,
    WrenchEstimatorDesign,
    resolve_wrench,
    wrench_matrix,
)

# the bundled three-contact pose: tips on the table (normal +z) and the board (normal −y), the
# wrist sensor between them (world [m])
P_TIPS = np.array([[0.62, 0.27, 0.215], [0.88, 1.13, 0.66]]) * np.array([1.0, 0.3, 1.0])
ORIGIN = np.array([0.70, 0.20, 0.55])
NORMALS = np.array([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
K_HAT = np.array([6000.0, 3000.0])


def _rotation(rng: np.random.Generator) -> np.ndarray:
    Q, R = np.linalg.qr(rng.standard_normal((3, 3)))
    return Q * np.sign(np.diag(R))


def _forces(rng: np.random.Generator) -> np.ndarray:
    """Pressing forces (−5 … −15 N normal) with friction inside a 0.35 cone."""
    F = np.zeros((2, 3))
    for i, n in enumerate(NORMALS):
        f_n = -rng.uniform(5.0, 15.0)
        t = rng.standard_normal(3)
        t -= (t @ n) * n
        t *= rng.uniform(0.0, 0.35) * abs(f_n) / np.linalg.norm(t)
        F[i] = f_n * n + t
    return F


def _sensor_reading(F: np.ndarray, R: np.ndarray) -> np.ndarray:
    """The wrench [F; M] about ORIGIN in the sensor axes R (world ← sensor)."""
    w = wrench_matrix(P_TIPS, ORIGIN) @ F.ravel()
    return np.concatenate((R.T @ w[:3], R.T @ w[3:]))


def test_the_wrench_misses_exactly_the_internal_force_along_the_tips():
    W = wrench_matrix(P_TIPS, ORIGIN)
    assert np.linalg.matrix_rank(W) == 5
    d = P_TIPS[0] - P_TIPS[1]
    assert np.allclose(W @ np.concatenate((d, -d)), 0.0, atol=1e-14)
    # the internal force moves both normal forces: why the wrench alone cannot tell them apart
    assert abs(NORMALS[0] @ d) > 0.1
    assert abs(NORMALS[1] @ d) > 0.1


def test_noise_free_each_tip_force_is_recovered_to_1e_9():
    rng = np.random.default_rng(1)
    est = ContactForceEstimator(WrenchEstimatorDesign(), 0.002, K_HAT)
    for _ in range(50):
        F = _forces(rng)
        R = _rotation(rng)
        gaps = (NORMALS * F).sum(axis=1) / K_HAT  # the model with α = 1 is exact
        out = est.update(
            _sensor_reading(F, R), np.full(6, 1e-14), R, ORIGIN, P_TIPS, NORMALS, gaps, [0, 0]
        )
        assert np.abs(out.forces - F).max() < 1e-9
        assert np.abs(out.normal - (NORMALS * F).sum(axis=1)).max() < 1e-9
        t = F - (NORMALS * F).sum(axis=1)[:, None] * NORMALS
        assert np.abs(out.tangential - t).max() < 1e-9


def test_noise_free_the_slip_direction_alone_fixes_the_internal_force():
    """Both tips sliding: friction opposes the slip, which resolves the wrench without a model."""
    rng = np.random.default_rng(2)
    F = _forces(rng)
    W = wrench_matrix(P_TIPS, ORIGIN)
    priors = []
    for i, n in enumerate(NORMALS):
        t = F[i] - (n @ F[i]) * n
        c = np.zeros(6)
        c[3 * i : 3 * i + 3] = np.cross(n, -t / np.linalg.norm(t))  # across the slip
        priors.append((c, 0.0, 1e-4))
    x, _ = resolve_wrench(W, W @ F.ravel(), 1e-14 * np.eye(6), priors)
    assert np.abs(x - F.ravel()).max() < 1e-9


def test_a_single_contact_is_the_sensor_whatever_the_model_says():
    rng = np.random.default_rng(3)
    est = ContactForceEstimator(WrenchEstimatorDesign(), 0.002, [6000.0])
    F = _forces(rng)[:1]
    w = wrench_matrix(P_TIPS[:1], ORIGIN) @ F.ravel()
    out = est.update(w, np.full(6, 1e-14), np.eye(3), ORIGIN, P_TIPS[:1], NORMALS[:1], [-1e-2], [0])
    assert np.abs(out.forces - F).max() < 1e-9  # the model claims −60 N: ignored


def test_with_noise_the_errors_stay_within_the_stated_uncertainty():
    """Sensor noise 0.6 N² per force axis: the normal-force errors match the stated variance."""
    rng = np.random.default_rng(4)
    design = WrenchEstimatorDesign()
    var = np.array([0.6, 0.6, 0.6, 0.6 * 0.05**2, 0.6 * 0.05**2, 0.6 * 0.05**2])
    z, nees = [], []
    for _ in range(400):
        est = ContactForceEstimator(design, 0.002, K_HAT)
        F = _forces(rng)
        R = _rotation(rng)
        f_n = (NORMALS * F).sum(axis=1)
        # the deflection model is right up to its stated model error
        gaps = (f_n + design.model_std * rng.standard_normal(2)) / K_HAT
        w = _sensor_reading(F, R) + rng.standard_normal(6) * np.sqrt(var)
        est.theta[:] = [1.0, 0.0, 1.0, 0.0]
        est.P[:] = 1e-12 * np.eye(4)  # a calibrated model: its variance is the model error
        out = est.update(w, var, R, ORIGIN, P_TIPS, NORMALS, gaps, [0, 0])
        z.extend((out.normal - f_n) / np.sqrt(out.normal_variance))
        e = (out.forces - F).ravel()
        nees.append(e @ np.linalg.solve(out.covariance, e))
    z = np.array(z)
    assert abs(np.mean(z)) < 0.15
    assert 0.85 < np.std(z) < 1.15  # the stated variance is the actual one
    assert np.mean(np.abs(z) < 3.0) > 0.99
    assert 5.0 < np.mean(nees) < 7.0  # χ² with 6 degrees of freedom


def test_the_fit_learns_a_stiffer_plant_from_the_determined_combination():
    """Plant 3× stiffer than k̂ (the realistic scenarios): α → 3 from the wrench alone."""
    rng = np.random.default_rng(5)
    est = ContactForceEstimator(WrenchEstimatorDesign(), 0.002, K_HAT)
    var = np.full(6, 0.6)
    for k in range(3000):
        f_n = np.array([-5.0 - 10.0 * ((k // 300) % 2), -5.0 - 10.0 * ((k // 450) % 2)])
        F = f_n[:, None] * NORMALS + np.array([[0.5, -0.8, 0.0], [1.0, 0.0, -0.6]])
        gaps = f_n / (3.0 * K_HAT)
        w = _sensor_reading(F, np.eye(3)) + rng.standard_normal(6) * np.sqrt(var)
        out = est.update(w, var, np.eye(3), ORIGIN, P_TIPS, NORMALS, gaps, [0, 0])
    assert np.allclose(est.theta[0::2], 3.0, rtol=0.02)
    assert np.abs(out.normal - f_n).max() < 0.3


def test_bad_settings_and_input_are_refused():
    with pytest.raises(ConfigError, match="model_std"):
        WrenchEstimatorDesign(model_std=0.0)
    est = ContactForceEstimator(WrenchEstimatorDesign(), 0.002, K_HAT)
    w = np.full(6, np.nan)
    with pytest.raises(InvalidState, match="finite"):
        est.update(w, np.ones(6), np.eye(3), ORIGIN, P_TIPS, NORMALS, [-1e-3, -1e-3], [0, 0])


def test_the_plant_wrist_sensor_measures_the_wrench_of_both_tips():
    """The six-axis plant reading against the plant's own contact forces and the frame pose."""
    sc = wbc.build_scenario(
        "puma560_three_contacts_static",
        seed=1,
    )
    spec = sc.spec.model_copy(
        update={
            "plant": sc.spec.plant.model_copy(
                update={
                    "sensors": sc.spec.plant.sensors.model_copy(
                        update={"type": "six_axis", "wrist_frame": "tool_flange"}
                    ),
                    "noise": sc.spec.plant.noise.model_copy(
                        update={"variance": 0.0, "sliding_variance": None}
                    ),
                }
            )
        }
    )
    loaded = dataclasses.replace(sc.loaded, spec=spec)
    sc = wbc.build_scenario(loaded)
    plant = sc.plant
    assert plant.wrench_sensor_names == ("link3_surface_sensor", "wrist")
    w = plant.measured_wrenches()
    contacts = {c.geometry: c for c in plant.true_contact_forces()}
    fid = sc.robot.frame_id("tool_flange")
    kin = sc.robot.kinematics(plant.q, plant.v)
    R, o = kin.frame_pose(fid)
    F = contacts["table_tip"].force + contacts["board_tip"].force
    M = sum(np.cross(contacts[g].point - o, contacts[g].force) for g in ("table_tip", "board_tip"))
    assert np.allclose(R @ w[1, :3], F, atol=1e-9)
    assert np.allclose(R @ w[1, 3:], M, atol=1e-9)
    # a channel of the six-axis sensor reads its normal's projection of the wrench's force
    i = plant.channel_names.index("table")
    assert plant.measured_forces()[i] == pytest.approx(F[2], abs=1e-9)


@pytest.mark.parametrize("tips", [1, 2])
def test_the_full_rank_shortcut_gives_what_the_svd_gives(tips, monkeypatch):
    """Ticks whose rows determine every force skip the SVD; the answers must not change."""

    def run(shortcut: bool):
        if not shortcut:
            monkeypatch.setattr(ContactForceEstimator, "_full_rank", lambda self, rows: None)
        rng = np.random.default_rng(7)
        est = ContactForceEstimator(WrenchEstimatorDesign(), 0.002, K_HAT[:tips])
        outs = []
        for tick in range(40):
            F = _forces(rng)[:tips]
            R = _rotation(rng)
            w = wrench_matrix(P_TIPS[:tips], ORIGIN) @ F.ravel()
            reading = np.concatenate((R.T @ w[:3], R.T @ w[3:])) + 0.1 * rng.standard_normal(6)
            gaps = (NORMALS[:tips] * F).sum(axis=1) / K_HAT[:tips] * 1.2
            if tick % 5 == 4:
                gaps[-1] = 1e-3  # off its surface: three more rows
            velocities = 0.02 * rng.standard_normal((tips, 3))  # sliding: the across rows
            out = est.update(
                reading,
                np.full(6, 0.01),
                R,
                ORIGIN,
                P_TIPS[:tips],
                NORMALS[:tips],
                gaps,
                0.01 * rng.standard_normal(tips),
                velocities,
            )
            outs.append((out.forces, out.covariance, out.friction, est.theta.copy(), est.P.copy()))
        monkeypatch.undo()
        return outs

    for fast, slow in zip(run(True), run(False), strict=True):
        for a, b in zip(fast, slow, strict=True):
            assert np.abs(a - b).max() <= 1e-10 * (1.0 + np.abs(b).max())


def test_the_estimator_benchmark_replays_what_it_recorded(capsys, benchmark_script):
    """Smoke run: record a short run, replay it, compare with the estimator of HEAD."""
    bench = benchmark_script("wrench_estimation")
    bench.main(["--duration", "0.1", "--repeats", "1", "--compare", "HEAD"])
    out = capsys.readouterr().out
    assert "2 estimators, 100 updates" in out
    assert "µs per update" in out


def _noisy_sequence(rng: np.random.Generator, ticks: int, k: int):
    """Inputs of ``ticks`` updates of a k-contact sensor.

    Noisy wrenches; tips pressing, sliding, sticking, now and then one off its surface: every
    path of the kernel, the fallback to the reference fit included.
    """
    points = np.vstack([P_TIPS, [[0.7, 0.4, 0.3]]])[:k]
    normals = np.vstack([NORMALS, [[1.0, 0.0, 0.0]]])[:k]
    out = []
    for t in range(ticks):
        R = _rotation(rng)
        F = np.zeros((k, 3))
        for i in range(k):
            F[i] = -rng.uniform(5.0, 15.0) * normals[i] + rng.normal(0.0, 1.0, 3)
        w = wrench_matrix(points, ORIGIN) @ F.ravel()
        wrench = np.concatenate((R.T @ w[:3], R.T @ w[3:])) + rng.normal(0.0, 0.3, 6)
        variances = np.concatenate((np.full(3, 0.09), np.full(3, 1e-4)))
        gaps = ((normals * F).sum(axis=1) / 6000.0).tolist()
        if t % 7 == 3:
            gaps[t % k] = 1e-3  # off its surface
        rates = rng.normal(0.0, 1e-3, k).tolist()
        phase = (t // 20) % 3  # sliding, sticking (the wrench-only rank-5 fit), no velocities
        v = rng.normal(0.0, 0.05 if phase == 0 else 1e-4, (k, 3))
        out.append(
            (wrench, variances, R, ORIGIN, points, normals, gaps, rates, v if phase < 2 else None)
        )
    return out


@pytest.mark.parametrize("k", [1, 2, 3])
def test_the_compiled_kernel_gives_the_reference_estimates(k):
    """The compiled kernel against the Python path, 400 ticks.

    Same θ, P, forces, covariance, normal forces and friction to 1e-9 (relative).
    """
    pytest.importorskip("numba")
    rng = np.random.default_rng(10 + k)
    design = WrenchEstimatorDesign()
    ref = ContactForceEstimator(design, 0.002, [6000.0, 3000.0, 4000.0][:k], compiled=False)
    fast = ContactForceEstimator(design, 0.002, [6000.0, 3000.0, 4000.0][:k], compiled=True)
    for args in _noisy_sequence(rng, 400, k):
        a, b = ref.update(*args), fast.update(*args)
        for name in ("forces", "covariance", "normal", "normal_variance", "tangential", "friction"):
            u, v = getattr(a, name), getattr(b, name)
            assert np.abs(u - v).max() <= 1e-9 * (1.0 + np.abs(u).max()), name
        assert np.abs(ref.theta - fast.theta).max() <= 1e-9
        assert np.abs(ref.P - fast.P).max() <= 1e-9 * np.abs(ref.P).max()
    # the joint torques of the filtered friction (a 6-joint arm, the contacts on links 3 and 6)
    J_world = np.random.default_rng(3).standard_normal((6, 6))
    masks = np.array([[1.0] * 6, [1.0, 1.0, 1.0, 0.0, 0.0, 0.0], [1.0] * 6])[:k]
    tau_ref, tau_fast = np.ones(6), np.ones(6)
    ref.friction_torque(J_world, masks, tau_ref)
    fast.friction_torque(J_world, masks, tau_fast)
    assert np.abs(tau_ref - tau_fast).max() <= 1e-9 * np.abs(tau_ref).max()
    # update_normals is update's tick: the two paths stay together through it as well
    for args in _noisy_sequence(rng, 50, k):
        n_ref, v_ref, f_ref = ref.update_normals(*args)
        n_fast, v_fast, f_fast = fast.update_normals(*args)
        assert np.allclose(n_ref, n_fast, rtol=1e-9, atol=1e-9)
        assert np.allclose(v_ref, v_fast, rtol=1e-9, atol=1e-12)
        assert np.allclose(f_ref, f_fast, rtol=1e-9, atol=1e-9)


def test_the_compiled_kernel_refuses_what_the_reference_refuses():
    pytest.importorskip("numba")
    design = WrenchEstimatorDesign()
    for compiled in (False, True):
        est = ContactForceEstimator(design, 0.002, K_HAT, compiled=compiled)
        bad = np.zeros(6)
        bad[2] = np.nan
        with pytest.raises(InvalidState, match="finite"):
            est.update(bad, np.ones(6), np.eye(3), ORIGIN, P_TIPS, NORMALS, [-1e-3] * 2, [0, 0])


@pytest.mark.parametrize("compiled", [False, True])
def test_the_packed_update_is_the_update(compiled):
    """update_packed (the loop's call, one flat list) gives update's normal forces, bit for bit."""
    if compiled:
        pytest.importorskip("numba")
    rng = np.random.default_rng(7)
    design = WrenchEstimatorDesign()
    a = ContactForceEstimator(design, 0.002, K_HAT, compiled=compiled)
    b = ContactForceEstimator(design, 0.002, K_HAT, compiled=compiled)
    for args in _noisy_sequence(rng, 100, 2):
        wrench, variances, R, origin, points, normals, gaps, rates, v = args
        values = [*wrench, *variances, *R.ravel(), *origin, *points.ravel(), *normals.ravel()]
        values += [*gaps, *rates, *(np.zeros(6) if v is None else v.ravel())]
        values.append(0.0 if v is None else 1.0)
        est = a.update(*args)
        normal, variance = b.update_packed([float(x) for x in values])
        assert normal == est.normal.tolist()
        assert variance == est.normal_variance.tolist()
    with pytest.raises(InvalidState, match="numbers"):
        b.update_packed([0.0] * 10)
