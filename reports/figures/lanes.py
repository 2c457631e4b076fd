"""The sensor availability and authority lanes."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
from markupsafe import Markup

from erl_audit.result import (
    AUTH_ECO,
    AUTH_FALLBACK,
    AUTH_MANUAL,
    AuditResult,
)
from erl_audit.wording import fmt_exact, fmt_utc
from reports import svg
from reports.figures.common import _Figure, _finding_strips, _strip_rows_needed, time_frame
from reports.format import _col
from reports.narrative import _FindingRow
from reports.svg import Axes, Style


def _fig_availability(result: AuditResult, rows: Sequence[_FindingRow]) -> _Figure:
    cfg = result.config
    clock, tl, n, t = time_frame(result)
    log = result.evidence
    lanes: list[tuple[str, list[tuple[npt.NDArray[np.bool_], str, str, str]]]] = []
    dark = "#3a3a3a"
    for name, col, chan in (("GNSS", "delta_gnss_m", "gnss"), ("LiDAR", "delta_lidar_m", "lidar")):
        if log.get(chan) is None:  # not in the log: "channel absent", not "never available"
            lanes.append((name, []))
            continue
        lanes.append((name, [(np.isfinite(_col(tl, col, n)), dark, "", "available")]))
    for name, flag in (("SPaT", "spat_available"), ("lead", "lead_available")):
        avail = log.get(flag)
        if avail is not None:
            lanes.append((name, [(np.asarray(avail["active"], dtype=bool), dark, "", "available")]))
        elif name == "SPaT":
            lanes.append(("SPaT", []))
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
        x_label=f"time since the log start [s] (t = 0 at {fmt_utc(result.start_ns)})",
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
        ax.hline(float(i), Style("#cccccc", 1.0))
    _finding_strips(ax, result, rows, "fig-availability", ("data_quality",))
    cap = Markup(
        "Where each input was usable at the audit ticks: GNSS and LiDAR where their latest valid sample "
        "was fresh enough to give an innovation; SPaT where its latest message was at most {} s old; "
        "the lead while tracked; the recorded control mode and the recomputed ERL authority (solid: eco, "
        "hatched: fallback). Strips on top: data-quality findings."
    ).format(fmt_exact(cfg.stale_after_s))
    return _Figure("fig-availability", "Availability", cap, Markup(ax.render()))
