"""``erl-audit diff OLD_OUT NEW_OUT``: what changed between two audits of the same logs.

Both sides are output folders as ``erl-audit audit`` writes them (one log's folder holding
``audit.json``, or a fleet folder with ``logs.parquet`` and one folder per log), or one grid
point of an ``erl-audit sweep`` folder (``SWEEP_OUT@N`` or ``SWEEP_OUT@key=value``, read from
``sweep_approaches.parquet``). Nothing is re-audited: the diff reads the artifacts.

Logs are matched by input fingerprint, else by source path, else by log id (the source file
name breaking ties between equal log ids); the rest are listed as present on one side only.
Per matched log and approach it compares the verdict, the Table I trigger, the first
recomputed and the recorded revocation, min τ, time below τ_safe, clearance and energy
(recorded and ERL-gated), the findings (matched by kind and overlapping interval: added,
removed, severity changed, moved) and the manifests. :func:`regressions_of` applies the
regression rule stated in the README; the schema of ``diff.json`` is ``docs/diff.md``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections import defaultdict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from erl_audit.errors import InputError, UsageError

#: version of the ``diff.json`` schema (docs/diff.md)
DIFF_SCHEMA_VERSION = "1"
#: verdicts from best to worst; ERROR: the log could not be audited
VERDICT_RANK: dict[str, int] = {"PASS": 0, "REVIEW": 1, "FAIL": 2, "ERROR": 3}
FAIL_ON = ("regression", "any", "never")
#: the revocation tolerance when a side does not record its configuration (sweep points)
DEFAULT_TOLERANCE_S = 0.5
#: log status, worst first
STATUSES = ("regression", "changed", "other", "same")
#: sweep folders: a point is picked with ``DIR@N`` or ``DIR@key=value[,key=value]``
POINT_SEP = "@"

_EPILOG = """\
examples:
  erl-audit diff audit_before audit_after -o diff_out
  erl-audit diff audit_before/S3_eco_only audit_after/S3_eco_only --fail-on any
  erl-audit diff sweep_out@tau_safe=0.45 sweep_out@tau_safe=0.5
  erl-audit diff sweep_out@0 sweep_out@3 --fail-on never
