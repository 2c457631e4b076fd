"""Smoke test of the benchmark harness on tiny generated logs: it completes, prints its
ratios, and the audit.json identity check holds. No timing is asserted."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))

import generate  # noqa: E402
import run  # noqa: E402

pytestmark = pytest.mark.slow  # integration: the CLI, fleet runs, Dask, benchmarks


def _speed_files_clean() -> bool:
    """True when the speed-only core files have no uncommitted change against HEAD."""
    files = [f"erl_audit/{name}" for name in run.SPEED_FILES]
    proc = subprocess.run(["git", "diff", "--quiet", "HEAD", "--", *files], cwd=REPO, check=False)
    return proc.returncode == 0


def test_generated_logs_are_what_the_docstring_says(tmp_path: Path) -> None:
    ds = generate.ensure(tmp_path, small=True, say=lambda _: None)
    log = generate.drive_log(generate.SMALL.seconds)
    assert len(log["odometry"]) == 120 * 50 and len(log["belief"]) == 120 * 50
    assert len(log["gnss"]) == len(log["lidar"]) == len(log["control"]) == 120 * 10
    bars = [b.s_m for b in log.stop_bars()]
    assert bars[:3] == [350.0, 750.0, 1150.0]
    # own chunks: no chunk mixes the heavy topic with the channels the audit needs
    need, n_need, n_all = run.needed_chunk_bytes(ds.heavy_own, ds.heavy_topic)
    assert n_all - n_need == generate.SMALL.heavy_bytes // generate.SMALL.blob_bytes
    _, n_mixed, n_mixed_all = run.needed_chunk_bytes(ds.heavy_mixed, ds.heavy_topic)
    assert n_mixed == n_mixed_all  # mixed: every chunk holds needed channels
    assert 0 < need < ds.heavy_own.stat().st_size / 2


@pytest.mark.skipif(shutil.which("git") is None, reason="the identity check reads git")
def test_run_small_completes_and_identity_holds(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    results = tmp_path / "RESULTS.md"
    results.write_text("# Benchmark results\n\n## Fleet\n\nkept\n", encoding="utf-8")
    args = ["--small", "--data", str(tmp_path / "data"), "--repeat", "1"]
    args += ["--results", str(results), "--ref", "HEAD"]
    code = run.main(args)
    out = capsys.readouterr().out
    assert "ratios (same run)" in out
    assert "native: full audit / raw StreamReader" in out
    assert "heavy mixed: full audit / raw StreamReader" in out
    text = results.read_text(encoding="utf-8")
    assert "## Fleet\n\nkept" in text and run.BEGIN in text and run.END in text
    assert "### audit.json identity" in text
    assert "- small_drive_1h.mcap:" in text and "deterministic: False" not in text
    if _speed_files_clean():
        assert "matches HEAD: True" in text
        assert code == 0
    # a second write replaces the section instead of appending another
    run.write_results(run.BEGIN + "\nagain\n" + run.END + "\n", results)
    again = results.read_text(encoding="utf-8")
    assert again.count(run.BEGIN) == 1 and "again" in again and "kept" in again
