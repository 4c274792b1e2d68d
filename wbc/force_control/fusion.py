"""Deflection fusion: the sensor calibrates a contact model on line, the encoders drive it.

A channel's reading is modelled from the contact's deflection (docs/design.md §10.9) as

    y_k ≈ α k̂_s g_k + τ_d k̂_s ġ_k + Σ_j μ_j N̂_j (n · ŝ_j) + b_k

with g the signed gap [m] of the contact geometry to the known surface (negative when pressing
in), computed from the encoders through the controller's kinematics; α = k/k̂_s the stiffness
ratio, τ_d = c/k̂_s [s], n the channel normal, N̂_j = α_j k̂_j |g_j| [N] the normal force of each
other contact j the same sensor holds, ŝ_j its slip direction (:class:`SlipDirection`, an
elasto-plastic stiction model that keeps the load of the last slip while the mate sticks), and b
an offset [N] for what the model leaves out (stiction in other directions, surface-position
errors, sensor bias).

The fused reading is a complementary filter, the low-passed reading plus the high-passed model:

    ŷ_k = L[y]_k + θᵀ (h_k − L[h]_k),   θ = [α, τ_d, μ_j …],   h = [k̂_s g, k̂_s ġ, N̂_j (n · ŝ_j) …],

with one first-order low-pass L, so ŷ has no steady bias against the sensor whatever θ is. L is
the Kalman filter of a random-walk offset seen through the sensor noise R_k
(:class:`RandomWalkGain`; ``offset_time_constant`` sets the walk's intensity). θ is fitted on the
high-passed pair (y − L[y], h − L[h]) by a Kalman filter with a slow random walk; R_k is the
sample variance of the last ``window`` residuals of that fit, or (``noise_source: estimate``)
the variance the reading comes with, floored at ``noise_floor``. Off the surface (g > 0) the spring
term is zero and both filters run on, so a contact that opens and closes again gives no jump.

With a six-axis sensor (:mod:`wbc.force_control.wrench_estimation`) the reading a channel
hands the fusion is already its own contact's normal force, resolved from the wrench: the
channel then has no mates (no friction regressors) and the fusion fuses the per-contact normal
force rather than the mixed reading n · (F₁ + F₂) of a force-sum sensor, and its variance
(the estimator's) can stand for R_k.

The variance of the fused reading (:attr:`DeflectionFusion.output_variance`). For fixed θ the
low-passed pair gives the offset b̂ = L[y] − θᵀL[h] = L[y − θᵀh]: the very Kalman filter of a
random-walk offset observed as y − θᵀh through noise R_k, so its error variance is that filter's
a-posteriori variance P_b. The fused reading ŷ = b̂ + θᵀh estimates the noise-free reading; to
first order in the parameter error δθ (covariance P_θ of the fit), ŷ moves by
(h − L[h])ᵀ δθ, so

    var(ŷ) ≈ P_b + (h − L[h])ᵀ P_θ (h − L[h])

(the cross-covariance of b̂ and θ neglected). A tick whose reading is refused has the model alone:
P_b grows by the walk's intensity, as in the filter's prediction. This error is slow (the
low-pass's time constant), not white: a force controller that uses it as its measurement
variance trusts the fused reading accordingly.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum
from itertools import repeat
from operator import add, mul, sub
from typing import Any

import numpy as np

from wbc import kernels
from wbc.errors import ConfigError, InvalidState
from wbc.force_control import kernels as fk
from wbc.force_control.noise import WindowedVariance

__all__ = ["DeflectionFusion", "FusionDesign", "FusionNoise", "RandomWalkGain", "SlipDirection"]


class FusionNoise(StrEnum):
    """Where the fusion's sensor-noise variance R_k comes from."""

    WINDOW = "window"  #: sample variance of the last ``window`` fit residuals
    ESTIMATE = "estimate"  #: the variance supplied with each reading (floored)


