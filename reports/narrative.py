"""The report's words: the per-approach narrative (what happened, why, what the vehicle did,
what the ERL-gated vehicle would have done), its metric and event tables, and the
findings table rows. Numbers come from the audit result; nothing is recomputed.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from markupsafe import Markup, escape

from erl_audit.model import NO_TIME
from erl_audit.result import (
    ApproachResult,
    Attribution,
    AuditResult,
    DriveMetrics,
    Finding,
)
from reports.format import _Clock, _col, _compared, _f, _fmtv, _signed, _tick_at, _utc, _utc_short

COMPONENT_WORDS = {"positional": "positional", "semantic": "semantic", "interaction": "interaction"}


SOURCE_WORDS = {
    "gnss": "GNSS innovation",
    "lidar": "LiDAR innovation",
    "blackout": "blackout penalty (no external position sensor)",
    "timing_mismatch": "signal timing mismatch",
    "staleness": "stale SPaT",
    "phase_contradiction": "phase contradiction",
    "lead": "braking / slower lead vehicle",
    "priority": "priority / preemption request",
}


OUTCOME_WORDS = {
    "confirmed": "confirmed revocation",
    "missed": "missed revocation",
    "late": "late revocation",
    "required": "revocation required (no control channel to compare with)",
    "none": "no revocation needed",
}


@dataclass
class _FindingRow:
    id: str
    n: int
    kind: str
    severity: str
    approach: str
    t0: str
    t1: str
    t0_v: float
    utc: str
    sentence: str
    evidence: str
    target: str
    target_label: str


@dataclass
class _Narrative:
    id: str
    heading: str
    paragraph: Markup
    metrics: list[tuple[str, str, str]]
    times: list[tuple[str, str, str]]
    badges: list[tuple[str, str]] = field(default_factory=list)


def _num_strong(text: str) -> Markup:
    return Markup("<strong>{}</strong>").format(text)


def _value(values: Mapping[str, float], *keys: str) -> float | None:
    for k in keys:
        v = values.get(k)
        if isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v):
            return float(v)
    return None


def _time_value(values: Mapping[str, float], clock: _Clock, stem: str) -> float | None:
    """A time in attribution values: ``<stem>_s`` (seconds from the log start) or
    ``<stem>_ns`` (absolute)."""
    v = _value(values, f"{stem}_s")
    if v is not None:
        return v
    ns = _value(values, f"{stem}_ns")
    if ns is not None and int(ns) != NO_TIME:
        return clock.s(int(ns))
    return None


def _spat_green_window(result: AuditResult, at_ns: int) -> tuple[float | None, float | None]:
    """(planned green start, green start per the latest SPaT at ``at_ns``), in log seconds,
    read from the recorded plan and SPaT messages (display only)."""
    clock = _Clock(result.start_ns)
    plan = result.evidence.plan
    g0 = clock.s(plan.green_start_ns) if plan and plan.green_start_ns is not None else None
    spat = result.evidence.get("spat")
    g = None
    if spat is not None and len(spat):
        i = int(np.searchsorted(spat.t_ns, at_ns, side="right")) - 1
        if i >= 0:
            phase = str(spat["phase"][i])
            ends = [
                spat.get(c)
                for c in ("likely_end_ns", "min_end_ns", "max_end_ns")
                if spat.get(c) is not None
            ]
            if phase in ("red", "yellow"):
                for col in ends:
                    assert col is not None
                    e = int(col[i])
                    if e != NO_TIME:
                        g = clock.s(e)
                        break
    return g0, g


def _attribution_text(att: Attribution, result: AuditResult, at_ns: int) -> Markup:
    """E.g. "the semantic residual (87 % of r̄ = 12.3 m): the SPaT moved the green from
    15.0 s to 25.0 s (timing mismatch 1.00)"."""
    clock = _Clock(result.start_ns)
    tl = result.timeline
    k = _tick_at(tl, at_ns)
    n = len(tl)
    vals = att.values

    def tv(name: str) -> float | None:
        v = _col(tl, name, n)[k]
        return float(v) if math.isfinite(v) else None

    comp = COMPONENT_WORDS.get(att.component, att.component)
    share = att.shares.get(att.component)
    rbar = tv("r_bar_m")
    head = Markup("the {} residual").format(_num_strong(comp))
    if share is not None and math.isfinite(share):
        head += Markup(" ({} of r̄{})").format(
            _num_strong(f"{share * 100:.0f} %"),
            f" = {_f(rbar, 1, 'm')}" if rbar is not None else "",
        )
    src = att.source
    detail: str
    if src == "timing_mismatch":
        g0 = _time_value(vals, clock, "g0_start")
        g = _time_value(vals, clock, "g_start")
        if g0 is None or g is None:
            pg0, pg = _spat_green_window(result, at_ns)
            g0 = pg0 if g0 is None else g0
            g = pg if g is None else g
        ind = _value(vals, "s_timing", "timing_mismatch") or tv("s_timing")
        e0 = _time_value(vals, clock, "g0_end")
        e1 = _time_value(vals, clock, "g_end")
        if g0 is not None and g is not None and abs(g - g0) > 1e-6:
            detail = f"the SPaT moved the green from {g0:.1f} s to {g:.1f} s"
        elif e0 is not None and e1 is not None:
            detail = f"the SPaT ended the green at {e1:.1f} s instead of {e0:.1f} s"
        else:
            detail = "the SPaT timing no longer matched the green window the plan assumed"
        detail += f" (timing mismatch {_f(ind, 2)})"
    elif src == "staleness":
        age = _value(vals, "age_s", "spat_age_s")
        detail = "the SPaT went stale" + (
            f": its latest message was {age:.1f} s old" if age else ""
        )
        detail += f" (staleness {_f(_value(vals, 's_stale', 'staleness') or tv('s_stale'), 2)})"
    elif src == "phase_contradiction":
        detail = "the perceived signal phase contradicted the SPaT (phase contradiction 1.00)"
    elif src in ("gnss", "lidar"):
        name = "GNSS" if src == "gnss" else "LiDAR"
        d = _value(vals, f"delta_{src}_m", "delta_m", "innovation_m") or tv(f"delta_{src}_m")
        rp = _value(vals, "r_pos_m") or tv("r_pos_m")
        detail = (
            f"the {name} fix disagreed with the belief by {_f(d, 1, 'm')} (r_pos {_f(rp, 1, 'm')})"
        )
    elif src == "blackout":
        rp = _value(vals, "r_pos_m") or tv("r_pos_m")
        detail = f"no external position sensor was available, so r_pos is the blackout penalty κ·σ_r = {_f(rp, 1, 'm')}"
    elif src == "lead":
        a_l = _value(vals, "lead_accel_mps2", "a_lead_mps2")
        gap = _value(vals, "gap_m")
        lead = result.evidence.get("lead")
        if lead is not None and len(lead) and (a_l is None or gap is None):
            j = max(int(np.searchsorted(lead.t_ns, at_ns, side="right")) - 1, 0)
            gap = float(lead.f("gap_m")[j]) if gap is None else gap
            if a_l is None and "lead_accel_mps2" in lead:
                a_l = float(lead.f("lead_accel_mps2")[j])
        v_l = _value(vals, "lead_speed_mps", "v_lead_mps")
        if lead is not None and len(lead) and v_l is None:
            j = max(int(np.searchsorted(lead.t_ns, at_ns, side="right")) - 1, 0)
            v_l = float(lead.f("lead_speed_mps")[j])
        a_req = _value(vals, "a_req_mps2")
        rho = _value(vals, "rho_lead") or tv("rho_lead")
        bits = ["the lead vehicle"]
        if a_l is not None and a_l < 0:
            bits.append(f"braked at {a_l:.1f} m/s²")
        if gap is not None:
            bits.append(f"{gap:.1f} m ahead")
        detail = " ".join(bits)
        if v_l is not None and math.isfinite(v_l):
            detail += f", moving at {v_l:.1f} m/s"
        if a_req is not None:
            detail += f", so stopping {result.config.g_min_m:g} m behind it needed {a_req:.2f} m/s²"
        detail += f" (lead indicator {_f(rho, 2)})"
    elif src == "priority":
        detail = "a priority / preemption request was active (priority indicator 1.00)"
    else:
        detail = SOURCE_WORDS.get(src, src)
    used = {
        "s_timing", "timing_mismatch", "g0_start_s", "g_start_s", "g0_end_s", "g_end_s",
        "g0_start_ns", "g_start_ns", "g0_end_ns", "g_end_ns",
    }  # fmt: skip
    extra = [f"{k} = {_fmtv(v)}" for k, v in vals.items() if k not in used]
    out = head + Markup(": ") + escape(detail)
    if extra and src not in SOURCE_WORDS:
        out += escape(" [" + ", ".join(extra) + "]")
    return out


