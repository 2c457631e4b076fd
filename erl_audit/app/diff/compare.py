"""One matched log's values compared: the approach values as shown (a change is claimed only
when the shown values differ), the findings matched by kind and overlapping interval, the
manifest facts."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from erl_audit.app.diff.sides import LogAudit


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


def time_digits(*vals: float | None) -> int:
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


#: compared approach values: key, label, unit, decimals (None: text; -1: time, see time_digits)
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


def format_value(v: Any, digits: int | None) -> str:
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
    d = time_digits(a, b) if digits == -1 else digits
    sa, sb = format_value(a, d), format_value(b, d)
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
    return f"{format_value(f['t_start_s'], time_digits(f['t_start_s']))}–{format_value(f['t_end_s'], time_digits(f['t_end_s']))} s"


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


def in_scope(findings: tuple[Mapping[str, Any], ...] | None, k: int) -> list[Mapping[str, Any]]:
    return [f for f in findings or () if int(f["approach"]) == k]


def approach_diff(o: LogAudit, n: LogAudit, k: int) -> ApproachDiff:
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
        found = diff_findings(in_scope(o.findings, k), in_scope(n.findings, k), k)
    return ApproachDiff(k, present, tuple(changes), tuple(found), ao, an)


def manifest_changes(o: LogAudit, n: LogAudit) -> list[Change]:
    keys = set(o.facts) & set(n.facts) if o.partial or n.partial else set(o.facts) | set(n.facts)
    out = []
    for k in sorted(keys):
        a, b = o.facts.get(k), n.facts.get(k)
        if a != b:
            sa = "(none)" if a is None else str(a)
            sb = "(none)" if b is None else str(b)
            out.append(Change(k, k, a, b, None, f"{k} {sa} → {sb}"))
    return out
