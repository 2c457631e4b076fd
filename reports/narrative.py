"""The report's narrative, metric and event tables and findings rows, as markup.

Every sentence is :mod:`erl_audit.wording`'s (the same words the findings, the Rerun events
and the fleet index use); every number goes through its formatter. This module only lays
them out: the sentences of an approach as one paragraph with their lead-in words in bold,
the tables' cells, the findings rows. Nothing is recomputed and nothing is read from the
log: everything comes from the audit result as it loads back from its artifacts.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from markupsafe import Markup, escape

from erl_audit import wording as wd
from erl_audit.result import ApproachResult, AuditResult, DriveMetrics, Finding
from reports.format import _Clock, _f, _signed

#: the lead-in words of a narrative sentence, set in bold
_LEADS: tuple[str, ...] = ("What happened:", "Why:", "What the vehicle did:", "Instead,")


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


def _sentence(text: str) -> Markup:
    lead = next((w for w in _LEADS if text.startswith(w)), "")
    return Markup("<strong>{}</strong>{}").format(lead, text[len(lead) :]) if lead else escape(text)


def _narrative(result: AuditResult, ap: ApproachResult) -> _Narrative:
    cfg = result.config
    sentences = wd.approach_narrative(
        ap,
        result.findings,
        cfg.tau_safe,
        cfg.g_min_m,
        cfg.revocation_tolerance_s,
        cfg.t_r_s,
        cfg.a_fallback_mps2,
        result.start_ns,
    )
    para = Markup(" ").join(_sentence(s) for s in sentences)
    badges: list[tuple[str, str]] = [(ap.outcome, wd.OUTCOME_WORDS.get(ap.outcome, ap.outcome))]
    return _Narrative(
        f"approach-{ap.number}",
        wd.approach_heading(ap),
        para,
        _metric_rows(ap, cfg.g_min_m),
        _time_rows(result, ap),
        badges,
    )


def _time_rows(result: AuditResult, ap: ApproachResult) -> list[tuple[str, str, str]]:
    """The approach's key times (label, s from the log start, UTC), in time order."""
    rec, cf, rev_ns = ap.recorded, ap.counterfactual, ap.revocation_ns
    events: list[tuple[str, int]] = [("approach start", ap.t_start_ns)]
    if ap.trigger_ns is not None:
        label = (
            "Table I trigger (τ < τ_safe before the bar)"
            if ap.stop_bar is not None
            else "trust first below τ_safe"
        )
        events.append((label, ap.trigger_ns))
    if rev_ns is not None and rev_ns != ap.trigger_ns:
        events.append(("recomputed revocation", rev_ns))
    if ap.recorded_revocation_ns is not None:
        events.append(("recorded revocation", ap.recorded_revocation_ns))
    if rev_ns is not None:
        brake = rev_ns + round(result.config.t_r_s * wd.NS)
        events.append(("gated vehicle brakes (revocation + t_r)", brake))
    if cf is not None and cf.rest_ns is not None:
        events.append(("gated vehicle at rest", cf.rest_ns))
    if rec.rest_ns is not None:
        label = "recorded vehicle at rest" if rec.stopped else "recorded vehicle, end of approach"
        events.append((label, rec.rest_ns))
    events.append(("approach end", ap.t_end_ns))
    events.sort(key=lambda e: e[1])
    clock = _Clock(result.start_ns)
    return [(label, clock.label(t), wd.fmt_utc(t, short=True)) for label, t in events]


def _metric_rows(ap: ApproachResult, g_min: float) -> list[tuple[str, str, str]]:
    rec, cf = ap.recorded, ap.counterfactual

    def gap(m: DriveMetrics) -> str:
        below = m.min_gap_m is not None and m.min_gap_m < g_min
        return _f(m.min_gap_m, 1, "m") + (" (below g_min)" if below else "")

    cols: list[tuple[str, Callable[[DriveMetrics], str]]] = [
        ("clearance to the stop bar (+: halted before it)", lambda m: _signed(m.clearance_m)),
        ("rest / end position s", lambda m: _f(m.rest_s_m, 1, "m")),
        ("came to rest", lambda m: "yes" if m.stopped else "no"),
        ("traction energy", lambda m: _f(m.energy_traction_kj, 1, "kJ")),
        ("battery energy (drive/regen efficiencies)", lambda m: _f(m.energy_battery_kj, 1, "kJ")),
        ("ran the red", lambda m: "YES" if m.ran_red else "no"),
    ]
    if rec.min_gap_m is not None or (cf is not None and cf.min_gap_m is not None):
        cols.append(("minimum lead gap", gap))
    return [(label, fn(rec), fn(cf) if cf is not None else "—") for label, fn in cols]


def _finding_target(f: Finding) -> tuple[str, str]:
    if f.kind == "data_quality":
        return "fig-availability", "lanes"
    if f.kind == "configuration":
        return "config", "config"
    return "fig-trust", "trust"


def _finding_rows(result: AuditResult) -> list[_FindingRow]:
    clock = _Clock(result.start_ns)
    rows = []
    for i, f in enumerate(result.findings):
        target, label = _finding_target(f)
        a, b = clock.s(f.t_start_ns), clock.s(f.t_end_ns)
        rows.append(
            _FindingRow(
                id=f"finding-{i + 1}",
                n=i + 1,
                kind=f.kind,
                severity=f.severity,
                approach="log" if f.approach < 0 else str(f.approach + 1),
                t0=wd.fmt_num(a, 1, [b]),
                t1=wd.fmt_num(b, 1, [a]),
                t0_v=a,
                utc=f"{wd.fmt_utc(f.t_start_ns)} – {wd.fmt_utc(f.t_end_ns, short=True)}",
                sentence=f.sentence,
                evidence=wd.evidence_words(f),
                target=f"{target}-f{i + 1}" if target.startswith("fig-") else target,
                target_label=label,
            )
        )
    return rows
