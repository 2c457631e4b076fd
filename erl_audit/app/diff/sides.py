"""The two sides of a diff, read from their artifacts: an audit's output folder (one log's
folder holding ``audit.json``, or a fleet folder with ``logs.parquet`` and one folder per
log) or one grid point of a sweep folder (``SWEEP_OUT@N`` or ``SWEEP_OUT@key=value``, read
from ``sweep_approaches.parquet``). Nothing is re-audited."""

from __future__ import annotations

import json
import math
from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from erl_audit.errors import InputError, UsageError
from erl_audit.numbers import count_words

#: the revocation tolerance when a side does not record its configuration (sweep points)
DEFAULT_TOLERANCE_S = 0.5
#: sweep folders: a point is picked with ``DIR@N`` or ``DIR@key=value[,key=value]``
POINT_SEP = "@"


@dataclass(frozen=True)
class LogAudit:
    """One log as one side of the diff recorded it."""

    key: str  # folder name under the output folder (sweep: the source's file name)
    log_id: str
    source_path: str
    fingerprint: str
    verdict: str  # PASS | REVIEW | FAIL | ERROR, "" when not recorded
    error: str = ""
    #: :func:`erl_audit.summary.approach_rows` records (sweep: the sweep_approaches rows)
    approaches: tuple[Mapping[str, Any], ...] = ()
    #: :func:`erl_audit.summary.finding_rows` records; None: not recorded
    findings: tuple[Mapping[str, Any], ...] | None = ()
    #: the compared manifest facts, flat (``config.tau_safe``, ``channel_map.gnss``, …)
    facts: Mapping[str, Any] = field(default_factory=dict)
    #: True when ``facts`` holds only part of the manifest (a sweep point)
    partial: bool = False
    folder: str = ""  # where timeline.parquet is ("" none)
    start_ns: int | None = None
    tolerance_s: float = DEFAULT_TOLERANCE_S
    tau_safe: float | None = None


@dataclass(frozen=True)
class AuditSet:
    """One side: every log of an output folder or of a sweep point."""

    spec: str
    kind: str  # "audit" | "sweep point"
    logs: tuple[LogAudit, ...]
    notes: tuple[str, ...] = ()
    params: Mapping[str, Any] = field(default_factory=dict)


