"""Regressions for problems a review of the core found (each test states the case)."""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt
import pytest

from erl_audit.config import AuditConfig
from erl_audit.engine import audit
from erl_audit.model import NO_TIME, DriveLog, LogMeta, Route, StopBar
from erl_audit.timeline import compute
from tests.erl_audit.conftest import NS, T0, const, lead_table, make_log, secs, spat_table, times

CFG = AuditConfig()


def test_each_approach_gets_its_own_bar_when_earlier_bars_are_behind() -> None:
    # starts at 500 m, past bars at 100 and 200: the one approach is the one to the bar at 600
    to, ts = times(20, 50), times(20, 10)
    log = DriveLog(
        {
            "odometry": {"t_ns": to, "speed_mps": np.full(len(to), 5.0)},
            "gnss": {"t_ns": ts, "s_m": 500 + 5 * secs(ts)},
        },
        LogMeta("t", route=Route((StopBar(100.0, 1), StopBar(200.0, 2), StopBar(600.0, 3)))),
    )
    res = audit(log, CFG)
    assert [a.stop_bar.s_m for a in res.approaches if a.stop_bar] == [600.0]
    assert res.timeline.f("dist_to_go_m")[0] == pytest.approx(100.0)
    assert res.approaches[0].recorded.clearance_m == pytest.approx(0.0, abs=1e-6)


def _ctrl(modes: Any, tc: Any, **extra: Any) -> DriveLog:
    return make_log(
        duration_s=20.0,
        speed=8.0,
        belief=lambda x: 8.0 * x,
        lidar=lambda x: 8.0 * x,
        extra={
            "control": {"t_ns": tc, "mode": modes},
            "priority": {"t_ns": tc, "active": secs(tc) >= 3.0},
            **extra,
        },
        bar_s_m=300.0,  # the drive (0–160 m) is one approach from its start (spec v1.1)
    )


def test_an_earlier_unrelated_fallback_does_not_confirm_a_later_revocation() -> None:
    tc = times(20, 10)
    x = secs(tc)
    res = audit(_ctrl(np.where((x >= 1.0) & (x < 2.0), "fallback", "eco"), tc), CFG)
    ap = res.approaches[0]
    assert ap.revocation_ns is not None and (ap.revocation_ns - T0) / NS > 3.0
    assert ap.outcome == "missed"
    assert ap.recorded_revocation_ns is None
    # the early fallback itself is spurious: the recomputed gate kept authority then
    assert [f.kind for f in res.findings].count("spurious_revocation") == 1


def test_a_manual_takeover_at_the_trigger_confirms_it() -> None:
    tc = times(20, 10)
    t_rev = audit(_ctrl(np.full(len(tc), "eco"), tc), CFG).approaches[0].revocation_ns
    assert t_rev is not None
    res = audit(_ctrl(np.where(tc >= t_rev, "manual", "eco"), tc), CFG)
    assert res.approaches[0].outcome == "confirmed"
    f = next(f for f in res.findings if f.kind == "confirmed_revocation")
    assert "the driver took over (manual mode)" in f.sentence


def test_a_breach_before_the_trigger_does_not_make_a_missed_revocation_critical() -> None:
    tc = times(20, 10)
    x = secs(tc)
    lead = lead_table(tc[x < 2.0], 4.0, 8.0, 0.0)  # below g_min, but only before 2 s
    res = audit(_ctrl(np.full(len(tc), "eco"), tc, lead=lead), CFG)
    f = next(f for f in res.findings if f.kind == "missed_revocation")
    assert f.severity == "major"
    assert "behind the lead" not in f.sentence


def test_truth_is_not_held_past_its_end() -> None:
    # truth covers 0–5 s of a 30 s drive: no error (and no bound violation) after it ends,
    # and clearance comes from a source that covers the approach
    tt = times(5, 50)
    log = make_log(
        duration_s=30.0,
        speed=10.0,
        belief=lambda x: 10.0 * x,
        gnss=lambda x: 10.0 * x,
        extra={"truth": {"t_ns": tt, "s_m": 10.0 * secs(tt)}},
        bar_s_m=500.0,
    )
    res = audit(log, CFG)
    err = res.timeline.f("error_m")
    assert np.isfinite(err[secs(res.timeline.t_ns) < 5.0]).all()
    assert np.isnan(err[secs(res.timeline.t_ns) > 6.0]).all()
    assert res.approaches[0].position_source == "gnss"
    assert res.approaches[0].recorded.clearance_m == pytest.approx(200.0, abs=1e-6)
    assert not [f for f in res.findings if f.kind == "bound_violation"]


def test_a_perfect_log_has_no_bound_violation_from_float_noise() -> None:
    log = make_log(
        duration_s=20.0,
        speed=7.0,
        gnss=lambda x: 7.0 * x,
        extra={"truth": {"t_ns": times(20, 50), "s_m": 7.0 * secs(times(20, 50))}},
    )
    assert not [f for f in audit(log, CFG).findings if f.kind == "bound_violation"]


def _spat(t: Any, phase: str, likely: int = NO_TIME, hi: int = NO_TIME) -> dict[str, Any]:
    return spat_table(t, phase, likely_end_ns=likely, max_end_ns=hi)


