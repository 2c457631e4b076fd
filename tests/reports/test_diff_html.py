"""diff.html without a browser: the report's CSP, one script, every log string escaped."""

from __future__ import annotations

import numpy as np
from markupsafe import escape

from erl_audit.app.diff.document import diff_document
from erl_audit.app.diff.result import diff_sets
from erl_audit.app.diff.sides import AuditSet, LogAudit
from reports.diff_html import Overlay, overlay_svg, render_diff_html
from reports.page import _SORT_JS, CSP
from tests.reports.conftest import PAYLOADS

NS = 1_000_000_000


def _approach(trigger: float | None, outcome: str) -> dict[str, object]:
    return {"approach": 0, "trigger_s": trigger, "revocation_s": trigger, "outcome": outcome}


def _finding(sentence: str, severity: str) -> dict[str, object]:
    return {
        "kind": "late_revocation",
        "severity": severity,
        "approach": 0,
        "t_start_ns": 13 * NS,
        "t_end_ns": 17 * NS,
        "t_start_s": 13.0,
        "t_end_s": 17.0,
        "sentence": sentence,
    }


def test_diff_page_escapes_log_strings_and_keeps_the_report_csp() -> None:
    name = "".join(PAYLOADS)
    old = LogAudit(
        name,
        name,
        f"/x/{name}",
        "f",
        "PASS",
        approaches=(_approach(None, "confirmed"),),
        findings=(),
        facts={"tool_version": name},
    )
    new = LogAudit(
        name,
        name,
        f"/x/{name}",
        "f",
        "REVIEW",
        approaches=(_approach(13.5, "late"),),
        findings=(_finding(name, "major"),),
        facts={"tool_version": "0.1.0"},
    )
    diff = diff_sets(AuditSet(name, "audit", (old,)), AuditSet(name, "audit", (new,)))
    doc = diff_document(diff)
    assert [r["rule"] for r in doc["logs"][0]["regressions"]] == [
        "verdict_worse",
        "new_finding_kind",
        "confirmed_now_missed",
    ]
    t = np.arange(0, 30, 0.1)
    ov = Overlay(
        "overlay-1-1", name, 0, t, np.exp(-t / 30), t, np.exp(-t / 25), 0.45, 0.5, 17.8, 13.5
    )
    html = render_diff_html(doc, [ov])
    assert f'content="{escape(CSP)}"' in html
    assert html.count("<script") == 1 and f"<script>{_SORT_JS}</script>" in html
    for p in PAYLOADS:
        if "<" in p or '"' in p:  # markup, raw nowhere
            assert p not in html, p
    assert 'href="javascript' not in html
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in html
    svg = overlay_svg(ov)
    assert (
        svg.count("<path") >= 4 and 'id="overlay-1-1-rev-old"' in svg and "old τ_safe = 0.45" in svg
    )
