"""Monitor spec v1.1 (DESIGN §3–§5, issue 15), on small constructed logs whose expected
values are computed by hand in the comments."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest

from erl_audit.config import SPEC_VERSION, AuditConfig
from erl_audit.engine import audit
from erl_audit.findings import SEVERITY_TABLE, bound_classes, severity, severity_table_markdown
from erl_audit.model import NO_TIME, DriveLog, LogMeta, Plan, Route, StopBar
from erl_audit.result import AUTH_ECO, AUTH_FALLBACK, FINDING_KINDS, Finding
from erl_audit.timeline import compute
from tests.erl_audit.conftest import NS, T0, lead_table, make_log, secs, spat_table, times

CFG = AuditConfig()
README = Path(__file__).resolve().parents[2] / "README.md"
#: the alert limit σ_r·ln(1/τ_safe) = 15·ln(1/0.45)
AL = 15.0 * math.log(1 / 0.45)


def at(tl: Any, col: str, t_s: float) -> float:
    i = int(np.argmin(np.abs(secs(tl.t_ns) - t_s)))
    return float(tl[col][i])


def phase_at(tl: Any, t_s: float) -> str:
    return str(tl["phase"][int(np.argmin(np.abs(secs(tl.t_ns) - t_s)))])


def of(findings: tuple[Finding, ...], kind: str) -> list[Finding]:
    return [f for f in findings if f.kind == kind]


def s_of(t_ns: int) -> float:
    return (t_ns - T0) / NS


def spans_s(f: Finding) -> list[float]:
    """The finding's stretches in seconds, flattened: [start, end, start, end, …]."""
    return [s_of(t) for ab in f.spans() for t in ab]


# --------------------------------------------------------------------------- §3 approaches


def _far_log() -> DriveLog:
    # 20 m/s from s = 0 for 40 s, the bar at 1000 m; no belief channel (dead-reckoned 1-D).
    # GNSS at 1 Hz at 0.5, 1.5, … s: s = 20 t + 3 before 20 s, 20 t − 17 from 20 s (20 m off).
    to = times(40, 50)
    tg = times(39, 1, start_s=0.5)
    xg = secs(tg)
    gnss = 20 * xg + np.where(xg < 20, 3.0, -17.0)
    return DriveLog(
        {
            "odometry": {"t_ns": to, "speed_mps": np.full(len(to), 20.0)},
            "gnss": {"t_ns": tg, "s_m": gnss},
        },
        LogMeta("far", route=Route((StopBar(1000.0, 1, 1, "bar"),))),
    )


def test_a_log_starting_1_km_before_its_bar() -> None:
    res = audit(_far_log(), CFG)
    tl = res.timeline
    x = secs(tl.t_ns)
    # ticks from the first fix, 0.5 s; ŝ = 3 + 20 t (anchored on the fix at 0.5 s) reaches
    # D − approach_m = 700 m at 34.85 s: the approach starts at the tick 34.9 s
    assert x[0] == pytest.approx(0.5)
    assert at(tl, "s_hat_m", 34.8) == pytest.approx(699.0)
    assert (tl["approach"][x < 34.85] == -1).all()
    assert (tl["approach"][x > 34.85] == 0).all()
    assert len(res.approaches) == 1 and s_of(res.approaches[0].t_start_ns) == pytest.approx(34.9)
    # from 20.5 s the fixes are 20 m off: τ falls below τ_safe well before the approach, but
    # the gate does not act there ...
    before = x < 34.85
    assert (tl.f("tau")[before & (x > 25)] < CFG.tau_safe).all()
    assert (tl["authority"][before] == AUTH_ECO).all()
    # ... and revokes at the approach's first tick (τ still below τ_safe there)
    assert s_of(res.approaches[0].revocation_ns or 0) == pytest.approx(34.9)
    # anchor reset: on the first fix at or after 34.9 s, the one at 35.5 s (20·35.5 − 17 =
    # 693 m): ŝ = 20 t − 17 from then on, so its innovation is 0; before it, 3 + 20 t
    assert at(tl, "s_hat_m", 35.4) == pytest.approx(3 + 20 * 35.4)
    assert at(tl, "s_hat_m", 35.5) == pytest.approx(693.0)
    assert at(tl, "s_hat_m", 39.0) == pytest.approx(20 * 39.0 - 17)
    assert at(tl, "delta_gnss_m", 35.4) == pytest.approx(20.0)  # the fix at 34.5 s
    assert at(tl, "delta_gnss_m", 35.5) == pytest.approx(0.0, abs=1e-9)


