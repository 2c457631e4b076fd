"""The figures of the HTML report, one module per kind of figure (all inline SVG built
by :mod:`reports.svg`): :mod:`.motion` (positions, speed, gap to the lead), :mod:`.trust`
(residuals, trust, error against bound, integrity diagram), :mod:`.admissibility` (the
paper's Fig. 2 per approach), :mod:`.lanes` (availability and authority)."""

from __future__ import annotations

from collections.abc import Sequence

from erl_audit.result import AuditResult
from reports.figures.admissibility import _fig_admissibility
from reports.figures.common import _Figure
from reports.figures.lanes import _fig_availability
from reports.figures.motion import _fig_gap, _fig_positions, _fig_speed
from reports.figures.trust import _fig_error_bound, _fig_integrity, _fig_residuals, _fig_trust
from reports.narrative import _FindingRow


def report_figures(result: AuditResult, rows: Sequence[_FindingRow]) -> list[_Figure]:
    figs: list[_Figure | None] = [
        _fig_positions(result),
        _fig_speed(result),
        _fig_gap(result),
        _fig_residuals(result),
        _fig_trust(result, rows),
    ]
    figs.extend(_fig_admissibility(result, ap) for ap in result.approaches)
    figs.append(_fig_error_bound(result))
    figs.append(_fig_integrity(result))
    figs.append(_fig_availability(result, rows))
    return [f for f in figs if f is not None]
