"""Machine-readable outputs of one audit: ``audit.json`` and ``timeline.parquet`` (DESIGN §8).

``audit.json`` has a versioned schema (:data:`SCHEMA_VERSION`). It is deterministic: the
same input and config give the same bytes apart from ``manifest.generated_at``.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from erl_audit.result import ApproachResult, AuditResult, DriveMetrics, Finding

SCHEMA_VERSION = "1"
NS = 1_000_000_000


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


def finding_dict(f: Finding, start_ns: int) -> dict[str, Any]:
    return {
        "kind": f.kind,
        "severity": f.severity,
        "t_start_ns": f.t_start_ns,
        "t_end_ns": f.t_end_ns,
        "t_start_s": _seconds(f.t_start_ns, start_ns),
        "t_end_s": _seconds(f.t_end_ns, start_ns),
        "approach": f.approach,
        "sentence": f.sentence,
        "evidence": dict(f.evidence),
        "attribution": None if f.attribution is None else asdict(f.attribution),
    }


def result_dict(result: AuditResult) -> dict[str, Any]:
    start = result.start_ns
    log = result.log
    out: dict[str, Any] = _clean(
        {
            "schema_version": SCHEMA_VERSION,
            "log_id": log.meta.log_id,
            "verdict": result.verdict,
            "manifest": result.manifest,
            "approaches": [approach_dict(a, start) for a in result.approaches],
            "findings": [finding_dict(f, start) for f in result.findings],
            "data_quality": [asdict(q) for q in log.quality],
            "semantic_available": result.semantic_available,
            "notes": list(result.notes),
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


def arrow_array(values: Any) -> pa.Array:
    """The Arrow array ``pa.array`` makes of a 1-D numpy array, built from its buffers.

    ``pa.array`` (and ``pa.table``) import pandas on first use to check for pandas types
    (~0.5 s of start-up); numbers, bools and strings are laid out here instead. Anything
    else goes through ``pa.array``.
    """
    v = np.asarray(values)
    n = len(v)
    if v.ndim == 1 and v.dtype.kind in "iuf":
        data = np.ascontiguousarray(v)
        return pa.Array.from_buffers(pa.from_numpy_dtype(v.dtype), n, [None, pa.py_buffer(data)])
    if v.ndim == 1 and v.dtype.kind == "b":
        bits = np.packbits(v, bitorder="little")
        return pa.Array.from_buffers(pa.bool_(), n, [None, pa.py_buffer(bits)])
    if v.ndim == 1 and v.dtype.kind == "U":
        encoded = [x.encode() for x in v.tolist()]
        ends = np.cumsum([len(b) for b in encoded], dtype=np.int64)
        if not len(ends) or ends[-1] < 2**31:
            offsets = np.concatenate([[0], ends]).astype(np.int32)
            return pa.Array.from_buffers(
                pa.string(), n, [None, pa.py_buffer(offsets), pa.py_buffer(b"".join(encoded))]
            )
    return pa.array(v)


def timeline_table(result: AuditResult) -> pa.Table:
    names = list(result.timeline.names)
    arrays = [arrow_array(result.timeline[name]) for name in names]
    meta = {
        b"erl_audit.schema_version": SCHEMA_VERSION.encode(),
        b"log_id": result.log.meta.log_id.encode(),
    }
    return pa.Table.from_arrays(arrays, names=names).replace_schema_metadata(meta)


def write_timeline_parquet(result: AuditResult, path: str | Path) -> Path:
    p = Path(path)
    pq.write_table(timeline_table(result), p, compression="zstd")
    return p


def write_core_outputs(result: AuditResult, out_dir: str | Path) -> Path:
    """Write ``audit.json`` and ``timeline.parquet`` into ``out_dir/<log_id>/``."""
    folder = Path(out_dir) / safe_id(result.log.meta.log_id)
    folder.mkdir(parents=True, exist_ok=True)
    write_audit_json(result, folder / "audit.json")
    write_timeline_parquet(result, folder / "timeline.parquet")
    return folder
