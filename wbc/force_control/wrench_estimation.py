"""Each contact's 3-D force from a six-axis force/torque sensor (paper §4.2.2–4.2.3).

A wrist sensor carrying two tool tips measures the sum of their forces and its moment about the
sensor origin o (world axes after rotating the reading with the controller's kinematics):

    F = F₁ + F₂,    M = (p₁ − o) × F₁ + (p₂ − o) × F₂,

six equations for six unknowns, of rank five: adding a·d to F₁ and −a·d to F₂, d = p₁ − p₂, leaves
both unchanged (the internal force along the line through the tips). The paper: the friction
component "can be extracted from the force sensor measurement within the accuracy of geometry
information". The one scalar a the wrench cannot give comes from what else is known about each
contact, as Gaussian pseudo-measurements on the forces:

- the contact deflection: a contact's normal force follows its signed gap g to the known surface
  (from the encoders), n_iᵀF_i ≈ α_i k̂_i g_i + β_i k̂_i ġ_i (negative when pressing in, g < 0)
  with α_i = k_i / k̂_i the stiffness ratio and β_i = c_i / k̂_i the damping time [s]. The
  parameters θ = (α_i, β_i) are fitted on line by a Kalman filter on exactly the part of the
  normal forces that the wrench and the two facts below determine (for two sticking tips, one
  combination of their normal forces; for two sliding tips, both), so the fit never feeds on its
  own prediction; their uncertainty enters the pseudo-measurement's variance. The prior says the
  surfaces of one sensor are stiffer than the model by a common factor (``stiffness_ratio_std``
  around 1), each within ``stiffness_spread_std`` of it;
- while a contact slides faster than ``slip_speed``, friction opposes the slip: the force across
  the slip direction in the tangent plane is ≈ 0 (the friction law, no friction coefficient
  needed);
- a contact off its surface (g ≥ 0) carries no force.

The estimate is the weighted least-squares solution of the wrench equations (weights: the
sensor's per-axis noise variances) together with these pseudo-measurements, and its covariance
is the inverse of the information matrix: the variance of each normal force is what the force
channel's noise estimate should see. A sensor carrying one contact (the environment sensor under
the link-3 surface) determines that contact's force outright; the deflection fit then only
calibrates the model.

Output per contact: the normal force f_i = n_iᵀF_i (the controlled channel, the force of the
robot on the environment along the normal out of the surface, pressing negative), the tangential
friction t_i = F_i − f_i n_i, and ``friction``: t_i low-passed with ``friction_time_constant``
(what a controller can feed forward without the sensor's white noise).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from wbc.errors import ConfigError, InvalidState

__all__ = [
    "ContactForceEstimator",
    "WrenchEstimate",
    "WrenchEstimatorDesign",
    "resolve_wrench",
    "wrench_matrix",
]

Array = NDArray[np.float64]

#: Smallest per-axis noise variance the estimator assumes [N², N²·m²]: a noise-free reading is
#: weighted as one with 1 mN (1 mN·m) of noise, which keeps the least squares well conditioned.
_VARIANCE_FLOOR = 1e-6


def _skew(r: Array) -> Array:
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


def wrench_matrix(points: Array, origin: Array) -> Array:
    """W (6, 3k) with [F; M] = W [F₁; …; F_k]: force sum and moment about ``origin``.

    Args:
        points: contact points [m], world, shape (k, 3).
        origin: sensor origin [m], world, shape (3,).
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    k = len(points)
    W = np.zeros((6, 3 * k))
    for i, p in enumerate(points):
        W[:3, 3 * i : 3 * i + 3] = np.eye(3)
        W[3:, 3 * i : 3 * i + 3] = _skew(p - origin)
    return W


