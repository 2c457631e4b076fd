"""The fleet pages: ``index.html`` of a fleet audit and ``sweep.html`` of a parameter sweep.

Both are jinja templates (``templates/index.html.j2``, ``templates/sweep.html.j2``) in the
page frame every erl-audit page shares (:mod:`reports.page`: one stylesheet, one
sort/filter script, one Content-Security-Policy), like the report. Autoescaping covers
every string that comes from a log (ids, vehicle names, paths, error messages); the
figures are SVG built and escaped by :mod:`reports.svg`. Without JavaScript the index is
still a complete table, sorted worst first.
"""

from __future__ import annotations

import datetime as _dt
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import quote

import numpy as np
from markupsafe import Markup

from erl_audit import wording as wd
from erl_audit.config import AuditConfig
from erl_audit.result import FINDING_KINDS
from erl_audit.summary import (
    FLEET_SCHEMA_VERSION,
    VERDICT_ORDER,
    LogSummary,
    PooledRates,
    pooled_rates,
    severity_order,
)
from erl_audit.sweep import SweepLogResult, best_points
from reports.page import render_page
from reports.svg import Axes, Style, finite_range, nice_ticks

#: short column headers for the finding kinds (full name in the header's title)
KIND_ABBREV: dict[str, str] = {
    "revocation_required": "req",
    "confirmed_revocation": "conf",
    "missed_revocation": "miss",
    "late_revocation": "late",
    "spurious_revocation": "spur",
    "inadmissible_authority": "inadm",
    "point_of_no_return": "PNR",
    "bound_violation": "bound",
    "recorded_hazard": "haz",
    "data_quality": "DQ",
    "configuration": "cfg",
}


def _fmt(v: float | None, digits: int = 1, na: str = "—") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return na
    return wd.fmt_num(v, digits)


def _pct(n: int, d: int) -> str:
    return "—" if d == 0 else wd.fmt_pct(n / d)


def _href(key: str, name: str) -> str:
    return f"{quote(key)}/{quote(name)}"


def _num(v: float | None, digits: int = 1) -> dict[str, str]:
    """A numeric cell: its text and its sort key (``data-v``; empty: no value)."""
    return {"text": _fmt(v, digits), "v": "" if v is None else f"{v:.6g}"}


# --------------------------------------------------------------------------- index


@dataclass(frozen=True)
class _RateRow:
    name: str
    fleet: bool
    r: PooledRates
    cells: tuple[str, ...]


def _rate_rows(rates: Sequence[PooledRates]) -> list[_RateRow]:
    """The pooled-rate rows: the whole fleet first, then one per vehicle (logs without a
    vehicle id pooled as one "no vehicle id" row)."""
    out = []
    for i, r in enumerate(rates):
        n = r.approaches
        cells = (
            str(r.logs),
            str(r.failed),
            str(n),
            f"{r.required} ({_pct(r.required, n)})",
            f"{r.missed} ({_pct(r.missed, n)})",
            f"{r.late} ({_pct(r.late, n)})",
            f"{r.confirmed} ({_pct(r.confirmed, n)})",
            f"{r.spurious} ({_pct(r.spurious, n)})",
            f"{r.hazards} / {r.prevented}",
            f"{_fmt(r.tta_quantile(0.5))} / {_fmt(r.tta_quantile(0.9))} / "
            f"{_fmt(r.tta_quantile(1.0))}",
        )
        name = "all vehicles" if i == 0 else (r.vehicle or "no vehicle id")
        out.append(_RateRow(name, i == 0, r, cells))
    return out


def _log_row(r: LogSummary, kinds: Sequence[str]) -> dict[str, Any]:
    links = []
    if not r.error:
        for fname, label in (
            ("report.html", "report"),
            ("audit.rrd", "rrd"),
            ("audit.json", "json"),
        ):
            if fname in r.outputs:
                links.append((_href(r.key, fname), label))
    main = "report.html" if "report.html" in r.outputs else "audit.json"
    outcome = {
        "recorded_clearance_m": r.recorded_clearance_m,
        "recorded_ran_red": r.recorded_ran_red,
        "recorded_min_gap_m": r.recorded_min_gap_m,
        "gated_from": r.gated_from,
        "gated_clearance_m": r.clearance_m,
    }
    return {
        "r": r,
        "vrank": VERDICT_ORDER.get(r.verdict, 9),
        "name": Path(r.path).name,
        "href": _href(r.key, main),
        "start": "—" if r.start_ns is None else wd.fmt_utc(r.start_ns, suffix="", ms=False),
        "start_v": "" if r.start_ns is None else str(r.start_ns),
        "counts": [r.count(k) for k in kinds],
        "min_tau": _num(r.min_tau, 2),
        "trigger": _num(r.trigger_s, 1),
        "clearance": _num(r.clearance_m, 1),
        "rec_clearance": _num(r.recorded_clearance_m, 1),
        "recorded": wd.recorded_hazard_words(
            r.recorded_ran_red, r.recorded_hazard, r.recorded_min_gap_m
        ),
        "tooltip": "" if r.error else wd.fleet_outcome_tooltip(outcome),
        "status": {"skipped": "unchanged", "audited": "", "failed": ""}.get(r.status, r.status),
        "links": links,
    }


