"""``erl-audit diff OLD_OUT NEW_OUT``: the subcommand (arguments, outputs, exit code)."""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path

from erl_audit.app.diff.document import diff_document
from erl_audit.app.diff.overlays import overlays
from erl_audit.app.diff.result import Diff, diff_sets
from erl_audit.app.diff.sides import read_side
from erl_audit.app.diff.text import diff_markdown, terminal_summary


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
    return diff_sets(read_side(old), read_side(new))


def run_diff(ns: argparse.Namespace) -> int:
    """``erl-audit diff``: print the summary, write the outputs, return the exit code."""
    opts = DiffOptions(ns.old, ns.new, ns.out, ns.fail_on, not ns.no_html)
    diff = diff_outputs(opts.old, opts.new)
    print(terminal_summary(diff))
    written = write_outputs(diff, opts.out, opts.html)
    print(f"wrote {', '.join(str(p) for p in written)}", file=sys.stderr)
    return diff.exit_code(opts.fail_on)