def resolve_wrench(
    W: Array,
    wrench: Array,
    wrench_covariance: Array,
    priors: Sequence[tuple[Array, float, float]] = (),
) -> tuple[Array, Array]:
    """Weighted least squares of W x = wrench with scalar pseudo-measurements cᵀx = y.

    Args:
        W: wrench matrix (6, n) (:func:`wrench_matrix`).
        wrench: measured [F; M] [N, N·m], world axes, shape (6,).
        wrench_covariance: its noise covariance (6, 6) (positive definite).
        priors: (c (n,), y, variance) per pseudo-measurement, variance > 0.

    Returns:
        x̂ (n,) and its covariance (n, n).

    Raises:
        InvalidState: the priors leave a direction of x undetermined.
    """
    # whitened rows (sensor noise and prior variances), solved by QR rather than the normal
    # equations: the information of a quiet sensor dwarfs the priors' by many decades
    L = np.linalg.cholesky(wrench_covariance)
    rows = [np.linalg.solve(L, W)]
    rhs = [np.linalg.solve(L, wrench)]
    for c, y, var in priors:
        s = 1.0 / math.sqrt(var)
        rows.append(np.asarray(c, dtype=np.float64)[None, :] * s)
        rhs.append(np.array([y * s]))
    A = np.concatenate(rows)
    Q, R = np.linalg.qr(A)
    d = np.abs(np.diag(R))
    if not np.all(d > 1e-12 * max(float(d.max()), 1e-300)):
        raise InvalidState("the wrench and the contact priors leave a contact force undetermined")
    R_inv = np.linalg.inv(R)
    x = R_inv @ (Q.T @ np.concatenate(rhs))
    return x, R_inv @ R_inv.T


@dataclass(frozen=True)
class WrenchEstimatorDesign:
    """Settings of :class:`ContactForceEstimator` (module docstring).

    Attributes:
        stiffness_ratio_std: prior std of the stiffness ratio α = k / k̂ common to the contacts
            of a sensor, around 1.
        stiffness_spread_std: prior std of each contact's α around the common one.
        damping_time_std: prior std of β = c / k̂ [s] around 0.
        parameter_time_constant: random-walk time constant of θ at ``force_scale`` [s].
        force_scale: typical deflection force k̂ |g| [N], which turns the time constant into a
            random-walk intensity.
        model_std: std of what the deflection model leaves out, per contact [N].
        slip_speed: tangential speed above which a contact counts as sliding [m/s].
        slip_std: std of the friction force across the slip direction while sliding [N].
        friction_time_constant: low-pass time constant of the tangential forces fed forward [s].
    """

    stiffness_ratio_std: float = 3.0
    stiffness_spread_std: float = 0.1
    damping_time_std: float = 0.05
    parameter_time_constant: float = 60.0
    force_scale: float = 10.0
    model_std: float = 0.3
    slip_speed: float = 5.0e-3
    slip_std: float = 0.3
    friction_time_constant: float = 0.05

    def __post_init__(self) -> None:
        for name in (
            "stiffness_ratio_std",
            "stiffness_spread_std",
            "damping_time_std",
            "parameter_time_constant",
            "force_scale",
            "model_std",
            "slip_speed",
            "slip_std",
            "friction_time_constant",
        ):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0.0):
                raise ConfigError(
                    f"wrench estimator {name} must be a positive number, got {value!r}",
                    field=name,
                )


@dataclass(frozen=True, eq=False)
class WrenchEstimate:
    """One tick's contact forces resolved from a wrench (forces of the robot on the environment).

    Attributes:
        forces: F_i [N], world, shape (k, 3).
        covariance: covariance of [F₁; …; F_k] [N²], shape (3k, 3k).
        normal: f_i = n_iᵀ F_i [N], shape (k,) (pressing negative).
        normal_variance: variance of f_i [N²], shape (k,).
        tangential: t_i = F_i − f_i n_i [N], world, shape (k, 3).
        friction: t_i low-passed [N], world, shape (k, 3).
    """

    forces: Array
    covariance: Array
    normal: Array
    normal_variance: Array
    tangential: Array
    friction: Array