"""


# --------------------------------------------------------------------------- what is read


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
    import pyarrow.parquet as pq

    try:
        rows = pq.read_table(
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
            f"{root}: {len(stray)} log folder(s) not in logs.parquet (left by an earlier run "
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
    import pyarrow.parquet as pq

    table = root / "sweep_approaches.parquet"
    try:
        t = pq.read_table(table)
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
        srows = pq.read_table(summary, columns=["point", "failed"]).to_pylist()
        failed = sum(int(r["failed"]) for r in srows if int(r["point"]) == point)
        if failed:
            notes.append(
                f"{failed} log(s) of the sweep could not be read and are not in its tables."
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


# --------------------------------------------------------------------------- matching


def _pair_group(
    olds: list[LogAudit], news: list[LogAudit], strict: bool
) -> list[tuple[LogAudit, LogAudit]]:
    """Pairs among logs sharing one key: one each, else by equal source file name, else (not
    strict) in path order."""
    if len(olds) == 1 and len(news) == 1:
        return [(olds[0], news[0])]
    pairs: list[tuple[LogAudit, LogAudit]] = []
    left_o, left_n = list(olds), list(news)
    for o in olds:
        name = Path(o.source_path).name
        same_o = [x for x in left_o if Path(x.source_path).name == name]
        same_n = [x for x in left_n if Path(x.source_path).name == name]
        if name and len(same_o) == 1 and len(same_n) == 1:
            pairs.append((o, same_n[0]))
            left_o.remove(o)
            left_n.remove(same_n[0])
    if not strict:

        def order(e: LogAudit) -> tuple[str, str]:
            return (e.source_path, e.key)

        pairs.extend(zip(sorted(left_o, key=order), sorted(left_n, key=order), strict=False))
    return pairs


MATCH_KEYS: tuple[tuple[str, Callable[[LogAudit], str], bool], ...] = (
    ("fingerprint", lambda e: e.fingerprint, False),
    ("path", lambda e: e.source_path, False),
    ("log_id", lambda e: e.log_id, True),
)


def match_logs(
    old: Sequence[LogAudit], new: Sequence[LogAudit]
) -> tuple[list[tuple[LogAudit, LogAudit, str]], list[LogAudit], list[LogAudit]]:
    """(pairs with the key that matched them, logs only in old, logs only in new)."""
    rest_o, rest_n = list(old), list(new)
    pairs: list[tuple[LogAudit, LogAudit, str]] = []
    for basis, key, strict in MATCH_KEYS:
        go: dict[str, list[LogAudit]] = defaultdict(list)
        gn: dict[str, list[LogAudit]] = defaultdict(list)
        for e in rest_o:
            if key(e):
                go[key(e)].append(e)
        for e in rest_n:
            if key(e):
                gn[key(e)].append(e)
        for k in sorted(set(go) & set(gn)):
            for o, n in _pair_group(go[k], gn[k], strict):
                pairs.append((o, n, basis))
                rest_o.remove(o)
                rest_n.remove(n)
    return pairs, rest_o, rest_n


# --------------------------------------------------------------------------- comparing


@dataclass(frozen=True)
class Change:
    """One compared value that differs (``old``/``new`` None: does not exist)."""

    field: str
    label: str
    old: Any
    new: Any
    delta: float | None
    text: str  # "17.8 → 13.5 s (−4.3 s)", as printed


@dataclass(frozen=True)
class FindingChange:
    status: str  # added | removed | severity | moved
    kind: str
    approach: int
    old: Mapping[str, Any] | None
    new: Mapping[str, Any] | None
    text: str


@dataclass(frozen=True)
class Regression:
    rule: str  # verdict_worse | new_finding_kind | trigger_later | trigger_gone | confirmed_now_missed
    approach: int  # -1: the whole log
    short: str
    sentence: str


@dataclass(frozen=True)
class ApproachDiff:
    index: int
    present: str  # both | old | new
    changes: tuple[Change, ...]
    findings: tuple[FindingChange, ...]
    old: Mapping[str, Any] | None
    new: Mapping[str, Any] | None

    @property
    def changed(self) -> bool:
        return self.present != "both" or bool(self.changes) or bool(self.findings)


@dataclass(frozen=True)
class LogDiff:
    old: LogAudit
    new: LogAudit
    matched_by: str
    verdict: Change | None
    approaches: tuple[ApproachDiff, ...]
    log_findings: tuple[FindingChange, ...]  # whole-log findings (approach −1)
    manifest: tuple[Change, ...]
    regressions: tuple[Regression, ...]

    @property
    def name(self) -> str:
        return self.new.key or self.old.key

    @property
    def decision_changed(self) -> bool:
        """Verdict or a Table I trigger changed (or an approach appeared or vanished)."""
        return self.verdict is not None or any(
            a.present != "both" or any(c.field == "trigger_s" for c in a.changes)
            for a in self.approaches
        )

    @property
    def status(self) -> str:
        if self.regressions:
            return "regression"
        if self.decision_changed:
            return "changed"
        if any(a.changed for a in self.approaches) or self.log_findings or self.manifest:
            return "other"
        return "same"


def _digits_s(*vals: float | None) -> int:
    """Decimals that show every time exactly on the 0.1 s tick grid (more when off it)."""
    d = 1
    for v in vals:
        if v is None:
            continue
        for k in (1, 2, 3):
            d = max(d, k)
            if abs(round(v, k) - v) < 1e-9:
                break
    return d


#: compared approach values: key, label, unit, decimals (None: text; -1: time, see _digits_s)
APPROACH_FIELDS: tuple[tuple[str, str, str, int | None], ...] = (
    ("outcome", "outcome", "", None),
    ("trigger_s", "trigger", "s", -1),
    ("revocation_s", "first revocation", "s", -1),
    ("recorded_revocation_s", "recorded revocation", "s", -1),
    ("min_tau", "min τ", "", 3),
    ("time_below_tau_safe_s", "time below τ_safe", "s", -1),
    ("recorded_clearance_m", "recorded clearance", "m", 1),
    ("gated_clearance_m", "gated clearance", "m", 1),
    ("recorded_energy_kj", "recorded energy", "kJ", 1),
    ("gated_energy_kj", "gated energy", "kJ", 1),
    ("gated_from", "gated drive", "", None),
)


def _fmt(v: Any, digits: int | None) -> str:
    if v is None:
        return "N/A"
    if digits is None:
        return str(v)
    s = f"{float(v):.{digits}f}"
    return s[1:] if s.startswith("-") and float(s) == 0 else s


def compare_value(
    key: str, label: str, unit: str, digits: int | None, a: Any, b: Any
) -> Change | None:
    """A :class:`Change` when ``a`` and ``b`` differ as shown (numbers at ``digits``
    decimals, -1: a time), else None. The delta shown is that of the shown values."""
    d = _digits_s(a, b) if digits == -1 else digits
    sa, sb = _fmt(a, d), _fmt(b, d)
    if sa == sb:
        return None
    u = f" {unit}" if unit else ""
    delta: float | None = None
    text = f"{sa} → {sb}{u}"
    if d is not None and a is not None and b is not None:
        delta = round(float(sb) - float(sa), d)
        text += f" ({delta:+.{d}f}{u})"
    if d is not None:
        text = text.replace("-", "−")  # numbers only: a minus sign
    return Change(key, label, a, b, delta, text)


def _overlap(a: Mapping[str, Any], b: Mapping[str, Any]) -> int | None:
    """Overlap in ns of two half-open finding intervals (an empty one counts as the instant
    it starts), None when they do not overlap."""
    s0, e0 = int(a["t_start_ns"]), int(a["t_end_ns"])
    s1, e1 = int(b["t_start_ns"]), int(b["t_end_ns"])
    lo, hi = max(s0, s1), min(e0, e1)
    if e0 <= s0 or e1 <= s1:
        return 0 if lo <= hi else None
    return hi - lo if lo < hi else None


def _fspan(f: Mapping[str, Any]) -> str:
    return f"{_fmt(f['t_start_s'], _digits_s(f['t_start_s']))}–{_fmt(f['t_end_s'], _digits_s(f['t_end_s']))} s"


def _finding_text(status: str, x: Mapping[str, Any] | None, y: Mapping[str, Any] | None) -> str:
    f = y if x is None else x
    if f is None:
        return ""
    if x is None or y is None:
        return f"{'+' if x is None else '−'} {f['kind']} ({f['severity']}, {_fspan(f)})"
    if status == "severity":
        return f"{f['kind']} {x['severity']} → {y['severity']} ({_fspan(x)} → {_fspan(y)})"
    return f"{f['kind']} moved {_fspan(x)} → {_fspan(y)}"


def diff_findings(
    old: Sequence[Mapping[str, Any]], new: Sequence[Mapping[str, Any]], approach: int
) -> list[FindingChange]:
    """Findings of one scope matched by kind and overlapping interval (largest overlap first);
    unmatched ones are added or removed, matched ones report a severity change or a move."""
    found: list[tuple[str, Mapping[str, Any] | None, Mapping[str, Any] | None]] = []
    for kind in sorted({f["kind"] for f in old} | {f["kind"] for f in new}):
        a = [f for f in old if f["kind"] == kind]
        b = [f for f in new if f["kind"] == kind]
        cands = sorted(
            (-ov, abs(int(x["t_start_ns"]) - int(y["t_start_ns"])), i, j)
            for i, x in enumerate(a)
            for j, y in enumerate(b)
            if (ov := _overlap(x, y)) is not None
        )
        used_a: set[int] = set()
        used_b: set[int] = set()
        for _, _, i, j in cands:
            if i in used_a or j in used_b:
                continue
            used_a.add(i)
            used_b.add(j)
            x, y = a[i], b[j]
            if x["severity"] != y["severity"]:
                found.append(("severity", x, y))
            elif (x["t_start_ns"], x["t_end_ns"]) != (y["t_start_ns"], y["t_end_ns"]):
                found.append(("moved", x, y))
        found += [("removed", x, None) for i, x in enumerate(a) if i not in used_a]
        found += [("added", None, y) for j, y in enumerate(b) if j not in used_b]
    return [
        FindingChange(st, str((y or x or {})["kind"]), approach, x, y, _finding_text(st, x, y))
        for st, x, y in found
    ]


def _scope(findings: tuple[Mapping[str, Any], ...] | None, k: int) -> list[Mapping[str, Any]]:
    return [f for f in findings or () if int(f["approach"]) == k]


def _approach_diff(o: LogAudit, n: LogAudit, k: int) -> ApproachDiff:
    ao = next((a for a in o.approaches if int(a["approach"]) == k), None)
    an = next((a for a in n.approaches if int(a["approach"]) == k), None)
    present = "both" if ao is not None and an is not None else "old" if ao is not None else "new"
    changes: list[Change] = []
    if ao is not None and an is not None:
        for key, label, unit, digits in APPROACH_FIELDS:
            if key not in ao or key not in an:
                continue  # not recorded on one side (an older sweep table)
            c = compare_value(key, label, unit, digits, ao[key], an[key])
            if c is not None:
                changes.append(c)
    found: list[FindingChange] = []
    if o.findings is not None and n.findings is not None:
        found = diff_findings(_scope(o.findings, k), _scope(n.findings, k), k)
    return ApproachDiff(k, present, tuple(changes), tuple(found), ao, an)


def _manifest_changes(o: LogAudit, n: LogAudit) -> list[Change]:
    keys = set(o.facts) & set(n.facts) if o.partial or n.partial else set(o.facts) | set(n.facts)
    out = []
    for k in sorted(keys):
        a, b = o.facts.get(k), n.facts.get(k)
        if a != b:
            sa = "(none)" if a is None else str(a)
            sb = "(none)" if b is None else str(b)
            out.append(Change(k, k, a, b, None, f"{k} {sa} → {sb}"))
    return out


def regressions_of(
    old: LogAudit,
    new: LogAudit,
    approaches: Sequence[ApproachDiff],
) -> list[Regression]:
    """The regression rule (README, ``erl-audit diff``): a verdict worse than before; a
    finding (minor or worse) of a kind the same approach (or the whole log) did not have; a
    Table I trigger later by more than the revocation tolerance, or gone; a revocation that
    was confirmed and is now missed or late."""
    out: list[Regression] = []
    ro, rn = VERDICT_RANK.get(old.verdict), VERDICT_RANK.get(new.verdict)
    if ro is not None and rn is not None and rn > ro:
        out.append(
            Regression(
                "verdict_worse",
                -1,
                f"verdict {old.verdict}→{new.verdict}",
                f"The verdict is worse: {old.verdict} before, {new.verdict} now"
                + (f" ({new.error})" if new.error else "")
                + ".",
            )
        )
    if old.findings is not None and new.findings is not None:
        from erl_audit.result import SEVERITY_RANK

        scopes = sorted({int(f["approach"]) for f in new.findings})
        for k in scopes:
            had = {f["kind"] for f in _scope(old.findings, k)}
            fresh = sorted(
                {
                    f["kind"]
                    for f in _scope(new.findings, k)
                    if f["kind"] not in had and SEVERITY_RANK.get(str(f["severity"]), 0) >= 1
                }
            )
            where = "the whole log" if k < 0 else f"approach {k + 1}"
            for kind in fresh:
                out.append(
                    Regression(
                        "new_finding_kind",
                        k,
                        f"new {kind}",
                        f"A {kind} finding appeared in {where}, which had none before.",
                    )
                )
    tol = new.tolerance_s
    for a in approaches:
        if a.old is None or a.new is None:
            continue
        where = f"approach {a.index + 1}"
        t0, t1 = a.old.get("trigger_s"), a.new.get("trigger_s")
        if t0 is not None and t1 is None:
            out.append(
                Regression(
                    "trigger_gone",
                    a.index,
                    "trigger gone",
                    f"In {where} the gate revoked before the stop bar at {t0:.1f} s before; "
                    "now it does not.",
                )
            )
        elif t0 is not None and t1 is not None and float(t1) - float(t0) > tol + 1e-9:
            out.append(
                Regression(
                    "trigger_later",
                    a.index,
                    f"trigger +{float(t1) - float(t0):.1f} s",
                    f"In {where} the trigger moved from {t0:.1f} s to {t1:.1f} s, later by "
                    f"more than the revocation tolerance ({tol:g} s).",
                )
            )
        oo, on = a.old.get("outcome"), a.new.get("outcome")
        if oo == "confirmed" and on in ("missed", "late"):
            out.append(
                Regression(
                    "confirmed_now_missed",
                    a.index,
                    f"confirmed→{on}",
                    f"In {where} the recorded revocation was confirmed before and is {on} now.",
                )
            )
    return out


def diff_pair(old: LogAudit, new: LogAudit, matched_by: str) -> LogDiff:
    idx = sorted({int(a["approach"]) for a in (*old.approaches, *new.approaches)})
    aps = [_approach_diff(old, new, k) for k in idx]
    log_found: list[FindingChange] = []
    if old.findings is not None and new.findings is not None:
        log_found = diff_findings(_scope(old.findings, -1), _scope(new.findings, -1), -1)
    verdict = compare_value(
        "verdict", "verdict", "", None, old.verdict or None, new.verdict or None
    )
    return LogDiff(
        old,
        new,
        matched_by,
        verdict,
        tuple(aps),
        tuple(log_found),
        tuple(_manifest_changes(old, new)),
        tuple(regressions_of(old, new, aps)),
    )


@dataclass(frozen=True)
class Diff:
    old: AuditSet
    new: AuditSet
    logs: tuple[LogDiff, ...]  # worst first
    only_old: tuple[LogAudit, ...]
    only_new: tuple[LogAudit, ...]
    #: manifest changes every matched log shares (printed once)
    common: tuple[Change, ...]

    @property
    def regressions(self) -> int:
        return sum(len(d.regressions) for d in self.logs)

    @property
    def any_change(self) -> bool:
        return bool(self.only_old or self.only_new) or any(d.status != "same" for d in self.logs)

    def exit_code(self, fail_on: str) -> int:
        if fail_on == "never":
            return 0
        bad = self.regressions > 0 if fail_on == "regression" else self.any_change
        return 1 if bad else 0


def _worst_first(d: LogDiff) -> tuple[int, int, int, str]:
    return (
        STATUSES.index(d.status),
        -VERDICT_RANK.get(d.new.verdict, -1),
        -len(d.regressions),
        d.name,
    )


def diff_sets(old: AuditSet, new: AuditSet) -> Diff:
    """Match the logs of two sides and compare every pair."""
    pairs, only_old, only_new = match_logs(old.logs, new.logs)
    logs = sorted((diff_pair(o, n, basis) for o, n, basis in pairs), key=_worst_first)
    common: list[Change] = []
    if logs:
        first = {c.text for c in logs[0].manifest}
        shared = first.intersection(*({c.text for c in d.manifest} for d in logs[1:]))
        common = [c for c in logs[0].manifest if c.text in shared]
    return Diff(old, new, tuple(logs), tuple(only_old), tuple(only_new), tuple(common))


# --------------------------------------------------------------------------- diff.json


def _log_ref(e: LogAudit) -> dict[str, Any]:
    return {
        "key": e.key,
        "log_id": e.log_id,
        "source_path": e.source_path,
        "input_fingerprint": e.fingerprint or None,
        "verdict": e.verdict or None,
        "error": e.error or None,
    }


def _finding_ref(f: Mapping[str, Any] | None) -> dict[str, Any] | None:
    if f is None:
        return None
    keys = ("kind", "severity", "t_start_ns", "t_end_ns", "t_start_s", "t_end_s", "sentence")
    return {k: f.get(k) for k in keys}


def _finding_change(c: FindingChange) -> dict[str, Any]:
    return {
        "status": c.status,
        "kind": c.kind,
        "approach": c.approach,
        "old": _finding_ref(c.old),
        "new": _finding_ref(c.new),
        "text": c.text,
    }


def _approach_values(a: Mapping[str, Any] | None) -> dict[str, Any] | None:
    if a is None:
        return None
    return {k: a.get(k) for k, *_ in APPROACH_FIELDS}


def diff_document(diff: Diff) -> dict[str, Any]:
    """The ``diff.json`` document (schema: docs/diff.md)."""
    from erl_audit import __version__

    def side(s: AuditSet) -> dict[str, Any]:
        return {
            "spec": s.spec,
            "kind": s.kind,
            "logs": len(s.logs),
            "params": dict(s.params),
            "notes": list(s.notes),
        }

    logs = []
    for d in diff.logs:
        logs.append(
            {
                "name": d.name,
                "status": d.status,
                "row": log_row(d),
                "listed": listed(d, diff.common),
                "decision_changed": d.decision_changed,
                "matched_by": d.matched_by,
                "old": _log_ref(d.old),
                "new": _log_ref(d.new),
                "verdict": {"old": d.old.verdict or None, "new": d.new.verdict or None},
                "findings_compared": d.old.findings is not None and d.new.findings is not None,
                "regressions": [asdict(r) for r in d.regressions],
                "manifest": [asdict(c) for c in d.manifest],
                "log_findings": [_finding_change(c) for c in d.log_findings],
                "approaches": [
                    {
                        "index": a.index,
                        "present": a.present,
                        "changed": a.changed,
                        "changes": [asdict(c) for c in a.changes],
                        "findings": [_finding_change(c) for c in a.findings],
                        "old": _approach_values(a.old),
                        "new": _approach_values(a.new),
                    }
                    for a in d.approaches
                ],
            }
        )
    doc: dict[str, Any] = {
        "schema_version": DIFF_SCHEMA_VERSION,
        "tool_version": __version__,
        "old": side(diff.old),
        "new": side(diff.new),
        "summary": summary_counts(diff),
        "common_manifest": [asdict(c) for c in diff.common],
        "decision_changed": [d.name for d in diff.logs if d.decision_changed],
        "logs": logs,
        "only_old": [_log_ref(e) for e in diff.only_old],
        "only_new": [_log_ref(e) for e in diff.only_new],
    }
    from erl_audit.output import _clean

    safe: dict[str, Any] = _clean(doc)
    return safe


def summary_counts(diff: Diff) -> dict[str, Any]:
    """The counts at the top of every output (``summary`` in diff.json)."""
    return {
        "matched": len(diff.logs),
        "matched_by": {b: sum(1 for d in diff.logs if d.matched_by == b) for b, _, _ in MATCH_KEYS},
        "only_old": len(diff.only_old),
        "only_new": len(diff.only_new),
        **{s: sum(1 for d in diff.logs if d.status == s) for s in STATUSES},
        "decision_changed": sum(1 for d in diff.logs if d.decision_changed),
        "regressions": diff.regressions,
        "any_change": diff.any_change,
    }


# --------------------------------------------------------------------------- text outputs


def _first_change(d: LogDiff, key: str) -> str:
    """``key`` of the first approach where it changed (``old → new``, the ``→`` spaced), of
    the first approach on one side only (``N/A`` on the other), else its unchanged value."""
    for a in d.approaches:
        for c in a.changes:
            if c.field == key:
                return c.text.split(" (")[0].removesuffix(" s")
        if a.present != "both":
            v = (a.old or a.new or {}).get(key)
            shown = _fmt(v, _digits_s(v)).replace("-", "−")
            return f"{shown} → N/A" if a.present == "old" else f"N/A → {shown}"
    a0 = next((a.new or a.old for a in d.approaches), None)
    v = None if a0 is None else a0.get(key)
    return _fmt(v, _digits_s(v)).replace("-", "−")


def _finding_counts(d: LogDiff) -> str:
    allf = [*d.log_findings, *(c for a in d.approaches for c in a.findings)]
    parts = [
        f"{sign}{n}"
        for sign, st in (("+", "added"), ("−", "removed"), ("~", "severity"))
        if (n := sum(1 for c in allf if c.status == st))
    ]
    return " ".join(parts) or "·"


#: the cells of one changed log's row, as printed (terminal, diff.md, diff.html)
ROW_CELLS = ("verdict", "trigger", "first_revocation", "findings", "regressions")


def log_row(d: LogDiff) -> dict[str, str]:
    """One changed log as printed: verdict, Table I trigger and first revocation (old→new,
    or the value when unchanged) of its first changed approach, findings (+added −removed
    ~severity), the regressions."""
    verdict = d.verdict.text if d.verdict is not None else d.new.verdict or "?"
    return {
        "verdict": verdict.replace(" → ", "→"),
        "trigger": _first_change(d, "trigger_s").replace(" → ", "→"),
        "first_revocation": _first_change(d, "revocation_s").replace(" → ", "→"),
        "findings": _finding_counts(d),
        "regressions": "; ".join(r.short for r in d.regressions),
    }


def listed(d: LogDiff, common: Sequence[Change]) -> bool:
    """Whether a log gets a row: it differs in more than the manifest changes every matched
    log shares (those are printed once, above the rows)."""
    own = [c for c in d.manifest if c not in common]
    return d.status != "same" and (d.status != "other" or bool(own) or _has_changes(d))


def _has_changes(d: LogDiff) -> bool:
    return bool(d.log_findings) or any(a.changed for a in d.approaches)


def _rows(diff: Diff) -> list[tuple[str, ...]]:
    return [(d.name, *log_row(d).values()) for d in diff.logs if listed(d, diff.common)]


def _shared_only(diff: Diff) -> str:
    n = sum(1 for d in diff.logs if d.status == "other" and not listed(d, diff.common))
    return f"{n} log(s) differ only in the manifest changes every log shares" if n else ""


def _summary_lines(diff: Diff) -> list[str]:
    s = summary_counts(diff)
    by = ", ".join(f"{n} by {b.replace('_', ' ')}" for b, n in s["matched_by"].items() if n)
    lines = [
        f"erl-audit diff: {diff.old.spec} → {diff.new.spec}",
        f"logs: {s['matched']} matched ({by or 'none'}), {s['only_old']} only in old, "
        f"{s['only_new']} only in new",
    ]
    if diff.common:
        lines.append("every matched log: " + "; ".join(c.text for c in diff.common))
    lines.append(
        f"{s['decision_changed']} with verdict or trigger changed, "
        f"{s['other']} with other changes, {s['same']} unchanged; "
        f"{s['regressions']} regression(s) in {s['regression']} log(s)"
    )
    return lines


def _notes(diff: Diff) -> list[str]:
    return [*diff.old.notes, *(n for n in diff.new.notes if n not in diff.old.notes)]


def terminal_summary(diff: Diff) -> str:
    """What ``erl-audit diff`` prints: changes only, worst first."""
    lines = _summary_lines(diff)
    if not diff.any_change:
        lines.append("no change")
    rows = _rows(diff)
    if rows:
        head = ("log", "verdict", "trigger [s]", "first rev. [s]", "findings", "regressions")
        w = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
        lines.append("")
        for r in [head, *rows]:
            lines.append("  ".join(c.ljust(w[i]) for i, c in enumerate(r)).rstrip())
    if _shared_only(diff):
        lines.append(_shared_only(diff))
    for d in diff.logs:
        own = [c.text for c in d.manifest if c not in diff.common]
        if own:
            lines.append(f"manifest of {d.name}: " + "; ".join(own))
    for title, group in (("only in old", diff.only_old), ("only in new", diff.only_new)):
        if group:
            lines.append(f"{title}: " + ", ".join(e.key or e.log_id for e in group))
    lines.extend(f"note: {n}" for n in _notes(diff))
    return "\n".join(lines)


def _md(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def diff_markdown(diff: Diff) -> str:
    """``diff.md``: the summary for a CI job summary (GitHub-flavoured Markdown)."""
    out = ["## erl-audit diff", ""]
    out += [f"- {_md(x)}" for x in _summary_lines(diff)[1:]]
    out.append("")
    rows = _rows(diff)
    if rows:
        out.append(
            "| log | verdict | trigger [s] | first revocation [s] | findings | regressions |"
        )
        out.append("|---|---|---|---|---|---|")
        for r in rows:
            out.append("| " + " | ".join(_md(x) for x in r) + " |")
        out.append("")
    else:
        out += ["No change.", ""] if not diff.any_change else []
    if _shared_only(diff):
        out += [_shared_only(diff) + ".", ""]
    regs = [(d, r) for d in diff.logs for r in d.regressions]
    if regs:
        out.append("### Regressions")
        out.append("")
        out += [f"- **{_md(d.name)}**: {_md(r.sentence)}" for d, r in regs]
        out.append("")
    for title, group in (("Only in old", diff.only_old), ("Only in new", diff.only_new)):
        if group:
            out.append(f"### {title}")
            out.append("")
            out += [f"- {_md(e.key or e.log_id)} ({_md(e.source_path)})" for e in group]
            out.append("")
    notes = _notes(diff)
    if notes:
        out += [f"> {_md(n)}" for n in notes]
        out.append("")
    return "\n".join(out)


# --------------------------------------------------------------------------- overlays


def load_tau(folder: str, approach: int, start_ns: int | None) -> tuple[Any, Any] | None:
    """(seconds since the log start, τ) of one approach's ticks from ``timeline.parquet``;
    None when the folder has no timeline."""
    if not folder or start_ns is None:
        return None
    import numpy as np
    import pyarrow.parquet as pq

    try:
        t = pq.read_table(Path(folder) / "timeline.parquet", columns=["t_ns", "approach", "tau"])
    except Exception as err:
        raise InputError(f"{folder}/timeline.parquet cannot be read ({err}).") from None
    ap = np.asarray(t.column("approach"))
    sel = ap == approach
    t_s = (np.asarray(t.column("t_ns"))[sel] - start_ns).astype(np.float64) / 1e9
    return t_s, np.asarray(t.column("tau"), dtype=np.float64)[sel]


def overlays(diff: Diff) -> list[Any]:
    """The two trust traces of every changed approach both sides have a timeline of."""
    from reports.diff_html import Overlay

    out: list[Any] = []
    for n, d in enumerate(diff.logs):
        for a in d.approaches:
            if not a.changed or a.present != "both" or a.old is None or a.new is None:
                continue
            old = load_tau(d.old.folder, a.index, d.old.start_ns)
            new = load_tau(d.new.folder, a.index, d.new.start_ns)
            if old is None or new is None:
                continue
            out.append(
                Overlay(
                    elem_id=f"overlay-{n + 1}-{a.index + 1}",
                    log=d.name,
                    approach=a.index,
                    t_old=old[0],
                    tau_old=old[1],
                    t_new=new[0],
                    tau_new=new[1],
                    tau_safe_old=d.old.tau_safe,
                    tau_safe_new=d.new.tau_safe,
                    revocation_old_s=a.old.get("revocation_s"),
                    revocation_new_s=a.new.get("revocation_s"),
                )
            )
    return out


# --------------------------------------------------------------------------- the command


@dataclass(frozen=True)
class DiffOptions:
    """What ``erl-audit diff`` was asked to do."""

    old: str
    new: str
    out: Path
    fail_on: str = "regression"
    html: bool = True


def write_outputs(diff: Diff, out: Path, html: bool = True) -> list[Path]:
    """``diff.json``, ``diff.md`` and (with ``html``) ``diff.html`` into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    doc = diff_document(diff)
    paths = [out / "diff.json", out / "diff.md"]
    paths[0].write_text(
        json.dumps(doc, indent=2, sort_keys=True, ensure_ascii=False, allow_nan=False) + "\n",
        encoding="utf-8",
    )
    paths[1].write_text(diff_markdown(diff), encoding="utf-8")
    if html:
        from reports.diff_html import write_diff_html

        paths.append(write_diff_html(doc, overlays(diff), out / "diff.html"))
    return paths


