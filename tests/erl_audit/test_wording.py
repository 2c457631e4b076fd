"""The wording engine (erl_audit/wording.py): its sentences, on values chosen by hand (the
number formatter they use is tested in test_numbers.py)."""

from __future__ import annotations

import dataclasses
import math

from erl_audit import wording as wd
from erl_audit.model import StopBar
from erl_audit.result import (
    ApproachResult,
    Attribution,
    DriveMetrics,
    Finding,
    Outcome,
    SignalChoice,
)

NS = 1_000_000_000


def test_tau_just_below_tau_safe_shows_enough_digits() -> None:
    # 0.4497 rounds to 0.450 at three decimals: the comparison needs a fourth
    assert wd.fmt_pair(0.4497, 0.45, 3) == ("0.4497", "0.45")
    head = wd.revocation_head(0.4497, 0.45, 12_300_000_000, 0, 80.0, "x")
    assert head.startswith("Trust fell to 0.4497 (< τ_safe 0.45) at t = 12.3 s, 80.0 m before")
    # a clear case keeps the requested precision
    assert wd.fmt_pair(0.42, 0.45, 3) == ("0.420", "0.45")


def test_attribution_sentence_states_the_rule_and_its_figures() -> None:
    # semantic part of r̄ rose from 0.5 m (5 % of 10 m) to 6 m (40 % of 15 m) in 3 s; the
    # positional part went 9.5 → 9 m (95 % → 60 %): the semantic one rose most
    att = Attribution(
        "semantic",
        "timing_mismatch",
        {"positional": 0.6, "semantic": 0.4, "interaction": 0.0},
        {"s_timing": 0.8},
        shares_before={"positional": 0.95, "semantic": 0.05, "interaction": 0.0},
        parts_before_m={"positional": 9.5, "semantic": 0.5, "interaction": 0.0},
        parts_m={"positional": 9.0, "semantic": 6.0, "interaction": 0.0},
        window_s=3.0,
    )
    assert wd.attribution_sentence(att) == (
        "the semantic residual (a signal-timing mismatch: timing mismatch 0.80), the component "
        "whose part of r̄ rose most over the 3 s before (from 0.5 m to 6.0 m; its share from "
        "5 % to 40 %); the positional share was 60 %"
    )


def test_attribution_with_one_component_says_its_share_stayed() -> None:
    att = Attribution(
        "positional",
        "gnss",
        {"positional": 1.0, "semantic": 0.0, "interaction": 0.0},
        {"delta_gnss_m": 13.4, "delta_lidar_m": math.nan},
        shares_before={"positional": 1.0, "semantic": 0.0, "interaction": 0.0},
        parts_before_m={"positional": 10.4, "semantic": 0.0, "interaction": 0.0},
        parts_m={"positional": 12.0, "semantic": 0.0, "interaction": 0.0},
        window_s=3.0,
    )
    s = wd.attribution_sentence(att)
    assert s.endswith("(from 10.4 m to 12.0 m; its share stayed at 100 %)")
    assert s.startswith(
        "the positional residual (the GNSS innovation: the GNSS fix disagreed with the belief "
        "by 13.4 m), the component"
    )  # no LiDAR fix, no r_pos value: neither is mentioned


def _drive(clearance: float | None, stopped: bool, rest_s: float | None) -> DriveMetrics:
    return DriveMetrics(clearance, rest_s, 0, stopped, 0.0, 0.0, False, None)


def test_rest_words() -> None:
    assert wd.rest_words(_drive(2.1, True, 147.9)) == (
        "came to rest 2.1 m before the stop bar (clearance +2.1 m)"
    )
    assert wd.rest_words(_drive(-104.9, False, 254.9)) == (
        "ended the approach 104.9 m past the stop bar (clearance −104.9 m)"
    )
    assert wd.rest_words(_drive(None, True, 84.2)) == "came to rest at s = 84.2 m"
    assert wd.rest_words(_drive(None, False, None), would=True) == "still been moving at the end"


