"""The self-contained HTML audit and incident report of one log (DESIGN §5, §6, §8).

:func:`render_report` turns an :class:`~erl_audit.result.AuditResult` into one HTML
page; :func:`write_report` writes it. Everything comes from the result as it loads back
from its artifacts (timeline, approaches, findings, verdict, manifest, evidence): the
monitor is never recomputed here and the log is never read. The words are
:mod:`reports.narrative`, the figures :mod:`reports.figures`, the page frame (stylesheet,
script, CSP) :mod:`reports.page`.

The page is one file: inline CSS and SVG figures, one small inline script (table sorting),
each allowed by its sha256 in the strict Content-Security-Policy every page of erl-audit
shares, no network, no external fonts or images. Every string from a log goes through jinja2's autoescaping (HTML) or
:func:`reports.svg.esc` (SVG).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from erl_audit import wording as wd
from erl_audit.result import (
    SEVERITY_RANK,
    AuditResult,
)
from reports.figures import report_figures
from reports.figures.common import SEVERITY_COLORS
from reports.format import _Clock
from reports.narrative import _finding_rows, _narrative
from reports.page import compile_template, render_page

#: the report's page template (in reports/templates)
TEMPLATE = "report.html.j2"


def _flat(prefix: str, v: object, out: list[tuple[str, str]], depth: int = 0) -> None:
    if isinstance(v, Mapping) and depth < 4:
        if not v:
            out.append((prefix, "—"))
        for k, sub in v.items():
            _flat(f"{prefix}.{k}" if prefix else str(k), sub, out, depth + 1)
    elif (
        isinstance(v, list | tuple) and len(v) <= 12 and all(not isinstance(x, Mapping) for x in v)
    ):
        out.append((prefix, ", ".join(wd.fmt_exact(x) for x in v)))
    else:
        out.append((prefix, wd.fmt_exact(v) if not isinstance(v, str) else v))


def _manifest_rows(
    result: AuditResult,
) -> tuple[list[tuple[str, str]], list[tuple[str, str]], list[tuple[str, str]]]:
    man = dict(result.manifest)
    cfg_rows = [(k, wd.fmt_exact(v)) for k, v in result.config.to_dict().items()]
    # a max_age of 0 means "auto": say what the monitor resolved it to for this log
    for i, (k, v) in enumerate(cfg_rows):
        sensor = k.removeprefix("max_age_").removesuffix("_s")
        sa = result.sensors.get(sensor) if k.startswith("max_age_") else None
        if sa is not None and sa.rule == "auto":
            cfg_rows[i] = (k, f"{v} (auto: {wd.fmt_num(sa.max_age_ns / 1e9, 2)} s for this log)")
    cmap = man.pop("channel_map", None)
    if not isinstance(cmap, Mapping):
        cmap = result.evidence.channel_map
    chan_rows = [(str(k), str(v)) for k, v in cmap.items()]
    man.pop("config", None)
    rows: list[tuple[str, str]] = []
    _flat("", man, rows)
    return rows, cfg_rows, chan_rows


def render_report(result: AuditResult) -> str:
    """The HTML audit and incident report of one audited log, as one self-contained page."""
    meta = result.evidence
    clock = _Clock(result.start_ns)
    rows = _finding_rows(result)
    empty = len(result.timeline) == 0
    figures = [] if empty else report_figures(result, rows)
    narratives = [_narrative(result, ap) for ap in result.approaches] if not empty else []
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
            "" if q.t_start_ns is None else wd.fmt_num(clock.s(q.t_start_ns), 1),
            "" if q.t_end_ns is None else wd.fmt_num(clock.s(q.t_end_ns), 1),
        )
        for q in meta.quality
    ]
    man_rows, cfg_rows, chan_rows = _manifest_rows(result)
    duration = (meta.end_ns - meta.start_ns) / 1e9
    facts = [
        ("log id", meta.log_id),
        ("vehicle", meta.vehicle_id or "—"),
        ("scenario / variant", " / ".join(x for x in (meta.scenario, meta.variant) if x) or "—"),
        ("source", meta.source_path or "—"),
        ("input sha256", meta.source_sha256 or "—"),
        ("log start", wd.fmt_utc(meta.start_ns)),
        (
            "duration",
            f"{wd.fmt_num(duration, 1)} s ({len(result.timeline)} audit ticks of "
            f"{wd.fmt_exact(result.config.dt_s)} s)",
        ),
        ("position frame", "1-D along-track" if meta.frame == "1d" else "2-D local ENU"),
        ("channels", ", ".join(f"{k} ({v})" for k, v in meta.channel_rows.items())),
    ]
    worst = [f for f in result.findings if SEVERITY_RANK[f.severity] >= SEVERITY_RANK["major"]]
    worst.sort(key=lambda f: (-SEVERITY_RANK[f.severity], f.t_start_ns))
    verdict_line = wd.verdict_line(result.verdict, result.findings)
    # the template says once, in its own paragraph, that semantic monitoring was unavailable
    notes = [
        x
        for x in result.notes
        if result.semantic_available or "semantic monitoring was unavailable" not in x
    ]
    html = render_page(
        TEMPLATE,
        page_class="report",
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
        spec_version=str(result.manifest.get("spec_version", "")),
        severity_colors=SEVERITY_COLORS,
    )
    return html


def preload() -> None:
    """Compile the report's template now: a fleet driver calls it before it forks its
    workers (``reports.html:preload``, :class:`erl_audit.app.executors.LocalExecutor`), so
    that no worker compiles it again on its first log."""
    compile_template(TEMPLATE)


def write_report(result: AuditResult, path: str | Path) -> Path:
    """Write :func:`render_report` to ``path`` (parent folders created); returns the path."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(render_report(result), encoding="utf-8")
    return p
