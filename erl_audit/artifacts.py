"""Load an audit back from its artifacts: ``audit.json`` + ``timeline.parquet`` +
``evidence.parquet`` give the :class:`~erl_audit.result.AuditResult` the reports render.

The audit renders its reports from exactly this (:func:`roundtrip`), so a report rebuilt
later from the folder (``erl-audit report``) is byte-identical to the one the audit wrote,
whether or not the log file still exists.
"""

from __future__ import annotations

import io
import json
import math
from dataclasses import fields
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from erl_audit.arrow import numpy_column, read_parquet
from erl_audit.config import AuditConfig
from erl_audit.errors import InputError
from erl_audit.evidence import evidence_from_table, evidence_table
from erl_audit.model import StopBar, Table
from erl_audit.output import audit_json, timeline_table
from erl_audit.result import (
    ApproachResult,
    Attribution,
    AuditResult,
    DriveMetrics,
    Finding,
    SensorAvailability,
    SignalChoice,
    Stop,
)

#: the files an audit folder must hold to be loaded
ARTIFACTS = ("audit.json", "timeline.parquet", "evidence.parquet")

T = TypeVar("T")


def _nan(v: Any) -> float:
    return math.nan if v is None else float(v)


def _build(cls: type[T], d: dict[str, Any], **override: Any) -> T:
    """A dataclass from its ``asdict`` JSON: ``float`` fields that JSON wrote as null
    (NaN) become NaN again."""
    kw: dict[str, Any] = {}
    for f in fields(cls):  # type: ignore[arg-type]
        if f.name in override:
            kw[f.name] = override[f.name]
        elif f.name in d:
            v = d[f.name]
            kw[f.name] = _nan(v) if f.type == "float" else v
    return cls(**kw)


def _drive(d: dict[str, Any] | None) -> DriveMetrics | None:
    if d is None:
        return None
    stops = tuple(_build(Stop, s) for s in d.get("stops") or ())
    return _build(DriveMetrics, d, stops=stops)


def _approach(d: dict[str, Any]) -> ApproachResult:
    bar = d.get("stop_bar")
    return _build(
        ApproachResult,
        d,
        stop_bar=None if bar is None else StopBar(**bar),
        signal=SignalChoice(**d["signal"]) if "signal" in d else SignalChoice(None, "no_spat"),
        tick_start=int(d["ticks"][0]),
        tick_stop=int(d["ticks"][1]),
        recorded=_drive(d["recorded"]),
        counterfactual=_drive(d.get("counterfactual")),
        availability={k: _nan(v) for k, v in d["availability"].items()},
    )


def _finding(d: dict[str, Any]) -> Finding:
    att = d.get("attribution")
    attribution = None
    if att is not None:
        attribution = Attribution(
            component=att["component"],
            source=att["source"],
            shares={k: _nan(v) for k, v in att["shares"].items()},
            values={k: _nan(v) if v is None else v for k, v in att["values"].items()},
            shares_before={k: _nan(v) for k, v in (att.get("shares_before") or {}).items()},
            parts_before_m={k: _nan(v) for k, v in (att.get("parts_before_m") or {}).items()},
            parts_m={k: _nan(v) for k, v in (att.get("parts_m") or {}).items()},
            window_s=float(att.get("window_s") or 0.0),
        )
    spans = tuple((int(a), int(b)) for a, b in d.get("intervals_ns") or ())
    whole = ((int(d["t_start_ns"]), int(d["t_end_ns"])),)
    return _build(
        Finding,
        d,
        evidence=dict(d.get("evidence") or {}),
        attribution=attribution,
        intervals=() if spans == whole else spans,
    )


def _timeline(table: pa.Table) -> Table:
    cols: dict[str, np.ndarray] = {}
    for name in table.column_names:
        v = numpy_column(table.column(name))
        cols[name] = v.astype(str) if v.dtype == object else v
    return Table(cols)


def result_from(doc: dict[str, Any], timeline: pa.Table, evidence: pa.Table) -> AuditResult:
    """The AuditResult of a parsed ``audit.json`` and the two Parquet tables."""
    man = doc["manifest"]
    return AuditResult(
        config=AuditConfig.from_mapping(dict(man["config"])),
        timeline=_timeline(timeline),
        approaches=tuple(_approach(a) for a in doc["approaches"]),
        findings=tuple(_finding(f) for f in doc["findings"]),
        verdict=doc["verdict"],
        manifest=man,
        evidence=evidence_from_table(evidence),
        semantic_available=bool(doc["semantic_available"]),
        notes=tuple(doc["notes"]),
        sensors={
            name: SensorAvailability(
                name=name,
                max_age_ns=int(v["max_age_ns"]),
                rule=v["max_age_rule"],
                available_fraction=_nan(v["available_fraction"]),
            )
            for name, v in (doc.get("sensors") or {}).items()
        },
        integrity_ticks={k: int(v) for k, v in (doc.get("integrity_ticks") or {}).items()},
    )


def _parquet_bytes(table: pa.Table) -> pa.Table:
    buf = io.BytesIO()
    pq.write_table(table, buf, compression="zstd")
    return read_parquet(io.BytesIO(buf.getvalue()), strings_as_dictionary=True)


def roundtrip(result: AuditResult) -> AuditResult:
    """``result`` as it reads back from its artifacts (what the reports render)."""
    doc = json.loads(audit_json(result))
    return result_from(
        doc,
        _parquet_bytes(timeline_table(result)),
        _parquet_bytes(evidence_table(result.evidence)),
    )


def load_result(folder: str | Path) -> AuditResult:
    """The audit in ``folder`` (``audit.json``, ``timeline.parquet``, ``evidence.parquet``)."""
    root = Path(folder)
    missing = [n for n in ARTIFACTS if not (root / n).is_file()]
    if missing:
        raise InputError(
            f"{str(root)!r} is not an audit folder: {', '.join(missing)} missing "
            "(audit the log again to write them)."
        )
    try:
        doc = json.loads((root / "audit.json").read_text(encoding="utf-8"))
        return result_from(
            doc,
            read_parquet(root / "timeline.parquet", strings_as_dictionary=True),
            read_parquet(root / "evidence.parquet", strings_as_dictionary=True),
        )
    except (OSError, ValueError, KeyError, TypeError, pa.ArrowException) as err:
        raise InputError(f"The audit in {str(root)!r} cannot be read ({err}).") from None
