"""Figures of the motion: positions (along the route, or a plan view for 2-D logs), speed,
and the gap to the lead vehicle.
"""

from __future__ import annotations

import numpy as np
from markupsafe import Markup

from erl_audit.model import StopBar
from erl_audit.result import (
    AuditResult,
)
from erl_audit.wording import fmt_exact, fmt_num
from reports import svg
from reports.figures.common import (
    S_BELIEF,
    S_GNSS,
    S_LEAD,
    S_LIDAR,
    S_STOPBAR,
    S_TAU_SAFE,
    S_TRUTH,
    _decorate_time,
    _Figure,
    _gap_step,
    _position_of,
    _Series,
    _time_axes,
    revocation_markers,
    time_frame,
)
from reports.format import _Clock, _col
from reports.svg import Axes, Style


def _fig_positions(result: AuditResult) -> _Figure | None:
    clock, tl, n, t = time_frame(result)
    log = result.evidence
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
    bars = log.stop_bars
    lo, hi = svg.finite_range(*vals, include=[b.s_m for b in bars])
    ax = _time_axes(result, "fig-positions", "Positions along the route", ("s [m]", lo, hi))
    _decorate_time(ax, result)
    # drawn bottom to top: GNSS fixes, the belief, LiDAR, truth (thin lines over the dots)
    if gnss is not None:
        ax.dots(gnss.t_s, gnss.v, fill=S_GNSS.stroke, r=1.5, label="GNSS fixes")
    x, y = svg.break_gaps(t, s_hat, 1.0)
    ax.line(x, y, S_BELIEF, label="belief ŝ (audited)")
    if lidar is not None:
        series.append(("LiDAR", lidar, S_LIDAR, "line"))
    if truth is not None:
        series.append(("truth", truth, S_TRUTH, "line"))
    for name, sr, style, _ in series:
        x, y = svg.break_gaps(sr.t_s, sr.v, _gap_step(sr.t_s))
        ax.line(x, y, style, label=name)
    for b in bars:
        ax.hline(b.s_m, S_STOPBAR, label="stop bar", text=_bar_label(b))
    cap = Markup(_positions_caption(gnss is not None, lidar is not None, truth is not None, True))
    return _Figure("fig-positions", "Positions", cap, Markup(ax.render()))


def _bar_label(b: StopBar) -> str:
    name = b.name.strip()
    generic = name.lower() in ("", "stop bar", "stopbar", "stop_bar")
    return f"stop bar {fmt_num(b.s_m, 1)} m" + ("" if generic else f" ({name})")


def _positions_caption(gnss: bool, lidar: bool, truth: bool, one_d: bool) -> str:
    bits = ["the audited belief" + (" ŝ" if one_d else "") + " (solid black)"]
    if gnss:
        bits.append("GNSS fixes (orange squares)")
    if lidar:
        bits.append("the LiDAR localizer (green dashed)")
    if truth:
        bits.append("truth (purple, drawn on top)")
    head = "Along-track positions: " if one_d else "Plan view of the 2-D positions: "
    text = head + ", ".join(bits)
    if one_d:
        text += " and the stop bar (red long dashes). Grey bands: the recomputed gate has revoked eco authority."
    else:
        text += "."
    return text


def _fig_plan_view(result: AuditResult) -> _Figure | None:
    log = result.evidence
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
    order = {"gnss": 0, "lidar": 2, "truth": 3}
    idx = svg.stride(n, svg.MAX_POINTS)
    drawn_belief = False
    for name, x, y, style in sorted(chans, key=lambda c: order[c[0]]):
        if name != "gnss" and not drawn_belief:
            ax.line(xs[idx], ys[idx], S_BELIEF, label="belief (audited)", max_points=10**9)
            drawn_belief = True
        k = svg.stride(len(x), svg.MAX_POINTS)
        if name == "gnss":
            ax.dots(x, y, fill=style.stroke, label="GNSS fixes")
        else:
            label = "LiDAR" if name == "lidar" else name
            ax.line(x[k], y[k], style, label=label, max_points=10**9)
    if not drawn_belief:
        ax.line(xs[idx], ys[idx], S_BELIEF, label="belief (audited)", max_points=10**9)
    names = {c[0] for c in chans}
    cap = Markup(_positions_caption("gnss" in names, "lidar" in names, "truth" in names, False))
    return _Figure("fig-positions", "Positions", cap, Markup(ax.render()))


