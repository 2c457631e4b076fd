"""Figures of the monitor: the residual by component, trust with its thresholds and the
findings, the position error against its bound, and the integrity (Stanford) diagram.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from markupsafe import Markup

from erl_audit.findings import bound_classes
from erl_audit.result import (
    AUTH_FALLBACK,
    AUTH_MANUAL,
    AuditResult,
    IntegrityClass,
)
from erl_audit.wording import count_words, fmt_exact, fmt_num
from reports import svg
from reports.figures.common import (
    S_TAU,
    S_TAU_ADM,
    S_TAU_SAFE,
    S_TRUTH,
    SEVERITY_COLORS,
    _decorate_time,
    _Figure,
    _finding_strips,
    _has_truth,
    _strip_rows_needed,
    _time_axes,
    integrity_counts,
    revocation_markers,
    time_frame,
)
from reports.format import _col, _tick_at
from reports.narrative import _FindingRow
from reports.svg import Axes, LegendItem, Style


def _fig_residuals(result: AuditResult) -> _Figure:
    cfg = result.config
    _, tl, n, t = time_frame(result)
    pos, sem, inter = (_col(tl, c, n) for c in ("r_bar_pos_m", "r_bar_sem_m", "r_bar_int_m"))
    thr = cfg.alert_limit_m
    total = np.nan_to_num(pos) + np.nan_to_num(sem) + np.nan_to_num(inter)
    r_raw = _col(tl, "r_m", n)
    hi_raw = float(np.nanpercentile(r_raw, 99.5)) if np.isfinite(r_raw).any() else 0.0
    _, hi = svg.finite_range(
        total,
        include=[0.0, thr * 1.15, min(hi_raw, 3 * max(float(np.nanmax(total)) if n else thr, thr))],
        pad=0.04,
    )
    ax = _time_axes(
        result, "fig-residuals", "Residual r̄ by component (stacked)", ("r̄ [m]", 0.0, hi)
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
    ax.hline(
        thr, S_TAU_SAFE, label="τ = τ_safe level", text=f"σ_r·ln(1/τ_safe) = {fmt_num(thr, 1)} m"
    )
    cap = Markup(
        "The EMA-smoothed residual r̄ split into its shares (they add up to r̄ because the EMA is "
        "linear): positional (blue, solid), semantic (orange, hatched), interaction (green, dotted). "
        "Above the red dashed line r̄ = σ_r·ln(1/τ_safe) trust is below τ_safe. The thin grey line is "
        "the raw residual r."
    )
    return _Figure("fig-residuals", "Residual components", cap, Markup(ax.render()))


def _fig_trust(result: AuditResult, rows: Sequence[_FindingRow]) -> _Figure:
    cfg = result.config
    clock, tl, n, t = time_frame(result)
    tau = _col(tl, "tau", n)
    tau_adm = _col(tl, "tau_adm", n)
    skip = ("data_quality", "configuration")
    strip_rows = _strip_rows_needed(result, None, skip)
    ax = _time_axes(
        result,
        "fig-trust",
        "Trust τ, thresholds and authority",
        ("τ", 0.0, 1.05),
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
    ax.hline(cfg.tau_safe, S_TAU_SAFE, label="τ_safe", text=f"τ_safe = {fmt_exact(cfg.tau_safe)}")
    ax.line(*svg.break_gaps(t, tau, 1.0), S_TAU, label="trust τ")
    revocation_markers(ax, result, tau, labelled=True)
    for ap in result.approaches:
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


#: the error figure's bands, one per integrity class of the core (findings.bound_classes)
#: (class, fill, legend label, colour and meaning in the caption)
_ERROR_BANDS: tuple[tuple[IntegrityClass, str, str, str], ...] = (
    ("misleading", "#fdb863", "misleading", "orange: misleading, the error within AL"),
    (
        "hazardously_misleading",
        "#d7191c",
        "hazardously misleading",
        "red: hazardously misleading, the bound below AL and the error beyond it",
    ),
    (
        "misleading_while_unavailable",
        "#8c6d46",
        "error > bound ≥ AL",
        "brown: the bound already at or above AL",
    ),
)


def _fig_error_bound(result: AuditResult) -> _Figure | None:
    """Position error against the trust bound and the alert limit over time (where truth
    exists)."""
    if not _has_truth(result):
        return None
    cfg = result.config
    _, tl, n, t = time_frame(result)
    pe = _col(tl, "error_m", n)
    pl = _col(tl, "bound_m", n)
    al = cfg.alert_limit_m
    top = max(float(np.nanpercentile(pe, 99.5)) if np.isfinite(pe).any() else 0.0, al) * 1.35
    ax = _time_axes(
        result,
        "fig-error",
        "Position error, trust bound and alert limit",
        ("[m]", 0.0, top),
        height=280,
    )
    px_s = 1.0 / max(ax.px_per_x(), 1e-9)
    flags = bound_classes(pe, pl, al)  # the core's classes: the bands are the counted ticks
    for cls, fill, label, _ in _ERROR_BANDS:
        ax.vbands(svg.mask_runs(t, flags[cls], px_s), fill=fill, opacity=0.55, label=label)
    ax.hline(
        al, S_TAU_SAFE, label="alert limit AL", text=f"AL = σ_r·ln(1/τ_safe) = {fmt_num(al, 1)} m"
    )
    ax.line(
        *svg.break_gaps(t, np.minimum(pl, top * 10), 1.0),
        Style("#000000", 1.6, "6 3"),
        label="trust bound σ_r·ln(1/τ)",
    )
    ax.line(*svg.break_gaps(t, pe, 1.0), S_TRUTH, label="position error |truth − belief|")
    bands = "; ".join(
        f"{words}, {count_words(int(np.count_nonzero(flags[cls])), 'tick')}"
        for cls, _, _, words in _ERROR_BANDS
    )
    cap = Markup(
        "The true position error (purple) and the trust-implied bound σ_r·ln(1/τ) (black dashes) "
        "per tick, with the alert limit AL = {} m (red dashes, the bound at τ = τ_safe). Bands "
        "where the error exceeded the bound, as counted in the findings: {}."
    ).format(fmt_num(al, 1), bands)
    return _Figure("fig-error", "Error and bound", cap, Markup(ax.render()))


def _fig_integrity(result: AuditResult) -> _Figure | None:
    if not _has_truth(result):
        return None
    cfg = result.config
    tl = result.timeline
    n = len(tl)
    pe = _col(tl, "error_m", n)
    pl = _col(tl, "bound_m", n)
    al = cfg.alert_limit_m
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
    ax.hline(al, S_TAU_SAFE, text=f"AL = σ_r·ln(1/τ_safe) = {fmt_num(al, 1)} m")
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
        fmt_num(al, 1),
        total,
        counts["nominal"],
        counts["misleading"],
        counts["hazardously misleading"],
        counts["unavailable"],
    )
    return _Figure("fig-integrity", "Integrity diagram", cap, Markup(ax.render()))
