"""The fleet pages: ``index.html`` of a fleet audit and ``sweep.html`` of a parameter sweep.

Each page is one self-contained file: inline CSS, inline SVG figures (:mod:`reports.svg`)
and, on the index, one small inline script (sorting and filtering) allowed by its sha256 in
a strict Content-Security-Policy (every ``<style>`` block is allowed by its hash too; no
network, no ``unsafe-inline``). Every string that comes from a log (ids, vehicle names,
paths, error messages) is escaped. Without JavaScript the index is still a complete table,
sorted worst first.
"""

from __future__ import annotations

import base64
import datetime as _dt
import hashlib
import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any
from urllib.parse import quote

import numpy as np

from erl_audit.config import AuditConfig
from erl_audit.plausibility import boot_clock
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
from reports.svg import Axes, Style, esc, finite_range, nice_ticks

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
    "data_quality": "DQ",
    "configuration": "cfg",
}

_CSS = """
body{font-family:DejaVu Sans,Liberation Sans,Arial,Helvetica,sans-serif;margin:1.5em;color:#000;max-width:1400px}
h1{font-size:1.5em;margin:0 0 .3em}h2{font-size:1.2em;margin:1.4em 0 .4em}
table{border-collapse:collapse;font-size:.9em}th,td{border:1px solid #999;padding:.25em .45em;text-align:left;vertical-align:top}
th{background:#eee}td.n,th.n{text-align:right;font-variant-numeric:tabular-nums}
table.sortable th{cursor:pointer}th[aria-sort=ascending]::after{content:" \\25B2"}th[aria-sort=descending]::after{content:" \\25BC"}
.v-FAIL{background:#b30000;color:#fff;font-weight:bold}.v-REVIEW{background:#f2c14e;font-weight:bold}
.v-PASS{background:#d9ead3}.v-ERROR{background:#333;color:#fff;font-weight:bold}
.err{color:#8b0000;font-size:.85em}.muted{color:#555;font-size:.85em}.zero{color:#999}
.filters{margin:.6em 0}.filters label{margin-right:1.2em}.best{font-weight:bold;background:#e8f0fe}
tr.hidden{display:none}td.t{white-space:nowrap}code{font-size:.9em}
@media print{.filters{display:none}body{margin:0}}
"""

_SCRIPT = (
    "(function(){"
    "var t=document.getElementById('logs');if(!t)return;var tb=t.tBodies[0];"
    "t.querySelectorAll('th').forEach(function(th,i){th.addEventListener('click',function(){"
    "var asc=th.getAttribute('aria-sort')!=='ascending';"
    "t.querySelectorAll('th').forEach(function(h){h.removeAttribute('aria-sort');});"
    "th.setAttribute('aria-sort',asc?'ascending':'descending');"
    "var rows=Array.prototype.slice.call(tb.rows);rows.sort(function(a,b){"
    "var x=a.cells[i].getAttribute('data-v'),y=b.cells[i].getAttribute('data-v');"
    "if(x===null)x=a.cells[i].textContent;if(y===null)y=b.cells[i].textContent;"
    "var nx=parseFloat(x),ny=parseFloat(y),c;"
    "if(!isNaN(nx)&&!isNaN(ny))c=nx-ny;else if(!isNaN(nx))c=-1;else if(!isNaN(ny))c=1;"
    "else c=x.localeCompare(y);return asc?c:-c;});"
    "rows.forEach(function(r){tb.appendChild(r);});});});"
    "var fv=document.getElementById('f-verdict'),fw=document.getElementById('f-vehicle'),"
    "n=document.getElementById('shown');"
    "function apply(){var k=0;Array.prototype.forEach.call(tb.rows,function(r){"
    "var ok=(fv.value===''||r.getAttribute('data-verdict')===fv.value)&&"
    "(fw.value===''||r.getAttribute('data-vehicle')===fw.value);"
    "r.classList.toggle('hidden',!ok);if(ok)k++;});n.textContent=String(k);}"
    "fv.addEventListener('change',apply);fw.addEventListener('change',apply);apply();"
    "})();"
)


def _hash(text: str) -> str:
    return "'sha256-" + base64.b64encode(hashlib.sha256(text.encode()).digest()).decode() + "'"


def csp_for(page_body: str, scripts: Sequence[str]) -> str:
    """A strict policy allowing exactly the page's inline ``<style>`` blocks and scripts."""
    styles = sorted({_hash(s) for s in re.findall(r"<style>(.*?)</style>", page_body, re.S)})
    script_src = " ".join(_hash(s) for s in scripts) if scripts else "'none'"
    style_src = " ".join(styles) or "'none'"
    return (
        "default-src 'none'; "
        f"style-src {style_src}; "
        f"script-src {script_src}; img-src data:; base-uri 'none'; form-action 'none'"
    )


