"""The one-log pipeline: read a log, audit it, write every output — or skip it when its
outputs are current (same input bytes, mapping, route, configuration and tool version).

This is the unit of work of a fleet run (:func:`process_log`), and the only place where
readers, the core and reports meet for one log.
"""

from __future__ import annotations

import contextlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from erl_audit.errors import UsageError

if TYPE_CHECKING:
    from erl_audit.summary import LogSummary


@dataclass(frozen=True)
class AuditOptions:
    """What ``erl-audit audit`` was asked to do (the Namespace stops at the CLI boundary)."""

    paths: tuple[Path, ...]
    out: Path
    config_path: Path | None = None
    mapping: Path | None = None
    route: Path | None = None
    html: bool = True
    rrd: bool = True
    fail_on: str = "critical"
    jobs: int = 0
    engine: str = "local"
    scheduler: str | None = None
    force: bool = False
    connect: str | None = None
    overrides: tuple[tuple[str, Any], ...] = field(default=())


def load_config(path: Path | None) -> Any:
    from erl_audit.config import AuditConfig

    return AuditConfig() if path is None else AuditConfig.from_toml(path)


def open_log(path: Path, mapping: Path | None = None, route: Path | None = None) -> Any:
    """Read one log; the --mapping TOML and --route GeoJSON files are loaded here first."""
    import readers
    from readers.mapping import load_mapping
    from readers.routes import load_route

    kwargs: dict[str, Any] = {}
    if mapping is not None:
        kwargs["mapping"] = load_mapping(mapping)
    if route is not None:
        kwargs["route"] = load_route(route)
    return readers.open_log(path, **kwargs)


def find_logs(paths: Sequence[Path]) -> list[Path]:
    import readers

    out: list[Path] = []
    for p in paths:
        if p.is_dir() and readers.reader_for(p) is None:
            found = readers.find_logs(p)
            if not found:
                raise UsageError(
                    f"Found no drive logs (.mcap files or CSV log folders) under {str(p)!r}."
                )
            out.extend(found)
        elif not p.exists():
            raise UsageError(f"No such file or folder: {str(p)!r}.")
        else:
            out.append(p)
    return out


def summarize(result: Any, path: Path, out_dir: Path) -> LogSummary:
    """The fleet summary of one audit, built from its ``audit.json`` dictionary (a skipped
    log's summary is built the same way from the file, so both are identical)."""
    from erl_audit.output import result_dict
    from erl_audit.summary import summarize_audit

    return summarize_audit(result_dict(result), path=path, out_dir=out_dir)


#: every output file a log folder can hold
_OUTPUT_NAMES = ("audit.json", "timeline.parquet", "evidence.parquet", "report.html", "audit.rrd")


def _wanted_outputs(opts: AuditOptions) -> tuple[str, ...]:
    return tuple(
        n
        for n in _OUTPUT_NAMES
        if (n != "report.html" or opts.html) and (n != "audit.rrd" or opts.rrd)
    )


def _file_sha(
    path: Path | None, fingerprint_above: int = 512 << 20, mapping: Path | None = None
) -> str | None:
    """What identifies an input's bytes for "skip unchanged logs": the sha256 of the file
    (or folder); for a file above ``fingerprint_above`` bytes, the reader's fingerprint
    (``readers._mcap_io.file_fingerprint`` with the log's ``mapping``: an MCAP whose chunks
    of unneeded topics are not read is not read whole; any other file gets its sha256)."""
    from erl_audit.app.fleet import input_sha256

    if path is None or not path.exists():
        return None
    if path.is_file() and path.stat().st_size > fingerprint_above:
        from readers._mcap_io import file_fingerprint

        return file_fingerprint(path, mapping=mapping)
    return input_sha256(path)


