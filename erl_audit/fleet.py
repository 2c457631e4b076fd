"""Run the per-log job over many logs: one bad log fails alone and is listed.

The job (``process_log`` of the CLI) is passed in, so the core never imports readers or
reports. Executors: local processes now; Dask arrives with the fleet issue.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TypeVar

from erl_audit.errors import ErlAuditError

S = TypeVar("S")


def _safe(
    job: Callable[[Path, Any], S], path: Path, opts: Any, on_error: Callable[[Path, str], S]
) -> S:
    try:
        return job(path, opts)
    except ErlAuditError as err:
        return on_error(path, str(err))


def run_fleet(paths: Sequence[Path], opts: Any, job: Callable[[Path, Any], Any]) -> list[Any]:
    from tqdm import tqdm

    from erl_audit.cli import LogSummary

    def failed(path: Path, message: str) -> LogSummary:
        return LogSummary(
            str(path), path.stem, "", "", "ERROR", None, None, None, "", "info", "", message
        )

    rows = []
    bar = tqdm(paths, desc="auditing", unit="log", file=sys.stderr, disable=len(paths) < 2)
    for p in bar:
        rows.append(_safe(job, p, opts, failed))
    return rows
