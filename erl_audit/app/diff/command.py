"""``erl-audit diff OLD_OUT NEW_OUT``: the subcommand (arguments, outputs, exit code)."""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from erl_audit.app.arguments import add_out

if TYPE_CHECKING:  # the diff itself is imported when a diff runs, not with the CLI
    from erl_audit.app.diff.result import Diff

FAIL_ON = ("regression", "any", "never")

_EPILOG = """\
examples:
  erl-audit diff audit_before audit_after -o diff_out
  erl-audit diff audit_before/S3_eco_only audit_after/S3_eco_only --fail-on any
  erl-audit diff sweep_out@tau_safe=0.45 sweep_out@tau_safe=0.5
  erl-audit diff sweep_out@0 sweep_out@3 --fail-on never
"""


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
    from erl_audit.app.diff.document import diff_document
    from erl_audit.app.diff.overlays import overlays
    from erl_audit.app.diff.text import diff_markdown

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
    from erl_audit.app.diff.result import diff_sets
    from erl_audit.app.diff.sides import read_side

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
    add_out(g, "diff_out", "where diff.json, diff.md and diff.html go")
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
    from erl_audit.app.diff.text import terminal_summary

    opts = DiffOptions(ns.old, ns.new, ns.out, ns.fail_on, not ns.no_html)
    diff = diff_outputs(opts.old, opts.new)
    print(terminal_summary(diff))
    written = write_outputs(diff, opts.out, opts.html)
    print(f"wrote {', '.join(str(p) for p in written)}", file=sys.stderr)
    return diff.exit_code(opts.fail_on)
