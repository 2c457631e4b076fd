"""Pairing the logs of the two sides (:mod:`erl_audit.app.diff.match`): by input
fingerprint, else source path, else log id; the rest listed as on one side only."""

from __future__ import annotations

import shutil
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from erl_audit.app.diff.match import match_logs
from erl_audit.app.diff.sides import LogAudit
from tests.erl_audit.app.diff.conftest import Audited, RunDiff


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


def _drop_log(src: Path, dst: Path, key: str) -> None:
    """A copy of the fleet output ``src`` without the log folder ``key``."""
    shutil.copytree(src, dst)
    shutil.rmtree(dst / key)
    t = pq.read_table(dst / "logs.parquet")
    keep = [i for i, k in enumerate(t.column("log_key").to_pylist()) if k != key]
    pq.write_table(t.take(keep), dst / "logs.parquet")


@pytest.mark.slow
def test_a_log_on_one_side_only_is_listed(
    audited: Audited, run_diff: RunDiff, tmp_path: Path
) -> None:
    old_dir = audited.old_dir
    fewer = tmp_path / "fewer"
    _drop_log(old_dir, fewer, "S3_eco_only")
    code, printed, doc = run_diff(old_dir, fewer, tmp_path / "d")
    assert [e["key"] for e in doc["only_old"]] == ["S3_eco_only"] and doc["only_new"] == []
    assert doc["summary"]["matched"] == 39 and doc["summary"]["same"] == 39
    assert "only in old: S3_eco_only" in printed
    assert code == 0  # not a regression
    code, _, _ = run_diff(old_dir, fewer, tmp_path / "d2", "--fail-on", "any")
    assert code == 1
    code, printed, doc = run_diff(fewer, old_dir, tmp_path / "d3")
    assert [e["key"] for e in doc["only_new"]] == ["S3_eco_only"]
    assert "only in new: S3_eco_only" in printed