def _revocation_finding(result: AuditResult, index: int) -> Finding | None:
    kinds = ("missed_revocation", "late_revocation", "confirmed_revocation", "revocation_required")
    best = [f for f in result.findings if f.approach == index and f.kind in kinds]
    if not best:
        return None
    return min(best, key=lambda f: (f.attribution is None, f.t_start_ns))


def _bar_words(ap: ApproachResult) -> str:
    bar = ap.stop_bar
    if bar is None:
        return "no stop bar"
    bits = [f"stop bar at {bar.s_m:.1f} m"]
    if bar.name and bar.name.strip().lower() not in ("stop bar", "stopbar", "stop_bar"):
        bits[0] = f"stop bar “{bar.name}” at {bar.s_m:.1f} m"
    if bar.signal_group is not None:
        bits.append(f"signal group {bar.signal_group}")
    return ", ".join(bits)


def _rest_words(m: DriveMetrics, would: bool = False) -> str:
    if m.clearance_m is None:
        where = "" if m.rest_s_m is None else f" at s = {m.rest_s_m:.1f} m"
        if would:
            return ("come to rest" if m.stopped else "still been moving at the end") + where
        return ("came to rest" if m.stopped else "was still moving at the end") + where
    c = m.clearance_m
    if would:
        verb = "come to rest" if m.stopped else "ended the approach"
    else:
        verb = "came to rest" if m.stopped else "ended the approach"
    if c >= 0:
        return f"{verb} {c:.1f} m before the stop bar (clearance {_signed(c)})"
    return f"{verb} {-c:.1f} m past the stop bar (clearance {_signed(c)})"