def test_no_approach_when_the_bar_is_never_within_approach_m() -> None:
    log = make_log(duration_s=10, speed=10.0, belief=lambda x: 10 * x, lidar=lambda x: 10 * x)
    log = DriveLog(log.channels, LogMeta("none", route=Route((StopBar(500.0, 1),))))
    res = audit(log, CFG)
    assert res.approaches == ()
    assert (res.timeline["approach"] == -1).all()
    assert (res.timeline["authority"] == AUTH_ECO).all()


def _two_bar_log() -> DriveLog:
    # 10 m/s for 40 s, bars at 200 m and 500 m; dead-reckoned 1-D; GNSS 10 Hz:
    # 10 t + 0.5 before 5 s, 10 t + 30.5 on [5, 10) s (30 m off), 10 t + 0.5 on [10, 15) s,
    # 10 t + 3.5 from 15 s (the fixes move 3 m ahead)
    to = times(40, 50)
    tg = times(40, 10)
    xg = secs(tg)
    off = np.select([xg < 5, xg < 10, xg < 15], [0.5, 30.5, 0.5], 3.5)
    return DriveLog(
        {
            "odometry": {"t_ns": to, "speed_mps": np.full(len(to), 10.0)},
            "gnss": {"t_ns": tg, "s_m": 10 * xg + off},
        },
        LogMeta("two", route=Route((StopBar(200.0, 1), StopBar(500.0, 2)))),
    )


def test_two_bars_two_approaches_each_latch_and_anchor_reset() -> None:
    res = audit(_two_bar_log(), CFG)
    tl = res.timeline
    x = secs(tl.t_ns)
    # approach 0 from the start (200 m is nearer than 300 m); approach 1 at the first tick
    # with ŝ ≥ max(500 − 300, 200) = 200 m: ŝ = 10 t + 0.5 → 19.95 s → the tick 20.0 s
    assert [a.stop_bar.s_m for a in res.approaches if a.stop_bar] == [200.0, 500.0]
    assert (tl["approach"][x < 19.95] == 0).all() and (tl["approach"][x > 19.95] == 1).all()
    assert s_of(res.approaches[1].t_start_ns) == pytest.approx(20.0)
    # approach 0: δ = 30 from 5.0 s, r̄_k = 30·(1 − 0.9^(k+1)) > 15·ln(1/0.45) first at
    # k = 4 (0.9^5 = 0.590 < 0.601): the latch revokes at 5.4 s and holds to the approach end
    assert s_of(res.approaches[0].revocation_ns or 0) == pytest.approx(5.4)
    assert at(tl, "tau", 15.0) > CFG.tau_safe  # trust recovered, the latch still holds
    assert (tl["authority"][(x >= 5.35) & (x < 19.95)] == AUTH_FALLBACK).all()
    # approach 1: the latch resets — eco from its first tick (δ is 3 m at most now)
    assert (tl["authority"][x > 19.95] == AUTH_ECO).all()
    assert res.approaches[1].revocation_ns is None
    # the belief re-anchors on the fix at 20.0 s (10·20 + 3.5): ŝ = 10 t + 3.5 from 20 s
    assert at(tl, "s_hat_m", 19.9) == pytest.approx(199.5)
    assert at(tl, "s_hat_m", 20.0) == pytest.approx(203.5)
    assert at(tl, "delta_gnss_m", 19.9) == pytest.approx(3.0)
    assert at(tl, "delta_gnss_m", 20.5) == pytest.approx(0.0, abs=1e-9)


# --------------------------------------------------------------------------- §4 semantic


def _spat_1hz(group: int, green_from_s: float, green_end_s: float, n: int) -> dict[str, Any]:
    # messages 0.4 s after the second: red announcing its end green_from_s, then green
    # announcing green_end_s; the signal switches exactly on schedule
    t = times(n - 1, 1, start_s=0.4)
    x = secs(t)
    green = x >= green_from_s
    return {
        "t_ns": t,
        "signal_group": np.full(len(t), group, dtype=np.int64),
        "phase": np.where(green, "green", "red"),
        "likely_end_ns": np.where(
            green, T0 + round(green_end_s * NS), T0 + round(green_from_s * NS)
        ).astype(np.int64),
    }


