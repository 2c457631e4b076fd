"""The text outputs: what ``erl-audit diff`` prints and ``diff.md``."""

from __future__ import annotations

from erl_audit.app.diff.result import Diff
from erl_audit.app.diff.rows import listed, log_row, summary_counts
from erl_audit.numbers import count_words


def _rows(diff: Diff) -> list[tuple[str, ...]]:
    return [(d.name, *log_row(d).values()) for d in diff.logs if listed(d, diff.common)]


def _shared_only(diff: Diff) -> str:
    n = sum(1 for d in diff.logs if d.status == "other" and not listed(d, diff.common))
    return (
        f"{count_words(n, 'log')} {'differs' if n == 1 else 'differ'} only in the manifest changes every log shares"
        if n
        else ""
    )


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
        f"{count_words(s['regressions'], 'regression')} in {count_words(s['regression'], 'log')}"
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
