"""Time and size of writing ``audit.rrd`` for a 1-hour drive log.

The log: 36,000 ticks (10 Hz), odometry, belief and truth at 50 Hz (180,000 rows each),
GNSS and LiDAR at 10 Hz (36,000 each), SPaT at 1 Hz. By default the AuditResult comes
from the real ``erl_audit.engine.audit``; ``--synthetic`` builds the timeline directly
(every TIMELINE_COLUMNS column) so that only the Rerun writer is measured either way.

    .venv/bin/python benchmarks/rrd_bench.py              # median of 3 writes
    .venv/bin/python benchmarks/rrd_bench.py --runs 5 --synthetic
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import numpy.typing as npt

from erl_audit.config import AuditConfig
from erl_audit.evidence import build_evidence
from erl_audit.model import DriveLog, LogMeta, Route, StopBar, Table
from erl_audit.result import TIMELINE_COLUMNS, AuditResult, Finding
from reports.rerun_log import write_rrd

NS = 1_000_000_000
T0 = 1_767_000_000 * NS
HOUR_S = 3600


def _log(seed: int = 0) -> DriveLog:
    rng = np.random.default_rng(seed)
    t50 = T0 + np.arange(HOUR_S * 50, dtype=np.int64) * (NS // 50)
    t10 = T0 + np.arange(HOUR_S * 10, dtype=np.int64) * (NS // 10)
    speed = 12.0 + 3.0 * np.sin(np.arange(len(t50)) / 5000.0)
    s_true = np.concatenate([[0.0], np.cumsum(speed[1:] * 0.02)])
    s10 = np.interp(t10, t50, s_true)
    drift = (0.002 * np.arange(len(t50))) % 30.0  # sawtooth belief drift, m
    phases = np.array(["red", "green", "yellow"])[(np.arange(HOUR_S) // 20) % 3]
    return DriveLog(
        {
            "odometry": {"t_ns": t50, "speed_mps": speed + rng.normal(0, 0.05, len(t50))},
            "belief": {"t_ns": t50, "s_m": s_true + drift},
            "truth": {"t_ns": t50, "s_m": s_true},
            "gnss": {"t_ns": t10, "s_m": s10 + rng.normal(0, 1.5, len(t10))},
            "lidar": {"t_ns": t10 + NS // 20, "s_m": s10 + rng.normal(0, 0.2, len(t10))},
            "spat": {
                "t_ns": T0 + np.arange(HOUR_S, dtype=np.int64) * NS,
                "signal_group": np.ones(HOUR_S, dtype=np.int64),
                "phase": phases,
            },
        },
        LogMeta(log_id="bench-1h", route=Route((StopBar(float(s_true[-1]) - 50.0, 1),))),
    )


def _synthetic(log: DriveLog, seed: int = 1) -> AuditResult:
    rng = np.random.default_rng(seed)
    n = HOUR_S * 10
    t = T0 + np.arange(n, dtype=np.int64) * (NS // 10)
    cols: dict[str, npt.ArrayLike] = {c: rng.random(n) for c in TIMELINE_COLUMNS}
    cols["t_ns"] = t
    cols["tau"] = np.exp(-rng.random(n))
    cols["authority"] = np.ones(n, dtype=np.int64)
    cols["authority_recorded"] = np.ones(n, dtype=np.int64)
    cols["phase"] = np.array(["green"] * n)
    findings = tuple(
        Finding("data_quality", "minor", int(t[k]), int(t[k]) + NS, -1, f"gap {k}")
        for k in range(0, n, n // 20)
    )
    ev = build_evidence(log, AuditConfig(), t, (1,))
    return AuditResult(AuditConfig(), Table(cols), (), findings, "REVIEW", {}, ev)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--synthetic", action="store_true", help="skip the real audit")
    args = ap.parse_args()

    t = time.perf_counter()
    log = _log()
    print(f"built the 1-hour log: {log.message_count:,} rows in {time.perf_counter() - t:.2f} s")
    if args.synthetic:
        result = _synthetic(log)
    else:
        from erl_audit.engine import audit

        t = time.perf_counter()
        result = audit(log)
        print(f"audit(): {time.perf_counter() - t:.2f} s")
    print(f"timeline: {len(result.timeline):,} ticks, findings: {len(result.findings)}")

    times: list[float] = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.runs):
            path = Path(tmp) / f"audit{i}.rrd"
            t = time.perf_counter()
            write_rrd(result, path)
            times.append(time.perf_counter() - t)
            size = path.stat().st_size
    runs = ", ".join(f"{x:.2f}" for x in times)
    print(f"write_rrd: median {statistics.median(times):.2f} s (runs {runs})")
    print(f"audit.rrd: {size / 1e6:.1f} MB")


if __name__ == "__main__":
    main()
