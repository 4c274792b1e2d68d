"""Deflection fusion and the stiction-direction model, on synthetic contacts with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from wbc.errors import ConfigError, InvalidState
from wbc.force_control import DeflectionFusion, FusionDesign
from wbc.force_control.fusion import RandomWalkGain, SlipDirection

T = 0.002
K_HAT = 6000.0  # the controller's model stiffness [N/m]


def _contact(
    n: int,
    seed: int = 0,
    *,
    k: float = 18000.0,
    c: float = 100.0,
    mu: float = 0.25,
    offset: float = 0.0,
    sigma: float = 0.0,
):
    """A synthetic channel: gap steps and wiggles, a mate whose friction reverses.

    Returns (gap, gap_rate, friction regressor, noise-free reading, noisy reading).
    """
    rng = np.random.default_rng(seed)
    t = np.arange(n) * T
    force = -5.0 - 10.0 * (np.floor(t / 0.6) % 2)  # square wave -5 <-> -15 N
    force = np.convolve(force, np.ones(50) / 50, mode="full")[:n]  # ~0.1 s transitions
    force[:50] = -5.0
    gap = force / k
    rate = np.gradient(gap, T)
    friction = 8.0 * np.sin(2 * np.pi * 0.25 * t)  # N̂_j (n · ŝ_j) of the mate [N]
    y = k * gap + c * rate + mu * friction + offset
    return gap, rate, friction, y, y + sigma * rng.standard_normal(n)


def _run(fusion: DeflectionFusion, gap, rate, friction, y):
    return np.array([fusion.update(y[i], gap[i], rate[i], [friction[i]]) for i in range(len(y))])


def test_recovers_stiffness_damping_and_friction_from_noisy_readings():
    """10 s of the sliding noise (σ = 10 N): a statistic over 16 noise draws, not one seed."""
    n = 5000
    stiffness, friction, rms = [], [], []
    for seed in range(16):
        gap, rate, mate, y_true, y = _contact(n, seed, sigma=math.sqrt(100.0))
        fusion = DeflectionFusion(FusionDesign(), T, K_HAT, n_mates=1)
        fused = _run(fusion, gap, rate, mate, y)
        stiffness.append(fusion.parameters["stiffness_N_per_m"])
        friction.append(fusion.parameters["friction"][0])
        late = slice(n // 2, None)
        rms.append(np.sqrt(np.mean((fused[late] - y_true[late]) ** 2)))
    assert np.median(stiffness) == pytest.approx(18000.0, rel=0.04)
    assert np.median(friction) == pytest.approx(0.25, abs=0.03)
    assert np.median(rms) < 0.06 * 10.0  # the sensor's σ = 10 N
    assert max(rms) < 0.15 * 10.0


def test_no_steady_bias_against_the_sensor_whatever_the_model_misses():
    """A constant offset the model cannot express ends up in the low-pass half, not in ŷ − y."""
    n = 3000
    gap, rate, friction, y_true, y = _contact(n, offset=2.0, sigma=math.sqrt(0.6))
    fusion = DeflectionFusion(FusionDesign(), T, K_HAT, n_mates=1)
    fused = _run(fusion, gap, rate, friction, y)
    late = slice(n - 500, None)
    assert abs(np.mean(fused[late] - y_true[late])) < 0.1
    assert fusion.parameters["offset_N"] == pytest.approx(2.0, abs=0.5)


def test_follows_a_step_at_once_where_the_filtered_sensor_lags():
    """After calibration the fast part comes from the deflection: no lag behind the true force."""
    n = 1400
    gap, rate, friction, y_true, y = _contact(n, sigma=math.sqrt(100.0))
    fusion = DeflectionFusion(FusionDesign(), T, K_HAT, n_mates=1)
    fused = _run(fusion, gap, rate, friction, y)
    step = slice(int(2.4 / T), int(2.6 / T))  # the fourth step, 0.2 s of transition
    assert np.abs(fused[step] - y_true[step]).max() < 2.0  # σ of the raw reading: 10 N


def test_the_offset_low_pass_starts_as_the_running_mean_of_the_readings():
    """A long time constant must not keep the noise of the first samples.

    A plain first-order filter started on the first reading would: ≈ 0.5 N rms here, after 1 s
    at τ = 30 s, against the running mean's σ/√n ≈ 0.035 N.
    """
    k, n, sigma = 18000.0, 500, math.sqrt(0.6)  # static: the paper's 0.6 N²
    design = FusionDesign(offset_time_constant=30.0)
    errors = []
    for seed in range(20):
        rng = np.random.default_rng(seed)
        fusion = DeflectionFusion(design, T, K_HAT)
        for y in -5.0 + sigma * rng.standard_normal(n):
            fused = fusion.update(y, -5.0 / k)
        errors.append(fused + 5.0)
    assert np.sqrt(np.mean(np.square(errors))) < 3.0 * sigma / math.sqrt(n)


def test_random_walk_gain_is_the_running_mean_then_the_steady_kalman_gain():
    gain = RandomWalkGain(1e-12)  # a walk too slow to matter over these samples
    assert [gain(4.0) for _ in range(4)] == pytest.approx([1.0, 1 / 2, 1 / 3, 1 / 4], rel=1e-9)
    gain = RandomWalkGain(4e-4)
    for _ in range(20000):
        k = gain(100.0)
    # the steady predicted variance solves P⁻² = q (P⁻ + R)
    var = 0.5 * (4e-4 + math.sqrt(4e-4**2 + 4 * 4e-4 * 100.0))
    assert k == pytest.approx(var / (var + 100.0), rel=1e-9)
    assert k == pytest.approx(math.sqrt(4e-4 / 100.0), rel=0.01)
    quiet = RandomWalkGain(4e-4)
    for _ in range(20000):
        quiet(0.6)
    # a level learnt from quiet samples is precise: the first noisy ones move it little
    assert quiet(100.0) < 0.5 * math.sqrt(4e-4 / 100.0)
    with pytest.raises(ConfigError, match="random-walk"):
        RandomWalkGain(0.0)


def test_a_contact_that_opens_and_closes_gives_no_jump():
    """Off the surface the spring term is zero; the filters run on, so re-entry is smooth."""
    fusion = DeflectionFusion(FusionDesign(), T, K_HAT)
    k = 18000.0
    for _ in range(300):
        fusion.update(-5.0, -5.0 / k)
    fused = [fusion.update(0.0, 2e-4) for _ in range(300)]  # lifted off: the reading is 0
    assert abs(fused[-1]) < 0.05
    back = [fusion.update(f, f / k) for f in np.linspace(-0.1, -5.0, 50)]
    assert np.abs(np.diff(back)).max() < 0.5  # no restart from a single sample
    assert back[-1] == pytest.approx(-5.0, abs=0.3)


def test_bad_input_is_refused_with_a_clear_error():
    fusion = DeflectionFusion(FusionDesign(), T, K_HAT, n_mates=1)
    with pytest.raises(InvalidState, match="friction regressors"):
        fusion.update(-5.0, -1e-4, 0.0, [])
    with pytest.raises(InvalidState, match="finite"):
        fusion.update(-5.0, float("nan"), 0.0, [0.0])
    with pytest.raises(ConfigError, match="offset_time_constant"):
        FusionDesign(offset_time_constant=-1.0)
    with pytest.raises(ConfigError, match="window"):
        FusionDesign(window=1)
    with pytest.raises(ConfigError, match="k_s"):
        DeflectionFusion(FusionDesign(), T, 0.0)


# --------------------------------------------------------------------------- slip direction
N_Z = [0.0, 0.0, 1.0]


def test_slip_direction_is_the_slip_while_sliding_and_holds_while_stuck():
    slip = SlipDirection(0.3)
    depth = 1e-3  # δ = 0.3 mm
    for _ in range(50):
        s = slip.update([0.01, 0.0, 0.005], N_Z, depth, T)  # normal part ignored
    assert s == pytest.approx([1.0, 0.0, 0.0])
    for _ in range(100):
        s = slip.update([0.0, 0.0, 0.0], N_Z, depth, T)
    assert s == pytest.approx([1.0, 0.0, 0.0])  # stuck: the load of the last slip stays
    s = slip.update([-0.3e-3 / T * 0.5, 0.0, 0.0], N_Z, depth, T)  # back by δ/2
    assert s[0] == pytest.approx(0.5)
    for _ in range(30):  # 0.6 mm back: past the other side of the anchor
        s = slip.update([-0.01, 0.0, 0.0], N_Z, depth, T)
    assert s == pytest.approx([-1.0, 0.0, 0.0])


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.tuples(*[st.floats(-0.05, 0.05, allow_nan=False)] * 3), min_size=1, max_size=40),
    st.floats(1e-5, 2e-3),
)
def test_slip_direction_stays_in_the_unit_disc_of_the_tangent_plane(velocities, depth):
    slip = SlipDirection(0.3)
    n = [0.6, 0.0, 0.8]
    for v in velocities:
        s = slip.update(list(v), n, depth, T)
        assert math.hypot(*s) <= 1.0 + 1e-12
        assert abs(sum(a * b for a, b in zip(s, n, strict=True))) < 1e-12


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), 1e200, -1e300])
def test_an_absurd_reading_is_refused_and_the_model_carries_on(bad):
    k = 3.0 * K_HAT
    fusion = DeflectionFusion(FusionDesign(), T, K_HAT)
    assert math.isnan(fusion.update(bad, -5.0 / k))  # nothing known yet: a dropout
    assert fusion.rejected
    for _ in range(300):
        fusion.update(-5.0, -5.0 / k)
    before = dict(fusion.parameters)
    # a 50-tick dropout or spike while pressing deeper: the deflection model follows the encoders
    fused = [fusion.update(bad, -8.0 / k) for _ in range(50)]
    assert fusion.rejected
    assert fusion.rejected_count == 51
    assert all(math.isfinite(x) for x in fused)
    assert fused[-1] == pytest.approx(-8.0, abs=0.5)
    assert fusion.parameters == before  # the fit never saw the bad readings
    after = [fusion.update(-8.0, -8.0 / k) for _ in range(10)]
    assert not fusion.rejected
    assert after[-1] == pytest.approx(-8.0, abs=0.3)


@pytest.mark.parametrize("noise_source", ["window", "estimate"])
def test_the_compiled_kernel_gives_the_reference_reading(noise_source):
    """wbc.force_control.kernels.fusion_update against the Python path over 3000 ticks.

    A mate's friction, the contact opening and closing, dropouts and a spike, a restart: the
    fused reading, its variance, the noise estimate and the fit agree to 1e-10 (relative).
    """
    pytest.importorskip("numba")
    n = 3000
    gap, rate, fric, _, y = _contact(n, seed=4, sigma=1.0)
    gap = gap.copy()
    gap[1200:1300] = 2e-4  # off the surface for 0.2 s
    y = y.copy()
    y[500] = np.nan
    y[1700] = 5e4
    y[2100:2110] = np.nan
    design = FusionDesign(noise_source=noise_source)
    ref = DeflectionFusion(design, T, K_HAT, n_mates=1, compiled=False)
    fast = DeflectionFusion(design, T, K_HAT, n_mates=1, compiled=True)
    rng = np.random.default_rng(5)
    for i in range(n):
        if i == 2500:
            ref.restart()
            fast.restart()
        variance = None if i % 3 == 0 else float(rng.uniform(0.1, 2.0))
        a = ref.update(y[i], gap[i], rate[i], [fric[i]], variance)
        b = fast.update(y[i], gap[i], rate[i], [fric[i]], variance)
        assert math.isnan(a) == math.isnan(b)
        if not math.isnan(a):
            assert abs(a - b) <= 1e-10 * (1.0 + abs(a))
        assert ref.rejected == fast.rejected
        assert ref.rejected_count == fast.rejected_count
        for u, v in (
            (ref.output_variance, fast.output_variance),
            (ref.noise_variance, fast.noise_variance),
            (ref.fused, fast.fused),
            (ref.normal_force(gap[i]), fast.normal_force(gap[i])),
        ):
            assert u == v or abs(u - v) <= 1e-10 * (1.0 + abs(u))
    p, q = ref.parameters, fast.parameters
    for key in ("stiffness_N_per_m", "damping_N_s_per_m", "offset_N"):
        assert abs(p[key] - q[key]) <= 1e-10 * (1.0 + abs(p[key]))
    assert np.allclose(p["friction"], q["friction"], rtol=1e-10, atol=1e-12)


def test_the_compiled_kernel_refuses_what_the_reference_refuses():
    pytest.importorskip("numba")
    fusion = DeflectionFusion(FusionDesign(), T, K_HAT, compiled=True)
    with pytest.raises(InvalidState, match="finite"):
        fusion.update(-5.0, math.nan, 0.0)
    with pytest.raises(InvalidState, match="regressors"):
        fusion.update(-5.0, -1e-3, 0.0, [1.0])
