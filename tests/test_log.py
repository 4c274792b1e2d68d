"""wbc.log.RunLog: allocation, truncation, and the log.npz round trip (every field, bit for bit)."""

from __future__ import annotations

from dataclasses import fields

import numpy as np
import pytest

from wbc.errors import ConfigError
from wbc.log import RunLog

N, NQ, NV, NU = 7, 6, 6, 6
CHANNELS = ("table", "board", "link3")
MOTION = ("orientation/rx", "orientation/ry", "wrist_x")
LEVELS = ("contact", "motion")


def _allocate(n: int = N) -> RunLog:
    return RunLog.allocate(
        n,
        nq=NQ,
        nv=NV,
        nu=NU,
        channels=CHANNELS,
        motion_names=MOTION,
        level_names=LEVELS,
        meta={"scenario": "probe", "dt": 0.002},
    )


def _filled(seed: int = 0) -> RunLog:
    """A log with every array filled with distinct values of its dtype (NaN where allowed)."""
    rng = np.random.default_rng(seed)
    log = _allocate()
    for f in fields(log):
        a = getattr(log, f.name)
        if not isinstance(a, np.ndarray):
            continue
        if a.dtype == bool:
            a[...] = rng.random(a.shape) < 0.5
        elif np.issubdtype(a.dtype, np.integer):
            a[...] = rng.integers(0, 4, a.shape)
        else:
            a[...] = rng.normal(size=a.shape)
    log.f_fused[:, 0] = np.nan  # a channel without fusion
    log.t[:] = 0.002 * np.arange(N)
    log.meta.update(
        seed=np.int64(3), surfaces={"table": np.array([0.0, 0.0, 0.2])}, rtf=np.float64(1.5)
    )
    return log


def test_allocate_has_the_documented_shapes_and_dtypes():
    log = _allocate()
    m, k, L = len(CHANNELS), len(MOTION), len(LEVELS)
    expect = {
        "t": ((N,), np.float64),
        "q": ((N, NQ), np.float64),
        "v": ((N, NV), np.float64),
        "tau": ((N, NU), np.float64),
        "tau_requested": ((N, NU), np.float64),
        "f_measured": ((N, m), np.float64),
        "f_fused": ((N, m), np.float64),
        "noise_variance": ((N, m), np.float64),
        "contact_lost": ((N, m), np.bool_),
        "loss_cause": ((N, m), np.int8),
        "reading_rejected": ((N, m), np.bool_),
        "contact_points": ((N, m, 3), np.float64),
        "contact_normals": ((N, m, 3), np.float64),
        "motion_error": ((N, k), np.float64),
        "rank_contact": ((N,), np.int64),
        "rank_event": ((N,), np.bool_),
        "level_residuals": ((N, L), np.float64),
        "controller_time_us": ((N,), np.float64),
    }
    for name, (shape, dtype) in expect.items():
        a = getattr(log, name)
        assert a.shape == shape, name
        assert a.dtype == dtype, name
    # "no fusion" and "no estimate" are NaN from the start, everything else zero
    assert np.isnan(log.f_fused).all()
    assert np.isnan(log.noise_variance).all()
    assert not log.f_measured.any()
    assert log.n == N
    assert (log.channels, log.motion_names, log.level_names) == (CHANNELS, MOTION, LEVELS)


def test_allocate_copies_the_meta():
    meta = {"scenario": "probe"}
    log = RunLog.allocate(
        2, nq=1, nv=1, nu=1, channels=(), motion_names=(), level_names=(), meta=meta
    )
    log.meta["aborted"] = "interrupted"
    assert "aborted" not in meta


def test_truncated_keeps_the_first_ticks_of_every_array():
    log = _filled()
    short = log.truncated(3)
    assert short.n == 3
    for f in fields(log):
        a, b = getattr(log, f.name), getattr(short, f.name)
        if isinstance(a, np.ndarray):
            np.testing.assert_array_equal(b, a[:3])
            assert b.dtype == a.dtype
        else:
            assert b == a
    assert log.n == N  # the original is untouched


def test_save_load_round_trip_is_exact(tmp_path):
    log = _filled()
    path = log.save(tmp_path / "log.npz")
    assert path == tmp_path / "log.npz"
    back = RunLog.load(path)
    for f in fields(log):
        a, b = getattr(log, f.name), getattr(back, f.name)
        if isinstance(a, np.ndarray):
            assert b.dtype == a.dtype, f.name
            np.testing.assert_array_equal(b, a, err_msg=f.name)  # NaN == NaN here
        elif f.name == "meta":
            # numpy values become their JSON equivalents
            assert b["seed"] == 3
            assert b["surfaces"] == {"table": [0.0, 0.0, 0.2]}
            assert b["rtf"] == 1.5
            assert b["scenario"] == "probe"
        else:
            assert b == a, f.name


def test_a_log_without_the_newer_fields_loads_with_none(tmp_path):
    log = _filled()
    log.save(tmp_path / "log.npz")
    with np.load(tmp_path / "log.npz") as data:
        older = {k: data[k] for k in data.files if k not in ("loss_cause", "f_sensor")}
    np.savez(tmp_path / "old.npz", **older)
    old = RunLog.load(tmp_path / "old.npz")
    assert old.loss_cause is None
    assert old.f_sensor is None
    np.testing.assert_array_equal(old.reading_rejected, log.reading_rejected)


def test_load_errors_name_the_file_and_the_missing_field(tmp_path):
    with pytest.raises(ConfigError, match="run log not found") as exc:
        RunLog.load(tmp_path / "nothing.npz")
    assert exc.value.file == str(tmp_path / "nothing.npz")
    np.savez(tmp_path / "other.npz", t=np.zeros(3))
    with pytest.raises(ConfigError, match=r"not a wbc run log \(missing 'q'\)"):
        RunLog.load(tmp_path / "other.npz")


def test_save_deflates_only_the_members_that_shrink(tmp_path):
    """Flags, ranks and constant columns are deflated; noisy float signals are stored."""
    import zipfile

    log = RunLog.allocate(
        20_000,
        nq=NQ,
        nv=NV,
        nu=NU,
        channels=CHANNELS,
        motion_names=MOTION,
        level_names=LEVELS,
        meta={"scenario": "probe", "dt": 0.002},
    )
    log.q[...] = np.random.default_rng(1).normal(size=log.q.shape)  # noise: does not shrink
    log.contact_normals[...] = [0.0, 0.0, 1.0]  # constant: shrinks to nothing
    path = log.save(tmp_path / "log.npz")
    with zipfile.ZipFile(path) as archive:
        kinds = {i.filename: i.compress_type for i in archive.infolist()}
    assert kinds["q.npy"] == zipfile.ZIP_STORED
    for name in ("contact_normals", "contact_lost", "rank_contact", "f_fused", "meta"):
        assert kinds[f"{name}.npy"] == zipfile.ZIP_DEFLATED, name
    back = RunLog.load(path)
    np.testing.assert_array_equal(back.q, log.q)
    np.testing.assert_array_equal(back.contact_normals, log.contact_normals)
