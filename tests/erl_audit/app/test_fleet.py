"""Fleet audits: a folder of simulated logs (MCAP and CSV, written with the native writers)
plus broken files, audited in parallel through ``erl_audit.app.cli.main`` in-process.

The fleet folder holds:
- ``S3_eco_only.mcap`` and ``S3_eco_only_csv/`` (the same log twice: equal log ids),
- ``veh2/S5_erl_gated.mcap`` (vehicle "veh-2"), ``veh2/S0_eco_only_csv/`` (vehicle "veh-2"),
- ``truncated.mcap`` (the first 2000 bytes of an MCAP file: no message can be recovered),
- ``empty.mcap`` (0 bytes),
- ``notes.txt`` (not a log: ignored by the audit, and listed on the index as ignored).
"""

from __future__ import annotations

import base64
import hashlib
import html
import json
import re
from dataclasses import replace
from pathlib import Path
from typing import Any

import duckdb
import pandas as pd
import pyarrow.parquet as pq
import pytest

from erl_audit import summary
from erl_audit.app import cli, executors, exit_codes, fleet
from erl_audit.errors import InputError
from erl_audit.model import DriveLog
from erl_audit.result import FINDING_KINDS
from erl_audit.simulate import simulate
from readers.native_csv import write_csv
from readers.native_mcap import write_mcap
from reports.fleet_html import render_index

pytestmark = pytest.mark.slow  # integration: the CLI, fleet runs, Dask, benchmarks

GOOD = 4  # audited logs in the fleet folder
BAD = 2  # truncated.mcap, empty.mcap

pytestmark = pytest.mark.slow  # integration: the CLI end to end


def _with_vehicle(log: DriveLog, vehicle: str) -> DriveLog:
    return DriveLog(log.channels, replace(log.meta, vehicle_id=vehicle), log.quality)


@pytest.fixture(scope="module")
def fleet_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("fleet")
    s3 = simulate("S3", "eco_only")
    write_mcap(s3, d / "S3_eco_only.mcap")
    write_csv(s3, d / "S3_eco_only_csv")
    (d / "veh2").mkdir()
    write_mcap(
        _with_vehicle(simulate("S5", "erl_gated"), "veh-2"), d / "veh2" / "S5_erl_gated.mcap"
    )
    write_csv(_with_vehicle(simulate("S0", "eco_only"), "veh-2"), d / "veh2" / "S0_eco_only_csv")
    data = (d / "S3_eco_only.mcap").read_bytes()
    (d / "truncated.mcap").write_bytes(data[:2000])  # cut inside the first chunk
    (d / "empty.mcap").write_bytes(b"")
    (d / "notes.txt").write_text("not a log\n", encoding="utf-8")
    return d


@pytest.fixture(scope="module")
def local_run(fleet_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, int]:
    out = tmp_path_factory.mktemp("out_local")
    code = cli.main(["audit", str(fleet_dir), "-o", str(out), "--no-rrd", "--jobs", "2"])
    return out, code


def _audit_json(out: Path, key: str) -> dict[str, Any]:
    data: dict[str, Any] = json.loads((out / key / "audit.json").read_text(encoding="utf-8"))
    return data


def test_fleet_exit_code_and_folders(local_run: tuple[Path, int]) -> None:
    out, code = local_run
    # two logs could not be read: incomplete (4), over the critical finding of S3 eco_only (1)
    assert code == exit_codes.EXIT_INCOMPLETE
    folders = sorted(p.name for p in out.iterdir() if p.is_dir())
    # equal log ids are disambiguated: the first in path order keeps the plain id
    assert folders == ["S0_eco_only", "S3_eco_only", "S3_eco_only__S3_eco_only_csv", "S5_erl_gated"]
    for name in folders:
        assert {p.name for p in (out / name).iterdir()} == {
            "audit.json",
            "timeline.parquet",
            "evidence.parquet",
            "report.html",
            fleet.JOB_FILE,
        }
    assert not [p for p in out.iterdir() if p.name.startswith(".staging")]