def _page(title: str, body: str, scripts: Sequence[str] = ()) -> str:
    head_style = f"<style>{_CSS}</style>"
    script_tags = "".join(f"<script>{s}</script>" for s in scripts)
    csp = csp_for(head_style + body, scripts)
    return (
        "<!DOCTYPE html>\n"
        '<html lang="en"><head><meta charset="utf-8">'
        f'<meta http-equiv="Content-Security-Policy" content="{esc(csp)}">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        '<meta name="referrer" content="no-referrer">'
        f"<title>{esc(title)}</title>{head_style}</head>"
        f"<body>{body}{script_tags}</body></html>\n"
    )


def _fmt(v: float | None, digits: int = 1, na: str = "—") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return na
    return f"{v:.{digits}f}"


def _pct(n: int, d: int) -> str:
    return "—" if d == 0 else f"{100.0 * n / d:.0f} %"


def _utc(t_ns: int | None) -> str:
    if t_ns is None:
        return "—"
    if boot_clock(t_ns):  # no wall time: never a 1970 date
        return f"boot clock +{t_ns / 1e9:.3f} s"
    dt = _dt.datetime.fromtimestamp(t_ns / 1e9, tz=_dt.UTC)
    return dt.strftime("%Y-%m-%d %H:%M:%S")


def _href(key: str, name: str) -> str:
    return esc(f"{quote(key)}/{quote(name)}")


def _num_cell(v: float | None, digits: int = 1) -> str:
    dv = "" if v is None else f' data-v="{v:.6g}"'
    return f'<td class="n"{dv}>{_fmt(v, digits)}</td>'


# --------------------------------------------------------------------------- index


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


def _rates_table(rates: Sequence[PooledRates]) -> str:
    head = (
        "<tr><th>vehicle</th><th class='n'>logs</th><th class='n'>failed</th>"
        "<th class='n'>approaches</th><th class='n'>revocation required</th>"
        "<th class='n'>missed</th><th class='n'>late</th><th class='n'>confirmed</th>"
        "<th class='n'>spurious</th><th class='n'>hazards recorded / preventable</th>"
        "<th class='n'>time to alert median / p90 / max [s]</th></tr>"
    )
    body = []
    for r in rates:
        name = "<b>fleet</b>" if r.vehicle == "" else esc(r.vehicle)
        body.append(
            f"<tr><td>{name}</td><td class='n'>{r.logs}</td><td class='n'>{r.failed}</td>"
            f"<td class='n'>{r.approaches}</td>"
            f"<td class='n'>{r.required} ({_pct(r.required, r.approaches)})</td>"
            f"<td class='n'>{r.missed} ({_pct(r.missed, r.approaches)})</td>"
            f"<td class='n'>{r.late} ({_pct(r.late, r.approaches)})</td>"
            f"<td class='n'>{r.confirmed} ({_pct(r.confirmed, r.approaches)})</td>"
            f"<td class='n'>{r.spurious} ({_pct(r.spurious, r.approaches)})</td>"
            f"<td class='n'>{r.hazards} / {r.prevented}</td>"
            f"<td class='n'>{_fmt(r.tta_quantile(0.5))} / {_fmt(r.tta_quantile(0.9))} / "
            f"{_fmt(r.tta_quantile(1.0))}</td></tr>"
        )
    return f"<table id='rates'><thead>{head}</thead><tbody>{''.join(body)}</tbody></table>"