class ContactForceEstimator:
    """Resolves a six-axis sensor's wrench into the 3-D force of each contact it carries.

    Args:
        design: the estimator's settings.
        T: control period [s].
        stiffness: the controller's model stiffness k̂_i of each contact [N/m], shape (k,).
    """

    def __init__(self, design: WrenchEstimatorDesign, T: float, stiffness: Sequence[float]) -> None:
        k_hat = np.asarray(stiffness, dtype=np.float64).reshape(-1)
        if not (T > 0.0 and len(k_hat) >= 1 and np.all(k_hat > 0.0)):
            raise ConfigError(
                f"wrench estimator needs T > 0 and stiffnesses > 0, got T={T}, k={k_hat}"
            )
        self.design = design
        self.T = float(T)
        self.k_hat = k_hat
        self.k = len(k_hat)
        # a random walk that moves θ by ≈ T / τ of a residual of size model_std on a regressor
        # of size force_scale
        self._q = (self.T / design.parameter_time_constant * design.model_std) ** 2
        self._q /= design.force_scale**2
        self._alpha = self.T / (self.T + design.friction_time_constant)
        self.reset()

    def reset(self) -> None:
        """Forget the fit (α = 1, β = 0) and the filtered friction."""
        d, k = self.design, self.k
        self.theta = np.tile([1.0, 0.0], k)
        P = np.zeros((2 * k, 2 * k))
        a = np.arange(0, 2 * k, 2)
        P[np.ix_(a, a)] = d.stiffness_ratio_std**2 + d.stiffness_spread_std**2 * np.eye(k)
        P[a + 1, a + 1] = d.damping_time_std**2
        self.P = P
        self._friction: Array | None = None

    @property
    def parameters(self) -> dict[str, list[float]]:
        """The fit per contact: stiffness [N/m] and damping [N·s/m]."""
        th = self.theta
        return {
            "stiffness_N_per_m": (th[0::2] * self.k_hat).tolist(),
            "damping_N_s_per_m": (th[1::2] * self.k_hat).tolist(),
        }

    def _regressors(self, gaps: Array, gap_rates: Array) -> Array:
        """Φ (k, 2k): the model normal force n_iᵀF_i = Φ_i θ [N] (zero off the surface).

        n_iᵀF_i = α_i k̂_i g_i + β_i k̂_i ġ_i: pressing in (g < 0) gives a negative force of
        the robot on the environment (pressing is negative).
        """
        k = self.k
        Phi = np.zeros((k, 2 * k))
        for i in range(k):
            if gaps[i] < 0.0:
                Phi[i, 2 * i] = self.k_hat[i] * gaps[i]
                Phi[i, 2 * i + 1] = self.k_hat[i] * gap_rates[i]
        return Phi

    def update(
        self,
        wrench: Array,
        variances: Array,
        R_world_sensor: Array,
        origin: Array,
        points: Array,
        normals: Array,
        gaps: Sequence[float],
        gap_rates: Sequence[float],
        velocities: Array | None = None,
    ) -> WrenchEstimate:
        """One tick: fit the deflection model on the determined part, then resolve the wrench.

        Args:
            wrench: measured [F; M] in sensor axes [N, N·m], shape (6,).
            variances: per-axis noise variance of ``wrench`` [N², N²·m²], shape (6,).
            R_world_sensor: sensor axes in world, shape (3, 3) (controller's kinematics).
            origin: sensor origin [m], world, shape (3,).
            points: estimated contact points [m], world, shape (k, 3).
            normals: contact normals (world, out of the environment), shape (k, 3).
            gaps: signed gap of each contact geometry to its surface [m] (negative pressing).
            gap_rates: their rates [m/s].
            velocities: contact-point velocities [m/s], world, shape (k, 3); None: no slip
                information.

        Raises:
            InvalidState: non-finite input.
        """
        wrench = np.asarray(wrench, dtype=np.float64)
        var = np.asarray(variances, dtype=np.float64)
        gaps_l = [float(g) for g in gaps]
        rates_l = [float(r) for r in gap_rates]
        if not (
            math.isfinite(float(wrench.sum()) + float(var.sum()))
            and math.isfinite(sum(gaps_l) + sum(rates_l))
        ):
            raise InvalidState("wrench estimator input must be finite")
        k, d = self.k, self.design
        R = np.asarray(R_world_sensor, dtype=np.float64)
        n = np.asarray(normals, dtype=np.float64).reshape(k, 3)
        # whitened wrench rows in sensor axes: (Rᵀ W / σ) x = wrench / σ, σ per axis
        inv_sigma = 1.0 / np.sqrt(np.maximum(var, _VARIANCE_FLOOR))
        W = wrench_matrix(points, np.asarray(origin, dtype=np.float64))
        A_w = np.empty_like(W)
        A_w[:3] = R.T @ W[:3]
        A_w[3:] = R.T @ W[3:]
        A_w *= inv_sigma[:, None]
        rhs_w = wrench * inv_sigma
        S = np.zeros((k, 3 * k))  # normal-force selection: f = S x
        for i in range(k):
            S[i, 3 * i : 3 * i + 3] = n[i]
        Phi = self._regressors(np.array(gaps_l), np.array(rates_l))

        # ---- what is known without the deflection model: off the surface no force at all,
        # while sliding no friction across the slip (rows already divided by their std)
        rows: list[Array] = [A_w]
        rhs: list[Array] = [rhs_w]
        for i in range(k):
            if gaps_l[i] >= 0.0:
                c = np.zeros((3, 3 * k))
                c[:, 3 * i : 3 * i + 3] = np.eye(3) / d.model_std
                rows.append(c)
                rhs.append(np.zeros(3))
            elif velocities is not None:
                v = np.asarray(velocities[i], dtype=np.float64)
                v_t = v - (n[i] @ v) * n[i]
                speed = math.sqrt(float(v_t @ v_t))
                if speed > d.slip_speed:
                    across = _skew(n[i]) @ v_t / (speed * d.slip_std)
                    c = np.zeros((1, 3 * k))
                    c[0, 3 * i : 3 * i + 3] = across
                    rows.append(c)
                    rhs.append(np.zeros(1))
        A = np.concatenate(rows) if len(rows) > 1 else A_w
        r = np.concatenate(rhs) if len(rhs) > 1 else rhs_w

        # ---- the deflection fit on the normal-force combinations those determine
        _, sv, Vt = np.linalg.svd(A, full_matrices=False)
        seen = sv > 1e-9 * max(float(sv[0]), 1e-300)
        V_s = Vt[seen].T / sv[seen]  # H⁺ = V_s V_sᵀ, H = AᵀA
        Hp = V_s @ V_s.T
        x_s = Hp @ (A.T @ r)  # the determined part of x (zero along the undetermined ones)
        SN = S @ Vt[~seen].T  # normal forces along the directions nothing determines
        if SN.size:
            U_full = np.linalg.svd(SN, full_matrices=True)[0]
            U = U_full[:, np.linalg.matrix_rank(SN) :]
        else:
            U = np.eye(k)
        self.P += self._q * np.eye(2 * k)
        if U.shape[1] and Phi.any():
            y = U.T @ (S @ x_s)
            Hm = U.T @ Phi
            Rm = U.T @ (S @ Hp @ S.T + d.model_std**2 * np.eye(k)) @ U
            PHt = self.P @ Hm.T
            K = np.linalg.solve(Hm @ PHt + Rm, PHt.T).T
            self.theta = self.theta + K @ (y - Hm @ self.theta)
            self.P = self.P - K @ Hm @ self.P
            self.P = 0.5 * (self.P + self.P.T)

        # ---- the deflection model as a pseudo-measurement, then the joint least squares
        model = Phi @ self.theta
        model_var = np.einsum("ij,jk,ik->i", Phi, self.P, Phi) + d.model_std**2
        pressed = [i for i in range(k) if gaps_l[i] < 0.0]
        if pressed:
            scale = 1.0 / np.sqrt(model_var[pressed])
            A = np.concatenate((A, S[pressed] * scale[:, None]))
            r = np.concatenate((r, model[pressed] * scale))
        Q, R_qr = np.linalg.qr(A)
        diag = np.abs(np.diag(R_qr))
        if not np.all(diag > 1e-12 * max(float(diag.max()), 1e-300)):
            raise InvalidState(
                "the wrench and the contact priors leave a contact force undetermined"
            )
        R_inv = np.linalg.inv(R_qr)
        x = R_inv @ (Q.T @ r)
        cov = R_inv @ R_inv.T
        F = x.reshape(k, 3)
        normal = np.einsum("ij,ij->i", n, F)
        normal_var = np.einsum("ij,jk,ik->i", S, cov, S)
        tangential = F - normal[:, None] * n
        if self._friction is None:
            self._friction = tangential.copy()
        else:
            self._friction += self._alpha * (tangential - self._friction)
        return WrenchEstimate(F, cov, normal, normal_var, tangential, self._friction.copy())
