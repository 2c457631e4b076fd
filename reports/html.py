"""The self-contained HTML audit and incident report of one log (DESIGN §5, §6, §8).

:func:`render_report` turns an :class:`~erl_audit.result.AuditResult` into one HTML
page; :func:`write_report` writes it. Everything comes from the result (timeline,
approaches, findings, verdict, manifest, the input log's channels): the monitor is never
recomputed here.

The page is one file: inline CSS and SVG figures, one small inline script (table sorting)
allowed by its sha256 in a strict Content-Security-Policy, no network, no external fonts
or images. Every string from a log goes through jinja2's autoescaping (HTML) or
:func:`reports.svg.esc` (SVG).
"""

from __future__ import annotations

import base64
import datetime as dt
import hashlib
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import jinja2
import numpy as np
import numpy.typing as npt
from markupsafe import Markup, escape

from erl_audit.model import NO_TIME, Table
from erl_audit.plausibility import boot_clock
from erl_audit.result import (
    AUTH_ECO,
    AUTH_FALLBACK,
    AUTH_MANUAL,
    SEVERITY_RANK,
    ApproachResult,
    Attribution,
    AuditResult,
    DriveMetrics,
    Finding,
)
from reports import svg
from reports.svg import Axes, LegendItem, Style

F64 = npt.NDArray[np.float64]

__all__ = ["render_report", "write_report"]

# --------------------------------------------------------------------------- styles

S_BELIEF = Style("#000000", 2.0)
S_GNSS = Style("#d95f02", 1.2, "1.5 3")
S_LIDAR = Style("#1b9e77", 1.6, "7 3")
S_TRUTH = Style("#7570b3", 2.6, "", 0.55)
S_STOPBAR = Style("#b2182b", 1.6, "10 4")
S_TAU = Style("#000000", 2.0)
S_TAU_SAFE = Style("#b2182b", 1.6, "8 4")
S_TAU_ADM = Style("#2166ac", 1.8, "2 2.5")
S_APPROACH = Style("#555555", 1.0, "3 5")
S_TRIGGER = Style("#000000", 1.2, "4 3")
S_THIN = Style("#444444", 1.0, "", 0.7)
S_LEAD = Style("#e7298a", 1.6, "5 2 1 2")

SEVERITY_COLORS = {"info": "#6c6c6c", "minor": "#1f78b4", "major": "#e08214", "critical": "#b2182b"}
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

_SORT_JS = (
    "document.querySelectorAll('table.sortable th').forEach(function(th){"
    "th.addEventListener('click',function(){"
    "var tb=th.closest('table').tBodies[0];var i=Array.prototype.indexOf.call(th.parentNode.children,th);"
    "var asc=th.getAttribute('aria-sort')!=='ascending';"
    "th.parentNode.querySelectorAll('th').forEach(function(h){h.removeAttribute('aria-sort');});"
    "th.setAttribute('aria-sort',asc?'ascending':'descending');"
    "var rows=Array.prototype.slice.call(tb.rows);"
    "rows.sort(function(a,b){var x=a.cells[i].getAttribute('data-v')||a.cells[i].textContent;"
    "var y=b.cells[i].getAttribute('data-v')||b.cells[i].textContent;"
    "var nx=parseFloat(x),ny=parseFloat(y);var c=(!isNaN(nx)&&!isNaN(ny))?nx-ny:x.localeCompare(y);"
    "return asc?c:-c;});rows.forEach(function(r){tb.appendChild(r);});});});"
)
_SORT_JS_HASH = "sha256-" + base64.b64encode(hashlib.sha256(_SORT_JS.encode()).digest()).decode()
CSP = (
    "default-src 'none'; style-src 'unsafe-inline'; img-src data:; "
    f"script-src '{_SORT_JS_HASH}'; base-uri 'none'; form-action 'none'"
)


# --------------------------------------------------------------------------- formatting