def test_a_green_that_must_end_before_the_eta_is_not_green_at_the_eta() -> None:
    # green with only max_end = 5 s known; ETA ≈ 20 s: the stop bar is a live constraint
    tp = times(10, 10)
    log = make_log(
        duration_s=10.0,
        speed=10.0,
        belief=lambda x: 0 * x,
        lidar=lambda x: 0 * x,
        extra={"spat": _spat(tp, "green", hi=T0 + 5 * NS)},
        bar_s_m=200.0,
    )
    assert compute(log, CFG).timeline["constraint"][0] == 1


def test_stale_green_does_not_clear_the_stop_bar() -> None:
    tp = times(0, 10)  # one green message at 0 s with an open end
    log = make_log(
        duration_s=30.0,
        speed=0.0,
        belief=const(100.0),
        lidar=const(100.0),
        extra={"spat": _spat(tp, "green")},
        bar_s_m=150.0,
    )
    tl = compute(log, CFG).timeline
    x = secs(tl.t_ns)
    assert (tl["constraint"][x < 1.9] == 0).all()
    assert (tl["constraint"][x > 2.1] == 1).all()


def test_no_staleness_before_the_first_spat_message() -> None:
    # the vehicle enters V2I range at 15 s: before that there is no SPaT, not stale SPaT
    tp = times(15, 10, start_s=15.0)
    log = make_log(
        duration_s=30.0,
        speed=5.0,
        belief=lambda x: 5 * x,
        lidar=lambda x: 5 * x,
        extra={"spat": _spat(tp, "green", likely=T0 + 60 * NS)},
        bar_s_m=400.0,
    )
    res = audit(log, CFG)
    assert float(np.max(res.timeline.f("s_stale"))) == 0.0
    assert res.approaches[0].revocation_ns is None


def test_unresolved_signal_group_counts_the_stop_bar_and_no_red() -> None:
    # two groups (red and green) and a bar that names none: timing cannot be attributed
    tp = times(20, 10)
    both = {
        k: np.concatenate([a, b])
        for (k, a), b in zip(
            _spat(tp, "red", likely=T0 + 90 * NS).items(),
            _spat(tp, "green", likely=T0 + 90 * NS).values(),
            strict=True,
        )
    }
    both["signal_group"] = np.concatenate([np.ones(len(tp), np.int64), np.full(len(tp), 2)])
    log = DriveLog(
        {
            "odometry": {"t_ns": times(20, 50), "speed_mps": np.full(1001, 10.0)},
            "lidar": {"t_ns": tp, "s_m": 10 * secs(tp)},
            "spat": both,
        },
        LogMeta("g", route=Route((StopBar(150.0),))),
    )
    res = audit(log, CFG)
    assert set(res.timeline["phase"].tolist()) == {"unknown"}
    assert (res.timeline["constraint"][res.timeline.f("dist_to_go_m") > 0] == 1).all()
    assert not res.approaches[0].recorded.ran_red


def test_lead_availability_follows_its_rate() -> None:
    # a 1 Hz V2V lead stays available between its messages (1.5 × its period)
    tl_ = times(10, 1)
    lead = lead_table(tl_, 40.0, 10.0, -2.0)
    log = make_log(speed=10.0, belief=const(0.0), lidar=const(0.0), extra={"lead": lead})
    tl = compute(log, CFG).timeline
    assert np.allclose(tl.f("rho_lead"), (100 / 120) / 2.5)


def test_nan_valid_flag_is_not_valid() -> None:
    ts = times(2, 10)
    valid = np.where(np.arange(len(ts)) % 2 == 0, 1.0, np.nan)
    log = make_log(
        duration_s=2.0,
        belief=const(0.0),
        extra={"gnss": {"t_ns": ts, "s_m": np.zeros(len(ts)), "valid": valid}},
    )
    assert log["gnss"]["valid"].tolist() == [bool(i % 2 == 0) for i in range(len(ts))]


def test_clearance_source_judged_on_the_approach_own_interval() -> None:
    """SPaT from 3 s before the drive to 4 s after GNSS ends: GNSS still covers the vehicle's
    own interval, so the clearance is the GNSS rest point (DESIGN §6), not the belief's."""

    def true_speed(x: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        # 10 m/s for 5 s, then −2.5 m/s² to rest at 9 s: 50 m + 20 m = 70 m
        return np.clip(np.where(x < 5.0, 10.0, 10.0 - 2.5 * (x - 5.0)), 0.0, None)

    def true_pos(x: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        xb = np.clip(x, 5.0, 9.0) - 5.0
        return np.minimum(x, 5.0) * 10.0 + 10.0 * xb - 1.25 * xb**2

    ts = times(22.0, 10.0, start_s=-3.0)  # SPaT from −3 s to 19 s (the drive: 0–15 s)
    spat = spat_table(ts, "red")
    # the odometry over-reads by 5 %: the dead-reckoned belief comes to rest at 73.5 m
    log = make_log(
        duration_s=15.0,
        speed=lambda x: 1.05 * true_speed(x),
        gnss=true_pos,
        extra={"spat": spat},
        bar_s_m=75.0,
    )
    assert log.start_ns == int(ts[0]) and log.end_ns == int(ts[-1])
    assert secs(np.array([log["gnss"].t_ns[-1]]))[0] == 15.0
    res = audit(log)
    (ap,) = res.approaches
    assert ap.position_source == "gnss"
    assert ap.recorded.clearance_m == pytest.approx(75.0 - 70.0, abs=0.01)