def render_index(
    rows: Sequence[LogSummary],
    *,
    ignored: Sequence[str] = (),
    engine: str = "",
    workers: int = 0,
    title: str = "erl-audit fleet index",
    generated_at: str | None = None,
) -> str:
    """The fleet index page as a string."""
    present = {k for r in rows for k, n in r.counts if n}
    kinds = [k for k in FINDING_KINDS if k in present]
    verdicts = {v: sum(1 for r in rows if r.verdict == v) for v in VERDICT_ORDER}
    n_skip = sum(1 for r in rows if r.status == "skipped")
    rates = pooled_rates(rows)
    return render_page(
        "index.html.j2",
        page_class="fleet",
        title=title,
        n_logs=len(rows),
        n_audited=len(rows) - n_skip - verdicts["ERROR"],
        n_skipped=n_skip,
        n_failed=verdicts["ERROR"],
        verdicts=verdicts,
        when=generated_at or _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        engine=engine,
        workers=workers,
        rates=_rate_rows(rates),
        tta=Markup(_tta_figure(rates[0])) if rates[0].time_to_alert_s else None,
        vehicles=sorted({r.vehicle_id for r in rows if r.vehicle_id}),
        kinds=[(k, KIND_ABBREV.get(k, k)) for k in kinds],
        logs=[_log_row(r, kinds) for r in severity_order(rows)],
        ignored=list(ignored[:50]),
        n_ignored=len(ignored),
        schema=FLEET_SCHEMA_VERSION,
    )


def write_index(
    rows: Sequence[LogSummary],
    path: str | Path,
    *,
    ignored: Sequence[str] = (),
    engine: str = "",
    workers: int = 0,
) -> Path:
    p = Path(path)
    p.write_text(
        render_index(rows, ignored=ignored, engine=engine, workers=workers), encoding="utf-8"
    )
    return p


def _tta_figure(rates: PooledRates) -> str:
    v = np.asarray(rates.time_to_alert_s, dtype=np.float64)
    if not len(v):
        return '<p class="muted">No approach has both a recomputed and a recorded revocation: no time-to-alert to show.</p>'
    lo, hi = float(min(v.min(), 0.0)), float(max(v.max(), 0.0))
    if hi - lo < 1.0:
        lo, hi = lo - 0.5, hi + 0.5
    bins = np.linspace(lo, hi, min(20, max(5, len(v))) + 1)
    counts, edges = np.histogram(v, bins=bins)
    ymax = float(max(counts.max(), 1))
    ax = Axes(
        x_domain=(float(edges[0]), float(edges[-1])),
        y_domain=(0.0, ymax * 1.1),
        title="Time to alert (recorded minus recomputed revocation), all approaches",
        x_label="time to alert [s] (negative: the vehicle revoked first)",
        y_label="approaches",
        width=760,
        height=260,
        svg_id="tta",
    )
    ax.rects(
        [
            (float(a), 0.0, float(b), float(c), "#4a6fa5")
            for a, b, c in zip(edges[:-1], edges[1:], counts, strict=True)
            if c > 0
        ],
        title="approaches per bin",
    )
    ax.vline(0.0, Style("#000000", 1.2, "4 3"), text="0 s")
    return ax.render(aria_label="histogram of time to alert")


# --------------------------------------------------------------------------- sweep

_SERIES: tuple[tuple[str, str, Style], ...] = (
    ("required", "revocations required", Style("#000000", 2.0)),
    ("missed", "missed", Style("#b30000", 2.0, "7 4")),
    ("late", "late", Style("#e07b00", 1.6, "2 3")),
    ("spurious", "spurious", Style("#1f5fbf", 2.0, "10 3 2 3")),
    ("hazards_prevented", "hazards prevented", Style("#2e7d32", 2.4, "1 3")),
)