def _read_sha(path: Path, log: Any, fingerprint_above: int = 512 << 20) -> str | None:
    """The sha256 the reader computed of ``path`` while reading it (an MCAP file read
    whole), which is :func:`_file_sha`'s value for it: the input is hashed once. None for
    anything else (a folder or CSV file, whose reader hashes names and sizes too; a file
    above ``fingerprint_above``; an MCAP whose unneeded chunks were not read)."""
    from readers._mcap_format import MAGIC

    sha = str(log.meta.source_sha256 or "")
    if len(sha) != 64 or not path.is_file() or path.stat().st_size > fingerprint_above:
        return None
    with path.open("rb") as fh:
        return sha if fh.read(len(MAGIC)) == MAGIC else None


def output_record(folder: Path, names: Sequence[str]) -> dict[str, dict[str, Any]]:
    """Size and sha256 of each output file ``names`` in ``folder`` (recorded in job.json
    when they are written, checked before they are trusted)."""
    from erl_audit.app.fleet import input_sha256

    return {
        n: {"bytes": (folder / n).stat().st_size, "sha256": input_sha256(folder / n)} for n in names
    }


def _outputs_intact(folder: Path, recorded: Any, names: Sequence[str]) -> bool:
    """Every output ``names`` is in ``folder`` with the size and sha256 job.json recorded
    (a 0-byte, truncated or edited file is not)."""
    if not isinstance(recorded, dict):
        return False
    for n in names:
        rec = recorded.get(n)
        f = folder / n
        if not isinstance(rec, dict) or not f.is_file() or f.stat().st_size != rec.get("bytes"):
            return False
    return output_record(folder, names) == {n: recorded[n] for n in names}


def _current_audit(
    folder: Path, job_key: dict[str, Any], config: dict[str, Any], wanted: Sequence[str]
) -> dict[str, Any] | None:
    """The previous audit.json in ``folder`` when it is current: same input bytes, mapping
    and route (job.json), same configuration and tool version (the audit.json manifest) and
    every wanted output present and intact (size and sha256 as recorded); else None."""
    from erl_audit import __version__
    from erl_audit.app.fleet import JOB_FILE, read_json

    job = read_json(folder / JOB_FILE)
    if job is None or any(job.get(k) != v for k, v in job_key.items()):
        return None
    if not _outputs_intact(folder, job.get("outputs"), wanted):
        return None
    aud = read_json(folder / "audit.json")
    man = None if aud is None else aud.get("manifest")
    if not isinstance(man, dict) or man.get("config") != config:
        return None
    if man.get("tool_version") != __version__:
        return None
    return aud


def write_reports(
    result: Any,
    folder: Path,
    *,
    html: bool = True,
    rrd: bool = True,
    writer: RrdChild | None = None,
) -> None:
    """Write ``report.html`` and ``audit.rrd`` of an audit loaded from its artifacts
    (:func:`erl_audit.artifacts.load_result`) into ``folder``: the audit and
    ``erl-audit report`` call this with the same input, so their files are the same.

    The .rrd is written by ``writer`` (an :class:`RrdChild` the audit forked before it read
    the log, told the folder already) or, with both files to write, by a child forked now
    while this process renders the HTML: the two are independent and each ~0.5-1 s on a
    1-hour log, so a second core halves the reports' wall time. A child's file is the one
    an in-process write gives (test); if the child fails, the .rrd is written again here, so
    an error surfaces as it would without the fork."""
    child = writer
    if child is None and html and rrd:
        child = RrdChild.fork(result)
        if child is not None:
            child.send(folder)
    try:
        if html:
            from reports.html import write_report

            write_report(result, folder / "report.html")
    except BaseException:
        if child is not None:
            child.cancel()
        raise
    if child is not None and child.wait():
        return
    if rrd:
        from reports.rerun_log import write_rrd

        write_rrd(result, folder / "audit.rrd")


