"""Fleet summaries and tables: one small record per audited log, built from its
``audit.json`` dictionary, and the fleet tables (``logs.parquet``, ``findings.parquet``,
schema in ``docs/tables.md``) built from those records (DESIGN §8).

A summary is the same whether the log was just audited or skipped because its
``audit.json`` is current. The CLI's terminal table, the fleet index page and the tables all
read these records; none of them goes back to a log. Part of the core: it derives, it does
not run anything (the fleet runner is :mod:`erl_audit.app.fleet`).
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from erl_audit.result import FINDING_KINDS, SEVERITY_RANK

if TYPE_CHECKING:
    import pyarrow as pa

#: version of the fleet tables' schema (``logs.parquet``, ``findings.parquet``, ``sweep*.parquet``)
FLEET_SCHEMA_VERSION = "1"

#: Parquet metadata keys
META_SCHEMA_VERSION = b"erl_audit.fleet_schema_version"

META_TABLE = b"erl_audit.table"

VERDICT_ORDER: dict[str, int] = {"FAIL": 0, "ERROR": 1, "REVIEW": 2, "PASS": 3}

#: columns that differ from run to run (excluded when comparing tables)
TIMING_COLUMNS: tuple[str, ...] = ("job_s", "generated_at", "status")


@dataclass(frozen=True)
class LogSummary:
    """One log of a fleet run, small and picklable: what the CLI prints, the fleet index
    lists and the fleet tables hold. ``error`` is set (and most values empty) when the log
    could not be audited."""

    path: str
    log_id: str
    scenario: str
    variant: str
    verdict: str  # PASS | REVIEW | FAIL | ERROR
    trigger_s: float | None
    clearance_m: float | None
    energy_kj: float | None
    gated_from: str  # "recorded" or "counterfactual": whose metrics the row shows
    worst: str
    out_dir: str
    error: str = ""
    #: input | internal (an error of the tool itself: a bug)
    error_kind: str = ""
    #: audited | skipped (audit.json current) | failed
    status: str = "audited"
    #: output folder name under OUT (unique in the run)
    key: str = ""
    vehicle_id: str = ""
    input_sha256: str = ""
    start_ns: int | None = None
    end_ns: int | None = None
    min_tau: float | None = None
    counts: tuple[tuple[str, int], ...] = ()
    approaches: tuple[Mapping[str, Any], ...] = ()
    findings: tuple[Mapping[str, Any], ...] = ()
    outputs: tuple[str, ...] = ()
    tool_version: str = ""
    spec_version: str = ""
    config_sha256: str = ""
    generated_at: str = ""
    job_s: float = 0.0
    #: the recorded drive of the headline approach (``clearance_m`` is the gated one's)
    recorded_clearance_m: float | None = None
    recorded_ran_red: bool = False
    recorded_min_gap_m: float | None = None
    recorded_hazard: bool = False

    def count(self, kind: str) -> int:
        return dict(self.counts).get(kind, 0)


def failed_summary(path: Path | str, message: str, kind: str = "input") -> LogSummary:
    p = Path(path)
    return LogSummary(
        path=str(p),
        log_id=p.name,
        scenario="",
        variant="",
        verdict="ERROR",
        trigger_s=None,
        clearance_m=None,
        energy_kj=None,
        gated_from="",
        worst="info",
        out_dir="",
        error=message,
        error_kind=kind,
        status="failed",
    )


def config_sha256(config: Mapping[str, Any]) -> str:
    """A stable digest of a configuration dictionary (sorted-key JSON)."""
    text = json.dumps(config, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def _f(v: Any) -> float | None:
    return None if v is None else float(v)


def _hazard(d: Mapping[str, Any] | None, g_min_m: float) -> bool:
    if d is None:
        return False
    gap = d.get("min_gap_m")
    return bool(d.get("ran_red")) or (gap is not None and float(gap) < g_min_m)


def approach_rows(audit: Mapping[str, Any]) -> list[dict[str, Any]]:
    """One flat record per approach of an ``audit.json`` dictionary, with the finding
    counts of that approach (whole-log findings, approach −1, are counted on approach 0, so
    that a log's rows add up to its ``counts``)."""
    g_min = float(audit["manifest"]["config"]["g_min_m"])
    findings = audit["findings"]
    rows: list[dict[str, Any]] = []
    for ap in audit["approaches"]:
        k = int(ap["index"])
        rec = ap["recorded"]
        cf = ap["counterfactual"]
        outcome = str(ap["outcome"])
        mine = [f for f in findings if f["approach"] == k or (k == 0 and f["approach"] == -1)]
        counts = {kind: sum(1 for f in mine if f["kind"] == kind) for kind in FINDING_KINDS}
        revoked = ap["revocation_ns"] is not None
        use_cf = cf is not None and outcome not in ("confirmed", "none")
        gated = cf if use_cf else rec
        bar = ap["stop_bar"]
        avail = ap["availability"]
        # one fact, one derivation: the recorded_hazard finding (DESIGN §5) decides
        rec_hazard = counts["recorded_hazard"] > 0
        rows.append(
            {
                "approach": k,
                "stop_bar_s_m": None if bar is None else _f(bar["s_m"]),
                "signal_group": None if bar is None else bar.get("signal_group"),
                "approach_start_ns": int(ap["t_start_ns"]),
                "approach_end_ns": int(ap["t_end_ns"]),
                "outcome": outcome,
                "revocation_required": revoked,
                "revocation_before_bar": ap["trigger_ns"] is not None,
                "missed": outcome == "missed",
                "late": outcome == "late",
                "confirmed": outcome == "confirmed",
                "spurious": counts["spurious_revocation"] > 0,
                "trigger_s": _f(ap["trigger_s"]),
                "revocation_s": _f(ap["revocation_s"]),
                "recorded_revocation_s": _recorded_s(ap, audit),
                "time_to_alert_s": _f(ap["time_to_alert_s"]),
                "min_tau": _f(ap["min_tau"]),
                "time_below_tau_safe_s": _f(ap["time_below_tau_safe_s"]),
                "blackout_s": _f(ap["blackout_s"]),
                "availability_gnss": _f(avail.get("gnss")),
                "availability_lidar": _f(avail.get("lidar")),
                "position_source": str(ap["position_source"]),
                "recorded_clearance_m": _f(rec["clearance_m"]),
                "recorded_rest_s_m": _f(rec["rest_s_m"]),
                "recorded_energy_kj": _f(rec["energy_traction_kj"]),
                "recorded_battery_kj": _f(rec["energy_battery_kj"]),
                "recorded_stopped": bool(rec["stopped"]),
                "recorded_ran_red": bool(rec["ran_red"]),
                "recorded_min_gap_m": _f(rec["min_gap_m"]),
                "cf_clearance_m": None if cf is None else _f(cf["clearance_m"]),
                "cf_energy_kj": None if cf is None else _f(cf["energy_traction_kj"]),
                "cf_battery_kj": None if cf is None else _f(cf["energy_battery_kj"]),
                "cf_ran_red": None if cf is None else bool(cf["ran_red"]),
                "cf_min_gap_m": None if cf is None else _f(cf["min_gap_m"]),
                "recorded_hazard": rec_hazard,
                "hazard_prevented": rec_hazard and cf is not None and not _hazard(cf, g_min),
                "energy_delta_kj": None
                if cf is None
                else float(cf["energy_traction_kj"]) - float(rec["energy_traction_kj"]),
                "gated_from": "counterfactual" if use_cf else "recorded",
                "gated_clearance_m": _f(gated["clearance_m"]),
                "gated_energy_kj": _f(gated["energy_traction_kj"]),
                "n_findings": len(mine),
                **{f"n_{kind}": n for kind, n in counts.items()},
            }
        )
    return rows


def _recorded_s(ap: Mapping[str, Any], audit: Mapping[str, Any]) -> float | None:
    t = ap["recorded_revocation_ns"]
    if t is None:
        return None
    start = int(audit["manifest"]["input"]["start_ns"])
    return round((int(t) - start) / 1e9, 9)


def finding_rows(audit: Mapping[str, Any]) -> list[dict[str, Any]]:
    out = []
    for i, f in enumerate(audit["findings"]):
        att = f.get("attribution") or {}
        t0, t1 = int(f["t_start_ns"]), int(f["t_end_ns"])
        out.append(
            {
                "finding": i,
                "kind": str(f["kind"]),
                "severity": str(f["severity"]),
                "severity_rank": SEVERITY_RANK.get(str(f["severity"]), 0),
                "approach": int(f["approach"]),
                "t_start_ns": t0,
                "t_end_ns": t1,
                "t_start_s": _f(f["t_start_s"]),
                "t_end_s": _f(f["t_end_s"]),
                "duration_s": (t1 - t0) / 1e9,
                "component": att.get("component"),
                "source": att.get("source"),
                "sentence": str(f["sentence"]),
                "evidence_json": json.dumps(f.get("evidence", {}), sort_keys=True),
            }
        )
    return out


def summarize_audit(
    audit: Mapping[str, Any],
    *,
    path: Path | str,
    out_dir: Path | str,
    status: str = "audited",
    outputs: Sequence[str] = (),
    job_s: float = 0.0,
) -> LogSummary:
    """The :class:`LogSummary` of one ``audit.json`` dictionary (fresh or read back)."""
    man = audit["manifest"]
    inp = man["input"]
    aps = approach_rows(audit)
    # the headline approach: the first the gate revokes in, else the first
    head = next((a for a in aps if a["revocation_required"]), aps[0] if aps else None)
    taus = [a["min_tau"] for a in aps if a["min_tau"] is not None]
    counts = audit.get("counts", {})
    worst = max(
        (str(f["severity"]) for f in audit["findings"]),
        key=lambda s: SEVERITY_RANK.get(s, 0),
        default="info",
    )
    return LogSummary(
        path=str(path),
        log_id=str(audit["log_id"]),
        scenario=str(inp.get("scenario", "")),
        variant=str(inp.get("variant", "")),
        verdict=str(audit["verdict"]),
        trigger_s=None if head is None else head["trigger_s"],
        clearance_m=None if head is None else head["gated_clearance_m"],
        energy_kj=None if head is None else head["gated_energy_kj"],
        gated_from="" if head is None else str(head["gated_from"]),
        worst=worst,
        out_dir=str(out_dir),
        status=status,
        key=Path(out_dir).name,
        vehicle_id=str(inp.get("vehicle_id", "")),
        input_sha256=str(inp.get("sha256", "")),
        start_ns=int(inp["start_ns"]),
        end_ns=int(inp["end_ns"]),
        min_tau=min(taus) if taus else None,
        counts=tuple(sorted((str(k), int(v)) for k, v in counts.items())),
        approaches=tuple(aps),
        findings=tuple(finding_rows(audit)),
        outputs=tuple(outputs),
        tool_version=str(man.get("tool_version", "")),
        spec_version=str(man.get("spec_version", "")),
        config_sha256=config_sha256(man["config"]),
        generated_at=str(man.get("generated_at", "")),
        job_s=job_s,
        recorded_clearance_m=None if head is None else head["recorded_clearance_m"],
        recorded_ran_red=False if head is None else bool(head["recorded_ran_red"]),
        recorded_min_gap_m=None if head is None else head["recorded_min_gap_m"],
        recorded_hazard=False if head is None else bool(head["recorded_hazard"]),
    )


def _pa_schema(table: str, columns: Sequence[tuple[str, pa.DataType]]) -> pa.Schema:
    import pyarrow as pa

    return pa.schema([pa.field(n, t) for n, t in columns]).with_metadata(
        {META_SCHEMA_VERSION: FLEET_SCHEMA_VERSION.encode(), META_TABLE: table.encode()}
    )


def logs_columns() -> list[tuple[str, pa.DataType]]:
    import pyarrow as pa

    s, f, i64, i32, b = pa.string(), pa.float64(), pa.int64(), pa.int32(), pa.bool_()
    cols: list[tuple[str, pa.DataType]] = [
        ("log_key", s),
        ("log_id", s),
        ("vehicle_id", s),
        ("scenario", s),
        ("variant", s),
        ("source_path", s),
        ("input_sha256", s),
        ("status", s),
        ("error", s),
        ("error_kind", s),
        ("verdict", s),
        ("worst_severity", s),
        ("start_ns", i64),
        ("end_ns", i64),
        ("start_time", pa.timestamp("ns", tz="UTC")),
        ("duration_s", f),
        ("n_approaches", i32),
        ("approach", i32),
        ("stop_bar_s_m", f),
        ("signal_group", i64),
        ("approach_start_ns", i64),
        ("approach_end_ns", i64),
        ("outcome", s),
        ("revocation_required", b),
        ("revocation_before_bar", b),
        ("missed", b),
        ("late", b),
        ("confirmed", b),
        ("spurious", b),
        ("trigger_s", f),
        ("revocation_s", f),
        ("recorded_revocation_s", f),
        ("time_to_alert_s", f),
        ("min_tau", f),
        ("time_below_tau_safe_s", f),
        ("blackout_s", f),
        ("availability_gnss", f),
        ("availability_lidar", f),
        ("position_source", s),
        ("recorded_clearance_m", f),
        ("recorded_rest_s_m", f),
        ("recorded_energy_kj", f),
        ("recorded_battery_kj", f),
        ("recorded_stopped", b),
        ("recorded_ran_red", b),
        ("recorded_min_gap_m", f),
        ("cf_clearance_m", f),
        ("cf_energy_kj", f),
        ("cf_battery_kj", f),
        ("cf_ran_red", b),
        ("cf_min_gap_m", f),
        ("recorded_hazard", b),
        ("hazard_prevented", b),
        ("energy_delta_kj", f),
        ("gated_from", s),
        ("gated_clearance_m", f),
        ("gated_energy_kj", f),
        ("n_findings", i32),
        *((f"n_{k}", i32) for k in FINDING_KINDS),
        ("report_html", s),
        ("audit_rrd", s),
        ("tool_version", s),
        ("spec_version", s),
        ("config_sha256", s),
        ("generated_at", s),
        ("job_s", f),
    ]
    return cols


def findings_columns() -> list[tuple[str, pa.DataType]]:
    import pyarrow as pa

    s, f, i64, i32 = pa.string(), pa.float64(), pa.int64(), pa.int32()
    return [
        ("log_key", s),
        ("log_id", s),
        ("vehicle_id", s),
        ("finding", i32),
        ("kind", s),
        ("severity", s),
        ("severity_rank", pa.int8()),
        ("approach", i32),
        ("t_start_ns", i64),
        ("t_end_ns", i64),
        ("t_start_s", f),
        ("t_end_s", f),
        ("duration_s", f),
        ("component", s),
        ("source", s),
        ("sentence", s),
        ("evidence_json", s),
    ]


def table_from_rows(
    table: str, columns: Sequence[tuple[str, pa.DataType]], rows: Iterable[Mapping[str, Any]]
) -> pa.Table:
    """A typed Arrow table (missing keys are nulls) with the fleet schema metadata."""
    import pyarrow as pa

    from erl_audit.arrow import pylist_array

    schema = _pa_schema(table, columns)
    data = list(rows)
    arrays = [pylist_array([r.get(n) for r in data], t) for n, t in columns]
    return pa.Table.from_arrays(arrays, schema=schema)


def _log_base(r: LogSummary) -> dict[str, Any]:
    dur = None if r.start_ns is None or r.end_ns is None else (r.end_ns - r.start_ns) / 1e9
    return {
        "log_key": r.key or None,
        "log_id": r.log_id,
        "vehicle_id": r.vehicle_id or None,
        "scenario": r.scenario or None,
        "variant": r.variant or None,
        "source_path": r.path,
        "input_sha256": r.input_sha256 or None,
        "status": r.status,
        "error": r.error or None,
        "error_kind": r.error_kind or None,
        "verdict": r.verdict,
        "worst_severity": None if r.error else r.worst,
        "start_ns": r.start_ns,
        "end_ns": r.end_ns,
        "start_time": r.start_ns,
        "duration_s": dur,
        "n_approaches": len(r.approaches) if not r.error else None,
        "report_html": f"{r.key}/report.html" if "report.html" in r.outputs else None,
        "audit_rrd": f"{r.key}/audit.rrd" if "audit.rrd" in r.outputs else None,
        "tool_version": r.tool_version or None,
        "spec_version": r.spec_version or None,
        "config_sha256": r.config_sha256 or None,
        "generated_at": r.generated_at or None,
        "job_s": r.job_s,
    }


def logs_table(rows: Sequence[LogSummary]) -> pa.Table:
    """``logs.parquet``: one row per log-approach; a failed log is one row with its error."""
    recs: list[dict[str, Any]] = []
    for r in rows:
        base = _log_base(r)
        if r.error or not r.approaches:
            recs.append(base)
            continue
        for ap in r.approaches:
            recs.append({**base, **ap})
    return table_from_rows("logs", logs_columns(), recs)


def findings_table(rows: Sequence[LogSummary]) -> pa.Table:
    """``findings.parquet``: one row per finding of every audited log."""
    recs = [
        {"log_key": r.key, "log_id": r.log_id, "vehicle_id": r.vehicle_id or None, **f}
        for r in rows
        if not r.error
        for f in r.findings
    ]
    return table_from_rows("findings", findings_columns(), recs)


def write_parquet(table: pa.Table, path: Path) -> Path:
    import pyarrow.parquet as pq

    tmp = path.with_name(path.name + ".tmp")
    pq.write_table(table, tmp, compression="zstd")
    tmp.replace(path)
    return path


def write_tables(rows: Sequence[LogSummary], out: Path) -> tuple[Path, Path]:
    return (
        write_parquet(logs_table(rows), out / "logs.parquet"),
        write_parquet(findings_table(rows), out / "findings.parquet"),
    )


@dataclass(frozen=True)
class PooledRates:
    """Rates over the approaches of a vehicle or of the whole fleet (``vehicle`` = "")."""

    vehicle: str
    logs: int
    failed: int
    approaches: int
    required: int
    missed: int
    late: int
    confirmed: int
    spurious: int
    hazards: int
    prevented: int
    time_to_alert_s: tuple[float, ...]

    def share(self, n: int) -> float | None:
        return n / self.approaches if self.approaches else None

    def tta_quantile(self, q: float) -> float | None:
        v = sorted(self.time_to_alert_s)
        if not v:
            return None
        pos = q * (len(v) - 1)
        lo, hi = math.floor(pos), math.ceil(pos)
        return v[lo] + (v[hi] - v[lo]) * (pos - lo)


def pooled_rates(rows: Sequence[LogSummary]) -> list[PooledRates]:
    """The fleet first (vehicle ""), then one entry per vehicle, sorted."""
    vehicles = sorted({r.vehicle_id for r in rows if not r.error})

    def pool(sel: list[LogSummary], vehicle: str) -> PooledRates:
        aps = [a for r in sel if not r.error for a in r.approaches]
        return PooledRates(
            vehicle=vehicle,
            logs=len(sel),
            failed=sum(1 for r in sel if r.error),
            approaches=len(aps),
            required=sum(1 for a in aps if a["revocation_required"]),
            missed=sum(1 for a in aps if a["missed"]),
            late=sum(1 for a in aps if a["late"]),
            confirmed=sum(1 for a in aps if a["confirmed"]),
            spurious=sum(1 for a in aps if a["spurious"]),
            hazards=sum(1 for a in aps if a["recorded_hazard"]),
            prevented=sum(1 for a in aps if a["hazard_prevented"]),
            time_to_alert_s=tuple(
                sorted(float(a["time_to_alert_s"]) for a in aps if a["time_to_alert_s"] is not None)
            ),
        )

    out = [pool(list(rows), "")]
    out += [pool([r for r in rows if not r.error and r.vehicle_id == v], v) for v in vehicles]
    return out


def severity_order(rows: Sequence[LogSummary]) -> list[LogSummary]:
    """Worst first: FAIL, ERROR, REVIEW, PASS; then by vehicle, start and log id."""
    return sorted(
        rows,
        key=lambda r: (
            VERDICT_ORDER.get(r.verdict, 9),
            r.vehicle_id,
            r.start_ns if r.start_ns is not None else -1,
            r.log_id,
            r.path,
        ),
    )
