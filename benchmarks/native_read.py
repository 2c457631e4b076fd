"""Read throughput of the native MCAP reader against raw ``mcap`` StreamReader iteration.

Generates a 1-hour native log (~540k messages: odometry, belief and truth at 50 Hz is too
many, so odometry + belief at 50 Hz, gnss, lidar, spat, lead and control at 10 Hz), then
times, medians of ``--repeat`` runs, warm cache:

- raw: ``mcap.stream_reader.StreamReader(f).records`` iterated, nothing decoded;
- engine: ``readers._mcap_io.read_mcap_content`` (records, CRCs, JSON decode, numpy columns);
- read_mcap: the above plus DriveLog construction and validation;
- read + audit: ``read_mcap`` then ``erl_audit.engine.audit`` (the later issue's criterion:
  at most 1.5x raw).

Usage: ``.venv/bin/python benchmarks/native_read.py [--seconds 3600] [--repeat 3] [--out F]``
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from erl_audit.model import DriveLog, LogMeta, Route, StopBar
from readers._mcap_io import read_mcap_content
from readers.native_mcap import read_mcap, write_mcap

T0 = 1_700_000_000_000_000_000


def make_hour_log(seconds: float) -> DriveLog:
    rng = np.random.default_rng(1)

    def ticks(hz: float) -> np.ndarray:
        n = int(seconds * hz)
        return T0 + np.arange(n, dtype=np.int64) * int(1e9 / hz)

    t50, t10 = ticks(50), ticks(10)
    n50, n10 = len(t50), len(t10)
    speed = 12 + rng.normal(0, 0.5, n50)
    s = np.cumsum(speed) * 0.02
    s10 = np.interp(t10, t50, s)
    return DriveLog(
        {
            "odometry": {"t_ns": t50, "speed_mps": speed, "accel_mps2": rng.normal(0, 0.3, n50)},
            "belief": {"t_ns": t50, "s_m": s + rng.normal(0, 0.2, n50)},
            "gnss": {
                "t_ns": t10,
                "s_m": s10 + rng.normal(0, 1.5, n10),
                "valid": rng.random(n10) > 0.05,
                "h_acc_m": rng.uniform(0.5, 3, n10),
            },
            "lidar": {
                "t_ns": t10,
                "s_m": s10 + rng.normal(0, 0.3, n10),
                "valid": np.ones(n10, bool),
            },
            "spat": {
                "t_ns": t10,
                "signal_group": np.ones(n10, np.int64),
                "phase": rng.choice(np.array(["red", "green"]), n10),
                "min_end_ns": t10 + 2_000_000_000,
                "max_end_ns": t10 + 5_000_000_000,
                "likely_end_ns": t10 + 3_000_000_000,
            },
            "lead": {
                "t_ns": t10,
                "gap_m": rng.uniform(10, 40, n10),
                "lead_speed_mps": rng.uniform(5, 12, n10),
            },
            "control": {
                "t_ns": t10,
                "mode": np.full(n10, "eco"),
                "accel_cmd_mps2": rng.normal(0, 1, n10),
            },
        },
        LogMeta(log_id="hour", route=Route((StopBar(500.0, 1),))),
    )


def _median(fn: Callable[[], object], repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def _raw(path: Path) -> int:
    from mcap.stream_reader import StreamReader

    n = 0
    with path.open("rb") as fh:
        for _ in StreamReader(fh).records:
            n += 1
    return n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3600.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--out", type=Path, default=None, help="keep the generated file here")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = args.out or Path(tmp) / "hour.mcap"
        log = make_hour_log(args.seconds)
        t = time.perf_counter()
        write_mcap(log, path)
        t_write = time.perf_counter() - t
        n_msgs = len(log["odometry"]) + len(log["belief"]) + 5 * len(log["gnss"])
        print(
            f"file: {path.stat().st_size / 1e6:.1f} MB, {n_msgs} messages, written in {t_write:.2f} s"
        )
        t_raw = _median(lambda: _raw(path), args.repeat)
        t_eng = _median(lambda: read_mcap_content(path), args.repeat)
        t_full = _median(lambda: read_mcap(path), args.repeat)
        from erl_audit.engine import audit

        t_audit = _median(lambda: audit(read_mcap(path)), args.repeat)
        for label, sec in (
            ("raw StreamReader", t_raw),
            ("engine (decoded columns)", t_eng),
            ("read_mcap (DriveLog)", t_full),
            ("read_mcap + audit", t_audit),
        ):
            print(
                f"{label:26s} {sec:6.2f} s  {n_msgs / sec / 1e3:7.0f}k msg/s  {sec / t_raw:5.2f}x raw"
            )


if __name__ == "__main__":
    main()