def _sweep_lines(summary: Sequence[Mapping[str, Any]], key: str, base_value: float) -> str:
    x = np.array([float(s[key]) for s in summary])
    ys = {name: np.array([float(s[name]) for s in summary]) for name, _, _ in _SERIES}
    ymax = max(1.0, *(float(v.max()) for v in ys.values()))
    x0, x1 = finite_range(x, pad=0.03)
    ax = Axes(
        x_domain=(x0, x1),
        y_domain=(0.0, ymax * 1.12),
        title=f"Trade-off over {key}",
        x_label=key,
        y_label="approaches",
        width=820,
        height=340,
        svg_id="tradeoff",
        y_ticks=[t for t in nice_ticks(0.0, ymax * 1.1) if float(t).is_integer()] or None,
    )
    for name, label, style in _SERIES:
        ax.line(x, ys[name], style, label=label)
        ax.dots(x, ys[name], fill=style.stroke, r=2.4)
    ax.vline(
        base_value, Style("#555555", 1.0, "3 3"), text=f"configured {wd.fmt_exact(base_value)}"
    )
    return ax.render(aria_label=f"revocations, missed, spurious and prevented hazards over {key}")


def _sweep_energy(summary: Sequence[Mapping[str, Any]], key: str) -> str:
    x = np.array([float(s[key]) for s in summary])
    y = np.array([float(s["energy_delta_kj"]) for s in summary])
    x0, x1 = finite_range(x, pad=0.03)
    y0, y1 = finite_range(y, include=[0.0])
    ax = Axes(
        x_domain=(x0, x1),
        y_domain=(y0, y1),
        title="Traction energy of the gated drives minus the recorded ones (revoked approaches)",
        x_label=key,
        y_label="ΔE [kJ]",
        width=820,
        height=280,
        svg_id="energy",
    )
    ax.hline(0.0, Style("#777777", 1.0, "3 3"))
    ax.line(x, y, Style("#000000", 2.0))
    ax.dots(x, y, fill="#000000", r=2.4)
    return ax.render(aria_label=f"energy difference over {key}")


def _sweep_scatter(summary: Sequence[Mapping[str, Any]], keys: Sequence[str]) -> str:
    x = np.array([float(s["missed"] + s["late"]) for s in summary])
    y = np.array([float(s["spurious"]) for s in summary])
    x0, x1 = finite_range(x, include=[0.0])
    y0, y1 = finite_range(y, include=[0.0])
    ax = Axes(
        x_domain=(x0, x1),
        y_domain=(y0, y1),
        title="Missed + late against spurious revocations, one marker per grid point",
        x_label="missed + late",
        y_label="spurious",
        width=820,
        height=400,
        svg_id="tradeoff",
    )
    for s in summary:
        label = ", ".join(f"{k}={wd.fmt_exact(s[k])}" for k in keys)
        ax.marker(
            float(s["missed"] + s["late"]),
            float(s["spurious"]),
            shape="circle",
            size=4.0,
            fill="#1f5fbf",
            title=label,
            text=f"#{s['point']}",
        )
    return ax.render(aria_label="missed against spurious revocations per grid point")


def render_sweep(
    summary: Sequence[Mapping[str, Any]],
    points: Sequence[Mapping[str, Any]],
    results: Sequence[SweepLogResult],
    *,
    base: AuditConfig | None = None,
    title: str = "erl-audit parameter sweep",
) -> str:
    cfg = base or AuditConfig()
    keys = list(points[0]) if points else []
    best = best_points(summary)[:1]
    numeric = [k for k in keys if not isinstance(points[0][k], str)]
    figures: list[Markup] = []
    if len(keys) == 1 and numeric:
        k = keys[0]
        figures = [
            Markup(_sweep_lines(summary, k, float(getattr(cfg, k)))),
            Markup(_sweep_energy(summary, k)),
        ]
    elif summary:
        figures = [Markup(_sweep_scatter(summary, keys))]
    grid = [(k, [wd.fmt_exact(v) for v in dict.fromkeys(p[k] for p in points)]) for k in keys]
    table = [
        {
            "best": bool(best) and s["point"] == best[0],
            "s": s,
            "cells": [wd.fmt_exact(s[k]) for k in keys],
            "energy": _fmt(s["energy_delta_kj"]),
            "trigger": _fmt(s["mean_trigger_s"]),
        }
        for s in summary
    ]
    failed = [r for r in results if r.error]
    return render_page(
        "sweep.html.j2",
        page_class="fleet",
        title=title,
        n_logs=len(results) - len(failed),
        n_points=len(points),
        grid=grid,
        keys=keys,
        figures=figures,
        table=table,
        best=bool(best),
        failed=failed,
        schema=FLEET_SCHEMA_VERSION,
    )


def write_sweep(
    summary: Sequence[Mapping[str, Any]],
    points: Sequence[Mapping[str, Any]],
    results: Sequence[SweepLogResult],
    path: str | Path,
    *,
    base: AuditConfig | None = None,
) -> Path:
    p = Path(path)
    p.write_text(render_sweep(summary, points, results, base=base), encoding="utf-8")
    return p
