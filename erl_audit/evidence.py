"""The evidence of one audit: what the reports show that is not in the timeline.

Built in the core at audit time (:func:`build_evidence`) from the log, written next to
``audit.json`` and ``timeline.parquet`` as ``evidence.parquet`` (:func:`evidence_table`,
documented in docs/tables.md), and read back by :func:`evidence_from_table`. The reports
(HTML and Rerun) render from the three artifacts only and never from a
:class:`~erl_audit.model.DriveLog`, so a report can be rebuilt after the log is gone.

The table holds the samples of the channels the figures plot (``series``: ``belief``,
``gnss``, ``lidar``, ``truth``, ``odometry``, ``lead``, ``spat`` — the audited signal
groups only —, ``priority``) and per-tick flags the core derived with the monitor's own
rules (``lead_available``, ``spat_available``). Static facts (log identity, route stop
bars and centerline, the planner's green window, the geodetic origin, the effective
availability windows, the audited signal group of each approach, data-quality issues)
are JSON in the table's key-value metadata (``erl_audit.evidence``).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
import pyarrow as pa

from erl_audit import monitor as m
from erl_audit.arrow import arrow_array, numpy_column, string_runs_array
from erl_audit.config import AuditConfig
from erl_audit.model import NO_TIME, DriveLog, Plan, QualityIssue, StopBar, Table

EVIDENCE_SCHEMA_VERSION = "1"

#: the sample series of the table, in order
SERIES: tuple[str, ...] = (
    "belief",
    "gnss",
    "lidar",
    "truth",
    "odometry",
    "lead",
    "spat",
    "priority",
    "lead_available",
    "spat_available",
)

#: every column of ``evidence.parquet`` and what it means
EVIDENCE_COLUMNS: dict[str, str] = {
    "series": "which channel or per-tick flag the row belongs to (see SERIES)",
    "t_ns": "sample time (a tick time for the *_available flags), absolute int64 ns",
    "s_m": "along-track position (1-D position channels)",
    "x_m": "local ENU x (2-D position channels)",
    "y_m": "local ENU y (2-D position channels)",
    "lat_deg": "WGS84 latitude where the channel records it",
    "lon_deg": "WGS84 longitude where the channel records it",
    "valid": "the sample's valid flag (true where the channel has none)",
    "speed_mps": "odometry or truth speed",
    "gap_m": "gap to the lead vehicle",
    "lead_speed_mps": "lead vehicle speed",
    "lead_accel_mps2": "lead vehicle acceleration (NaN: not recorded)",
    "signal_group": "SPaT signal group (−1: not a SPaT row)",
    "phase": "SPaT phase ('' : not a SPaT row)",
    "min_end_ns": "SPaT minimum end of the phase (NO_TIME: none)",
    "max_end_ns": "SPaT maximum end of the phase (NO_TIME: none)",
    "likely_end_ns": "SPaT likely end of the phase (NO_TIME: none)",
    "active": "priority request active / the per-tick flag's value",
}

_FLOAT: tuple[str, ...] = ("s_m", "x_m", "y_m", "lat_deg", "lon_deg", "speed_mps", "gap_m")
_FLOAT += ("lead_speed_mps", "lead_accel_mps2")
_TIME = ("min_end_ns", "max_end_ns", "likely_end_ns")

#: channel columns carried per series
_CARRY: dict[str, tuple[str, ...]] = {
    "belief": ("s_m", "x_m", "y_m"),
    "gnss": ("s_m", "x_m", "y_m", "lat_deg", "lon_deg", "valid"),
    "lidar": ("s_m", "x_m", "y_m", "valid"),
    "truth": ("s_m", "x_m", "y_m", "lat_deg", "lon_deg", "speed_mps"),
    "odometry": ("speed_mps",),
    "lead": ("gap_m", "lead_speed_mps", "lead_accel_mps2"),
    "spat": ("signal_group", "phase", "min_end_ns", "max_end_ns", "likely_end_ns"),
    "priority": ("active",),
}


@dataclass(frozen=True)
class Evidence:
    """What the figures and the Rerun recording plot besides the timeline."""

    log_id: str
    start_ns: int
    end_ns: int
    frame: Literal["1d", "2d"]
    #: the sample table (columns of :data:`EVIDENCE_COLUMNS`)
    samples: Table
    #: which columns each series really has (the rest are fill values)
    columns: Mapping[str, tuple[str, ...]]
    #: channel name -> rows read, in the log's order
    channel_rows: Mapping[str, int]
    channel_map: Mapping[str, str] = field(default_factory=dict)
    vehicle_id: str = ""
    scenario: str = ""
    variant: str = ""
    source_path: str = ""
    source_sha256: str = ""
    stop_bars: tuple[StopBar, ...] = ()
    centerline_xy_m: tuple[tuple[float, float], ...] = ()
    geo_origin: tuple[float, float, float] | None = None
    plan: Plan | None = None
    quality: tuple[QualityIssue, ...] = ()
    #: the audited signal group of each approach (None: none resolved)
    signal_groups: tuple[int | None, ...] = ()
    #: the availability window the monitor used per input (the effective value, not 0 = auto)
    max_age_s: Mapping[str, float] = field(default_factory=dict)

    def has(self, name: str) -> bool:
        return name in self.channel_rows

    def get(self, name: str) -> Table | None:
        """The rows of one series with the columns it has (None: the series is absent)."""
        cols = self.columns.get(name)
        if cols is None:
            return None
        rows = self.samples.derived("series_rows", _series_rows).get(name)
        if rows is None:  # a series in several blocks (not as build_evidence writes them)
            rows = np.asarray(self.samples["series"]) == name
        return Table({"t_ns": self.samples.t_ns[rows], **{c: self.samples[c][rows] for c in cols}})


def _series_rows(samples: Table) -> dict[str, slice]:
    """The rows of each series that lies in one block of consecutive rows (as
    :func:`build_evidence` writes them): one pass over the ``series`` column for every
    :meth:`Evidence.get`, instead of comparing all its rows (600k objects on a 1-hour log)
    once per series asked for."""
    series = np.asarray(samples["series"])
    if not len(series):
        return {}
    head = np.flatnonzero(np.concatenate([[True], series[1:] != series[:-1]]))
    names = series[head].tolist()
    ends = [*head[1:].tolist(), len(series)]
    blocks: dict[str, slice] = {}
    seen: set[str] = set()
    for name, a, b in zip(names, head.tolist(), ends, strict=True):
        if name in seen:  # in two blocks: Evidence.get compares the rows instead
            blocks.pop(name, None)
        else:
            seen.add(name)
            blocks[name] = slice(a, b)
    return blocks


def _fill(name: str, n: int) -> npt.NDArray[Any]:
    if name in _FLOAT:
        return np.full(n, np.nan)
    if name in _TIME:
        return np.full(n, NO_TIME, dtype=np.int64)
    if name == "signal_group":
        return np.full(n, -1, dtype=np.int64)
    if name == "phase":
        return np.full(n, "", dtype=object)
    return np.ones(n, dtype=bool) if name == "valid" else np.zeros(n, dtype=bool)


def _concat(parts: Sequence[tuple[str, Table, tuple[str, ...]]]) -> Table:
    """The parts one below the other in the columns of :data:`EVIDENCE_COLUMNS` (a series'
    absent columns hold their fill value): each column allocated once, at its full length,
    and the parts written into it (no per-part fill arrays to join)."""
    total = sum(len(table) for _, table, _ in parts)
    out: dict[str, npt.NDArray[Any]] = {
        c: _fill(c, total) for c in EVIDENCE_COLUMNS if c not in ("series", "t_ns")
    }
    series = np.full(total, "", dtype=object)
    t_ns = np.zeros(total, dtype=np.int64)
    a = 0
    for name, table, cols in parts:
        b = a + len(table)
        series[a:b] = name
        t_ns[a:b] = np.asarray(table.t_ns, dtype=np.int64)
        for c in cols:
            v = table.get(c)
            if v is None:
                continue
            col = out[c]
            col[a:b] = np.asarray(v).astype(str) if c == "phase" else np.asarray(v, col.dtype)
        a = b
    return Table({"series": series, "t_ns": t_ns, **out})


def build_evidence(
    log: DriveLog,
    config: AuditConfig,
    ticks: npt.NDArray[np.int64],
    signal_groups: Sequence[int | None] = (),
    max_age_s: Mapping[str, float] | None = None,
    lead_available: npt.NDArray[np.bool_] | None = None,
) -> Evidence:
    """The evidence of an audit of ``log`` at ``ticks`` whose approaches audited
    ``signal_groups``; ``max_age_s`` are the monitor's effective availability windows
    (computed here from the log, with the monitor's rule, when not given)."""
    ticks = np.asarray(ticks, dtype=np.int64)
    parts: list[tuple[str, Table, tuple[str, ...]]] = []
    columns: dict[str, tuple[str, ...]] = {}
    audited = {g for g in signal_groups if g is not None}
    for name in SERIES[:8]:
        table = log.get(name)
        if table is None:
            continue
        if name == "spat":
            table = table.take(np.isin(np.asarray(table["signal_group"]), sorted(audited)))
        cols = tuple(c for c in _CARRY[name] if c in table)
        parts.append((name, table, cols))
        columns[name] = cols
    ages = dict(max_age_s) if max_age_s is not None else effective_max_age_s(log, config)
    lead = log.get("lead")
    if lead is not None:
        avail = (
            lead_available
            if lead_available is not None
            else m.lead_state(lead, ticks, config).available
        )
        parts.append(("lead_available", Table({"t_ns": ticks, "active": avail}), ("active",)))
        columns["lead_available"] = ("active",)
    spat = log.get("spat")
    if spat is not None:
        if audited:
            spat = spat.take(np.isin(np.asarray(spat["signal_group"]), sorted(audited)))
        idx = m.latest_index(spat.t_ns, ticks)
        last = spat.t_ns[np.clip(idx, 0, None)] if len(spat) else np.zeros(len(ticks), np.int64)
        fresh = (idx >= 0) & (ticks - last <= round(ages["spat"] * 1e9))
        parts.append(("spat_available", Table({"t_ns": ticks, "active": fresh}), ("active",)))
        columns["spat_available"] = ("active",)
    meta = log.meta
    route = meta.route
    return Evidence(
        log_id=meta.log_id,
        start_ns=log.start_ns,
        end_ns=log.end_ns,
        frame=log.frame,
        samples=_concat(parts),
        columns=columns,
        channel_rows={k: len(v) for k, v in log.channels.items()},
        channel_map=dict(meta.channel_map),
        vehicle_id=meta.vehicle_id,
        scenario=meta.scenario,
        variant=meta.variant,
        source_path=meta.source_path,
        source_sha256=meta.source_sha256,
        stop_bars=log.stop_bars(),
        centerline_xy_m=tuple(
            (float(x), float(y)) for x, y in (route.centerline_xy_m if route else ())
        ),
        geo_origin=None if meta.geo_origin is None else tuple(map(float, meta.geo_origin)),  # type: ignore[arg-type]
        plan=meta.plan,
        quality=log.quality,
        signal_groups=tuple(signal_groups),
        max_age_s=ages,
    )


def effective_max_age_s(log: DriveLog, config: AuditConfig) -> dict[str, float]:
    """The availability window of each input, in seconds, by the monitor's one rule
    (:func:`erl_audit.monitor.effective_max_age`); the audit passes the windows its monitor
    used instead, this serves evidence built without an audit (tests, benchmarks)."""
    out: dict[str, float] = {}
    cfg = {
        "gnss": config.max_age_gnss_s,
        "lidar": config.max_age_lidar_s,
        "lead": config.max_age_lead_s,
    }
    for name, value in cfg.items():
        table = log.get(name)
        if table is None:
            continue
        out[name] = m.effective_max_age(value, table.t_ns)[0] / 1e9
    out["spat"] = config.stale_after_s
    return out


# --------------------------------------------------------------------------- parquet


def _static(ev: Evidence) -> dict[str, Any]:
    return {
        "schema_version": EVIDENCE_SCHEMA_VERSION,
        "log_id": ev.log_id,
        "start_ns": ev.start_ns,
        "end_ns": ev.end_ns,
        "frame": ev.frame,
        "columns": {k: list(v) for k, v in ev.columns.items()},
        "channel_rows": [[k, v] for k, v in ev.channel_rows.items()],
        "channel_map": [[k, v] for k, v in ev.channel_map.items()],
        "vehicle_id": ev.vehicle_id,
        "scenario": ev.scenario,
        "variant": ev.variant,
        "source_path": ev.source_path,
        "source_sha256": ev.source_sha256,
        "stop_bars": [asdict(b) for b in ev.stop_bars],
        "centerline_xy_m": [list(p) for p in ev.centerline_xy_m],
        "geo_origin": None if ev.geo_origin is None else list(ev.geo_origin),
        "plan": None if ev.plan is None else asdict(ev.plan),
        "quality": [asdict(q) for q in ev.quality],
        "signal_groups": list(ev.signal_groups),
        "max_age_s": dict(ev.max_age_s),
    }


def evidence_table(ev: Evidence) -> pa.Table:
    return evidence_rows(ev, 0, len(ev.samples)).replace_schema_metadata(evidence_metadata(ev))


def evidence_rows(ev: Evidence, start: int, stop: int) -> pa.Table:
    """Rows ``start`` to ``stop`` of the evidence table, without its schema metadata (the
    numeric columns are views of the samples; the strings are encoded for these rows)."""
    cols = {}
    for name in EVIDENCE_COLUMNS:
        v = ev.samples[name][start:stop]
        cols[name] = string_runs_array(v) if name in ("series", "phase") else arrow_array(v)
    return pa.Table.from_arrays(list(cols.values()), names=list(cols))


def evidence_metadata(ev: Evidence) -> dict[bytes, bytes]:
    return {
        b"erl_audit.schema_version": EVIDENCE_SCHEMA_VERSION.encode(),
        b"log_id": ev.log_id.encode(),
        b"erl_audit.evidence": json.dumps(_static(ev), ensure_ascii=False).encode(),
    }


def evidence_from_table(table: pa.Table) -> Evidence:
    raw = (table.schema.metadata or {}).get(b"erl_audit.evidence")
    if raw is None:
        from erl_audit.errors import InputError

        raise InputError("evidence.parquet has no erl_audit.evidence metadata.")
    st = json.loads(raw.decode())
    samples = {}
    for name in EVIDENCE_COLUMNS:
        v = numpy_column(table.column(name))
        samples[name] = np.asarray(v, dtype=object) if name in ("series", "phase") else v
    geo = st["geo_origin"]
    return Evidence(
        log_id=st["log_id"],
        start_ns=int(st["start_ns"]),
        end_ns=int(st["end_ns"]),
        frame=st["frame"],
        samples=Table(samples),
        columns={k: tuple(v) for k, v in st["columns"].items()},
        channel_rows={k: int(v) for k, v in st["channel_rows"]},
        channel_map={k: v for k, v in st["channel_map"]},
        vehicle_id=st["vehicle_id"],
        scenario=st["scenario"],
        variant=st["variant"],
        source_path=st["source_path"],
        source_sha256=st["source_sha256"],
        stop_bars=tuple(StopBar(**b) for b in st["stop_bars"]),
        centerline_xy_m=tuple((float(x), float(y)) for x, y in st["centerline_xy_m"]),
        geo_origin=None if geo is None else (float(geo[0]), float(geo[1]), float(geo[2])),
        plan=None if st["plan"] is None else Plan(**st["plan"]),
        quality=tuple(QualityIssue(**q) for q in st["quality"]),
        signal_groups=tuple(st["signal_groups"]),
        max_age_s={k: float(v) for k, v in st["max_age_s"].items()},
    )
