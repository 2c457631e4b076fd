"""The fleet record of one audit (erl_audit/summary.py): the headline figures, the recorded
outcome beside the gated one, and the recorded hazard read from the findings."""

from __future__ import annotations

from pathlib import Path

import pytest

import readers
from erl_audit.config import AuditConfig
from erl_audit.engine import audit
from erl_audit.output import result_dict
from erl_audit.summary import LogSummary, summarize_audit

SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"


def _summary(name: str) -> tuple[LogSummary, dict[str, object]]:
    res = audit(readers.open_log(SAMPLES / f"{name}.mcap"), AuditConfig())
    d = result_dict(res)
    return summarize_audit(d, path=SAMPLES / f"{name}.mcap", out_dir=Path("out") / name), d


def test_s3_eco_only_shows_the_recorded_red_run_beside_the_gated_clearance() -> None:
    s, _ = _summary("S3_eco_only")
    # the recorded drive: bar at 150 m along track, it drove on to 254.9 m through the red
    assert s.recorded_clearance_m == pytest.approx(-104.9, abs=0.05)
    assert s.recorded_ran_red is True
    # the gated figure is the counterfactual's (Table I: +15.0 m paper, 15.3 m here)
    assert s.gated_from == "counterfactual"
    assert s.clearance_m == pytest.approx(15.3, abs=0.05)
    assert s.verdict == "FAIL"
    assert s.approaches[0]["recorded_hazard"] is True


def test_s6_erl_gated_recorded_hazard_is_the_finding_and_never_pass() -> None:
    s, d = _summary("S6_erl_gated")
    kinds = [f["kind"] for f in d["findings"]]  # type: ignore[attr-defined]
    assert "recorded_hazard" in kinds
    assert s.verdict != "PASS"
    assert s.recorded_min_gap_m is not None and s.recorded_min_gap_m < 5.0  # g_min
    assert s.approaches[0]["recorded_hazard"] is True
    assert s.approaches[0]["n_recorded_hazard"] == kinds.count("recorded_hazard")


def test_nominal_drive_has_no_recorded_hazard() -> None:
    s, d = _summary("S0_erl_gated")
    assert all(f["kind"] != "recorded_hazard" for f in d["findings"])  # type: ignore[attr-defined]
    assert s.approaches[0]["recorded_hazard"] is False
    assert s.recorded_ran_red is False
