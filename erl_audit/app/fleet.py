"""Fleet runs: many logs audited in parallel, one bad log failing alone (DESIGN §8–§10).

The unit of work (:func:`erl_audit.app.pipeline.process_log`, which reads a log and writes
its reports) is passed in as a picklable callable and runs on an executor
(:mod:`erl_audit.app.executors`). Workers return small picklable
:class:`erl_audit.summary.LogSummary` records, never an ``AuditResult``. This module plans
the output folders (one per log, unique when log ids collide), finds previous outputs to
skip, and runs the executor with a progress bar.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol, TypeVar

from erl_audit.app.executors import FleetExecutor, JobFailure, guarded
from erl_audit.app.outdir import replace_folder, write_text_atomic
from erl_audit.numbers import count_words
from erl_audit.summary import LogSummary

T = TypeVar("T")
S = TypeVar("S")

#: sidecar written next to each log's audit.json: what the fleet runner needs to skip it
JOB_FILE = "job.json"

#: names of the fleet files in the output folder: never a log's folder name
FLEET_FILES: tuple[str, ...] = (
    "index.html",
    "logs.parquet",
    "findings.parquet",
    "summary.json",
    "summary.md",
    "junit.xml",
)


def _reserved(name: str) -> bool:
    """A folder name a log may not take: a fleet file's (any case), or a hidden name."""
    return name.lower() in FLEET_FILES or name.startswith(".")


def input_sha256(path: Path | str) -> str:
    """sha256 of a log's bytes: of the file, or for a folder (a CSV log) of the log's own
    regular files only (``readers.log_files``), as ``name\0size\0bytes`` in name order;
    both read in blocks, never whole. This is the ``input.sha256`` the reader puts into the
    manifest (for an MCAP file read whole, and for a CSV folder)."""
    p = Path(path)
    if p.is_dir():
        import readers

        return readers.folder_sha256(p)
    digest = hashlib.sha256()
    if p.is_file():
        with p.open("rb") as fh:
            while block := fh.read(1 << 20):
                digest.update(block)
    return digest.hexdigest()


@dataclass(frozen=True)
class FleetTask:
    """One log of a fleet run, as sent to a worker (absolute paths: a cluster shares them)."""

    path: Path
    #: where a fresh audit writes its outputs (moved into place by the driver)
    staging: Path
    #: the output folder a previous run wrote for this source, if any
    previous: Path | None = None


def read_json(path: Path) -> dict[str, Any] | None:
    try:
        with path.open(encoding="utf-8") as fh:
            data = json.load(fh)
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def write_job_file(folder: Path, record: Mapping[str, Any]) -> None:
    text = json.dumps(record, indent=2, sort_keys=True) + "\n"
    write_text_atomic(folder / JOB_FILE, text)


def _owner(folder: Path) -> str | None:
    """The source a previous run's output folder belongs to (from job.json, else audit.json)."""
    job = read_json(folder / JOB_FILE)
    if job is not None and isinstance(job.get("source"), str):
        return str(job["source"])
    aud = read_json(folder / "audit.json")
    if aud is not None:
        try:
            return str(aud["manifest"]["input"]["path"])
        except (KeyError, TypeError):
            return None
    return None


def previous_outputs(out: Path) -> dict[str, Path]:
    """source path -> output folder, for every log folder a previous run left in ``out``."""
    found: dict[str, Path] = {}
    if not out.is_dir():
        return found
    for sub in sorted(out.iterdir()):
        if sub.is_dir() and not sub.name.startswith(".") and (sub / "audit.json").is_file():
            src = _owner(sub)
            if src is not None:
                found.setdefault(src, sub)
    return found


def plan_tasks(paths: Sequence[Path], out: Path, staging: Path) -> list[FleetTask]:
    """Tasks for ``paths`` (made absolute) with staging folders under this run's ``staging``
    folder and the previous output folder of each source in ``out``."""
    prev = previous_outputs(out)
    tasks = []
    for i, p in enumerate(paths):
        ap = Path(os.path.abspath(p))
        tasks.append(FleetTask(ap, staging / f"{i:06d}", prev.get(str(ap))))
    return tasks