def _utc(t_ns: int) -> str:
    if boot_clock(t_ns):  # no wall time: never a 1970 date
        return f"boot clock +{t_ns / 1e9:.3f} s"
    t = dt.datetime.fromtimestamp(t_ns // 1_000_000_000, tz=dt.UTC)
    ms = (t_ns % 1_000_000_000) // 1_000_000
    return t.strftime("%Y-%m-%d %H:%M:%S") + f".{ms:03d} UTC"


def _utc_short(t_ns: int, suffix: str = " UTC") -> str:
    if boot_clock(t_ns):
        return f"boot +{t_ns / 1e9:.3f} s"
    t = dt.datetime.fromtimestamp(t_ns // 1_000_000_000, tz=dt.UTC)
    ms = (t_ns % 1_000_000_000) // 1_000_000
    return t.strftime("%H:%M:%S") + f".{ms:03d}{suffix}"


def _f(v: float | None, digits: int = 1, unit: str = "") -> str:
    if v is None or not math.isfinite(v):
        return "n/a"
    s = f"{v:.{digits}f}"
    if s.startswith("-") and float(s) == 0:
        s = s[1:]
    return f"{s}\u202f{unit}" if unit else s


def _signed(v: float | None, digits: int = 1, unit: str = "m") -> str:
    if v is None or not math.isfinite(v):
        return "n/a"
    return ("+" if v > 0 else "") + _f(v, digits, unit)


@dataclass(frozen=True)
class _Clock:
    start_ns: int

    def s(self, t_ns: int) -> float:
        return (int(t_ns) - self.start_ns) / 1e9

    def label(self, t_ns: int) -> str:
        return f"{self.s(t_ns):.1f}\u202fs"

    def both(self, t_ns: int) -> str:
        return f"{self.s(t_ns):.1f}\u202fs ({_utc_short(t_ns)})"

    def arr(self, t_ns: npt.NDArray[np.int64]) -> F64:
        return (t_ns - self.start_ns).astype(np.float64) / 1e9


def _col(tl: Table, name: str, n: int) -> F64:
    v = tl.get(name)
    if v is None:
        return np.full(n, np.nan)
    return np.asarray(v, dtype=np.float64)


def _tick_at(tl: Table, t_ns: int) -> int:
    i = int(np.searchsorted(tl.t_ns, t_ns, side="right")) - 1
    return min(max(i, 0), len(tl) - 1)


# --------------------------------------------------------------------------- context types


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
class _Figure:
    id: str
    title: str
    caption: Markup
    svg: Markup


@dataclass
class _Narrative:
    id: str
    heading: str
    paragraph: Markup
    metrics: list[tuple[str, str, str]]
    times: list[tuple[str, str, str]]
    badges: list[tuple[str, str]] = field(default_factory=list)


# --------------------------------------------------------------------------- narrative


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
    plan = result.log.meta.plan
    g0 = clock.s(plan.green_start_ns) if plan and plan.green_start_ns is not None else None
    spat = result.log.get("spat")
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
        lead = result.log.get("lead")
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


def _fmtv(v: object) -> str:
    if isinstance(v, float):
        return f"{v:.3g}" if abs(v) < 1e4 else f"{v:.0f}"
    return str(v)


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
                f"{tau_k:.2f}",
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


# --------------------------------------------------------------------------- findings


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


# --------------------------------------------------------------------------- figures


@dataclass
class _Series:
    t_s: F64
    v: F64


def _position_of(table: Table | None, clock: _Clock) -> _Series | None:
    if table is None or "s_m" not in table:
        return None
    v = table.f("s_m").astype(np.float64)
    valid = table.get("valid")
    if valid is not None:
        v = np.where(np.asarray(valid, dtype=bool), v, np.nan)
    return _Series(clock.arr(table.t_ns), v)


def _gap_step(t_s: F64, factor: float = 5.0, floor: float = 0.5) -> float:
    if len(t_s) < 2:
        return math.inf
    return max(floor, factor * float(np.median(np.diff(t_s))))


def _time_axes(
    result: AuditResult,
    *,
    title: str,
    y_label: str,
    y_domain: tuple[float, float],
    svg_id: str,
    height: int = 300,
    extra_top: int = 0,
) -> Axes:
    clock = _Clock(result.start_ns)
    t = clock.arr(result.timeline.t_ns) if len(result.timeline) else np.zeros(1)
    t_end = max(float(t[-1]) if len(t) else 1.0, clock.s(result.log.end_ns))
    return Axes(
        x_domain=(0.0, max(t_end, 1e-3)),
        y_domain=y_domain,
        title=title,
        x_label=f"time since the log start [s] (t = 0 at {_utc(result.start_ns)})",
        x_title=f"log start {_utc(result.start_ns)}",
        y_label=y_label,
        svg_id=svg_id,
        height=height + extra_top,
        margin=(44 + extra_top, 20, 52, 70),
    )


def _decorate_time(
    ax: Axes, result: AuditResult, *, approaches: bool = True, revoked: bool = True
) -> None:
    clock = _Clock(result.start_ns)
    tl = result.timeline
    t = clock.arr(tl.t_ns)
    px_s = 1.0 / max(ax.px_per_x(), 1e-9)
    if revoked and len(tl):
        auth = np.asarray(tl["authority"])
        ax.vbands(
            svg.mask_runs(t, auth == AUTH_FALLBACK, px_s),
            fill="#9e9e9e",
            opacity=0.35,
            label="ERL gate: authority revoked",
        )
    if approaches and len(result.approaches) > 1:
        for ap in result.approaches[1:]:
            ax.vline(clock.s(ap.t_start_ns), S_APPROACH, text=f"A{ap.index + 1}")


def _finding_strips(
    ax: Axes,
    result: AuditResult,
    rows: Sequence[_FindingRow],
    target: str,
    kinds_in: Iterable[str] | None,
    kinds_out: Iterable[str] = (),
) -> int:
    """Draw finding intervals as labelled strips in the top margin, each in a group with
    ``id`` ``<target>-f<n>`` (the findings table links there); also a highlight band
    over the plot shown when the group is the URL's target. Returns the number of rows."""
    want = set(kinds_in) if kinds_in is not None else None
    skip = set(kinds_out)
    clock = _Clock(result.start_ns)
    placed: list[list[tuple[float, float]]] = []
    items = []
    for row, f in zip(rows, result.findings, strict=True):
        if (want is not None and f.kind not in want) or f.kind in skip:
            continue
        a = float(ax.sx(clock.s(f.t_start_ns)))
        b = max(float(ax.sx(clock.s(f.t_end_ns))), a + 3)
        a, b = max(a, ax.left), min(max(b, a + 3), ax.right)
        label_w = 8 * (len(str(row.n)) + 1) + 4
        need = (a, max(b, a + label_w))
        free = (
            r
            for r, occ in enumerate(placed)
            if all(need[1] + 2 < o[0] or need[0] > o[1] + 2 for o in occ)
        )
        r = next(free, len(placed))
        if r == len(placed):
            placed.append([])
        placed[r].append(need)
        items.append((row, f, a, b, r))
    if not items:
        return 0
    n_rows = len(placed)
    strip_h = 15
    top0 = ax.top - 6 - strip_h * n_rows
    for row, f, a, b, r in items:
        y = top0 + r * strip_h
        color = SEVERITY_COLORS.get(f.severity, "#000000")
        tip = f"F{row.n} {f.kind} ({f.severity}), {row.t0}–{row.t1} s: {f.sentence}"
        ax.raw(
            f'<a href="#{svg.esc(row.id)}"><g id="{svg.esc(target)}-f{row.n}" class="fmark">'
            f"<title>{svg.esc(tip)}</title>"
            f'<rect class="hl" x="{a:.1f}" y="{ax.top:.1f}" width="{b - a:.1f}" height="{ax.bottom - ax.top:.1f}" '
            f'fill="{color}" fill-opacity="0"/>'
            f'<rect x="{a:.1f}" y="{y:.1f}" width="{b - a:.1f}" height="5" fill="{color}"/>'
            f'<path d="M{a:.1f} {y:.1f}v{ax.top - y:.1f}" stroke="{color}" stroke-width="1.2"/>'
            f'<text x="{a + 2:.1f}" y="{y + 13:.1f}" class="lbl">F{row.n}</text></g></a>'
        )
    return n_rows


def _strip_rows_needed(
    result: AuditResult, kinds_in: Iterable[str] | None, kinds_out: Iterable[str] = ()
) -> int:
    want = set(kinds_in) if kinds_in is not None else None
    skip = set(kinds_out)
    k = sum(1 for f in result.findings if (want is None or f.kind in want) and f.kind not in skip)
    return min(k, 4) if k else 0


def _fig_positions(result: AuditResult) -> _Figure | None:
    clock = _Clock(result.start_ns)
    tl = result.timeline
    n = len(tl)
    log = result.log
    t = clock.arr(tl.t_ns)
    if log.frame == "2d":
        return _fig_plan_view(result)
    series: list[tuple[str, _Series, Style, str]] = []
    truth = _position_of(log.get("truth"), clock)
    gnss = _position_of(log.get("gnss"), clock)
    lidar = _position_of(log.get("lidar"), clock)
    s_hat = _col(tl, "s_hat_m", n)
    vals = [s_hat]
    for sr in (truth, gnss, lidar):
        if sr is not None:
            vals.append(sr.v)
    bars = log.stop_bars()
    lo, hi = svg.finite_range(*vals, include=[b.s_m for b in bars])
    ax = _time_axes(
        result,
        title="Positions along the route",
        y_label="s [m]",
        y_domain=(lo, hi),
        svg_id="fig-positions",
    )
    _decorate_time(ax, result)
    if truth is not None:
        series.append(("truth", truth, S_TRUTH, "line"))
    if lidar is not None:
        series.append(("LiDAR", lidar, S_LIDAR, "line"))
    for name, sr, style, _ in series:
        x, y = svg.break_gaps(sr.t_s, sr.v, _gap_step(sr.t_s))
        ax.line(x, y, style, label=name)
    if gnss is not None:
        ax.dots(gnss.t_s, gnss.v, fill=S_GNSS.stroke, r=1.5, label="GNSS fixes")
    x, y = svg.break_gaps(t, s_hat, 1.0)
    ax.line(x, y, S_BELIEF, label="belief ŝ (audited)")
    for b in bars:
        ax.hline(
            b.s_m,
            S_STOPBAR,
            label="stop bar",
            text=f"stop bar {b.s_m:.0f} m" + (f" ({b.name})" if b.name else ""),
        )
    cap = Markup(
        "Along-track positions: the audited belief ŝ (solid black), GNSS fixes (orange squares), the "
        "LiDAR localizer (green dashed), truth where logged (thick translucent purple) and the stop bar "
        "(red long dashes). Grey bands: the recomputed gate has revoked eco authority."
    )
    return _Figure("fig-positions", "Positions", cap, Markup(ax.render()))


def _fig_plan_view(result: AuditResult) -> _Figure | None:
    log = result.log
    tl = result.timeline
    n = len(tl)
    xs = _col(tl, "x_hat_m", n)
    ys = _col(tl, "y_hat_m", n)
    chans = []
    for name, style in (("truth", S_TRUTH), ("gnss", S_GNSS), ("lidar", S_LIDAR)):
        tb = log.get(name)
        if tb is not None and "x_m" in tb and "y_m" in tb:
            chans.append((name, tb.f("x_m"), tb.f("y_m"), style))
    xlo, xhi = svg.finite_range(xs, *[c[1] for c in chans])
    ylo, yhi = svg.finite_range(ys, *[c[2] for c in chans])
    span = max(xhi - xlo, (yhi - ylo) * 700 / 330)
    cx, cy = (xlo + xhi) / 2, (ylo + yhi) / 2
    ax = Axes(
        x_domain=(cx - span / 2, cx + span / 2),
        y_domain=(cy - span * 330 / 700 / 2, cy + span * 330 / 700 / 2),
        title="Positions, plan view (local ENU)",
        x_label="x east [m]",
        y_label="y north [m]",
        svg_id="fig-positions",
        height=430,
    )
    for name, x, y, style in chans:
        idx = svg.stride(len(x), svg.MAX_POINTS)
        if name == "gnss":
            ax.dots(x, y, fill=style.stroke, label="GNSS fixes")
        else:
            ax.line(
                x[idx], y[idx], style, label=name if name != "lidar" else "LiDAR", max_points=10**9
            )
    idx = svg.stride(n, svg.MAX_POINTS)
    ax.line(xs[idx], ys[idx], S_BELIEF, label="belief (audited)", max_points=10**9)
    cap = Markup(
        "Plan view of the 2-D positions: belief (solid black), GNSS (orange squares), LiDAR (green dashed), truth (thick purple)."
    )
    return _Figure("fig-positions", "Positions", cap, Markup(ax.render()))


def _fig_speed(result: AuditResult) -> _Figure:
    clock = _Clock(result.start_ns)
    tl = result.timeline
    n = len(tl)
    t = clock.arr(tl.t_ns)
    u = _col(tl, "u_mps", n)
    lead = result.log.get("lead")
    truth = result.log.get("truth")
    vals = [u]
    lead_s = None
    if lead is not None:
        lead_s = _Series(clock.arr(lead.t_ns), lead.f("lead_speed_mps"))
        vals.append(lead_s.v)
    truth_s = None
    if truth is not None and "speed_mps" in truth and np.isfinite(truth.f("speed_mps")).any():
        truth_s = _Series(clock.arr(truth.t_ns), truth.f("speed_mps"))
    lo, hi = svg.finite_range(*vals, include=[0.0])
    ax = _time_axes(
        result,
        title="Speed",
        y_label="u [m/s]",
        y_domain=(min(lo, 0.0), hi),
        svg_id="fig-speed",
        height=260,
    )
    _decorate_time(ax, result)
    if truth_s is not None:
        ax.line(
            *svg.break_gaps(truth_s.t_s, truth_s.v, _gap_step(truth_s.t_s)),
            S_TRUTH,
            label="truth speed",
        )
    if lead_s is not None:
        ax.line(
            *svg.break_gaps(lead_s.t_s, lead_s.v, _gap_step(lead_s.t_s)), S_LEAD, label="lead speed"
        )
    ax.line(*svg.break_gaps(t, u, 1.0), S_BELIEF, label="ego speed u")
    for ap in result.approaches:
        if ap.revocation_ns is not None:
            k = _tick_at(tl, ap.revocation_ns)
            ax.marker(
                clock.s(ap.revocation_ns),
                float(u[k]),
                title=f"revocation at {clock.both(ap.revocation_ns)}",
                text="revocation",
            )
    cap = Markup(
        "Ego speed from odometry (solid black), the lead vehicle's speed where tracked (pink dash-dot), truth (purple). Grey bands: authority revoked by the recomputed gate."
    )
    return _Figure("fig-speed", "Speed", cap, Markup(ax.render()))


def _fig_residuals(result: AuditResult) -> _Figure:
    cfg = result.config
    clock = _Clock(result.start_ns)
    tl = result.timeline
    n = len(tl)
    t = clock.arr(tl.t_ns)
    pos, sem, inter = (_col(tl, c, n) for c in ("r_bar_pos_m", "r_bar_sem_m", "r_bar_int_m"))
    thr = cfg.sigma_r_m * math.log(1 / cfg.tau_safe)
    total = np.nan_to_num(pos) + np.nan_to_num(sem) + np.nan_to_num(inter)
    r_raw = _col(tl, "r_m", n)
    hi_raw = float(np.nanpercentile(r_raw, 99.5)) if np.isfinite(r_raw).any() else 0.0
    _, hi = svg.finite_range(
        total,
        include=[0.0, thr * 1.15, min(hi_raw, 3 * max(float(np.nanmax(total)) if n else thr, thr))],
        pad=0.04,
    )
    ax = _time_axes(
        result,
        title="Residual r̄ by component (stacked)",
        y_label="r̄ [m]",
        y_domain=(0.0, hi),
        svg_id="fig-residuals",
    )
    ax.pattern("pos", "#1f78b4", "solid")
    ax.pattern("sem", "#e08214", "hatch")
    ax.pattern("int", "#33a02c", "dots")
    _decorate_time(ax, result)
    ax.line(
        *svg.break_gaps(t, r_raw, 1.0), Style("#555555", 0.9, "", 0.6), label="r (raw, unsmoothed)"
    )
    ax.stacked_area(
        t,
        [pos, sem, inter],
        fills=["#1f78b4", "#e08214", "#33a02c"],
        labels=["positional r̄_pos", "semantic r̄_sem", "interaction r̄_int"],
        patterns=["pos", "sem", "int"],
    )
    ax.hline(thr, S_TAU_SAFE, label="τ = τ_safe level", text=f"σ_r·ln(1/τ_safe) = {thr:.1f} m")
    cap = Markup(
        "The EMA-smoothed residual r̄ split into its shares (they add up to r̄ because the EMA is "
        "linear): positional (blue, solid), semantic (orange, hatched), interaction (green, dotted). "
        "Above the red dashed line r̄ = σ_r·ln(1/τ_safe) trust is below τ_safe. The thin grey line is "
        "the raw residual r."
    )
    return _Figure("fig-residuals", "Residual components", cap, Markup(ax.render()))


def _fig_trust(result: AuditResult, rows: Sequence[_FindingRow]) -> _Figure:
    cfg = result.config
    clock = _Clock(result.start_ns)
    tl = result.timeline
    n = len(tl)
    t = clock.arr(tl.t_ns)
    tau = _col(tl, "tau", n)
    tau_adm = _col(tl, "tau_adm", n)
    skip = ("data_quality", "configuration")
    strip_rows = _strip_rows_needed(result, None, skip)
    ax = _time_axes(
        result,
        title="Trust τ, thresholds and authority",
        y_label="τ",
        y_domain=(0.0, 1.05),
        svg_id="fig-trust",
        height=320,
        extra_top=15 * strip_rows,
    )
    ax.pattern("recfb", "#000000", "hatch")
    _decorate_time(ax, result)
    rec = _col(tl, "authority_recorded", n)
    px_s = 1.0 / max(ax.px_per_x(), 1e-9)
    ax.vbands(
        svg.mask_runs(t, rec == AUTH_FALLBACK, px_s),
        pattern="recfb",
        fill="#000000",
        opacity=1.0,
        y_range=(0.0, 0.05),
        label="recorded fallback",
    )
    ax.vbands(
        svg.mask_runs(t, rec == AUTH_MANUAL, px_s),
        fill="#6a3d9a",
        opacity=0.8,
        y_range=(0.0, 0.05),
        label="recorded manual",
    )
    ax.line(*svg.break_gaps(t, np.clip(tau_adm, 0, 1.2), 1.0), S_TAU_ADM, label="τ_adm (Theorem 1)")
    ax.hline(cfg.tau_safe, S_TAU_SAFE, label="τ_safe", text=f"τ_safe = {cfg.tau_safe:g}")
    ax.line(*svg.break_gaps(t, tau, 1.0), S_TAU, label="trust τ")
    for ap in result.approaches:
        if ap.revocation_ns is not None:
            k = _tick_at(tl, ap.revocation_ns)
            ax.marker(
                clock.s(ap.revocation_ns),
                float(tau[k]),
                title=f"recomputed revocation, approach {ap.index + 1}: {clock.both(ap.revocation_ns)}",
                text=f"revocation {clock.label(ap.revocation_ns)}",
                elem_id=f"trust-rev-{ap.index + 1}",
            )
        if ap.recorded_revocation_ns is not None:
            k = _tick_at(tl, ap.recorded_revocation_ns)
            ax.marker(
                clock.s(ap.recorded_revocation_ns),
                float(tau[k]),
                shape="square",
                size=5,
                fill="#555555",
                title=f"recorded revocation: {clock.both(ap.recorded_revocation_ns)}",
            )
    _finding_strips(ax, result, rows, "fig-trust", None, skip)
    ax.legend.append(LegendItem("finding F#", "band", fill=SEVERITY_COLORS["critical"]))
    cap = Markup(
        "Trust τ (solid black) with τ_safe (red dashes) and Theorem 1's τ_adm (blue dots, shown up "
        "to 1.2; above τ = 1 no trust level is enough). Grey bands: the recomputed gate has revoked "
        "authority; hatched strip at the bottom: the vehicle's recorded fallback. Coloured strips on "
        "top: findings (F#, colour by severity; click one to jump to its row, click a row's link to "
        "highlight it here)."
    )
    return _Figure("fig-trust", "Trust", cap, Markup(ax.render()))


def _fig_admissibility(result: AuditResult, ap: ApproachResult) -> _Figure | None:
    cfg = result.config
    tl = result.timeline
    n = len(tl)
    if ap.stop_bar is None:
        return None
    sl = slice(ap.tick_start, ap.tick_stop)
    d = _col(tl, "dist_to_go_m", n)[sl]
    u = _col(tl, "u_mps", n)[sl]
    tau = _col(tl, "tau", n)[sl]
    ok = np.isfinite(d) & np.isfinite(u)
    if not ok.any():
        return None
    clock = _Clock(result.start_ns)
    d_max = float(np.nanmax(d[ok]))
    d_min = min(float(np.nanmin(d[ok])), -10.0)
    d_min = max(d_min, -0.35 * max(d_max, 10.0))
    dtg_all = _col(tl, "dist_to_go_m", n)
    for ns in (ap.revocation_ns, ap.recorded_revocation_ns):
        if ns is not None and math.isfinite(dtg_all[_tick_at(tl, ns)]):
            d_min = min(d_min, float(dtg_all[_tick_at(tl, ns)]) - 5.0)
    u_max = max(float(np.nanmax(u[ok])) * 1.15, 2.0)
    a_dec, t_r = cfg.a_dec_mps2, cfg.t_r_s
    ax = Axes(
        x_domain=(max(d_max, 10.0) * 1.02, d_min),
        y_domain=(0.0, u_max),
        title=f"Admissibility geometry, approach {ap.index + 1}",
        x_label="distance to go to the stop bar, D_stop − ŝ [m]  (the vehicle moves to the right)",
        y_label="u [m/s]",
        svg_id=f"fig-adm-{ap.index + 1}",
        height=340,
    )
    dd = np.linspace(0.0, max(d_max, 10.0) * 1.02, 200)
    u_env = a_dec * (-t_r + np.sqrt(t_r**2 + 2 * dd / a_dec))
    ax.polygon(
        np.concatenate([dd, dd[::-1]]),
        np.concatenate([u_env, np.zeros_like(dd)]),
        fill="#4dac26",
        opacity=0.22,
        label="fallback stops before the bar",
    )
    ax.line(
        dd,
        u_env,
        Style("#1b7837", 2.0, "6 2 2 2"),
        label="envelope d_stop(u) = u·t_r + u²/(2·a_dec)",
    )
    ax.vline(0.0, S_STOPBAR, text="stop bar")
    bins = [0.0, 0.3, cfg.tau_safe, 0.6, 0.8, 1.0001]
    colors = svg.TRUST_PALETTE
    ax.colored_line(d[ok], u[ok], tau[ok], bins, colors, width=3.0)
    for i, c in enumerate(colors):
        lo, hi = bins[i], min(bins[i + 1], 1.0)
        ax.legend.append(LegendItem(f"τ {lo:.2f}–{hi:.2f}", "line", Style(c, 4.0)))
    rev, rec_rev = ap.revocation_ns, ap.recorded_revocation_ns
    close = rev is not None and rec_rev is not None and abs(rev - rec_rev) <= 1e9
    marks: list[tuple[int | None, str, str, bool]] = [
        (rec_rev, "recorded revocation", "square", not close),
        (rev, "revocation", "diamond", True),
    ]
    for ns, label, shape, with_text in marks:
        if ns is None:
            continue
        k = _tick_at(tl, ns)
        text = f"{label} {clock.label(ns)}"
        if close and shape == "diamond" and rec_rev is not None:
            text += f" (recorded {clock.label(rec_rev)})"
        ax.marker(
            float(_col(tl, "dist_to_go_m", n)[k]),
            float(_col(tl, "u_mps", n)[k]),
            shape=shape,
            size=6 if shape == "diamond" else 5,
            fill="#000000" if shape == "diamond" else "#555555",
            title=f"{label} at {clock.both(ns)}",
            text=text if with_text else "",
        )
    cap = Markup(
        "The paper's Fig. 2 for this approach: speed against the distance still to go to the stop bar "
        "(by the belief ŝ). Green: states from which the fallback (t_r = {} s, then {} m/s²) stops "
        "before the bar, bounded by the stopping-distance envelope. The trajectory is coloured by trust τ "
        "(dark = low, light = high)."
    ).format(f"{t_r:g}", f"{cfg.a_fallback_mps2:g}")
    return _Figure(
        f"fig-adm-{ap.index + 1}",
        f"Admissibility, approach {ap.index + 1}",
        cap,
        Markup(ax.render()),
    )


def _has_truth(result: AuditResult) -> bool:
    e = result.timeline.get("error_m")
    return e is not None and bool(np.isfinite(np.asarray(e, dtype=np.float64)).any())


def integrity_counts(
    error_m: npt.ArrayLike, bound_m: npt.ArrayLike, alert_limit_m: float
) -> dict[str, int]:
    """Stanford-diagram region counts: nominal (PE ≤ PL < AL), misleading (PL < PE ≤ AL),
    hazardously misleading (PL < AL < PE), unavailable (PL ≥ AL)."""
    pe = np.asarray(error_m, dtype=np.float64)
    pl = np.asarray(bound_m, dtype=np.float64)
    ok = np.isfinite(pe) & ~np.isnan(pl)
    pe, pl = pe[ok], pl[ok]
    al = alert_limit_m
    unavailable = pl >= al
    avail = ~unavailable
    return {
        "nominal": int(np.count_nonzero(avail & (pe <= pl))),
        "misleading": int(np.count_nonzero(avail & (pe > pl) & (pe <= al))),
        "hazardously misleading": int(np.count_nonzero(avail & (pe > al))),
        "unavailable": int(np.count_nonzero(unavailable)),
    }


def _fig_integrity(result: AuditResult) -> _Figure | None:
    if not _has_truth(result):
        return None
    cfg = result.config
    tl = result.timeline
    n = len(tl)
    pe = _col(tl, "error_m", n)
    pl = _col(tl, "bound_m", n)
    al = cfg.sigma_r_m * math.log(1 / cfg.tau_safe)
    counts = integrity_counts(pe, pl, al)
    ok = np.isfinite(pe) & ~np.isnan(pl)
    pe_o, pl_o = pe[ok], np.minimum(pl[ok], 1e9)
    top = (
        max(float(np.percentile(pe_o, 99.9)), float(np.percentile(pl_o, 99.9))) if len(pe_o) else al
    )
    m = float(np.clip(top, 1.6 * al, 6 * al)) * 1.05
    ax = Axes(
        x_domain=(0.0, m),
        y_domain=(0.0, m),
        title="Integrity diagram (Stanford style)",
        x_label="position error |truth − ŝ| [m]",
        y_label="trust bound σ_r·ln(1/τ) [m]",
        svg_id="fig-integrity",
        width=640,
        height=520,
        margin=(44, 20, 52, 70),
        grid=False,
    )
    nb = 70
    hx = np.clip(pe_o, 0, m * 0.99999)
    hy = np.clip(pl_o, 0, m * 0.99999)
    hist, xe, ye = np.histogram2d(hx, hy, bins=nb, range=[[0, m], [0, m]])
    cells = []
    nz = np.argwhere(hist > 0)
    if len(nz):
        lv = np.log10(hist[hist > 0])
        lmax = max(float(lv.max()), 1e-9)
        grey = (np.log10(hist[nz[:, 0], nz[:, 1]]) / lmax) if lmax > 0 else np.ones(len(nz))
        pal = ("#9ecae1", "#6baed6", "#3182bd", "#08519c", "#08306b")
        which = np.minimum((grey * len(pal)).astype(int), len(pal) - 1)
        for (i, j), w in zip(nz.tolist(), which.tolist(), strict=True):
            cells.append((float(xe[i]), float(ye[j]), float(xe[i + 1]), float(ye[j + 1]), pal[w]))
    # regions
    ax.polygon(
        np.array([0.0, al, 0.0]),
        np.array([0.0, al, al]),
        fill="#a6dba0",
        opacity=0.30,
        label="nominal",
    )
    ax.polygon(
        np.array([0.0, al, al]),
        np.array([0.0, al, 0.0]),
        fill="#fdb863",
        opacity=0.35,
        label="misleading",
    )
    ax.polygon(
        np.array([al, m, m, al]),
        np.array([0.0, 0.0, al, al]),
        fill="#d7191c",
        opacity=0.30,
        label="hazardously misleading",
    )
    ax.polygon(
        np.array([0.0, m, m, 0.0]),
        np.array([al, al, m, m]),
        fill="#bababa",
        opacity=0.35,
        label="unavailable (PL ≥ AL)",
    )
    ax.rects(cells, title="ticks per cell (darker: more, log scale)")
    ax.line(np.array([0.0, m]), np.array([0.0, m]), Style("#000000", 1.2, "4 3"), label="PL = PE")
    ax.hline(al, S_TAU_SAFE, text=f"AL = σ_r·ln(1/τ_safe) = {al:.1f} m")
    ax.vline(al, S_TAU_SAFE)
    labels = (
        ("nominal", 0.05 * al, 0.85 * al, "start"),
        ("misleading", 0.95 * al, 0.08 * al, "end"),
        ("hazardously misleading", (al + m) / 2, 0.5 * al, "middle"),
        ("unavailable", m / 2, (al + m) / 2, "middle"),
    )
    for name, x, y, anchor in labels:
        ax.text(x, y, f"{name}: {counts[name]}", anchor=anchor)
    total = sum(counts.values())
    cap = Markup(
        "Each tick with truth, placed by its true position error (PE, x) against the trust-implied "
        "bound (PL, y); cells darker where ticks are many. The alert limit AL = σ_r·ln(1/τ_safe) "
        "= {} m is the bound at τ = τ_safe. Counts over {} ticks: nominal {}, misleading {}, "
        "hazardously misleading {}, unavailable {}."
    ).format(
        f"{al:.1f}",
        total,
        counts["nominal"],
        counts["misleading"],
        counts["hazardously misleading"],
        counts["unavailable"],
    )
    return _Figure("fig-integrity", "Integrity diagram", cap, Markup(ax.render()))


def _age_ok(
    tick_ns: npt.NDArray[np.int64], sample_ns: npt.NDArray[np.int64], max_age_s: float
) -> npt.NDArray[np.bool_]:
    i = np.searchsorted(sample_ns, tick_ns, side="right") - 1
    last = sample_ns[np.maximum(i, 0)]
    return (i >= 0) & ((tick_ns - last) <= round(max_age_s * 1e9))


def _fig_availability(result: AuditResult, rows: Sequence[_FindingRow]) -> _Figure:
    cfg = result.config
    clock = _Clock(result.start_ns)
    tl = result.timeline
    n = len(tl)
    t = clock.arr(tl.t_ns)
    log = result.log
    lanes: list[tuple[str, list[tuple[npt.NDArray[np.bool_], str, str, str]]]] = []
    dark = "#3a3a3a"
    for name, col in (("GNSS", "delta_gnss_m"), ("LiDAR", "delta_lidar_m")):
        lanes.append((name, [(np.isfinite(_col(tl, col, n)), dark, "", "available")]))
    spat = log.get("spat")
    if spat is not None:
        lanes.append(
            ("SPaT", [(_age_ok(tl.t_ns, spat.t_ns, cfg.stale_after_s), dark, "", "available")])
        )
    else:
        lanes.append(("SPaT", []))
    lead = log.get("lead")
    if lead is not None:
        lanes.append(
            ("lead", [(_age_ok(tl.t_ns, lead.t_ns, cfg.max_age_lead_s), dark, "", "available")])
        )
    pr = log.get("priority")
    if pr is not None:
        ip = np.searchsorted(pr.t_ns, tl.t_ns, side="right") - 1
        act = np.asarray(pr["active"], dtype=bool)[np.maximum(ip, 0)] & (ip >= 0)
        lanes.append(("priority", [(act, "#6a3d9a", "", "request active")]))
    rec = _col(tl, "authority_recorded", n)
    if log.has("control"):
        lanes.append(
            (
                "control (recorded)",
                [
                    (rec == AUTH_ECO, "#1b7837", "", "eco"),
                    (rec == AUTH_FALLBACK, "#000000", "hatch", "fallback"),
                    (rec == AUTH_MANUAL, "#6a3d9a", "dots", "manual"),
                ],
            )
        )
    else:
        lanes.append(("control (recorded)", []))
    auth = _col(tl, "authority", n)
    lanes.append(
        (
            "ERL gate (recomputed)",
            [
                (auth == AUTH_ECO, "#1b7837", "", "eco"),
                (auth == AUTH_FALLBACK, "#000000", "hatch", "fallback"),
            ],
        )
    )
    nl = len(lanes)
    strip_rows = _strip_rows_needed(result, ("data_quality",))
    lane_h = 34
    t_end = max(float(t[-1]) if n else 1.0, clock.s(log.end_ns))
    ax = Axes(
        x_domain=(0.0, max(t_end, 1e-3)),
        y_domain=(nl, 0.0),
        title="Sensor availability and authority lanes",
        x_label=f"time since the log start [s] (t = 0 at {_utc(result.start_ns)})",
        svg_id="fig-availability",
        height=44 + 52 + lane_h * nl + 15 * strip_rows,
        margin=(44 + 15 * strip_rows, 20, 52, 170),
        y_ticks=[i + 0.5 for i in range(nl)],
        y_tick_labels=[name for name, _ in lanes],
        grid=False,
    )
    ax.pattern("hatch", "#000000", "hatch")
    ax.pattern("dots", "#6a3d9a", "dots")
    px_s = 1.0 / max(ax.px_per_x(), 1e-9)
    seen: set[str] = set()
    for i, (_name, parts) in enumerate(lanes):
        if not parts:
            ax.text(0.0, i + 0.62, "  channel absent", data=True)
            continue
        if not any(bool(np.any(mask)) for mask, _, _, _ in parts):
            ax.text(0.0, i + 0.62, "  never " + parts[0][3], data=True)
        for mask, color, pat, label in parts:
            runs = svg.mask_runs(t, mask, px_s)
            lab = label if label not in seen and runs else ""
            if runs:
                seen.add(label)
            ax.vbands(
                runs,
                fill=color,
                opacity=0.85 if not pat else 1.0,
                y_range=(i + 0.18, i + 0.82),
                pattern=pat,
                label=lab,
            )
    for i in range(1, nl):
        ax.raw(
            f'<path d="M{ax.left:.1f} {float(ax.sy(i)):.1f}H{ax.right:.1f}" stroke="#cccccc" stroke-width="1"/>'
        )
    _finding_strips(ax, result, rows, "fig-availability", ("data_quality",))
    cap = Markup(
        "Where each input was usable at the audit ticks: GNSS and LiDAR where their latest valid sample "
        "was fresh enough to give an innovation; SPaT where its latest message was at most {} s old; "
        "the lead while tracked; the recorded control mode and the recomputed ERL authority (solid: eco, "
        "hatched: fallback). Strips on top: data-quality findings."
    ).format(f"{cfg.stale_after_s:g}")
    return _Figure("fig-availability", "Availability", cap, Markup(ax.render()))


# --------------------------------------------------------------------------- manifest


def _flat(prefix: str, v: object, out: list[tuple[str, str]], depth: int = 0) -> None:
    if isinstance(v, Mapping) and depth < 4:
        if not v:
            out.append((prefix, "—"))
        for k, sub in v.items():
            _flat(f"{prefix}.{k}" if prefix else str(k), sub, out, depth + 1)
    elif (
        isinstance(v, list | tuple) and len(v) <= 12 and all(not isinstance(x, Mapping) for x in v)
    ):
        out.append((prefix, ", ".join(_fmtv(x) for x in v)))
    else:
        out.append((prefix, _fmtv(v) if not isinstance(v, str) else v))


def _manifest_rows(
    result: AuditResult,
) -> tuple[list[tuple[str, str]], list[tuple[str, str]], list[tuple[str, str]]]:
    man = dict(result.manifest)
    cfg_rows = [(k, _fmtv(v)) for k, v in result.config.to_dict().items()]
    cmap = man.pop("channel_map", None)
    if not isinstance(cmap, Mapping):
        cmap = result.log.meta.channel_map
    chan_rows = [(str(k), str(v)) for k, v in cmap.items()]
    man.pop("config", None)
    rows: list[tuple[str, str]] = []
    _flat("", man, rows)
    return rows, cfg_rows, chan_rows


# --------------------------------------------------------------------------- rendering


@lru_cache(maxsize=1)
def _env() -> jinja2.Environment:
    loader = jinja2.FileSystemLoader(str(Path(__file__).parent / "templates"))
    return jinja2.Environment(
        loader=loader,
        autoescape=True,
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
    )


def _figures(result: AuditResult, rows: Sequence[_FindingRow]) -> list[_Figure]:
    figs: list[_Figure | None] = [
        _fig_positions(result),
        _fig_speed(result),
        _fig_residuals(result),
        _fig_trust(result, rows),
    ]
    figs.extend(_fig_admissibility(result, ap) for ap in result.approaches)
    figs.append(_fig_integrity(result))
    figs.append(_fig_availability(result, rows))
    return [f for f in figs if f is not None]


def render_report(result: AuditResult) -> str:
    """The HTML audit and incident report of one audited log, as one self-contained page."""
    meta = result.log.meta
    clock = _Clock(result.start_ns)
    rows = _finding_rows(result)
    empty = len(result.timeline) == 0
    figures = [] if empty else _figures(result, rows)
    fid = {i: r.id for i, r in enumerate(rows)}
    narratives = [_narrative(result, ap, fid) for ap in result.approaches] if not empty else []
    sev_counts = {s: 0 for s in ("critical", "major", "minor", "info")}
    for f in result.findings:
        sev_counts[f.severity] = sev_counts.get(f.severity, 0) + 1
    dq_rows = [r for r, f in zip(rows, result.findings, strict=True) if f.kind == "data_quality"]
    quality = [
        (
            q.channel,
            q.kind,
            str(q.count),
            q.severity,
            q.detail,
            "" if q.t_start_ns is None else f"{clock.s(q.t_start_ns):.1f}",
            "" if q.t_end_ns is None else f"{clock.s(q.t_end_ns):.1f}",
        )
        for q in result.log.quality
    ]
    man_rows, cfg_rows, chan_rows = _manifest_rows(result)
    duration = (result.log.end_ns - result.log.start_ns) / 1e9
    facts = [
        ("log id", meta.log_id),
        ("vehicle", meta.vehicle_id or "—"),
        ("scenario / variant", " / ".join(x for x in (meta.scenario, meta.variant) if x) or "—"),
        ("source", meta.source_path or "—"),
        ("input sha256", meta.source_sha256 or "—"),
        ("log start", _utc(result.log.start_ns)),
        (
            "duration",
            f"{duration:.1f} s ({len(result.timeline)} audit ticks of {result.config.dt_s:g} s)",
        ),
        ("position frame", "1-D along-track" if result.log.frame == "1d" else "2-D local ENU"),
        ("channels", ", ".join(f"{k} ({len(v)})" for k, v in result.log.channels.items())),
    ]
    worst = [f for f in result.findings if SEVERITY_RANK[f.severity] >= SEVERITY_RANK["major"]]
    worst.sort(key=lambda f: (-SEVERITY_RANK[f.severity], f.t_start_ns))
    verdict_line = {
        "PASS": "No major or critical finding.",
        "REVIEW": "At least one major finding needs review.",
        "FAIL": "At least one critical finding.",
    }[result.verdict]
    notes = list(result.notes)
    if not result.semantic_available and not any("semantic" in x.lower() for x in notes):
        notes.append("The log has no SPaT channel: semantic monitoring was unavailable (s = 0).")
    html = (
        _env()
        .get_template("report.html.j2")
        .render(
            csp=CSP,
            script=Markup(_SORT_JS),
            title=f"erl-audit report — {meta.log_id}",
            meta=meta,
            verdict=result.verdict,
            verdict_line=verdict_line,
            sev_counts=sev_counts,
            headline=[(f.severity, f.sentence) for f in worst[:3]],
            facts=facts,
            narratives=narratives,
            findings=rows,
            figures=figures,
            dq_rows=dq_rows,
            quality=quality,
            semantic_available=result.semantic_available,
            notes=notes,
            manifest=man_rows,
            config_rows=cfg_rows,
            channel_rows=chan_rows,
            empty=empty,
            generated=str(result.manifest.get("generated_at", "")),
            severity_colors=SEVERITY_COLORS,
        )
    )
    return html


def write_report(result: AuditResult, path: str | Path) -> Path:
    """Write :func:`render_report` to ``path`` (parent folders created); returns the path."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(render_report(result), encoding="utf-8")
    return p
