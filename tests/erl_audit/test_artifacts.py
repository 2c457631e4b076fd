"""An audit loaded back from its artifacts is the audit (what the reports render)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from erl_audit.artifacts import load_result, roundtrip
from erl_audit.engine import audit
from erl_audit.output import audit_json, write_core_outputs
from erl_audit.simulate import simulate


def test_loaded_audit_equals_the_written_one(tmp_path: Path) -> None:
    res = audit(simulate("S5", "eco_only"))
    folder = write_core_outputs(res, tmp_path)
    assert {p.name for p in folder.iterdir()} == {
        "audit.json",
        "timeline.parquet",
        "evidence.parquet",
    }
    back = load_result(folder)
    # same audit.json bytes: every approach, finding and the manifest survive the trip
    assert audit_json(back) == audit_json(res)
    assert back.config == res.config
    for name, col in res.timeline.items():
        np.testing.assert_array_equal(np.asarray(back.timeline[name]), np.asarray(col))
    assert back.evidence.stop_bars == res.evidence.stop_bars
    # the in-memory round trip the audit renders from equals the files
    assert audit_json(roundtrip(res)) == audit_json(back)