def test_logs_table(local_run: tuple[Path, int], fleet_dir: Path) -> None:
    out, _ = local_run
    df = pd.read_parquet(out / "logs.parquet")
    assert len(df) == GOOD + BAD  # one approach per simulated log, one row per failed log
    failed = df[df.status == "failed"].set_index("log_id")
    assert sorted(failed.index) == ["empty.mcap", "truncated.mcap"]
    assert failed.loc["empty.mcap", "error"] == (
        f"Log file {str(fleet_dir / 'empty.mcap')!r} is empty (0 bytes)."
    )
    assert "damaged beyond use" in str(failed.loc["truncated.mcap", "error"])
    assert (failed.verdict == "ERROR").all() and (failed.error_kind == "input").all()
    assert "notes.txt" not in " ".join(df.source_path)

    s3 = df[df.log_key == "S3_eco_only"].iloc[0]
    assert s3.outcome == "missed" and bool(s3.missed) and bool(s3.revocation_required)
    assert s3.trigger_s == pytest.approx(12.3, abs=0.05)
    assert s3.verdict == "FAIL" and s3.n_missed_revocation == 1
    assert bool(s3.recorded_ran_red) and not bool(s3.cf_ran_red) and bool(s3.hazard_prevented)
    assert s3.gated_from == "counterfactual"
    assert s3.gated_clearance_m == pytest.approx(15.0, abs=5.0)  # Table I: 15.0 m
    assert s3.energy_delta_kj < 0  # the gated drive halts: less traction energy
    # the CSV copy of the same log audits to the same numbers
    csv = df[df.log_key == "S3_eco_only__S3_eco_only_csv"].iloc[0]
    assert csv.trigger_s == s3.trigger_s and csv.gated_clearance_m == s3.gated_clearance_m

    s5 = df[df.log_key == "S5_erl_gated"].iloc[0]
    assert s5.vehicle_id == "veh-2" and s5.outcome == "confirmed" and bool(s5.confirmed)
    assert s5.time_to_alert_s == pytest.approx(0.0, abs=0.11)
    assert s5.trigger_s == pytest.approx(10.2, abs=0.5)

    # counts per kind in the table equal audit.json's counts, log by log
    good = df[df.status != "failed"]
    for key, rows in good.groupby("log_key"):
        counts = _audit_json(out, str(key))["counts"]
        for kind in FINDING_KINDS:
            assert int(rows[f"n_{kind}"].sum()) == counts.get(kind, 0), (key, kind)
        assert int(rows.n_findings.sum()) == len(_audit_json(out, str(key))["findings"])
    assert good.report_html.tolist() == [f"{k}/report.html" for k in good.log_key]
    assert good.audit_rrd.isna().all()


def test_findings_table_and_schema(local_run: tuple[Path, int]) -> None:
    out, _ = local_run
    for name, table in (("logs.parquet", "logs"), ("findings.parquet", "findings")):
        meta = pq.read_schema(out / name).metadata
        assert meta[summary.META_SCHEMA_VERSION] == summary.FLEET_SCHEMA_VERSION.encode()
        assert meta[summary.META_TABLE] == table.encode()
    fdf = pd.read_parquet(out / "findings.parquet")
    for key in fdf.log_key.unique():
        aj = _audit_json(out, str(key))
        mine = fdf[fdf.log_key == key].sort_values("finding")
        assert mine.kind.tolist() == [f["kind"] for f in aj["findings"]]
        assert mine.sentence.tolist() == [f["sentence"] for f in aj["findings"]]
    assert set(fdf.log_key) == {
        "S0_eco_only",
        "S3_eco_only",
        "S3_eco_only__S3_eco_only_csv",
        "S5_erl_gated",
    }
    missed = fdf[(fdf.log_key == "S3_eco_only") & (fdf.kind == "missed_revocation")].iloc[0]
    assert missed.severity == "critical" and missed.t_start_s == pytest.approx(12.3, abs=0.05)
    assert json.loads(missed.evidence_json)["recorded_ran_red"] is True