class RrdChild:
    """A forked child that writes one audit folder's ``audit.rrd`` once it is told which
    (:meth:`send`). Forked before the log is read (:meth:`fork` without a result), it
    imports rerun (and the pandas its arrays import) while the parent reads and audits, on
    the second core, then loads the artifacts itself; forked with the result in memory, it
    writes that. Only where a fork is safe (:func:`~erl_audit.app.executors.fork_is_safe`:
    the fleet workers' rule; rerun's threads, once imported, rule it out). The child ends
    with ``os._exit``: it runs none of the parent's exit handlers."""

    def __init__(self, pid: int, fd: int) -> None:
        self.pid, self._fd = pid, fd
        self._status: bool | None = None

    @classmethod
    def fork(cls, result: Any = None) -> RrdChild | None:
        import os

        from erl_audit.app.executors import fork_is_safe, frozen_heap

        if not fork_is_safe():
            return None
        read_end, write_end = os.pipe()
        with frozen_heap():
            pid = os.fork()
        if pid != 0:
            os.close(read_end)
            return cls(pid, write_end)
        os.close(write_end)
        code = 1
        try:
            code = _write_rrd_when_told(read_end, result)
        except BaseException:  # reported by the parent's own write
            pass
        finally:
            os._exit(code)

    def send(self, folder: Path) -> None:
        """Write ``folder/audit.rrd`` now (the core outputs are in ``folder``)."""
        import os

        if self._fd >= 0:
            with contextlib.suppress(OSError):  # the child is gone: wait() says so
                os.write(self._fd, os.fsencode(str(folder)))
            self._close()

    def wait(self) -> bool:
        """Wait for the child; whether it wrote its file."""
        import os

        self._close()  # not told: the child exits without writing
        if self._status is None:
            _, status = os.waitpid(self.pid, 0)
            self._status = os.waitstatus_to_exitcode(status) == 0
        return self._status

    def cancel(self) -> None:
        """Stop the child (its file, if any, is not used) and reap it."""
        import os
        import signal

        if self._status is None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(self.pid, signal.SIGKILL)
            self.wait()
            self._status = False

    def _close(self) -> None:
        import os

        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


def _write_rrd_when_told(fd: int, result: Any) -> int:
    """The child's work: wait for a folder on ``fd`` (end of file: nothing to do), write its
    ``audit.rrd`` from ``result`` or from its artifacts; the exit code."""
    import os

    from reports.rerun_log import write_rrd

    if result is None:
        import pandas  # noqa: F401  rerun's pa.array imports it on the first write: now

        from erl_audit.artifacts import load_result
    told = b""
    while chunk := os.read(fd, 65536):
        told += chunk
    if not told:
        return 0
    folder = Path(os.fsdecode(told))
    write_rrd(result if result is not None else load_result(folder), folder / "audit.rrd")
    return 0


def staged_summary(task: Any, opts: AuditOptions) -> LogSummary | None:
    """The summary of a log whose outputs are complete in its staging folder (job.json is
    written last, atomically, with the size and sha256 of each output), else None: how a run
    interrupted keeps a log whose worker had finished it."""
    from erl_audit.app.fleet import JOB_FILE, read_json
    from erl_audit.summary import summarize_audit

    wanted = _wanted_outputs(opts)
    for job_path in sorted(Path(task.staging).glob(f"*/{JOB_FILE}")):
        folder = job_path.parent
        job = read_json(job_path)
        aud = read_json(folder / "audit.json")
        if job is None or aud is None or job.get("source") != str(task.path):
            continue
        if _outputs_intact(folder, job.get("outputs"), wanted):
            return summarize_audit(aud, path=task.path, out_dir=folder, outputs=wanted)
    return None


def use_system_arrow_pool() -> None:
    """Arrow's allocations through the C library's allocator: the default (mimalloc) keeps
    the segments it freed mapped, so writing the artifacts left ~60 MB more resident at the
    peak of a 1-hour audit (foreign log: 353 -> 293 MB) for the same CPU. Process-wide,
    idempotent; the outputs are the same bytes."""
    import pyarrow as pa

    pool = pa.system_memory_pool()
    if pa.default_memory_pool().backend_name != pool.backend_name:
        pa.set_memory_pool(pool)


