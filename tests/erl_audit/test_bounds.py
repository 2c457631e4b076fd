"""Time and configuration bounds (issue 13, item 4): a stray timestamp never stretches the
tick grid, a log whose grid would outgrow its content is refused in one sentence, and every
configuration key has a finite range in which the monitor is well-defined."""

from __future__ import annotations

import math
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest

from erl_audit.config import _RANGES, AuditConfig
from erl_audit.engine import audit
from erl_audit.errors import ConfigError, InputError
from erl_audit.model import OUTLIER_GAP_NS, OUTLIER_SHARE, DriveLog, LogMeta
from erl_audit.monitor import MIN_TICK_BUDGET, make_ticks

NS = 1_000_000_000
T0 = 1_700_000_000 * NS
INT64_MAX = int(np.iinfo(np.int64).max)
SAMPLE = Path(__file__).resolve().parents[2] / "sample_logs" / "S3_eco_only.mcap"


def minute_log(extra_odometry: list[int], gnss_extra: tuple[int, ...] = ()) -> DriveLog:
    """One minute of 10 Hz odometry and GNSS along s, plus the stray odometry stamps given."""
    t = T0 + np.arange(600, dtype=np.int64) * (NS // 10)
    t_odo = np.concatenate([t, np.array(extra_odometry, dtype=np.int64)])
    t_gnss = np.concatenate([t, np.array(gnss_extra, dtype=np.int64)])
    return DriveLog(
        {
            "odometry": {"t_ns": t_odo, "speed_mps": np.full(len(t_odo), 10.0)},
            "gnss": {"t_ns": t_gnss, "s_m": np.linspace(0.0, 600.0, len(t_gnss))},
        },
        LogMeta(log_id="minute"),
    )


@pytest.mark.parametrize(
    "stray",
    [INT64_MAX, T0 + 30 * 86400 * NS, T0 - 30 * 86400 * NS],
    ids=["int64max", "+30d", "-30d"],
)
def test_a_stray_timestamp_is_dropped_and_counted_not_gridded(stray: int) -> None:
    log = minute_log([stray], gnss_extra=(stray,))
    bad = [q for q in log.quality if q.kind == "implausible_time"]
    assert {(q.channel, q.count, q.severity) for q in bad} == {
        ("odometry", 1, "major"),
        ("gnss", 1, "major"),
    }
    assert len(log["odometry"]) == 600 and int(log["odometry"].t_ns.max()) < T0 + 60 * NS
    ticks = make_ticks(log, AuditConfig())
    assert len(ticks) == 600  # 59.9 s at 0.1 s: the minute itself, not the gap
    # and the audit says so in a data_quality finding
    res = audit(log)
    dq = [f for f in res.findings if f.kind == "data_quality" and "implausible" in f.sentence]
    assert dq and dq[0].severity == "major"


def test_gaps_below_an_hour_and_large_clusters_are_kept() -> None:
    # a 50-minute pause is a pause, not a glitch: nothing dropped
    log = minute_log([T0 + 50 * 60 * NS])
    assert not [q for q in log.quality if q.kind == "implausible_time"]
    assert OUTLIER_GAP_NS == 3600 * NS and OUTLIER_SHARE == 0.1
    # a glitch of 200 odometry samples (1/6 of the 1,200 in the minute, over OUTLIER_SHARE
    # = 1/10) is not an outlier: the tick budget decides
    glitch = [T0 + 30 * 86400 * NS + k * (NS // 10) for k in range(200)]
    log = minute_log(glitch)
    assert not [q for q in log.quality if q.kind == "implausible_time"]
    with pytest.raises(InputError) as err:
        make_ticks(log, AuditConfig())
    msg = str(err.value)
    # (30 d + 199 x 0.1 s) / 0.1 s + 1 = 25,920,200 ticks over 800 samples; budget
    # max(200000, 20 x 800)
    assert "25920200 ticks" in msg and f"limit of {MIN_TICK_BUDGET}" in msg
    assert "800 samples" in msg and "\n" not in msg


def test_the_tick_budget_follows_the_content() -> None:
    # 2 samples 6 hours apart (both in one cluster: the median step is the gap itself)
    log = DriveLog(
        {"odometry": {"t_ns": np.array([T0, T0 + 6 * 3600 * NS]), "speed_mps": [1.0, 1.0]}},
        LogMeta(log_id="two"),
    )
    with pytest.raises(InputError, match="216001 ticks"):
        make_ticks(log, AuditConfig())
    # the same log at dt 1 s needs 21,601 ticks: within max(200000, 40)
    assert len(make_ticks(log, AuditConfig(dt_s=1.0))) == 21601


# ------------------------------------------------------------------ configuration ranges


def _numeric_keys() -> list[str]:
    return [f.name for f in fields(AuditConfig) if f.name != "gate_policy"]


def test_every_key_has_a_finite_range() -> None:
    ranged = {r[0] for r in _RANGES}
    assert ranged == set(_numeric_keys())
    for key, lo, hi, _, _ in _RANGES:
        assert math.isfinite(lo) and math.isfinite(hi) and lo < hi, key
        default = getattr(AuditConfig(), key)
        assert lo <= default <= hi, key


def _just_outside(key: str, edge: float, is_open: bool, step: float) -> float:
    if is_open:
        return edge
    return edge + step


@pytest.mark.parametrize("key", [r[0] for r in _RANGES])
def test_out_of_range_values_are_refused_with_the_key(key: str) -> None:
    _, lo, hi, lo_open, hi_open = next(r for r in _RANGES if r[0] == key)
    is_int = isinstance(getattr(AuditConfig(), key), int)
    step = 1 if is_int else max(abs(hi - lo) * 1e-6, 1e-9)
    for bad in (
        _just_outside(key, lo, lo_open, -step),
        _just_outside(key, hi, hi_open, step),
        float("nan") if not is_int else 10**30,
    ):
        with pytest.raises(ConfigError, match=key):
            AuditConfig().with_values(**{key: int(bad) if is_int else bad})
    # the reproduction of the issue: 1e-12 s passed the old check, then divided by zero
    with pytest.raises(ConfigError, match="dt_s"):
        AuditConfig(dt_s=1e-12)


@pytest.fixture(scope="module")
def sample_log() -> DriveLog:
    from readers import open_log

    return open_log(SAMPLE)


@pytest.mark.parametrize("key", [r[0] for r in _RANGES])
def test_the_monitor_is_well_defined_at_both_ends_of_every_range(
    key: str, sample_log: DriveLog
) -> None:
    _, lo, hi, lo_open, hi_open = next(r for r in _RANGES if r[0] == key)
    is_int = isinstance(getattr(AuditConfig(), key), int)
    inside = max(abs(hi - lo) * 1e-3, 1e-6)
    for v in (lo + inside if lo_open else lo, hi - inside if hi_open else hi):
        cfg = AuditConfig().with_values(**{key: int(v) if is_int else v})
        res = audit(sample_log, cfg)
        tau = res.timeline.f("tau")
        assert len(tau) > 0 and np.all((tau >= 0.0) & (tau <= 1.0)), (key, v)
        assert np.all(np.isfinite(res.timeline.f("r_bar_m"))), (key, v)