def _fig_speed(result: AuditResult) -> _Figure:
    clock, tl, n, t = time_frame(result)
    u = _col(tl, "u_mps", n)
    lead = result.evidence.get("lead")
    truth = result.evidence.get("truth")
    vals = [u]
    lead_s = None
    if lead is not None:
        lead_s = _Series(clock.arr(lead.t_ns), lead.f("lead_speed_mps"))
        vals.append(lead_s.v)
    truth_s = None
    if truth is not None and "speed_mps" in truth and np.isfinite(truth.f("speed_mps")).any():
        truth_s = _Series(clock.arr(truth.t_ns), truth.f("speed_mps"))
    lo, hi = svg.finite_range(*vals, include=[0.0])
    ax = _time_axes(result, "fig-speed", "Speed", ("u [m/s]", min(lo, 0.0), hi), height=260)
    _decorate_time(ax, result)
    if lead_s is not None:
        ax.line(
            *svg.break_gaps(lead_s.t_s, lead_s.v, _gap_step(lead_s.t_s)), S_LEAD, label="lead speed"
        )
    ax.line(*svg.break_gaps(t, u, 1.0), S_BELIEF, label="ego speed u")
    if truth_s is not None:  # dashed on top, so that both show where they agree
        ax.line(
            *svg.break_gaps(truth_s.t_s, truth_s.v, _gap_step(truth_s.t_s)),
            Style(S_TRUTH.stroke, 2.0, "5 3", 0.9),
            label="truth speed",
        )
    revocation_markers(ax, result, u, labelled=False)
    bits = ["Ego speed from odometry (solid black)"]
    if lead_s is not None:
        bits.append("the lead vehicle's speed where tracked (pink dash-dot)")
    if truth_s is not None:
        bits.append("the true speed (purple dashes, on top)")
    cap = Markup(
        ", ".join(bits) + ". Grey bands: authority revoked by the recomputed gate."
    )  # only the lines drawn are named
    return _Figure("fig-speed", "Speed", cap, Markup(ax.render()))


def _fig_gap(result: AuditResult) -> _Figure | None:
    """The gap to the lead over time, against g_min (whenever the log has a lead channel)."""
    lead = result.evidence.get("lead")
    if lead is None or not len(lead):
        return None
    cfg = result.config
    clock = _Clock(result.start_ns)
    t = clock.arr(lead.t_ns)
    gap = lead.f("gap_m")
    g_min = cfg.g_min_m
    _, hi = svg.finite_range(gap, include=[0.0, g_min * 1.6])
    ax = _time_axes(result, "fig-gap", "Gap to the lead vehicle", ("gap [m]", 0.0, hi), height=260)
    _decorate_time(ax, result)
    x0, x1 = ax.x0, ax.x1
    band = np.array([x0, x1, x1, x0]), np.array([0.0, 0.0, g_min, g_min])
    ax.polygon(*band, fill="#d7191c", opacity=0.12, label="closer than g_min")
    ax.hline(g_min, S_TAU_SAFE, label="g_min", text=f"g_min = {fmt_exact(g_min)} m")
    ax.line(*svg.break_gaps(t, gap, _gap_step(t)), S_LEAD, label="gap to the lead")
    for ap in result.approaches:
        m = ap.recorded.min_gap_m
        inside = (lead.t_ns >= ap.t_start_ns) & (lead.t_ns < ap.t_end_ns) & np.isfinite(gap)
        if m is None or not inside.any():
            continue
        k = int(np.flatnonzero(inside)[int(np.argmin(gap[inside]))])
        ax.marker(
            float(t[k]),
            float(gap[k]),
            shape="circle",
            size=4,
            title=f"minimum gap, approach {ap.index + 1}: {fmt_num(m, 1, [g_min])} m at {clock.both(int(lead.t_ns[k]))}",
            text=f"minimum {fmt_num(m, 1, [g_min])} m",
        )
    cap = Markup(
        "The recorded gap to the lead vehicle (pink dash-dot) against the minimum gap g_min = {} m "
        "(red dashes; the shaded band is closer than g_min). The dot marks each approach's "
        "minimum gap, the value in the metric table. Grey bands: authority revoked by the "
        "recomputed gate."
    ).format(fmt_exact(g_min))
    return _Figure("fig-gap", "Gap to the lead", cap, Markup(ax.render()))
