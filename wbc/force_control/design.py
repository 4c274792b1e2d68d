"""Design helpers for the per-contact force plant f̈ = k_s u (docs/design.md §10).

Pure functions: ZOH discretisation (scipy), Ackermann pole placement (closed form, numpy),
the steady-state Kalman gain (scipy DARE), settling time → natural frequency, DC-gain
compensation. No state.
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np
from numpy.typing import NDArray

from wbc.errors import ConfigError

__all__ = [
    "SETTLING_CONSTANT",
    "ackermann",
    "augmented_model",
    "critically_damped_poles",
    "dc_gain_compensation",
    "force_plant",
    "natural_frequency",
    "pi_settling_constant",
    "steady_state_kalman",
    "zoh",
]

#: ω_n · t_s of a critically damped second-order system, by band: 1 − (1 + ω t) e^{−ω t} = band.
SETTLING_CONSTANT: dict[float, float] = {0.02: 5.834, 0.05: 4.744}


def zoh(
    A: NDArray[np.float64], B: NDArray[np.float64], T: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Zero-order-hold discretisation of ẋ = A x + B u with period ``T`` [s].

    Returns (Φ, Γ) with Φ = e^{AT}, Γ = ∫₀ᵀ e^{Aτ} dτ B (scipy.signal.cont2discrete, written out).
    Shapes: A (n, n), B (n, p) → Φ (n, n), Γ (n, p).
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    n = A.shape[0]
    import scipy.linalg  # on use: `import wbc` stays fast (scipy.signal would cost > 1 s)

    # what cont2discrete(..., method="zoh") computes: exp(T [[A, B], [0, 0]]) = [[Φ, Γ], [0, I]]
    em = np.zeros((n + B.shape[1], n + B.shape[1]))
    em[:n, :n], em[:n, n:] = A, B
    ms = scipy.linalg.expm(T * em)
    return ms[:n, :n].copy(), ms[:n, n:].copy()


def force_plant(
    T: float, k_s: float, K_v: float = 0.0
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Discrete model of one contact force channel, state x = [f, ḟ] ([N], [N/s]), input u [m/s²].

    The continuous plant is f̈ = k_s f* (docs/design.md §4, eq. 15), discretised with a ZOH. When
    velocity damping is used, the command is f* = u − K_v ϑ_k with ϑ_k = ḟ_k / k_s sampled at the
    servo tick and held over the period, so the damping is folded in as discrete state feedback:
    Φ = Φ₀ − Γ₀ [0, K_v/k_s], Γ = Γ₀. (This is what the controller applies; modelling the
    damping as continuous, A = [[0, 1], [0, −K_v]], differs by O(K_v T) and would make the closed
    loop miss its designed poles.) Returns (Φ (2, 2), Γ (2, 1)).
    """
    if k_s <= 0.0 or not math.isfinite(k_s):
        raise ConfigError(f"must be a finite stiffness > 0 [N/m], got {k_s!r}", field="k_s")
    if T <= 0.0 or not math.isfinite(T):
        raise ConfigError(f"must be a finite period > 0 [s], got {T!r}", field="T")
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [k_s]])
    Phi0, Gamma0 = zoh(A, B, T)
    Phi = Phi0 - Gamma0 @ np.array([[0.0, K_v / k_s]])
    return Phi, Gamma0


def natural_frequency(t_s: float, band: float = 0.02) -> float:
    """Natural frequency ω_n [rad/s] of a critically damped pair that settles in ``t_s`` [s].

    ω_n = c / t_s with c = 5.834 for the 2 % band and 4.744 for 5 % (SETTLING_CONSTANT): the step
    response 1 − (1 + ω t) e^{−ω t} enters the band when (1 + c) e^{−c} = band; other bands are
    solved from that equation (scipy.optimize.brentq).
    """
    if t_s <= 0.0 or not math.isfinite(t_s):
        raise ConfigError(f"must be a finite settling time > 0 [s], got {t_s!r}", field="t_s")
    if band in SETTLING_CONSTANT:
        c = SETTLING_CONSTANT[band]
    else:
        if not 0.0 < band < 1.0:
            raise ConfigError(f"must be in (0, 1), got {band!r}", field="criterion")
        import scipy.optimize

        c = float(scipy.optimize.brentq(lambda x: (1.0 + x) * math.exp(-x) - band, 1e-9, 100.0))
    return c / t_s


def critically_damped_poles(t_s: float, T: float, band: float = 0.02) -> NDArray[np.float64]:
    """Discrete double pole z_d = e^{−ω_n T}, returned twice, shape (2,)."""
    z_d = math.exp(-natural_frequency(t_s, band) * T)
    return np.array([z_d, z_d])


def ackermann(
    Phi: NDArray[np.float64], Gamma: NDArray[np.float64], poles: NDArray[np.float64]
) -> NDArray[np.float64]:
    """State-feedback gain L, shape (n,), placing the eigenvalues of Φ − Γ L at ``poles``.

    Ackermann's formula L = [0 … 0 1] W_c⁻¹ α(Φ), W_c = [Γ, ΦΓ, …, Φⁿ⁻¹Γ], α the desired
    characteristic polynomial (numpy.poly). Single input only (Γ shape (n, 1)); repeated poles are
    allowed (scipy.signal.place_poles rejects them for a single input).
    """
    Phi = np.asarray(Phi, dtype=float)
    Gamma = np.asarray(Gamma, dtype=float).reshape(-1, 1)
    n = Phi.shape[0]
    Wc = np.hstack([np.linalg.matrix_power(Phi, i) @ Gamma for i in range(n)])
    if np.linalg.matrix_rank(Wc) < n:
        raise ConfigError("the plant is not controllable; no gain places the poles", field="poles")
    coeffs = np.real(np.poly(np.asarray(poles)))
    alpha = sum(c * np.linalg.matrix_power(Phi, n - i) for i, c in enumerate(coeffs))
    e_n = np.zeros(n)
    e_n[-1] = 1.0
    return np.asarray(e_n @ np.linalg.solve(Wc, alpha), dtype=float)


