"""``erl-audit diff``: the sample logs audited at τ_safe 0.45 and 0.50 (``sample_audits``),
with every expectation derived from the two sets of ``audit.json`` files, plus hand-made
finding records for the matching rules."""

from __future__ import annotations

import json
import shutil
from collections import Counter
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq
import pytest

from erl_audit import __version__
from erl_audit.app import cli, exit_codes
from erl_audit.app.diff import (
    STATUSES,
    LogAudit,
    compare_value,
    diff_findings,
    match_logs,
)
from tests.conftest import SAMPLES, TAU_SAFE_NEW

RANK = {"PASS": 0, "REVIEW": 1, "FAIL": 2}
NS = 1_000_000_000


def _audits(out: Path) -> dict[str, dict[str, Any]]:
    """folder name -> audit.json of every log folder of a fleet output."""
    return {
        p.name: json.loads((p / "audit.json").read_text(encoding="utf-8"))
        for p in sorted(out.iterdir())
        if (p / "audit.json").is_file()
    }


def _run_diff(
    capsys: pytest.CaptureFixture[str], old: Path | str, new: Path | str, out: Path, *extra: str
) -> tuple[int, str, dict[str, Any]]:
    code = cli.main(["diff", str(old), str(new), "-o", str(out), "--no-html", *extra])
    printed = capsys.readouterr().out
    doc = json.loads((out / "diff.json").read_text(encoding="utf-8")) if code in (0, 1) else {}
    return code, printed, doc


