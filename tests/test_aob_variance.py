"""A reading's stated variance as the AOB's (and the fusion's) measurement noise R_k.

The AOB with ``noise_source: estimate`` takes R_k from the variance passed with each reading
(floored at R_floor) instead of its 50-sample window; the deflection fusion can do the same with
its sensor noise, and states the variance of what it outputs. The other modes, and the PI and
state-feedback controllers, accept the argument and ignore it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from wbc.errors import ConfigError
from wbc.force_control import (
    AOBController,
    AOBDesign,
    PIController,
    PIDesign,
    StateFeedbackController,
    StateFeedbackDesign,
)
from wbc.force_control.design import steady_state_kalman
from wbc.force_control.fusion import DeflectionFusion, FusionDesign, FusionNoise

T = 0.002
K_S = 6000.0


def _drive(ctrl, n: int, variance, seed: int = 0, noise: float = 1.0) -> list[float]:
    """Run ``n`` ticks of a noisy −10 N reading; return the commands."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        f = -10.0 + noise * rng.standard_normal()
        v = variance(k) if callable(variance) else variance
        out.append(ctrl.update(f, -10.0, 0.0, None, None, v))
    return out


def _dare_gain(ctrl: AOBController, R: float) -> np.ndarray:
    return steady_state_kalman(ctrl.Phi_a, ctrl.C_a, ctrl.Q, R)[0]


@pytest.mark.parametrize("j", [0, 5, 8, 13])
def test_supplied_variance_gives_the_dare_gain_at_grid_points(j: int) -> None:
    """Steady mode: at a grid point of R the gain is the DARE's for exactly that R."""
    design = AOBDesign(noise_source="estimate", contact_loss=None, innovation_gate=None)
    ctrl = AOBController(design, T, K_S)
    R = design.R_floor * 10.0 ** (j / 4)
    _drive(ctrl, 80, R)  # a noisy reading (σ = 1 N): the window would give ≈ 1 N², not R
    assert ctrl.noise_variance == pytest.approx(R, rel=1e-12)
    np.testing.assert_allclose(ctrl.kalman_gain, _dare_gain(ctrl, R), rtol=1e-10, atol=1e-14)


@pytest.mark.parametrize("R", [0.037, 0.6, 4.2])
def test_supplied_variance_between_grid_points(R: float) -> None:
    """Off the grid the steady gain is the log-R interpolation: close to the DARE's."""
    design = AOBDesign(noise_source="estimate", contact_loss=None, innovation_gate=None)
    ctrl = AOBController(design, T, K_S)
    _drive(ctrl, 60, R)
    K, K_ref = np.array(ctrl.kalman_gain), _dare_gain(ctrl, R)
    np.testing.assert_allclose(K, K_ref, rtol=0.05)
    assert not np.allclose(K, _dare_gain(ctrl, 2.0 * R), rtol=0.05)  # the test can tell R apart


def test_time_varying_gain_converges_to_the_dare_gain_of_the_supplied_variance() -> None:
    """One Riccati step per tick with R_k = the supplied variance converges to the DARE gain."""
    R = 0.25
    design = AOBDesign(
        noise_source="estimate", kalman="time_varying", contact_loss=None, innovation_gate=None
    )
    ctrl = AOBController(design, T, K_S)
    _drive(ctrl, 3000, R)
    np.testing.assert_allclose(ctrl.kalman_gain, _dare_gain(ctrl, R), rtol=1e-8)


def test_supplied_variance_is_floored_and_tracked() -> None:
    design = AOBDesign(noise_source="estimate", contact_loss=None, innovation_gate=None)
    ctrl = AOBController(design, T, K_S)
    _drive(ctrl, 60, 1e-6)
    assert ctrl.noise_variance == design.R_floor
    np.testing.assert_allclose(ctrl.kalman_gain, _dare_gain(ctrl, design.R_floor), rtol=1e-10)
    _drive(ctrl, 10, 100.0)  # the gain follows the supplied variance at once
    assert ctrl.noise_variance == 100.0
    assert ctrl.status.noise_variance == 100.0
    np.testing.assert_allclose(ctrl.kalman_gain, _dare_gain(ctrl, 100.0), rtol=1e-10)


