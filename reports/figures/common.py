"""What every figure of the report shares: line styles, the figure record, the time axes
with the revocation bands, finding strips, and the integrity counts.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from markupsafe import Markup

from erl_audit.findings import bound_classes
from erl_audit.model import Table
from erl_audit.result import (
    AUTH_FALLBACK,
    AuditResult,
)
from erl_audit.wording import fmt_utc
from reports import svg
from reports.format import F64, _Clock, _tick_at
from reports.narrative import _FindingRow
from reports.svg import Axes, Style

S_BELIEF = Style("#000000", 2.0)


S_GNSS = Style("#d95f02", 1.2, "1.5 3")


S_LIDAR = Style("#1b9e77", 1.6, "7 3")


S_TRUTH = Style("#7570b3", 2.2, "", 0.9)


S_STOPBAR = Style("#b2182b", 1.6, "10 4")


S_TAU = Style("#000000", 2.0)


S_TAU_SAFE = Style("#b2182b", 1.6, "8 4")


S_TAU_ADM = Style("#2166ac", 1.8, "2 2.5")


S_APPROACH = Style("#555555", 1.0, "3 5")


S_TRIGGER = Style("#000000", 1.2, "4 3")


S_THIN = Style("#444444", 1.0, "", 0.7)


S_LEAD = Style("#e7298a", 1.6, "5 2 1 2")


SEVERITY_COLORS = {"info": "#6c6c6c", "minor": "#1f78b4", "major": "#e08214", "critical": "#b2182b"}


@dataclass
class _Figure:
    id: str
    title: str
    caption: Markup
    svg: Markup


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
    svg_id: str,
    title: str,
    y: tuple[str, float, float],
    height: int = 300,
    extra_top: int = 0,
) -> Axes:
    """The axes of a figure over the log's time: ``y`` is (label, low, high)."""
    y_label, y_domain = y[0], (y[1], y[2])
    clock = _Clock(result.start_ns)
    t = clock.arr(result.timeline.t_ns) if len(result.timeline) else np.zeros(1)
    t_end = max(float(t[-1]) if len(t) else 1.0, clock.s(result.end_ns))
    return Axes(
        x_domain=(0.0, max(t_end, 1e-3)),
        y_domain=y_domain,
        title=title,
        x_label=f"time since the log start [s] (t = 0 at {fmt_utc(result.start_ns)})",
        x_title=f"log start {fmt_utc(result.start_ns)}",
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
        ax.strip(
            a,
            b,
            y,
            color=SEVERITY_COLORS.get(f.severity, "#000000"),
            text=f"F{row.n}",
            href=f"#{row.id}",
            elem_id=f"{target}-f{row.n}",
            title=f"F{row.n} {f.kind} ({f.severity}), {row.t0}–{row.t1} s: {f.sentence}",
        )
    return n_rows


def _strip_rows_needed(
    result: AuditResult, kinds_in: Iterable[str] | None, kinds_out: Iterable[str] = ()
) -> int:
    want = set(kinds_in) if kinds_in is not None else None
    skip = set(kinds_out)
    k = sum(1 for f in result.findings if (want is None or f.kind in want) and f.kind not in skip)
    return min(k, 4) if k else 0


def _has_truth(result: AuditResult) -> bool:
    e = result.timeline.get("error_m")
    return e is not None and bool(np.isfinite(np.asarray(e, dtype=np.float64)).any())


def time_frame(result: AuditResult) -> tuple[_Clock, Table, int, F64]:
    """What every time figure starts from: the log clock, the timeline, its tick count and
    its tick times in seconds from the log start."""
    clock = _Clock(result.start_ns)
    tl = result.timeline
    return clock, tl, len(tl), clock.arr(tl.t_ns)


def revocation_markers(ax: Axes, result: AuditResult, y: F64, *, labelled: bool) -> None:
    """A diamond on ``y`` (one value per tick) at each approach's recomputed revocation;
    ``labelled``: with its time as the label and an id (``trust-rev-<approach number>``)."""
    clock, tl, _, _ = time_frame(result)
    for ap in result.approaches:
        if ap.revocation_ns is None:
            continue
        ax.marker(
            clock.s(ap.revocation_ns),
            float(y[_tick_at(tl, ap.revocation_ns)]),
            title=f"recomputed revocation, approach {ap.number}: {clock.both(ap.revocation_ns)}",
            text=f"revocation {clock.label(ap.revocation_ns)}" if labelled else "revocation",
            elem_id=f"trust-rev-{ap.number}" if labelled else "",
        )


def integrity_counts(
    error_m: npt.ArrayLike, bound_m: npt.ArrayLike, alert_limit_m: float
) -> dict[str, int]:
    """Stanford-diagram region counts: nominal (PE ≤ PL < AL), misleading (PL < PE ≤ AL),
    hazardously misleading (PL < AL < PE), unavailable (PL ≥ AL). Misleading and hazardously
    misleading are the core's classes (:func:`erl_audit.findings.bound_classes`, with its
    float-noise tolerance), so the diagram counts what audit.json and the findings count."""
    pe = np.asarray(error_m, dtype=np.float64)
    pl = np.asarray(bound_m, dtype=np.float64)
    ok = np.isfinite(pe) & ~np.isnan(pl)
    cls = bound_classes(pe, pl, alert_limit_m)
    unavailable = int(np.count_nonzero(ok & (pl >= alert_limit_m)))
    mis = int(np.count_nonzero(cls["misleading"]))
    hm = int(np.count_nonzero(cls["hazardously_misleading"]))
    return {
        "nominal": int(np.count_nonzero(ok)) - unavailable - mis - hm,
        "misleading": mis,
        "hazardously misleading": hm,
        "unavailable": unavailable,
    }
