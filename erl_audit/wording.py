"""The one wording engine (DESIGN §1, §5): every sentence a person reads, and the one
number formatter.

The formatter's rule: a shown number never contradicts the comparison it supports. A value
shown next to a threshold gets as many decimals as it takes for the two shown numbers,
parsed back, to compare as the exact values do (τ = 0.4497 beside τ_safe 0.45 is
"0.4497", never "0.450"). Rounding is half away from zero on the shortest decimal form
of the float (0.25 → "0.3", 2.675 → "2.68"), as a person rounds.

Everything here takes artifact data only — result objects (:class:`Finding`,
:class:`Attribution`, :class:`DriveMetrics`, :class:`ApproachResult`) or plain numbers and
rows of the fleet tables — never a DriveLog, so a report rebuilt from an output folder says
the same words as the audit that wrote it. Approaches are numbered from 1 in every
human-facing output (:func:`approach_label`); ``audit.json`` keeps the 0-based ``index``
and the shown ``number`` beside it.
"""

from __future__ import annotations

import datetime as dt
import math
from collections.abc import Mapping, Sequence
from typing import Any

from erl_audit.numbers import (  # the formatter, re-exported: callers word through here
    MAX_DECIMALS as MAX_DECIMALS,
)
from erl_audit.numbers import count_words as count_words
from erl_audit.numbers import fmt_exact as fmt_exact
from erl_audit.numbers import fmt_m as fmt_m
from erl_audit.numbers import fmt_num as fmt_num
from erl_audit.numbers import fmt_pair as fmt_pair
from erl_audit.numbers import fmt_pct as fmt_pct
from erl_audit.numbers import fmt_positive as fmt_positive
from erl_audit.numbers import fmt_signed as fmt_signed
from erl_audit.numbers import fmt_threshold as fmt_threshold
from erl_audit.numbers import fmt_value as fmt_value
from erl_audit.plausibility import boot_clock
from erl_audit.result import (
    ApproachResult,
    Attribution,
    Component,
    DriveMetrics,
    Finding,
    SignalChoice,
)

NS = 1_000_000_000


def seconds(t_ns: int, start_ns: int) -> float:
    """Seconds since the log start (display only)."""
    return (int(t_ns) - int(start_ns)) / NS


def fmt_time(t_ns: int, start_ns: int, digits: int = 1) -> str:
    """A time as seconds from the log start ("12.3 s")."""
    return f"{fmt_num(seconds(t_ns, start_ns), digits)} s"


def fmt_span(t0_ns: int, t1_ns: int, start_ns: int, digits: int = 1) -> str:
    """An interval as "a–b s" from the log start, the end shown after the start."""
    a = seconds(t0_ns, start_ns)
    b = seconds(t1_ns, start_ns)
    return f"{fmt_num(a, digits, [b])}–{fmt_num(b, digits, [a])} s"


