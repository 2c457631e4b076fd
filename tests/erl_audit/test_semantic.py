"""The semantic indicator on constructed SPaT sequences, the interaction indicator, and the
stop-bar constraint switching with the ETA (DESIGN §3.8, §4)."""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt
import pytest

from erl_audit.config import AuditConfig
from erl_audit.model import NO_TIME, Plan
from erl_audit.timeline import compute
from tests.erl_audit.conftest import NS, T0, const, lead_table, make_log, secs, spat_table, times

CFG = AuditConfig()


def spat(
    duration_s: float,
    phase_of: Any,
    end_of: Any,
    stop_at_s: float | None = None,
) -> dict[str, npt.NDArray[Any]]:
    """A 10 Hz SPaT stream for signal group 1; phase_of/end_of map seconds to phase / end (s)."""
    t = times(duration_s, 10.0)
    x = secs(t)
    if stop_at_s is not None:
        keep = x <= stop_at_s + 1e-9
        t, x = t[keep], x[keep]
    ph = np.array([phase_of(v) for v in x])
    ends = np.array([end_of(v) for v in x], dtype=np.float64)
    likely = np.where(np.isfinite(ends), T0 + np.round(ends * NS), NO_TIME).astype(np.int64)
    return spat_table(t, ph, likely_end_ns=likely)


def timeline(
    sp: dict[str, Any],
    *,
    plan: Plan | None = None,
    s: float = 0.0,
    u: float = 0.0,
    duration_s: float = 30.0,
) -> Any:
    log = make_log(
        duration_s=duration_s,
        speed=u,
        belief=(lambda x: s + u * x),
        lidar=(lambda x: s + u * x),
        extra={"spat": sp},
        bar_s_m=150.0,
        plan=plan,
    )
    return compute(log, CFG).timeline


def at(tl: Any, col: str, t_s: float) -> float:
    i = int(np.argmin(np.abs(secs(tl.t_ns) - t_s)))
    return float(tl[col][i])


PLAN = Plan(T0 + 15 * NS, T0 + 45 * NS, T0 + 17 * NS)


def test_green_announced_and_kept_is_zero() -> None:
    sp = spat(30, lambda x: "red" if x < 15 else "green", lambda x: 15.0 if x < 15 else 45.0)
    tl = timeline(sp, plan=PLAN)
    assert np.all(tl.f("s_timing") == 0.0)
    assert np.all(tl.f("s_sem") == 0.0)
    # and without a recorded plan (premise = the window first announced): also 0
    assert np.all(timeline(sp).f("s_timing") == 0.0)


def test_green_moved_later_ramps_to_one() -> None:
    # the red's announced end moves 1 s later every second from 10 s: 16, 17, 18, ...
    def end(x: float) -> float:
        return 15.0 if x < 10 else 15.0 + np.floor(x - 9)

    sp = spat(30, lambda x: "red", end)
    tl = timeline(sp, plan=PLAN)
    assert at(tl, "s_timing", 9.5) == 0.0
    assert at(tl, "s_timing", 10.5) == pytest.approx(1 / 5)  # green 1 s late, T_s = 5 s
    assert at(tl, "s_timing", 12.5) == pytest.approx(3 / 5)
    assert at(tl, "s_timing", 14.5) == pytest.approx(1.0)
    assert at(tl, "s_timing", 20.0) == pytest.approx(1.0)


def test_red_outlasting_its_unknown_end_counts_from_now() -> None:
    # red with unknown end: the green cannot start before now; late by (t − 15 s) after 15 s
    sp = spat(30, lambda x: "red", lambda x: np.nan)
    tl = timeline(sp, plan=PLAN)
    assert at(tl, "s_timing", 14.0) == 0.0
    assert at(tl, "s_timing", 17.0) == pytest.approx(2 / 5)


def test_green_cut_short() -> None:
    # green from 15 s announced to end at 45 s; at 20 s the end moves to 42 s, at 25 s to 35 s
    def end(x: float) -> float:
        return 15.0 if x < 15 else 45.0 if x < 20 else 42.0 if x < 25 else 35.0

    sp = spat(30, lambda x: "red" if x < 15 else "green", end)
    tl = timeline(sp, plan=PLAN)
    assert at(tl, "s_timing", 19.5) == 0.0
    assert at(tl, "s_timing", 22.0) == pytest.approx(3 / 5)
    assert at(tl, "s_timing", 27.0) == pytest.approx(1.0)


def test_correct_stop_at_announced_red_is_zero() -> None:
    # no plan: the approach starts under a red announced to last until 40 s; the vehicle
    # stands 5 m before the bar; the red lasts as announced
    sp = spat(30, lambda x: "red", lambda x: 40.0)
    tl = timeline(sp, s=145.0)
    assert np.all(tl.f("s_timing") == 0.0)
    assert np.all(tl.f("s_sem") == 0.0)


def test_timing_mismatch_only_matters_before_the_bar() -> None:
    sp = spat(30, lambda x: "red", lambda x: 25.0)  # red until 25 s against a plan of 15 s
    tl = timeline(sp, plan=PLAN, s=100.0, u=5.0)  # passes the bar (150 m) at 10 s
    assert at(tl, "s_timing", 5.0) == pytest.approx(1.0)
    assert at(tl, "s_timing", 12.0) == 0.0


