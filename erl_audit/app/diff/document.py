"""``diff.json`` (schema: docs/diff.md)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict
from typing import Any

from erl_audit.app.diff.compare import APPROACH_FIELDS, FindingChange
from erl_audit.app.diff.result import Diff
from erl_audit.app.diff.rows import listed, log_row, summary_counts
from erl_audit.app.diff.sides import AuditSet, LogAudit

#: version of the ``diff.json`` schema (docs/diff.md)
DIFF_SCHEMA_VERSION = "1"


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