def test_until_the_window_is_full_R0_is_a_floor_too() -> None:
    """At first contact a stated variance below R0 is raised to R0 until 50 readings are in."""
    design = AOBDesign(noise_source="estimate", contact_loss=None, innovation_gate=None)
    ctrl = AOBController(design, T, K_S)
    seen = []
    for _k in range(60):
        ctrl.update(-10.0, -10.0, 0.0, None, None, 0.05)
        seen.append(ctrl.noise_variance)
    # tick 0 initialises x̂, ticks 1 … 49 correct with the window still filling
    assert seen[1:50] == [design.R0] * 49
    assert seen[50:] == [0.05] * 10
    _drive(ctrl, 5, 3.0)  # a stated variance above R0 counts at once
    assert ctrl.noise_variance == 3.0


def test_without_a_supplied_variance_the_window_on_the_innovation_stands_in() -> None:
    """Ticks with no (or a non-finite) variance fall back to the innovation window."""
    d_est = AOBDesign(noise_source="estimate", contact_loss=None, innovation_gate=None)
    d_inn = AOBDesign(noise_source="innovation", contact_loss=None, innovation_gate=None)
    a, b = AOBController(d_est, T, K_S), AOBController(d_inn, T, K_S)
    assert _drive(a, 200, None) == _drive(b, 200, None)
    assert a.noise_variance == b.noise_variance
    a.reset()
    b.reset()
    assert _drive(a, 200, math.nan) == _drive(b, 200, None)


@pytest.mark.parametrize("source", ["measurement", "innovation"])
def test_window_modes_ignore_the_variance(source: str) -> None:
    d = AOBDesign(noise_source=source, contact_loss=None)
    a, b = AOBController(d, T, K_S), AOBController(d, T, K_S)
    assert _drive(a, 300, 1e-3) == _drive(b, 300, None)
    assert a.noise_variance == b.noise_variance


@pytest.mark.parametrize(
    "make",
    [
        lambda: PIController(PIDesign(), T, K_S),
        lambda: StateFeedbackController(StateFeedbackDesign(), T, K_S),
    ],
)
def test_pi_and_state_feedback_accept_and_ignore_the_variance(make) -> None:
    a, b = make(), make()
    assert _drive(a, 100, 0.5) == _drive(b, 100, None)


def test_unknown_noise_sources_are_config_errors() -> None:
    with pytest.raises(ConfigError, match="estimate"):
        AOBDesign(noise_source="sensor")
    with pytest.raises(ConfigError, match="estimate"):
        FusionDesign(noise_source="sensor")
    assert FusionDesign(noise_source="estimate").noise_source is FusionNoise.ESTIMATE


# ------------------------------------------------------------------------------ fusion
def test_fusion_uses_the_supplied_variance_as_its_sensor_noise() -> None:
    est = DeflectionFusion(FusionDesign(noise_source="estimate"), T, K_S)
    win = DeflectionFusion(FusionDesign(), T, K_S)
    rng = np.random.default_rng(1)
    for _ in range(100):
        y = -10.0 + rng.standard_normal()
        est.update(y, -10.0 / K_S, 0.0, (), 0.04)
        win.update(y, -10.0 / K_S, 0.0, (), 0.04)  # window mode: ignored
    assert est.noise_variance == 0.04
    assert win.noise_variance == pytest.approx(1.0, rel=0.5)  # the residuals' spread
    est.update(-10.0, -10.0 / K_S, 0.0, (), 1e-9)
    assert est.noise_variance == est.design.noise_floor


def test_fusion_floors_the_supplied_variance_at_the_initial_one_until_the_window_is_full() -> None:
    design = FusionDesign(noise_source="estimate")
    fusion = DeflectionFusion(design, T, K_S)
    seen = []
    for _ in range(design.window + 5):
        fusion.update(-10.0, -10.0 / K_S, 0.0, (), 0.04)
        seen.append(fusion.noise_variance)
    assert seen[: design.window - 1] == [design.initial_variance] * (design.window - 1)
    assert seen[design.window :] == [0.04] * 5


