"""The paper's Fig. 2 for one approach: speed against the distance to go, with the
fallback's stopping envelope and the trajectory coloured by trust.
"""

from __future__ import annotations

import math

import numpy as np
from markupsafe import Markup

from erl_audit.result import (
    ApproachResult,
    AuditResult,
)
from erl_audit.wording import fmt_exact, fmt_num
from reports import svg
from reports.figures.common import S_STOPBAR, _Figure
from reports.format import _Clock, _col, _tick_at
from reports.svg import Axes, LegendItem, Style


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
        ax.legend.append(
            LegendItem(f"τ {fmt_num(lo, 2, [hi])}–{fmt_num(hi, 2, [lo])}", "line", Style(c, 4.0))
        )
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
    ).format(fmt_exact(t_r), fmt_exact(cfg.a_fallback_mps2))
    return _Figure(
        f"fig-adm-{ap.index + 1}",
        f"Admissibility, approach {ap.index + 1}",
        cap,
        Markup(ax.render()),
    )