def test_recorded_outcome_beside_the_gated_one() -> None:
    row = {
        "recorded_clearance_m": -104.9,
        "recorded_ran_red": True,
        "recorded_min_gap_m": None,
        "gated_from": "counterfactual",
        "gated_clearance_m": 15.3,
    }
    assert wd.fleet_outcome_tooltip(row) == (
        "recorded: clearance −104.9 m, ran red; ERL-gated (counterfactual): clearance +15.3 m"
    )


def test_one_numbering_of_approaches() -> None:
    assert wd.approach_label(0) == "approach 1"
    assert wd.approach_label(-1) == "whole log"
    f = Finding("recorded_hazard", "critical", 0, 1, 0, "It crossed.")
    assert wd.finding_event_text(f) == "recorded_hazard (critical, approach 1): It crossed."


def test_verdict_line_names_what_decided_it() -> None:
    fs = [
        Finding("recorded_hazard", "critical", 0, 1, 0, "a"),
        Finding("missed_revocation", "critical", 0, 1, 0, "b"),
        Finding("recorded_hazard", "critical", 2, 3, 0, "c"),
        Finding("bound_violation", "major", 0, 1, 0, "d"),
    ]
    assert (
        wd.verdict_line("FAIL", fs) == "3 critical findings (recorded_hazard, missed_revocation)."
    )
    assert wd.verdict_line("REVIEW", fs[3:]) == "1 major finding (bound_violation)."
    assert wd.verdict_line("PASS", []) == "No major or critical finding."


def test_signal_words() -> None:
    assert wd.signal_words(SignalChoice(3, "stop_bar")) == (
        "signal group 3 (the stop bar's signal group)"
    )
    assert wd.signal_words(SignalChoice(None, "unresolved")).startswith("no signal audited")


def test_gap_sentence_keeps_its_comparison() -> None:
    # 4.96 m below g_min 5 m must not read "5.0 m behind the lead (g_min 5 m)"
    s = wd.hazard_gap_sentence(0, 2 * 10**9, 0, 4.96, 5.0, "in eco mode", False)
    assert "closed to 4.96 m behind the lead (g_min 5 m)" in s


def _approach(
    rec: DriveMetrics, cf: DriveMetrics | None, outcome: Outcome = "missed"
) -> ApproachResult:
    return ApproachResult(
        index=0,
        stop_bar=StopBar(150.0, 1),
        t_start_ns=0,
        t_end_ns=30 * NS,
        tick_start=0,
        tick_stop=301,
        trigger_ns=12_300_000_000,
        revocation_ns=12_300_000_000,
        recorded_revocation_ns=None,
        outcome=outcome,
        recorded=rec,
        counterfactual=cf,
        min_tau=0.19,
        time_below_tau_safe_s=5.0,
        availability={},
        blackout_s=0.0,
        time_to_alert_s=None,
        position_source="truth",
        signal=SignalChoice(1, "stop_bar"),
    )


