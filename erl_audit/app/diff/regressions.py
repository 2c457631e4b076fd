"""The regression rule stated in the README (``erl-audit diff``)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from erl_audit.app.diff.compare import ApproachDiff, in_scope
from erl_audit.app.diff.sides import LogAudit

#: verdicts from best to worst; ERROR: the log could not be audited
VERDICT_RANK: dict[str, int] = {"PASS": 0, "REVIEW": 1, "FAIL": 2, "ERROR": 3}


@dataclass(frozen=True)
class Regression:
    rule: str  # verdict_worse | new_finding_kind | trigger_later | trigger_gone | confirmed_now_missed
    approach: int  # -1: the whole log
    short: str
    sentence: str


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
            had = {f["kind"] for f in in_scope(old.findings, k)}
            fresh = sorted(
                {
                    f["kind"]
                    for f in in_scope(new.findings, k)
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