@dataclass(frozen=True)
class FusionDesign:
    """Design of a channel's deflection fusion.

    Attributes:
        offset_time_constant: steady time constant of the offset low-pass at the noise level
            ``reference_variance`` [s]; it scales with √(R_k / reference_variance).
        parameter_time_constant: the same for the stiffness ratio and the friction coefficients
            [s] (properties of the surfaces: slower).
        force_scale: typical size of the regressors k̂_s g and N̂_j (n · ŝ_j) [N], which turns the
            parameters' time constant into their random-walk intensity.
        reference_variance: sensor noise variance the time constants refer to [N²].
        stiffness_ratio_std: prior std of α around 1 (the controller's k̂_s).
        damping_time_std: prior std of the contact damping over k̂_s, c / k̂_s, around 0 [s].
        contact_offset_std: how far from zero the reading may sit at zero deflection [N]; the
            first ``window`` samples in contact fit α through the origin with this uncertainty
            (a spring contact on a known surface reads no force at zero deflection).
        friction_std: prior std of each mate's friction coefficient around 0.
        presliding: pre-sliding displacement over penetration depth, δ / depth
            (:class:`SlipDirection`; ≈ μ for a stiction spring as stiff as the contact).
        window: residuals in the on-line noise-variance estimate.
        initial_variance: noise variance assumed until the window is full [N²] (the paper's
            static 0.6).
        noise_floor: lower bound of the noise variance [N²].
        reading_range: readings beyond ±reading_range [N] (and non-finite ones) are refused: the
            fit skips them and the fused reading is the model's alone (the encoders carry it
            through a dropout or a spike).
        noise_source: where the sensor noise R_k comes from: ``window`` (default: the sample
            variance of the last ``window`` residuals) or ``estimate`` (the variance passed with
            each reading, ``update(…, variance=…)``, floored at ``noise_floor``, and at
            ``initial_variance`` until ``window`` readings are in: the contact-force estimator's;
            a tick without one falls back to the window).
    """

    offset_time_constant: float = 3.0
    parameter_time_constant: float = 60.0
    force_scale: float = 10.0
    reference_variance: float = 100.0
    stiffness_ratio_std: float = 3.0
    damping_time_std: float = 0.05
    contact_offset_std: float = 0.5
    friction_std: float = 0.5
    presliding: float = 0.3
    window: int = 50
    initial_variance: float = 0.6
    noise_floor: float = 1e-2
    reading_range: float = 1000.0
    noise_source: FusionNoise = FusionNoise.WINDOW

    def __post_init__(self) -> None:
        for name in (
            "offset_time_constant",
            "parameter_time_constant",
            "force_scale",
            "reference_variance",
            "stiffness_ratio_std",
            "damping_time_std",
            "contact_offset_std",
            "friction_std",
            "presliding",
            "initial_variance",
            "noise_floor",
            "reading_range",
        ):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0.0):
                raise ConfigError(
                    f"fusion {name} must be a positive number, got {value}", field=name
                )
        if int(self.window) != self.window or self.window < 2:
            raise ConfigError(
                f"fusion window must be an integer ≥ 2, got {self.window}", field="window"
            )
        try:
            object.__setattr__(self, "noise_source", FusionNoise(self.noise_source))
        except ValueError:
            allowed = ", ".join(repr(m.value) for m in FusionNoise)
            raise ConfigError(
                f"unknown value {self.noise_source!r}; allowed: {allowed}", field="noise_source"
            ) from None