def test_duckdb_reads_tables(local_run: tuple[Path, int]) -> None:
    out, _ = local_run
    logs = str(out / "logs.parquet")
    finds = str(out / "findings.parquet")
    con = duckdb.connect()
    n, failed = con.execute(
        f"select count(*), count(*) filter (where status = 'failed') from '{logs}'"
    ).fetchone() or (0, 0)
    assert (n, failed) == (GOOD + BAD, BAD)
    rows = con.execute(
        f"select l.log_key, count(f.finding) from '{logs}' l join '{finds}' f using (log_key) "
        "where f.kind = 'missed_revocation' group by l.log_key order by l.log_key"
    ).fetchall()
    assert rows == [("S0_eco_only", 1), ("S3_eco_only", 1), ("S3_eco_only__S3_eco_only_csv", 1)]
    t = con.execute(f"select start_time from '{logs}' where log_key = 'S3_eco_only'").fetchone()
    assert t is not None and str(t[0]).startswith("2026-03-02 09:03:00")
    con.close()


def test_index_page(local_run: tuple[Path, int]) -> None:
    out, _ = local_run
    page = (out / "index.html").read_text(encoding="utf-8")
    for key in ("S0_eco_only", "S3_eco_only", "S3_eco_only__S3_eco_only_csv", "S5_erl_gated"):
        assert f'href="{key}/report.html"' in page
    assert "is empty (0 bytes)" in page and "damaged beyond use" in page
    assert "notes.txt" in page  # listed as ignored
    assert 'data-vehicle="veh-2"' in page and '<option value="veh-2">' in page
    # one script, allowed by its hash; every <style> block allowed by its hash; nothing remote
    csp = re.search(r'http-equiv="Content-Security-Policy" content="([^"]+)"', page)
    assert csp is not None
    policy = html.unescape(csp.group(1))
    assert "unsafe-inline" not in policy and "default-src 'none'" in policy
    (script,) = re.findall(r"<script>(.*?)</script>", page, re.S)
    digest = base64.b64encode(hashlib.sha256(script.encode()).digest()).decode()
    assert f"script-src 'sha256-{digest}'" in policy
    for style in re.findall(r"<style>(.*?)</style>", page, re.S):
        assert base64.b64encode(hashlib.sha256(style.encode()).digest()).decode() in policy
    assert "http://" not in page.replace('xmlns="http://www.w3.org/2000/svg"', "")
    assert "https://" not in page
    # pooled rates: fleet row first (4 approaches: S3 twice missed, S0 missed, S5 confirmed)
    rates = summary.pooled_rates(
        [
            summary.summarize_audit(_audit_json(out, k), path=k, out_dir=out / k)
            for k in ("S0_eco_only", "S3_eco_only", "S3_eco_only__S3_eco_only_csv", "S5_erl_gated")
        ]
    )
    assert rates[0].approaches == 4 and rates[0].required == 4
    assert (rates[0].missed, rates[0].confirmed, rates[0].late, rates[0].spurious) == (3, 1, 0, 0)


def test_index_escapes_log_strings(tmp_path: Path) -> None:
    evil = '<script>alert("x")</script>'
    row = summary.failed_summary(tmp_path / f"{evil}.mcap", f"bad {evil}")
    ok = replace(
        summary.failed_summary(tmp_path / "a.mcap", ""),
        error="",
        status="audited",
        verdict="PASS",
        log_id=evil,
        vehicle_id=evil,
        key="a",
        outputs=("audit.json",),
    )
    page = render_index([row, ok], ignored=[evil])
    assert evil not in page
    assert "&lt;script&gt;alert(&#34;x&#34;)&lt;/script&gt;" in page  # jinja autoescape
    assert len(re.findall(r"<script>", page)) == 1