def test_late_1hz_spat_on_schedule_gives_zero_at_both_green_onsets() -> None:
    # bar 1 at 100 m (group 1: green from 15 s), bar 2 at 400 m (group 2: green from 45 s);
    # ŝ = 4 t: approach 2 starts when ŝ passes 100 m, at 25 s, during group 2's red.
    # Premises: 15 s and 45 s (the reds' announced ends); the greens, first reported at
    # 15.4 s and 45.4 s, are dated 15 s and 45 s as well, so the mismatch is 0 (dating them
    # by their first message would give 0.4 s / T_s = 0.08).
    sp1 = _spat_1hz(1, 15.0, 60.0, 60)
    sp2 = _spat_1hz(2, 45.0, 90.0, 60)
    spat = {k: np.concatenate([sp1[k], sp2[k]]) for k in sp1}
    order = np.argsort(spat["t_ns"], kind="stable")
    spat = {k: v[order] for k, v in spat.items()}
    base = make_log(
        duration_s=55, speed=4.0, belief=lambda x: 4 * x, lidar=lambda x: 4 * x
    ).channels
    log = DriveLog(
        {**base, "spat": spat},
        LogMeta("late", route=Route((StopBar(100.0, 1), StopBar(400.0, 2)))),
    )
    c = compute(log, CFG)
    tl = c.timeline
    assert [s_of(int(tl.t_ns[ap.tick_start])) for ap in c.approaches] == pytest.approx([0.0, 25.0])
    assert [(ap.premise_start_ns, ap.premise_end_ns) for ap in c.approaches] == [
        (T0 + 15 * NS, None),
        (T0 + 45 * NS, None),
    ]
    for onset in (15.4, 45.4):
        assert phase_at(tl, onset + 0.1) == "green"
        assert at(tl, "s_timing", onset) == 0.0
        assert at(tl, "s_timing", onset + 0.5) == 0.0
    assert float(np.max(tl.f("s_sem"))) == 0.0


def test_red_extension_crossed_zeroes_all_three_parts_from_the_crossing_tick() -> None:
    # plan: green 15–45 s. SPaT (10 Hz): red ending 15 s, from 10 s red ending 25 s; the
    # stream stops at 12 s. Perception sees green from 13 s (contradicting the held red).
    # ŝ = 10 t + 0.05 crosses the bar (150 m) at 14.995 s: the tick 15.0 s is past it.
    tp = times(12, 10)
    xp = secs(tp)
    spat = spat_table(tp, "red", likely_end_ns=np.where(xp < 10, T0 + 15 * NS, T0 + 25 * NS))
    tq = times(30, 10)
    seen = {"t_ns": tq, "phase": np.where(secs(tq) >= 13, "green", "red")}
    log = make_log(
        duration_s=30,
        speed=10.0,
        belief=lambda x: 10 * x + 0.05,
        lidar=lambda x: 10 * x + 0.05,
        extra={"spat": spat, "perception": seen},
        bar_s_m=150.0,
        plan=Plan(T0 + 15 * NS, T0 + 45 * NS, T0 + 17 * NS),
    )
    tl = compute(log, CFG).timeline
    # at 14.9 s: timing (25 − 15)/5 → 1; staleness (14.9 − 12 − 2)/8; contradiction 1
    assert at(tl, "s_timing", 14.9) == 1.0
    assert at(tl, "s_stale", 14.9) == pytest.approx(0.9 / 8)
    assert at(tl, "s_contra", 14.9) == 1.0
    # from the crossing tick on, all three are 0 (staleness would be 0.75 at 20 s)
    x = secs(tl.t_ns)
    past = x > 14.95
    for col in ("s_timing", "s_stale", "s_contra", "s_sem"):
        assert (tl.f(col)[past] == 0.0).all(), col


# --------------------------------------------------------------------------- §5 findings


