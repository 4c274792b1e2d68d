"""Active Observer (AOB) force control (docs/design.md §10.4).

A Kalman estimator on x = [f, ḟ, p, …] where p [m/s²] is the input-referred equivalent
disturbance (the *active state*), full-state feedback on [f̂, ḟ̂] and feed-forward cancellation
of p̂:

u_k = r_k − L [f̂_k, ḟ̂_k]ᵀ − p̂_k,   r_k = L_c f_d,k,   f*_k = u_k − K_v ϑ_k   [m/s²].

Update order per tick (docs/design.md §10.5): predict x̂⁻ = Φ_n x̂ + Γ_n r_{k−1}; noise estimate R_k
(sample variance of the last 50 force samples, floored; or, with ``noise_source: estimate``, the
variance the reading comes with, floored); Kalman gain (steady-state from the DARE,
or one Riccati step); correct with the force innovation; control.

The closed-loop prediction matrix is Φ_n = [[Φ − ΓL, 0], [0, Φ_p]] = Φ_a − Γ_a [L, 1, 0…]:
the estimated disturbance is *not* fed through the force states a second time (putting Γ in the
top-right block biases the steady state and destabilises at 1.5× stiffness; the regression test
keeps it out). The equivalent ``Prediction.INPUT`` form predicts with the applied input,
x̂⁻ = Φ_a x̂ + Γ_a u_{k−1}.
"""

from __future__ import annotations

import math
import operator
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

import numpy as np
from numpy.typing import NDArray

from wbc.errors import ConfigError
from wbc.force_control.base import (
    ContactLossDesign,
    ForceControllerBase,
    ForceControllerStatus,
    ReadingGuardDesign,
)
from wbc.force_control.design import augmented_model, reference_feedback, steady_state_kalman
from wbc.force_control.noise import WindowedVariance
from wbc.force_control.state_feedback import check_reference_model

__all__ = ["AOBController", "AOBDesign", "KalmanGain", "NoiseSource", "Prediction"]

#: steady-state mode: the DARE gain is solved once (and cached) at grid points of R with this many
#: points per decade, and interpolated linearly in log R between them
_GRID_PER_DECADE = 4

#: steady-state mode: grid points 0 … _GRID_POINTS − 1 (R_floor up to 10⁷ R_floor) are solved at
#: construction, further ones (a noise level beyond that) the first time they are needed
_GRID_POINTS = 7 * _GRID_PER_DECADE + 1

#: the precomputed grids, shared by the controllers of one model (Φ_a, C_a, Q, R_floor): a
#: pure function of it; None marks a grid point whose DARE has no stabilising solution
_GRIDS: dict[tuple, tuple[tuple[float, ...] | None, ...]] = {}

#: innovations the gate's scale averages over (and sees before it refuses anything)
_GATE_WINDOW = 50


class KalmanGain(StrEnum):
    """How the Kalman gain is computed."""

    STEADY = "steady"  #: from the DARE, on a log grid of R_k (4 per decade), interpolated
    TIME_VARYING = "time_varying"  #: one Riccati step per tick with Q and R_k


class NoiseSource(StrEnum):
    """Where R_k comes from: the windowed variance of a signal, or the reading's own variance."""

    MEASUREMENT = "measurement"  #: window on the raw force samples (the paper's choice)
    INNOVATION = "innovation"  #: window on the innovation y − C x̂⁻ (not biased by steps)
    #: the variance passed with each reading (``update(…, variance=…)``: the contact-force
    #: estimator's, or a fusion's), floored at R_floor (and at R0 while the window fills); a
    #: tick without one falls back to the window on the innovation
    ESTIMATE = "estimate"


class Prediction(StrEnum):
    """Form of the prediction step (both are exact when the command is applied unclipped)."""

    CLOSED_LOOP = "closed_loop"  #: x̂⁻ = Φ_n x̂ + Γ_n r_{k−1} (docs/design.md §10.5 step 4)
    INPUT = "input"  #: x̂⁻ = Φ_a x̂ + Γ_a u_{k−1}