def task_cost(task: FleetTask) -> float:
    """The size in bytes of a task's log (its files, for a folder): a job's time grows with
    it (the key of :func:`run_fleet`'s longest-first order)."""
    p = Path(task.path)
    try:
        if p.is_dir():
            return float(sum(f.stat().st_size for f in p.rglob("*") if f.is_file()))
        return float(p.stat().st_size)
    except OSError:
        return 0.0


def _rel_tag(path: Path, root: Path | None) -> str:
    from erl_audit.output import safe_id

    try:
        rel = path.relative_to(root) if root is not None else Path(path.name)
    except ValueError:
        rel = Path(path.name)
    return safe_id(rel.as_posix().replace("/", "_"))


def assign_folders(
    rows: Sequence[LogSummary], out: Path, root: Path | None, staging: Path
) -> list[LogSummary]:
    """Give every audited log a unique output folder under ``out`` and move fresh outputs
    there from this run's ``staging`` folder (one ``os.replace`` per log folder; a folder
    being replaced is moved aside into ``staging`` first).

    The folder is the sanitized log id, unless that is the name of a fleet file
    (:data:`FLEET_FILES`). When several sources of this run share a log id,
    the first in path order keeps it and the others get ``<log_id>__<path relative to the
    fleet root>`` (then a short hash of the path, should that still collide). A folder that
    a previous run wrote for another source, not part of this run, is never overwritten.
    """
    from erl_audit.output import safe_id

    out = out.resolve()
    claimed: dict[str, str] = {}
    result: list[LogSummary] = []
    for r in sorted(rows, key=lambda r: r.path):
        if r.error:
            result.append(r)
            continue
        base = safe_id(r.log_id)
        tag = _rel_tag(Path(r.path), root)
        digest = hashlib.sha256(r.path.encode()).hexdigest()[:8]
        for name in (base, f"{base}__{tag}"[:120], f"{base}__{digest}"):
            if name in claimed or _reserved(name):
                continue
            target = out / name
            owner = _owner(target) if target.exists() else None
            if target.exists() and owner is not None and owner != r.path:
                continue
            break
        claimed[name] = r.path
        result.append(replace(r, key=name, out_dir=str(out / name)))
    # move into place (fresh outputs from staging; a skipped log's folder if its name changed)
    by_path = {r.path: r for r in result}
    for r in rows:
        new = by_path[r.path]
        if r.error or Path(r.out_dir) == Path(new.out_dir):
            continue
        replace_folder(Path(r.out_dir), Path(new.out_dir), staging)
    order = {r.path: i for i, r in enumerate(rows)}
    return sorted(result, key=lambda r: order[r.path])


def _unfit_value(r: LogSummary) -> str:
    """The first value of ``r`` that its fleet table column cannot hold, as ``key = value``."""
    import pyarrow as pa

    from erl_audit import summary

    for recs, cols in (
        (r.approaches, dict(summary.logs_columns())),
        (r.findings, dict(summary.findings_columns())),
        ([{"start_ns": r.start_ns, "end_ns": r.end_ns}], dict(summary.logs_columns())),
    ):
        for rec in recs:
            for k, v in rec.items():
                if k in cols and v is not None:
                    try:
                        pa.array([v], type=cols[k])
                    except (OverflowError, ValueError, TypeError):
                        return f"{k} = {v!r}"
    return "a value"


