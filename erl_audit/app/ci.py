"""The CI files of a fleet output (DESIGN §9): ``summary.json`` (machine-readable totals),
``summary.md`` (a CI job summary, e.g. ``$GITHUB_STEP_SUMMARY``) and ``junit.xml`` (one test
case per log). Built from the fleet's :class:`~erl_audit.summary.LogSummary` records; the
formats are documented in ``docs/tables.md``.

Log-derived text (ids, paths, sentences) is made safe for each format: control characters
shown as escapes (they are not even allowed in XML), Markdown and HTML syntax escaped.
"""

from __future__ import annotations

import datetime as _dt
import json
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from erl_audit.app.outdir import write_text_atomic
from erl_audit.app.terminal import cell
from erl_audit.numbers import count_words
from erl_audit.result import FINDING_KINDS, SEVERITY_RANK
from erl_audit.summary import VERDICT_ORDER, LogSummary, pooled_rates, severity_order
from erl_audit.wording import fmt_num

#: version of the summary.json layout
CI_SCHEMA_VERSION = "1"

#: what each exit code means (DESIGN §9), as summary.json and summary.md state it
EXIT_MEANING: dict[int, str] = {
    0: "clean",
    1: "findings at or above --fail-on",
    2: "bad input or usage",
    3: "internal error",
    4: "incomplete: a log could not be read",
    130: "interrupted",
}


def fails(worst: str, fail_on: str) -> bool:
    """Whether a log whose worst finding is ``worst`` fails ``--fail-on``."""
    return fail_on != "never" and SEVERITY_RANK.get(worst, 0) >= SEVERITY_RANK[fail_on]


def summary_dict(
    rows: Sequence[LogSummary],
    *,
    exit_code: int,
    fail_on: str,
    planned: int,
    tool_version: str,
    generated_at: str,
) -> dict[str, Any]:
    """``summary.json``: totals of the run and one short item per log, worst first."""
    fleet = pooled_rates(rows)[0]
    return {
        "schema_version": CI_SCHEMA_VERSION,
        "tool_version": tool_version,
        "generated_at": generated_at,
        "exit_code": exit_code,
        "exit_meaning": EXIT_MEANING.get(exit_code, ""),
        "fail_on": fail_on,
        "logs": {
            "planned": planned,
            "done": len(rows),
            "audited": sum(1 for r in rows if r.status == "audited"),
            "skipped": sum(1 for r in rows if r.status == "skipped"),
            "failed": sum(1 for r in rows if r.error),
            "failing": sum(1 for r in rows if not r.error and fails(r.worst, fail_on)),
        },
        "verdicts": {v: sum(1 for r in rows if r.verdict == v) for v in VERDICT_ORDER},
        "findings": {k: sum(r.count(k) for r in rows if not r.error) for k in FINDING_KINDS},
        "approaches": {
            "total": fleet.approaches,
            "revocation_required": fleet.required,
            "missed": fleet.missed,
            "late": fleet.late,
            "confirmed": fleet.confirmed,
            "spurious": fleet.spurious,
            "recorded_hazards": fleet.hazards,
            "hazards_prevented": fleet.prevented,
        },
        "items": [_item(r, fail_on) for r in severity_order(rows)],
    }


def _item(r: LogSummary, fail_on: str) -> dict[str, Any]:
    return {
        "log_key": r.key or None,
        "log_id": r.log_id,
        "source_path": r.path,
        "status": r.status,
        "verdict": r.verdict,
        "worst_severity": None if r.error else r.worst,
        "fails": bool(r.error) or fails(r.worst, fail_on),
        "error": r.error or None,
        "report_html": f"{r.key}/report.html" if "report.html" in r.outputs else None,
    }


_MD_SPECIAL = re.compile(r"([\\`*_{}\[\]()#+\-.!|~>])")


def _md(text: str) -> str:
    """Log-derived text for a Markdown table cell: control characters escaped, HTML and
    Markdown syntax neutralised (nothing in a log name can become a link, tag or column)."""
    s = cell(text).replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
    return _MD_SPECIAL.sub(r"\\\1", s)