class RandomWalkGain:
    """Gain of the Kalman filter of a random-walk level seen through white noise.

    The level walks by ``q`` [N²] per tick; each call takes the noise variance R_k [N²] of the
    new sample and returns the gain K_k = P⁻/(P⁻ + R_k), P⁻ the predicted variance of the level
    [N²]. The first sample defines the level (K = 1); the next ones are averaged (K ≈ 1/k, the
    running mean) until the walk takes over. At a constant R the gain settles at
    K_∞ ≈ √(q / R) (q ≪ R), a time constant ∝ √R. When R_k changes, the gain follows through P:
    a level learnt from quiet samples is precise, so noisier ones move it little until the walk
    has grown its variance again (seconds, at the fusion's q), and quieter ones after noisy ones
    move it at once.

    Args:
        q: random-walk intensity per tick [N²] (> 0).
    """

    def __init__(self, q: float) -> None:
        if not (math.isfinite(q) and q > 0.0):
            raise ConfigError(f"random-walk intensity must be > 0 [N²], got {q}", field="q")
        self.q = float(q)
        self.reset()

    @classmethod
    def with_time_constant(cls, T: float, time_constant: float, variance: float) -> RandomWalkGain:
        """The walk whose steady gain √(q / R) is T / ``time_constant`` at R = ``variance``.

        Args:
            T: sample period [s].
            time_constant: steady time constant at that noise level [s].
            variance: the noise level it refers to [N²].
        """
        return cls((T / time_constant) ** 2 * variance)

    def reset(self) -> None:
        """No sample yet: the next one defines the level."""
        self.variance = math.inf  # of the level after the last sample [N²]

    def __call__(self, R: float) -> float:
        """The gain for a sample of noise variance ``R`` [N²]."""
        if math.isinf(self.variance):
            self.variance = R
            return 1.0
        var = self.variance + self.q
        gain = var / (var + R)
        self.variance = var * (1.0 - gain)
        return gain


class SlipDirection:
    """The direction friction drags a contact along, from an elasto-plastic stiction model.

    The contact point's tangential displacement z from its stiction anchor grows with the
    tangential velocity, ż = v_t, and is dragged along once |z| reaches the pre-sliding
    displacement δ = ``ratio`` · depth (a stiction spring as stiff as the contact, as in the
    plant, holds μ N at δ = μ · depth). The friction direction is s = z / δ, |s| ≤ 1: the slip
    direction while sliding, and while stuck, whatever load built up before (a stuck contact still
    carries the friction of its last slip).

    Args:
        ratio: δ / penetration depth (≈ the friction coefficient; > 0).
    """

    def __init__(self, ratio: float) -> None:
        if not (math.isfinite(ratio) and ratio > 0.0):
            raise ConfigError(f"pre-sliding ratio must be > 0, got {ratio}", field="presliding")
        self.ratio = float(ratio)
        self.reset()

    def reset(self) -> None:
        """No stiction load: z = 0."""
        self.z = [0.0, 0.0, 0.0]
        self.s = [0.0, 0.0, 0.0]

    def update(
        self, velocity: Sequence[float], normal: Sequence[float], depth: float, dt: float
    ) -> list[float]:
        """Advance by ``dt`` [s]; return s (world, in the tangent plane, |s| ≤ 1).

        Args:
            velocity: world velocity of the contact point [m/s].
            normal: unit surface normal (world).
            depth: penetration depth [m] (≥ 0).
            dt: time step [s].
        """
        delta = self.ratio * depth if depth > 1e-7 else self.ratio * 1e-7
        v0, v1, v2 = velocity
        n0, n1, n2 = normal
        z0, z1, z2 = self.z
        vn = v0 * n0 + v1 * n1 + v2 * n2
        zn = z0 * n0 + z1 * n1 + z2 * n2
        z0 = z0 - zn * n0 + dt * (v0 - vn * n0)
        z1 = z1 - zn * n1 + dt * (v1 - vn * n1)
        z2 = z2 - zn * n2 + dt * (v2 - vn * n2)
        size = math.sqrt(z0 * z0 + z1 * z1 + z2 * z2)
        if size > delta:  # sliding: the anchor is dragged along
            scale = delta / size
            z0, z1, z2 = z0 * scale, z1 * scale, z2 * scale
        self.z = [z0, z1, z2]
        self.s = [z0 / delta, z1 / delta, z2 / delta]
        return self.s


