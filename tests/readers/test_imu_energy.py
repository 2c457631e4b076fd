"""Energy acceleration (DESIGN §6): an IMU only when its mounting is verified (gravity on
its vertical axis and agreement with the derivative of the logged speed), else the smoothed
speed derivative; the manifest says which."""

from __future__ import annotations

import math
import re
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest

from erl_audit.config import AuditConfig
from erl_audit.energy import local_linear_fit
from erl_audit.engine import audit
from erl_audit.model import DriveLog, LogMeta
from readers.frame import finish_channels

F64 = npt.NDArray[np.float64]
NS = 1_000_000_000
T0 = 1_767_225_600 * NS
G = 9.80665


def _profile(t: F64) -> tuple[F64, F64]:
    """Rest 2 s; +1.5 m/s² for 10 s to 15 m/s; cruise 10 s; −2 m/s² for 7.5 s; rest 5 s."""
    a = np.select(
        [(t >= 2) & (t < 12), (t >= 22) & (t < 29.5)], [np.full(len(t), 1.5), np.full(len(t), -2.0)]
    )
    u = np.clip(
        np.select(
            [t < 2, t < 12, t < 22, t < 29.5],
            [0 * t, 1.5 * (t - 2), 15 + 0 * t, 15 - 2 * (t - 22)],
            0 * t,
        ),
        0,
        None,
    )
    return u, a


def _true_energy_kj() -> float:
    """∫max(P, 0) dt of the exact profile, by the formula on a 1 ms grid."""
    c = AuditConfig()
    t = np.arange(0, 34.5, 0.001)
    u, a = _profile(t)
    p = (
        c.mass_kg * a + c.mass_kg * c.g_mps2 * c.c_r + 0.5 * c.rho_air_kgpm3 * c.c_da_m2 * u**2
    ) * u
    return float(np.sum(np.maximum(p, 0.0)) * 0.001 / 1e3)


def _log(imu_x: F64 | None, imu_z: F64 | None, *, seed: int = 1) -> DriveLog:
    rng = np.random.default_rng(seed)
    to = np.arange(0, 34.5, 0.02)  # odometry 50 Hz, speed noise σ 0.05 m/s
    u, _ = _profile(to)
    speed = np.clip(u + rng.normal(0, 0.05, len(to)), 0, None)
    cols: dict[str, Any] = {
        "odometry": {"t_ns": T0 + np.round(to * NS).astype(np.int64), "speed_mps": speed}
    }
    if imu_x is not None and imu_z is not None:
        ti = np.arange(0, 34.5, 0.01)
        cols["_imu"] = {
            "t_ns": T0 + np.round(ti * NS).astype(np.int64),
            "ax_mps2": imu_x + rng.normal(0, 0.1, len(ti)),
            "ay_mps2": rng.normal(0, 0.1, len(ti)),
            "az_mps2": imu_z + rng.normal(0, 0.1, len(ti)),
        }
    out, _, extra, _ = finish_channels(cols, route=None, mapping=None)
    return DriveLog(out, LogMeta("imu", extra=extra))


def _imu(pitch_rad: float, bias: float = 0.0) -> tuple[F64, F64]:
    ti = np.arange(0, 34.5, 0.01)
    _, a = _profile(ti)
    # pitched nose-down by θ: x reads a·cos θ − g·sin θ, z reads g·cos θ (+ a·sin θ)
    return (
        a * math.cos(pitch_rad) - G * math.sin(pitch_rad) + bias,
        G * math.cos(pitch_rad) + a * math.sin(pitch_rad),
    )


def _energy(log: DriveLog) -> tuple[float, str, str]:
    res = audit(log)
    (ap,) = res.approaches
    return (
        ap.recorded.energy_traction_kj,
        str(res.manifest["energy_acceleration"]),
        str(log.meta.extra.get("imu", "")),
    )


def test_pitched_imu_is_not_used_and_energy_is_the_smoothed_speed_derivative() -> None:
    theta = math.asin(0.66 / G)  # reads −0.66 m/s² on x at rest: passed the old |g_x| < 1
    e, source, imu = _energy(_log(*_imu(theta)))
    truth = _true_energy_kj()
    # kinetic ½·1800·15², rolling 1800·9.81·0.01·225 m, drag 0.396·∫u³dt (8437.5 + 33750)
    assert truth == pytest.approx(202.5 + 39.7 + 16.7, rel=0.01)
    assert e == pytest.approx(truth, rel=0.05)
    assert source.startswith("the smoothed derivative of the odometry speed")
    assert imu.startswith("not used for accel_mps2: gravity is not on its vertical axis")
    x_rest = float(re.search(r"at rest x (-?[0-9.]+)", imu).group(1))  # type: ignore[union-attr]
    assert x_rest == pytest.approx(-0.66, abs=0.02)
    e_none, _, _ = _energy(_log(None, None))
    assert e == pytest.approx(e_none, rel=1e-12)  # exactly as without an IMU


def test_level_imu_that_disagrees_with_the_speed_is_not_used() -> None:
    ax, az = _imu(0.0, bias=0.0)
    ax = ax * 0.6  # a scale error: it reads 60 % of the acceleration
    _, source, imu = _energy(_log(ax, az))
    assert "disagrees with the derivative of the logged speed" in imu
    assert source.startswith("the smoothed derivative")


def test_verified_imu_is_used() -> None:
    e, source, imu = _energy(_log(*_imu(0.0)))
    assert imu.startswith("accel_mps2 is the IMU's x acceleration, mounting verified")
    assert source == "the log's odometry accel_mps2"
    assert e == pytest.approx(_true_energy_kj(), rel=0.05)


def test_local_linear_fit_on_a_parabola() -> None:
    # y = t² at exact binary steps of 1/8 s: a centred window of ±0.5 s holds 9 samples and
    # gives the exact slope 2t away from the ends
    t = np.arange(100, dtype=np.float64) * 0.125
    level, slope = local_linear_fit(t, t**2, 1.0)
    np.testing.assert_allclose(slope[4:-4], 2 * t[4:-4], atol=1e-9)
    # the line's value at the centre is the window mean: t² + mean((k/8)², k = −4..4) = t² + 60/576
    np.testing.assert_allclose(level[4:-4], t[4:-4] ** 2 + 60 / 576, atol=1e-9)
    # at the ends the window is one-sided (5 samples): still exact slope of the local chord fit
    assert slope[0] == pytest.approx(0.5, abs=1e-9)  # LS slope of t² on t = 0..0.5: 0.5
