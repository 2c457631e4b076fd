"""The diff of two sides (:mod:`erl_audit.app.diff.result`): which logs changed, worst first,
and the manifest change every log shares reported once."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import pytest

from erl_audit import __version__
from erl_audit.app.diff.result import STATUSES
from tests.conftest import TAU_SAFE_NEW
from tests.erl_audit.app.diff.conftest import Audited, RunDiff


def _triggers(aud: dict[str, Any]) -> list[int | None]:
    return [a["trigger_ns"] for a in aud["approaches"]]


@pytest.mark.slow
def test_diff_lists_exactly_the_logs_whose_verdict_or_trigger_changed(
    audited: Audited, run_diff: RunDiff, tmp_path: Path
) -> None:
    old, new = audited.old, audited.new
    assert sorted(old) == sorted(new) and len(old) == 40
    want = {
        k
        for k in old
        if old[k]["verdict"] != new[k]["verdict"] or _triggers(old[k]) != _triggers(new[k])
    }
    assert want, "the two configurations should change some decisions"
    code, printed, doc = run_diff(audited.old_dir, audited.new_dir, tmp_path / "d")
    assert doc["summary"]["matched"] == 40
    assert doc["summary"]["matched_by"]["fingerprint"] == 40
    assert all(lg["old"]["key"] == lg["new"]["key"] for lg in doc["logs"])
    assert set(doc["decision_changed"]) == want
    assert {lg["name"] for lg in doc["logs"] if lg["decision_changed"]} == want
    # the printed table: one row per listed log, in the document's order, worst first
    listed = [lg["name"] for lg in doc["logs"] if lg["listed"]]
    assert want <= set(listed)
    rows = [
        line.split()[0] for line in printed.splitlines() if line.split()[:1] in [[k] for k in old]
    ]
    assert rows == listed
    ranks = [STATUSES.index(lg["status"]) for lg in doc["logs"]]
    assert ranks == sorted(ranks)
    # the configuration change is reported once, for every log
    assert doc["common_manifest"] == [
        {
            "field": "config.tau_safe",
            "label": "config.tau_safe",
            "old": 0.45,
            "new": TAU_SAFE_NEW,
            "delta": None,
            "text": f"config.tau_safe 0.45 → {TAU_SAFE_NEW}",
        }
    ]
    assert code == 1  # --fail-on regression (the default)


@pytest.mark.slow
def test_mismatched_tool_versions_are_reported(
    audited: Audited, run_diff: RunDiff, tmp_path: Path
) -> None:
    one = tmp_path / "S3_eco_only"
    shutil.copytree(audited.old_dir / "S3_eco_only", one)
    aud = json.loads((one / "audit.json").read_text(encoding="utf-8"))
    aud["manifest"]["tool_version"] = "0.0.1"
    (one / "audit.json").write_text(json.dumps(aud), encoding="utf-8")
    code, printed, doc = run_diff(one, audited.old_dir / "S3_eco_only", tmp_path / "d")
    assert code == 0  # a different tool version alone is no regression
    (lg,) = doc["logs"]
    assert lg["status"] == "other"
    assert [(c["field"], c["old"], c["new"]) for c in lg["manifest"]] == [
        ("tool_version", "0.0.1", __version__)
    ]
    assert f"tool_version 0.0.1 → {__version__}" in printed
    # with one log the change is shared by every log: printed once, the log counted, not listed
    assert not lg["listed"] and doc["common_manifest"] == lg["manifest"]
    assert "1 log differs only in the manifest changes every log shares" in printed


def test_the_cli_imports_the_diffs_arguments_only() -> None:
    """The CLI adds the diff's parser to every run: it imports none of the diff's working
    modules (they load when a diff runs)."""
    import subprocess
    import sys

    code = (
        "import sys; import erl_audit.app.cli\n"
        "print(sorted(m for m in sys.modules if m.startswith('erl_audit.app.diff.')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["['erl_audit.app.diff.arguments']"]