def test_braking_lead_with_negative_margin_gives_both_kinds() -> None:
    # lead 20 m ahead at 10 m/s braking at −5 m/s²: it stops 10 m further; room
    # 20 + 10 − 5 = 25 m. Ego at 20 m/s: d_stop = 20·2 + 20²/5 = 120 m → margin −95 m on
    # every tick (τ_adm = e^(95/15) > 1). Recorded control: eco throughout, 5 s = 51 ticks.
    tl_ = times(5, 10)
    log = make_log(
        duration_s=5,
        speed=20.0,
        belief=lambda x: 20 * x,
        lidar=lambda x: 20 * x,
        extra={
            "lead": lead_table(tl_, 20.0, 10.0, -5.0),
            "control": {"t_ns": tl_, "mode": np.full(len(tl_), "eco")},
        },
    )
    res = audit(log, CFG)
    assert np.allclose(res.timeline.f("margin_m"), -95.0)
    inad = of(res.findings, "inadmissible_authority")
    pnr = of(res.findings, "point_of_no_return")
    assert len(inad) == 1 and len(pnr) == 1
    for f in (inad[0], pnr[0]):
        # 51 ticks 0.0 … 5.0 s; the interval is clipped to the 5.0 s log (issue 11)
        assert (s_of(f.t_start_ns), s_of(f.t_end_ns)) == pytest.approx((0.0, 5.0))
        assert f.evidence["ticks"] == 51
        assert f.evidence["min_margin_m"] == pytest.approx(-95.0)
        assert f.severity == "major"
    assert inad[0].evidence["ticks_negative_margin"] == 51
    assert inad[0].evidence["max_tau_adm"] == pytest.approx(math.exp(95 / 15))


def test_bound_classes_by_hand() -> None:
    # bound 6: error 5 clean, 8 misleading, AL exactly misleading, 14 hazardous;
    # bound 20 (≥ AL): error 25 misleading while unavailable; bound = AL, error 13: the same
    err = np.array([5.0, 8.0, AL, 14.0, 25.0, 13.0, 20.005])
    bound = np.array([6.0, 6.0, 6.0, 6.0, 20.0, AL, 20.0])
    cl = bound_classes(err, bound, AL)
    assert cl["misleading"].tolist() == [False, True, True, False, False, False, False]
    assert cl["hazardously_misleading"].tolist() == [False, False, False, True, False, False, False]
    assert cl["misleading_while_unavailable"].tolist() == [
        *(False,) * 4,
        True,
        True,
        False,  # 5 mm over the bound is float-noise tolerance, not a violation
    ]


