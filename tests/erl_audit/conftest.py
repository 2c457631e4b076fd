"""Small hand-made logs for the core tests: every value in them is chosen so the expected
monitor output can be computed by hand."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest

from erl_audit.model import DriveLog, LogMeta, Plan, Route, StopBar

NS = 1_000_000_000
T0 = 1_767_225_600 * NS  # 2026-01-01T00:00:00Z


def times(duration_s: float, hz: float, start_s: float = 0.0) -> npt.NDArray[np.int64]:
    n = round(duration_s * hz) + 1
    return T0 + round(start_s * NS) + np.arange(n, dtype=np.int64) * round(NS / hz)


def secs(t: npt.NDArray[np.int64]) -> npt.NDArray[np.float64]:
    return (t - T0).astype(np.float64) / NS


def make_log(
    *,
    duration_s: float = 10.0,
    speed: float | Callable[[npt.NDArray[np.float64]], npt.NDArray[np.float64]] = 0.0,
    belief: Callable[[npt.NDArray[np.float64]], npt.NDArray[np.float64]] | None = None,
    gnss: Callable[[npt.NDArray[np.float64]], npt.NDArray[np.float64]] | None = None,
    lidar: Callable[[npt.NDArray[np.float64]], npt.NDArray[np.float64]] | None = None,
    extra: Mapping[str, Mapping[str, Any]] | None = None,
    bar_s_m: float | None = None,
    plan: Plan | None = None,
    sensor_hz: float = 10.0,
    odo_hz: float = 50.0,
) -> DriveLog:
    """A 1-D log: odometry at odo_hz, belief/gnss/lidar given as functions of seconds."""
    to = times(duration_s, odo_hz)
    ts = times(duration_s, sensor_hz)
    xo = secs(to)
    xs = secs(ts)
    u = np.full(len(to), float(speed)) if not callable(speed) else speed(xo)
    ch: dict[str, Any] = {"odometry": {"t_ns": to, "speed_mps": u}}
    if belief is not None:
        ch["belief"] = {"t_ns": to, "s_m": belief(xo)}
    if gnss is not None:
        ch["gnss"] = {"t_ns": ts, "s_m": gnss(xs)}
    if lidar is not None:
        ch["lidar"] = {"t_ns": ts, "s_m": lidar(xs)}
    ch.update(extra or {})
    route = Route((StopBar(bar_s_m, 1, 1, "bar"),)) if bar_s_m is not None else None
    return DriveLog(ch, LogMeta("test", route=route, plan=plan))


def lead_table(
    t: npt.NDArray[np.int64], gap_m: float, speed_mps: float, accel_mps2: float
) -> dict[str, Any]:
    """A lead channel with constant gap, speed and acceleration at the times t."""
    n = len(t)
    return {
        "t_ns": t,
        "gap_m": np.full(n, gap_m),
        "lead_speed_mps": np.full(n, speed_mps),
        "lead_accel_mps2": np.full(n, accel_mps2),
    }


def spat_table(
    t: npt.NDArray[np.int64], phase: str | npt.NDArray[np.str_], **times_ns: Any
) -> dict[str, Any]:
    """A SPaT channel of signal group 1 at the times t: ``phase`` one phase for every
    message or one per message; ``times_ns`` more time columns (``likely_end_ns``,
    ``max_end_ns``), each one time for every message or one per message."""
    n = len(t)
    out: dict[str, Any] = {
        "t_ns": t,
        "signal_group": np.ones(n, dtype=np.int64),
        "phase": np.full(n, phase) if isinstance(phase, str) else phase,
    }
    for name, v in times_ns.items():
        out[name] = np.full(n, v, dtype=np.int64) if np.isscalar(v) else v.astype(np.int64)
    return out


def const(v: float) -> Callable[[npt.NDArray[np.float64]], npt.NDArray[np.float64]]:
    return lambda x: np.full(len(x), v)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(0)
