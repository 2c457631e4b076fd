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

One job per module:

- :mod:`.sides`: read one side (:class:`LogAudit`, :class:`AuditSet`, :func:`read_side`);
- :mod:`.match`: pair the logs of the two sides (:func:`match_logs`);
- :mod:`.compare`: compare a pair's approach values, findings and manifests;
- :mod:`.regressions`: the regression rule (:func:`regressions_of`);
- :mod:`.result`: the diff of a pair and of two sides (:func:`diff_pair`, :func:`diff_sets`);
- :mod:`.rows`: the summary counts and the row of a changed log, shared by every output;
- :mod:`.document`: ``diff.json``; :mod:`.text`: the terminal summary and ``diff.md``;
  :mod:`.overlays`: the trust traces ``diff.html`` overlays;
- :mod:`.command`: the subcommand (:func:`add_diff_parser`, :func:`run_diff`).
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from erl_audit.app.diff.command import add_diff_parser, diff_outputs, run_diff, write_outputs
    from erl_audit.app.diff.compare import compare_value, diff_findings
    from erl_audit.app.diff.document import diff_document
    from erl_audit.app.diff.match import match_logs
    from erl_audit.app.diff.regressions import regressions_of
    from erl_audit.app.diff.result import STATUSES, Diff, diff_pair, diff_sets
    from erl_audit.app.diff.sides import AuditSet, LogAudit, read_side

#: where each re-exported name lives: imported on first use (PEP 562), so that the CLI's
#: ``erl_audit.app.diff.command`` (every run's parser) does not import the whole diff
_HOME = {
    "add_diff_parser": "command",
    "diff_outputs": "command",
    "run_diff": "command",
    "write_outputs": "command",
    "compare_value": "compare",
    "diff_findings": "compare",
    "diff_document": "document",
    "match_logs": "match",
    "regressions_of": "regressions",
    "STATUSES": "result",
    "Diff": "result",
    "diff_pair": "result",
    "diff_sets": "result",
    "AuditSet": "sides",
    "LogAudit": "sides",
    "read_side": "sides",
}


def __getattr__(name: str) -> Any:
    home = _HOME.get(name)
    if home is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(import_module(f"{__name__}.{home}"), name)


__all__ = [
    "STATUSES",
    "AuditSet",
    "Diff",
    "LogAudit",
    "add_diff_parser",
    "compare_value",
    "diff_document",
    "diff_findings",
    "diff_outputs",
    "diff_pair",
    "diff_sets",
    "match_logs",
    "read_side",
    "regressions_of",
    "run_diff",
    "write_outputs",
]