def _load_json(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as err:
        raise InputError(f"Cannot read {str(path)!r} ({err.strerror}).") from None
    except ValueError:
        raise InputError(f"{str(path)!r} is not valid JSON.") from None
    if not isinstance(data, dict):
        raise InputError(f"{str(path)!r} is not an erl-audit audit.json (not a JSON object).")
    return data


def _flat(prefix: str, value: Any, out: dict[str, Any]) -> None:
    if isinstance(value, Mapping):
        for k, v in value.items():
            _flat(f"{prefix}.{k}", v, out)
    else:
        out[prefix] = value


def manifest_facts(audit: Mapping[str, Any]) -> dict[str, Any]:
    """The manifest values a diff compares, flat: schema, tool and spec versions, belief and
    route source, frame, mapping, input fingerprint, ``config.*``, ``channel_map.*``,
    ``decoders.*``."""
    man = audit.get("manifest") or {}
    extra = man.get("extra") or {}
    from erl_audit.output import input_fingerprint

    out: dict[str, Any] = {
        "schema_version": audit.get("schema_version"),
        "tool_version": man.get("tool_version"),
        "spec_version": man.get("spec_version"),
        "belief_source": man.get("belief_source"),
        "route_source": man.get("route_source")
        or extra.get("route_source")
        or extra.get("route_file"),
        "frame": man.get("frame"),
        "mapping": extra.get("mapping"),
        "input_fingerprint": input_fingerprint(audit) or None,
    }
    for group, value in (
        ("config", man.get("config") or {}),
        ("channel_map", man.get("channel_map") or {}),
        ("decoders", extra.get("decoders") or {}),
    ):
        _flat(group, value, out)
    return {k: v for k, v in out.items() if v is not None}


def log_from_audit(audit: Mapping[str, Any], folder: Path, where: str) -> LogAudit:
    """A :class:`LogAudit` from one ``audit.json`` dictionary."""
    from erl_audit.output import input_fingerprint
    from erl_audit.summary import approach_rows, finding_rows

    try:
        man = audit["manifest"]
        cfg = man["config"]
        return LogAudit(
            key=folder.name,
            log_id=str(audit["log_id"]),
            source_path=str(man["input"].get("path") or ""),
            fingerprint=input_fingerprint(audit),
            verdict=str(audit["verdict"]),
            approaches=tuple(approach_rows(audit)),
            findings=tuple(finding_rows(audit)),
            facts=manifest_facts(audit),
            folder=str(folder) if (folder / "timeline.parquet").is_file() else "",
            start_ns=int(man["input"]["start_ns"]),
            tolerance_s=float(cfg.get("revocation_tolerance_s", DEFAULT_TOLERANCE_S)),
            tau_safe=float(cfg["tau_safe"]),
        )
    except (KeyError, TypeError, ValueError) as err:
        raise InputError(
            f"{where} is not an erl-audit audit.json of schema 1 (missing or bad {err})."
        ) from None


def _read_log_folder(folder: Path) -> LogAudit:
    path = folder / "audit.json"
    return log_from_audit(_load_json(path), folder, repr(str(path)))


def _read_fleet(root: Path) -> tuple[list[LogAudit], list[str]]:
    """Every log of a fleet output folder: the logs ``logs.parquet`` lists (failed ones
    included), or, without that table, every sub-folder holding an ``audit.json``."""
    notes: list[str] = []
    subs = sorted(p for p in root.iterdir() if p.is_dir() and (p / "audit.json").is_file())
    table = root / "logs.parquet"
    if not table.is_file():
        return [_read_log_folder(p) for p in subs], notes
    from erl_audit.arrow import read_parquet

    try:
        rows = read_parquet(
            table, columns=["log_key", "log_id", "source_path", "status", "error"]
        ).to_pylist()
    except Exception as err:  # pyarrow raises several types for a bad file
        raise InputError(f"{str(table)!r} is not a readable fleet table ({err}).") from None
    logs: list[LogAudit] = []
    seen: set[str] = set()
    for r in rows:
        ident = str(r["log_key"] or r["source_path"])
        if ident in seen:
            continue
        seen.add(ident)
        if r["status"] == "failed" or not r["log_key"]:
            src = str(r["source_path"] or "")
            logs.append(
                LogAudit(
                    key=Path(src).name,
                    log_id=str(r["log_id"] or Path(src).name),
                    source_path=src,
                    fingerprint="",
                    verdict="ERROR",
                    error=str(r["error"] or "could not be audited"),
                    findings=None,
                    partial=True,  # no manifest to compare
                )
            )
            continue
        sub = root / str(r["log_key"])
        if not (sub / "audit.json").is_file():
            raise InputError(
                f"{str(table)!r} lists the log {r['log_key']!r}, but "
                f"{str(sub / 'audit.json')!r} is missing."
            )
        logs.append(_read_log_folder(sub))
    listed = {str(r["log_key"]) for r in rows if r["log_key"]}
    stray = [p.name for p in subs if p.name not in listed]
    if stray:
        notes.append(
            f"{root}: {count_words(len(stray), 'log folder')} not in logs.parquet (left by an earlier run "
            f"for other inputs) not compared: {', '.join(stray)}."
        )
    return logs, notes


def _sweep_params(columns: Sequence[str]) -> list[str]:
    """The ``--set`` key columns of ``sweep_approaches.parquet``: between point and log_id."""
    return list(columns[1 : columns.index("log_id")])


def _pick_point(rows: Sequence[Mapping[str, Any]], params: Sequence[str], sel: str) -> int:
    points: dict[int, dict[str, Any]] = {}
    for r in rows:
        points.setdefault(int(r["point"]), {k: r[k] for k in params})
    choices = "; ".join(
        f"{i}: " + ", ".join(f"{k}={v}" for k, v in pt.items()) for i, pt in sorted(points.items())
    )
    if sel.strip().isdigit():
        i = int(sel)
        if i not in points:
            raise UsageError(f"The sweep has no point {i}; its points are {choices}.")
        return i
    want: dict[str, str] = {}
    for part in sel.split(","):
        k, eq, v = part.partition("=")
        if not eq or k.strip() not in params:
            raise UsageError(
                f"Pick a sweep point as DIR@N or DIR@key=value with key one of "
                f"{', '.join(params)} (got {sel!r})."
            )
        want[k.strip()] = v.strip()

    def same(a: Any, b: str) -> bool:
        if isinstance(a, str):
            return a == b
        try:
            return math.isclose(float(a), float(b), rel_tol=1e-9, abs_tol=1e-12)
        except ValueError:
            return False

    hits = [i for i, pt in points.items() if all(same(pt[k], v) for k, v in want.items())]
    if len(hits) != 1:
        what = "no point" if not hits else f"{len(hits)} points"
        raise UsageError(f"{sel!r} selects {what} of the sweep; its points are {choices}.")
    return hits[0]


def _read_sweep_point(root: Path, sel: str) -> AuditSet:
    from erl_audit.arrow import read_parquet

    table = root / "sweep_approaches.parquet"
    try:
        t = read_parquet(table)
    except Exception as err:
        raise InputError(f"{str(table)!r} is not a readable sweep table ({err}).") from None
    params = _sweep_params(t.column_names)
    rows = t.to_pylist()
    point = _pick_point(rows, params, sel)
    mine = [r for r in rows if int(r["point"]) == point]
    by_src: dict[str, list[Mapping[str, Any]]] = defaultdict(list)
    for r in mine:
        by_src[str(r["source_path"])].append(r)
    pt = {k: mine[0][k] for k in params} if mine else {}
    tol = float(pt.get("revocation_tolerance_s", DEFAULT_TOLERANCE_S))
    logs = []
    for src, aps in sorted(by_src.items()):
        aps = sorted(aps, key=lambda r: int(r["approach"]))
        first = aps[0]
        found: tuple[Mapping[str, Any], ...] | None = None
        if "findings_json" in first:
            found = tuple(f for r in aps for f in json.loads(r["findings_json"] or "[]"))
        facts: dict[str, Any] = {f"config.{k}": v for k, v in pt.items()}
        if first.get("tool_version"):
            facts["tool_version"] = first["tool_version"]
        logs.append(
            LogAudit(
                key=Path(src).name,
                log_id=str(first["log_id"]),
                source_path=src,
                fingerprint=str(first.get("input_sha256") or ""),
                verdict=str(first.get("verdict") or ""),
                approaches=tuple(aps),
                findings=found,
                facts=facts,
                partial=True,
                tolerance_s=tol,
                tau_safe=float(pt["tau_safe"]) if "tau_safe" in pt else None,
            )
        )
    notes = [f"sweep point {point} of {root}: " + ", ".join(f"{k}={v}" for k, v in pt.items())]
    summary = root / "sweep.parquet"
    if summary.is_file():
        srows = read_parquet(summary, columns=["point", "failed"]).to_pylist()
        failed = sum(int(r["failed"]) for r in srows if int(r["point"]) == point)
        if failed:
            notes.append(
                f"{count_words(failed, 'log')} of the sweep could not be read and are not in its tables."
            )
    notes.append("A sweep keeps no timeline: its trust traces cannot be overlaid.")
    return AuditSet(f"{root}{POINT_SEP}{sel}", "sweep point", tuple(logs), tuple(notes), pt)


def read_side(spec: str) -> AuditSet:
    """One side of the diff from its command-line spelling (see the module docstring)."""
    path, sel = Path(spec), ""
    if not path.exists() and POINT_SEP in spec:
        base, _, sel = spec.rpartition(POINT_SEP)
        path = Path(base)
    if not path.is_dir():
        raise UsageError(f"No such output folder: {spec!r}.")
    if (path / "sweep_approaches.parquet").is_file():
        if not sel:
            raise UsageError(
                f"{spec!r} is a sweep output: pick one of its grid points as "
                f"{spec}{POINT_SEP}N or {spec}{POINT_SEP}key=value."
            )
        return _read_sweep_point(path, sel)
    if sel:
        raise UsageError(f"{str(path)!r} is not a sweep output, so {sel!r} selects nothing.")
    if (path / "audit.json").is_file():
        return AuditSet(spec, "audit", (_read_log_folder(path),))
    logs, notes = _read_fleet(path)
    if not logs:
        raise UsageError(
            f"{spec!r} is not an erl-audit output folder (no audit.json, logs.parquet or "
            "sweep_approaches.parquet in it)."
        )
    return AuditSet(spec, "audit", tuple(logs), tuple(notes))
