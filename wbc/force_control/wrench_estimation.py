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
from scipy.linalg import lapack

from wbc import kernels
from wbc.errors import ConfigError, InvalidState
from wbc.force_control import kernels as fk
from wbc.force_control.kernels import layout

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

#: machine epsilon: the rank tolerance of the undetermined normal forces (numpy's matrix_rank)
_EPS = float(np.finfo(np.float64).eps)

#: singular values of the whitened rows above this fraction of the largest count as determined
_SEEN = 1e-9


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


_SEQUENCES = (list, tuple)
_VECTORS = (list, tuple, np.ndarray)


def _floats(x: object, n: int) -> list[float]:
    """A flat list of the ``n`` numbers in ``x``.

    ``x``: an array, or a sequence of numbers or of vectors (lists or arrays).

    Raises:
        InvalidState: ``x`` does not hold ``n`` numbers.
    """
    if isinstance(x, _SEQUENCES):
        if x and isinstance(x[0], _VECTORS):
            out = []  # a sequence of vectors
            for e in x:
                out += e.tolist() if isinstance(e, np.ndarray) else e
        else:
            out = list(x)
    elif isinstance(x, np.ndarray):
        out = x.ravel().tolist() if x.ndim > 1 else x.tolist()
    else:
        out = list(x)  # type: ignore[call-overload]
    if len(out) != n:
        raise InvalidState(f"wrench estimator input needs {n} numbers, got {len(out)}")
    return out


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
        compiled: run the tick in the compiled kernel (:mod:`wbc.force_control.kernels`);
            None: :func:`wbc.kernels.compiled`. False is the plain-Python reference.
    """

    def __init__(
        self,
        design: WrenchEstimatorDesign,
        T: float,
        stiffness: Sequence[float],
        *,
        compiled: bool | None = None,
    ) -> None:
        k_hat = np.asarray(stiffness, dtype=np.float64).reshape(-1)
        if not (T > 0.0 and len(k_hat) >= 1 and np.all(k_hat > 0.0)):
            raise ConfigError(
                f"wrench estimator needs T > 0 and stiffnesses > 0, got T={T}, k={k_hat}"
            )
        self.design = design
        self.T = float(T)
        self.k_hat = k_hat
        self.k = len(k_hat)
        self._k_hat = k_hat.tolist()
        self._upper = np.triu(np.ones((3 * self.k, 3 * self.k)))
        # a random walk that moves θ by ≈ T / τ of a residual of size model_std on a regressor
        # of size force_scale
        self._q = (self.T / design.parameter_time_constant * design.model_std) ** 2
        self._q /= design.force_scale**2
        self._alpha = self.T / (self.T + design.friction_time_constant)
        k = self.k
        lay = self._layout = layout(k)
        self._state = np.zeros(lay["state.size"][1])  # θ, P (and, compiled, the friction)
        a, b = lay["state.theta"]
        self._theta_view = self._state[a:b]
        a, b = lay["state.P"]
        self._P_view = self._state[a:b].reshape(2 * k, 2 * k)
        self.compiled = kernels.compiled() if compiled is None else bool(compiled)
        if self.compiled:
            kernels.warm_up()
            self._par = np.array(
                [
                    k,
                    design.model_std,
                    design.slip_speed,
                    design.slip_std,
                    self._q,
                    self._alpha,
                    *k_hat.tolist(),
                ]
            )
            self._inp = np.zeros(lay["inp.size"][1])
            self._out = np.zeros(lay["out.size"][1])
            inp = self._inp
            self._in = {  # views of the input buffer, one per argument of update()
                name: inp[slice(*lay[f"inp.{name}"])].reshape(shape)
                for name, shape in (
                    ("wrench", (6,)),
                    ("variances", (6,)),
                    ("R", (3, 3)),
                    ("origin", (3,)),
                    ("points", (k, 3)),
                    ("normals", (k, 3)),
                    ("gaps", (k,)),
                    ("rates", (k,)),
                    ("velocities", (k, 3)),
                )
            }
            self._has_velocities = lay["inp.has_velocities"][0]
            self._out_at = tuple(
                slice(*lay[f"out.{name}"])
                for name in (
                    "forces",
                    "covariance",
                    "normal",
                    "normal_variance",
                    "tangential",
                    "friction",
                )
            )
            self._friction_at = slice(*lay["state.friction"])
            self._started_at = lay["state.started"][0]
        self.reset()

    @property
    def theta(self) -> Array:
        """The deflection fit θ = (α_1, β_1, …, α_k, β_k), shape (2k,) (a view of the state)."""
        return self._theta_view

    @theta.setter
    def theta(self, value: Array) -> None:
        self._theta_view[:] = value

    @property
    def P(self) -> Array:
        """The covariance of θ, shape (2k, 2k) (a view of the state)."""
        return self._P_view

    @P.setter
    def P(self, value: Array) -> None:
        self._P_view[:] = value

    def reset(self) -> None:
        """Forget the fit (α = 1, β = 0) and the filtered friction."""
        d, k = self.design, self.k
        self.theta = np.tile([1.0, 0.0], k)
        P = np.zeros((2 * k, 2 * k))
        a = np.arange(0, 2 * k, 2)
        P[np.ix_(a, a)] = d.stiffness_ratio_std**2 + d.stiffness_spread_std**2 * np.eye(k)
        P[a + 1, a + 1] = d.damping_time_std**2
        self.P = P
        self._friction: list[list[float]] | None = None
        self._last_points: list[list[float]] | None = None
        if self.compiled:
            self._state[self._friction_at] = 0.0
            self._state[self._started_at] = 0.0

    @property
    def parameters(self) -> dict[str, list[float]]:
        """The fit per contact: stiffness [N/m] and damping [N·s/m]."""
        th = self.theta
        return {
            "stiffness_N_per_m": (th[0::2] * self.k_hat).tolist(),
            "damping_N_s_per_m": (th[1::2] * self.k_hat).tolist(),
        }

    def update(
        self,
        wrench: Array,
        variances: Array,
        R_world_sensor: Array | Sequence[Sequence[float]],
        origin: Array | Sequence[float],
        points: Array | Sequence[Array] | Sequence[Sequence[float]],
        normals: Array | Sequence[Array],
        gaps: Sequence[float],
        gap_rates: Sequence[float],
        velocities: Array | Sequence[Sequence[float]] | None = None,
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
        if self.compiled:
            return self._update_compiled(
                wrench, variances, R_world_sensor, origin, points, normals, gaps, gap_rates,
                velocities,
            )  # fmt: skip
        rows, n_l, pressed, phi = self._fit_rows(
            wrench, variances, R_world_sensor, origin, points, normals, gaps, gap_rates, velocities
        )
        k, d = self.k, self.design
        nx = 3 * k
        zero_row = [0.0] * (nx + 1)
        fitted = any(a != 0.0 or b != 0.0 for a, b in phi)
        self.P.flat[:: 2 * k + 1] += self._q  # the random walk of θ
        if fitted:
            self._fit(np.array(rows), n_l, pressed, phi)

        # ---- the deflection model as a pseudo-measurement, then the joint least squares
        if pressed:
            th, P_l, ms2 = self.theta.tolist(), self.P.tolist(), d.model_std**2
            for (a, b), i in zip(phi, pressed, strict=True):
                p0, p1 = P_l[2 * i], P_l[2 * i + 1]
                model = a * th[2 * i] + b * th[2 * i + 1]
                model_var = a * (a * p0[2 * i] + b * p0[2 * i + 1])
                model_var += b * (a * p1[2 * i] + b * p1[2 * i + 1]) + ms2
                scale = 1.0 / math.sqrt(model_var)
                n0, n1, n2 = n_l[i]
                rows.append(zero_row.copy())
                rows[-1][3 * i : 3 * i + 3] = [n0 * scale, n1 * scale, n2 * scale]
                rows[-1][nx] = model * scale
        if len(rows) < nx:
            raise InvalidState(
                "the wrench and the contact priors leave a contact force undetermined"
            )
        qr, _, _, info = lapack.dgeqrf(np.array(rows))  # [A r] = Q [R Qᵀr]
        if info != 0:  # pragma: no cover - LAPACK failure on a small finite matrix
            raise InvalidState(f"QR of the wrench rows failed (dgeqrf {info})")
        diag = [abs(qr[j, j]) for j in range(nx)]
        if not min(diag) > 1e-12 * max(max(diag), 1e-300):
            raise InvalidState(
                "the wrench and the contact priors leave a contact force undetermined"
            )
        R_inv, info = lapack.dtrtri(qr[:nx, :nx], lower=0)
        if info != 0:  # pragma: no cover
            raise InvalidState(f"inverse of the wrench rows' R failed (dtrtri {info})")
        R_inv *= self._upper  # dtrtri leaves the strictly lower part as it was given
        x = R_inv @ qr[:nx, nx]
        cov = R_inv @ R_inv.T
        F_l, c_l = x.tolist(), cov.tolist()
        normal, normal_var, tangential = [], [], []
        for i in range(k):
            n0, n1, n2 = n_l[i]
            f0, f1, f2 = F_l[3 * i : 3 * i + 3]
            f = n0 * f0 + n1 * f1 + n2 * f2
            c0, c1, c2 = (c_l[3 * i + j][3 * i : 3 * i + 3] for j in range(3))
            nv = n0 * (n0 * c0[0] + n1 * c0[1] + n2 * c0[2])
            nv += n1 * (n0 * c1[0] + n1 * c1[1] + n2 * c1[2])
            nv += n2 * (n0 * c2[0] + n1 * c2[1] + n2 * c2[2])
            normal.append(f)
            normal_var.append(nv)
            tangential.append([f0 - f * n0, f1 - f * n1, f2 - f * n2])
        if self._friction is None:
            self._friction = [t.copy() for t in tangential]
        else:
            al = self._alpha
            self._friction = [
                [a + al * (b - a) for a, b in zip(fr, t, strict=True)]
                for fr, t in zip(self._friction, tangential, strict=True)
            ]
        return WrenchEstimate(
            x.reshape(k, 3),
            cov,
            np.array(normal),
            np.array(normal_var),
            np.array(tangential),
            np.array(self._friction),
        )

    def update_normals(
        self,
        wrench: Array,
        variances: Array,
        R_world_sensor: Array | Sequence[Sequence[float]],
        origin: Array | Sequence[float],
        points: Array | Sequence[Array] | Sequence[Sequence[float]],
        normals: Array | Sequence[Array],
        gaps: Sequence[float],
        gap_rates: Sequence[float],
        velocities: Array | Sequence[Sequence[float]] | None = None,
    ) -> tuple[list[float], list[float], list[list[float]]]:
        """:meth:`update`, returning only what the force loop reads, as float lists.

        Same arguments and the same tick as :meth:`update`. Returns the normal forces f_i [N]
        (k), their variances [N²] (k) and the low-passed friction [N] (k × 3, world).

        Raises:
            InvalidState: non-finite input, or a contact force left undetermined.
        """
        if not self.compiled:
            est = self.update(
                wrench, variances, R_world_sensor, origin, points, normals, gaps, gap_rates,
                velocities,
            )  # fmt: skip
            return est.normal.tolist(), est.normal_variance.tolist(), est.friction.tolist()
        self._run_kernel(
            wrench, variances, R_world_sensor, origin, points, normals, gaps, gap_rates, velocities
        )
        o = self._out.tolist()
        _, _, normal, normal_var, _, friction = self._out_at
        fr = o[friction]
        return o[normal], o[normal_var], [fr[j : j + 3] for j in range(0, 3 * self.k, 3)]

    def update_packed(self, values: list[float]) -> tuple[list[float], list[float]]:
        """:meth:`update_normals` on its arguments packed into one flat list.

        ``values``: the wrench (6), its variances (6), R_world_sensor (9, row-major), the origin
        (3), the points (3k), the normals (3k), the gaps (k), the gap rates (k), the velocities
        (3k) and 1.0 (0.0: no velocities, the three k entries before it ignored), the layout of
        :func:`wbc.force_control.kernels.layout` ``inp.*``: the caller that has the numbers as
        floats already saves the unpacking. Returns the normal forces [N] and their variances
        [N²] (the friction stays for :meth:`friction_torque`).

        Raises:
            InvalidState: not the layout's count of numbers, non-finite input, or a contact force
                left undetermined.
        """
        k = self.k
        if len(values) != 24 + 11 * k + 1:
            raise InvalidState(
                f"wrench estimator input needs {24 + 11 * k + 1} numbers, got {len(values)}"
            )
        if self.compiled:
            self._inp[:] = values
            self._kernel_tick()
            o = self._out.tolist()
            _, _, normal, normal_var, _, _ = self._out_at
            return o[normal], o[normal_var]
        v = np.asarray(values, dtype=np.float64)
        at = 24 + 6 * k
        est = self.update(
            v[:6],
            v[6:12],
            v[12:21].reshape(3, 3),
            v[21:24],
            v[24 : 24 + 3 * k].reshape(k, 3),
            v[24 + 3 * k : at].reshape(k, 3),
            values[at : at + k],
            values[at + k : at + 2 * k],
            v[at + 2 * k : at + 5 * k].reshape(k, 3) if values[-1] != 0.0 else None,
        )
        return est.normal.tolist(), est.normal_variance.tolist()

    def friction_torque(self, J_world: Array, masks: Array, tau: Array) -> None:
        """Add the joint torques of the last tick's filtered friction to ``tau`` (in place).

        tau += Σ_i mask_i ⊙ J_worldᵀ [f_i; p_i × f_i], with f_i the low-passed tangential force
        at the contact point p_i (world) of the last :meth:`update` or :meth:`update_normals`:
        Σ J_pᵀ f_i with J_p = J_lin − [p]× J_ang the point's Jacobian.

        Args:
            J_world: the joints' world Jacobian at the origin (6, nv)
                (:meth:`wbc.model.Kinematics.world_jacobians`).
            masks: each contact's body support (k, nv), 1 on the joints that move it.
            tau: (nv,) [N·m], added to.
        """
        if self.compiled:
            fk.friction_torque(J_world, masks, self._inp, self._out, tau)
            return
        if self._last_points is None or self._friction is None:
            raise InvalidState("friction_torque needs an update first")
        wrench_rows = [
            [f0, f1, f2, y * f2 - z * f1, z * f0 - x * f2, x * f1 - y * f0]
            for (x, y, z), (f0, f1, f2) in zip(self._last_points, self._friction, strict=True)
        ]
        tau += ((np.array(wrench_rows) @ J_world) * masks).sum(axis=0)

    def _fit_rows(
        self,
        wrench: Array,
        variances: Array,
        R_world_sensor: Array | Sequence[Sequence[float]],
        origin: Array | Sequence[float],
        points: Array | Sequence[Array] | Sequence[Sequence[float]],
        normals: Array | Sequence[Array],
        gaps: Sequence[float],
        gap_rates: Sequence[float],
        velocities: Array | Sequence[Sequence[float]] | None = None,
    ) -> tuple[list[list[float]], list[list[float]], list[int], list[tuple[float, float]]]:
        """The rows [A r] without the deflection model, and what the rest of the tick needs.

        Arguments as :meth:`update`. Returns the rows, the normals (k × 3), the pressed
        contacts (g < 0) and their regressors (k̂ g, k̂ ġ).

        Raises:
            InvalidState: non-finite input.
        """
        # The tick is a few hundred flops on matrices of at most 15 × 9, so its cost is the
        # number of numpy calls (docs/performance.md §3.2): rows are assembled and the
        # one-measurement Kalman step run in Python floats, LAPACK is called directly, and the
        # right-hand side rides along the QR as an extra column (its top part is then Qᵀr).
        w_l = np.asarray(wrench, dtype=np.float64).reshape(6).tolist()
        var_l = np.asarray(variances, dtype=np.float64).reshape(6).tolist()
        gaps_l = [float(g) for g in gaps]
        rates_l = [float(r) for r in gap_rates]
        if not math.isfinite(sum(w_l) + sum(var_l) + sum(gaps_l) + sum(rates_l)):
            raise InvalidState("wrench estimator input must be finite")
        k, d = self.k, self.design
        nx = 3 * k
        Rt = np.asarray(R_world_sensor, dtype=np.float64).T.tolist()
        n_l = np.asarray(normals, dtype=np.float64).reshape(k, 3).tolist()
        p_world = np.asarray(points, dtype=np.float64).reshape(k, 3)
        self._last_points = p_world.tolist()
        rel = (p_world - origin).tolist()
        off = [i for i in range(k) if gaps_l[i] >= 0.0]
        pressed = [i for i in range(k) if gaps_l[i] < 0.0]

        # whitened wrench rows in sensor axes: (Rᵀ W / σ) x = wrench / σ, σ per axis; W's force
        # rows are [I … I], its moment rows the cross-product matrices [p_i − o]×
        inv_sigma = [1.0 / math.sqrt(max(v, _VARIANCE_FLOOR)) for v in var_l]
        rows: list[list[float]] = []
        for ax in range(3):
            s_a, (r0, r1, r2) = inv_sigma[ax], Rt[ax]
            rows.append([r0 * s_a, r1 * s_a, r2 * s_a] * k + [w_l[ax] * s_a])
        for ax in range(3):
            s_a, (r0, r1, r2) = inv_sigma[3 + ax], Rt[ax]
            row = []
            for x, y, z in rel:  # row ax of Rᵀ [p − o]×
                row += [(r1 * z - r2 * y) * s_a, (r2 * x - r0 * z) * s_a, (r0 * y - r1 * x) * s_a]
            rows.append([*row, w_l[3 + ax] * s_a])
        # ---- what is known without the deflection model: off the surface no force at all,
        # while sliding no friction across the slip (rows divided by their std)
        zero_row = [0.0] * (nx + 1)
        w_off = 1.0 / d.model_std
        for i in off:
            for j in range(3):
                rows.append(zero_row.copy())
                rows[-1][3 * i + j] = w_off
        if velocities is not None and pressed:
            v_all = np.asarray(velocities, dtype=np.float64).reshape(k, 3).tolist()
            for i in pressed:
                (n0, n1, n2), (v0, v1, v2) = n_l[i], v_all[i]
                vn = n0 * v0 + n1 * v1 + n2 * v2
                t0, t1, t2 = v0 - vn * n0, v1 - vn * n1, v2 - vn * n2
                speed = math.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
                if speed > d.slip_speed:
                    s = 1.0 / (speed * d.slip_std)  # n × v_t, unit, over the std
                    rows.append(zero_row.copy())
                    rows[-1][3 * i : 3 * i + 3] = [
                        (n1 * t2 - n2 * t1) * s,
                        (n2 * t0 - n0 * t2) * s,
                        (n0 * t1 - n1 * t0) * s,
                    ]
        # the deflection regressors: the model normal force n_iᵀF_i = φ_i θ_i (pressing in, g < 0,
        # gives a negative force of the robot on the environment), zero off the surface
        phi = [(self._k_hat[i] * gaps_l[i], self._k_hat[i] * rates_l[i]) for i in pressed]
        return rows, n_l, pressed, phi

    def _update_compiled(
        self,
        wrench: Array,
        variances: Array,
        R_world_sensor: Array | Sequence[Sequence[float]],
        origin: Array | Sequence[float],
        points: Array | Sequence[Array] | Sequence[Sequence[float]],
        normals: Array | Sequence[Array],
        gaps: Sequence[float],
        gap_rates: Sequence[float],
        velocities: Array | Sequence[Sequence[float]] | None = None,
    ) -> WrenchEstimate:
        """:meth:`update` in the compiled kernel (same arguments, same estimate)."""
        self._run_kernel(
            wrench, variances, R_world_sensor, origin, points, normals, gaps, gap_rates, velocities
        )
        k = self.k
        o = self._out.copy()
        forces, cov, normal, normal_var, tangential, friction = self._out_at
        return WrenchEstimate(
            o[forces].reshape(k, 3),
            o[cov].reshape(3 * k, 3 * k),
            o[normal],
            o[normal_var],
            o[tangential].reshape(k, 3),
            o[friction].reshape(k, 3),
        )

    def _run_kernel(
        self,
        wrench: Array,
        variances: Array,
        R_world_sensor: Array | Sequence[Sequence[float]],
        origin: Array | Sequence[float],
        points: Array | Sequence[Array] | Sequence[Sequence[float]],
        normals: Array | Sequence[Array],
        gaps: Sequence[float],
        gap_rates: Sequence[float],
        velocities: Array | Sequence[Sequence[float]] | None,
    ) -> None:
        """The compiled tick into ``self._out`` (arguments as :meth:`update`).

        The inputs go into the kernel's buffer in one assignment of one flat list: from the
        loop, most of them are float lists already, and each numpy call costs microseconds.
        """
        k = self.k
        flat = _floats(wrench, 6) + _floats(variances, 6) + _floats(R_world_sensor, 9)
        flat += _floats(origin, 3) + _floats(points, 3 * k) + _floats(normals, 3 * k)
        flat += _floats(gaps, k) + _floats(gap_rates, k)
        flat += [0.0] * (3 * k + 1) if velocities is None else [*_floats(velocities, 3 * k), 1.0]
        self._inp[:] = flat
        self._kernel_tick()

    def _kernel_tick(self) -> None:
        """The compiled tick on the inputs in ``self._inp``: the estimate into ``self._out``."""
        inp, state, out = self._inp, self._state, self._out
        code = fk.wrench_update(self._par, inp, state, out, 0)
        if code == fk.NEEDS_REFERENCE_FIT:  # a rank-deficient fit the kernel leaves to the SVD
            views = self._in
            rows, n_l, pressed, phi = self._fit_rows(
                views["wrench"],
                views["variances"],
                views["R"],
                views["origin"],
                views["points"],
                views["normals"],
                views["gaps"].tolist(),
                views["rates"].tolist(),
                None if inp[self._has_velocities] == 0.0 else views["velocities"],
            )
            self._fit(np.array(rows), n_l, pressed, phi)
            code = fk.wrench_update(self._par, inp, state, out, 1)
        if code == fk.NON_FINITE:
            raise InvalidState("wrench estimator input must be finite")
        if code != fk.OK:
            raise InvalidState(
                "the wrench and the contact priors leave a contact force undetermined"
            )

    def _fit(self, rows: Array, n: list[list[float]], pressed: list[int], phi: list) -> None:
        """Kalman step of θ on the normal-force combinations the rows [A r] determine.

        Args:
            rows: the whitened rows [A r] without the deflection model, shape (m, 3k + 1).
            n: contact normals, k × 3.
            pressed: the contacts in contact (g < 0), in order.
            phi: their regressors (k̂ g, k̂ ġ), as in ``pressed``.
        """
        k, nx = self.k, 3 * self.k
        S = np.zeros((k, nx))  # normal-force selection: f = S x
        for i in range(k):
            S[i, 3 * i : 3 * i + 3] = n[i]
        ms2 = self.design.model_std**2
        U: list[list[float]] | None = None  # the combinations of normal forces determined
        full = self._full_rank(rows)
        if full is not None:  # every direction of x determined: x_s = R⁻¹Qᵀr, H⁻¹ = R⁻¹R⁻ᵀ
            R_inv, qtr = full
            SR = S @ R_inv
            Sx = (SR @ qtr).tolist()
            SHS = (SR @ SR.T).tolist()
        else:
            U_a, sv, Vt, info = lapack.dgesdd(rows[:, :nx], compute_uv=1, full_matrices=0)
            if info != 0:  # pragma: no cover - LAPACK failure on a small finite matrix
                raise InvalidState(f"SVD of the wrench rows failed (dgesdd {info})")
            rank = int(np.count_nonzero(sv > _SEEN * max(float(sv[0]), 1e-300)))  # sorted
            # A⁺ = V_s Σ_s⁻¹ U_sᵀ on the determined directions: x_s = A⁺ r (zero along the
            # others), its covariance H⁺ = V_s Σ_s⁻² V_sᵀ
            SV = S @ (Vt[:rank].T / sv[:rank])
            Sx = (SV @ (U_a[:, :rank].T @ rows[:, nx])).tolist()
            SHS = (SV @ SV.T).tolist()
            SN = S @ Vt[rank:].T  # normal forces along the directions nothing determines
            if not SN.size:
                pass  # all of them: the identity
            elif k == 2 and SN.shape[1] == 1:  # the one combination across a single direction
                s0, s1 = SN[:, 0].tolist()
                norm = math.hypot(s0, s1)
                U = [[-s1 / norm], [s0 / norm]] if norm > 0.0 else None
            else:
                U_full, s_n, _, info = lapack.dgesdd(SN, compute_uv=1, full_matrices=1)
                if info != 0:  # pragma: no cover
                    raise InvalidState(f"SVD of the undetermined normal forces failed ({info})")
                tol = float(s_n.max()) * max(SN.shape) * _EPS if s_n.size else 0.0
                U = U_full[:, int(np.count_nonzero(s_n > tol)) :].tolist()
        if U is None and k == 1:
            U = [[1.0]]
        if U is not None and len(U[0]) == 1:  # one combination: the step in Python floats
            self._fit_one([u for (u,) in U], Sx, SHS, pressed, phi)
            return
        Phi = np.zeros((k, 2 * k))
        for (a, b), i in zip(phi, pressed, strict=True):
            Phi[i, 2 * i], Phi[i, 2 * i + 1] = a, b
        if U is None:
            y, Hm = np.array(Sx), Phi
            Rm = np.array(SHS) + ms2 * np.eye(k)
        else:
            if not U[0]:
                return  # every normal force is undetermined: nothing to fit on
            Ua = np.array(U)
            y, Hm = Ua.T @ np.array(Sx), Ua.T @ Phi
            Rm = Ua.T @ (np.array(SHS) + ms2 * np.eye(k)) @ Ua
        PHt = self.P @ Hm.T
        G = Hm @ PHt + Rm
        K = PHt / G[0, 0] if G.shape[0] == 1 else np.linalg.solve(G, PHt.T).T
        self.theta = self.theta + K @ (y - Hm @ self.theta)
        P = self.P - K @ (Hm @ self.P)
        self.P = 0.5 * (P + P.T)

    def _full_rank(self, rows: Array) -> tuple[Array, Array] | None:
        """(R⁻¹, Qᵀr) of [A r] = Q [R Qᵀr] when A certainly has full column rank, else None.

        Full rank as the SVD would judge it (σ_min > _SEEN σ_max): σ_max ≤ ‖R‖_F and
        1 / σ_min ≤ ‖R⁻¹‖_F, so 1 / (‖R‖_F ‖R⁻¹‖_F) > 10 _SEEN settles it without the SVD;
        the rare case the bound cannot settle goes to the SVD.
        """
        nx = 3 * self.k
        if len(rows) < nx or (self.k > 1 and len(rows) == 6):  # the wrench alone: rank 3k − 1
            return None
        qr, _, _, info = lapack.dgeqrf(rows)
        if info != 0:  # pragma: no cover - LAPACK failure on a small finite matrix
            return None
        R = qr[:nx, :nx] * self._upper
        R_inv, info = lapack.dtrtri(R, lower=0)
        if info != 0:
            return None
        fr = float(np.vdot(R, R)) * float(np.vdot(R_inv, R_inv))
        if not fr * (10.0 * _SEEN) ** 2 < 1.0:
            return None
        return R_inv, qr[:nx, nx]

    def _fit_one(
        self,
        u: list[float],
        Sx: list[float],
        SHS: list[list[float]],
        pressed: list[int],
        phi: list,
    ) -> None:
        """The Kalman step of :meth:`_fit` on one combination uᵀf of the normal forces.

        Args:
            u: the combination (unit), length k.
            Sx: the normal forces of the determined part of x, length k.
            SHS: their covariance S H⁺ Sᵀ, k × k.
            pressed, phi: as in :meth:`_fit`.
        """
        k, m = self.k, 2 * self.k
        ms2 = self.design.model_std**2
        y = sum(a * b for a, b in zip(u, Sx, strict=True))
        r_m = sum(u[i] * sum(c * u_j for c, u_j in zip(SHS[i], u, strict=True)) for i in range(k))
        r_m += ms2 * sum(a * a for a in u)
        h = [0.0] * m  # uᵀ Φ
        for (a, b), i in zip(phi, pressed, strict=True):
            h[2 * i], h[2 * i + 1] = u[i] * a, u[i] * b
        P, th = self.P.tolist(), self.theta.tolist()
        pht = [sum(p * hc for p, hc in zip(row, h, strict=True)) for row in P]  # P hᵀ
        g = sum(hc * p for hc, p in zip(h, pht, strict=True)) + r_m
        K = [p / g for p in pht]
        innovation = y - sum(hc * t for hc, t in zip(h, th, strict=True))
        self.theta = np.array([t + kr * innovation for t, kr in zip(th, K, strict=True)])
        hP = [sum(h[r] * P[r][c] for r in range(m)) for c in range(m)]  # h P
        new = [[P[r][c] - K[r] * hP[c] for c in range(m)] for r in range(m)]
        self.P = np.array([[0.5 * (new[r][c] + new[c][r]) for c in range(m)] for r in range(m)])
