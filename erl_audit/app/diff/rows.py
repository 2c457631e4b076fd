"""What every output of the diff shows: the summary counts and one row per changed log
(terminal, diff.md, diff.json, diff.html)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from erl_audit.app.diff.compare import Change, format_value, time_digits
from erl_audit.app.diff.match import MATCH_KEYS
from erl_audit.app.diff.result import STATUSES, Diff, LogDiff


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


def _first_change(d: LogDiff, key: str) -> str:
    """``key`` of the first approach where it changed (``old → new``, the ``→`` spaced), of
    the first approach on one side only (``N/A`` on the other), else its unchanged value."""
    for a in d.approaches:
        for c in a.changes:
            if c.field == key:
                return c.text.split(" (")[0].removesuffix(" s")
        if a.present != "both":
            v = (a.old or a.new or {}).get(key)
            shown = format_value(v, time_digits(v)).replace("-", "−")
            return f"{shown} → N/A" if a.present == "old" else f"N/A → {shown}"
    a0 = next((a.new or a.old for a in d.approaches), None)
    v = None if a0 is None else a0.get(key)
    return format_value(v, time_digits(v)).replace("-", "−")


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
