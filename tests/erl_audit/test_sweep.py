"""Parameter sweeps: grid parsing, per-log sweeps against the plain audit, monotonicity in
τ_safe, and ``erl-audit sweep`` end to end on simulated MCAP/CSV logs."""

from __future__ import annotations

import html
import re
from pathlib import Path

import duckdb
import pandas as pd
import pyarrow.parquet as pq
import pytest

from erl_audit import summary
from erl_audit.app import cli, exit_codes
from erl_audit.config import AuditConfig
from erl_audit.engine import audit
from erl_audit.errors import ErlAuditError, UsageError
from erl_audit.model import DriveLog
from erl_audit.simulate import simulate
from erl_audit.sweep import (
    aggregate,
    best_points,
    frange,
    grid_points,
    parse_grid,
    parse_set,
    sweep_result,
)
from readers.native_csv import write_csv
from readers.native_mcap import write_mcap

TAUS = (0.30, 0.35, 0.40, 0.45, 0.50, 0.55, 0.60)
#: scenarios whose eco-only drive the sweep is run over (a fault of every class, and S0)
IDS = ("S0", "S3", "S5", "S8")


def test_frange_is_inclusive_and_exact() -> None:
    assert frange(0.30, 0.60, 0.05) == TAUS
    assert 0.45 in frange(0.30, 0.60, 0.05)  # not 0.45000000000000007
    assert frange(0.1, 0.3, 0.1) == (0.1, 0.2, 0.3)  # 0.1 + 2·0.1 = 0.30000000000000004
    assert frange(1.0, 1.0, 0.5) == (1.0,)
    assert frange(0.0, 1.0, 0.3) == (0.0, 0.3, 0.6, 0.9)


def test_parse_set_forms() -> None:
    assert parse_set("tau_safe=0.30:0.60:0.05") == ("tau_safe", TAUS)
    assert parse_set("kappa=0.6,0.9, 1.2") == ("kappa", (0.6, 0.9, 1.2))
    assert parse_set("t_r_s=2") == ("t_r_s", (2.0,))
    assert parse_set("gate_policy=latch,hysteresis") == ("gate_policy", ("latch", "hysteresis"))
    assert parse_set("signal_group=1:3:1") == ("signal_group", (1, 2, 3))


@pytest.mark.parametrize(
    ("spec", "match"),
    [
        ("tau=0.3:0.6:0.1", "'tau' is not a configuration key"),
        ("tau_safe", "write KEY=A:B:STEP"),
        ("tau_safe=0.6:0.3:0.05", "A ≤ B and STEP > 0"),
        ("tau_safe=0.3:0.6", "three numbers"),
        ("tau_safe=0.3:x:0.1", "'x' is not a number"),
        ("tau_safe=0.5:1.5:0.5", "'tau_safe' must lie in"),
        ("gate_policy=latch:hysteresis:1", "takes a list"),
        ("tau_safe=0:1:0.00001", "at most"),
    ],
)
def test_parse_set_errors(spec: str, match: str) -> None:
    with pytest.raises(ErlAuditError, match=match):
        parse_set(spec)


def test_grid_is_cartesian() -> None:
    pts = parse_grid(["tau_safe=0.4:0.5:0.05", "kappa=0.6,1.0"])
    assert pts == [
        {"tau_safe": 0.4, "kappa": 0.6},
        {"tau_safe": 0.4, "kappa": 1.0},
        {"tau_safe": 0.45, "kappa": 0.6},
        {"tau_safe": 0.45, "kappa": 1.0},
        {"tau_safe": 0.5, "kappa": 0.6},
        {"tau_safe": 0.5, "kappa": 1.0},
    ]
    with pytest.raises(UsageError, match="more than once"):
        grid_points([("kappa", (1.0,)), ("kappa", (2.0,))])
    with pytest.raises(UsageError, match="at least one --set"):
        parse_grid([])


@pytest.fixture(scope="module")
def logs() -> dict[str, DriveLog]:
    return {s: simulate(s, "eco_only") for s in IDS} | {"S5g": simulate("S5", "erl_gated")}


def test_sweep_at_configured_value_equals_plain_audit(logs: dict[str, DriveLog]) -> None:
    base = AuditConfig()
    points = [{"tau_safe": t} for t in TAUS]
    for log in logs.values():
        res = sweep_result(log, "mem", base, points)
        plain = audit(log, base)
        (ap,) = plain.approaches
        (row,) = [r for r in res.rows if r["tau_safe"] == base.tau_safe]
        rev = None if ap.revocation_ns is None else (ap.revocation_ns - plain.start_ns) / 1e9
        trig = None if ap.trigger_ns is None else (ap.trigger_ns - plain.start_ns) / 1e9
        assert (
            row["revocation_s"] == pytest.approx(rev)
            if rev is not None
            else row["revocation_s"] is None
        )
        assert (
            row["trigger_s"] == pytest.approx(trig)
            if trig is not None
            else row["trigger_s"] is None
        )
        assert row["outcome"] == ap.outcome