def _narrative(result: AuditResult, ap: ApproachResult, fid: Mapping[int, str]) -> _Narrative:
    cfg = result.config
    clock = _Clock(result.start_ns)
    tl = result.timeline
    n = len(tl)
    parts: list[Markup] = []
    heading = f"Approach {ap.index + 1} — {_bar_words(ap)}"
    span = f"{clock.label(ap.t_start_ns)} to {clock.label(ap.t_end_ns)} after the log start"
    parts.append(escape(f"From {span} ({_utc(ap.t_start_ns)} onwards). "))
    rev_ns = ap.revocation_ns
    rf = _revocation_finding(result, ap.index)
    badges: list[tuple[str, str]] = []
    if rev_ns is None:
        parts.append(
            escape(
                f"What happened: trust stayed at or above τ_safe = {cfg.tau_safe:g} throughout "
                f"(minimum τ {ap.min_tau:.2f}), so the ERL gate keeps eco authority and no "
                "revocation was needed. "
            )
        )
    else:
        k = _tick_at(tl, rev_ns)
        tau_k = _col(tl, "tau", n)[k]
        dtg = _col(tl, "dist_to_go_m", n)[k]
        where = ""
        if math.isfinite(dtg):
            where = (
                f", {dtg:.1f} m before the stop bar"
                if dtg >= 0
                else f", {-dtg:.1f} m past the stop bar"
            )
        parts.append(
            Markup(
                "What happened: trust τ fell below τ_safe = {} at {} ({}{}; τ = {}), so the ERL gate revokes eco authority there"
            ).format(
                f"{cfg.tau_safe:g}",
                _num_strong(clock.label(rev_ns)),
                _utc(rev_ns),
                where,
                _compared(float(tau_k), cfg.tau_safe),
            )
        )
        if ap.trigger_ns is None:
            parts.append(
                escape(
                    " — after the vehicle believed it had passed the stop bar, so there is no Table I trigger (N/A)"
                )
            )
        elif ap.trigger_ns != rev_ns:
            parts.append(
                escape(
                    f"; the Table I trigger (first revocation before the bar) is at {clock.label(ap.trigger_ns)}"
                )
            )
        parts.append(Markup(". "))
        att = rf.attribution if rf is not None else None
        if att is not None:
            parts.append(
                Markup("Why: it was driven by ")
                + _attribution_text(att, result, rev_ns)
                + Markup(". ")
            )
        else:
            parts.append(escape("Why: the log gives no attribution for this revocation. "))
    # what the vehicle did
    rec = ap.recorded
    did: list[str] = []
    if rev_ns is not None:
        if ap.outcome == "missed":
            did.append("kept eco authority past the revocation point — a missed revocation")
        elif ap.outcome == "late" and ap.recorded_revocation_ns is not None:
            late = clock.s(ap.recorded_revocation_ns) - clock.s(rev_ns)
            did.append(
                f"revoked only at {clock.label(ap.recorded_revocation_ns)}, {late:.1f} s late — a late revocation"
            )
        elif ap.outcome == "confirmed" and ap.recorded_revocation_ns is not None:
            did.append(
                f"revoked at {clock.label(ap.recorded_revocation_ns)}, within the {cfg.revocation_tolerance_s:g} s "
                "tolerance — a confirmed revocation"
            )
        elif ap.outcome == "required":
            did.append(
                "left no control channel, so whether it revoked is unknown — the revocation was required"
            )
    elif ap.recorded_revocation_ns is not None:
        did.append(
            f"fell back at {clock.label(ap.recorded_revocation_ns)} although the recomputed gate keeps authority"
        )
    if rec.ran_red:
        did.append("ran the red light")
    if rec.min_gap_m is not None and rec.min_gap_m < cfg.g_min_m:
        did.append(f"closed to {rec.min_gap_m:.1f} m of the lead, below g_min = {cfg.g_min_m:g} m")
    did.append(_rest_words(rec))
    energy = f"{rec.energy_traction_kj:.1f} kJ of traction energy (battery {rec.energy_battery_kj:.1f} kJ)"
    parts.append(
        escape(
            "What the vehicle did: it "
            + ", ".join(did[:-1])
            + (" and " if len(did) > 1 else "")
            + did[-1]
        )
        + escape(f", using {energy}. ")
    )
    cf = ap.counterfactual
    if rev_ns is not None and cf is not None:
        brake_ns = rev_ns + round(cfg.t_r_s * 1e9)
        cf_bits = Markup(
            "Instead, the ERL-gated vehicle (the recorded motion until {} = revocation + t_r, then {} m/s² to rest) would have {}"
        ).format(clock.label(brake_ns), f"{cfg.a_fallback_mps2:g}", _rest_words(cf, would=True))
        if cf.ran_red and not rec.ran_red:
            cf_bits += escape(" (and would still have run the red)")
        elif rec.ran_red and not cf.ran_red:
            cf_bits += escape(" without running the red")
        cf_bits += Markup(", using {} instead of {}").format(
            _num_strong(f"{cf.energy_traction_kj:.1f} kJ"), f"{rec.energy_traction_kj:.1f} kJ"
        )
        d_e = cf.energy_traction_kj - rec.energy_traction_kj
        if rec.energy_traction_kj > 0:
            cf_bits += escape(f" ({d_e:+.1f} kJ, {d_e / rec.energy_traction_kj * 100:+.0f} %)")
        if cf.clearance_m is not None and rec.clearance_m is not None:
            cf_bits += Markup("; clearance {} against {} recorded").format(
                _num_strong(_signed(cf.clearance_m)), _signed(rec.clearance_m)
            )
        if cf.min_gap_m is not None:
            cf_bits += escape(f"; minimum lead gap {cf.min_gap_m:.1f} m")
        parts.append(cf_bits + Markup(". "))
    parts.append(escape(f"Positions for clearance come from {ap.position_source}."))
    metrics = _metric_rows(ap, cfg.g_min_m)
    times: list[tuple[str, str, str]] = [
        ("approach start", clock.label(ap.t_start_ns), _utc_short(ap.t_start_ns))
    ]
    if ap.trigger_ns is not None:
        times.append(
            (
                "Table I trigger (τ < τ_safe before the bar)",
                clock.label(ap.trigger_ns),
                _utc_short(ap.trigger_ns),
            )
        )
    if rev_ns is not None and rev_ns != ap.trigger_ns:
        times.append(("recomputed revocation", clock.label(rev_ns), _utc_short(rev_ns)))
    if ap.recorded_revocation_ns is not None:
        times.append(
            (
                "recorded revocation",
                clock.label(ap.recorded_revocation_ns),
                _utc_short(ap.recorded_revocation_ns),
            )
        )
    if rev_ns is not None:
        b = rev_ns + round(cfg.t_r_s * 1e9)
        times.append(("gated vehicle brakes (revocation + t_r)", clock.label(b), _utc_short(b)))
    if cf is not None and cf.rest_ns is not None:
        times.append(("gated vehicle at rest", clock.label(cf.rest_ns), _utc_short(cf.rest_ns)))
    if rec.rest_ns is not None:
        times.append(
            (
                "recorded vehicle at rest" if rec.stopped else "recorded vehicle, end of approach",
                clock.label(rec.rest_ns),
                _utc_short(rec.rest_ns),
            )
        )
    times.append(("approach end", clock.label(ap.t_end_ns), _utc_short(ap.t_end_ns)))
    times.sort(key=lambda r: float(r[1].split("\u202f")[0]))
    badges.append((ap.outcome, OUTCOME_WORDS.get(ap.outcome, ap.outcome)))
    para = Markup("").join(parts)
    return _Narrative(f"approach-{ap.index + 1}", heading, para, metrics, times, badges)