def test_rerun_skips_unchanged(fleet_dir: Path, tmp_path: Path) -> None:
    src = tmp_path / "fleet"
    src.mkdir()
    write_mcap(simulate("S3", "eco_only"), src / "a.mcap")
    write_mcap(simulate("S7", "erl_gated"), src / "b.mcap")
    write_csv(simulate("S8", "eco_only"), src / "c_csv")
    (src / "empty.mcap").write_bytes(b"")
    out = tmp_path / "out"
    args = ["audit", str(src), "-o", str(out), "--no-rrd", "--no-html", "--jobs", "2"]

    def run(*extra: str) -> dict[str, str]:
        """Audit again (empty.mcap fails every time): the status of each log, by file name."""
        assert cli.main([*args, *extra]) == exit_codes.EXIT_INCOMPLETE
        df = pd.read_parquet(out / "logs.parquet")
        return dict(zip(df.source_path.map(lambda p: Path(p).name), df.status, strict=True))

    def each(a: str, b: str, c: str) -> dict[str, str]:
        return {"a.mcap": a, "b.mcap": b, "c_csv": c, "empty.mcap": "failed"}

    assert run() == each("audited", "audited", "audited")
    first = pd.read_parquet(out / "logs.parquet")
    mtime = (out / "S3_eco_only" / "audit.json").stat().st_mtime_ns

    assert run() == each("skipped", "skipped", "skipped")
    assert (out / "S3_eco_only" / "audit.json").stat().st_mtime_ns == mtime
    again = pd.read_parquet(out / "logs.parquet")
    drop = list(summary.TIMING_COLUMNS)
    pd.testing.assert_frame_equal(first.drop(columns=drop), again.drop(columns=drop))
    assert "unchanged" in (out / "index.html").read_text(encoding="utf-8")

    # one log changes (another noise draw): only it is re-audited
    write_mcap(simulate("S7", "erl_gated", seed=7), src / "b.mcap")
    assert run() == each("skipped", "audited", "skipped")
    # a CSV log folder whose file changes is re-audited too
    odo = src / "c_csv" / "odometry.csv"
    odo.write_text(odo.read_text(encoding="utf-8") + "\n", encoding="utf-8")
    assert run()["c_csv"] == "audited"
    # a changed configuration re-audits everything; so does --force
    cfg = tmp_path / "cfg.toml"
    cfg.write_text("[audit]\ntau_safe = 0.5\n", encoding="utf-8")
    assert run("--config", str(cfg)) == each("audited", "audited", "audited")
    assert run("--config", str(cfg), "--force") == each("audited", "audited", "audited")
    # asking for report.html now: not present before, so it is audited again
    args.remove("--no-html")
    assert run("--config", str(cfg)) == each("audited", "audited", "audited")
    assert (out / "S3_eco_only" / "report.html").is_file()


def test_dask_equals_local(fleet_dir: Path, local_run: tuple[Path, int], tmp_path: Path) -> None:
    out_local, _ = local_run
    out = tmp_path / "out_dask"
    code = cli.main(
        ["audit", str(fleet_dir), "-o", str(out), "--no-rrd", "--jobs", "2", "--engine", "dask"]
    )
    assert code == exit_codes.EXIT_INCOMPLETE
    drop = list(summary.TIMING_COLUMNS)
    for name in ("logs.parquet", "findings.parquet"):
        a = pd.read_parquet(out_local / name)
        b = pd.read_parquet(out / name)
        pd.testing.assert_frame_equal(
            a.drop(columns=[c for c in drop if c in a]), b.drop(columns=[c for c in drop if c in b])
        )
    page = (out / "index.html").read_text(encoding="utf-8")
    assert "on dask (2 worker(s))" in page


def test_single_bad_log_is_input_error(tmp_path: Path) -> None:
    bad = tmp_path / "empty.mcap"
    bad.write_bytes(b"")
    assert (
        cli.main(["audit", str(bad), "-o", str(tmp_path / "o"), "--no-rrd"])
        == exit_codes.EXIT_INPUT
    )


# --------------------------------------------------------------------------- units


