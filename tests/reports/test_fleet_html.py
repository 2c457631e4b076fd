"""The fleet index page: recorded outcome beside the gated one, one fleet row."""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path

from erl_audit.engine import audit
from erl_audit.output import result_dict
from erl_audit.simulate import simulate
from erl_audit.summary import summarize_audit
from reports.fleet_html import render_index


def _row(scenario: str, variant: str, vehicle: str | None = None) -> object:
    s = summarize_audit(
        result_dict(audit(simulate(scenario, variant))),
        path=f"/logs/{scenario}_{variant}.mcap",
        out_dir=Path("/out") / f"{scenario}_{variant}",
        outputs=("audit.json", "report.html"),
    )
    return s if vehicle is None else replace(s, vehicle_id=vehicle)


def _cells(page: str, log_id: str) -> list[str]:
    row = re.search(
        rf'<tr data-verdict="[A-Z]+" data-vehicle="[^"]*">(.*?{log_id}.*?)</tr>', page, re.S
    )
    assert row is not None
    return [
        re.sub(r"<[^>]+>", "", c).strip()
        for c in re.findall(r"<td[^>]*>(.*?)</td>", row.group(1), re.S)
    ]


def test_index_shows_the_recorded_outcome_beside_the_gated_one() -> None:
    s3 = _row("S3", "eco_only")
    page = render_index([s3])  # type: ignore[list-item]
    head = page[page.index('<table id="logs"') :]
    assert "recorded clearance [m]" in head and "gated clearance [m]" in head
    cells = _cells(page, "S3_eco_only")
    # S3 eco_only ran the red and came to rest 104.9 m past the bar (DESIGN Table I, recorded)
    assert "−104.9" in cells and "ran red" in cells
    # the tooltip of the outcome cells says both, labelled, in the wording engine's words
    tip = f"ERL-gated (counterfactual): clearance +{s3.clearance_m:.1f} m"  # type: ignore[attr-defined]
    assert f'title="recorded: clearance −104.9 m, ran red; {tip}"' in page
    assert any(c.startswith(f"{s3.clearance_m:.1f}") and "(counterfactual)" in c for c in cells)  # type: ignore[attr-defined]


def test_the_fleet_row_appears_once() -> None:
    rows = [_row("S3", "eco_only", "veh-1"), _row("S0", "eco_only", "")]
    page = render_index(rows)  # type: ignore[arg-type]
    rates = page[
        page.index('<table id="rates"') : page.index("</table>", page.index('<table id="rates"'))
    ]
    names = [re.sub(r"<[^>]+>", "", n) for n in re.findall(r"<tr><td>(.*?)</td>", rates)]
    assert names == ["all vehicles", "no vehicle id", "veh-1"]
