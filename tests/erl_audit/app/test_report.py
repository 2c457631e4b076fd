"""``erl-audit report``: reports rebuilt from the artifacts alone are the ones the audit wrote."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from erl_audit.app.cli import main

SAMPLES = Path(__file__).parents[3] / "sample_logs"
LOGS = ("S3_eco_only", "S5_eco_only")


@pytest.fixture(scope="module")
def fleet(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, dict[str, bytes]]:
    """A fleet audit of copies of two sample logs; the copies are deleted afterwards."""
    root = tmp_path_factory.mktemp("report")
    logs = root / "logs"
    logs.mkdir()
    for name in LOGS:
        shutil.copy(SAMPLES / f"{name}.mcap", logs / f"{name}.mcap")
    out = root / "out"
    assert main(["audit", str(logs), "-o", str(out), "--jobs", "1", "--fail-on", "never"]) == 0
    written = {name: (out / name / "report.html").read_bytes() for name in LOGS}
    shutil.rmtree(logs)  # the log files are gone: the rebuild may only read the artifacts
    return root, out, written


@pytest.mark.slow
def test_rebuilt_fleet_reports_are_byte_identical_without_the_logs(
    fleet: tuple[Path, Path, dict[str, bytes]],
) -> None:
    root, out, written = fleet
    assert not (root / "logs").exists()
    for name in LOGS:
        (out / name / "report.html").unlink()
        (out / name / "audit.rrd").unlink()
    (out / "index.html").unlink()
    assert main(["report", str(out)]) == 0
    for name in LOGS:
        assert (out / name / "report.html").read_bytes() == written[name]
        assert (out / name / "audit.rrd").stat().st_size > 0
    index = (out / "index.html").read_text(encoding="utf-8")
    for name in LOGS:
        assert f"{name}/report.html" in index


@pytest.mark.slow
def test_rebuilt_log_folder_is_byte_identical(
    fleet: tuple[Path, Path, dict[str, bytes]],
) -> None:
    _, out, written = fleet
    folder = out / LOGS[0]
    (folder / "report.html").write_text("stale", encoding="utf-8")
    assert main(["report", str(folder), "--no-rrd"]) == 0
    assert (folder / "report.html").read_bytes() == written[LOGS[0]]


def test_report_of_a_folder_without_artifacts_is_a_usage_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "neither an audit folder" in err


def test_report_of_a_folder_missing_its_evidence_names_the_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "audit.json").write_text("{}", encoding="utf-8")
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "timeline.parquet, evidence.parquet missing" in err