def _log_row(r: LogSummary, kinds: Sequence[str]) -> str:
    vrank = VERDICT_ORDER.get(r.verdict, 9)
    veh = r.vehicle_id
    cells = [
        f'<td class="v-{esc(r.verdict)}" data-v="{vrank}">{esc(r.verdict)}</td>',
        f"<td>{esc(veh) or '—'}</td>",
    ]
    if r.error:
        name = (
            f"{esc(Path(r.path).name)}<div class='err'>{esc(r.error)}</div>"
            f"<div class='muted'>{esc(r.path)}</div>"
        )
    else:
        link = "report.html" if "report.html" in r.outputs else "audit.json"
        name = (
            f'<a href="{_href(r.key, link)}">{esc(r.log_id)}</a>'
            + (f" <span class='muted'>({esc(r.key)})</span>" if r.key != r.log_id else "")
            + f"<div class='muted'>{esc(r.path)}</div>"
        )
    cells.append(f"<td>{name}</td>")
    cells.append(
        f'<td class="t" data-v="{r.start_ns if r.start_ns is not None else ""}">{_utc(r.start_ns)}</td>'
    )
    cells.append(f"<td>{esc(r.scenario)} {esc(r.variant)}</td>")
    for k in kinds:
        if r.error:
            cells.append('<td class="n"></td>')
            continue
        n = r.count(k)
        cls = "n" if n else "n zero"
        cells.append(f'<td class="{cls}" data-v="{n}">{n}</td>')
    cells.append(_num_cell(r.min_tau, 2))
    cells.append(_num_cell(r.trigger_s, 1))
    cells.append(_num_cell(r.clearance_m, 1))
    status = {"skipped": "unchanged", "audited": "", "failed": ""}.get(r.status, r.status)
    links = []
    if not r.error:
        for fname, label in (
            ("report.html", "report"),
            ("audit.rrd", "rrd"),
            ("audit.json", "json"),
        ):
            if fname in r.outputs:
                links.append(f'<a href="{_href(r.key, fname)}">{label}</a>')
    cells.append(
        f"<td>{' · '.join(links)}"
        + (f" <span class='muted'>{esc(status)}</span>" if status else "")
        + "</td>"
    )
    return (
        f'<tr data-verdict="{esc(r.verdict)}" data-vehicle="{esc(veh)}">' + "".join(cells) + "</tr>"
    )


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
    ordered = severity_order(rows)
    present = {k for r in rows for k, n in r.counts if n}
    kinds = [k for k in FINDING_KINDS if k in present]
    verdicts = {v: sum(1 for r in rows if r.verdict == v) for v in VERDICT_ORDER}
    vehicles = sorted({r.vehicle_id for r in rows if r.vehicle_id})
    n_skip = sum(1 for r in rows if r.status == "skipped")
    n_fail = verdicts["ERROR"]
    when = generated_at or _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    rates = pooled_rates(rows)
    parts = [f"<h1>{esc(title)}</h1>"]
    parts.append(
        f"<p>{len(rows)} log(s): {len(rows) - n_skip - n_fail} audited, {n_skip} unchanged since "
        f"the last run (not re-audited), {n_fail} could not be read. Verdicts: "
        + ", ".join(f"<span class='v-{v}'>&nbsp;{v}&nbsp;</span> {n}" for v, n in verdicts.items())
        + f". <span class='muted'>Generated {esc(when)}"
        + (f" on {esc(engine)} ({workers} worker(s))" if engine else "")
        + "</span></p>"
    )
    parts.append("<h2>Pooled rates</h2>")
    parts.append(
        "<p class='muted'>Shares of approaches. <i>Revocation required</i>: the recomputed gate "
        "revokes eco authority; <i>missed</i>: the vehicle kept eco-driving; <i>late</i>: it "
        "revoked more than the tolerance after the gate; <i>spurious</i>: it was in fallback while "
        "the gate kept authority; <i>hazards</i>: the recorded drive ran a red or closed below "
        "g_min, <i>preventable</i>: the ERL-gated counterfactual avoids it.</p>"
    )
    parts.append(_rates_table(rates))
    parts.append(_tta_figure(rates[0]))
    parts.append("<h2>Logs</h2>")
    opts_v = "".join(f'<option value="{v}">{v}</option>' for v in VERDICT_ORDER if verdicts[v])
    opts_w = "".join(f'<option value="{esc(v)}">{esc(v)}</option>' for v in vehicles)
    parts.append(
        "<div class='filters'><label>verdict <select id='f-verdict'><option value=''>all</option>"
        f"{opts_v}</select></label><label>vehicle <select id='f-vehicle'><option value=''>all"
        f"</option>{opts_w}</select></label> <span class='muted'>showing <span id='shown'>"
        f"{len(rows)}</span> of {len(rows)}; click a column header to sort</span></div>"
    )
    head = (
        "<tr><th>verdict</th><th>vehicle</th><th>log</th><th>start (UTC)</th><th>scenario</th>"
        + "".join(
            f'<th class="n" title="{esc(k)}">{esc(KIND_ABBREV.get(k, k))}</th>' for k in kinds
        )
        + "<th class='n' title='minimum trust over the log'>min τ</th>"
        "<th class='n' title='first τ &lt; τ_safe before the stop bar, s from the log start'>trigger [s]</th>"
        "<th class='n' title='stop bar minus rest position of the ERL-gated drive'>clearance [m]</th>"
        "<th>outputs</th></tr>"
    )
    body = "".join(_log_row(r, kinds) for r in ordered)
    parts.append(
        f"<table id='logs' class='sortable'><thead>{head}</thead><tbody>{body}</tbody></table>"
    )
    if kinds:
        parts.append(
            "<p class='muted'>Finding counts: "
            + "; ".join(f"{esc(KIND_ABBREV.get(k, k))} = {esc(k)}" for k in kinds)
            + ".</p>"
        )
    if ignored:
        shown = ", ".join(f"<code>{esc(x)}</code>" for x in ignored[:50])
        more = f" and {len(ignored) - 50} more" if len(ignored) > 50 else ""
        parts.append(
            f"<h2>Ignored files</h2><p>{len(ignored)} file(s) in the input folders are not drive "
            f"logs and were not audited: {shown}{more}.</p>"
        )
    parts.append(
        "<h2>Tables</h2><p><a href='logs.parquet'>logs.parquet</a> (one row per log and "
        "approach, failed logs included) and <a href='findings.parquet'>findings.parquet</a> "
        f"(one row per finding), fleet schema version {FLEET_SCHEMA_VERSION} "
        "(see docs/tables.md).</p>"
    )
    return _page(title, "".join(parts), [_SCRIPT])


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
    ax.vline(base_value, Style("#555555", 1.0, "3 3"), text=f"configured {base_value:g}")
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
        label = ", ".join(
            f"{k}={s[k]:g}" if not isinstance(s[k], str) else f"{k}={s[k]}" for k in keys
        )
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
    failed = [r for r in results if r.error]
    best = best_points(summary)[:1]
    parts = [f"<h1>{esc(title)}</h1>"]
    grid = "; ".join(
        f"{esc(k)} ∈ {{{', '.join(esc(f'{v:g}' if not isinstance(v, str) else v) for v in dict.fromkeys(p[k] for p in points))}}}"
        for k in keys
    )
    parts.append(
        f"<p>{len(results) - len(failed)} log(s), each read once and audited at {len(points)} "
        f"grid point(s): {grid}. Counts are over all approaches; <i>missed</i>, <i>late</i> and "
        "<i>spurious</i> compare the recomputed gate with the recorded control (so a log whose "
        "vehicle ran the gate online at another threshold shows spurious or late revocations "
        "by construction); <i>hazards prevented</i>: recorded red-light crossings or gaps below "
        "g_min that the ERL-gated counterfactual avoids; ΔE: traction energy of the "
        "counterfactual minus the recorded drive, summed over the approaches the gate revokes "
        "(the counterfactual halts, so it is usually negative: the energy cost of restarting "
        "is not counted).</p>"
    )
    numeric = [k for k in keys if not isinstance(points[0][k], str)]
    if len(keys) == 1 and numeric:
        k = keys[0]
        parts.append(_sweep_lines(summary, k, float(getattr(cfg, k))))
        parts.append(_sweep_energy(summary, k))
    elif summary:
        parts.append(_sweep_scatter(summary, keys))
    head = (
        "<tr><th class='n'>#</th>"
        + "".join(f"<th class='n'>{esc(k)}</th>" for k in keys)
        + "<th class='n'>approaches</th><th class='n'>required</th><th class='n'>before bar</th>"
        "<th class='n'>missed</th><th class='n'>late</th><th class='n'>confirmed</th>"
        "<th class='n'>spurious</th><th class='n'>hazards recorded</th>"
        "<th class='n'>prevented</th><th class='n'>ΔE [kJ]</th><th class='n'>mean trigger [s]</th></tr>"
    )
    body = []
    for s in summary:
        cls = " class='best'" if best and s["point"] == best[0] else ""
        vals = "".join(
            f"<td class='n'>{esc(s[k] if isinstance(s[k], str) else f'{s[k]:g}')}</td>"
            for k in keys
        )
        body.append(
            f"<tr{cls}><td class='n'>{s['point']}</td>{vals}<td class='n'>{s['approaches']}</td>"
            f"<td class='n'>{s['required']}</td><td class='n'>{s['before_bar']}</td>"
            f"<td class='n'>{s['missed']}</td><td class='n'>{s['late']}</td>"
            f"<td class='n'>{s['confirmed']}</td><td class='n'>{s['spurious']}</td>"
            f"<td class='n'>{s['hazards_recorded']}</td><td class='n'>{s['hazards_prevented']}</td>"
            f"<td class='n'>{_fmt(s['energy_delta_kj'])}</td><td class='n'>{_fmt(s['mean_trigger_s'])}</td></tr>"
        )
    parts.append(f"<table id='sweep'><thead>{head}</thead><tbody>{''.join(body)}</tbody></table>")
    if best:
        parts.append(
            "<p class='muted'>Highlighted: the grid point with the fewest missed + late + spurious "
            "revocations (ties: more hazards prevented, then fewer revocations).</p>"
        )
    if failed:
        items = "".join(
            f"<li>{esc(r.path)}: <span class='err'>{esc(r.error)}</span></li>" for r in failed
        )
        parts.append(f"<h2>Logs that could not be read</h2><ul>{items}</ul>")
    parts.append(
        "<p class='muted'>Tables: <a href='sweep.parquet'>sweep.parquet</a> (one row per grid "
        "point), <a href='sweep_approaches.parquet'>sweep_approaches.parquet</a> (per grid point, "
        f"log and approach); fleet schema version {FLEET_SCHEMA_VERSION}.</p>"
    )
    return _page(title, "".join(parts))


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