def dc_gain_compensation(
    Phi: NDArray[np.float64], Gamma: NDArray[np.float64], L: NDArray[np.float64]
) -> float:
    """Return the reference gain L_c = 1 / (C (I − Φ + Γ L)⁻¹ Γ), C = [1, 0] (docs/design.md §10.2).

    With r = L_c f_d the closed loop x⁺ = (Φ − Γ L) x + Γ r has unit DC gain from f_d to f.
    """
    n = Phi.shape[0]
    Gamma = np.asarray(Gamma, dtype=float).reshape(n, 1)
    M = np.eye(n) - Phi + Gamma @ np.asarray(L, dtype=float).reshape(1, n)
    g = float(np.linalg.solve(M, Gamma)[0, 0])
    return 1.0 / g


def reference_feedback(
    T: float, k_s: float, K_v: float, t_s: float, band: float = 0.02
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], float]:
    """The reference model shared by state feedback and the AOB (docs/design.md §10.1–10.2).

    The ZOH plant of f̈ = k_s u − K_v ḟ at period ``T`` [s], the Ackermann gain placing the
    critically damped double pole of settling time ``t_s`` [s] (``band`` criterion), and the
    DC-gain compensation of the reference.

    Returns:
        (Phi (2, 2), Gamma (2, 1), L (2,) [(m/s²)/N, (m/s²)/(N/s)], L_c [(m/s²)/N]).

    """
    Phi, Gamma = force_plant(T, k_s, K_v)
    L = ackermann(Phi, Gamma, critically_damped_poles(t_s, T, band))
    return Phi, Gamma, L, dc_gain_compensation(Phi, Gamma, L)


def augmented_model(
    Phi: NDArray[np.float64], Gamma: NDArray[np.float64], T: float, order: int = 1
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Open-loop AOB-N model (docs/design.md §10.4): state [f, ḟ, p, ṗ, …], p the input disturbance.

    p enters like the input (Γ p); the disturbance is a chain of ``order`` integrators
    discretised with a ZOH (order 1: p_k = p_{k−1} + ξ). Returns (Φ_a, Γ_a, C_a) with shapes
    (2+N, 2+N), (2+N, 1), (1, 2+N), C_a = [1, 0, …] (force measured).
    """
    if order < 1:
        raise ConfigError(f"must be ≥ 1, got {order!r}", field="order")
    n = Phi.shape[0]
    Ap = np.diag(np.ones(order - 1), k=1)
    import scipy.linalg

    Phi_p = scipy.linalg.expm(Ap * T)
    N = n + order
    Phi_a = np.zeros((N, N))
    Phi_a[:n, :n] = Phi
    Phi_a[:n, n] = np.asarray(Gamma, dtype=float).ravel()
    Phi_a[n:, n:] = Phi_p
    Gamma_a = np.zeros((N, 1))
    Gamma_a[:n, 0] = np.asarray(Gamma, dtype=float).ravel()
    C_a = np.zeros((1, N))
    C_a[0, 0] = 1.0
    return Phi_a, Gamma_a, C_a


def steady_state_kalman(
    Phi_a: NDArray[np.float64],
    C_a: NDArray[np.float64],
    Q: NDArray[np.float64],
    R: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Steady-state Kalman gain of x⁺ = Φ_a x + w, y = C_a x + v (scipy.linalg.solve_discrete_are).

    ``Q`` (N, N) process-noise covariance, ``R`` [N²] measurement-noise variance. Returns
    (K (N,), P⁻ (N, N)) with P⁻ the a-priori covariance and K = P⁻C_aᵀ(C_a P⁻ C_aᵀ + R)⁻¹.
    """
    if R <= 0.0 or not math.isfinite(R):
        raise ConfigError(f"must be a finite variance > 0 [N²], got {R!r}", field="R")
    Rm = np.array([[float(R)]])
    try:
        import scipy.linalg

        P = scipy.linalg.solve_discrete_are(Phi_a.T, C_a.T, Q, Rm)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ConfigError(
            f"no stabilising Kalman gain for Q={Q.diagonal()}: {exc}", field="q"
        ) from None
    S = float((C_a @ P @ C_a.T)[0, 0]) + float(R)
    K = (P @ C_a.T).ravel() / S
    return K, P


@cache
def pi_settling_constant(band: float = 0.02) -> float:
    """ω·t_s of the PI loop with a triple pole: the settling time of (3s + 1)/(s + 1)³.

    The PI with velocity damping and a triple pole at −ω (K_v = 3ω, K_p = 3ω², K_i = ω³) has the
    closed loop f/f_d = (K_p s + K_i)/(s + ω)³; its step response is a function of ω t only, so its
    settling time is c/ω. ``c`` is computed once from the analytic step response on a fine grid.
    """
    tt = np.linspace(0.0, 40.0, 400_001)
    # step response of (3s+1)/(s+1)^3 = 1 - e^{-t}(1 + t - t²)  (partial fractions)
    y = 1.0 - np.exp(-tt) * (1.0 + tt - tt * tt)
    outside = np.abs(y - 1.0) > band
    last = int(np.flatnonzero(outside)[-1])
    return float(tt[last + 1])