def test_narrative_sentences_keep_their_comparisons() -> None:
    rec = DriveMetrics(-104.9, 254.9, 30 * NS, False, 73.3, 81.4, True, None)
    cf = DriveMetrics(15.3, 134.7, 20 * NS, True, 45.5, 40.0, False, None)
    ap = _approach(rec, cf)
    f = Finding(
        "missed_revocation",
        "critical",
        12_300_000_000,
        30 * NS,
        0,
        "…",
        {"tau": 0.4497, "dist_to_go_m": 39.84},
    )
    assert wd.revocation_finding(0, [f]) is f
    assert wd.what_happened(ap, f, 0.45, 0) == (
        "What happened: trust τ fell below τ_safe = 0.45 at 12.3 s, 39.8 m before the stop bar; "
        "τ = 0.4497, so the ERL gate revokes eco authority there."
    )
    assert wd.what_it_did(ap, 5.0, 0.5, 0) == (
        "What the vehicle did: it kept eco authority past the revocation point (a missed "
        "revocation), ran the red light and ended the approach 104.9 m past the stop bar "
        "(clearance −104.9 m), using 73.3 kJ of traction energy (battery 81.4 kJ)."
    )
    # 45.5 − 73.3 = −27.8 kJ, −27.8 / 73.3 = −37.9 % → −38 %
    assert wd.gated_instead(ap, 2.0, -2.5, 0) == (
        "Instead, the ERL-gated vehicle (the recorded motion until 14.3 s = revocation + t_r, "
        "then −2.5 m/s² to rest) would have come to rest 15.3 m before the stop bar (clearance "
        "+15.3 m) without running the red, using 45.5 kJ instead of 73.3 kJ (−27.8 kJ, −38 %)."
    )
    # energies equal to the shown precision are not a difference
    same = DriveMetrics(15.3, 134.7, 20 * NS, True, 73.30000000000001, 40.0, False, None)
    assert "using the same 73.3 kJ as recorded" in wd.gated_instead(
        _approach(rec, same), 2.0, -2.5, 0
    )
    # the heading names the group; how it was chosen is the narrative's first sentence
    assert wd.approach_heading(ap) == "Approach 1 — stop bar at 150.0 m, signal group 1"
    first = wd.approach_narrative(ap, [], 0.45, 5.0, 0.5, 2.0, -2.5, 0)[0]
    assert first.endswith("the audited signal is signal group 1 (the stop bar's signal group).")


def test_attribution_detail_from_the_attribution_alone() -> None:
    timing = Attribution(
        "semantic",
        "timing_mismatch",
        {"semantic": 1.0},
        {"s_timing": 1.0, "g0_start_s": 15.0, "g_start_s": 25.0},
    )
    assert wd.attribution_detail(timing) == (
        "the SPaT moved the green from 15.0 s to 25.0 s, timing mismatch 1.00"
    )
    lead = Attribution(
        "interaction",
        "lead",
        {"interaction": 1.0},
        # a_req = ρ·a_dec = 0.46 · 2.5 = 1.15 m/s²
        {"rho_lead": 0.46, "gap_m": 37.0, "lead_speed_mps": 0.0, "lead_accel_mps2": 0.0,
         "a_req_mps2": 1.15, "a_dec_mps2": 2.5},
    )  # fmt: skip
    assert wd.attribution_detail(lead) == (
        "the lead vehicle 37.0 m ahead, moving at 0.0 m/s, needing 1.15 m/s² of the 2.5 m/s² "
        "a_dec, lead indicator 0.46"
    )


def test_the_finding_and_the_narrative_state_one_fact_alike() -> None:
    # τ = 0.42 at 39.84 m to go: both say "0.42" (not "0.420" beside "0.42") and "39.8 m"
    rec = DriveMetrics(-104.9, 254.9, 30 * NS, False, 73.3, 81.4, True, None)
    ap = _approach(rec, None)
    f = Finding("missed_revocation", "critical", 12_300_000_000, 30 * NS, 0, "…")
    f = dataclasses.replace(f, evidence={"tau": 0.42, "dist_to_go_m": 39.84})
    head = wd.revocation_head(0.42, 0.45, 12_300_000_000, 0, 39.84, "x")
    what = wd.what_happened(ap, f, 0.45, 0)
    for shown in ("0.42", "39.8 m before the stop bar"):
        assert shown in head and shown in what
    assert "0.420" not in head


def test_data_quality_sentences_name_their_channel_first() -> None:
    assert wd.gap_quality_sentence("gnss", 3, 0.5, 1.25) == (
        "gnss: 3 gaps longer than its availability window 0.50 s, the longest 1.3 s."
    )
    assert wd.spat_stopped_sentence(20 * NS, 0, 10.0, 2.0) == (
        "spat: the SPaT stream stopped at 20.0 s, 10.0 s before the log ended."
    )