def test_stale_stream() -> None:
    sp = spat(
        30,
        lambda x: "red" if x < 15 else "green",
        lambda x: 15.0 if x < 15 else 45.0,
        stop_at_s=5.0,
    )
    tl = timeline(sp, plan=PLAN)
    assert at(tl, "s_stale", 6.5) == 0.0
    assert at(tl, "s_stale", 12.0) == pytest.approx((7.0 - 2.0) / 8.0)
    assert at(tl, "s_stale", 20.0) == pytest.approx(1.0)
    assert at(tl, "s_sem", 12.0) == pytest.approx((7.0 - 2.0) / 8.0)


def test_no_spat_channel_gives_zero_and_says_so() -> None:
    from erl_audit.engine import audit

    log = make_log(belief=const(0.0), lidar=const(0.0), bar_s_m=150.0)
    res = audit(log, CFG)
    assert np.all(res.timeline.f("s_sem") == 0.0)
    assert not res.semantic_available
    assert any("semantic monitoring was unavailable" in n for n in res.notes)


def test_phase_contradiction() -> None:
    sp = spat(30, lambda x: "red" if x < 15 else "green", lambda x: 15.0 if x < 15 else 45.0)
    tp = times(30, 10.0)
    seen = np.where(
        (secs(tp) >= 5) & (secs(tp) < 8), "green", np.where(secs(tp) < 15, "red", "green")
    )
    log = make_log(
        duration_s=30,
        belief=const(0.0),
        lidar=const(0.0),
        extra={"spat": sp, "perception": {"t_ns": tp, "phase": seen}},
        bar_s_m=150.0,
    )
    tl = compute(log, CFG).timeline
    assert at(tl, "s_contra", 4.0) == 0.0
    assert at(tl, "s_contra", 6.0) == 1.0
    assert at(tl, "s_contra", 10.0) == 0.0


def test_stop_bar_constraint_switches_with_eta() -> None:
    # at 10 m/s, 100 m before the bar: ETA = t + 10 s.
    # red until 12 s: green at the ETA from t ≥ 2 s — and before that, red at the ETA
    sp = spat(20, lambda x: "red" if x < 12 else "green", lambda x: 12.0 if x < 12 else 40.0)
    log = make_log(
        duration_s=20,
        speed=10.0,
        belief=lambda x: 50.0 + 0 * x,
        lidar=lambda x: 50.0 + 0 * x,
        extra={"spat": sp},
        bar_s_m=150.0,
    )
    tl = compute(log, CFG).timeline
    assert at(tl, "constraint", 1.0) == 1  # ETA 11 s < 12 s: red at the ETA, the bar counts
    assert at(tl, "constraint", 3.0) == 0  # ETA 13 s ≥ 12 s: green at the ETA
    assert at(tl, "margin_m", 1.0) == pytest.approx(100.0 - (10 * 2 + 100 / 5))
    assert np.isnan(at(tl, "margin_m", 3.0))
    assert at(tl, "admissible", 3.0) == 1.0


def test_lead_indicator_values() -> None:
    # braking lead: gap 40 m, v_L 10 m/s, a_L −2 m/s²: stops 25 m further; room 40+25−5 = 60 m
    # ego at 10 m/s: a_req = 100 / 120 = 0.8333; ρ = a_req / 2.5
    tl_ = times(10, 10.0)
    lead = lead_table(tl_, 40.0, 10.0, -2.0)
    log = make_log(speed=10.0, belief=const(0.0), lidar=const(0.0), extra={"lead": lead})
    tl = compute(log, CFG).timeline
    assert np.allclose(tl.f("rho_lead"), (100 / 120) / 2.5)
    assert np.all(tl["constraint"] == 2)
    assert np.allclose(tl.f("margin_m"), 60.0 - (10 * 2 + 100 / 5))
    # slower lead: gap 25 m, v_L 6 m/s, ego 10 m/s: a_req = 16 / (2·20) = 0.4
    lead2 = lead_table(tl_, 25.0, 6.0, 0.0)
    log2 = make_log(speed=10.0, belief=const(0.0), lidar=const(0.0), extra={"lead": lead2})
    tl2 = compute(log2, CFG).timeline
    assert np.allclose(tl2.f("rho_lead"), 0.4 / 2.5)
    assert np.all(tl2["constraint"] == 0)
    # no room left: 1
    lead3 = lead_table(tl_, 4.0, 6.0, 0.0)
    log3 = make_log(speed=10.0, belief=const(0.0), lidar=const(0.0), extra={"lead": lead3})
    assert np.allclose(compute(log3, CFG).timeline.f("rho_lead"), 1.0)


def test_priority_holds_while_active() -> None:
    tp = times(10, 10.0)
    pri = {"t_ns": tp, "active": (secs(tp) >= 3) & (secs(tp) < 6)}
    log = make_log(belief=const(0.0), lidar=const(0.0), extra={"priority": pri})
    tl = compute(log, CFG).timeline
    assert at(tl, "rho_priority", 2.0) == 0.0
    assert at(tl, "rho_priority", 4.0) == 1.0
    assert at(tl, "r_env_m", 4.0) == pytest.approx(15.0)
    assert at(tl, "rho_priority", 7.0) == 0.0
