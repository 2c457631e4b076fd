"""Plausibility checks (DESIGN §5 data_quality): each fires on a crafted log with counts, the
implausible sample is excluded from the computation, and every sample and real log is silent."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

import readers
from erl_audit.engine import audit
from erl_audit.model import NO_TIME, DriveLog, LogMeta, QualityIssue
from erl_audit.simulate import simulate
from readers.frame import finish_channels
from tests.real_data import real

from .conftest import NS, T0, times

ROOT = Path(__file__).resolve().parents[2]
CHECKS = ("implausible", "constant_time", "boot_clock", "gap", "redefined")


def _issues(log: DriveLog, kind: str, channel: str | None = None) -> list[QualityIssue]:
    return [q for q in log.quality if q.kind == kind and (channel is None or q.channel == channel)]


def _odo(n: int = 101, hz: float = 10.0) -> dict[str, Any]:
    t = times((n - 1) / hz, hz)
    return {"t_ns": t, "speed_mps": np.full(n, 10.0)}


def test_speed_above_70_dropped_and_counted() -> None:
    odo = _odo()
    odo["speed_mps"][[10, 20, 30]] = [120.0, 71.0, 70.0]  # 70.0 itself is plausible
    log = DriveLog({"odometry": odo}, LogMeta("t"))
    (q,) = [q for q in _issues(log, "implausible", "odometry") if "above 70" in q.detail]
    assert q.count == 2
    assert "up to 120.0 m/s" in q.detail
    assert q.severity == "minor"  # 2 of 101 rows < 5 %
    assert len(log["odometry"]) == 99
    assert float(log["odometry"].f("speed_mps").max()) == 70.0


def test_many_implausible_speeds_are_major() -> None:
    odo = _odo()
    odo["speed_mps"][:6] = 300.0  # 6 of 101 rows ≥ 5 %
    log = DriveLog({"odometry": odo}, LogMeta("t"))
    (q,) = _issues(log, "implausible", "odometry")
    assert (q.count, q.severity) == (6, "major")


def test_acceleration_beyond_15_ignored() -> None:
    odo = _odo()
    odo["accel_mps2"] = np.zeros(101)
    odo["accel_mps2"][[5, 6]] = [-16.0, 40.0]
    log = DriveLog({"odometry": odo}, LogMeta("t"))
    (q,) = _issues(log, "implausible", "odometry")
    assert q.count == 2
    acc = log["odometry"].f("accel_mps2")
    assert np.isnan(acc[[5, 6]]).all() and len(acc) == 101
    assert np.nansum(np.abs(acc)) == 0.0


def test_latitude_91_is_no_fix_and_no_origin() -> None:
    t = times(9.9, 10.0)
    lat = np.full(len(t), 42.0)
    lon = np.full(len(t), -71.0)
    lat[0] = 91.0  # the first fix: it must not become the ENU origin
    lat[1:] += np.arange(len(t) - 1) * 1e-5  # 1.11 m north per fix
    odo = {**_odo(len(t)), "x_m": np.zeros(len(t)), "y_m": np.zeros(len(t))}  # a pose: stay 2-D
    cols, origin, _, _ = finish_channels(
        {"odometry": odo, "gnss": {"t_ns": t, "lat_deg": lat, "lon_deg": lon}},
        route=None,
        mapping=None,
    )
    assert origin == (42.0, -71.0, 0.0)
    log = DriveLog(cols, LogMeta("t", geo_origin=origin))
    (q,) = _issues(log, "implausible", "gnss")
    assert q.count == 1 and q.t_start_ns == int(t[0])
    g = log["gnss"]
    assert len(g) == len(t) - 1
    # fix k (k ≥ 1) is (k-1)·1e-5° north of the origin: 1.112 m per step (R·π/180·1e-5)
    step = 6_371_000.0 * np.pi / 180 * 1e-5
    np.testing.assert_allclose(g.f("y_m")[:3], [0.0, step, 2 * step], rtol=2e-3, atol=1e-6)


def test_fix_thousands_of_km_away_dropped() -> None:
    t = times(9.9, 10.0)
    x = np.arange(len(t), dtype=np.float64)
    x[50] = 4.0e6  # 4000 km
    log = DriveLog(
        {"odometry": _odo(len(t)), "gnss": {"t_ns": t, "x_m": x, "y_m": np.zeros(len(t))}},
        LogMeta("t"),
    )
    (q,) = _issues(log, "implausible", "gnss")
    assert q.count == 1 and q.t_start_ns == int(t[50])
    assert float(log["gnss"].f("x_m").max()) == 99.0


def test_every_timestamp_identical_is_major() -> None:
    odo = {"t_ns": np.full(50, T0), "speed_mps": np.full(50, 3.0)}
    log = DriveLog({"odometry": odo}, LogMeta("t"))
    (q,) = _issues(log, "constant_time", "odometry")
    assert (q.count, q.severity) == (50, "major")
    res = audit(log)
    assert res.verdict != "PASS"


def test_spat_end_times_in_ms_flagged_with_the_unit_and_read_as_unknown() -> None:
    base = simulate("S3", "eco_only")
    spat = dict(base["spat"].items())
    ms = dict(spat)
    for col in ("min_end_ns", "max_end_ns", "likely_end_ns"):
        v = spat[col]
        ms[col] = np.where(v == NO_TIME, NO_TIME, v // 1_000_000)  # a forgotten units = "ms"
    unknown = dict(spat)
    for col in ("min_end_ns", "max_end_ns", "likely_end_ns"):
        unknown[col] = np.full(len(v), NO_TIME)
    chans = {k: dict(t.items()) for k, t in base.channels.items()}
    log_ms = DriveLog({**chans, "spat": ms}, base.meta)
    log_unknown = DriveLog({**chans, "spat": unknown}, base.meta)
    known = int(np.sum(spat["min_end_ns"] != NO_TIME))
    assert known > 0
    issues = {q.detail.split()[1]: q for q in _issues(log_ms, "implausible", "spat")}
    assert issues["min_end_ns"].count == known
    assert 'units = "ms"' in issues["min_end_ns"].detail
    assert issues["min_end_ns"].severity == "major"
    assert (log_ms["spat"]["min_end_ns"] == NO_TIME).all()

    def core(log: DriveLog) -> list[tuple[str, str, int]]:
        return [
            (f.kind, f.severity, f.t_start_ns)
            for f in audit(log).findings
            if f.kind != "data_quality"
        ]

    assert core(log_ms) == core(log_unknown)


def test_odometry_gap_against_its_own_rate() -> None:
    t = np.concatenate([times(10.0, 10.0), times(10.0, 10.0, start_s=50.0)])  # a 40 s gap
    log = DriveLog({"odometry": {"t_ns": t, "speed_mps": np.ones(len(t))}}, LogMeta("t"))
    (q,) = _issues(log, "gap", "odometry")
    assert q.count == 1
    assert "the longest 40.0 s" in q.detail and "longer than 1.00 s" in q.detail
    assert q.severity == "major"  # 40 s of a 60 s span
    assert (q.t_start_ns, q.t_end_ns) == (T0 + 10 * NS, T0 + 50 * NS)


def test_short_gap_at_a_slow_rate_is_not_a_gap() -> None:
    t = times(60.0, 1.0)  # 1 Hz: a 5 s step is a gap only beyond 10 s
    t = np.concatenate([t[:10], t[14:]])
    log = DriveLog({"odometry": {"t_ns": t, "speed_mps": np.ones(len(t))}}, LogMeta("t"))
    assert _issues(log, "gap") == []


def test_boot_clock_noted() -> None:
    t = np.arange(11, dtype=np.int64) * NS + 5 * NS  # 5 s after boot
    log = DriveLog({"odometry": {"t_ns": t, "speed_mps": np.ones(11)}}, LogMeta("t"))
    (q,) = _issues(log, "boot_clock")
    assert q.severity == "info" and "t_ns 5000000000" in q.detail


def test_channel_id_redefined_with_another_schema(tmp_path: Path) -> None:
    from mcap.records import Channel
    from mcap.writer import Writer

    from erl_audit.simulate import start_ns

    p = tmp_path / "redef.mcap"
    t0 = start_ns("S0")
    with p.open("wb") as fh:
        w = Writer(fh, use_chunking=False)
        w.start(profile="", library="test")
        schema = b'{"type": "object"}'
        s1 = w.register_schema("erl_audit.Odometry", "jsonschema", schema)
        s2 = w.register_schema("erl_audit.Gnss", "jsonschema", schema)
        w.register_channel("/odometry", "json", s1)
        for k in range(5):
            w.add_message(1, log_time=t0 + k * NS // 10, data=b'{"speed_mps": 1.0}', publish_time=0)
        again = Channel(id=1, topic="/gnss", message_encoding="json", schema_id=s2, metadata={})
        again.write(w._Writer__record_builder)  # type: ignore[attr-defined]
        for k in range(5, 8):
            w.add_message(1, log_time=t0 + k * NS // 10, data=b'{"s_m": 3.0}', publish_time=0)
        w.finish()  # type: ignore[no-untyped-call]
    log = readers.open_log(p)
    (q,) = _issues(log, "redefined")
    assert (q.count, q.severity, q.channel) == (3, "major", "odometry")
    assert len(log["odometry"]) == 5


def _sample_and_real_logs() -> list[Path]:
    logs = [p for p in sorted((ROOT / "sample_logs").iterdir()) if p.name != "README.md"]
    husky = real("husky_ros2", "husky_parking_lot.mcap")
    return logs + ([husky] if husky.is_file() else [])


@pytest.mark.parametrize("path", _sample_and_real_logs(), ids=lambda p: p.name)
def test_silent_on_sample_and_real_logs(path: Path) -> None:
    log = readers.open_log(path)
    assert [q for q in log.quality if q.kind in CHECKS] == []


def test_silent_on_the_real_ode_spat() -> None:
    f = real("ode_spat", "SPATs.csv")
    if not f.is_file():
        pytest.skip("shared/data/real/ode_spat is not present")
    from readers import ode_spat

    cols, _, _ = ode_spat.read_spat_file(f)
    t0 = int(cols["t_ns"][0])
    wall = 1_700_000_000 * NS  # put the replay on a wall clock; end times move with it
    spat = {
        k: (np.where(v == NO_TIME, NO_TIME, v + wall) if k.endswith("_ns") else v)
        for k, v in cols.items()
    }
    odo = {"t_ns": t0 + wall + np.arange(40) * NS // 10, "speed_mps": np.ones(40)}
    log = DriveLog({"odometry": odo, "spat": spat}, LogMeta("ode"))
    assert [q for q in log.quality if q.kind in CHECKS] == []


def test_boot_clock_is_never_shown_as_a_1970_date(tmp_path: Path) -> None:
    from erl_audit.wording import fmt_utc
    from readers.native_csv import write_csv

    assert fmt_utc(5 * NS) == "boot clock +5.000 s"
    assert fmt_utc(5_250_000_000, short=True) == "boot +5.250 s"
    assert fmt_utc(T0).startswith("2026-01-01 00:00:00")  # wall time unchanged
    t = np.arange(11, dtype=np.int64) * NS + 5 * NS
    log = DriveLog({"odometry": {"t_ns": t, "speed_mps": np.ones(11)}}, LogMeta("boot"))
    text = readers.describe(write_csv(log, tmp_path / "boot"))
    assert "1970" not in text and "boot_clock" in text


def test_speed_changing_faster_than_15_is_flagged() -> None:
    odo = _odo()  # 10 Hz, 101 samples
    odo["speed_mps"][50:] = 0.0  # 20 m/s... to 0 between two samples
    odo["speed_mps"][:50] = 20.0
    log = DriveLog({"odometry": odo}, LogMeta("t"))
    (q,) = _issues(log, "implausible", "odometry")
    # the least-squares slope over ±0.5 s (11 samples, Σt² = 1.1 s²) at the step is
    # 20·0.1·(−15)/1.1 = −27.3 m/s²; it stays beyond 15 m/s² from 3 samples before the last
    # 20 m/s to 4 after: 8 samples (|slope| 16.4, 21.8, 25.5, 27.3, 27.3, 25.5, 21.8, 16.4)
    assert q.count == 8 and "up to 27.3 m/s²" in q.detail
    assert (q.t_start_ns, q.t_end_ns) == (T0 + 46 * NS // 10, T0 + 53 * NS // 10)
    assert q.severity == "major"  # 8 of 101 ≥ 5 %
    assert len(log["odometry"]) == 101  # reported, not dropped: which sample is wrong is unknown
