"""The run log: every tick's state, torques, forces and diagnostics, saved as ``log.npz``.

Readers (metrics, plots, the viewer) only read a :class:`RunLog`; they never see the controller
or the plant. Array shapes use N ticks, m force channels, k motion rows.
"""

from __future__ import annotations

import io
import json
import zipfile
import zlib
from dataclasses import MISSING, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from wbc.errors import ConfigError

Array = NDArray[np.float64]


@dataclass
class RunLog:
    """A whole run, tick by tick (sampled at the control rate).

    Attributes:
        t: time [s], (N,).
        q: configuration, (N, nq); v: velocity, (N, nv).
        tau: commanded torques after the limits [N·m], (N, nu).
        tau_requested: torques the controller asked for [N·m], (N, nu).
        f_measured: measured contact forces as used by the channels [N], (N, m), pressing < 0.
        f_desired: force references [N], (N, m).
        f_true: the plant's true normal forces on the channel normals [N], (N, m).
        f_reading: the sensors' noise-free, bias-free readings [N], (N, m): what the controller
            regulates (a wrist sensor also carries the other tip's friction), without the noise.
        f_fused: what the force controllers were given when a channel fuses its reading with the
            contact deflection [N], (N, m) (NaN for channels without fusion).
        f_star: commanded contact accelerations ϑ̇* [m/s²], (N, m).
        noise_variance: the on-line estimates of the sensor noise variance [N²], (N, m): the
            fusion's where a channel fuses its reading, else the force controller's (NaN if none).
        contact_lost: per channel, whether the force controller reports a lost contact, (N, m).
        loss_cause: per channel, why: 0 in contact, 1 the reading pulled, 2 the kinematics
            (the point moved past the surface without the force building up), 3 the deflection
            (a fused channel's model claims a press its sensor does not read), (N, m).
        f_sensor: the raw readings as the sensors delivered them [N], (N, m): faults included
            (NaN in a dropout, spikes); ``f_measured`` is what the channels used, a refused
            reading replaced by the channel's own estimate.
        reading_rejected: per channel, the reading of this tick was refused (non-finite, out of
            range, frozen, outside the innovation gate), (N, m).
        contact_points: the controller's contact points, world [m], (N, m, 3).
        contact_normals: the controller's contact normals, world, (N, m, 3).
        motion_error: task errors e = x_ref − x, (N, k).
        rank_contact: rank of the contact space, (N,); rank_motion: of the motion level, (N,).
        sigma_min_contact: smallest weighted singular value of J_c [1/√kg], (N,).
        rank_event: a level lost rank or was damped at this tick, (N,).
        saturated: some torque hit its limit at this tick, (N,).
        level_residuals: per controller level, residual norm, (N, L).
        controller_time_us: wall time of the controller tick (kinematics included) [µs], (N,).
        channels: channel names (m,); motion_names: motion row names (k,);
        level_names: level names (L,).
        meta: scenario name, robot, controller, dt [s], seed, surfaces, wall time …
        support_names: the supports (feet) whose wrenches are logged (S,); ``meta["supports"]``
            gives each one's frame.
        support_wrench: per support, the wrench the environment exerts ON the robot, summed over
            the sole's corner contacts of the plant (the truth), about the support frame's
            origin, world axes, [F (N); M (N·m)], (N, S, 6): F_z > 0 standing on a floor.
        support_cop: per support, the centre of pressure of ``support_wrench`` on the sole plane
            (through the frame origin, normal = frame z), world [m], (N, S, 3); NaN while the
            support carries less than MIN_COP_FORCE_N along its normal.
        support_wrench_cmd: the same wrench as the controller planned it (its output's
            ``support_wrenches``), (N, S, 6); NaN where the controller gives none.
        support_cop_cmd: centre of pressure of ``support_wrench_cmd``, world [m], (N, S, 3).

    """

    t: Array
    q: Array
    v: Array
    tau: Array
    tau_requested: Array
    f_measured: Array
    f_desired: Array
    f_true: Array
    f_reading: Array
    f_fused: Array
    f_star: Array
    noise_variance: Array
    contact_lost: NDArray[np.bool_]
    contact_points: Array
    contact_normals: Array
    motion_error: Array
    rank_contact: NDArray[np.int64]
    rank_motion: NDArray[np.int64]
    sigma_min_contact: Array
    rank_event: NDArray[np.bool_]
    saturated: NDArray[np.bool_]
    level_residuals: Array
    controller_time_us: Array
    channels: tuple[str, ...]
    motion_names: tuple[str, ...]
    level_names: tuple[str, ...]
    meta: dict[str, Any] = field(default_factory=dict)
    # newer fields: absent from older saved logs (load() fills them in)
    loss_cause: NDArray[np.int8] | None = None
    f_sensor: Array | None = None
    reading_rejected: NDArray[np.bool_] | None = None
    support_names: tuple[str, ...] = ()
    support_wrench: Array | None = None
    support_cop: Array | None = None
    support_wrench_cmd: Array | None = None
    support_cop_cmd: Array | None = None

    @classmethod
    def allocate(
        cls,
        n: int,
        *,
        nq: int,
        nv: int,
        nu: int,
        channels: tuple[str, ...],
        motion_names: tuple[str, ...],
        level_names: tuple[str, ...],
        meta: dict[str, Any],
        supports: tuple[str, ...] = (),
    ) -> RunLog:
        """Preallocate a log of ``n`` ticks (filled in place by the simulation loop)."""
        m, k, L = len(channels), len(motion_names), len(level_names)
        S = len(supports)
        z = np.zeros
        return cls(
            t=z(n),
            q=z((n, nq)),
            v=z((n, nv)),
            tau=z((n, nu)),
            tau_requested=z((n, nu)),
            f_measured=z((n, m)),
            f_desired=z((n, m)),
            f_true=z((n, m)),
            f_reading=z((n, m)),
            f_fused=np.full((n, m), np.nan),
            f_star=z((n, m)),
            noise_variance=np.full((n, m), np.nan),
            contact_lost=z((n, m), dtype=bool),
            contact_points=z((n, m, 3)),
            contact_normals=z((n, m, 3)),
            motion_error=z((n, k)),
            rank_contact=z(n, dtype=np.int64),
            rank_motion=z(n, dtype=np.int64),
            sigma_min_contact=z(n),
            rank_event=z(n, dtype=bool),
            saturated=z(n, dtype=bool),
            level_residuals=z((n, L)),
            controller_time_us=z(n),
            channels=tuple(channels),
            motion_names=tuple(motion_names),
            level_names=tuple(level_names),
            meta=dict(meta),
            loss_cause=z((n, m), dtype=np.int8),
            f_sensor=z((n, m)),
            reading_rejected=z((n, m), dtype=bool),
            support_names=tuple(supports),
            support_wrench=np.full((n, S, 6), np.nan) if S else None,
            support_cop=np.full((n, S, 3), np.nan) if S else None,
            support_wrench_cmd=np.full((n, S, 6), np.nan) if S else None,
            support_cop_cmd=np.full((n, S, 3), np.nan) if S else None,
        )

    @property
    def n(self) -> int:
        """Number of ticks."""
        return len(self.t)

    def truncated(self, n: int) -> RunLog:
        """The first ``n`` ticks (e.g. of a run stopped early)."""
        kw: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            kw[f.name] = value[:n] if isinstance(value, np.ndarray) else value
        return RunLog(**kw)

    def save(self, path: str | Path) -> Path:
        """Write ``log.npz`` (arrays, names, and ``meta`` as JSON); :func:`numpy.load` reads it.

        Each array is a ``.npy`` member of the zip file, deflated where that pays
        (:func:`_deflates`: flags, ranks, constant or NaN-filled columns) and stored as it is
        where it does not (the noisy float signals, which shrink by a few per cent only, at
        most of the time the whole save would take).
        """
        path = Path(path)
        arrays: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "meta":
                arrays["meta"] = np.array(json.dumps(value, default=_jsonable))
            elif isinstance(value, tuple):
                arrays[f.name] = np.array(value, dtype=str)
            elif value is None:
                continue
            else:
                arrays[f.name] = value
        with zipfile.ZipFile(path, "w", allowZip64=True) as archive:
            for name, value in arrays.items():
                buf = io.BytesIO()
                np.lib.format.write_array(buf, np.asanyarray(value), allow_pickle=False)
                data = buf.getbuffer()
                deflate = _deflates(data)
                archive.writestr(
                    f"{name}.npy",
                    data,
                    compress_type=zipfile.ZIP_DEFLATED if deflate else zipfile.ZIP_STORED,
                    compresslevel=1 if deflate else None,
                )
        return path

    @classmethod
    def load(cls, path: str | Path) -> RunLog:
        """Read a log written by :meth:`save`."""
        path = Path(path)
        if not path.is_file():
            raise ConfigError(f"run log not found: {path}", file=str(path))
        with np.load(path, allow_pickle=False) as data:
            kw: dict[str, Any] = {}
            for f in fields(cls):
                if (
                    f.name not in data
                    and f.name != "meta"
                    and (f.default is not MISSING or f.default_factory is not MISSING)
                ):
                    continue  # a newer field, absent from an older log
                if f.name not in data:
                    raise ConfigError(f"{path}: not a wbc run log (missing '{f.name}')")
                value = data[f.name]
                if f.name == "meta":
                    kw["meta"] = json.loads(str(value))
                elif f.name in ("channels", "motion_names", "level_names", "support_names"):
                    kw[f.name] = tuple(str(x) for x in value)
                else:
                    kw[f.name] = value
        return cls(**kw)


