"""The diff of two sides: every matched pair of logs compared, worst first."""

from __future__ import annotations

from dataclasses import dataclass

from erl_audit.app.diff.compare import (
    ApproachDiff,
    Change,
    FindingChange,
    approach_diff,
    compare_value,
    diff_findings,
    in_scope,
    manifest_changes,
)
from erl_audit.app.diff.match import match_logs
from erl_audit.app.diff.regressions import VERDICT_RANK, Regression, regressions_of
from erl_audit.app.diff.sides import AuditSet, LogAudit

#: log status, worst first
STATUSES = ("regression", "changed", "other", "same")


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


def diff_pair(old: LogAudit, new: LogAudit, matched_by: str) -> LogDiff:
    idx = sorted({int(a["approach"]) for a in (*old.approaches, *new.approaches)})
    aps = [approach_diff(old, new, k) for k in idx]
    log_found: list[FindingChange] = []
    if old.findings is not None and new.findings is not None:
        log_found = diff_findings(in_scope(old.findings, -1), in_scope(new.findings, -1), -1)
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
        tuple(manifest_changes(old, new)),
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
