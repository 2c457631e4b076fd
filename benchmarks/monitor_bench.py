"""Time of the monitor (timeline) and of the whole in-memory audit on a 1-hour log.

A 1-D drive of one hour: odometry and belief at 50 Hz; GNSS, LiDAR, SPaT, lead, priority
and control at 10 Hz; a stop bar every 400 m with a fixed-time signal. Prints medians of
``--repeat`` runs. Run: ``.venv/bin/python benchmarks/monitor_bench.py``.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from erl_audit.config import AuditConfig
from erl_audit.engine import audit
from erl_audit.model import DriveLog, LogMeta, Route, StopBar
from erl_audit.timeline import compute

NS = 1_000_000_000
T0 = 1_767_225_600 * NS


def hour_log(duration_s: float = 3600.0, seed: int = 0) -> DriveLog:
    rng = np.random.default_rng(seed)
    t50 = T0 + np.arange(round(duration_s * 50) + 1, dtype=np.int64) * (NS // 50)
    t10 = T0 + np.arange(round(duration_s * 10) + 1, dtype=np.int64) * (NS // 10)
    x50 = (t50 - T0) / NS
    x10 = (t10 - T0) / NS
    u = 8.0 + np.sin(x50 / 30.0)
    s = np.concatenate([[0.0], np.cumsum(0.5 * (u[1:] + u[:-1]) / 50)])
    s10 = np.interp(x10, x50, s)
    cycle = np.mod(x10, 60.0)
    phase = np.where(cycle < 30.0, "green", np.where(cycle < 33.0, "yellow", "red"))
    end = T0 + np.round(
        (x10 - cycle + np.where(cycle < 30, 30.0, np.where(cycle < 33, 33.0, 60.0))) * NS
    )
    bars = tuple(StopBar(float(d), 1, i) for i, d in enumerate(np.arange(400.0, s[-1], 400.0)))
    ch = {
        "odometry": {"t_ns": t50, "speed_mps": u},
        "belief": {"t_ns": t50, "s_m": s + 0.3 * np.sin(x50 / 7.0)},
        "gnss": {
            "t_ns": t10,
            "s_m": s10 + rng.normal(0, 1.5, len(t10)),
            "valid": rng.random(len(t10)) > 0.02,
        },
        "lidar": {"t_ns": t10, "s_m": s10 + rng.normal(0, 0.2, len(t10))},
        "spat": {
            "t_ns": t10,
            "signal_group": np.ones(len(t10), dtype=np.int64),
            "phase": phase,
            "likely_end_ns": end.astype(np.int64),
        },
        "lead": {
            "t_ns": t10,
            "gap_m": 40 + 5 * np.sin(x10 / 11.0),
            "lead_speed_mps": np.interp(x10, x50, u),
        },
        "priority": {"t_ns": t10, "active": np.zeros(len(t10), dtype=bool)},
        "control": {"t_ns": t10, "mode": np.full(len(t10), "eco")},
        "truth": {"t_ns": t50, "s_m": s},
    }
    return DriveLog(ch, LogMeta("hour", route=Route(bars)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--duration", type=float, default=3600.0)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    t = time.perf_counter()
    log = hour_log(args.duration)
    build = time.perf_counter() - t
    cfg = AuditConfig()
    mon, full = [], []
    for _ in range(args.repeat):
        t = time.perf_counter()
        c = compute(log, cfg)
        mon.append(time.perf_counter() - t)
        t = time.perf_counter()
        res = audit(log, cfg)
        full.append(time.perf_counter() - t)
    print(
        f"log: {args.duration:.0f} s, {log.message_count} rows, {len(c.timeline)} ticks, "
        f"{len(res.approaches)} approaches, {len(res.findings)} findings (built in {build:.2f} s)"
    )
    print(
        f"monitor (timeline): median {statistics.median(mon):.3f} s  runs {', '.join(f'{x:.3f}' for x in mon)}"
    )
    print(
        f"audit() in memory:  median {statistics.median(full):.3f} s  runs {', '.join(f'{x:.3f}' for x in full)}"
    )


if __name__ == "__main__":
    main()
