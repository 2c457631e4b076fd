"""audit.json fields of schema 2 (issue 11): the effective availability window per sensor,
the approach's number and audited signal, the integrity tick counts, the stops."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from erl_audit.config import AuditConfig
from erl_audit.engine import audit
from erl_audit.model import DriveLog
from erl_audit.output import SCHEMA_VERSION, audit_json
from tests.erl_audit.conftest import lead_table, make_log, spat_table, times

CFG = AuditConfig()


def _lead_log() -> DriveLog:
    # a 1 Hz lead (samples at 0, 1, …, 10 s) far ahead, GNSS at 10 Hz
    return make_log(
        duration_s=10,
        speed=10.0,
        belief=lambda x: 10 * x,
        gnss=lambda x: 10 * x,
        bar_s_m=200.0,
        extra={
            "lead": lead_table(times(10, 1), 80.0, 10.0, 0.0),
            "spat": spat_table(times(10, 1), "green"),
        },
    )


def test_effective_max_age_is_recorded_resolved() -> None:
    a = json.loads(audit_json(audit(_lead_log(), CFG)))
    assert a["schema_version"] == SCHEMA_VERSION == "2"
    # "auto": max(0.5 s, 1.5 × the median period): 1.5 s for the 1 Hz lead, 0.5 s for 10 Hz GNSS
    assert a["sensors"]["lead"] == {
        "max_age_ns": 1_500_000_000,
        "max_age_s": 1.5,
        "max_age_rule": "auto",
        "available_fraction": 1.0,
    }
    assert a["sensors"]["gnss"]["max_age_s"] == 0.5
    assert a["sensors"]["gnss"]["max_age_rule"] == "auto"


def test_configured_max_age_and_its_availability() -> None:
    res = audit(_lead_log(), CFG.with_values(max_age_lead_s=0.5))
    lead = res.sensors["lead"]
    assert (lead.max_age_ns, lead.rule) == (500_000_000, "configured")
    # ticks k = 0 … 100 (0.1 s); the latest 1 Hz sample is (k mod 10)·0.1 s old, available
    # while younger than 0.5 s: k mod 10 ∈ {0, …, 4}, 10·5 + 1 (k = 100) = 51 of 101 ticks
    assert lead.available_fraction == pytest.approx(51 / 101)
    # the approach's availability reads the same mask (one approach over the whole log)
    assert res.approaches[0].availability["lead"] == pytest.approx(51 / 101)
    assert res.approaches[0].availability["gnss"] == 1.0


def test_approach_number_signal_and_counts() -> None:
    a = json.loads(audit_json(audit(_lead_log(), CFG)))
    ap = a["approaches"][0]
    assert (ap["index"], ap["number"]) == (0, 1)
    assert ap["signal"] == {"group": 1, "chosen_by": "stop_bar"}
    assert a["integrity_ticks"] == {
        "misleading": 0,
        "hazardously_misleading": 0,
        "misleading_while_unavailable": 0,
        "evaluated": 0,  # no truth
    }
    # 10 m/s throughout: no halt, so no stops and no rest
    assert ap["recorded"]["stops"] == []
    assert ap["recorded"]["stopped"] is False


@pytest.mark.parametrize("row_group", [1_000, 7, 10**9])
def test_evidence_written_by_row_groups_is_the_whole_table_written_at_once(
    row_group: int, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """evidence.parquet written one row group's rows at a time holds the bytes of the whole
    evidence table written with that row-group size (several groups, a last partial one,
    a single group)."""
    import pyarrow.parquet as pq

    from erl_audit import output
    from erl_audit.evidence import evidence_table

    res = audit(_lead_log(), CFG)
    assert len(res.evidence.samples) > 2 * 7  # more than one group of 7
    monkeypatch.setattr(output, "EVIDENCE_ROW_GROUP", row_group)
    got = output.write_evidence_parquet(res, tmp_path / "by_groups.parquet")
    want = tmp_path / "whole.parquet"
    pq.write_table(evidence_table(res.evidence), want, compression="zstd", row_group_size=row_group)
    assert got.read_bytes() == want.read_bytes()
    n_groups = -(-len(res.evidence.samples) // row_group)
    assert pq.ParquetFile(got).metadata.num_row_groups == n_groups