class DeflectionFusion:
    """Per-channel fusion of the force reading with the contact model (module docstring).

    Args:
        design: the fusion design.
        T: control period [s].
        k_s: the controller's stiffness k̂_s of this contact [N/m].
        n_mates: number of other contacts whose friction this channel's sensor also carries.
        compiled: run the tick in the compiled kernel (:func:`wbc.force_control.kernels.
            fusion_update`); None: :func:`wbc.kernels.compiled`. False is the Python reference.
    """

    def __init__(
        self,
        design: FusionDesign,
        T: float,
        k_s: float,
        n_mates: int = 0,
        *,
        compiled: bool | None = None,
    ) -> None:
        if not (T > 0.0 and k_s > 0.0):
            raise ConfigError(f"fusion needs T > 0 and k_s > 0, got T={T}, k_s={k_s}")
        if int(n_mates) != n_mates or n_mates < 0:
            raise ConfigError(f"fusion n_mates must be an integer ≥ 0, got {n_mates}")
        self.design = design
        self.T = float(T)
        self.k_s = float(k_s)
        self.n_mates = int(n_mates)
        R_ref = design.reference_variance
        self._offset_gain = RandomWalkGain.with_time_constant(
            self.T, design.offset_time_constant, R_ref
        )
        # parameters: a random walk on a regressor of size h seen through noise R moves the fit
        # by ≈ √(Q h²/R) of each residual; that is T/τ at R_ref for Q = (T/τ)² R_ref / h²
        self._q = (self.T / design.parameter_time_constant) ** 2 * R_ref / design.force_scale**2
        self._prior = [design.stiffness_ratio_std, design.damping_time_std]
        self._prior += [design.friction_std] * n_mates
        self._noise = WindowedVariance(design.window, design.noise_floor, design.initial_variance)
        self._supplied_noise = design.noise_source is FusionNoise.ESTIMATE
        self.compiled = kernels.compiled() if compiled is None else bool(compiled)
        if self.compiled:
            kernels.warm_up()
            n = len(self._prior)
            self._par = np.array(
                [
                    self.k_s,
                    self._q,
                    self._offset_gain.q,
                    design.reading_range,
                    design.window,
                    design.noise_floor,
                    design.initial_variance,
                    design.contact_offset_std,
                    1.0 if self._supplied_noise else 0.0,
                    n,
                ]
            )
            self._lay = fk.fusion_layout(n, design.window)
            self._state = np.zeros(self._lay["size"][1])
            self._inp = np.zeros(4 + self.n_mates)
            self._read_at = np.array(
                [fk.FS_FUSED, fk.FS_OUTPUT_VAR, fk.FS_REJECTED, fk.FS_REJECTED_COUNT, fk.FS_STARTED]
            )
        self.reset()

    def reset(self) -> None:
        """Forget the fit: α = 1, no friction, no offset."""
        n = len(self._prior)
        self._theta = [1.0] + [0.0] * (n - 1)
        self._P = [[self._prior[i] ** 2 if i == j else 0.0 for j in range(n)] for i in range(n)]
        self._offset = 0.0
        self._offset_gain.reset()
        self._y_low = 0.0
        self._h_low = [0.0] * n
        self._noise.reset()
        self._R = self._noise.variance
        self._fused = 0.0
        self._started = False
        self._h_rel: list[float] = [0.0] * n  # h − L[h] of the last tick
        self._stale = 0  # refused readings since the last accepted one
        self.rejected = False  # the last reading was refused
        self.rejected_count = 0
        self._calibration = [0, 0.0, 0.0, 0.0]  # samples, Σ y h₀, Σ h₀², Σ h₀
        if self.compiled:  # the same start in the kernel's state
            st = self._state
            st[:] = 0.0
            a, b = self._lay["theta"]
            st[a:b] = self._theta
            a, b = self._lay["P"]
            st[a:b] = [x for row in self._P for x in row]
            st[fk.FS_GAIN_VAR] = math.inf
            st[fk.FS_R] = st[fk.FS_NOISE_VAR] = self._noise.variance
            st[fk.FS_OUTPUT_VAR] = math.inf
            self._out_var = math.inf

    def restart(self) -> None:
        """Keep the fit (stiffness, damping, friction), restart the filters at the next sample.

        For a contact taken up again (possibly on a surface that moved): the next fused reading
        is that sample, and the model's high-passed part grows from there.
        """
        self._started = False
        self._offset_gain.reset()
        self._noise.reset()
        if self.compiled:
            st = self._state
            st[fk.FS_STARTED] = 0.0
            st[fk.FS_GAIN_VAR] = math.inf
            st[fk.FS_NOISE_N : fk.FS_NOISE_VAR] = 0.0  # the window's counters and sums
            st[fk.FS_NOISE_VAR] = self._noise.variance
            a, b = self._lay["buf"]
            st[a:b] = 0.0
            st[fk.FS_OUTPUT_VAR] = self._out_var = math.inf

    def _sync(self) -> None:
        """The compiled state's fit and filters into the reference attributes (for reading)."""
        st = self._state
        a, b = self._lay["theta"]
        self._theta = st[a:b].tolist()
        self._offset = float(st[fk.FS_OFFSET])
        self._R = float(st[fk.FS_R])

    @property
    def parameters(self) -> dict[str, Any]:
        """The fit: stiffness [N/m], damping [N·s/m], offset [N], mates' friction coefficients."""
        if self.compiled:
            self._sync()
        th = self._theta
        return {
            "stiffness_N_per_m": th[0] * self.k_s,
            "damping_N_s_per_m": th[1] * self.k_s,
            "offset_N": self._offset,
            "friction": list(th[2:]),
        }

    @property
    def noise_variance(self) -> float:
        """The reading's noise variance around the model used on the last tick, R_k [N²]."""
        if self.compiled:
            st = self._state
            return float(st[fk.FS_R] if self._supplied_noise else st[fk.FS_NOISE_VAR])
        return self._R if self._supplied_noise else self._noise.variance

    @property
    def output_variance(self) -> float:
        """Variance of the last fused reading [N²]: P_b + (h − L[h])ᵀ P_θ (h − L[h]).

        See the module docstring; inf before the first reading.
        """
        if self.compiled:
            return self._out_var
        d = self._h_rel
        P = self._P
        spread = sum(d[i] * sum(map(mul, P[i], d)) for i in range(len(d)))
        return self._offset_gain.variance + self._stale * self._offset_gain.q + spread

    @property
    def fused(self) -> float:
        """The last fused reading [N]."""
        return self._fused

    def normal_force(self, gap: float) -> float:
        """The normal force magnitude the fitted deflection model gives at ``gap`` [N] (≥ 0)."""
        alpha = float(self._state[fk.FS_SCALARS]) if self.compiled else self._theta[0]
        return -alpha * self.k_s * gap if gap < 0.0 else 0.0

    def update(
        self,
        f_measured: float,
        gap: float,
        gap_rate: float = 0.0,
        friction: Sequence[float] = (),
        variance: float | None = None,
    ) -> float:
        """One tick: fit on the reading, return the fused reading [N] (docs/design.md §1 signs).

        Args:
            f_measured: sensor reading [N] (pressing negative).
            gap: signed gap of the contact geometry to its surface [m] (negative pressing in).
            gap_rate: its rate ġ = ϑ [m/s].
            friction: per mate j, its friction regressor N̂_j (n · ŝ_j) [N].
            variance: the reading's stated noise variance [N²] (the contact-force estimator's);
                R_k with ``noise_source: estimate`` (floored), otherwise ignored. None, or not a
                finite number ≥ 0: not given (the window's estimate stands in).

        A non-finite or out-of-range ``f_measured`` is refused (``rejected``): the fit skips it
        and the model alone gives the fused reading.

        Raises:
            InvalidState: non-finite model input, or not one friction regressor per mate.
        """
        if len(friction) != self.n_mates:
            raise InvalidState(
                f"fusion expects {self.n_mates} friction regressors, got {len(friction)}"
            )
        if self.compiled:
            return self._update_compiled(f_measured, gap, gap_rate, friction, variance)
        # the spring pushes only while pressed in: off the surface the model keeps the friction
        # of the mates (a wrist sensor still feels it) and the offset, and the filters run on
        pressed = gap < 0.0
        h = [self.k_s * gap if pressed else 0.0, self.k_s * gap_rate if pressed else 0.0]
        h += friction
        if not (math.isfinite(gap) and math.isfinite(gap_rate) and all(map(math.isfinite, h))):
            raise InvalidState(
                f"fusion model input must be finite, got gap={gap}, rate={gap_rate}, h={h}"
            )
        th = self._theta
        self.rejected = not (
            math.isfinite(f_measured) and abs(f_measured) <= self.design.reading_range
        )
        if self.rejected:  # dropout or spike: the model alone, the fit untouched
            self.rejected_count += 1
            if not self._started:
                return math.nan  # nothing known yet: a dropout for the controller too
            self._stale += 1
            self._h_rel = list(map(sub, h, self._h_low))
            self._fused = self._offset + sum(map(mul, th, h))
            return self._fused
        n = len(h)
        if not self._started:  # the filters start on the first sample: no start-up jump
            self._y_low = float(f_measured)
            self._h_low = list(h)
            self._started = True
        # residual of the high-passed reading against the high-passed model
        y_high = f_measured - self._y_low
        h_high = list(map(sub, h, self._h_low))
        residual = y_high - sum(map(mul, th, h_high))
        R = self._noise.update(residual)
        if self._supplied_noise and variance is not None and 0.0 <= variance < math.inf:
            # until a window of residuals is in (the first contact calibrates α), the design's
            # initial variance is a floor as in the window mode: the model is not fitted yet
            floor = self.design.noise_floor if self._noise.full else self.design.initial_variance
            R = max(float(variance), floor)
        self._R = R
        self._stale = 0
        P = self._P
        cal = self._calibration
        calibrating = cal[0] < self.design.window
        h_fit = h_high
        if calibrating:  # first contact: α through the origin; the Kalman step leaves it alone
            cal[0] += 1
            cal[1] += f_measured * h[0]
            cal[2] += h[0] * h[0]
            cal[3] += h[0]
            h_fit = [0.0, *h_high[1:]]
        # the surface parameters: Kalman step on the high-passed pair
        q = self._q
        for i in range(n):
            P[i][i] += q
        Ph = [sum(map(mul, row, h_fit)) for row in P]
        inv_S = 1.0 / (sum(map(mul, h_fit, Ph)) + R)
        for i in range(n):
            Ki = Ph[i] * inv_S
            th[i] += Ki * residual
            neg = -Ki  # p + (−K)·ph rounds exactly like p − K·ph
            P[i] = list(map(add, P[i], map(mul, repeat(neg), Ph)))
        if calibrating and cal[0] == self.design.window and cal[2] > 0.0:
            mean_h = abs(cal[3]) / cal[0]
            # the fit through the origin is as good as the offset assumption and the noise
            var = (self.design.contact_offset_std**2 + R / cal[0]) / mean_h**2
            if var < P[0][0]:
                th[0] = cal[1] / cal[2]
                P[0] = [var] + [0.0] * (n - 1)
                for i in range(1, n):
                    P[i][0] = 0.0
        # the low-pass half: reading and regressors through the same filter, the Kalman gain of a
        # random-walk offset (the running mean of the first samples, then faster when quiet)
        low = self._offset_gain(R)
        self._y_low += low * y_high
        self._h_low = list(map(add, self._h_low, map(mul, repeat(low), h_high)))
        self._offset = self._y_low - sum(map(mul, th, self._h_low))
        self._h_rel = list(map(sub, h, self._h_low))  # for output_variance
        self._fused = self._offset + sum(map(mul, th, h))
        return self._fused

    def _update_compiled(
        self,
        f_measured: float,
        gap: float,
        gap_rate: float,
        friction: Sequence[float],
        variance: float | None,
    ) -> float:
        """:meth:`update` in the compiled kernel (same arguments, same reading)."""
        inp = self._inp
        inp[0] = f_measured
        inp[1] = gap
        inp[2] = gap_rate
        inp[3] = math.nan if variance is None else variance
        if self.n_mates:
            inp[4:] = friction
        code = fk.fusion_update(self._par, inp, self._state)
        if code == fk.FUSION_BAD_MODEL:
            raise InvalidState(
                f"fusion model input must be finite, got gap={gap}, rate={gap_rate}, "
                f"friction={list(friction)}"
            )
        if code != fk.OK:
            raise InvalidState(f"noise estimator sample must be finite (reading {f_measured!r})")
        fused, out_var, rejected, count, started = self._state[self._read_at].tolist()
        if rejected and not started:
            fused = math.nan  # nothing known yet: a dropout for the controller too
        else:
            self._fused = fused
        self._out_var = out_var
        self.rejected = rejected != 0.0
        self.rejected_count = int(count)
        return fused