def _triggers(aud: dict[str, Any]) -> list[int | None]:
    return [a["trigger_ns"] for a in aud["approaches"]]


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
def test_diff_lists_exactly_the_logs_whose_verdict_or_trigger_changed(
    sample_audits: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    old_dir, new_dir = sample_audits
    old, new = _audits(old_dir), _audits(new_dir)
    assert sorted(old) == sorted(new) and len(old) == 40
    want = {
        k
        for k in old
        if old[k]["verdict"] != new[k]["verdict"] or _triggers(old[k]) != _triggers(new[k])
    }
    assert want, "the two configurations should change some decisions"
    code, printed, doc = _run_diff(capsys, old_dir, new_dir, tmp_path / "d")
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
    # regressions, log by log, against the rule applied by hand
    for lg in doc["logs"]:
        k = lg["name"]
        got = Counter((r["rule"], r["approach"]) for r in lg["regressions"])
        assert got == _expected_regressions(old[k], new[k]), k
    n_reg = sum(len(lg["regressions"]) for lg in doc["logs"])
    assert doc["summary"]["regressions"] == n_reg > 0
    assert code == 1  # --fail-on regression (the default)
    assert (tmp_path / "d" / "diff.md").read_text(encoding="utf-8").startswith("## erl-audit diff")


@pytest.mark.slow
def test_s1_pre_bar_revocation_is_a_regression(
    sample_audits: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    old_dir, new_dir = sample_audits
    old, new = _audits(old_dir), _audits(new_dir)
    s1 = [k for k in old if old[k]["manifest"]["input"]["scenario"] == "S1"]
    assert len(s1) == 4
    _, printed, doc = _run_diff(capsys, old_dir, new_dir, tmp_path / "d")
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
def test_identical_folders_give_no_change(
    sample_audits: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    old_dir, _ = sample_audits
    copy = tmp_path / "copy"
    shutil.copytree(old_dir, copy)
    code, printed, doc = _run_diff(capsys, old_dir, copy, tmp_path / "d")
    assert code == 0
    assert "no change" in printed.splitlines()
    assert doc["summary"]["same"] == 40 and not doc["summary"]["any_change"]
    assert doc["decision_changed"] == [] and doc["common_manifest"] == []
    code, _, _ = _run_diff(capsys, old_dir, copy, tmp_path / "d2", "--fail-on", "any")
    assert code == 0


def _drop_log(src: Path, dst: Path, key: str) -> None:
    """A copy of the fleet output ``src`` without the log folder ``key``."""
    shutil.copytree(src, dst)
    shutil.rmtree(dst / key)
    t = pq.read_table(dst / "logs.parquet")
    keep = [i for i, k in enumerate(t.column("log_key").to_pylist()) if k != key]
    pq.write_table(t.take(keep), dst / "logs.parquet")


@pytest.mark.slow
def test_a_log_on_one_side_only_is_listed(
    sample_audits: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    old_dir, _ = sample_audits
    fewer = tmp_path / "fewer"
    _drop_log(old_dir, fewer, "S3_eco_only")
    code, printed, doc = _run_diff(capsys, old_dir, fewer, tmp_path / "d")
    assert [e["key"] for e in doc["only_old"]] == ["S3_eco_only"] and doc["only_new"] == []
    assert doc["summary"]["matched"] == 39 and doc["summary"]["same"] == 39
    assert "only in old: S3_eco_only" in printed
    assert code == 0  # not a regression
    code, _, _ = _run_diff(capsys, old_dir, fewer, tmp_path / "d2", "--fail-on", "any")
    assert code == 1
    code, printed, doc = _run_diff(capsys, fewer, old_dir, tmp_path / "d3")
    assert [e["key"] for e in doc["only_new"]] == ["S3_eco_only"]
    assert "only in new: S3_eco_only" in printed


@pytest.mark.slow
def test_mismatched_tool_versions_are_reported(
    sample_audits: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    old_dir, _ = sample_audits
    one = tmp_path / "S3_eco_only"
    shutil.copytree(old_dir / "S3_eco_only", one)
    aud = json.loads((one / "audit.json").read_text(encoding="utf-8"))
    aud["manifest"]["tool_version"] = "0.0.1"
    (one / "audit.json").write_text(json.dumps(aud), encoding="utf-8")
    code, printed, doc = _run_diff(capsys, one, old_dir / "S3_eco_only", tmp_path / "d")
    assert code == 0  # a different tool version alone is no regression
    (lg,) = doc["logs"]
    assert lg["status"] == "other"
    assert [(c["field"], c["old"], c["new"]) for c in lg["manifest"]] == [
        ("tool_version", "0.0.1", __version__)
    ]
    assert f"tool_version 0.0.1 → {__version__}" in printed
    # with one log the change is shared by every log: printed once, the log counted, not listed
    assert not lg["listed"] and doc["common_manifest"] == lg["manifest"]
    assert "1 log(s) differ only in the manifest changes every log shares" in printed


@pytest.mark.slow
def test_sweep_points_diff_like_the_audits(
    sample_audits: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A sweep over τ_safe 0.45, 0.5, diffed point against point, finds what the diff of the
    two audits finds for the same logs."""
    logs = [SAMPLES / "S1_eco_only.mcap", SAMPLES / "S4_erl_gated.mcap"]
    sw = tmp_path / "sweep"
    code = cli.main(
        ["sweep", *map(str, logs), "--set", f"tau_safe=0.45,{TAU_SAFE_NEW}", "-o", str(sw)]
    )
    assert code == 0
    capsys.readouterr()
    code, _, by_sweep = _run_diff(
        capsys, f"{sw}@tau_safe=0.45", f"{sw}@tau_safe={TAU_SAFE_NEW}", tmp_path / "d1"
    )
    _, _, by_audit = _run_diff(capsys, *sample_audits, tmp_path / "d2")
    keys = {p.stem for p in logs}  # the MCAP logs' folders are their log ids
    want = {lg["name"]: lg for lg in by_audit["logs"] if lg["name"] in keys}
    got = {lg["old"]["log_id"]: lg for lg in by_sweep["logs"]}
    assert sorted(got) == sorted(want) and by_sweep["summary"]["matched_by"]["fingerprint"] == 2
    for k, lg in got.items():
        w = want[k]
        assert lg["status"] == w["status"] and lg["verdict"] == w["verdict"]
        assert Counter((r["rule"], r["approach"]) for r in lg["regressions"]) == Counter(
            (r["rule"], r["approach"]) for r in w["regressions"]
        )
        assert [c["text"] for c in lg["approaches"][0]["changes"]] == [
            c["text"] for c in w["approaches"][0]["changes"]
        ]
        assert [c["text"] for c in lg["approaches"][0]["findings"]] == [
            c["text"] for c in w["approaches"][0]["findings"]
        ]
    assert by_sweep["common_manifest"][0]["text"] == f"config.tau_safe 0.45 → {TAU_SAFE_NEW}"
    assert code == 1
    # a sweep folder needs a point; a point that does not exist is a usage error
    assert cli.main(["diff", str(sw), f"{sw}@0", "-o", str(tmp_path / "d3")]) == 2
    assert cli.main(["diff", f"{sw}@0", f"{sw}@7", "-o", str(tmp_path / "d3")]) == 2
    err = capsys.readouterr().err
    assert "pick one of its grid points" in err and "has no point 7" in err


def test_bad_inputs_are_one_sentence_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "d"
    assert cli.main(["diff", str(tmp_path / "nope"), str(tmp_path), "-o", str(out)]) == 2
    assert "No such output folder" in capsys.readouterr().err
    assert cli.main(["diff", str(tmp_path), str(tmp_path), "-o", str(out)]) == 2
    assert "not an erl-audit output folder" in capsys.readouterr().err
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "audit.json").write_text("{not json", encoding="utf-8")
    assert cli.main(["diff", str(bad), str(bad), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "is not valid JSON" in err and "Traceback" not in err
    (bad / "audit.json").write_text('{"log_id": "x"}', encoding="utf-8")
    assert cli.main(["diff", str(bad), str(bad), "-o", str(out)]) == 2
    assert "not an erl-audit audit.json" in capsys.readouterr().err


# --------------------------------------------------------------------------- the rules by hand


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


def _log(key: str, log_id: str, path: str, fp: str = "") -> LogAudit:
    return LogAudit(key=key, log_id=log_id, source_path=path, fingerprint=fp, verdict="PASS")


def test_matching_fingerprint_then_path_then_log_id() -> None:
    old = [
        _log("A", "A", "/x/A.mcap", "f1"),
        _log("B", "B", "/x/B.mcap", "f2"),
        _log("C", "C", "/x/C.mcap"),
        _log("D", "D", "/x/D.mcap", "f4"),
        _log("D__csv", "D", "/x/D_csv", "f5"),
        _log("E", "E", "/x/E.mcap", "f6"),
    ]
    new = [
        _log("A", "A", "/y/A.mcap", "f1"),  # moved, same bytes: fingerprint
        _log("B", "B2", "/x/B.mcap", "g2"),  # re-recorded in place: path
        _log("C", "C", "/y/C.mcap"),  # no fingerprint, elsewhere: log id
        _log("D", "D", "/y/D.mcap", "g4"),  # two logs "D": told apart by file name
        _log("D__csv", "D", "/y/D_csv", "g5"),
        _log("F", "F", "/y/F.mcap", "f7"),
    ]
    pairs, only_old, only_new = match_logs(old, new)
    got = sorted((o.key, n.key, basis) for o, n, basis in pairs)
    assert got == [
        ("A", "A", "fingerprint"),
        ("B", "B", "path"),
        ("C", "C", "log_id"),
        ("D", "D", "log_id"),
        ("D__csv", "D__csv", "log_id"),
    ]
    assert [e.key for e in only_old] == ["E"] and [e.key for e in only_new] == ["F"]


@pytest.mark.slow
def test_a_log_that_fails_in_the_new_audit_is_a_regression(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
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
    code, printed, doc = _run_diff(capsys, tmp_path / "o1", tmp_path / "o2", tmp_path / "d")
    assert code == 1
    (lg,) = [lg for lg in doc["logs"] if lg["status"] != "same"]
    assert lg["matched_by"] == "path" and lg["new"]["verdict"] == "ERROR" and lg["new"]["error"]
    assert [r["rule"] for r in lg["regressions"]] == ["verdict_worse"]
    assert lg["manifest"] == []  # a failed audit has no manifest to compare
    (a,) = lg["approaches"]
    assert a["present"] == "old"
    assert f"{old['verdict']}→ERROR" in printed
