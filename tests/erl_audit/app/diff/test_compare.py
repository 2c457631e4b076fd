"""Comparing one matched log (:mod:`erl_audit.app.diff.compare`): values change only as
shown, findings matched by kind and overlapping interval. Hand-made records."""

from __future__ import annotations

from typing import Any

from erl_audit.app.diff.compare import compare_value, diff_findings
from tests.erl_audit.app.diff.conftest import NS


def _f(kind: str, sev: str, t0: float, t1: float, approach: int = 0) -> dict[str, Any]:
    return {
        "kind": kind,
        "severity": sev,
        "approach": approach,
        "t_start_ns": round(t0 * NS),
        "t_end_ns": round(t1 * NS),
        "t_start_s": t0,
        "t_end_s": t1,
        "sentence": "",
    }


def test_findings_match_by_kind_and_overlapping_interval() -> None:
    old = [
        _f("missed_revocation", "minor", 17.8, 30.0),
        _f("bound_violation", "minor", 4.7, 20.8),
        _f("bound_violation", "minor", 20.8, 20.9),
        _f("data_quality", "minor", 5.0, 5.0),  # an instant
    ]
    new = [
        _f("missed_revocation", "major", 13.5, 30.0),  # overlaps: severity changed
        _f("bound_violation", "minor", 4.7, 17.9),  # overlaps the first: moved
        _f("bound_violation", "minor", 17.9, 18.2),  # overlaps nothing left: added
        _f("data_quality", "minor", 5.0, 5.0),  # the same instant: unchanged
        _f("late_revocation", "major", 13.5, 17.8),  # a new kind
    ]
    got = [(c.status, c.kind) for c in diff_findings(old, new, 0)]
    assert sorted(got) == sorted(
        [
            ("severity", "missed_revocation"),
            ("moved", "bound_violation"),
            ("removed", "bound_violation"),
            ("added", "bound_violation"),
            ("added", "late_revocation"),
        ]
    )
    # [0, 10) and [10, 20) touch but do not overlap
    touching = diff_findings([_f("x", "minor", 0, 10)], [_f("x", "minor", 10, 20)], 0)
    assert sorted(c.status for c in touching) == ["added", "removed"]
    # the pair with the larger overlap wins: [0, 10) goes with [2, 12), not [9, 30)
    pairs = diff_findings(
        [_f("x", "minor", 0, 10)], [_f("x", "major", 9, 30), _f("x", "minor", 2, 12)], 0
    )
    moved = next(c for c in pairs if c.status == "moved")
    assert moved.new is not None and moved.new["t_start_s"] == 2


def test_values_change_only_when_they_differ_as_shown() -> None:
    # 0.4497 and 0.4503 both show as 0.450: no change is claimed
    assert compare_value("min_tau", "min τ", "", 3, 0.4497, 0.4503) is None
    c = compare_value("min_tau", "min τ", "", 3, 0.4494, 0.4506)
    assert c is not None and c.text == "0.449 → 0.451 (+0.002)" and c.delta == 0.002
    c = compare_value("trigger_s", "trigger", "s", -1, None, 13.5)
    assert c is not None and c.text == "N/A → 13.5 s" and c.delta is None
    c = compare_value("revocation_s", "first revocation", "s", -1, 17.8, 17.85)
    assert c is not None and c.text == "17.80 → 17.85 s (+0.05 s)"
    c = compare_value("gated_clearance_m", "gated clearance", "m", 1, -31.98, 4.96)
    assert c is not None and c.text == "−32.0 → 5.0 m (+37.0 m)"
