"""``erl-audit report OUT_DIR...``: rebuild the reports of audits from their artifacts.

A log folder (``audit.json``, ``timeline.parquet``, ``evidence.parquet``) gets its
``report.html`` and ``audit.rrd`` rebuilt; a fleet folder (``logs.parquet``) gets every
log folder it lists rebuilt and its ``index.html`` rebuilt from ``logs.parquet``. The log
files themselves are never read, so this works after they are gone; the rebuilt
``report.html`` is byte-identical to the one the audit wrote.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from erl_audit.app.arguments import add_paths
from erl_audit.app.exit_codes import EXIT_OK
from erl_audit.errors import UsageError
from erl_audit.numbers import count_words

if TYPE_CHECKING:
    from erl_audit.summary import LogSummary

_REPORTS = ("report.html", "audit.rrd")


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "report",
        help="rebuild report.html and audit.rrd (and a fleet's index.html) from audit outputs",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n  erl-audit report audit_out                 a fleet folder\n"
        "  erl-audit report audit_out/S3_eco_only     one log's folder\n",
    )
    add_paths(
        p,
        metavar="OUT_DIR",
        help="an output folder of `erl-audit audit` (one log's folder, or a fleet folder)",
    )
    p.add_argument("--no-html", action="store_true", help="do not rebuild report.html")
    p.add_argument("--no-rrd", action="store_true", help="do not rebuild audit.rrd")


def rebuild_log(folder: Path, *, html: bool = True, rrd: bool = True) -> None:
    from erl_audit.app.pipeline import write_reports
    from erl_audit.artifacts import load_result

    write_reports(load_result(folder), folder, html=html, rrd=rrd)


def fleet_rows(out: Path) -> list[LogSummary]:
    """The fleet's log summaries: one per log of ``logs.parquet``, read back from each
    log's ``audit.json`` (a failed log from its row)."""
    import json

    from erl_audit.arrow import read_parquet
    from erl_audit.summary import failed_summary, summarize_audit

    table = read_parquet(out / "logs.parquet").to_pylist()
    rows: list[LogSummary] = []
    seen: set[tuple[str | None, str]] = set()
    for rec in table:
        key, source = rec.get("log_key"), str(rec.get("source_path") or "")
        if (key, source) in seen:
            continue  # one row per approach: the log once
        seen.add((key, source))
        if rec.get("error") or not key:
            rows.append(
                failed_summary(
                    source, str(rec.get("error") or ""), rec.get("error_kind") or "input"
                )
            )
            continue
        folder = out / key
        doc = json.loads((folder / "audit.json").read_text(encoding="utf-8"))
        present = tuple(
            n
            for n in ("audit.json", "timeline.parquet", "evidence.parquet", *_REPORTS)
            if (folder / n).is_file()
        )
        rows.append(
            summarize_audit(
                doc,
                path=source,
                out_dir=folder,
                status=str(rec.get("status") or "audited"),
                outputs=present,
                job_s=float(rec.get("job_s") or 0.0),
            )
        )
    return rows


def cmd_report(ns: argparse.Namespace) -> int:
    html, rrd = not ns.no_html, not ns.no_rrd
    for out in ns.paths:
        if (out / "audit.json").is_file():
            rebuild_log(out, html=html, rrd=rrd)
            print(f"rebuilt {out}", file=sys.stderr)
        elif (out / "logs.parquet").is_file():
            rows = fleet_rows(out)
            for r in rows:
                if not r.error:
                    rebuild_log(Path(r.out_dir), html=html, rrd=rrd)
            rows = fleet_rows(out)  # the outputs each folder now holds
            from reports.fleet_html import write_index

            write_index(rows, out / "index.html")
            n = sum(1 for r in rows if not r.error)
            print(
                f"rebuilt {count_words(n, 'log report')} and {out / 'index.html'}", file=sys.stderr
            )
        else:
            raise UsageError(
                f"{str(out)!r} is neither an audit folder (audit.json) nor a fleet folder "
                "(logs.parquet)."
            )
    return EXIT_OK
