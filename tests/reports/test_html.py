"""The HTML report: content (narrative with values), self-containment, escaping, figures."""

from __future__ import annotations

import base64
import dataclasses
import hashlib
import html
import re
import time
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from erl_audit.result import AuditResult
from reports import svg
from reports.figures.common import integrity_counts
from reports.html import render_report, write_report
from reports.page import _SORT_JS, CSP
from tests.reports.conftest import PAYLOADS, make_s3_result


class _Doc(HTMLParser):
    """Collects every start tag with its attributes, script bodies, text by element id."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.tags: list[tuple[str, dict[str, str | None]]] = []
        self.scripts: list[str] = []
        self._in_script = False
        self.ids: set[str] = set()
        self.text: list[str] = []
        self._stack: list[str] = []
        self.by_class: dict[str, list[str]] = {}
        self._cls_stack: list[tuple[str, int]] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        self.tags.append((tag, a))
        if a.get("id"):
            self.ids.add(str(a["id"]))
        if tag == "script":
            self._in_script = True
            self.scripts.append("")
        cls = a.get("class") or ""
        if tag in ("div", "p", "section", "td") and cls:
            self._cls_stack.append((cls, len(self.text)))
        elif tag in ("div", "p", "section", "td"):
            self._cls_stack.append(("", len(self.text)))

    def handle_endtag(self, tag: str) -> None:
        if tag == "script":
            self._in_script = False
        if tag in ("div", "p", "section", "td") and self._cls_stack:
            cls, start = self._cls_stack.pop()
            if cls:
                self.by_class.setdefault(cls, []).append("".join(self.text[start:]))

    def handle_data(self, data: str) -> None:
        if self._in_script:
            self.scripts[-1] += data
        else:
            self.text.append(data)


def _parse(page: str) -> _Doc:
    d = _Doc()
    d.feed(page)
    d.close()
    return d


def _plain(page: str) -> str:
    """The visible text of a page, whitespace collapsed, entities decoded."""
    body = re.sub(r"<(script|style)\b.*?</\1>", " ", page, flags=re.S)
    text = html.unescape(re.sub(r"<[^>]+>", " ", body))
    return re.sub(r"\s+", " ", text.replace("\u202f", " "))


@pytest.fixture(scope="module")
def s3_html(s3_result: AuditResult) -> str:
    return render_report(s3_result)


def test_narrative_names_cause_time_outcome_and_counterfactual(s3_html: str) -> None:
    doc = _parse(s3_html)
    narr = " ".join(doc.by_class["narr"]).replace("\u202f", " ")
    assert "Approach 1" in narr
    # what happened, when: seconds from the log start and absolute UTC
    assert "at 12.3 s (2024-06-01 12:00:12.300 UTC" in narr
    # why: the residual, the numbers behind it and its share (the fixture's attribution has
    # no look-back window, so no rule figures to state)
    assert (
        "the semantic residual (a signal-timing mismatch: the SPaT moved the green from 15.0 s "
        "to 25.0 s, timing mismatch 1.00), 87 % of r̄ at the onset"
    ) in narr
    # what the vehicle did
    assert "missed revocation" in narr
    assert "ran the red light" in narr
    assert "112.4 m past the stop bar (clearance −112.4 m)" in narr
    assert "61.2 kJ of traction energy" in narr
    # what the ERL-gated vehicle would have done instead
    assert "would have come to rest 15.0 m before the stop bar" in narr
    assert "using 45.8 kJ instead of 61.2 kJ" in narr
    assert "(−15.4 kJ, −25 %)" in narr
    assert narr.count("clearance +15.0 m") == 1  # said once, where the gated drive comes to rest
    assert "until 14.3 s = revocation + t_r" in narr


def test_header_names_the_spec_version_the_audit_ran(s3_result: AuditResult, s3_html: str) -> None:
    # the fixture's manifest is hand-built: the header shows whatever version it records
    version = s3_result.manifest["spec_version"]
    assert f"monitor spec v{version})" in s3_html
    assert "monitor spec v1.1)" in render_report(
        dataclasses.replace(s3_result, manifest={**s3_result.manifest, "spec_version": "1.1"})
    )


def test_metrics_side_by_side_and_key_times(s3_html: str) -> None:
    text = _plain(s3_html)
    assert "clearance to the stop bar (+: halted before it) −112.4 m +15.0 m" in text
    assert "traction energy 61.2 kJ 45.8 kJ" in text
    assert "ran the red YES no" in text
    assert "Table I trigger (τ < τ_safe before the bar) 12.3 s 12:00:12.300 UTC" in text
    assert "gated vehicle at rest 19.2 s 12:00:19.200 UTC" in text


def test_verdict_first_then_findings_figures_quality_manifest(s3_html: str) -> None:
    order = [
        s3_html.index('class="verdict FAIL"'),
        s3_html.index('id="approaches"'),
        s3_html.index('id="findings-table"'),
        s3_html.index('id="fig-positions"'),
        s3_html.index('id="fig-speed"'),
        s3_html.index('id="fig-residuals"'),
        s3_html.index('id="fig-trust"'),
        s3_html.index('id="fig-adm-1"'),
        s3_html.index('id="fig-integrity"'),
        s3_html.index('id="fig-availability"'),
        s3_html.index('id="data-quality"'),
        s3_html.index('id="manifest"'),
    ]
    assert order == sorted(order)


def test_every_finding_links_to_its_mark_in_a_figure(s3_result: AuditResult, s3_html: str) -> None:
    doc = _parse(s3_html)
    rows = [a for t, a in doc.tags if t == "tr" and (a.get("id") or "").startswith("finding-")]
    assert [r["id"] for r in rows] == [f"finding-{i + 1}" for i in range(len(s3_result.findings))]
    hrefs = [
        str(a["href"])[1:]
        for t, a in doc.tags
        if t == "a" and str(a.get("href", "")).startswith("#")
    ]
    assert all(h in doc.ids for h in hrefs), [h for h in hrefs if h not in doc.ids]
    kinds = [f.kind for f in s3_result.findings]
    mi = kinds.index("missed_revocation") + 1
    dq = kinds.index("data_quality") + 1
    assert f"fig-trust-f{mi}" in doc.ids and f"#fig-trust-f{mi}" in s3_html
    assert f"fig-availability-f{dq}" in doc.ids and f"#fig-availability-f{dq}" in s3_html
    # the marks link back to their rows
    assert f'<a href="#finding-{mi}"><g id="fig-trust-f{mi}"' in s3_html


def test_self_contained_strict_csp_and_hashed_script(s3_html: str) -> None:
    doc = _parse(s3_html)
    metas = [
        a for t, a in doc.tags if t == "meta" and a.get("http-equiv") == "Content-Security-Policy"
    ]
    assert len(metas) == 1 and metas[0]["content"] == CSP
    assert "default-src 'none'" in CSP and "img-src data:" in CSP
    digest = base64.b64encode(hashlib.sha256(_SORT_JS.encode()).digest()).decode()
    assert f"script-src 'sha256-{digest}'" in CSP
    assert doc.scripts == [_SORT_JS]  # the one script, byte for byte what the hash covers
    for tag, attrs in doc.tags:
        assert tag not in ("link", "img", "iframe", "object", "embed", "base")
        for k, v in attrs.items():
            assert not k.startswith("on")
            if k in ("src", "href") and v:
                assert v.startswith("#"), (tag, k, v)
    # nothing refers to the network (the SVG namespace URI is a name, not a fetch)
    urls = set(re.findall(r"https?://[^\s\"'<>]+", s3_html))
    assert urls <= {"http://www.w3.org/2000/svg"}
    assert "@import" not in s3_html and "@font-face" not in s3_html
    assert all(u.startswith("url(#") for u in re.findall(r"url\([^)]*\)", s3_html))


def test_figures_are_inline_svg_with_drawn_paths_and_decimation(s3_html: str) -> None:
    svgs = re.findall(r"<svg\b.*?</svg>", s3_html, flags=re.S)
    # positions, speed, residuals, trust, admissibility, error vs bound (the log has truth),
    # integrity, lanes; no gap figure: the log has no lead channel
    assert len(svgs) == 8
    assert 'id="fig-error"' in s3_html and 'id="fig-gap"' not in s3_html
    for s in svgs:
        assert len(re.findall(r'<path d="M', s)) >= 3
    # print-safe: no font smaller than 12 px inside the figures
    sizes = [float(x) for x in re.findall(r"font-size:([0-9.]+)px", s3_html)]
    assert min(sizes) >= 12.0


def test_integrity_counts_by_region() -> None:
    al = 10.0
    pe = np.array([1.0, 2.0, 5.0, 12.0, 3.0, 20.0, np.nan, 4.0])
    pl = np.array([2.0, 1.0, 9.0, 8.0, 11.0, 15.0, 3.0, np.inf])
    c = integrity_counts(pe, pl, al)
    # (1,2) nominal; (2,1) misleading; (5,9) nominal; (12,8) hazardous; (3,11), (20,15), (4,inf)
    # unavailable; the NaN error is not counted
    assert c == {"nominal": 2, "misleading": 1, "hazardously misleading": 1, "unavailable": 3}


def test_integrity_figure_counts_match_the_timeline(s3_result: AuditResult, s3_html: str) -> None:
    cfg = s3_result.config
    al = cfg.sigma_r_m * np.log(1 / cfg.tau_safe)
    c = integrity_counts(s3_result.timeline["error_m"], s3_result.timeline["bound_m"], al)
    assert sum(c.values()) == 300
    for name, k in c.items():
        assert f"{name}: {k}</text>" in s3_html


def test_injection_payloads_from_the_log_are_inert(hostile_result: AuditResult) -> None:
    page = render_report(hostile_result)
    doc = _parse(page)
    assert doc.scripts == [_SORT_JS]
    assert [t for t, _ in doc.tags].count("script") == 1
    for tag, attrs in doc.tags:
        assert tag not in ("img", "iframe")
        assert not any(k.startswith("on") for k in attrs), (tag, attrs)
    # svg elements are ours only: no <svg onload=...>
    assert all(
        set(a) <= {"xmlns", "viewbox", "width", "height", "role", "aria-label", "font-family", "id"}
        for t, a in doc.tags
        if t == "svg"
    )
    # the payloads are shown as text (escaped), in HTML and inside SVG text
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in page
    assert (
        "&#34;&gt;&lt;img src=x onerror=alert(1)&gt;" in page
        or "&quot;&gt;&lt;img src=x onerror=alert(1)&gt;" in page
    )
    svg_text = "".join(re.findall(r"<svg\b.*?</svg>", page, flags=re.S))
    assert "stop bar 150.0 m (&lt;/title&gt;&lt;script&gt;alert(2)&lt;/script&gt;)" in svg_text
    joined = "".join(doc.text)
    for p in PAYLOADS:
        assert p in joined  # visible as text
    assert "javascript:" not in "".join(str(a.get("href")) for t, a in doc.tags if t == "a")


def test_semantic_unavailable_note_and_no_integrity_without_truth() -> None:
    res = make_s3_result(with_spat=False, with_truth=False)
    page = render_report(res)
    assert 'id="semantic-unavailable"' in page
    assert "Semantic monitoring was unavailable" in page
    assert 'id="fig-integrity"' not in page
    assert 'id="fig-trust"' in page and 'id="fig-availability"' in page
    assert "channel absent" in page  # the SPaT lane says so


def test_data_quality_and_manifest_sections(s3_result: AuditResult, s3_html: str) -> None:
    text = _plain(s3_html)
    assert "GNSS had a gap of 1.5 s (15 fixes missing)." in text
    assert "gnss gap 15 minor 15 GNSS fixes missing (gap of 1.5 s) 5.0 6.5" in text
    assert "tool_version 0.1.0" in text
    assert "input.sha256 " + "ab" * 32 in text
    assert "gnss /vehicle/gnss/fix" in text  # channel map
    assert "tau_safe 0.45" in text and "sigma_r_m 15" in text  # config table


def test_write_report_creates_folders(tmp_path: Path, s3_result: AuditResult) -> None:
    out = write_report(s3_result, tmp_path / "out" / "S3_eco_only" / "report.html")
    assert out == tmp_path / "out" / "S3_eco_only" / "report.html"
    assert out.read_text(encoding="utf-8").startswith("<!DOCTYPE html>")


def test_one_hour_log_renders_fast_and_small() -> None:
    res = make_s3_result(duration_s=3600.0)
    assert len(res.timeline) == 36_000
    t0 = time.perf_counter()
    page = render_report(res)
    elapsed = time.perf_counter() - t0
    assert elapsed < 5.0
    assert len(page.encode()) < 1_500_000
    for d, rest in re.findall(r'<path d="([^"]*)"([^>]*)>', page):
        # a polyline: at most MAX_POINTS points; an area: two of them (upper and lower edge)
        limit = svg.MAX_POINTS if 'fill="none"' in rest else 2 * svg.MAX_POINTS
        assert d.count("L") < limit, rest


def test_decimate_minmax_keeps_spikes_order_and_gaps() -> None:
    x = np.arange(100_000, dtype=np.float64)
    y = np.zeros(100_000)
    y[12_345] = 7.0
    y[54_321] = -3.0
    y[70_000:71_000] = np.nan
    xd, yd = svg.decimate_minmax(x, y, 2000)
    assert len(xd) <= 2000
    assert np.nanmax(yd) == 7.0 and np.nanmin(yd) == -3.0
    assert xd[np.nanargmax(yd)] == 12_345.0
    assert np.all(np.diff(xd) >= 0)
    assert np.isnan(yd).any()  # the all-NaN buckets stay a gap
    small_x, _ = svg.decimate_minmax(x[:10], y[:10], 2000)
    assert len(small_x) == 10


def test_break_gaps_and_mask_runs() -> None:
    x, y = svg.break_gaps([0.0, 0.1, 0.2, 2.0, 2.1], [1, 2, 3, 4, 5], 0.5)
    assert np.isnan(y[3]) and len(x) == 6 and x[3] == pytest.approx(1.1)
    t = np.arange(10) * 0.1
    m = np.array([0, 1, 1, 0, 0, 1, 0, 1, 1, 1], bool)
    runs = np.array(svg.mask_runs(t, m))
    np.testing.assert_allclose(runs, [(0.1, 0.3), (0.5, 0.6), (0.7, 1.0)])
    merged = np.array(svg.mask_runs(t, m, min_gap=0.15))
    np.testing.assert_allclose(merged, [(0.1, 0.3), (0.5, 1.0)])


def test_nice_ticks() -> None:
    assert svg.nice_ticks(0, 30, 6) == [0, 5, 10, 15, 20, 25, 30]
    assert svg.nice_ticks(0, 1.05, 5) == pytest.approx([0, 0.25, 0.5, 0.75, 1.0])
    assert svg.esc('<a href="x">') == "&lt;a href=&quot;x&quot;&gt;"


SAMPLE_S3 = Path(__file__).resolve().parents[2] / "sample_logs" / "S3_eco_only.mcap"


@pytest.mark.skipif(not SAMPLE_S3.exists(), reason="sample_logs/S3_eco_only.mcap not generated yet")
def test_real_s3_sample_narrative() -> None:
    import readers
    from erl_audit.config import AuditConfig
    from erl_audit.engine import audit

    result = audit(readers.open_log(SAMPLE_S3), AuditConfig())
    ap = result.approaches[0]
    assert ap.trigger_ns is not None and ap.counterfactual is not None
    cf, rec = ap.counterfactual, ap.recorded
    assert cf.clearance_m is not None
    page = render_report(result)
    narr = " ".join(_parse(page).by_class["narr"]).replace("\u202f", " ")
    trig = f"{result.seconds(ap.trigger_ns):.1f} s"
    assert abs(float(trig[:-2]) - 12.3) <= 0.5  # Table I row S3
    assert f"at {trig} (" in narr
    assert "the semantic residual" in narr and "timing mismatch" in narr
    assert "the SPaT moved the green from 15.0 s to 25.0 s" in narr
    # config table: max_age 0 is "auto", resolved on the log's 10 Hz GNSS to
    # max(0.5 s, 1.5 × 0.1 s) = 0.5 s and said so
    assert "max_age_gnss_s 0 (auto: 0.50 s for this log)" in _plain(page)
    assert "a missed revocation" in narr
    assert "ran the red light" in narr and rec.ran_red
    assert f"{cf.clearance_m:.1f} m before the stop bar (clearance {cf.clearance_m:+.1f} m)" in narr
    assert (
        f"using {cf.energy_traction_kj:.1f} kJ instead of {rec.energy_traction_kj:.1f} kJ" in narr
    )
    assert abs(cf.clearance_m - 15.0) <= 5.0 and abs(cf.energy_traction_kj - 45.8) <= 4.6


def _as_2d(res: AuditResult) -> AuditResult:
    """The fixture turned into a 2-D log without a route (positions on a 30° line)."""
    from dataclasses import replace as dc_replace

    from erl_audit.evidence import build_evidence
    from erl_audit.model import DriveLog
    from tests.reports.conftest import make_s3_log_result

    src, _ = make_s3_log_result()
    c, s_ = np.cos(np.pi / 6), np.sin(np.pi / 6)
    chans: dict[str, dict[str, np.ndarray]] = {}
    for name, tb in src.channels.items():
        cols = {k: np.asarray(v) for k, v in tb.items()}
        if "s_m" in cols:
            s = cols.pop("s_m")
            cols["x_m"], cols["y_m"] = s * c, s * s_
        chans[name] = cols
    log = DriveLog(chans, dc_replace(src.meta, route=None), src.quality)
    s_hat = np.asarray(res.timeline["s_hat_m"], dtype=np.float64)
    nan = np.full(len(s_hat), np.nan)
    tl = res.timeline.with_columns(
        x_hat_m=s_hat * c, y_hat_m=s_hat * s_, s_hat_m=nan, dist_to_go_m=nan
    )
    aps = tuple(dc_replace(a, stop_bar=None) for a in res.approaches)
    ev = build_evidence(log, res.config, tl.t_ns, (None,))
    return dc_replace(res, evidence=ev, timeline=tl, approaches=aps)


def test_two_d_log_gets_a_plan_view_and_no_admissibility_figure(s3_result: AuditResult) -> None:
    page = render_report(_as_2d(s3_result))
    assert "Positions, plan view (local ENU)" in page
    assert 'id="fig-adm-1"' not in page
    assert "Approach 1 — no stop bar" in page
    assert 'id="fig-trust"' in page and 'id="fig-integrity"' in page


def test_empty_timeline_still_renders(s3_result: AuditResult) -> None:
    from dataclasses import replace as dc_replace

    empty = s3_result.timeline.take(np.zeros(len(s3_result.timeline), dtype=bool))
    page = render_report(dc_replace(s3_result, timeline=empty, approaches=()))
    assert "The audit produced no ticks" in page
    assert "<svg" not in page


def test_gap_figure_exactly_when_the_log_has_a_lead() -> None:
    from erl_audit.artifacts import roundtrip
    from erl_audit.engine import audit
    from erl_audit.simulate import simulate

    res = roundtrip(audit(simulate("S5", "eco_only")))  # a braking lead
    page = render_report(res)
    assert 'id="fig-gap"' in page
    m = res.approaches[0].recorded.min_gap_m
    assert m is not None and f"minimum {m:.1f} m" in page  # the metric table's minimum
    assert f"g_min = {res.config.g_min_m:g} m" in page
    no_lead = render_report(roundtrip(audit(simulate("S3", "eco_only"))))
    assert 'id="fig-gap"' not in no_lead


def test_error_bound_figure_exactly_when_truth_exists() -> None:
    assert 'id="fig-error"' in render_report(make_s3_result())
    assert 'id="fig-error"' not in render_report(make_s3_result(with_truth=False))


def test_semantic_unavailable_is_said_once(s3_result: AuditResult) -> None:
    from dataclasses import replace as dc_replace

    note = "The log has no SPaT channel: semantic monitoring was unavailable (s = 0)."
    res = dc_replace(s3_result, semantic_available=False, notes=(note,))
    page = render_report(res)
    assert page.lower().count("semantic monitoring was unavailable") == 1


def test_tau_in_the_narrative_never_rounds_onto_tau_safe(s3_result: AuditResult) -> None:
    # τ = 0.4497 at the revocation: to two decimals it would read "0.45", equal to τ_safe
    f = next(f for f in s3_result.findings if f.kind == "missed_revocation")
    f2 = dataclasses.replace(f, evidence={**f.evidence, "tau": 0.4497})
    res = dataclasses.replace(
        s3_result, findings=tuple(f2 if g is f else g for g in s3_result.findings)
    )
    narr = " ".join(_parse(render_report(res)).by_class["narr"])
    assert "τ = 0.4497 (below τ_safe 0.45)" in narr or "τ = 0.4497" in narr
    assert "τ = 0.45," not in narr and "τ = 0.450" not in narr
