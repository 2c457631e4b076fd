"""Findings (DESIGN §5): what the audit flags, with severity, interval, evidence,
attribution and one plain-English sentence; and the verdict."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from erl_audit import monitor as m
from erl_audit import wording as wd
from erl_audit.config import AuditConfig
from erl_audit.model import DriveLog
from erl_audit.result import (
    AUTH_ECO,
    AUTH_FALLBACK,
    AUTH_MANUAL,
    AUTH_UNKNOWN,
    COMPONENTS,
    CONSTRAINT_LEAD,
    CONSTRAINT_NONE,
    INTEGRITY_CLASSES,
    SEVERITY_RANK,
    ApproachResult,
    Attribution,
    AttributionSource,
    Component,
    Finding,
    FindingKind,
    IntegrityClass,
    Severity,
    Verdict,
    crossed_on_stop_phase,
)
from erl_audit.timeline import Computed

NS = m.NS
BoolA = npt.NDArray[np.bool_]
F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]

#: how far back the attribution looks for what changed before an onset
ATTRIBUTION_WINDOW_S = 3.0
#: a position error must exceed the trust bound by this much to count (no float noise)
BOUND_TOLERANCE_M = 0.01

_REQUIRED_KINDS: tuple[FindingKind, ...] = ("revocation_required", "missed_revocation")
#: the one severity table (DESIGN §5): (kind, condition, severity, when), printed in the README
SEVERITY_TABLE: tuple[tuple[FindingKind, str, Severity, str], ...] = (
    *(
        row
        for kind in _REQUIRED_KINDS
        for row in (
            (
                kind,
                "broke",
                "critical",
                "the recorded drive then ran the red or closed below g_min",
            ),
            (
                kind,
                "mattered",
                "major",
                "otherwise, revoked before the stop bar, under an active constraint, or in a log "
                "without a stop bar",
            ),
            (kind, "after_bar", "minor", "otherwise (after the stop bar, no active constraint)"),
        )
    ),
    (
        "late_revocation",
        "broke",
        "critical",
        "the recorded drive ran the red or closed below g_min after the trigger",
    ),
    ("late_revocation", "other", "major", "otherwise"),
    ("confirmed_revocation", "always", "info", "always"),
    ("spurious_revocation", "always", "minor", "always"),
    ("inadmissible_authority", "always", "major", "always (margin < 0 included)"),
    ("point_of_no_return", "always", "major", "always"),
    (
        "bound_violation",
        "hazardously_misleading",
        "major",
        "hazardously misleading: bound < alert limit < error",
    ),
    ("bound_violation", "misleading", "minor", "misleading: bound < error ≤ alert limit"),
    (
        "bound_violation",
        "misleading_while_unavailable",
        "minor",
        "misleading while unavailable: alert limit ≤ bound < error",
    ),
    ("recorded_hazard", "eco", "critical", "eco authority was held"),
    ("recorded_hazard", "not_eco", "major", "under fallback or manual"),
    ("data_quality", "lost", "major", "data lost (the reader rates it major: a damaged file)"),
    ("data_quality", "other", "minor", "gaps, invalid fixes, a stopped stream, anything else"),
    ("data_quality", "note", "info", "the reader rates it info"),
    ("configuration", "always", "minor", "κ < ln(1/τ_safe): a blackout never revokes"),
)
_SEVERITY: dict[tuple[FindingKind, str], Severity] = {(k, c): s for k, c, s, _ in SEVERITY_TABLE}


def severity(kind: FindingKind, condition: str = "always") -> Severity:
    """The severity of a finding of ``kind`` under ``condition`` (:data:`SEVERITY_TABLE`)."""
    return _SEVERITY[(kind, condition)]


def severity_table_markdown() -> str:
    """:data:`SEVERITY_TABLE` as the Markdown table the README prints."""
    rows = ["| kind | condition | severity |", "|---|---|---|"]
    rows += [f"| `{k}` | {words} | {sev} |" for k, _, sev, words in SEVERITY_TABLE]
    return "\n".join(rows) + "\n"


def intervals(
    flag: BoolA, t: I64, dt_ns: int, end_ns: int, merge_gap_ns: int = 0
) -> list[tuple[int, int, int, int]]:
    """Runs of set flags as (i_start, i_stop, t_start_ns, t_end_ns), half-open, with runs
    closer than ``merge_gap_ns`` merged; a run ends one period ``dt_ns`` after its last
    flagged sample, never after ``end_ns`` (the log's end: a finding never runs past it)."""
    if not flag.any():
        return []
    f = np.concatenate([[False], flag, [False]])
    d = np.diff(f.astype(np.int8))
    starts = np.nonzero(d == 1)[0]
    stops = np.nonzero(d == -1)[0]
    runs: list[list[int]] = []
    for a, b in zip(starts.tolist(), stops.tolist(), strict=True):
        if runs and int(t[a]) - (int(t[runs[-1][1] - 1]) + dt_ns) <= merge_gap_ns:
            runs[-1][1] = b
        else:
            runs.append([a, b])
    return [(a, b, int(t[a]), max(int(t[a]), min(int(t[b - 1]) + dt_ns, end_ns))) for a, b in runs]


def attribute(
    tl: Mapping[str, npt.NDArray[np.generic]], i: int, config: AuditConfig
) -> Attribution:
    """Which component drove τ down at tick i: the one whose share of r̄ rose most over the
    preceding window; its source is the sensor or indicator behind it."""
    comps: dict[Component, F64] = {
        "positional": np.asarray(tl["r_bar_pos_m"], dtype=np.float64),
        "semantic": np.asarray(tl["r_bar_sem_m"], dtype=np.float64),
        "interaction": np.asarray(tl["r_bar_int_m"], dtype=np.float64),
    }
    j = max(0, i - round(ATTRIBUTION_WINDOW_S / config.dt_s))
    r_bar = np.asarray(tl["r_bar_m"], dtype=np.float64)
    total = float(r_bar[i]) or 1.0
    total_before = float(r_bar[j]) or 1.0
    shares: dict[str, float] = {k: float(v[i]) / total for k, v in comps.items()}
    shares_before: dict[str, float] = {k: float(v[j]) / total_before for k, v in comps.items()}
    rise = {k: float(v[i] - v[j]) for k, v in comps.items()}
    component: Component = max(COMPONENTS, key=lambda k: (rise[k], shares[k]))

    def val(name: str) -> float:
        return float(np.asarray(tl[name], dtype=np.float64)[i])

    values = {
        "tau": val("tau"),
        "r_bar_m": val("r_bar_m"),
        "delta_gnss_m": val("delta_gnss_m"),
        "delta_lidar_m": val("delta_lidar_m"),
        "r_pos_m": val("r_pos_m"),
        "s_timing": val("s_timing"),
        "s_stale": val("s_stale"),
        "s_contra": val("s_contra"),
        "rho_lead": val("rho_lead"),
        "rho_priority": val("rho_priority"),
    }
    source: AttributionSource
    if component == "positional":
        dg, dl = values["delta_gnss_m"], values["delta_lidar_m"]
        if not np.isfinite(dg) and not np.isfinite(dl):
            source = "blackout"
        else:
            source = "gnss" if np.nan_to_num(dg, nan=-1) >= np.nan_to_num(dl, nan=-1) else "lidar"
    elif component == "semantic":
        sub: dict[AttributionSource, float] = {
            "timing_mismatch": values["s_timing"],
            "staleness": values["s_stale"],
            "phase_contradiction": values["s_contra"],
        }
        source = max(sub, key=sub.__getitem__)
    else:
        source = "lead" if values["rho_lead"] >= values["rho_priority"] else "priority"
    return Attribution(
        component,
        source,
        shares,
        values,
        shares_before=shares_before,
        parts_before_m={k: float(v[j]) for k, v in comps.items()},
        parts_m={k: float(v[i]) for k, v in comps.items()},
        window_s=(i - j) * config.dt_s,
    )


def _with_lead(att: Attribution, log: DriveLog, t_ns: int, config: AuditConfig) -> Attribution:
    """For a lead attribution, the lead's state at the onset (gap, speed, acceleration) and
    the deceleration it required (a_req = ρ_lead·a_dec while ρ_lead < 1), so no report
    needs the log to say it."""
    if att.source != "lead":
        return att
    ls = m.lead_state(log.get("lead"), np.array([t_ns], dtype=np.int64), config)
    rho = att.values["rho_lead"]
    extra = {
        "gap_m": float(ls.gap_m[0]),
        "lead_speed_mps": float(ls.speed_mps[0]),
        "lead_accel_mps2": float(ls.accel_mps2[0]),
        "a_req_mps2": rho * config.a_dec_mps2 if rho < 1 else float("nan"),
        "a_dec_mps2": config.a_dec_mps2,
    }
    return replace(att, values={**att.values, **extra})


def _with_signal_times(
    att: Attribution, log: DriveLog, c: Computed, ap: ApproachResult, i: int
) -> Attribution:
    """For a semantic attribution, the green windows behind it (seconds from the log start,
    NaN where open or unknown): the premise (g0_*) and what the latest SPaT announced (g_*),
    and the age of that SPaT message."""
    app = c.approaches[ap.index]
    rows = app.signal.rows
    if att.component != "semantic" or rows is None:
        return att
    group = app.signal.group
    t_k = int(c.timeline.t_ns[i])
    j = int(np.searchsorted(rows.t_ns, t_k, side="right")) - 1
    start = log.start_ns

    def sec(v: float | int | None) -> float:
        return float("nan") if v is None or not np.isfinite(v) else (float(v) - start) / NS

    p0, p1 = app.premise_start_ns, app.premise_end_ns
    extra = {"g0_start_s": sec(p0), "g0_end_s": sec(p1)}
    if j >= 0:
        extra["spat_age_s"] = (t_k - int(rows.t_ns[j])) / NS
        if group is not None:
            g_s, g_e, _ = m.green_windows(rows)
            extra["g_start_s"] = sec(g_s[j])
            extra["g_end_s"] = sec(g_e[j])
    return replace(att, values={**att.values, **extra})


def _broke(log: DriveLog, ap: ApproachResult, config: AuditConfig, t_from: int) -> list[str]:
    """The constraints the recorded drive broke at or after ``t_from`` (the revocation)."""
    rec = ap.recorded
    gap: float | None = None
    lead = log.get("lead")
    if lead is not None:
        w = (lead.t_ns >= t_from) & (lead.t_ns <= ap.t_end_ns)
        if w.any():
            gap = float(np.min(lead.f("gap_m")[w]))
    red = rec.red_crossing_ns is not None and rec.red_crossing_ns >= t_from
    return wd.broke_words(red, gap, config.g_min_m)


def _revocation_findings(
    log: DriveLog, c: Computed, ap: ApproachResult, config: AuditConfig
) -> list[Finding]:
    tl = c.timeline
    start = log.start_ns
    out: list[Finding] = []
    if ap.revocation_ns is None:
        return out
    i = int(np.searchsorted(tl.t_ns, ap.revocation_ns))
    att = _with_signal_times(attribute(dict(tl.items()), i, config), log, c, ap, i)
    att = _with_lead(att, log, int(tl.t_ns[i]), config)
    why = wd.attribution_sentence(att)
    tau = att.values["tau"]
    # "before the bar" is known only where there is a bar (with none, the Table I trigger is
    # the first revocation, and before_stop_bar is None)
    before_bar: bool | None = ap.trigger_ns is not None if ap.stop_bar is not None else None
    active = int(tl["constraint"][i]) != CONSTRAINT_NONE
    broke = _broke(log, ap, config, ap.revocation_ns)
    cf_words = wd.gated_outcome_words(ap.recorded, ap.counterfactual)
    togo = float(tl.f("dist_to_go_m")[i])
    head = wd.revocation_head(
        tau,
        config.tau_safe,
        ap.revocation_ns,
        start,
        None if ap.stop_bar is None else togo,
        why,
    )
    evidence: dict[str, float | int | str | bool | None] = {
        "t_trig_s": (ap.revocation_ns - start) / NS,
        "tau": tau,
        "tau_safe": config.tau_safe,
        "before_stop_bar": before_bar,
        "dist_to_go_m": togo if ap.stop_bar is not None and np.isfinite(togo) else None,
        "constraint_active": active,
        "recorded_revocation_s": None
        if ap.recorded_revocation_ns is None
        else (ap.recorded_revocation_ns - start) / NS,
        "recorded_clearance_m": ap.recorded.clearance_m,
        "recorded_energy_kj": ap.recorded.energy_traction_kj,
        "recorded_ran_red": ap.recorded.ran_red,
        "recorded_min_gap_m": ap.recorded.min_gap_m,
    }
    if ap.counterfactual is not None:
        evidence.update(
            counterfactual_clearance_m=ap.counterfactual.clearance_m,
            counterfactual_energy_kj=ap.counterfactual.energy_traction_kj,
        )
    end = ap.t_end_ns
    if ap.outcome == "confirmed":
        assert ap.recorded_revocation_ns is not None
        j = int(np.searchsorted(tl.t_ns, ap.recorded_revocation_ns))
        manual = int(tl["authority_recorded"][min(j, len(tl) - 1)]) == AUTH_MANUAL
        out.append(
            Finding(
                "confirmed_revocation",
                severity("confirmed_revocation"),
                ap.revocation_ns,
                end,
                ap.index,
                wd.confirmed_sentence(head, manual, ap.recorded_revocation_ns, start),
                evidence,
                att,
            )
        )
    elif ap.outcome == "late":
        assert ap.recorded_revocation_ns is not None and ap.time_to_alert_s is not None
        sev = severity("late_revocation", "broke" if broke else "other")
        out.append(
            Finding(
                "late_revocation",
                sev,
                ap.revocation_ns,
                ap.recorded_revocation_ns,
                ap.index,
                wd.late_sentence(
                    head, ap.recorded_revocation_ns, start, ap.time_to_alert_s, broke, cf_words
                ),
                {**evidence, "time_to_alert_s": ap.time_to_alert_s},
                att,
            )
        )
    else:
        kind: FindingKind = "missed_revocation" if ap.outcome == "missed" else "revocation_required"
        mattered = before_bar or active or ap.stop_bar is None
        sev = severity(kind, "broke" if broke else "mattered" if mattered else "after_bar")
        out.append(
            Finding(
                kind,
                sev,
                ap.revocation_ns,
                end,
                ap.index,
                wd.required_sentence(head, kind == "missed_revocation", broke, cf_words),
                evidence,
                att,
            )
        )
    return out


class Span(NamedTuple):
    """A stretch of ticks findings are built over: an approach (approach ≥ 0), or the ticks
    before the first approach (approach −1)."""

    approach: int
    a: int
    b: int


def _spans(c: Computed, approaches: tuple[ApproachResult, ...]) -> list[Span]:
    spans = [Span(ap.index, ap.tick_start, ap.tick_stop) for ap in approaches]
    return [Span(-1, 0, c.pre), *spans] if c.pre > 0 else spans


def _held(c: Computed, a: int, b: int) -> tuple[npt.NDArray[np.bool_], str]:
    rec = c.timeline["authority_recorded"][a:b]
    if (rec != AUTH_UNKNOWN).any():
        return rec == AUTH_ECO, "recorded"
    return c.timeline["authority"][a:b] == AUTH_ECO, "recomputed"


def _admissibility_findings(
    log: DriveLog, c: Computed, sp: Span, config: AuditConfig
) -> list[Finding]:
    tl = c.timeline
    a, b = sp.a, sp.b
    held, source = _held(c, a, b)
    active = tl["constraint"][a:b] != CONSTRAINT_NONE
    margin = tl.f("margin_m")[a:b]
    tau = tl.f("tau")[a:b]
    tau_adm = tl.f("tau_adm")[a:b]
    t = tl.t_ns[a:b]
    dt_ns = round(config.dt_s * NS)
    start = log.start_ns
    out: list[Finding] = []
    # margin < 0 gives τ_adm > 1 > τ: no trust level is enough there (DESIGN §5)
    inad = held & active & (tau < tau_adm)
    for i0, i1, t0, t1 in intervals(inad, t, dt_ns, c.end_ns, merge_gap_ns=NS):
        sl = slice(i0, i1)
        lemma = bool(np.any(tau[sl] >= config.tau_safe))
        lead = int(tl["constraint"][a + i0]) == CONSTRAINT_LEAD
        neg = int(np.sum(inad[sl] & (margin[sl] < 0)))
        out.append(
            Finding(
                "inadmissible_authority",
                severity("inadmissible_authority"),
                t0,
                t1,
                sp.approach,
                wd.inadmissible_sentence(
                    t0,
                    t1,
                    start,
                    source,
                    float(np.min(tau[sl])),
                    float(np.max(tau_adm[sl])),
                    lead,
                    neg,
                    config.tau_safe if lemma else None,
                ),
                {
                    "authority_source": source,
                    "min_tau": float(np.min(tau[sl])),
                    "max_tau_adm": float(np.max(tau_adm[sl])),
                    "min_margin_m": float(np.min(margin[sl])),
                    "lemma1_failed": lemma,
                    "ticks": int(np.sum(inad[sl])),
                    "ticks_negative_margin": neg,
                },
            )
        )
    pnr = held & active & (margin < 0)
    for i0, i1, t0, t1 in intervals(pnr, t, dt_ns, c.end_ns, merge_gap_ns=NS):
        sl = slice(i0, i1)
        lead = int(tl["constraint"][a + i0]) == CONSTRAINT_LEAD
        out.append(
            Finding(
                "point_of_no_return",
                severity("point_of_no_return"),
                t0,
                t1,
                sp.approach,
                wd.point_of_no_return_sentence(t0, start, source, lead, float(np.min(margin[sl]))),
                {
                    "authority_source": source,
                    "min_margin_m": float(np.min(margin[sl])),
                    "ticks": int(np.sum(pnr[sl])),
                },
            )
        )
    return out


def _spurious_findings(
    log: DriveLog, c: Computed, ap: ApproachResult, config: AuditConfig
) -> list[Finding]:
    tl = c.timeline
    a, b = ap.tick_start, ap.tick_stop
    rec = tl["authority_recorded"][a:b]
    auth = tl["authority"][a:b]
    t = tl.t_ns[a:b]
    flag = (rec == AUTH_FALLBACK) & (auth == AUTH_ECO)
    if ap.revocation_ns is not None:
        tol = round(config.revocation_tolerance_s * NS)
        flag &= ~((t >= ap.revocation_ns - tol) & (t <= ap.revocation_ns + tol))
    out = []
    dt_ns = round(config.dt_s * NS)
    for i0, i1, t0, t1 in intervals(flag, t, dt_ns, c.end_ns, merge_gap_ns=NS):
        tau = tl.f("tau")[a + i0 : a + i1]
        out.append(
            Finding(
                "spurious_revocation",
                severity("spurious_revocation"),
                t0,
                t1,
                ap.index,
                wd.spurious_sentence(t0, t1, log.start_ns, config.tau_safe, float(tau.min())),
                {"min_tau": float(tau.min()), "duration_s": (t1 - t0) / NS},
            )
        )
    return out


def bound_classes(error_m: F64, bound_m: F64, alert_limit_m: float) -> dict[IntegrityClass, BoolA]:
    """Every tick whose position error exceeds the trust-implied bound (by more than float
    noise) in exactly one integrity class: misleading (error ≤ AL), hazardously misleading
    (bound < AL < error), misleading while unavailable (AL ≤ bound < error)."""
    with np.errstate(invalid="ignore"):
        viol = error_m > bound_m + BOUND_TOLERANCE_M
        within = error_m <= alert_limit_m
        bound_below = bound_m < alert_limit_m
    return {
        "misleading": viol & within,
        "hazardously_misleading": viol & ~within & bound_below,
        "misleading_while_unavailable": viol & ~within & ~bound_below,
    }


def _bound_findings(
    log: DriveLog,
    c: Computed,
    sp: Span,
    config: AuditConfig,
    all_flags: Mapping[IntegrityClass, BoolA],
) -> list[Finding]:
    tl = c.timeline
    a, b = sp.a, sp.b
    pe = tl.f("error_m")[a:b]
    if not np.isfinite(pe).any():
        return []
    pl = tl.f("bound_m")[a:b]
    al = config.alert_limit_m
    t = tl.t_ns[a:b]
    dt_ns = round(config.dt_s * NS)
    start = log.start_ns
    flags = {k: v[a:b] for k, v in all_flags.items()}
    out = []
    for name in INTEGRITY_CLASSES:
        flag = flags[name]
        # the stretches cover violating ticks only (no merging across clean ticks)
        runs = intervals(flag, t, dt_ns, c.end_ns)
        if not runs:
            continue
        excess = float(np.max((pe - pl)[flag]))
        over_al = float(np.max(pe[flag] - al))
        spans = tuple((t0, t1) for _, _, t0, t1 in runs)
        listed = wd.stretches_words(spans, start)
        out.append(
            Finding(
                "bound_violation",
                severity("bound_violation", name),
                runs[0][2],
                runs[-1][3],
                sp.approach,
                wd.bound_sentence(
                    name, int(flag.sum()), len(runs), runs[0][2], start, excess, over_al, al
                ),
                {
                    "class": name,
                    "ticks": int(flag.sum()),
                    "stretches": len(runs),
                    "stretches_s": listed,
                    "max_excess_m": excess,
                    "max_error_m": float(np.max(pe[flag])),
                    "alert_limit_m": al,
                },
                intervals=spans,
            )
        )
    return out


def _hazard_findings(
    log: DriveLog, c: Computed, approaches: tuple[ApproachResult, ...], config: AuditConfig
) -> list[Finding]:
    """What the recorded drive did, whatever the trust said (DESIGN §5): it crossed a stop
    bar while the fresh SPaT said not green (red or yellow), or closed below g_min to a lead;
    critical while eco authority was held, major under fallback or manual."""
    tl = c.timeline
    n = len(tl)
    held, source = _held(c, 0, n)
    rec = tl["authority_recorded"]
    start = log.start_ns
    dt_ns = round(config.dt_s * NS)

    def mode_words(i: int) -> str:
        code = int(rec[i])
        mode = {AUTH_ECO: "eco", AUTH_FALLBACK: "fallback", AUTH_MANUAL: "manual"}.get(code)
        return wd.mode_words(source, bool(held[i]), mode)

    out: list[Finding] = []
    for ap in approaches:
        x = ap.recorded.bar_crossing_ns
        ph = ap.recorded.bar_crossing_phase
        if x is None or ap.stop_bar is None or ph is None or not crossed_on_stop_phase(ph):
            continue
        i = min(max(int(np.searchsorted(tl.t_ns, x, side="right")) - 1, 0), n - 1)
        eco = bool(held[i])
        out.append(
            Finding(
                "recorded_hazard",
                severity("recorded_hazard", "eco" if eco else "not_eco"),
                x,
                min(x + dt_ns, c.end_ns),
                ap.index,
                wd.hazard_crossing_sentence(x, start, ph, mode_words(i), ap.position_source),
                {
                    "hazard": f"crossed on {ph}",
                    "phase": ph,
                    "t_cross_s": (x - start) / NS,
                    "eco_held": eco,
                    "authority_source": source,
                    "position_source": ap.position_source,
                },
            )
        )
    ls = m.lead_state(log.get("lead"), tl.t_ns, config)
    with np.errstate(invalid="ignore"):
        close = ls.available & (ls.gap_m < config.g_min_m)
    seg = tl["approach"]
    for i0, i1, t0, t1 in intervals(close, tl.t_ns, dt_ns, c.end_ns, merge_gap_ns=NS):
        sl = slice(i0, i1)
        w = close[sl]
        eco = bool(np.any(held[sl] & w))
        gap = float(np.min(ls.gap_m[sl][w]))
        out.append(
            Finding(
                "recorded_hazard",
                severity("recorded_hazard", "eco" if eco else "not_eco"),
                t0,
                t1,
                int(seg[i0]),
                wd.hazard_gap_sentence(
                    t0, t1, start, gap, config.g_min_m, mode_words(i0), eco and not held[i0]
                ),
                {
                    "hazard": "closed below g_min",
                    "min_gap_m": gap,
                    "g_min_m": config.g_min_m,
                    "ticks": int(np.sum(w)),
                    "ticks_eco_held": int(np.sum(held[sl] & w)),
                    "eco_held": eco,
                    "authority_source": source,
                },
            )
        )
    return out


#: a reader's own rating of a data-quality issue → the condition in :data:`SEVERITY_TABLE`
_QUALITY_CONDITION = {"major": "lost", "critical": "lost", "info": "note"}


def _quality_findings(log: DriveLog, c: Computed, config: AuditConfig) -> list[Finding]:
    out: list[Finding] = []
    start, end = log.start_ns, log.end_ns
    for q in log.quality:
        out.append(
            Finding(
                "data_quality",
                severity("data_quality", _QUALITY_CONDITION.get(q.severity, "other")),
                q.t_start_ns if q.t_start_ns is not None else start,
                q.t_end_ns if q.t_end_ns is not None else end,
                -1,
                f"{q.channel}: {q.detail}.",
                {"channel": q.channel, "issue": q.kind, "count": q.count},
            )
        )
    dt_ns = round(config.dt_s * NS)
    for name, tr in c.sensors.items():
        tab = log[name]
        t_all = tab.t_ns
        gaps = np.diff(t_all)
        big = np.nonzero(gaps > tr.max_age_ns)[0]
        if len(big):
            longest = int(gaps[big].max())
            out.append(
                Finding(
                    "data_quality",
                    severity("data_quality", "other"),
                    int(t_all[big[0]]),
                    int(t_all[big[-1] + 1]),
                    -1,
                    wd.gap_quality_sentence(name, len(big), tr.max_age_ns / NS, longest / NS),
                    {"channel": name, "issue": "gap", "count": len(big), "longest_s": longest / NS},
                )
            )
        invalid = ~m.valid_mask(tab)
        if invalid.any():
            runs = intervals(invalid, t_all, dt_ns, c.end_ns, merge_gap_ns=NS)
            total = int(invalid.sum())
            out.append(
                Finding(
                    "data_quality",
                    severity("data_quality", "other"),
                    runs[0][2],
                    runs[-1][3],
                    -1,
                    wd.invalid_quality_sentence(name, total, len(runs), runs[0][2], start),
                    {"channel": name, "issue": "invalid", "count": total},
                )
            )
    spat = log.get("spat")
    if spat is not None:
        t_last = int(spat.t_ns[-1])
        stale_s = (int(c.timeline.t_ns[-1]) - t_last) / NS
        if stale_s > config.stale_after_s:
            out.append(
                Finding(
                    "data_quality",
                    severity("data_quality", "other"),
                    t_last,
                    int(c.timeline.t_ns[-1]),
                    -1,
                    wd.spat_stopped_sentence(t_last, start, stale_s, config.stale_after_s),
                    {"channel": "spat", "issue": "stopped", "count": 1, "silent_s": stale_s},
                )
            )
    return out


def _configuration_findings(log: DriveLog, config: AuditConfig) -> list[Finding]:
    if config.blackout_can_revoke:
        return []
    need = float(np.log(1.0 / config.tau_safe))
    return [
        Finding(
            "configuration",
            severity("configuration"),
            log.start_ns,
            log.end_ns,
            -1,
            wd.configuration_sentence(config.kappa, need),
            {"kappa": config.kappa, "ln_1_over_tau_safe": need},
        )
    ]


def _clipped(f: Finding, start_ns: int, end_ns: int) -> Finding:
    """The finding with its interval and stretches clipped to the log: a stretch that ends
    one tick period after the last tick ends at the log's end instead."""

    def clip(a: int, b: int) -> tuple[int, int]:
        a2 = min(max(a, start_ns), end_ns)
        return a2, min(max(b, a2), end_ns)

    t0, t1 = clip(f.t_start_ns, f.t_end_ns)
    spans = tuple(clip(a, b) for a, b in f.intervals)
    if (t0, t1) == (f.t_start_ns, f.t_end_ns) and spans == f.intervals:
        return f
    return replace(f, t_start_ns=t0, t_end_ns=t1, intervals=spans)


def integrity_flags(c: Computed, config: AuditConfig) -> dict[IntegrityClass, BoolA]:
    """Every tick of the log in its integrity class (:func:`bound_classes`), derived once:
    the bound findings and :func:`integrity_ticks` (the integrity diagram's counts) both
    read these."""
    tl = c.timeline
    al = config.alert_limit_m
    return bound_classes(tl.f("error_m"), tl.f("bound_m"), al)


def integrity_ticks(c: Computed, config: AuditConfig) -> dict[str, int]:
    """Ticks per integrity class over the whole log, and the ticks with truth ("evaluated")."""
    flags = integrity_flags(c, config)
    out: dict[str, int] = {k: int(np.sum(flags[k])) for k in INTEGRITY_CLASSES}
    out["evaluated"] = int(np.sum(np.isfinite(c.timeline.f("error_m"))))
    return out


def build_findings(
    log: DriveLog, c: Computed, approaches: tuple[ApproachResult, ...], config: AuditConfig
) -> tuple[Finding, ...]:
    out: list[Finding] = []
    for ap in approaches:
        out += _revocation_findings(log, c, ap, config)
        out += _spurious_findings(log, c, ap, config)
    flags = integrity_flags(c, config)
    for sp in _spans(c, approaches):
        out += _admissibility_findings(log, c, sp, config)
        out += _bound_findings(log, c, sp, config, flags)
    out += _hazard_findings(log, c, approaches, config)
    out += _quality_findings(log, c, config)
    out += _configuration_findings(log, config)
    out = [_clipped(f, log.start_ns, c.end_ns) for f in out]
    out.sort(key=lambda f: (f.t_start_ns, -SEVERITY_RANK[f.severity], f.kind))
    return tuple(out)


def verdict_of(findings: tuple[Finding, ...]) -> Verdict:
    worst = max((SEVERITY_RANK[f.severity] for f in findings), default=0)
    if worst >= SEVERITY_RANK["critical"]:
        return "FAIL"
    if worst >= SEVERITY_RANK["major"]:
        return "REVIEW"
    return "PASS"
