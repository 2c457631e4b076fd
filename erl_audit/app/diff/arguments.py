"""The ``erl-audit diff`` arguments: imported by every CLI start, so nothing heavy (the
diff itself is :mod:`erl_audit.app.diff.command`, imported when the subcommand runs)."""

from __future__ import annotations

import argparse
from typing import Any

from erl_audit.app.arguments import add_out

FAIL_ON = ("regression", "any", "never")

_EPILOG = """\
examples:
  erl-audit diff audit_before audit_after -o diff_out
  erl-audit diff audit_before/S3_eco_only audit_after/S3_eco_only --fail-on any
  erl-audit diff sweep_out@tau_safe=0.45 sweep_out@tau_safe=0.5
  erl-audit diff sweep_out@0 sweep_out@3 --fail-on never
"""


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