def release_freed_memory() -> None:
    """Return the C heap's free pages to the system (glibc ``malloc_trim``; a no-op
    elsewhere). The log's arrays and the audit's temporaries, once freed, stay resident
    in the heap's holes, and the artifacts' writers allocate beside them: ~70 MB of a
    1-hour audit's peak. Costs milliseconds; changes no output."""
    import ctypes

    try:  # the process's own symbols: glibc's malloc_trim where the C library is glibc
        trim = ctypes.CDLL(None).malloc_trim
    except (OSError, AttributeError, TypeError):
        return
    trim(0)


def process_log(task: Any, opts: AuditOptions) -> LogSummary:
    """Read, audit and write every output of one log (the unit of work of a fleet run).

    ``task`` is an :class:`erl_audit.app.fleet.FleetTask`: fresh outputs go to its staging
    folder (the driver moves them into place); when ``task.previous`` holds a current audit
    of the same input and config, nothing is redone (unless ``--force``).
    """
    import json
    import time

    from erl_audit import __version__
    from erl_audit.app.fleet import write_job_file
    from erl_audit.artifacts import load_result
    from erl_audit.engine import audit
    from erl_audit.output import result_dict, write_core_outputs
    from erl_audit.summary import config_sha256, summarize_audit

    t0 = time.perf_counter()
    use_system_arrow_pool()
    path = Path(task.path)
    config = load_config(opts.config_path)
    cfg_dict: dict[str, Any] = json.loads(json.dumps(config.to_dict()))
    wanted = _wanted_outputs(opts)
    if not path.exists():
        from erl_audit.errors import InputError

        raise InputError(f"Log {str(path)!r} does not exist.")
    prev = None if opts.force or task.previous is None else Path(task.previous)
    job_key: dict[str, Any] = {
        "source": str(path),
        # hashed here only to compare with a previous audit; else the reader's hash is used
        "input_sha256": None if prev is None else _file_sha(path, mapping=opts.mapping),
        "mapping_sha256": _file_sha(opts.mapping),
        "route_sha256": _file_sha(opts.route),
    }
    if prev is not None:
        aud = _current_audit(prev, job_key, cfg_dict, wanted)
        if aud is not None:
            present = tuple(n for n in _OUTPUT_NAMES if (prev / n).is_file())
            try:
                return summarize_audit(
                    aud,
                    path=path,
                    out_dir=prev,
                    status="skipped",
                    outputs=present,
                    job_s=time.perf_counter() - t0,
                )
            except (KeyError, TypeError, ValueError, AttributeError):
                pass  # an audit.json of another shape: audited again
    # the .rrd writer: forked now (where safe), it imports rerun while this process reads
    writer = RrdChild.fork() if opts.rrd else None
    try:
        log = open_log(path, opts.mapping, opts.route)
        if job_key["input_sha256"] is None:
            job_key["input_sha256"] = _read_sha(path, log) or _file_sha(path, mapping=opts.mapping)
        result = audit(log, config)
        del log  # the result carries what the outputs need (the evidence): the log's arrays go
        release_freed_memory()
        folder = write_core_outputs(result, task.staging)
        if writer is not None:
            writer.send(folder)
        # only the .rrd asked for: nothing renders here unless the child failed
        rrd_alone = not (opts.html or opts.connect) and writer is not None and writer.wait()
        if (opts.html or opts.rrd or opts.connect) and not rrd_alone:
            loaded = load_result(folder)  # the reports and the live viewer render this one load
            write_reports(loaded, folder, html=opts.html, rrd=opts.rrd, writer=writer)
            if opts.connect:
                from reports.rerun_log import stream_to

                stream_to(loaded, opts.connect)
            del loaded
    finally:
        if writer is not None:
            writer.cancel()  # reaped already unless something failed
    write_job_file(
        folder,
        {
            **job_key,
            "tool_version": __version__,
            "config_sha256": config_sha256(cfg_dict),
            "outputs": output_record(folder, wanted),
        },
    )
    return summarize_audit(
        result_dict(result),
        path=path,
        out_dir=folder,
        outputs=wanted,
        job_s=time.perf_counter() - t0,
    )
