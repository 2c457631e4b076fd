"""``diff.html``: the self-contained page of ``erl-audit diff`` (what changed between two
audits of the same logs), in the style of the audit report.

The page is rendered from the ``diff.json`` document and, for every changed approach whose
two timelines exist, an :class:`Overlay` of the two trust traces (old and new τ against
τ_safe, both revocation times marked). It shares the report's stylesheet
and page frame (:func:`reports.page.render_page`: the one stylesheet, the one sort/filter
script and the one Content-Security-Policy, no network).
Every string from a log goes through jinja2's autoescaping or :func:`reports.svg.esc`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from markupsafe import Markup

from erl_audit.wording import fmt_exact, fmt_num
from reports import svg
from reports.figures.common import S_TAU, S_TAU_SAFE
from reports.page import render_page
from reports.svg import Axes, Style

F64 = npt.NDArray[np.float64]

__all__ = ["Overlay", "overlay_svg", "render_diff_html", "write_diff_html"]

#: the old trace is wide and light, drawn under the new one: where they coincide it shows
#: as a grey halo around the black line
S_TAU_OLD = Style("#a6a6a6", 5.0, "", 0.9)
S_TAU_SAFE_OLD = Style("#e08214", 1.6, "3 3")
S_REV_OLD = Style("#7f7f7f", 1.2, "2 3")
S_REV_NEW = Style("#000000", 1.2, "5 3")

#: the page's banner for the diff's worst status (classes of the report's verdict box)
BANNER = {
    "regression": ("FAIL", "REGRESSION", "At least one regression (see the rule in the README)."),
    "changed": ("REVIEW", "CHANGED", "Verdicts or triggers changed, without a regression."),
    "other": ("PASS", "CHANGED", "Only metrics, findings or manifests changed."),
    "same": ("PASS", "NO CHANGE", "Every matched log is unchanged."),
}


@dataclass(frozen=True)
class Overlay:
    """The two trust traces of one approach (seconds since the log start)."""

    elem_id: str
    log: str
    approach: int
    t_old: F64
    tau_old: F64
    t_new: F64
    tau_new: F64
    tau_safe_old: float | None
    tau_safe_new: float | None
    revocation_old_s: float | None
    revocation_new_s: float | None


def _tau_at(t: F64, tau: F64, at: float) -> float:
    if not len(t):
        return math.nan
    i = int(np.clip(np.searchsorted(t, at, side="right") - 1, 0, len(t) - 1))
    return float(tau[i])


def overlay_svg(ov: Overlay) -> str:
    """Old and new τ of one approach against τ_safe, with both revocation times."""
    ts = [x for x in (ov.t_old, ov.t_new) if len(x)]
    lo = min((float(x[0]) for x in ts), default=0.0)
    hi = max((float(x[-1]) for x in ts), default=1.0)
    ax = Axes(
        x_domain=(lo, max(hi, lo + 1e-3)),
        y_domain=(0.0, 1.05),
        title=f"Trust τ, approach {ov.approach + 1}: old and new audit",
        x_label="time since the log start [s]",
        y_label="τ",
        svg_id=ov.elem_id,
        height=300,
    )
    same_bar = ov.tau_safe_old == ov.tau_safe_new
    if ov.tau_safe_new is not None:
        new = fmt_exact(ov.tau_safe_new)
        text = f"τ_safe = {new}" if same_bar else f"new τ_safe = {new}"
        ax.hline(ov.tau_safe_new, S_TAU_SAFE, label=text, text=text)
    if ov.tau_safe_old is not None and not same_bar:
        ax.hline(
            ov.tau_safe_old, S_TAU_SAFE_OLD, label=f"old τ_safe = {fmt_exact(ov.tau_safe_old)}"
        )
    ax.line(*svg.break_gaps(ov.t_old, ov.tau_old, 1.0), S_TAU_OLD, label="old τ")
    ax.line(*svg.break_gaps(ov.t_new, ov.tau_new, 1.0), S_TAU, label="new τ")
    both = [x for x in (ov.revocation_old_s, ov.revocation_new_s) if x is not None]
    for which, at, t, tau, style, shape in (
        ("old", ov.revocation_old_s, ov.t_old, ov.tau_old, S_REV_OLD, "square"),
        ("new", ov.revocation_new_s, ov.t_new, ov.tau_new, S_REV_NEW, "diamond"),
    ):
        if at is None:
            continue
        shown = fmt_num(at, 1, both)  # old and new read apart when they differ
        ax.vline(at, style, label=f"{which} revocation")
        ax.marker(
            at,
            _tau_at(t, tau, at),
            shape=shape,
            fill=style.stroke,
            title=f"{which} audit: first recomputed revocation at {shown} s",
            text=f"{which} {shown} s",
            elem_id=f"{ov.elem_id}-rev-{which}",
        )
    if np.array_equal(ov.t_old, ov.t_new) and np.array_equal(
        ov.tau_old, ov.tau_new, equal_nan=True
    ):
        ax.text(ax.left + 8, ax.bottom - 8, "the two τ traces coincide", data=False)
    return ax.render(aria_label=f"old and new trust of {ov.log}, approach {ov.approach + 1}")


def _cell(v: Any) -> str:
    """A manifest value exactly as recorded ("(none)": not recorded)."""
    return "(none)" if v is None else str(v)


def render_diff_html(doc: Mapping[str, Any], overlays: Sequence[Overlay] = ()) -> str:
    """The page for one ``diff.json`` document."""
    summary = doc["summary"]
    worst = next((s for s in BANNER if summary.get(s)), "same")
    if worst == "same" and (summary["only_old"] or summary["only_new"]):
        worst = "other"
    figs: dict[tuple[str, int], Markup] = {
        (o.log, o.approach): Markup(overlay_svg(o)) for o in overlays
    }
    changed = [lg for lg in doc["logs"] if lg["listed"]]
    details = []
    for n, lg in enumerate(changed):
        aps = []
        for a in lg["approaches"]:
            if not a["changed"]:
                continue
            aps.append(
                {
                    "index": a["index"],
                    "present": a["present"],
                    "changes": a["changes"],
                    "findings": a["findings"],
                    "figure": figs.get((lg["name"], a["index"])),
                }
            )
        common = {c["text"] for c in doc["common_manifest"]}
        own = [c for c in lg["manifest"] if c["text"] not in common]
        details.append({"id": f"log-{n + 1}", "log": lg, "approaches": aps, "manifest": own})
    banner_cls, banner_word, banner_line = BANNER[worst]
    html: str = render_page(
        "diff.html.j2",
        page_class="diff",
        title=f"erl-audit diff — {doc['old']['spec']} → {doc['new']['spec']}",
        doc=doc,
        summary=summary,
        banner_cls=banner_cls,
        banner_word=banner_word,
        banner_line=banner_line,
        details=details,
        regs=[(d, r) for d in details for r in d["log"]["regressions"]],
        shared_only=sum(1 for lg in doc["logs"] if lg["status"] == "other" and not lg["listed"]),
        notes=list(dict.fromkeys([*doc["old"]["notes"], *doc["new"]["notes"]])),
        cell=_cell,
    )
    return html


def write_diff_html(doc: Mapping[str, Any], overlays: Sequence[Overlay], path: str | Path) -> Path:
    """Write :func:`render_diff_html` to ``path`` (parent folders created)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(render_diff_html(doc, overlays), encoding="utf-8")
    return p