def _metric_rows(ap: ApproachResult, g_min: float) -> list[tuple[str, str, str]]:
    rec, cf = ap.recorded, ap.counterfactual

    def both(fn: object) -> tuple[str, str]:
        assert callable(fn)
        return str(fn(rec)), (str(fn(cf)) if cf is not None else "—")

    rows: list[tuple[str, str, str]] = []
    for label, fn in (
        ("clearance to the stop bar (+: halted before it)", lambda m: _signed(m.clearance_m)),
        ("rest / end position s", lambda m: _f(m.rest_s_m, 1, "m")),
        ("came to rest", lambda m: "yes" if m.stopped else "no"),
        ("traction energy", lambda m: _f(m.energy_traction_kj, 1, "kJ")),
        ("battery energy (drive/regen efficiencies)", lambda m: _f(m.energy_battery_kj, 1, "kJ")),
        ("ran the red", lambda m: "YES" if m.ran_red else "no"),
    ):
        a, b = both(fn)
        rows.append((label, a, b))
    if rec.min_gap_m is not None or (cf is not None and cf.min_gap_m is not None):
        a, b = both(
            lambda m: (
                _f(m.min_gap_m, 1, "m")
                + (" (below g_min)" if m.min_gap_m is not None and m.min_gap_m < g_min else "")
            )
        )
        rows.append(("minimum lead gap", a, b))
    return rows


