"""The regression rule (:mod:`erl_audit.app.diff.regressions`), checked against the README's
rule applied by hand to the two sets of ``audit.json`` files."""

from __future__ import annotations

import json
import shutil
from collections import Counter
from pathlib import Path
from typing import Any

import pytest

from erl_audit.app import cli, exit_codes
from tests.conftest import SAMPLES
from tests.erl_audit.app.diff.conftest import NS, RANK, Audited, RunDiff


def _expected_regressions(old: dict[str, Any], new: dict[str, Any]) -> Counter[tuple[str, int]]:
    """The README's regression rule applied to two audit.json dictionaries, by hand."""
    out: Counter[tuple[str, int]] = Counter()
    if RANK[new["verdict"]] > RANK[old["verdict"]]:
        out["verdict_worse", -1] += 1
    for k in {f["approach"] for f in new["findings"]}:
        had = {f["kind"] for f in old["findings"] if f["approach"] == k}
        fresh = {
            f["kind"]
            for f in new["findings"]
            if f["approach"] == k and f["severity"] != "info" and f["kind"] not in had
        }
        out["new_finding_kind", k] += len(fresh)
    tol_ns = new["manifest"]["config"]["revocation_tolerance_s"] * NS
    for a, b in zip(old["approaches"], new["approaches"], strict=True):
        k = a["index"]
        if a["trigger_ns"] is not None and b["trigger_ns"] is None:
            out["trigger_gone", k] += 1
        elif a["trigger_ns"] is not None and b["trigger_ns"] - a["trigger_ns"] > tol_ns:
            out["trigger_later", k] += 1
        if a["outcome"] == "confirmed" and b["outcome"] in ("missed", "late"):
            out["confirmed_now_missed", k] += 1
    return +out


@pytest.mark.slow
def test_regressions_are_the_rule_applied_by_hand(
    audited: Audited, run_diff: RunDiff, tmp_path: Path
) -> None:
    _, _, doc = run_diff(audited.old_dir, audited.new_dir, tmp_path / "d")
    for lg in doc["logs"]:
        k = lg["name"]
        got = Counter((r["rule"], r["approach"]) for r in lg["regressions"])
        assert got == _expected_regressions(audited.old[k], audited.new[k]), k
    n_reg = sum(len(lg["regressions"]) for lg in doc["logs"])
    assert doc["summary"]["regressions"] == n_reg > 0


@pytest.mark.slow
def test_s1_pre_bar_revocation_is_a_regression(
    audited: Audited, run_diff: RunDiff, tmp_path: Path
) -> None:
    old, new = audited.old, audited.new
    s1 = [k for k in old if old[k]["manifest"]["input"]["scenario"] == "S1"]
    assert len(s1) == 4
    _, printed, doc = run_diff(audited.old_dir, audited.new_dir, tmp_path / "d")
    logs = {lg["name"]: lg for lg in doc["logs"]}
    for k in s1:
        # the premise, from the audit.json files: no trigger at 0.45, one before the bar at 0.5
        (a_old,), (a_new,) = old[k]["approaches"], new[k]["approaches"]
        assert a_old["trigger_ns"] is None and a_new["trigger_ns"] is not None
        lg = logs[k]
        assert lg["status"] == "regression" and lg["decision_changed"]
        trig = next(c for c in lg["approaches"][0]["changes"] if c["field"] == "trigger_s")
        assert trig["old"] is None and trig["new"] == a_new["trigger_s"]
        assert trig["text"] == f"N/A → {a_new['trigger_s']:.1f} s"
        assert RANK[new[k]["verdict"]] > RANK[old[k]["verdict"]]
        assert "verdict_worse" in {r["rule"] for r in lg["regressions"]}
        # the printed row: the trigger appearing, and the regression named
        row = next(line for line in printed.splitlines() if line.startswith(f"{k} "))
        assert f"N/A→{a_new['trigger_s']:.1f}" in row
        assert f"verdict {old[k]['verdict']}→{new[k]['verdict']}" in row


@pytest.mark.slow
def test_a_log_that_fails_in_the_new_audit_is_a_regression(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], run_diff: RunDiff
) -> None:
    logs = tmp_path / "logs"
    logs.mkdir()
    for name in ("S3_eco_only.mcap", "S5_eco_only.mcap"):
        shutil.copy(SAMPLES / name, logs / name)
    args = ["audit", str(logs), "--no-rrd", "--no-html", "--jobs", "1", "-o"]
    assert cli.main([*args, str(tmp_path / "o1")]) == exit_codes.EXIT_FINDINGS
    old = json.loads((tmp_path / "o1" / "S5_eco_only" / "audit.json").read_text(encoding="utf-8"))
    (logs / "S5_eco_only.mcap").write_bytes(b"not an mcap file")
    cli.main([*args, str(tmp_path / "o2")])
    capsys.readouterr()
    code, printed, doc = run_diff(tmp_path / "o1", tmp_path / "o2", tmp_path / "d")
    assert code == 1
    (lg,) = [lg for lg in doc["logs"] if lg["status"] != "same"]
    assert lg["matched_by"] == "path" and lg["new"]["verdict"] == "ERROR" and lg["new"]["error"]
    assert [r["rule"] for r in lg["regressions"]] == ["verdict_worse"]
    assert lg["manifest"] == []  # a failed audit has no manifest to compare
    (a,) = lg["approaches"]
    assert a["present"] == "old"
    assert f"{old['verdict']}→ERROR" in printed
