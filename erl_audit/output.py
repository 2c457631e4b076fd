"""Machine-readable outputs of one audit: ``audit.json``, ``timeline.parquet`` and
``evidence.parquet`` (DESIGN §8; read back by :mod:`erl_audit.artifacts`).

``audit.json`` has a versioned schema (:data:`SCHEMA_VERSION`). It is deterministic: the
same input and config give the same bytes apart from ``manifest.generated_at``.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from erl_audit.arrow import arrow_array
from erl_audit.evidence import evidence_metadata, evidence_rows
from erl_audit.result import ApproachResult, AuditResult, DriveMetrics, Finding

#: 2: the rest per DESIGN §6 (the last stop not left again), approach ``number``/``signal``,
#: ``sensors`` (effective max_age), ``integrity_ticks``, ``recorded.stops``, attribution figures
SCHEMA_VERSION = "2"
NS = 1_000_000_000

#: how ``audit.json`` numbers approaches (written into it as ``approach_index``)
APPROACH_INDEX = (
    "approaches[].index and findings[].approach count from 0 (-1: the whole log); "
    "every human-facing output (report, Rerun) shows index + 1 ('approach 1' is index 0)"
)


def safe_id(log_id: str) -> str:
    """A log id usable as a folder name."""
    s = re.sub(r"[^A-Za-z0-9._-]+", "_", log_id).strip("._")
    return s[:120] or "log"


def _clean(v: Any) -> Any:
    """JSON-safe: NaN/inf to None, numpy scalars to Python, tuples to lists."""
    if isinstance(v, dict):
        return {str(k): _clean(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_clean(x) for x in v]
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def _seconds(t_ns: int | None, start_ns: int) -> float | None:
    return None if t_ns is None else round((t_ns - start_ns) / NS, 9)


def _drive(d: DriveMetrics | None) -> dict[str, Any] | None:
    return None if d is None else asdict(d)


def approach_dict(ap: ApproachResult, start_ns: int) -> dict[str, Any]:
    return {
        "index": ap.index,
        "number": ap.number,
        "signal": asdict(ap.signal),
        "stop_bar": None if ap.stop_bar is None else asdict(ap.stop_bar),
        "t_start_ns": ap.t_start_ns,
        "t_end_ns": ap.t_end_ns,
        "ticks": [ap.tick_start, ap.tick_stop],
        "trigger_ns": ap.trigger_ns,
        "trigger_s": _seconds(ap.trigger_ns, start_ns),
        "revocation_ns": ap.revocation_ns,
        "revocation_s": _seconds(ap.revocation_ns, start_ns),
        "recorded_revocation_ns": ap.recorded_revocation_ns,
        "outcome": ap.outcome,
        "recorded": _drive(ap.recorded),
        "counterfactual": _drive(ap.counterfactual),
        "min_tau": ap.min_tau,
        "time_below_tau_safe_s": ap.time_below_tau_safe_s,
        "availability": dict(ap.availability),
        "blackout_s": ap.blackout_s,
        "time_to_alert_s": ap.time_to_alert_s,
        "position_source": ap.position_source,
    }


def input_fingerprint(audit: Mapping[str, Any]) -> str:
    """What identifies the input bytes of an ``audit.json`` dictionary: ``input.sha256``, else
    (a large MCAP whose unneeded chunks were not read) ``extra.input_fingerprint``; "" when
    neither is recorded."""
    man = audit.get("manifest") or {}
    sha = (man.get("input") or {}).get("sha256")
    return str(sha or (man.get("extra") or {}).get("input_fingerprint") or "")


def finding_dict(f: Finding, start_ns: int) -> dict[str, Any]:
    return {
        "kind": f.kind,
        "severity": f.severity,
        "t_start_ns": f.t_start_ns,
        "t_end_ns": f.t_end_ns,
        "t_start_s": _seconds(f.t_start_ns, start_ns),
        "t_end_s": _seconds(f.t_end_ns, start_ns),
        "approach": f.approach,
        "intervals_ns": [[a, b] for a, b in f.spans()],
        "sentence": f.sentence,
        "evidence": dict(f.evidence),
        "attribution": None if f.attribution is None else asdict(f.attribution),
    }


def result_dict(result: AuditResult) -> dict[str, Any]:
    start = result.start_ns
    ev = result.evidence
    out: dict[str, Any] = _clean(
        {
            "schema_version": SCHEMA_VERSION,
            "log_id": ev.log_id,
            "verdict": result.verdict,
            "manifest": result.manifest,
            "approach_index": APPROACH_INDEX,
            "approaches": [approach_dict(a, start) for a in result.approaches],
            "findings": [finding_dict(f, start) for f in result.findings],
            "data_quality": [asdict(q) for q in ev.quality],
            "semantic_available": result.semantic_available,
            "notes": list(result.notes),
            "sensors": {
                name: {
                    "max_age_ns": sa.max_age_ns,
                    "max_age_s": sa.max_age_ns / NS,
                    "max_age_rule": sa.rule,
                    "available_fraction": sa.available_fraction,
                }
                for name, sa in result.sensors.items()
            },
            "integrity_ticks": dict(result.integrity_ticks),
            "counts": {
                k: sum(1 for f in result.findings if f.kind == k)
                for k in sorted({f.kind for f in result.findings})
            },
        }
    )
    return out


def audit_json(result: AuditResult) -> str:
    return (
        json.dumps(
            result_dict(result), indent=2, sort_keys=True, ensure_ascii=False, allow_nan=False
        )
        + "\n"
    )


def write_audit_json(result: AuditResult, path: str | Path) -> Path:
    p = Path(path)
    p.write_text(audit_json(result), encoding="utf-8")
    return p


def timeline_table(result: AuditResult) -> pa.Table:
    names = list(result.timeline.names)
    arrays = [arrow_array(result.timeline[name]) for name in names]
    meta = {
        b"erl_audit.schema_version": SCHEMA_VERSION.encode(),
        b"log_id": result.log_id.encode(),
    }
    return pa.Table.from_arrays(arrays, names=names).replace_schema_metadata(meta)


def write_timeline_parquet(result: AuditResult, path: str | Path) -> Path:
    p = Path(path)
    pq.write_table(timeline_table(result), p, compression="zstd")
    return p


#: evidence.parquet in row groups of this many rows: the writer then buffers one group, not
#: the whole table (a 1-hour foreign log's peak RSS 310 -> 297 MB; the file ~7 % larger)
EVIDENCE_ROW_GROUP = 65_536


def write_evidence_parquet(result: AuditResult, path: str | Path) -> Path:
    """``pq.write_table(evidence_table(...), row_group_size=EVIDENCE_ROW_GROUP)``, the same
    bytes, one row group's rows at a time: the string columns (``series``, ``phase``)
    exist for one group at once, not for all rows (~20 MB on a 1-hour foreign log)."""
    p = Path(path)
    ev = result.evidence
    n = len(ev.samples)
    step = EVIDENCE_ROW_GROUP
    first = evidence_rows(ev, 0, step)
    schema = first.schema.with_metadata(evidence_metadata(ev))
    with pq.ParquetWriter(p, schema, compression="zstd") as writer:
        writer.write_table(first, row_group_size=step)
        del first
        for start in range(step, n, step):
            writer.write_table(evidence_rows(ev, start, start + step), row_group_size=step)
    return p


def write_core_outputs(result: AuditResult, out_dir: str | Path) -> Path:
    """Write ``audit.json``, ``timeline.parquet`` and ``evidence.parquet`` into
    ``out_dir/<log_id>/``."""
    folder = Path(out_dir) / safe_id(result.log_id)
    folder.mkdir(parents=True, exist_ok=True)
    write_audit_json(result, folder / "audit.json")
    write_timeline_parquet(result, folder / "timeline.parquet")
    write_evidence_parquet(result, folder / "evidence.parquet")
    return folder