def _num(v: float | None) -> str:
    return "" if v is None else fmt_num(v, 1)  # as the reports show it


def summary_markdown(data: Mapping[str, Any], rows: Sequence[LogSummary]) -> str:
    """``summary.md``: the headline, the verdict counts and a table of the logs, worst first."""
    logs = data["logs"]
    code = data["exit_code"]
    verdicts = ", ".join(f"{v} {n}" for v, n in data["verdicts"].items() if n)
    lines = [
        "## erl-audit",
        "",
        f"**exit {code}** ({data['exit_meaning']}); --fail-on {data['fail_on']}. "
        f"{logs['done']} of {count_words(logs['planned'], 'log')}: {logs['audited']} audited, "
        f"{logs['skipped']} unchanged, {logs['failed']} could not be read. "
        f"Verdicts: {verdicts or 'none'}.",
        "",
        "| verdict | log | scenario | trigger [s] | clearance [m] | worst | findings / error |",
        "|---|---|---|--:|--:|---|---|",
    ]
    for r in severity_order(rows):
        what = (
            _md(r.error)
            if r.error
            else ", ".join(f"{_md(k)} {n}" for k, n in r.counts if n) or "none"
        )
        lines.append(
            f"| {_md(r.verdict)} | {_md(r.log_id)} | {_md(r.scenario)} | {_num(r.trigger_s)} | "
            f"{_num(r.clearance_m)} | {'' if r.error else _md(r.worst)} | {what} |"
        )
    return "\n".join(lines) + "\n"


def junit_xml(rows: Sequence[LogSummary], fail_on: str, generated_at: str) -> str:
    """``junit.xml``: one test case per log; a log failing ``--fail-on`` is a failure, a
    log that could not be read an error; each failure lists its findings' sentences."""
    import xml.etree.ElementTree as ET

    failing = [r for r in rows if not r.error and fails(r.worst, fail_on)]
    suites = ET.Element("testsuites", name="erl-audit")
    suite = ET.SubElement(
        suites,
        "testsuite",
        name="erl-audit",
        tests=str(len(rows)),
        failures=str(len(failing)),
        errors=str(sum(1 for r in rows if r.error)),
        skipped="0",
        time=f"{sum(r.job_s for r in rows):.3f}",
        timestamp=generated_at,
    )
    for r in rows:
        case = ET.SubElement(
            suite,
            "testcase",
            classname=cell(f"erl-audit.{r.vehicle_id or 'fleet'}"),
            name=cell(r.key or Path(r.path).name),
            file=cell(r.path),
            time=f"{r.job_s:.3f}",
        )
        if r.error:
            err = ET.SubElement(case, "error", message=cell(r.error), type=r.error_kind or "input")
            err.text = cell(r.error)
        elif fails(r.worst, fail_on):
            worst = [f for f in r.findings if fails(str(f["severity"]), fail_on)]
            fail = ET.SubElement(
                case,
                "failure",
                message=cell(f"{r.verdict}: worst finding {r.worst} (--fail-on {fail_on})"),
                type=cell(r.verdict),
            )
            fail.text = "\n".join(
                cell(f"[{f['severity']}] {f['kind']}: {f['sentence']}") for f in worst
            )
        out = ET.SubElement(case, "system-out")
        out.text = cell(f"verdict {r.verdict}; outputs in {r.key or '-'}/")
    ET.indent(suites)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(suites, "unicode") + "\n"


def write_ci_files(
    rows: Sequence[LogSummary], out: Path, *, exit_code: int, fail_on: str, planned: int
) -> None:
    """``summary.json``, ``summary.md`` and ``junit.xml`` in ``out``, each atomically."""
    from erl_audit import __version__

    when = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    data = summary_dict(
        rows,
        exit_code=exit_code,
        fail_on=fail_on,
        planned=planned,
        tool_version=__version__,
        generated_at=when,
    )
    text = json.dumps(data, indent=2, sort_keys=True, ensure_ascii=False) + "\n"
    write_text_atomic(out / "summary.json", text)
    write_text_atomic(out / "summary.md", summary_markdown(data, rows))
    write_text_atomic(out / "junit.xml", junit_xml(rows, fail_on, when))