#: Smallest normal force [N] of a support for which a centre of pressure is defined.
MIN_COP_FORCE_N = 1.0


def center_of_pressure(
    wrench: Array, origin: Array, normal: Array, min_force: float = MIN_COP_FORCE_N
) -> Array:
    """Centre of pressure of a support wrench on the plane through ``origin`` normal to ``normal``.

    With the wrench ``[F; M]`` the environment exerts on the robot about ``origin`` (world axes),
    ``p = origin + (n × M) / (n · F)``: the point of the plane about which the wrench's moment is
    along n only. NaN where ``n · F`` < ``min_force``.

    Args:
        wrench: (..., 6) [N, N·m]; origin: (..., 3) [m]; normal: (..., 3) unit, world.
        min_force: [N].

    Returns:
        (..., 3) world [m].
    """
    F, M = wrench[..., :3], wrench[..., 3:]
    fn = np.sum(normal * F, axis=-1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        p = origin + np.cross(normal, M) / fn
    return np.where(fn >= min_force, p, np.nan)


#: Bytes of each of the three samples :func:`_deflates` compresses.
_SAMPLE_BYTES = 4096


def _deflates(data: memoryview) -> bool:
    """Whether deflating ``data`` pays: small, or samples of it shrink to at most half.

    Samples at its start, middle and end (each ``_SAMPLE_BYTES``) are deflated at level 1.
    """
    n = len(data)
    if n <= 3 * _SAMPLE_BYTES:
        return True
    starts = (0, (n - _SAMPLE_BYTES) // 2, n - _SAMPLE_BYTES)
    sample = b"".join(data[i : i + _SAMPLE_BYTES] for i in starts)
    return len(zlib.compress(sample, 1)) <= len(sample) // 2


def _jsonable(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    return str(x)