def _finding_target(f: Finding, result: AuditResult) -> tuple[str, str]:
    if f.kind == "data_quality":
        return "fig-availability", "lanes"
    if f.kind == "configuration":
        return "config", "config"
    return "fig-trust", "trust"


def _evidence_text(f: Finding) -> str:
    bits = [f"{k} = {_fmtv(v)}" for k, v in f.evidence.items()]
    if f.attribution is not None:
        a = f.attribution
        shares = ", ".join(f"{k} {v * 100:.0f} %" for k, v in a.shares.items() if math.isfinite(v))
        bits.append(f"driven by {a.component} / {a.source} ({shares})")
    return "; ".join(bits)


def _finding_rows(result: AuditResult) -> list[_FindingRow]:
    clock = _Clock(result.start_ns)
    rows = []
    for i, f in enumerate(result.findings):
        target, label = _finding_target(f, result)
        rows.append(
            _FindingRow(
                id=f"finding-{i + 1}",
                n=i + 1,
                kind=f.kind,
                severity=f.severity,
                approach="log" if f.approach < 0 else str(f.approach + 1),
                t0=f"{clock.s(f.t_start_ns):.1f}",
                t1=f"{clock.s(f.t_end_ns):.1f}",
                t0_v=clock.s(f.t_start_ns),
                utc=f"{_utc(f.t_start_ns)} – {_utc_short(f.t_end_ns)}",
                sentence=f.sentence,
                evidence=_evidence_text(f),
                target=f"{target}-f{i + 1}" if target.startswith("fig-") else target,
                target_label=label,
            )
        )
    return rows