def _boom(item: int) -> int:
    if item == 2:
        raise InputError("Log 2 is unreadable.")
    if item == 3:
        raise RuntimeError("a bug")
    return item * 10


def test_run_fleet_isolates_failures() -> None:
    stats = fleet.FleetStats()
    out = fleet.run_fleet(
        [1, 2, 3, 4],
        _boom,
        executors.SerialExecutor(),
        lambda item, fail: -item if fail.kind == "input" else -100 * item,
        progress=False,
        stats=stats,
    )
    assert out == [10, -2, -300, 40]
    assert (stats.failed, stats.internal) == (2, 1)
    assert "RuntimeError: a bug" in stats.tracebacks[0]


def test_run_fleet_local_processes() -> None:
    ex = executors.LocalExecutor(2)
    try:
        out = fleet.run_fleet([4, 2, 1], _boom, ex, lambda i, f: -i, progress=False)
    finally:
        ex.close()
    assert out == [40, -2, 10]


def test_input_sha256_matches_reader(tmp_path: Path) -> None:
    import readers

    p = tmp_path / "x.mcap"
    write_mcap(simulate("S1", "eco_only"), p)
    assert fleet.input_sha256(p) == readers.open_log(p).meta.source_sha256
    assert fleet.input_sha256(p) == hashlib.sha256(p.read_bytes()).hexdigest()


def test_assign_folders_disambiguates(tmp_path: Path) -> None:
    out = tmp_path / "out"
    rows = []
    staging = out / ".staging-test"
    for i, rel in enumerate(("a/drive.mcap", "b/drive.mcap", "b/other.mcap")):
        staged = staging / str(i) / "drive"
        staged.mkdir(parents=True)
        (staged / "audit.json").write_text("{}", encoding="utf-8")
        rows.append(
            replace(
                summary.failed_summary(tmp_path / rel, ""),
                error="",
                log_id="drive" if i < 2 else "drive__b_drive.mcap",
                out_dir=str(staged),
            )
        )
    placed = fleet.assign_folders(rows, out, tmp_path, staging)
    assert [r.key for r in placed] == [
        "drive",
        "drive__b_drive.mcap",
        "drive__b_drive.mcap__b_other.mcap",
    ]
    assert all((out / r.key / "audit.json").is_file() for r in placed)
    assert not [p for p in staging.rglob("*") if p.is_file()]


def test_dask_scheduler_address_and_rrd(tmp_path: Path) -> None:
    """An existing cluster given by address; the default outputs include audit.rrd, linked
    from the index and listed in logs.parquet."""
    import importlib
    import logging

    dist: Any = importlib.import_module("distributed")  # partly typed: used as Any

    src = tmp_path / "src"
    src.mkdir()
    write_mcap(simulate("S8", "eco_only"), src / "S8.mcap")
    write_csv(simulate("S7", "erl_gated"), src / "S7_csv")
    out = tmp_path / "out"
    with dist.LocalCluster(
        n_workers=1,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        silence_logs=logging.ERROR,
    ) as cluster:
        code = cli.main(
            [
                "audit",
                str(src),
                "-o",
                str(out),
                "--engine",
                "dask",
                "--scheduler",
                cluster.scheduler_address,
                "--no-html",
            ]
        )
    assert code == exit_codes.EXIT_OK  # S8 eco_only: REVIEW (major), below --fail-on critical
    df = pd.read_parquet(out / "logs.parquet").set_index("log_key")
    assert df.audit_rrd.to_dict() == {
        "S7_erl_gated": "S7_erl_gated/audit.rrd",
        "S8_eco_only": "S8_eco_only/audit.rrd",
    }
    assert df.report_html.isna().all()
    assert (out / "S8_eco_only" / "audit.rrd").stat().st_size > 0
    page = (out / "index.html").read_text(encoding="utf-8")
    assert 'href="S8_eco_only/audit.rrd"' in page and 'href="S8_eco_only/audit.json"' in page
    assert "on dask (1 worker(s))" in page