def fit_for_tables(rows: Sequence[LogSummary]) -> list[LogSummary]:
    """``rows``, with a log whose values its fleet table columns cannot hold (a signal
    group of 2^64 - 1 or 1e300 in an int64 column) turned into a failed row that says
    which value: one log's values never take down the fleet tables and index."""
    from erl_audit import summary

    def fits(sel: Sequence[LogSummary]) -> bool:
        try:
            summary.logs_table(sel)
            summary.findings_table(sel)
        except (OverflowError, ValueError, TypeError):  # ArrowInvalid is a ValueError
            return False
        return True

    if fits(rows):
        return list(rows)
    out: list[LogSummary] = []
    for r in rows:
        if not r.error and not fits([r]):
            bad = _unfit_value(r)
            r = replace(
                summary.failed_summary(
                    r.path,
                    f"Log {r.log_id!r} holds {bad[:200]}, which the fleet tables cannot hold "
                    f"(out of range for its column); its own outputs are in {r.key or '-'}/.",
                ),
                log_id=r.log_id,
                key=r.key,
                out_dir=r.out_dir,
            )
        out.append(r)
    return out


@dataclass
class FleetStats:
    failed: int = 0
    internal: int = 0
    tracebacks: list[str] = field(default_factory=list)


class FleetInterrupted(Exception):
    """Ctrl-C during :func:`run_fleet`: ``results`` holds, per item, its result when the
    driver had received it, else None; the workers have been stopped."""

    def __init__(self, results: list[Any]) -> None:
        done = sum(1 for r in results if r is not None)
        super().__init__(f"interrupted after {done} of {count_words(len(results), 'item')}")
        self.results = results


class _Bar(Protocol):
    def update(self, n: int) -> object: ...

    def close(self) -> None: ...


class _NoBar:
    """A progress bar that shows nothing, without importing tqdm (~0.05 s)."""

    def update(self, n: int) -> object:
        return None

    def close(self) -> None:
        pass


def _progress_bar(total: int, desc: str) -> _Bar:
    from tqdm import tqdm

    # no monitor thread: a bar redraws on every finished log anyway, and a running thread
    # would keep the one-log pipeline from forking its .rrd writer (pipeline.write_reports)
    tqdm.monitor_interval = 0
    bar: _Bar = tqdm(total=total, desc=desc, unit="log", file=sys.stderr)
    return bar


def run_fleet(
    items: Sequence[T],
    job: Callable[[T], S],
    executor: FleetExecutor,
    on_error: Callable[[T, JobFailure], S],
    *,
    progress: bool = True,
    desc: str = "auditing",
    stats: FleetStats | None = None,
    cost: Callable[[T], float] | None = None,
) -> list[S]:
    """``job`` over ``items`` on ``executor``; results in the order of ``items``. A job that
    fails (or whose worker dies) gives ``on_error(item, failure)`` instead. On Ctrl-C the
    running jobs are abandoned (:meth:`FleetExecutor.abort`) and :class:`FleetInterrupted`
    carries the finished results. With ``cost`` (an estimate of each job's time) the jobs
    are submitted costliest first, so that the last ones to finish are short (longest
    processing time first: the workers end within a short job of each other)."""
    st = stats if stats is not None else FleetStats()
    results: list[S | None] = [None] * len(items)
    order = list(range(len(items)))
    if cost is not None:
        order.sort(key=lambda i: -cost(items[i]))  # stable: equal costs keep their order
    bar: _Bar = _progress_bar(len(items), desc) if progress else _NoBar()
    try:
        handles = [executor.submit(guarded, job, items[i]) for i in order]
        index = {id(h): i for h, i in zip(handles, order, strict=True)}
        for h in executor.as_completed(handles):
            i = index[id(h)]
            try:
                value: S | JobFailure = h.result()
            except Exception as err:  # the worker died, or the cluster lost it
                value = JobFailure(f"worker failed ({type(err).__name__}: {err})", "internal")
            if isinstance(value, JobFailure):
                st.failed += 1
                if value.kind == "internal":
                    st.internal += 1
                    if value.detail:
                        st.tracebacks.append(value.detail)
                value = on_error(items[i], value)
            results[i] = value
            bar.update(1)
    except KeyboardInterrupt:
        executor.abort()
        raise FleetInterrupted(list(results)) from None
    finally:
        bar.close()
    return [r for r in results if r is not None]