def diff_outputs(old: str, new: str) -> Diff:
    """The diff of two output folders (or sweep points) as spelled on the command line."""
    return diff_sets(read_side(old), read_side(new))


def add_diff_parser(sub: Any) -> argparse.ArgumentParser:
    """Add ``diff`` to the ``erl-audit`` subcommands."""
    p: argparse.ArgumentParser = sub.add_parser(
        "diff",
        help="what changed between two audits of the same logs (exit 1 on a regression)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=_EPILOG,
    )
    p.add_argument("old", metavar="OLD_OUT", help="the earlier audit's output folder")
    p.add_argument("new", metavar="NEW_OUT", help="the later audit's output folder")
    g = p.add_argument_group("output")
    g.add_argument(
        "-o",
        "--out",
        type=Path,
        default=Path("diff_out"),
        help="where diff.json, diff.md and diff.html go (default: diff_out)",
    )
    g.add_argument("--no-html", action="store_true", help="do not write diff.html")
    g.add_argument(
        "--fail-on",
        choices=FAIL_ON,
        default="regression",
        help="exit 1 on a regression (default), on any change, or never",
    )
    return p


def run_diff(ns: argparse.Namespace) -> int:
    """``erl-audit diff``: print the summary, write the outputs, return the exit code."""
    opts = DiffOptions(ns.old, ns.new, ns.out, ns.fail_on, not ns.no_html)
    diff = diff_outputs(opts.old, opts.new)
    print(terminal_summary(diff))
    written = write_outputs(diff, opts.out, opts.html)
    print(f"wrote {', '.join(str(p) for p in written)}", file=sys.stderr)
    return diff.exit_code(opts.fail_on)