def test_fusion_output_variance_at_a_steady_contact_is_the_random_walk_posterior() -> None:
    """Constant deflection: ŷ is the low-pass of y alone; its variance is the walk filter's P.

    Independent reference: the steady a-posteriori variance of a random-walk level (intensity q)
    seen through noise R solves P² + qP − qR = 0.
    """
    R = 0.5
    fusion = DeflectionFusion(FusionDesign(noise_source="estimate"), T, K_S)
    q = fusion._offset_gain.q
    rng = np.random.default_rng(2)
    for _ in range(3000):
        fusion.update(-10.0 + math.sqrt(R) * rng.standard_normal(), -10.0 / K_S, 0.0, (), R)
    P = 0.5 * (-q + math.sqrt(q * q + 4.0 * q * R))
    assert fusion.output_variance == pytest.approx(P, rel=1e-6)


def test_fusion_output_variance_matches_the_error_of_the_fused_reading() -> None:
    """Monte Carlo: the fused reading's error variance across runs is the stated one.

    A walking offset seen through white noise, 400 runs (the sampling error's bound below).
    """
    R, n_ticks, runs = 0.5, 300, 400
    design = FusionDesign(noise_source="estimate", offset_time_constant=0.3)
    rng = np.random.default_rng(3)
    errors, stated = [], []
    for _ in range(runs):
        fusion = DeflectionFusion(design, T, K_S)
        q = fusion._offset_gain.q
        b = 5.0 * rng.standard_normal()
        for _ in range(n_ticks):
            b += math.sqrt(q) * rng.standard_normal()
            fused = fusion.update(b + math.sqrt(R) * rng.standard_normal(), 0.01, 0.0, (), R)
        errors.append(fused - b)
        stated.append(fusion.output_variance)
    assert np.ptp(stated) < 1e-12  # the same in every run: it depends on R and q only
    measured = float(np.mean(np.square(errors)))
    # the sample variance of 400 Gaussian errors is within ±4·√(2/400) ≈ ±28 % at 4σ
    assert measured == pytest.approx(stated[0], rel=0.28)


def test_fusion_output_variance_grows_over_refused_readings() -> None:
    fusion = DeflectionFusion(FusionDesign(noise_source="estimate"), T, K_S)
    for _ in range(200):
        fusion.update(-10.0, -10.0 / K_S, 0.0, (), 0.5)
    before = fusion.output_variance
    fusion.update(math.nan, -10.0 / K_S, 0.0, (), 0.5)
    fusion.update(math.nan, -10.0 / K_S, 0.0, (), 0.5)
    assert fusion.output_variance == pytest.approx(before + 2.0 * fusion._offset_gain.q)


# ------------------------------------------------------------------------------ YAML
def _scenario_file(tmp_path, aob_source: str, fusion_source: str):
    import yaml

    from wbc.config import load_scenario

    spec = load_scenario("puma560_three_contacts_static").spec.model_dump(
        exclude={"extends"}, mode="json"
    )
    for c in spec["contacts"]:
        c["force_controller"]["noise_source"] = aob_source
        c["fusion"]["noise_source"] = fusion_source
    path = tmp_path / "estimate.yaml"
    path.write_text(yaml.safe_dump(spec, allow_unicode=True, sort_keys=False))
    return load_scenario, path


def test_yaml_noise_sources_reach_the_designs(tmp_path) -> None:
    from wbc.scenario import build_scenario

    load_scenario, path = _scenario_file(tmp_path, "estimate", "estimate")
    sc = build_scenario(load_scenario(path))
    for ch in sc.channels:
        assert ch.force_controller.design.noise_source == "estimate"
        assert ch.fusion.design.noise_source is FusionNoise.ESTIMATE


@pytest.mark.parametrize(("aob", "fusion"), [("estimat", "window"), ("estimate", "windows")])
def test_yaml_unknown_noise_source_names_file_line_field(tmp_path, aob, fusion) -> None:
    load_scenario, path = _scenario_file(tmp_path, aob, fusion)
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    err = info.value
    assert err.file is not None
    assert err.file.endswith("estimate.yaml")
    assert err.line is not None
    assert err.field is not None
    assert err.field.endswith("noise_source")
    assert "estimate" in str(err)