def _enum(cls: type[StrEnum], value: Any, name: str) -> StrEnum:
    try:
        return cls(value)
    except ValueError:
        allowed = ", ".join(repr(m.value) for m in cls)
        raise ConfigError(f"unknown value {value!r}; allowed: {allowed}", field=name) from None


@dataclass(frozen=True)
class AOBDesign:
    """Design of the Active Observer controller (defaults: docs/design.md §10.6).

    t_s: reference-model settling time [s] (default 0.23); criterion: band (default 0.02).
    K_v: velocity damping [1/s] (default 50; widens the stable stiffness range to ≥ 3×).
    order: N of AOB-N, the number of disturbance states (default 1).
    q: diagonal of Q_k, (q_F [N²], q_Fdot [(N/s)²], q_p [(m/s²)²], …) of length 2 + order
        (default (0, 0, 1)); q_p is the tuning knob (larger = faster active state, more noise).
    R0: measurement-noise variance [N²] used before the window fills, or always when
        ``noise_window`` is None (default 0.6, the paper's static value).
    noise_window: samples in the R_k window (default 50); None keeps R = R0 fixed.
    R_floor: lower bound of R_k [N²] (default 1e-2).
    kalman: KalmanGain.STEADY (default) or TIME_VARYING (strings accepted).
    noise_source: NoiseSource.MEASUREMENT (default), INNOVATION, or ESTIMATE (R_k is the
        variance supplied with each reading, floored at R_floor, and at R0 until the window has
        seen ``noise_window`` readings; the window on the innovation stands in on ticks that
        come without one).
    prediction: Prediction.CLOSED_LOOP (default) or INPUT.
    contact_loss: see ContactLossDesign (None disables it).
    reading_guard: which readings are refused outright (ReadingGuardDesign: range, frozen).
    innovation_gate: a reading whose innovation exceeds this many times its running RMS (over
        the last ≈ 50 innovations, each clipped at the gate) and ``innovation_floor`` [N] is
        refused (default 12 and 20 N: far outside sensor noise, sliding included; None disables the
        gate). After
        ``gate_ticks`` refusals in a row (default 5) the reading is believed: the estimate
        restarts from it (a real jump, e.g. an impact). A refused reading leaves the estimate
        at its prediction and the noise window untouched.
    """

    t_s: float = 0.23
    criterion: float = 0.02
    K_v: float = 50.0
    order: int = 1
    q: tuple[float, ...] = (0.0, 0.0, 1.0)
    R0: float = 0.6
    noise_window: int | None = 50
    R_floor: float = 1e-2
    kalman: KalmanGain = KalmanGain.STEADY
    noise_source: NoiseSource = NoiseSource.MEASUREMENT
    prediction: Prediction = Prediction.CLOSED_LOOP
    contact_loss: ContactLossDesign | None = field(default_factory=ContactLossDesign)
    reading_guard: ReadingGuardDesign = field(default_factory=ReadingGuardDesign)
    innovation_gate: float | None = 12.0
    innovation_floor: float = 20.0
    gate_ticks: int = 5

    def __post_init__(self) -> None:
        check_reference_model(self.t_s, self.criterion, self.K_v)
        g = self.innovation_gate
        if g is not None and not (math.isfinite(g) and g > 0.0):
            raise ConfigError(f"must be > 0 [σ] or None, got {g!r}", field="innovation_gate")
        if not (math.isfinite(self.innovation_floor) and self.innovation_floor >= 0.0):
            raise ConfigError(
                f"must be a force ≥ 0 [N], got {self.innovation_floor!r}",
                field="innovation_floor",
            )
        gt = self.gate_ticks
        if isinstance(gt, bool) or not isinstance(gt, int) or gt < 1:
            raise ConfigError(f"must be an integer ≥ 1, got {gt!r}", field="gate_ticks")
        if isinstance(self.order, bool) or not isinstance(self.order, int) or self.order < 1:
            raise ConfigError(f"must be an integer ≥ 1, got {self.order!r}", field="order")
        q = tuple(float(x) for x in self.q)
        if len(q) != 2 + self.order:
            raise ConfigError(
                f"needs 2 + order = {2 + self.order} entries (q_F, q_Fdot, q_p…), got {len(q)}",
                field="q",
            )
        if not all(math.isfinite(x) and x >= 0.0 for x in q) or q[-1] <= 0.0:
            raise ConfigError(
                f"entries must be finite and ≥ 0, the last > 0; got {self.q!r}", field="q"
            )
        object.__setattr__(self, "q", q)
        for name in ("R0", "R_floor"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ConfigError(f"must be a variance > 0 [N²], got {v!r}", field=name)
        w = self.noise_window
        if w is not None and (isinstance(w, bool) or not isinstance(w, int) or w < 2):
            raise ConfigError(f"must be an integer ≥ 2 or None, got {w!r}", field="noise_window")
        object.__setattr__(self, "kalman", _enum(KalmanGain, self.kalman, "kalman"))
        object.__setattr__(
            self, "noise_source", _enum(NoiseSource, self.noise_source, "noise_source")
        )
        object.__setattr__(self, "prediction", _enum(Prediction, self.prediction, "prediction"))


class AOBController(ForceControllerBase):
    """AOB-N force controller for one contact channel.

    Public attributes (read-only by convention): Phi (2, 2), Gamma (2, 1) the force model;
    L (2,) and L_c the reference-model gains; Phi_a (n, n), Gamma_a (n, 1), C_a (1, n) the
    open-loop augmented model (n = 2 + order); Phi_n (n, n) the closed-loop prediction matrix;
    Q (n, n); K_ss (n,) the steady-state Kalman gain for R0. ``x_hat`` (n,) is a copy of the
    estimate [f̂ [N], ḟ̂ [N/s], p̂ [m/s²], …]. The per-tick arithmetic runs on Python floats.
    """

    def __init__(self, design: AOBDesign, T: float, k_s: float) -> None:
        super().__init__(design, T, k_s)
        self.design = design
        self.K_v = float(design.K_v)
        self.Phi, self.Gamma, self.L, self.L_c = reference_feedback(
            self.T, self.k_s, self.K_v, design.t_s, design.criterion
        )
        self.Phi_a, self.Gamma_a, self.C_a = augmented_model(self.Phi, self.Gamma, T, design.order)
        n = self.Phi_a.shape[0]
        self._n = n
        # feedback row of the full control u = r − L_full x̂, L_full = [L, 1, 0, …]
        self.L_full = np.zeros(n)
        self.L_full[:2] = self.L
        self.L_full[2] = 1.0
        self.Phi_n = self._closed_loop_prediction_matrix()
        self._closed_loop = design.prediction is Prediction.CLOSED_LOOP
        # the tick runs on Python floats (a 3-state update is dominated by numpy call overhead)
        Phi_pred = self.Phi_n if self._closed_loop else self.Phi_a
        self._pred_rows = tuple(tuple(row) for row in Phi_pred.tolist())
        self._g = tuple(self.Gamma_a[:, 0].tolist())
        self._Lf = tuple(self.L_full.tolist())
        self._noise_on_measurement = design.noise_source is NoiseSource.MEASUREMENT
        self._supplied_noise = design.noise_source is NoiseSource.ESTIMATE
        self._time_varying = design.kalman is KalmanGain.TIME_VARYING
        self.Q = np.diag(design.q)
        self.K_ss, P_prior = steady_state_kalman(self.Phi_a, self.C_a, self.Q, design.R0)
        self._P0 = P_prior - np.outer(self.K_ss, self.C_a @ P_prior)  # a-posteriori
        self._gain_cache: dict[int, tuple[float, ...]] = {}  # steady mode: R grid → K
        # steady mode: grid segment j → (K_j, K_{j+1} − K_j), the interpolation's two terms
        self._segments: dict[int, tuple[tuple[float, ...], tuple[float, ...]]] = {}
        if design.kalman is KalmanGain.STEADY and (
            design.noise_window is not None or self._supplied_noise
        ):
            self._precompute_grid()
        self._noise = (
            None
            if design.noise_window is None
            else WindowedVariance(design.noise_window, design.R_floor, design.R0)
        )
        self.reset()

    def _closed_loop_prediction_matrix(self) -> NDArray[np.float64]:
        """Return Φ_n = Φ_a − Γ_a [L, 1, 0, …] = [[Φ − ΓL, 0], [0, Φ_p]] (docs/design.md §10.4).

        The zero block keeps the estimated disturbance from being fed through the force states
        a second time (docs/design.md §10.4; the regression test overrides this to show the bias).
        """
        return self.Phi_a - self.Gamma_a @ self.L_full[None, :]

    # ----------------------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the estimate; the next tick initialises x̂ from its measurement."""
        super().reset()
        self._x = [0.0] * self._n
        self._P = self._P0.copy()
        self._K = tuple(self.K_ss.tolist())
        self._R = max(self.design.R0, self.design.R_floor)
        self._grid_index: int | None = None
        self._r_prev = 0.0
        self._u_prev = 0.0
        self._started = False
        self._p_snapshot = [0.0] * (self._n - 2)
        if self._noise is not None:
            self._noise.reset()
        self._gated = 0  # consecutive readings refused by the innovation gate
        self._gated_count = 0
        self._gate_samples = 0
        self._innov_var = 0.0  # running mean of the (clipped) squared innovation [N²]
        self._refused = False

    def set_saturated(self, saturated: bool) -> None:
        """While True, the active state is frozen (its correction is skipped)."""
        super().set_saturated(saturated)

    @property
    def x_hat(self) -> NDArray[np.float64]:
        """Return a copy of the estimate [f̂ [N], ḟ̂ [N/s], p̂ [m/s²], …], shape (2 + order,)."""
        return np.array(self._x)

    @property
    def noise_variance(self) -> float:
        """Return R_k [N²] used on the last tick."""
        return self._R

    @property
    def kalman_gain(self) -> tuple[float, ...]:
        """Return the Kalman gain K_k [f, ḟ, p, …] of the last correction (K_ss before one)."""
        return self._K

    def _initialise(self, f_measured: float, velocity: float) -> None:
        """Start the estimate at the measurement: f̂ = f, ḟ̂ = k̂_s ϑ; keep p̂ (frozen value)."""
        self._x = [float(f_measured), self.k_s * float(velocity), *self._p_snapshot]
        self._started = True
        self._gate_samples = 0  # the innovation gate learns the new contact's scale first
        self._innov_var = 0.0
        self._gated = 0

    def _gain(self) -> tuple[float, ...]:
        """Return the Kalman gain K_k for this tick (docs/design.md §10.5 step 3)."""
        d = self.design
        if self._time_varying:
            P_prior = self.Phi_a @ self._P @ self.Phi_a.T + self.Q
            K = P_prior[:, 0] / (P_prior[0, 0] + self._R)
            self._P = P_prior - np.outer(K, P_prior[0, :])
            self._K = tuple(K.tolist())
        elif self._noise is not None or self._supplied_noise:
            # steady-state gains on a log grid of R, linearly interpolated in log R: the DARE is
            # solved once per grid point (≈ 1.4 ms), a few times per run, never every tick
            x = _GRID_PER_DECADE * math.log10(self._R / d.R_floor)
            j = math.floor(x)
            w = x - j
            seg = self._segments.get(j)
            if seg is None:
                K_lo, K_hi = self._grid_gain(j), self._grid_gain(j + 1)
                seg = (K_lo, tuple([b - a for a, b in zip(K_lo, K_hi, strict=True)]))
                self._segments[j] = seg
            K_lo, dK = seg
            if self._n == 3:
                self._K = (K_lo[0] + w * dK[0], K_lo[1] + w * dK[1], K_lo[2] + w * dK[2])
            else:
                self._K = tuple([a + w * b for a, b in zip(K_lo, dK, strict=True)])
            self._grid_index = j
        return self._K

    def _precompute_grid(self) -> None:
        """Solve the DARE at the first _GRID_POINTS grid points now, not in the servo loop."""
        R_floor = self.design.R_floor
        key = (self.Phi_a.tobytes(), self.C_a.tobytes(), self.Q.tobytes(), R_floor)
        grid = _GRIDS.get(key)
        if grid is None:
            points: list[tuple[float, ...] | None] = []
            for j in range(_GRID_POINTS):
                try:
                    K_arr, _ = steady_state_kalman(
                        self.Phi_a, self.C_a, self.Q, R_floor * 10.0 ** (j / _GRID_PER_DECADE)
                    )
                    points.append(tuple(K_arr.tolist()))
                except ConfigError:
                    points.append(None)  # left to _grid_gain: it keeps the gain then in use
            grid = _GRIDS[key] = tuple(points)
        for j, K_j in enumerate(grid):
            if K_j is not None:
                self._gain_cache[j] = K_j

    def _grid_gain(self, j: int) -> tuple[float, ...]:
        """Steady-state Kalman gain at grid point j, R_j = R_floor·10^(j / grid), cached."""
        K_j = self._gain_cache.get(j)
        if K_j is None:
            R_j = self.design.R_floor * 10.0 ** (j / _GRID_PER_DECADE)
            try:
                K_arr, _ = steady_state_kalman(self.Phi_a, self.C_a, self.Q, R_j)
                K_j = tuple(K_arr.tolist())
            except ConfigError:
                K_j = self._K  # ill-conditioned DARE for an extreme R/q: keep the last
            self._gain_cache[j] = K_j
        return K_j

    def update(
        self,
        f_measured: float,
        f_desired: float,
        velocity: float,
        position: float | None = None,
        f_sensor: float | None = None,
        variance: float | None = None,
    ) -> float:
        """Return f* [m/s²] for this tick (forces [N], velocity ϑ [m/s], docs/design.md §1 signs).

        ``position``: the contact point along the normal [m] (kinematic loss test), or None.
        ``f_sensor``: the raw reading [N] when ``f_measured`` is a fused one (the loss tests
        use it: a fusion's deflection model assumes the surface is still there), or None. A
        refused reading (guard or innovation gate) leaves x̂ at its prediction.
        ``variance``: the stated variance of ``f_measured`` [N²]; with ``noise_source:
        estimate`` it is R_k (floored at R_floor), otherwise ignored. None, or a value that is
        not a finite number ≥ 0, counts as not given.
        """
        f = self._observe(f_measured, f_desired, velocity, position, f_sensor)
        self._refused = f is None
        mon = self._monitor
        if f is not None and not mon.lost and (mon.pulling_ticks == 1 or mon.built):
            self._p_snapshot = self._x[2:]  # the disturbance to fall back to if contact is lost
        if mon.just_lost:
            self._x[2:] = self._p_snapshot
        if mon.lost:
            self._f_star = mon.approach_command(velocity, position)
            return self._f_star
        if f is not None and (mon.just_regained or not self._started):
            if mon.just_regained:
                if self._noise is not None:
                    self._noise.reset()  # the window holds the fading force, not sensor noise
                # bumpless: p̂ from the command that held the contact (in steady contact
                # f* = −p̂), not the state at the loss, which the vanishing force had wound up
                self._p_snapshot = [-mon.feedforward] + [0.0] * (self._n - 3)
                mon.start_ramp(f)
            self._initialise(f, velocity)
            if self._noise is not None and self._noise_on_measurement:
                self._R = self._noise.update(f)
            elif self._supplied_noise and variance is not None and variance >= 0.0:
                self._R = self._supplied(variance)
        elif self._started:
            # predict (docs/design.md §10.5 step 4): Φ_n x̂ + Γ_n r_{k−1}, or Φ_a x̂ + Γ_a u_{k−1}
            x = self._x
            w = self._r_prev if self._closed_loop else self._u_prev
            if self._n == 3:  # AOB-1 written out: the same sums, left to right
                x0, x1, x2 = x
                (a0, a1, a2), (b0, b1, b2), (c0, c1, c2) = self._pred_rows
                g0, g1, g2 = self._g
                x_prior = [
                    a0 * x0 + a1 * x1 + a2 * x2 + g0 * w,
                    b0 * x0 + b1 * x1 + b2 * x2 + g1 * w,
                    c0 * x0 + c1 * x1 + c2 * x2 + g2 * w,
                ]
            else:
                x_prior = [
                    sum(map(operator.mul, row, x)) + g * w
                    for row, g in zip(self._pred_rows, self._g, strict=True)
                ]
            if f is not None and self._gate(f - x_prior[0]):
                f = None
                self._refused = True
            if f is None:
                self._x = x_prior  # no usable reading: the prediction is the estimate
            elif self._gated >= self.design.gate_ticks:
                self._p_snapshot = x_prior[2:]  # believed after all: restart the force states
                self._initialise(f, velocity)
            else:
                self._correct(x_prior, f - x_prior[0], f, variance)
        # reference and control (steps 6-8)
        r = self.L_c * mon.reference(f_desired)
        if self._n == 3:
            x0, x1, x2 = self._x
            l0, l1, l2 = self._Lf
            u = r - (l0 * x0 + l1 * x1 + l2 * x2)
        else:
            u = r - sum(map(operator.mul, self._Lf, self._x))
        self._r_prev = r
        self._u_prev = u
        self._f_star = u - self.K_v * velocity
        mon.record_command(self._f_star)
        return self._f_star

    def _gate(self, innovation: float) -> bool:
        """Whether the innovation gate refuses this reading (counts consecutive refusals).

        The innovation's scale is a running mean of its square over ≈ ``_GATE_WINDOW`` ticks,
        each sample clipped at the gate (one outlier widens the gate a little, a noisier sensor
        widens it fully); the gate opens only once that many innovations have been seen.
        """
        d = self.design
        if d.innovation_gate is None:
            return False
        e2 = innovation * innovation
        n = self._gate_samples
        if n < _GATE_WINDOW:  # learning the scale: no gate yet
            self._gate_samples = n + 1
            self._innov_var += (e2 - self._innov_var) / (n + 1)
            return False
        limit = max(d.innovation_floor, d.innovation_gate * math.sqrt(self._innov_var))
        self._innov_var += (min(e2, limit * limit) - self._innov_var) / _GATE_WINDOW
        if abs(innovation) <= limit:
            self._gated = 0
            return False
        self._gated += 1
        if self._gated >= d.gate_ticks:
            return False  # too many in a row to be outliers
        self._gated_count += 1
        return True

    def _supplied(self, variance: float) -> float:
        """R_k from a supplied variance [N²]: floored at R_floor (a NaN or inf keeps R).

        Until the window has seen ``noise_window`` readings of this contact, R0 is a floor too,
        as in the window modes: a fusion's stated variance is honest about its white noise but
        not about a model that has not been calibrated yet (its error grows as the contact
        presses in), and a high gain on such a reading at first contact can lift the tip off.
        """
        v = float(variance)
        if not math.isfinite(v):
            return self._R
        if self._noise is not None and not self._noise.full:
            v = max(v, self.design.R0)
        return max(v, self.design.R_floor)

    def _correct(
        self, x_prior: list[float], innovation: float, f: float, variance: float | None = None
    ) -> None:
        """Noise estimate (step 2), gain (step 3) and correction (step 5) with reading ``f``."""
        if self._noise is not None:  # in estimate mode the fallback window stays current
            self._R = self._noise.update(f if self._noise_on_measurement else innovation)
        if self._supplied_noise and variance is not None and variance >= 0.0:
            self._R = self._supplied(variance)
        K = self._gain()
        # the active state is frozen while the torques saturate
        if self._saturated:
            x_prior[0] += K[0] * innovation
            x_prior[1] += K[1] * innovation
        elif self._n == 3:
            x_prior = [
                x_prior[0] + K[0] * innovation,
                x_prior[1] + K[1] * innovation,
                x_prior[2] + K[2] * innovation,
            ]
        else:
            x_prior = [xi + ki * innovation for xi, ki in zip(x_prior, K, strict=True)]
        self._x = x_prior

    @property
    def status(self) -> ForceControllerStatus:
        """Return the status after the last tick (integrator = p̂ [m/s²])."""
        return self._status(
            noise_variance=self._R,
            integrator=self._x[2],
            integrating=not (self._monitor.lost or self._saturated),
            force_estimate=self._f_measured if self._monitor.lost else self._x[0],
            reading_rejected=self._refused,
            rejected_readings=self._guard.rejected_count + self._gated_count,
        )