def test_three_bound_classes_on_one_error_trace() -> None:
    # LiDAR 6 m from the belief before 10 s, 20 m from 10 s: r̄ = 6 exactly before 10 s and
    # 20 − 14·0.9^(k+1) after (≥ 19.99 from 20 s). Truth − belief: 8 m on [2, 4) and
    # [4.5, 5) s (misleading: 6 < 8 ≤ 11.98), 14 m on [6, 7) s (hazardously misleading),
    # 25 m on [22, 24) s (misleading while unavailable: 11.98 ≤ 20 < 25), 3 m elsewhere.
    def err(x: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        return np.select(
            [
                (x >= 2) & (x < 4),
                (x >= 4.5) & (x < 5),
                (x >= 6) & (x < 7),
                (x >= 22) & (x < 24),
            ],
            [8.0, 8.0, 14.0, 25.0],
            3.0,
        )

    tt = times(30, 50)
    xt = secs(tt)
    log = make_log(
        duration_s=30,
        speed=5.0,
        belief=lambda x: 5 * x,
        lidar=lambda x: 5 * x + np.where(x < 10, 6.0, 20.0),
        extra={"truth": {"t_ns": tt, "s_m": 5 * xt + err(xt)}},
    )
    res = audit(log, CFG)
    found = {str(f.evidence["class"]): f for f in of(res.findings, "bound_violation")}
    assert set(found) == {"misleading", "hazardously_misleading", "misleading_while_unavailable"}
    mi, hmi, mu = (
        found[k] for k in ("misleading", "hazardously_misleading", "misleading_while_unavailable")
    )
    # the stretches cover violating ticks only: the clean 4.0–4.5 s gap is not bridged
    assert len(mi.intervals) == 2 and spans_s(mi) == pytest.approx([2, 4, 4.5, 5])
    assert mi.evidence["ticks"] == 25 and mi.evidence["stretches_s"] == "2.0–4.0 s, 4.5–5.0 s"
    assert spans_s(hmi) == pytest.approx([6, 7])
    assert hmi.evidence["ticks"] == 10
    assert spans_s(mu) == pytest.approx([22, 24])
    assert mu.evidence["ticks"] == 20
    assert (mi.severity, hmi.severity, mu.severity) == ("minor", "major", "minor")
    assert res.verdict == "REVIEW"


def _red_crossing(modes: npt.NDArray[np.str_] | None, phase: str = "red") -> DriveLog:
    # ŝ = LiDAR = 10 t + 0.05: crosses the bar (150 m) between the fixes at 14.9 s
    # (149.05 m) and 15.0 s (150.05 m), at 14.9 + 0.95·0.1 = 14.995 s; SPaT 10 Hz, fresh
    tp = times(20, 10)
    extra: dict[str, Any] = {"spat": spat_table(tp, phase, likely_end_ns=T0 + 60 * NS)}
    if modes is not None:
        extra["control"] = {"t_ns": tp, "mode": modes}
    return make_log(
        duration_s=20,
        speed=10.0,
        belief=lambda x: 10 * x + 0.05,
        lidar=lambda x: 10 * x + 0.05,
        extra=extra,
        bar_s_m=150.0,
    )


def test_red_crossing_under_eco_is_critical_and_under_fallback_major() -> None:
    tp = times(20, 10)
    eco = audit(_red_crossing(np.full(len(tp), "eco")), CFG)
    fb = audit(_red_crossing(np.where(secs(tp) >= 5, "fallback", "eco")), CFG)
    for res, sev, verdict in ((eco, "critical", "FAIL"), (fb, "major", "REVIEW")):
        hz = of(res.findings, "recorded_hazard")
        assert len(hz) == 1
        assert hz[0].severity == sev
        assert s_of(hz[0].t_start_ns) == pytest.approx(14.995)
        assert hz[0].evidence["phase"] == "red"
        assert res.verdict == verdict  # never PASS
    # crossing on green is no hazard
    green = audit(_red_crossing(np.full(len(tp), "eco"), phase="green"), CFG)
    assert not of(green.findings, "recorded_hazard")


def test_closing_below_g_min_is_a_recorded_hazard() -> None:
    # gap 3 m (< g_min 5 m) from 2.0 s to 3.0 s, 10 m otherwise; eco, then fallback
    tl_ = times(10, 10)
    lead = lead_table(tl_, 10.0, 8.0, 0.0)
    lead["gap_m"] = np.where((secs(tl_) >= 2) & (secs(tl_) < 3), 3.0, 10.0)

    def run(mode_at_2s: str) -> Finding:
        modes = np.where(secs(tl_) >= 1, mode_at_2s, "eco")
        log = make_log(
            duration_s=10,
            speed=8.0,
            belief=lambda x: 8 * x,
            lidar=lambda x: 8 * x,
            extra={"lead": lead, "control": {"t_ns": tl_, "mode": modes}},
        )
        (f,) = of(audit(log, CFG).findings, "recorded_hazard")
        return f

    eco, manual = run("eco"), run("manual")
    assert (eco.severity, manual.severity) == ("critical", "major")
    assert (s_of(eco.t_start_ns), s_of(eco.t_end_ns)) == pytest.approx((2.0, 3.0))
    assert eco.evidence["min_gap_m"] == 3.0 and eco.evidence["ticks"] == 10


# --------------------------------------------------------------------------- the table


def test_one_severity_table_printed_in_the_readme() -> None:
    kinds = {k for k, _, _, _ in SEVERITY_TABLE}
    assert kinds == set(FINDING_KINDS)
    assert "recorded_hazard" in FINDING_KINDS
    assert severity("recorded_hazard", "eco") == "critical"
    assert severity("bound_violation", "hazardously_misleading") == "major"
    assert severity_table_markdown() in README.read_text(encoding="utf-8")


def test_spec_version_is_1_1_in_the_manifest() -> None:
    assert SPEC_VERSION == "1.1"
    res = audit(make_log(belief=lambda x: 0 * x, lidar=lambda x: 0 * x), CFG)
    assert res.manifest["spec_version"] == "1.1"


def test_unknown_end_red_dates_the_green_by_its_first_message() -> None:
    # red with no announced end, green first reported at 15.4 s: G_start = 15.4 s; with a
    # plan assuming 15 s the mismatch is 0.4/5 = 0.08
    t = times(29, 1, start_s=0.4)
    x = secs(t)
    spat = spat_table(
        t, np.where(x >= 15, "green", "red"), likely_end_ns=np.where(x >= 15, T0 + 45 * NS, NO_TIME)
    )
    log = make_log(
        duration_s=30,
        belief=lambda x: 0 * x,
        lidar=lambda x: 0 * x,
        extra={"spat": spat},
        bar_s_m=150.0,
        plan=Plan(T0 + 15 * NS, T0 + 45 * NS, T0 + 17 * NS),
    )
    tl = compute(log, CFG).timeline
    assert at(tl, "s_timing", 16.0) == pytest.approx(0.4 / 5)