def fmt_utc(t_ns: int, short: bool = False, suffix: str = " UTC", ms: bool = True) -> str:
    """An absolute time: "2024-06-01 12:00:12.300 UTC" (``short``: "12:00:12.300 UTC";
    without ``ms``: to the second, cut, not rounded); a boot-clock time (no wall time in the
    log) is "boot clock +12.300 s", never a 1970 date."""
    if boot_clock(t_ns):
        return f"{'boot' if short else 'boot clock'} +{fmt_num(t_ns / NS, 3)} s"
    t = dt.datetime.fromtimestamp(t_ns // NS, tz=dt.UTC)
    frac = f".{(t_ns % NS) // 1_000_000:03d}" if ms else ""
    return t.strftime("%H:%M:%S" if short else "%Y-%m-%d %H:%M:%S") + frac + suffix


def _wall(t_ns: int, after: str = "") -> str:
    """ " (2024-06-01 12:00:12.300 UTC)" beside a log time; nothing on a boot clock (the log
    time already says it all)."""
    return "" if boot_clock(t_ns) else f" ({fmt_utc(t_ns)}{after})"


# --------------------------------------------------------------------------- labels


def approach_label(index: int) -> str:
    """The one numbering of approaches in human-facing output: "approach 1" for index 0;
    −1 (the ticks before the first approach, or the whole log) is "whole log"."""
    return "whole log" if index < 0 else f"approach {index + 1}"


COMPONENT_WORDS: dict[str, str] = {
    "positional": "the positional residual",
    "semantic": "the semantic residual",
    "interaction": "the interaction residual",
}
SOURCE_WORDS: dict[str, str] = {
    "gnss": "the GNSS innovation",
    "lidar": "the LiDAR innovation",
    "blackout": "the loss of every external position sensor (blackout penalty)",
    "timing_mismatch": "a signal-timing mismatch",
    "staleness": "stale SPaT",
    "phase_contradiction": "a perceived phase contradicting SPaT",
    "lead": "a braking or slower lead vehicle",
    "priority": "a priority / preemption request",
}
_GROUP_RULE_WORDS: dict[str, str] = {
    "stop_bar": "the stop bar's signal group",
    "configured": "the configured signal group",
    "only_group": "the only signal group in the SPaT stream",
    "unresolved": "unresolved: the SPaT stream has several signal groups and the stop bar "
    "names none, so its phase is unknown and only its staleness counts",
    "no_spat": "no SPaT channel",
}


def signal_words(choice: SignalChoice) -> str:
    """Which signal is audited and how it was chosen ("signal group 3 (the stop bar's
    signal group)")."""
    how = _GROUP_RULE_WORDS[choice.chosen_by]
    if choice.group is None or choice.chosen_by == "no_spat":
        return f"no signal audited ({how})"
    return f"signal group {choice.group} ({how})"


def audited_signal_words(choice: SignalChoice) -> str:
    """ "the audited signal is signal group 3 (the stop bar's signal group)", or "no signal
    audited (no SPaT channel)"."""
    words = signal_words(choice)
    return words if words.startswith("no signal") else f"the audited signal is {words}"


# --------------------------------------------------------------------------- attribution


def _finite(v: Mapping[str, float], key: str) -> float | None:
    x = v.get(key)
    return None if x is None or not math.isfinite(x) else float(x)


def attribution_detail(att: Attribution) -> str:
    """The figures behind an attribution's source, from the attribution's own values (no
    log needed): "the SPaT moved the green from 15.0 s to 20.0 s (timing mismatch 1.00)"."""
    v = att.values
    src = att.source
    if src in ("gnss", "lidar"):
        name = "GNSS" if src == "gnss" else "LiDAR"
        other, other_name = ("lidar", "LiDAR") if src == "gnss" else ("gnss", "GNSS")
        d = _finite(v, f"delta_{src}_m")
        d_other = _finite(v, f"delta_{other}_m")
        out = [f"the {name} fix disagreed with the belief by {fmt_m(d)}"]
        if d_other is not None:
            out.append(f"the {other_name} fix by {fmt_m(d_other)}")
        rp = _finite(v, "r_pos_m")
        if rp is not None:
            out.append(f"r_pos {fmt_m(rp)}")
        return ", ".join(out)
    if src == "blackout":
        return (
            "no external position sensor was available, so r_pos is the blackout penalty "
            f"κ·σ_r = {fmt_m(_finite(v, 'r_pos_m'))}"
        )
    if src == "timing_mismatch":
        g0, g = _finite(v, "g0_start_s"), _finite(v, "g_start_s")
        e0, e1 = _finite(v, "g0_end_s"), _finite(v, "g_end_s")
        ind = f"timing mismatch {fmt_num(v.get('s_timing', math.nan), 2)}"
        if g0 is not None and g is not None and g != g0:
            return f"the SPaT moved the green from {fmt_num(g0, 1, [g])} s to {fmt_num(g, 1, [g0])} s, {ind}"
        if e0 is not None and e1 is not None and e1 != e0:
            return (
                f"the SPaT ended the green at {fmt_num(e1, 1, [e0])} s instead of "
                f"{fmt_num(e0, 1, [e1])} s, {ind}"
            )
        return ind
    if src == "staleness":
        age = _finite(v, "spat_age_s")
        stale = f"staleness {fmt_num(v.get('s_stale', math.nan), 2)}"
        if age is None:
            return stale
        return f"its latest message was {fmt_num(age, 1)} s old, {stale}"
    if src == "phase_contradiction":
        return "the perceived signal phase contradicted the SPaT, phase contradiction 1"
    if src == "lead":
        bits = ["the lead vehicle"]
        a_l, gap, v_l = (
            _finite(v, "lead_accel_mps2"),
            _finite(v, "gap_m"),
            _finite(v, "lead_speed_mps"),
        )
        if a_l is not None and a_l < 0:
            bits.append(f"braked at {fmt_num(a_l, 1)} m/s²")
        if gap is not None:
            bits.append(f"{fmt_num(gap, 1)} m ahead")
        said = " ".join(bits)
        if v_l is not None:
            said += f", moving at {fmt_num(v_l, 1)} m/s"
        a_req, a_dec = _finite(v, "a_req_mps2"), _finite(v, "a_dec_mps2")
        if a_req is not None and a_dec is not None:
            said += (
                f", needing {fmt_num(a_req, 2, [a_dec])} m/s² of the "
                f"{fmt_threshold(a_dec, a_req)} m/s² a_dec"
            )
        return f"{said}, lead indicator {fmt_num(v.get('rho_lead', math.nan), 2)}"
    return "priority indicator 1"


def attribution_sentence(att: Attribution) -> str:
    """What drove τ down, saying the rule and its figures: "the semantic residual (a
    signal-timing mismatch: timing mismatch 0.80), the component whose part of r̄ rose most
    over the 3 s before (from 0.8 m to 6.1 m; its share from 5 % to 40 %); the positional
    share was 60 %". Shares that are shown beside one another never read as equal when they
    are not."""
    c: Component = att.component
    head = f"{COMPONENT_WORDS[c]} ({SOURCE_WORDS[att.source]}: {attribution_detail(att)})"
    if not att.shares_before or not att.parts_m:
        return f"{head}, {fmt_pct(att.shares[c])} of r̄ at the onset"
    w = fmt_num(att.window_s, 0, [])
    p0, p1 = att.parts_before_m[c], att.parts_m[c]
    s0, s1 = att.shares_before[c], att.shares[c]
    share = (
        f"its share stayed at {fmt_pct(s1)}"
        if s0 == s1
        else f"its share from {fmt_pct(s0, 0, [s1])} to {fmt_pct(s1, 0, [s0])}"
    )
    rule = (
        f"the component whose part of r̄ rose most over the {w} s before "
        f"(from {fmt_num(p0, 1, [p1])} m to {fmt_num(p1, 1, [p0])} m; {share})"
    )
    bigger = [k for k, s in att.shares.items() if k != c and s > s1]
    others = [
        f"the {k} share was {fmt_pct(att.shares[k], 0, [s1])}"
        for k in sorted(bigger, key=lambda k: -att.shares[k])
    ]
    return f"{head}, {rule}" + (f"; {', '.join(others)}" if others else "")


# --------------------------------------------------------------------------- motion


def rest_words(m: DriveMetrics, would: bool = False) -> str:
    """Where a drive came to rest, per DESIGN §6 (the last stop it did not leave again, else
    where it was at the end): "came to rest 2.1 m before the stop bar (clearance +2.1 m)"."""
    if m.stopped:
        verb = "come to rest" if would else "came to rest"
    else:
        verb = "still been moving at the end" if would else "was still moving at the end"
    c = m.clearance_m
    if c is None:
        return verb + ("" if m.rest_s_m is None else f" at s = {fmt_num(m.rest_s_m, 1)} m")
    if not m.stopped:
        verb = "ended the approach"
    side = "before" if c >= 0 else "past"
    return f"{verb} {fmt_num(abs(c), 1)} m {side} the stop bar (clearance {fmt_signed(c)})"


def gated_outcome_words(recorded: DriveMetrics, gated: DriveMetrics | None) -> str:
    """The ERL-gated counterfactual beside the recorded drive (empty without one)."""
    if gated is None:
        return ""
    c = gated.clearance_m
    where = (
        "stopped"
        if c is None
        else f"stopped {fmt_num(c, 1)} m before the stop bar"
        if c >= 0
        else f"stopped {fmt_num(-c, 1)} m past the stop bar"
    )
    return (
        f"the ERL-gated vehicle would have {where} using "
        f"{fmt_num(gated.energy_traction_kj, 1)} kJ (recorded: clearance "
        f"{fmt_signed(recorded.clearance_m)}, {fmt_num(recorded.energy_traction_kj, 1)} kJ)"
    )


def recorded_outcome_words(
    clearance_m: float | None, ran_red: bool | None, min_gap_m: float | None
) -> str:
    """The recorded drive's outcome, labelled ("recorded: clearance −104.9 m, ran red"); empty
    when there is nothing to say (no stop bar, no red, no lead)."""
    bits = [] if clearance_m is None else [f"clearance {fmt_signed(clearance_m)}"]
    if ran_red:
        bits.append("ran red")
    if min_gap_m is not None and math.isfinite(min_gap_m):
        bits.append(f"min gap {fmt_num(min_gap_m, 1)} m")
    return "recorded: " + ", ".join(bits) if bits else ""


def recorded_hazard_words(ran_red: bool, hazard: bool, min_gap_m: float | None) -> str:
    """The fleet index's recorded-hazard cell: "ran red", or the gap below g_min ("gap
    2.4 m"), or nothing."""
    if ran_red:
        return "ran red"
    return f"gap {fmt_num(min_gap_m, 1)} m" if hazard and min_gap_m is not None else ""


def fleet_outcome_tooltip(row: Mapping[str, Any]) -> str:
    """The fleet index's tooltip for a ``logs.parquet`` row: the recorded outcome beside the
    gated one, each labelled (empty without a stop bar, a red or a lead to speak of)."""
    rec = recorded_outcome_words(
        row.get("recorded_clearance_m"), row.get("recorded_ran_red"), row.get("recorded_min_gap_m")
    )
    gated = row.get("gated_clearance_m")
    if gated is None:
        return rec
    src = row.get("gated_from")
    label = "ERL-gated (counterfactual)" if src == "counterfactual" else "ERL-gated (= recorded)"
    return "; ".join(x for x in (rec, f"{label}: clearance {fmt_signed(gated)}") if x)


# --------------------------------------------------------------------------- findings


def broke_words(ran_red_after: bool, min_gap_m: float | None, g_min_m: float) -> list[str]:
    """The constraints a recorded drive broke (red crossing, gap below g_min)."""
    out = []
    if ran_red_after:
        out.append("crossed the stop bar on red")
    if min_gap_m is not None and min_gap_m < g_min_m:
        gap, g = fmt_pair(min_gap_m, g_min_m, 1)
        out.append(f"closed to {gap} m behind the lead (g_min {g} m)")
    return out


def revocation_head(
    tau: float,
    tau_safe: float,
    t_ns: int,
    start_ns: int,
    dist_to_go_m: float | None,
    why: str,
) -> str:
    """ "Trust fell to 0.4497 (< τ_safe 0.45) at t = 12.3 s, 80 m before the stop bar, driven
    by …"."""
    v, t = fmt_pair(tau, tau_safe, 2)
    where = "" if dist_to_go_m is None else bar_distance_words(dist_to_go_m)
    return (
        f"Trust fell to {v} (< τ_safe {t}) at t = {fmt_time(t_ns, start_ns)}{where}, "
        f"driven by {why}"
    )


def bar_distance_words(dist_to_go_m: float) -> str:
    """ ", 39.8 m before the stop bar" (or "past"); nothing when the distance is unknown."""
    if not math.isfinite(dist_to_go_m):
        return ""
    side = "before" if dist_to_go_m >= 0 else "past"
    return f", {fmt_num(abs(dist_to_go_m), 1)} m {side} the stop bar"


def _join(parts: Sequence[str]) -> str:
    """ "a", "a and b", "a, b and c"."""
    return parts[0] if len(parts) == 1 else ", ".join(parts[:-1]) + " and " + parts[-1]


def confirmed_sentence(head: str, manual: bool, t_ns: int, start_ns: int) -> str:
    how = "the driver took over (manual mode)" if manual else "the vehicle revoked eco authority"
    return f"{head}; {how} at {fmt_time(t_ns, start_ns)}, as the gate requires."


def late_sentence(
    head: str, t_ns: int, start_ns: int, late_s: float, broke: Sequence[str], gated: str
) -> str:
    return (
        f"{head}; the vehicle revoked eco authority only at {fmt_time(t_ns, start_ns)}, "
        f"{fmt_positive(late_s)} s late"
        + (f", and {_join(broke)}" if broke else "")
        + (f"; {gated}" if gated else "")
        + "."
    )


def required_sentence(head: str, missed: bool, broke: Sequence[str], gated: str) -> str:
    if missed:
        did = ", but the vehicle kept eco-driving" + (f" and {_join(broke)}" if broke else "")
    else:
        did = " (the log has no control channel to show what the vehicle did)" + (
            f"; the recorded trajectory then {_join(broke)}" if broke else ""
        )
    return (
        f"{head}; eco authority should have been revoked{did}"
        + (f"; {gated}" if gated else "")
        + "."
    )


def inadmissible_sentence(
    t0_ns: int,
    t1_ns: int,
    start_ns: int,
    source: str,
    min_tau: float,
    max_tau_adm: float,
    lead: bool,
    negative_ticks: int,
    tau_safe: float | None,
) -> str:
    """``tau_safe`` set: Lemma 1's premise failed (trust at or above τ_safe on the stretch)."""
    v, t = fmt_num(min_tau, 2, [max_tau_adm]), fmt_num(max_tau_adm, 2, [min_tau])
    what = "a braking lead" if lead else "the stop bar"
    return (
        f"From {fmt_time(t0_ns, start_ns)} to {fmt_time(t1_ns, start_ns)} eco authority was held "
        f"({source}) while trust {v} was below the Theorem 1 threshold τ_adm up to {t} for {what}"
        + (
            f" (margin < 0 on {count_words(negative_ticks, 'tick')}: no trust level was enough)"
            if negative_ticks
            else ""
        )
        + (
            f": τ_safe {fmt_threshold(tau_safe)} was not conservative here (Lemma 1's premise "
            "failed)."
            if tau_safe is not None
            else "."
        )
    )


def point_of_no_return_sentence(
    t0_ns: int, start_ns: int, source: str, lead: bool, min_margin_m: float
) -> str:
    what = "a braking lead" if lead else "the stop bar (signal not green at the ETA)"
    return (
        f"From {fmt_time(t0_ns, start_ns)} eco authority was held ({source}) past the point of no "
        f"return for {what}: the fallback could no longer stop in time "
        f"(margin down to {fmt_num(min_margin_m, 1, [0.0])} m)."
    )


def spurious_sentence(
    t0_ns: int, t1_ns: int, start_ns: int, tau_safe: float, min_tau: float
) -> str:
    v, t = fmt_pair(min_tau, tau_safe, 2)
    return (
        f"From {fmt_time(t0_ns, start_ns)} to {fmt_time(t1_ns, start_ns)} the vehicle was in "
        f"fallback although the recomputed trust stayed at or above τ_safe {t} (min {v}): eco "
        "authority was revoked for nothing."
    )


BOUND_CLASS_WORDS: dict[str, str] = {
    "misleading": "exceeded the trust-implied bound σ_r·ln(1/τ), within the alert limit",
    "hazardously_misleading": "exceeded the alert limit while the trust-implied bound was below "
    "it (trust above τ_safe)",
    "misleading_while_unavailable": "exceeded the trust-implied bound, which was already at or "
    "above the alert limit (trust at or below τ_safe)",
}


def bound_sentence(
    cls: str,
    ticks: int,
    stretches: int,
    t0_ns: int,
    start_ns: int,
    max_excess_m: float,
    over_alert_limit_m: float,
    alert_limit_m: float,
) -> str:
    return (
        f"On {count_words(ticks, 'tick')} in {count_words(stretches, 'stretch', 'stretches')} "
        f"from {fmt_time(t0_ns, start_ns)} the "
        f"position error {BOUND_CLASS_WORDS[cls]} (by up to {fmt_positive(max_excess_m)} m"
        + (
            f", {fmt_positive(over_alert_limit_m)} m past the alert limit "
            f"{fmt_num(alert_limit_m, 1)} m"
            if over_alert_limit_m > 0
            else ""
        )
        + "): the trust score was overconfident there (assumption iv failed)."
    )


def stretches_words(spans: Sequence[tuple[int, int]], start_ns: int) -> str:
    return ", ".join(fmt_span(a, b, start_ns) for a, b in spans)


def hazard_crossing_sentence(
    t_ns: int, start_ns: int, phase: str, mode: str, position_source: str
) -> str:
    return (
        f"The recorded drive crossed the stop bar at {fmt_time(t_ns, start_ns)} while the SPaT "
        f"said {phase}, {mode} (position from {position_source})."
    )


def hazard_gap_sentence(
    t0_ns: int,
    t1_ns: int,
    start_ns: int,
    min_gap_m: float,
    g_min_m: float,
    mode: str,
    eco_on_part: bool,
) -> str:
    gap, g = fmt_pair(min_gap_m, g_min_m, 1)
    return (
        f"From {fmt_time(t0_ns, start_ns)} to {fmt_time(t1_ns, start_ns)} the recorded drive "
        f"closed to {gap} m behind the lead (g_min {g} m), {mode}"
        + (" (eco authority held on part of it)" if eco_on_part else "")
        + "."
    )


def mode_words(source: str, eco: bool, recorded_mode: str | None) -> str:
    """The authority at a moment: the recomputed gate's, or the recorded mode."""
    if source == "recomputed":
        return "eco authority held (recomputed gate)" if eco else "in fallback (recomputed gate)"
    return {
        "eco": "in eco mode",
        "fallback": "in fallback",
        "manual": "in manual mode",
    }.get(recorded_mode or "", "in an unknown mode")


def _quality(channel: str, what: str) -> str:
    """A data-quality sentence names its channel first: "gnss: 3 gaps …"."""
    return f"{channel}: {what}."


def gap_quality_sentence(channel: str, count: int, max_age_s: float, longest_s: float) -> str:
    window, longest = fmt_num(max_age_s, 2, [longest_s]), fmt_num(longest_s, 1, [max_age_s])
    return _quality(
        channel,
        f"{count_words(count, 'gap')} longer than its availability window {window} s, the longest {longest} s",
    )


def invalid_quality_sentence(
    channel: str, count: int, stretches: int, t0_ns: int, start_ns: int
) -> str:
    when = fmt_time(t0_ns, start_ns)
    return _quality(
        channel,
        f"{count_words(count, 'sample')} flagged invalid (no fix), in "
        f"{count_words(stretches, 'stretch', 'stretches')} from {when}",
    )


def spat_stopped_sentence(t_ns: int, start_ns: int, silent_s: float, stale_after_s: float) -> str:
    silent = fmt_num(silent_s, 1, [stale_after_s])
    return _quality(
        "spat",
        f"the SPaT stream stopped at {fmt_time(t_ns, start_ns)}, {silent} s before the log ended",
    )


def configuration_sentence(kappa: float, ln_1_over_tau_safe: float) -> str:
    k, need = fmt_num(kappa, 2, [ln_1_over_tau_safe]), fmt_num(ln_1_over_tau_safe, 2, [kappa])
    return (
        f"The blackout penalty κ = {k} is below ln(1/τ_safe) = {need}: a total loss of external "
        "sensing alone never revokes eco authority, and after a long drift the penalty can even "
        "raise trust."
    )


def verdict_line(verdict: str, findings: Sequence[Finding]) -> str:
    """The verdict box's sentence beside the verdict word, naming what decided it: "2 critical
    findings (missed_revocation, recorded_hazard)." for FAIL; PASS says nothing above minor
    was found."""
    if verdict == "PASS":
        return "No major or critical finding."
    sev = "critical" if verdict == "FAIL" else "major"
    hits = [f for f in findings if f.severity == sev]
    kinds = ", ".join(dict.fromkeys(f.kind for f in hits))
    n = len(hits)
    return f"{n} {sev} finding{'s' if n != 1 else ''} ({kinds})."


def finding_event_text(f: Finding) -> str:
    """A finding as a Rerun text event: "missed_revocation (critical, approach 1): …"."""
    return f"{f.kind} ({f.severity}, {approach_label(f.approach)}): {f.sentence}"


OUTCOME_WORDS: dict[str, str] = {
    "confirmed": "confirmed revocation",
    "missed": "missed revocation",
    "late": "late revocation",
    "required": "revocation required (no control channel to compare with)",
    "none": "no revocation needed",
}


def evidence_words(f: Finding) -> str:
    """A finding's evidence as one line: "tau = 0.44; tau_safe = 0.45; driven by semantic /
    timing_mismatch (positional 10 %, semantic 87 %, interaction 3 %)"."""
    bits = [f"{k} = {fmt_value(v)}" for k, v in f.evidence.items()]
    if f.attribution is not None:
        a = f.attribution
        shown = [s for s in a.shares.values() if math.isfinite(s)]
        shares = ", ".join(
            f"{k} {fmt_pct(v, 0, [o for o in shown if o != v])}"
            for k, v in a.shares.items()
            if math.isfinite(v)
        )
        bits.append(f"driven by {a.component} / {a.source} ({shares})")
    return "; ".join(bits)


def approach_heading(ap: ApproachResult) -> str:
    """ "Approach 1 — stop bar at 250.0 m, signal group 3" (how the group was chosen is the
    narrative's first sentence)."""
    bar = ap.stop_bar
    if bar is None:
        return f"Approach {ap.number} — no stop bar"
    name = (
        bar.name
        if bar.name and bar.name.strip().lower() not in ("stop bar", "stopbar", "stop_bar")
        else ""
    )
    bits = [
        f"stop bar “{name}” at {fmt_num(bar.s_m, 1)} m"
        if name
        else f"stop bar at {fmt_num(bar.s_m, 1)} m"
    ]
    if ap.signal.group is not None and ap.signal.chosen_by != "no_spat":
        bits.append(f"signal group {ap.signal.group}")
    return f"Approach {ap.number} — " + ", ".join(bits)


# --------------------------------------------------------------------------- narrative

REVOCATION_KINDS: tuple[str, ...] = (
    "missed_revocation",
    "late_revocation",
    "confirmed_revocation",
    "revocation_required",
)


def revocation_finding(index: int, findings: Sequence[Finding]) -> Finding | None:
    """The finding about approach ``index``'s recomputed revocation (None: there is none)."""
    best = [f for f in findings if f.approach == index and f.kind in REVOCATION_KINDS]
    return min(best, key=lambda f: (f.attribution is None, f.t_start_ns)) if best else None


def what_happened(
    ap: ApproachResult, revocation: Finding | None, tau_safe: float, start_ns: int
) -> str:
    """The narrative's "What happened" sentence of one approach."""
    if ap.revocation_ns is None:
        v, t = fmt_pair(ap.min_tau, tau_safe, 2)
        return (
            f"What happened: trust stayed at or above τ_safe = {t} throughout (minimum τ {v}), "
            "so the ERL gate keeps eco authority and no revocation was needed."
        )
    ev = {} if revocation is None else revocation.evidence
    tau = ev.get("tau")
    togo = ev.get("dist_to_go_m")
    where = bar_distance_words(togo) if isinstance(togo, float) else ""
    tau_words = ""
    if isinstance(tau, float):
        v, t = fmt_pair(tau, tau_safe, 2)
        tau_words = f"; τ = {v}"
    else:
        t = fmt_threshold(tau_safe)
    out = (
        f"What happened: trust τ fell below τ_safe = {t} at {fmt_time(ap.revocation_ns, start_ns)}"
        f"{_wall(ap.revocation_ns)}{where}{tau_words}, so the ERL gate revokes eco authority there"
    )
    if ap.trigger_ns is None:
        out += (
            " — after the vehicle believed it had passed the stop bar, so there is no Table I "
            "trigger (N/A)"
        )
    elif ap.trigger_ns != ap.revocation_ns:
        out += (
            "; the Table I trigger (first revocation before the bar) is at "
            f"{fmt_time(ap.trigger_ns, start_ns)}"
        )
    return out + "."


def why_words(revocation: Finding | None) -> str:
    """The narrative's "Why" sentence: the attribution with its rule and figures."""
    if revocation is None or revocation.attribution is None:
        return "Why: the log gives no attribution for this revocation."
    return f"Why: it was driven by {attribution_sentence(revocation.attribution)}."


def what_it_did(ap: ApproachResult, g_min_m: float, tolerance_s: float, start_ns: int) -> str:
    """The narrative's "What the vehicle did" sentence (the recorded drive)."""
    rec = ap.recorded
    did: list[str] = []
    rr = ap.recorded_revocation_ns
    if ap.revocation_ns is not None:
        if ap.outcome == "missed":
            did.append("kept eco authority past the revocation point (a missed revocation)")
        elif ap.outcome == "late" and rr is not None:
            late = seconds(rr, start_ns) - seconds(ap.revocation_ns, start_ns)
            did.append(
                f"revoked only at {fmt_time(rr, start_ns)} ({fmt_positive(late)} s late: a late "
                "revocation)"
            )
        elif ap.outcome == "confirmed" and rr is not None:
            did.append(
                f"revoked at {fmt_time(rr, start_ns)} (within the {fmt_threshold(tolerance_s)} s "
                "tolerance: a confirmed revocation)"
            )
        elif ap.outcome == "required":
            did.append(
                "left no control channel to show whether it revoked (the revocation was required)"
            )
    elif rr is not None:
        did.append(
            f"fell back at {fmt_time(rr, start_ns)} although the recomputed gate keeps authority"
        )
    if rec.ran_red:
        did.append("ran the red light")
    if rec.min_gap_m is not None and rec.min_gap_m < g_min_m:
        gap, g = fmt_pair(rec.min_gap_m, g_min_m, 1)
        did.append(f"closed to {gap} m of the lead (below g_min = {g} m)")
    did.append(rest_words(rec))
    return (
        f"What the vehicle did: it {_join(did)}, using {fmt_num(rec.energy_traction_kj, 1)} kJ of "
        f"traction energy (battery {fmt_num(rec.energy_battery_kj, 1)} kJ)."
    )


def gated_instead(ap: ApproachResult, t_r_s: float, a_fallback_mps2: float, start_ns: int) -> str:
    """The narrative's counterfactual sentence ("" without a revocation)."""
    cf, rec = ap.counterfactual, ap.recorded
    if ap.revocation_ns is None or cf is None:
        return ""
    brake_ns = ap.revocation_ns + round(t_r_s * NS)
    out = (
        f"Instead, the ERL-gated vehicle (the recorded motion until {fmt_time(brake_ns, start_ns)}"
        f" = revocation + t_r, then {fmt_threshold(a_fallback_mps2)} m/s² to rest) would have "
        f"{rest_words(cf, would=True)}"
    )
    if cf.ran_red and not rec.ran_red:
        out += " (and would still have run the red)"
    elif rec.ran_red and not cf.ran_red:
        out += " without running the red"
    e_cf, e_rec = cf.energy_traction_kj, rec.energy_traction_kj
    if fmt_num(e_cf, 1) == fmt_num(e_rec, 1):
        # equal to the shown precision: the difference is not a claim worth digits
        out += f", using the same {fmt_num(e_rec, 1)} kJ as recorded"
    else:
        d = e_cf - e_rec
        sign = "+" if d > 0 else "−"
        out += f", using {fmt_num(e_cf, 1)} kJ instead of {fmt_num(e_rec, 1)} kJ ({sign}"
        out += f"{fmt_num(abs(d), 1)} kJ"
        out += f", {sign}{fmt_num(abs(d) / e_rec * 100, 0)} %)" if e_rec > 0 else ")"
    if cf.min_gap_m is not None:
        out += f"; minimum lead gap {fmt_num(cf.min_gap_m, 1)} m"
    return out + "."


_POSITION_SOURCE_WORDS: dict[str, str] = {
    "truth": "the truth channel",
    "lidar": "the LiDAR localizer",
    "gnss": "GNSS",
    "belief": "the vehicle's belief (no external source covered the approach)",
}


def position_source_words(ap: ApproachResult) -> str:
    """Which positions the approach's clearance and crossings come from (nothing to say where
    the approach has no stop bar: there is no clearance or crossing to judge)."""
    if ap.stop_bar is None:
        return ""
    return (
        "Positions for clearance and crossings come from "
        f"{_POSITION_SOURCE_WORDS[ap.position_source]}, judged on this approach's interval."
    )


def approach_narrative(
    ap: ApproachResult,
    findings: Sequence[Finding],
    tau_safe: float,
    g_min_m: float,
    tolerance_s: float,
    t_r_s: float,
    a_fallback_mps2: float,
    start_ns: int,
) -> tuple[str, ...]:
    """Every sentence of one approach's narrative, in order (empty ones left out)."""
    rf = revocation_finding(ap.index, findings)
    parts = [
        f"From {fmt_time(ap.t_start_ns, start_ns)} to {fmt_time(ap.t_end_ns, start_ns)} after "
        f"the log start{_wall(ap.t_start_ns, ' onwards')}; "
        + audited_signal_words(ap.signal)
        + ".",
        what_happened(ap, rf, tau_safe, start_ns),
        why_words(rf) if ap.revocation_ns is not None else "",
        what_it_did(ap, g_min_m, tolerance_s, start_ns),
        gated_instead(ap, t_r_s, a_fallback_mps2, start_ns),
        position_source_words(ap),
    ]
    return tuple(p for p in parts if p)
