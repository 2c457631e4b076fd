"""argparse pieces several ``erl-audit`` subcommands share: the positional paths and the
``-o/--out`` folder."""

from __future__ import annotations

import argparse
from pathlib import Path

#: what ``audit`` and ``sweep`` take
LOGS_HELP = "a log file, a CSV log folder, or a folder of logs"


def add_paths(
    p: argparse.ArgumentParser,
    *,
    dest: str = "paths",
    metavar: str = "PATH",
    help: str = LOGS_HELP,
) -> None:
    """One or more paths (``nargs="+"``) under ``dest``."""
    p.add_argument(dest, nargs="+", type=Path, metavar=metavar, help=help)


def add_out(g: argparse.ArgumentParser | argparse._ArgumentGroup, default: str, what: str) -> None:
    """``-o/--out`` with a default folder: ``what`` is its help, the default added to it."""
    g.add_argument(
        "-o", "--out", type=Path, default=Path(default), help=f"{what} (default: {default})"
    )