def test_sweep_is_monotone_in_tau_safe(logs: dict[str, DriveLog]) -> None:
    """τ does not depend on τ_safe; the latch revokes at the first τ < τ_safe, so a higher
    τ_safe revokes at the same tick or earlier, and never on fewer approaches."""
    points = [{"tau_safe": t} for t in TAUS]
    results = [sweep_result(log, k, AuditConfig(), points) for k, log in logs.items()]
    for res in results:
        revs = [r["revocation_s"] for r in res.rows]
        assert len(revs) == len(TAUS)
        seen = False
        prev = float("inf")
        for v in revs:
            if v is None:
                assert not seen, f"{res.log_id}: a higher τ_safe stopped revoking"
                continue
            seen = True
            assert v <= prev + 1e-9, f"{res.log_id}: revocation moved later at higher τ_safe"
            prev = v
    summary = aggregate(results, points)
    required = [s["required"] for s in summary]
    before = [s["before_bar"] for s in summary]
    assert required == sorted(required) and before == sorted(before)
    # eco-only drives have no recorded revocation: everything the gate requires is missed
    eco = aggregate([r for r in results if r.path != "S5g"], points)
    assert all(s["missed"] == s["required"] and s["spurious"] == 0 for s in eco)
    # the gated S5 revoked online at the 0.45 trigger (10.1 s): a lower τ_safe calls that spurious
    # (the gate would have kept authority longer), a higher one calls it late
    g = {r["tau_safe"]: r for r in next(r for r in results if r.path == "S5g").rows}
    assert g[0.45]["confirmed"] and not g[0.45]["spurious"]
    assert g[0.30]["spurious"] and g[0.60]["late"]
    # S3 eco_only ran the extended red; the gate prevents it at every τ_safe of the grid
    s3 = next(r for r in results if r.path == "S3")
    assert all(r["recorded_hazard"] and r["hazard_prevented"] for r in s3.rows)
    assert all(r["energy_delta_kj"] < 0 for r in s3.rows)


def test_best_points_ranks_by_errors() -> None:
    rows = [
        {"point": 0, "missed": 2, "late": 0, "spurious": 1, "hazards_prevented": 1, "required": 3},
        {"point": 1, "missed": 1, "late": 0, "spurious": 0, "hazards_prevented": 1, "required": 3},
        {"point": 2, "missed": 0, "late": 1, "spurious": 0, "hazards_prevented": 2, "required": 4},
    ]
    assert best_points(rows) == [2, 1, 0]


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("sweepfleet")
    write_mcap(simulate("S3", "eco_only"), d / "S3_eco_only.mcap")
    write_mcap(simulate("S5", "erl_gated"), d / "S5_erl_gated.mcap")
    write_csv(simulate("S0", "eco_only"), d / "S0_eco_only_csv")
    return d


@pytest.mark.slow
def test_sweep_cli(sweep_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "sw"
    code = cli.main(
        ["sweep", str(sweep_dir), "--set", "tau_safe=0.30:0.60:0.05", "-o", str(out), "--jobs", "2"]
    )
    assert code == exit_codes.EXIT_OK
    df = pd.read_parquet(out / "sweep.parquet")
    assert df.tau_safe.tolist() == list(TAUS)
    assert (df.logs == 3).all() and (df.approaches == 3).all() and (df.failed == 0).all()
    at = df.set_index("tau_safe").loc[0.45]
    # the plain audit at 0.45: S3 and S0 eco-only missed (S0 revokes after the bar), S5 confirmed
    assert (at.required, at.missed, at.confirmed, at.spurious, at.late) == (3, 2, 1, 0, 0)
    assert at.before_bar == 2 and at.hazards_prevented == 1  # S3's red-light crossing
    meta = pq.read_schema(out / "sweep.parquet").metadata
    assert meta[summary.META_SCHEMA_VERSION] == summary.FLEET_SCHEMA_VERSION.encode()
    con = duckdb.connect()
    detail = con.execute(
        f"select log_id, trigger_s from '{out / 'sweep_approaches.parquet'}' "
        "where tau_safe = 0.45 order by log_id"
    ).fetchall()
    con.close()
    assert [r[0] for r in detail] == ["S0_eco_only", "S3_eco_only", "S5_erl_gated"]
    assert detail[0][1] is None and detail[1][1] == pytest.approx(12.3, abs=0.05)
    page = (out / "sweep.html").read_text(encoding="utf-8")
    assert "<svg" in page and 'id="tradeoff"' in page and "configured 0.45" in page
    csp = re.search(r'Content-Security-Policy" content="([^"]+)"', page)
    # the one policy of every page (the report's, the index's): the shared script by its hash
    from reports.page import CSP

    assert csp is not None and html.unescape(csp.group(1)) == CSP


@pytest.mark.slow
def test_sweep_cli_two_parameters_and_bad_log(sweep_dir: Path, tmp_path: Path) -> None:
    src = tmp_path / "src"
    src.mkdir()
    (src / "a.mcap").write_bytes((sweep_dir / "S3_eco_only.mcap").read_bytes())
    (src / "broken.mcap").write_bytes(b"\x89MCAP0\r\n garbage")
    out = tmp_path / "sw"
    code = cli.main(
        ["sweep", str(src), "--set", "tau_safe=0.4,0.5", "--set", "kappa=0.6,1.0", "-o", str(out)]
    )
    assert code == exit_codes.EXIT_INCOMPLETE  # a log could not be read (DESIGN §9: 4)
    df = pd.read_parquet(out / "sweep.parquet")
    assert list(zip(df.tau_safe, df.kappa, strict=True)) == [
        (0.4, 0.6),
        (0.4, 1.0),
        (0.5, 0.6),
        (0.5, 1.0),
    ]
    assert (df.logs == 1).all() and (df.failed == 1).all()
    page = (out / "sweep.html").read_text(encoding="utf-8")
    assert "broken.mcap" in page and "could not be read" in page
    assert cli.main(["sweep", str(src), "--set", "nope=1", "-o", str(out)]) == exit_codes.EXIT_INPUT
