"""The HTML report in headless Chromium: opens cleanly, offline, with every figure drawn.

Uses Debian's /usr/bin/chromium through playwright's Python API (no browser download).
The report audited is the S3 eco_only sample log (``sample_logs/S3_eco_only.*`` when it
exists, else the same log simulated in memory) through the real pipeline. Screenshots are
saved under ``test-artifacts/`` in the repository root (gitignored).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from erl_audit.result import AuditResult
from reports.html import write_report

CHROMIUM = Path("/usr/bin/chromium")
REPO = Path(__file__).resolve().parents[2]
ARTIFACTS = REPO / "test-artifacts"
ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]

pytestmark = [
    pytest.mark.skipif(
        not CHROMIUM.exists(), reason="Debian's chromium is not installed at /usr/bin/chromium"
    ),
    pytest.mark.slow,
]
SAMPLE_LOGS = sorted((REPO / "sample_logs").glob("*.mcap"))
#: a real recording (a 2-D robot drive without SPaT or lead), audited when it is present
HUSKY = REPO.parent / "shared" / "data" / "real" / "husky_ros2" / "husky_parking_lot.mcap"


def _sample_result(scenario: str = "S3", variant: str = "eco_only") -> AuditResult:
    from erl_audit.config import AuditConfig
    from erl_audit.engine import audit

    for ext in (".mcap", ""):
        path = REPO / "sample_logs" / f"{scenario}_{variant}{ext}"
        if path.exists():
            import readers

            return audit(readers.open_log(path), AuditConfig())
    from erl_audit.simulate import simulate

    return audit(simulate(scenario, variant), AuditConfig())


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), args=ARGS)
        try:
            yield b
        finally:
            b.close()


class _Watch:
    def __init__(self, page: Any) -> None:
        self.console: list[str] = []
        self.errors: list[str] = []
        self.requests: list[str] = []
        self.dialogs: list[str] = []
        page.on("console", lambda m: self.console.append(f"{m.type}: {m.text}"))
        page.on("pageerror", lambda e: self.errors.append(str(e)))
        page.on("request", lambda r: self.requests.append(r.url))

        def _dialog(d: Any) -> None:
            self.dialogs.append(d.message)
            d.dismiss()

        page.on("dialog", _dialog)


def _open(browser: Any, path: Path) -> tuple[Any, Any, _Watch]:
    ctx = browser.new_context(viewport={"width": 1100, "height": 900}, offline=True)
    page = ctx.new_page()
    w = _Watch(page)
    page.goto(path.as_uri(), wait_until="load")
    page.wait_for_timeout(200)
    return ctx, page, w


def test_s3_report_opens_offline_with_every_figure(browser: Any, tmp_path: Path) -> None:
    result = _sample_result("S3")
    path = write_report(result, tmp_path / "S3_eco_only" / "report.html")
    ctx, page, w = _open(browser, path)
    try:
        assert w.errors == []
        assert [c for c in w.console if c.startswith(("error", "warning"))] == []
        assert w.requests == [path.as_uri()]
        assert page.locator(".verdict .word").inner_text() == "FAIL"
        rows = page.locator("#findings-table tbody tr")
        assert rows.count() == len(result.findings) > 0
        ids = [
            "fig-positions",
            "fig-speed",
            "fig-residuals",
            "fig-trust",
            "fig-adm-1",
            "fig-integrity",
            "fig-availability",
        ]
        for fid in ids:
            svg = page.locator(f"svg#{fid}")
            assert svg.count() == 1, fid
            box = svg.bounding_box()
            assert box is not None and box["width"] > 600 and box["height"] > 200, (fid, box)
            n_paths = svg.evaluate(
                "s => Array.from(s.querySelectorAll('path')).filter(p => p.getTotalLength() > 20).length"
            )
            assert n_paths >= 3, (fid, n_paths)
        # the narrative names the semantic residual and the missed revocation
        narr = page.locator(".narr").first.inner_text()
        assert "semantic" in narr and "missed revocation" in narr and "12.3" in narr
        # sorting works (the hashed inline script ran under the CSP): sort by severity
        page.locator("#findings-table th", has_text="severity").click()
        first = page.locator("#findings-table tbody tr td:nth-child(3)").first.inner_text()
        assert first.strip() in ("info", "minor")
        page.locator("#findings-table th", has_text="severity").click()
        first = page.locator("#findings-table tbody tr td:nth-child(3)").first.inner_text()
        assert first.strip() == "critical"
        # a finding's link highlights its mark in the trust figure
        link = page.locator("#findings-table a[href^='#fig-trust-f']").first
        target = str(link.get_attribute("href"))[1:]
        link.click()
        opacity = page.evaluate(
            "id => getComputedStyle(document.getElementById(id).querySelector('rect.hl')).fillOpacity",
            target,
        )
        assert float(opacity) > 0.1
        assert w.requests == [path.as_uri()]
        ARTIFACTS.mkdir(exist_ok=True)
        page.goto(path.as_uri())
        page.screenshot(path=str(ARTIFACTS / "report_S3_eco_only.png"), full_page=True)
        page.emulate_media(media="print")
        page.screenshot(path=str(ARTIFACTS / "report_S3_eco_only_print.png"), full_page=True)
        assert w.errors == [] and w.dialogs == []
    finally:
        ctx.close()


def test_hostile_strings_fire_no_dialog(
    browser: Any, tmp_path: Path, hostile_result: AuditResult
) -> None:
    path = write_report(hostile_result, tmp_path / "hostile" / "report.html")
    ctx, page, w = _open(browser, path)
    try:
        page.wait_for_timeout(300)
        assert w.dialogs == []
        assert w.errors == []
        assert w.requests == [path.as_uri()]
        assert page.locator("script").count() == 1
        assert page.locator("img, iframe").count() == 0
        assert (
            page.evaluate(
                "() => Array.from(document.querySelectorAll('*')).filter("
                "e => Array.from(e.attributes).some(a => a.name.startsWith('on'))).length"
            )
            == 0
        )
        assert "<script>alert(1)</script>" in page.locator("h1").inner_text()
        ARTIFACTS.mkdir(exist_ok=True)
        page.screenshot(path=str(ARTIFACTS / "report_hostile.png"), full_page=False)
    finally:
        ctx.close()


@pytest.mark.slow
def test_diff_page_opens_offline_with_the_overlays(
    browser: Any, tmp_path: Path, sample_audits: tuple[Path, Path]
) -> None:
    """``erl-audit diff`` of the sample logs at τ_safe 0.45 and 0.5: diff.html opens with no
    console error and no request, and every overlay draws both trust traces and both
    revocation times."""
    import json

    from erl_audit.app import cli

    out = tmp_path / "diff"
    assert cli.main(["diff", *map(str, sample_audits), "-o", str(out)]) == 1
    doc = json.loads((out / "diff.json").read_text(encoding="utf-8"))
    path = out / "diff.html"
    ctx, page, w = _open(browser, path)
    try:
        assert w.errors == []
        assert [c for c in w.console if c.startswith(("error", "warning"))] == []
        assert w.requests == [path.as_uri()]
        assert page.locator(".verdict .word").inner_text() == "REGRESSION"
        changed = [lg for lg in doc["logs"] if lg["listed"]]
        assert page.locator("#changed-table tbody tr").count() == len(changed) > 0
        # one overlay per changed approach (every sample log has one approach and a timeline)
        figs = page.locator("svg[id^='overlay-']")
        assert figs.count() == sum(1 for lg in changed for a in lg["approaches"] if a["changed"])
        for i in range(figs.count()):
            svg = figs.nth(i)
            box = svg.bounding_box()
            assert box is not None and box["width"] > 600 and box["height"] > 200
            n_paths = svg.evaluate(
                "s => Array.from(s.querySelectorAll('path')).filter(p => p.getTotalLength() > 20).length"
            )
            assert n_paths >= 4  # old τ, new τ, τ_safe, a revocation line
        # the S1 figure marks both revocation times (one per audit)
        s1 = next(lg for lg in changed if lg["name"] == "S1_eco_only")
        n = changed.index(s1) + 1
        for which in ("old", "new"):
            assert page.locator(f"#overlay-{n}-1-rev-{which}").count() == 1
        # sorting works under the CSP (the report's hashed script ran)
        page.locator("#changed-table th", has_text="log").click()
        first = page.locator("#changed-table tbody tr td:nth-child(1)").first.inner_text()
        assert first == min(lg["name"] for lg in changed)
        ARTIFACTS.mkdir(exist_ok=True)
        page.screenshot(path=str(ARTIFACTS / "diff_sample.png"), full_page=False)
        assert w.requests == [path.as_uri()] and w.dialogs == []
    finally:
        ctx.close()


#: every text box of every figure (client rectangles: rotated labels too) and the figure's
#: plot frame; a pair of overlapping boxes, or a box the frame's edge runs through, is a hit
_COLLISIONS_JS = """() => {
  const hits = [];
  document.querySelectorAll('svg[id^="fig-"]').forEach(svg => {
    const boxes = [];
    svg.querySelectorAll('text').forEach(t => {
      const r = t.getBoundingClientRect();
      if (t.textContent.trim() && r.width > 0 && r.height > 0)
        boxes.push({l: r.left, t: r.top, r: r.right, b: r.bottom, s: t.textContent});
    });
    for (let i = 0; i < boxes.length; i++)
      for (let j = i + 1; j < boxes.length; j++) {
        const a = boxes[i], c = boxes[j];
        const ox = Math.min(a.r, c.r) - Math.max(a.l, c.l);
        const oy = Math.min(a.b, c.b) - Math.max(a.t, c.t);
        if (ox > 1 && oy > 1) hits.push(svg.id + ': "' + a.s + '" on "' + c.s + '"');
      }
    const frame = svg.querySelector('rect[fill="none"][stroke="#000"]');
    if (!frame) return;
    const f = frame.getBoundingClientRect();
    boxes.forEach(a => {
      const acrossH = [f.top, f.bottom].some(y => a.t + 1 < y && y < a.b - 1) &&
        a.r > f.left && a.l < f.right;
      const acrossV = [f.left, f.right].some(x => a.l + 1 < x && x < a.r - 1) &&
        a.b > f.top && a.t < f.bottom;
      if (acrossH || acrossV) hits.push(svg.id + ': "' + a.s + '" struck by the plot frame');
    });
  });
  return hits;
}"""


@pytest.fixture(scope="module")
def sample_reports(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    from erl_audit.app.cli import main

    out = tmp_path_factory.mktemp("reports")
    logs = [*SAMPLE_LOGS, *([HUSKY] if HUSKY.exists() else [])]
    args = ["audit", *map(str, logs), "-o", str(out), "--no-rrd", "--fail-on", "never"]
    assert main(args) == 0
    return sorted(out.glob("*/report.html"))


def test_no_two_figure_labels_overlap_on_any_sample_report(
    browser: Any, sample_reports: list[Path]
) -> None:
    assert len(sample_reports) >= len(SAMPLE_LOGS) > 0
    hits: list[str] = []
    for path in sample_reports:
        ctx, page, _ = _open(browser, path)
        try:
            hits += [f"{path.parent.name}: {h}" for h in page.evaluate(_COLLISIONS_JS)]
        finally:
            ctx.close()
    assert hits == []


def test_printed_index_keeps_its_columns_and_a_legible_fail(
    browser: Any, sample_reports: list[Path]
) -> None:
    index = sample_reports[0].parents[1] / "index.html"
    ctx = browser.new_context(
        viewport={"width": 700, "height": 1000}, offline=True
    )  # A4 text width
    try:
        page = ctx.new_page()
        page.goto(index.as_uri(), wait_until="load")
        page.emulate_media(media="print")
        table = page.locator("table#logs")
        # every column inside the page: nothing cut off on the right
        overflow = table.evaluate(
            "t => t.getBoundingClientRect().right - document.body.clientWidth"
        )
        assert overflow <= 0.5
        # FAIL keeps its colour as text (browsers do not print backgrounds by default)
        rgb = page.locator("td.v-FAIL").first.evaluate("c => getComputedStyle(c).color")
        r, g, b = (int(x) for x in rgb[rgb.index("(") + 1 : rgb.index(")")].split(",")[:3])
        assert r > 120 and g < 60 and b < 60  # red on white, not white on a dropped background
    finally:
        ctx.close()


_SPLIT_WORDS_JS = """() => {
  // a word split over two lines ("verd" / "ict") has more than one client rect
  const split = [];
  document.querySelectorAll('table#logs th, table#logs td.n, table#rates th').forEach(cell => {
    const walker = document.createTreeWalker(cell, NodeFilter.SHOW_TEXT);
    for (let node = walker.nextNode(); node; node = walker.nextNode()) {
      const re = /\\S+/g;
      let m;
      while ((m = re.exec(node.data)) !== null) {
        const range = document.createRange();
        range.setStart(node, m.index);
        range.setEnd(node, m.index + m[0].length);
        if (range.getClientRects().length > 1) split.push(m[0]);
      }
    }
  });
  return split;
}"""


def test_index_on_screen_breaks_no_header_or_number_inside_a_word(
    browser: Any, sample_reports: list[Path]
) -> None:
    index = sample_reports[0].parents[1] / "index.html"
    ctx = browser.new_context(viewport={"width": 1280, "height": 900}, offline=True)
    try:
        page = ctx.new_page()
        page.goto(index.as_uri(), wait_until="load")
        assert page.evaluate(_SPLIT_WORDS_JS) == []
        overflow = page.locator("table#logs").evaluate(
            "t => t.getBoundingClientRect().right - document.documentElement.clientWidth"
        )
        assert overflow <= 0.5
    finally:
        ctx.close()
