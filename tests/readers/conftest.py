"""Fixtures for the reader tests: a DriveLog with every channel, built with numpy."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.writer import IndexType

from erl_audit.model import NO_TIME, DriveLog, LogMeta, Plan, Route, StopBar

T0_NS = 1_700_000_000_123_456_789

#: options of the mcap library's Writer for a file without a summary (no index, no
#: statistics, no summary offsets, channels and schemas written once)
NO_SUMMARY: dict[str, Any] = {
    "index_types": IndexType.NONE,
    "repeat_channels": False,
    "repeat_schemas": False,
    "use_statistics": False,
    "use_summary_offsets": False,
}


def _ticks(rng: np.random.Generator, seconds: float, hz: float) -> np.ndarray:
    n = int(seconds * hz)
    period = round(1e9 / hz)
    jitter = rng.integers(0, period // 10, n) if n else np.zeros(0, np.int64)
    return (T0_NS + np.arange(n, dtype=np.int64) * period + jitter).astype(np.int64)


def make_log(seed: int = 0, seconds: float = 20.0, log_id: str = "drive-001") -> DriveLog:
    """A 1-D log with all ten channels, NaNs, unknown (NO_TIME) ends, bools and strings."""
    rng = np.random.default_rng(seed)
    t_odo = _ticks(rng, seconds, 50)
    speed = 10.0 + rng.normal(0, 0.5, len(t_odo))
    accel = rng.normal(0, 0.3, len(t_odo))
    accel[::17] = np.nan
    s_true = np.cumsum(speed) * 0.02
    t_gnss = _ticks(rng, seconds, 10)
    gnss_s = np.interp(t_gnss, t_odo, s_true) + rng.normal(0, 1.5, len(t_gnss))
    h_acc = rng.uniform(0.5, 3.0, len(t_gnss))
    h_acc[::7] = np.nan
    t_lid = _ticks(rng, seconds, 10)
    t_spat = _ticks(rng, seconds, 2)
    n_spat = len(t_spat)
    spat_t = np.repeat(t_spat, 2)
    groups = np.tile(np.array([1, 2], dtype=np.int64), n_spat)
    phases = rng.choice(np.array(["red", "yellow", "green"]), 2 * n_spat)
    min_end = spat_t + rng.integers(1_000_000_000, 5_000_000_000, 2 * n_spat)
    max_end = min_end + 3_000_000_000
    likely = min_end + 1_000_000_000
    min_end[::3] = NO_TIME
    likely[1::4] = NO_TIME
    t_per = _ticks(rng, seconds, 5)
    t_lead = _ticks(rng, seconds, 10)
    t_pri = _ticks(rng, seconds, 1)
    t_ctl = _ticks(rng, seconds, 10)
    modes = np.where(np.arange(len(t_ctl)) < len(t_ctl) // 2, "eco", "fallback")
    meta = LogMeta(
        log_id=log_id,
        vehicle_id="veh-7",
        scenario="S3",
        variant="erl_gated",
        route=Route(
            stop_bars=(
                StopBar(s_m=150.0, signal_group=1, intersection_id=101, name="Main & 1st"),
                StopBar(s_m=420.5, signal_group=2, intersection_id=None, name=""),
            )
        ),
        plan=Plan(
            green_start_ns=T0_NS + 12_000_000_000,
            green_end_ns=None,
            planned_arrival_ns=T0_NS + 14_500_000_000,
        ),
        extra={"seed": seed, "note": "unit test"},
    )
    channels = {
        "odometry": {
            "t_ns": t_odo,
            "speed_mps": speed,
            "accel_mps2": accel,
            "yaw_rate_rps": rng.normal(0, 0.01, len(t_odo)),
        },
        "belief": {"t_ns": t_odo, "s_m": s_true + rng.normal(0, 0.2, len(t_odo))},
        "gnss": {
            "t_ns": t_gnss,
            "s_m": gnss_s,
            "valid": rng.random(len(t_gnss)) > 0.1,
            "h_acc_m": h_acc,
        },
        "lidar": {
            "t_ns": t_lid,
            "s_m": np.interp(t_lid, t_odo, s_true) + rng.normal(0, 0.3, len(t_lid)),
            "valid": rng.random(len(t_lid)) > 0.05,
            "score": rng.uniform(0, 1, len(t_lid)),
        },
        "spat": {
            "t_ns": spat_t,
            "signal_group": groups,
            "phase": phases,
            "min_end_ns": min_end,
            "max_end_ns": max_end,
            "likely_end_ns": likely,
        },
        "perception": {
            "t_ns": t_per,
            "phase": rng.choice(np.array(["red", "green", "unknown"]), len(t_per)),
            "signal_group": np.ones(len(t_per), dtype=np.int64),
        },
        "lead": {
            "t_ns": t_lead,
            "gap_m": rng.uniform(10, 40, len(t_lead)),
            "lead_speed_mps": rng.uniform(5, 12, len(t_lead)),
            "lead_accel_mps2": rng.normal(0, 1, len(t_lead)),
        },
        "priority": {"t_ns": t_pri, "active": np.arange(len(t_pri)) % 5 == 3},
        "control": {"t_ns": t_ctl, "mode": modes, "accel_cmd_mps2": rng.normal(0, 1, len(t_ctl))},
        "truth": {"t_ns": t_odo, "s_m": s_true, "speed_mps": speed},
    }
    return DriveLog(channels, meta)


@pytest.fixture
def drive_log() -> DriveLog:
    return make_log()


@pytest.fixture
def good_mcap(tmp_path: Path, drive_log: DriveLog) -> Path:
    """A native MCAP of ``drive_log`` in many small chunks (so damage hits one of many)."""
    from readers.native_mcap import write_mcap

    return write_mcap(drive_log, tmp_path / "good.mcap", chunk_size=16 * 1024)
