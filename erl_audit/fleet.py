"""Fleet runs: many logs audited in parallel, one bad log failing alone (DESIGN §8–§10).

The unit of work (``process_log`` of the CLI, which reads a log and writes its reports) is
passed in as a picklable callable, so the core never imports readers or reports. It runs on
an executor: local processes (:class:`LocalExecutor`, ``concurrent.futures``), a Dask
cluster (:class:`DaskExecutor`, ``dask.distributed``) or in this process
(:class:`SerialExecutor`). They share one code path, :func:`run_fleet`; only ``submit`` and
``as_completed`` differ (the :class:`FleetExecutor` protocol).

Workers return small picklable :class:`LogSummary` records, never an ``AuditResult``. A
summary is built from the audit's JSON dictionary (:func:`erl_audit.output.result_dict`),
the same whether the log was just audited or skipped because its ``audit.json`` is current,
and the fleet tables (``logs.parquet``, ``findings.parquet``, schema in ``docs/tables.md``)
are built from the summaries.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import sys
import traceback
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, TypeVar

from erl_audit.errors import ErlAuditError, UsageError
from erl_audit.result import FINDING_KINDS, SEVERITY_RANK

if TYPE_CHECKING:
    import pyarrow as pa

T = TypeVar("T")
S = TypeVar("S")

#: version of the fleet tables' schema (``logs.parquet``, ``findings.parquet``, ``sweep*.parquet``)
FLEET_SCHEMA_VERSION = "1"
#: Parquet metadata keys
META_SCHEMA_VERSION = b"erl_audit.fleet_schema_version"
META_TABLE = b"erl_audit.table"
#: sidecar written next to each log's audit.json: what the fleet runner needs to skip it
JOB_FILE = "job.json"
STAGING_DIR = ".staging"
VERDICT_ORDER: dict[str, int] = {"FAIL": 0, "ERROR": 1, "REVIEW": 2, "PASS": 3}
#: columns that differ from run to run (excluded when comparing tables)
TIMING_COLUMNS: tuple[str, ...] = ("job_s", "generated_at", "status")


# --------------------------------------------------------------------------- summaries


@dataclass(frozen=True)
class LogSummary:
    """One log of a fleet run, small and picklable: what the CLI prints, the fleet index
    lists and the fleet tables hold. ``error`` is set (and most values empty) when the log
    could not be audited."""

    path: str
    log_id: str
    scenario: str
    variant: str
    verdict: str  # PASS | REVIEW | FAIL | ERROR
    trigger_s: float | None
    clearance_m: float | None
    energy_kj: float | None
    gated_from: str  # "recorded" or "counterfactual": whose metrics the row shows
    worst: str
    out_dir: str
    error: str = ""
    #: input | internal (an error of the tool itself: a bug)
    error_kind: str = ""
    #: audited | skipped (audit.json current) | failed
    status: str = "audited"
    #: output folder name under OUT (unique in the run)
    key: str = ""
    vehicle_id: str = ""
    input_sha256: str = ""
    start_ns: int | None = None
    end_ns: int | None = None
    min_tau: float | None = None
    counts: tuple[tuple[str, int], ...] = ()
    approaches: tuple[Mapping[str, Any], ...] = ()
    findings: tuple[Mapping[str, Any], ...] = ()
    outputs: tuple[str, ...] = ()
    tool_version: str = ""
    spec_version: str = ""
    config_sha256: str = ""
    generated_at: str = ""
    job_s: float = 0.0

    def count(self, kind: str) -> int:
        return dict(self.counts).get(kind, 0)


def failed_summary(path: Path | str, message: str, kind: str = "input") -> LogSummary:
    p = Path(path)
    return LogSummary(
        path=str(p),
        log_id=p.name,
        scenario="",
        variant="",
        verdict="ERROR",
        trigger_s=None,
        clearance_m=None,
        energy_kj=None,
        gated_from="",
        worst="info",
        out_dir="",
        error=message,
        error_kind=kind,
        status="failed",
    )


def config_sha256(config: Mapping[str, Any]) -> str:
    """A stable digest of a configuration dictionary (sorted-key JSON)."""
    text = json.dumps(config, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def _f(v: Any) -> float | None:
    return None if v is None else float(v)


def _hazard(d: Mapping[str, Any] | None, g_min_m: float) -> bool:
    if d is None:
        return False
    gap = d.get("min_gap_m")
    return bool(d.get("ran_red")) or (gap is not None and float(gap) < g_min_m)


def approach_rows(audit: Mapping[str, Any]) -> list[dict[str, Any]]:
    """One flat record per approach of an ``audit.json`` dictionary, with the finding
    counts of that approach (whole-log findings, approach −1, are counted on approach 0, so
    that a log's rows add up to its ``counts``)."""
    g_min = float(audit["manifest"]["config"]["g_min_m"])
    findings = audit["findings"]
    rows: list[dict[str, Any]] = []
    for ap in audit["approaches"]:
        k = int(ap["index"])
        rec = ap["recorded"]
        cf = ap["counterfactual"]
        outcome = str(ap["outcome"])
        mine = [f for f in findings if f["approach"] == k or (k == 0 and f["approach"] == -1)]
        counts = {kind: sum(1 for f in mine if f["kind"] == kind) for kind in FINDING_KINDS}
        revoked = ap["revocation_ns"] is not None
        use_cf = cf is not None and outcome not in ("confirmed", "none")
        gated = cf if use_cf else rec
        bar = ap["stop_bar"]
        avail = ap["availability"]
        rec_hazard = _hazard(rec, g_min)
        rows.append(
            {
                "approach": k,
                "stop_bar_s_m": None if bar is None else _f(bar["s_m"]),
                "signal_group": None if bar is None else bar.get("signal_group"),
                "approach_start_ns": int(ap["t_start_ns"]),
                "approach_end_ns": int(ap["t_end_ns"]),
                "outcome": outcome,
                "revocation_required": revoked,
                "revocation_before_bar": ap["trigger_ns"] is not None,
                "missed": outcome == "missed",
                "late": outcome == "late",
                "confirmed": outcome == "confirmed",
                "spurious": counts["spurious_revocation"] > 0,
                "trigger_s": _f(ap["trigger_s"]),
                "revocation_s": _f(ap["revocation_s"]),
                "recorded_revocation_s": _recorded_s(ap, audit),
                "time_to_alert_s": _f(ap["time_to_alert_s"]),
                "min_tau": _f(ap["min_tau"]),
                "time_below_tau_safe_s": _f(ap["time_below_tau_safe_s"]),
                "blackout_s": _f(ap["blackout_s"]),
                "availability_gnss": _f(avail.get("gnss")),
                "availability_lidar": _f(avail.get("lidar")),
                "position_source": str(ap["position_source"]),
                "recorded_clearance_m": _f(rec["clearance_m"]),
                "recorded_rest_s_m": _f(rec["rest_s_m"]),
                "recorded_energy_kj": _f(rec["energy_traction_kj"]),
                "recorded_battery_kj": _f(rec["energy_battery_kj"]),
                "recorded_stopped": bool(rec["stopped"]),
                "recorded_ran_red": bool(rec["ran_red"]),
                "recorded_min_gap_m": _f(rec["min_gap_m"]),
                "cf_clearance_m": None if cf is None else _f(cf["clearance_m"]),
                "cf_energy_kj": None if cf is None else _f(cf["energy_traction_kj"]),
                "cf_battery_kj": None if cf is None else _f(cf["energy_battery_kj"]),
                "cf_ran_red": None if cf is None else bool(cf["ran_red"]),
                "cf_min_gap_m": None if cf is None else _f(cf["min_gap_m"]),
                "recorded_hazard": rec_hazard,
                "hazard_prevented": rec_hazard and cf is not None and not _hazard(cf, g_min),
                "energy_delta_kj": None
                if cf is None
                else float(cf["energy_traction_kj"]) - float(rec["energy_traction_kj"]),
                "gated_from": "counterfactual" if use_cf else "recorded",
                "gated_clearance_m": _f(gated["clearance_m"]),
                "gated_energy_kj": _f(gated["energy_traction_kj"]),
                "n_findings": len(mine),
                **{f"n_{kind}": n for kind, n in counts.items()},
            }
        )
    return rows


def _recorded_s(ap: Mapping[str, Any], audit: Mapping[str, Any]) -> float | None:
    t = ap["recorded_revocation_ns"]
    if t is None:
        return None
    start = int(audit["manifest"]["input"]["start_ns"])
    return round((int(t) - start) / 1e9, 9)


def finding_rows(audit: Mapping[str, Any]) -> list[dict[str, Any]]:
    out = []
    for i, f in enumerate(audit["findings"]):
        att = f.get("attribution") or {}
        t0, t1 = int(f["t_start_ns"]), int(f["t_end_ns"])
        out.append(
            {
                "finding": i,
                "kind": str(f["kind"]),
                "severity": str(f["severity"]),
                "severity_rank": SEVERITY_RANK.get(str(f["severity"]), 0),
                "approach": int(f["approach"]),
                "t_start_ns": t0,
                "t_end_ns": t1,
                "t_start_s": _f(f["t_start_s"]),
                "t_end_s": _f(f["t_end_s"]),
                "duration_s": (t1 - t0) / 1e9,
                "component": att.get("component"),
                "source": att.get("source"),
                "sentence": str(f["sentence"]),
                "evidence_json": json.dumps(f.get("evidence", {}), sort_keys=True),
            }
        )
    return out


def summarize_audit(
    audit: Mapping[str, Any],
    *,
    path: Path | str,
    out_dir: Path | str,
    status: str = "audited",
    outputs: Sequence[str] = (),
    job_s: float = 0.0,
) -> LogSummary:
    """The :class:`LogSummary` of one ``audit.json`` dictionary (fresh or read back)."""
    man = audit["manifest"]
    inp = man["input"]
    aps = approach_rows(audit)
    # the headline approach: the first the gate revokes in, else the first
    head = next((a for a in aps if a["revocation_required"]), aps[0] if aps else None)
    taus = [a["min_tau"] for a in aps if a["min_tau"] is not None]
    counts = audit.get("counts", {})
    worst = max(
        (str(f["severity"]) for f in audit["findings"]),
        key=lambda s: SEVERITY_RANK.get(s, 0),
        default="info",
    )
    return LogSummary(
        path=str(path),
        log_id=str(audit["log_id"]),
        scenario=str(inp.get("scenario", "")),
        variant=str(inp.get("variant", "")),
        verdict=str(audit["verdict"]),
        trigger_s=None if head is None else head["trigger_s"],
        clearance_m=None if head is None else head["gated_clearance_m"],
        energy_kj=None if head is None else head["gated_energy_kj"],
        gated_from="" if head is None else str(head["gated_from"]),
        worst=worst,
        out_dir=str(out_dir),
        status=status,
        key=Path(out_dir).name,
        vehicle_id=str(inp.get("vehicle_id", "")),
        input_sha256=str(inp.get("sha256", "")),
        start_ns=int(inp["start_ns"]),
        end_ns=int(inp["end_ns"]),
        min_tau=min(taus) if taus else None,
        counts=tuple(sorted((str(k), int(v)) for k, v in counts.items())),
        approaches=tuple(aps),
        findings=tuple(finding_rows(audit)),
        outputs=tuple(outputs),
        tool_version=str(man.get("tool_version", "")),
        spec_version=str(man.get("spec_version", "")),
        config_sha256=config_sha256(man["config"]),
        generated_at=str(man.get("generated_at", "")),
        job_s=job_s,
    )


# --------------------------------------------------------------------------- inputs


def input_sha256(path: Path | str) -> str:
    """sha256 of a log's bytes: of the file, or for a folder (a CSV log) of every regular
    file below it, as ``relpath\\0size\\0bytes`` in path order. For an MCAP file this is the
    ``input.sha256`` the reader puts into the manifest."""
    p = Path(path)
    digest = hashlib.sha256()
    if p.is_file():
        with p.open("rb") as fh:
            while block := fh.read(1 << 20):
                digest.update(block)
        return digest.hexdigest()
    files = sorted(
        (q for q in p.rglob("*") if q.is_file()), key=lambda q: q.relative_to(p).as_posix()
    )
    for q in files:
        data = q.read_bytes()
        digest.update(f"{q.relative_to(p).as_posix()}\0{len(data)}\0".encode())
        digest.update(data)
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
    (folder / JOB_FILE).write_text(text, encoding="utf-8")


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


def plan_tasks(paths: Sequence[Path], out: Path) -> list[FleetTask]:
    """Tasks for ``paths`` (made absolute) with staging folders under ``out/.staging`` and the
    previous output folder of each source."""
    prev = previous_outputs(out)
    staging = out.resolve() / STAGING_DIR
    if staging.exists():
        shutil.rmtree(staging)
    tasks = []
    for i, p in enumerate(paths):
        ap = Path(os.path.abspath(p))
        tasks.append(FleetTask(ap, staging / f"{i:06d}", prev.get(str(ap))))
    return tasks


def _rel_tag(path: Path, root: Path | None) -> str:
    from erl_audit.output import safe_id

    try:
        rel = path.relative_to(root) if root is not None else Path(path.name)
    except ValueError:
        rel = Path(path.name)
    return safe_id(rel.as_posix().replace("/", "_"))


def assign_folders(rows: Sequence[LogSummary], out: Path, root: Path | None) -> list[LogSummary]:
    """Give every audited log a unique output folder under ``out`` and move fresh outputs
    there from staging.

    The folder is the sanitized log id. When several sources of this run share a log id,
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
            if name in claimed:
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
        target = Path(new.out_dir)
        if target.exists():
            shutil.rmtree(target)
        shutil.move(r.out_dir, target)
    staging = out / STAGING_DIR
    if staging.exists():
        shutil.rmtree(staging, ignore_errors=True)
    order = {r.path: i for i, r in enumerate(rows)}
    return sorted(result, key=lambda r: order[r.path])


# --------------------------------------------------------------------------- executors


class Handle(Protocol):
    """What ``submit`` returns: ``concurrent.futures.Future`` and ``distributed.Future``."""

    def result(self) -> Any: ...


class FleetExecutor(Protocol):
    """Where fleet jobs run. ``submit`` one call; ``as_completed`` yields handles as they
    finish; ``close`` releases the workers."""

    name: str
    workers: int

    def submit(self, fn: Callable[..., Any], *args: Any) -> Handle: ...

    def as_completed(self, handles: Sequence[Handle]) -> Iterator[Handle]: ...

    def close(self) -> None: ...


@dataclass
class _Done:
    value: Any = None
    exc: BaseException | None = None

    def result(self) -> Any:
        if self.exc is not None:
            raise self.exc
        return self.value


class SerialExecutor:
    """Runs each job in this process when submitted (debugging, tiny fleets, tests)."""

    name = "serial"
    workers = 1

    def submit(self, fn: Callable[..., Any], *args: Any) -> Handle:
        try:
            return _Done(fn(*args))
        except Exception as exc:
            return _Done(exc=exc)

    def as_completed(self, handles: Sequence[Handle]) -> Iterator[Handle]:
        return iter(handles)

    def close(self) -> None:
        return None


#: modules a worker process imports before its first job (forkserver preload)
PRELOAD: tuple[str, ...] = ("numpy", "pandas", "pyarrow", "erl_audit.audit")


def _one_thread_per_worker() -> None:
    """Workers already run one per core: keep the Rust thread pools (rerun's rayon) from
    each starting one thread per core too (measured: 27 ms per rrd alone, 80 ms each with
    two workers oversubscribed, 30–50 ms with one thread each)."""
    os.environ.setdefault("RAYON_NUM_THREADS", "1")


class LocalExecutor:
    """Local worker processes (``concurrent.futures.ProcessPoolExecutor``, forkserver: a
    clean process per worker even when the caller runs threads)."""

    name = "local"

    def __init__(self, workers: int, preload: Sequence[str] = PRELOAD) -> None:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        self.workers = max(1, workers)
        method = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else None
        ctx = multiprocessing.get_context(method)
        if method == "forkserver":
            ctx.set_forkserver_preload(list(preload))
        self._pool = ProcessPoolExecutor(
            max_workers=self.workers, mp_context=ctx, initializer=_one_thread_per_worker
        )

    def submit(self, fn: Callable[..., Any], *args: Any) -> Handle:
        return self._pool.submit(fn, *args)

    def as_completed(self, handles: Sequence[Handle]) -> Iterator[Handle]:
        from concurrent.futures import Future, as_completed

        futures: list[Future[Any]] = list(handles)  # type: ignore[arg-type]
        return iter(as_completed(futures))

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


class DaskExecutor:
    """A ``dask.distributed`` cluster: the scheduler at ``address``, else a LocalCluster of
    ``workers`` single-threaded worker processes bound to 127.0.0.1, without a dashboard."""

    name = "dask"

    def __init__(self, workers: int, address: str | None = None) -> None:
        import importlib
        import logging

        dist: Any = importlib.import_module("distributed")  # partly typed: used as Any
        self._dist = dist
        self._cluster: Any = None
        if address is None:
            self._cluster = dist.LocalCluster(
                n_workers=max(1, workers),
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address=None,
                silence_logs=logging.ERROR,
            )
            self._client: Any = dist.Client(self._cluster)
        else:
            try:
                self._client = dist.Client(address, timeout="10s")
            except (OSError, TimeoutError) as err:
                raise UsageError(
                    f"Cannot reach the Dask scheduler at {address!r} ({err})."
                ) from None
        self.workers = max(1, len(self._client.scheduler_info().get("workers", {})))

    def submit(self, fn: Callable[..., Any], *args: Any) -> Handle:
        fut: Handle = self._client.submit(fn, *args, pure=False)
        return fut

    def as_completed(self, handles: Sequence[Handle]) -> Iterator[Handle]:
        return iter(self._dist.as_completed(list(handles)))

    def close(self) -> None:
        self._client.close()
        if self._cluster is not None:
            self._cluster.close()


def make_executor(engine: str, jobs: int, scheduler: str | None = None) -> FleetExecutor:
    """``engine`` local | dask | serial; ``jobs`` 0 means one worker per core."""
    n = jobs if jobs > 0 else (os.cpu_count() or 1)
    if engine == "local":
        return LocalExecutor(n)
    if engine == "dask":
        return DaskExecutor(n, scheduler)
    if engine == "serial":
        return SerialExecutor()
    raise UsageError(f"Unknown engine {engine!r}; choose local or dask.")


# --------------------------------------------------------------------------- running


@dataclass(frozen=True)
class JobFailure:
    """A job that raised: ``kind`` input (an ErlAuditError: bad input) or internal (a bug)."""

    message: str
    kind: str
    detail: str = ""


def guarded(job: Callable[[T], S], item: T) -> S | JobFailure:
    """Run ``job(item)``, turning any exception into a :class:`JobFailure` (runs in the
    worker, so that one bad log cannot take others down)."""
    try:
        return job(item)
    except ErlAuditError as err:
        return JobFailure(str(err), "input")
    except Exception as err:
        return JobFailure(
            f"internal error ({type(err).__name__}: {err})", "internal", traceback.format_exc()
        )


@dataclass
class FleetStats:
    failed: int = 0
    internal: int = 0
    tracebacks: list[str] = field(default_factory=list)


def run_fleet(
    items: Sequence[T],
    job: Callable[[T], S],
    executor: FleetExecutor,
    on_error: Callable[[T, JobFailure], S],
    *,
    progress: bool = True,
    desc: str = "auditing",
    stats: FleetStats | None = None,
) -> list[S]:
    """``job`` over ``items`` on ``executor``; results in the order of ``items``. A job that
    fails (or whose worker dies) gives ``on_error(item, failure)`` instead."""
    from tqdm import tqdm

    st = stats if stats is not None else FleetStats()
    handles = [executor.submit(guarded, job, item) for item in items]
    index = {id(h): i for i, h in enumerate(handles)}
    results: list[S | None] = [None] * len(items)
    bar = tqdm(total=len(items), desc=desc, unit="log", file=sys.stderr, disable=not progress)
    try:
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
    finally:
        bar.close()
    return [r for r in results if r is not None]


# --------------------------------------------------------------------------- tables


def _pa_schema(table: str, columns: Sequence[tuple[str, pa.DataType]]) -> pa.Schema:
    import pyarrow as pa

    return pa.schema([pa.field(n, t) for n, t in columns]).with_metadata(
        {META_SCHEMA_VERSION: FLEET_SCHEMA_VERSION.encode(), META_TABLE: table.encode()}
    )


def logs_columns() -> list[tuple[str, pa.DataType]]:
    import pyarrow as pa

    s, f, i64, i32, b = pa.string(), pa.float64(), pa.int64(), pa.int32(), pa.bool_()
    cols: list[tuple[str, pa.DataType]] = [
        ("log_key", s),
        ("log_id", s),
        ("vehicle_id", s),
        ("scenario", s),
        ("variant", s),
        ("source_path", s),
        ("input_sha256", s),
        ("status", s),
        ("error", s),
        ("error_kind", s),
        ("verdict", s),
        ("worst_severity", s),
        ("start_ns", i64),
        ("end_ns", i64),
        ("start_time", pa.timestamp("ns", tz="UTC")),
        ("duration_s", f),
        ("n_approaches", i32),
        ("approach", i32),
        ("stop_bar_s_m", f),
        ("signal_group", i64),
        ("approach_start_ns", i64),
        ("approach_end_ns", i64),
        ("outcome", s),
        ("revocation_required", b),
        ("revocation_before_bar", b),
        ("missed", b),
        ("late", b),
        ("confirmed", b),
        ("spurious", b),
        ("trigger_s", f),
        ("revocation_s", f),
        ("recorded_revocation_s", f),
        ("time_to_alert_s", f),
        ("min_tau", f),
        ("time_below_tau_safe_s", f),
        ("blackout_s", f),
        ("availability_gnss", f),
        ("availability_lidar", f),
        ("position_source", s),
        ("recorded_clearance_m", f),
        ("recorded_rest_s_m", f),
        ("recorded_energy_kj", f),
        ("recorded_battery_kj", f),
        ("recorded_stopped", b),
        ("recorded_ran_red", b),
        ("recorded_min_gap_m", f),
        ("cf_clearance_m", f),
        ("cf_energy_kj", f),
        ("cf_battery_kj", f),
        ("cf_ran_red", b),
        ("cf_min_gap_m", f),
        ("recorded_hazard", b),
        ("hazard_prevented", b),
        ("energy_delta_kj", f),
        ("gated_from", s),
        ("gated_clearance_m", f),
        ("gated_energy_kj", f),
        ("n_findings", i32),
        *((f"n_{k}", i32) for k in FINDING_KINDS),
        ("report_html", s),
        ("audit_rrd", s),
        ("tool_version", s),
        ("spec_version", s),
        ("config_sha256", s),
        ("generated_at", s),
        ("job_s", f),
    ]
    return cols


def findings_columns() -> list[tuple[str, pa.DataType]]:
    import pyarrow as pa

    s, f, i64, i32 = pa.string(), pa.float64(), pa.int64(), pa.int32()
    return [
        ("log_key", s),
        ("log_id", s),
        ("vehicle_id", s),
        ("finding", i32),
        ("kind", s),
        ("severity", s),
        ("severity_rank", pa.int8()),
        ("approach", i32),
        ("t_start_ns", i64),
        ("t_end_ns", i64),
        ("t_start_s", f),
        ("t_end_s", f),
        ("duration_s", f),
        ("component", s),
        ("source", s),
        ("sentence", s),
        ("evidence_json", s),
    ]


def table_from_rows(
    table: str, columns: Sequence[tuple[str, pa.DataType]], rows: Iterable[Mapping[str, Any]]
) -> pa.Table:
    """A typed Arrow table (missing keys are nulls) with the fleet schema metadata."""
    import pyarrow as pa

    schema = _pa_schema(table, columns)
    data = list(rows)
    arrays = [pa.array([r.get(n) for r in data], type=t) for n, t in columns]
    return pa.Table.from_arrays(arrays, schema=schema)


def _log_base(r: LogSummary) -> dict[str, Any]:
    dur = None if r.start_ns is None or r.end_ns is None else (r.end_ns - r.start_ns) / 1e9
    return {
        "log_key": r.key or None,
        "log_id": r.log_id,
        "vehicle_id": r.vehicle_id or None,
        "scenario": r.scenario or None,
        "variant": r.variant or None,
        "source_path": r.path,
        "input_sha256": r.input_sha256 or None,
        "status": r.status,
        "error": r.error or None,
        "error_kind": r.error_kind or None,
        "verdict": r.verdict,
        "worst_severity": None if r.error else r.worst,
        "start_ns": r.start_ns,
        "end_ns": r.end_ns,
        "start_time": r.start_ns,
        "duration_s": dur,
        "n_approaches": len(r.approaches) if not r.error else None,
        "report_html": f"{r.key}/report.html" if "report.html" in r.outputs else None,
        "audit_rrd": f"{r.key}/audit.rrd" if "audit.rrd" in r.outputs else None,
        "tool_version": r.tool_version or None,
        "spec_version": r.spec_version or None,
        "config_sha256": r.config_sha256 or None,
        "generated_at": r.generated_at or None,
        "job_s": r.job_s,
    }


def logs_table(rows: Sequence[LogSummary]) -> pa.Table:
    """``logs.parquet``: one row per log-approach; a failed log is one row with its error."""
    recs: list[dict[str, Any]] = []
    for r in rows:
        base = _log_base(r)
        if r.error or not r.approaches:
            recs.append(base)
            continue
        for ap in r.approaches:
            recs.append({**base, **ap})
    return table_from_rows("logs", logs_columns(), recs)


def findings_table(rows: Sequence[LogSummary]) -> pa.Table:
    """``findings.parquet``: one row per finding of every audited log."""
    recs = [
        {"log_key": r.key, "log_id": r.log_id, "vehicle_id": r.vehicle_id or None, **f}
        for r in rows
        if not r.error
        for f in r.findings
    ]
    return table_from_rows("findings", findings_columns(), recs)


def write_parquet(table: pa.Table, path: Path) -> Path:
    import pyarrow.parquet as pq

    tmp = path.with_name(path.name + ".tmp")
    pq.write_table(table, tmp, compression="zstd")
    tmp.replace(path)
    return path


def write_tables(rows: Sequence[LogSummary], out: Path) -> tuple[Path, Path]:
    return (
        write_parquet(logs_table(rows), out / "logs.parquet"),
        write_parquet(findings_table(rows), out / "findings.parquet"),
    )


# --------------------------------------------------------------------------- pooled rates


@dataclass(frozen=True)
class PooledRates:
    """Rates over the approaches of a vehicle or of the whole fleet (``vehicle`` = "")."""

    vehicle: str
    logs: int
    failed: int
    approaches: int
    required: int
    missed: int
    late: int
    confirmed: int
    spurious: int
    hazards: int
    prevented: int
    time_to_alert_s: tuple[float, ...]

    def share(self, n: int) -> float | None:
        return n / self.approaches if self.approaches else None

    def tta_quantile(self, q: float) -> float | None:
        v = sorted(self.time_to_alert_s)
        if not v:
            return None
        pos = q * (len(v) - 1)
        lo, hi = math.floor(pos), math.ceil(pos)
        return v[lo] + (v[hi] - v[lo]) * (pos - lo)


def pooled_rates(rows: Sequence[LogSummary]) -> list[PooledRates]:
    """The fleet first (vehicle ""), then one entry per vehicle, sorted."""
    vehicles = sorted({r.vehicle_id for r in rows if not r.error})

    def pool(sel: list[LogSummary], vehicle: str) -> PooledRates:
        aps = [a for r in sel if not r.error for a in r.approaches]
        return PooledRates(
            vehicle=vehicle,
            logs=len(sel),
            failed=sum(1 for r in sel if r.error),
            approaches=len(aps),
            required=sum(1 for a in aps if a["revocation_required"]),
            missed=sum(1 for a in aps if a["missed"]),
            late=sum(1 for a in aps if a["late"]),
            confirmed=sum(1 for a in aps if a["confirmed"]),
            spurious=sum(1 for a in aps if a["spurious"]),
            hazards=sum(1 for a in aps if a["recorded_hazard"]),
            prevented=sum(1 for a in aps if a["hazard_prevented"]),
            time_to_alert_s=tuple(
                sorted(float(a["time_to_alert_s"]) for a in aps if a["time_to_alert_s"] is not None)
            ),
        )

    out = [pool(list(rows), "")]
    out += [pool([r for r in rows if not r.error and r.vehicle_id == v], v) for v in vehicles]
    return out


def severity_order(rows: Sequence[LogSummary]) -> list[LogSummary]:
    """Worst first: FAIL, ERROR, REVIEW, PASS; then by vehicle, start and log id."""
    return sorted(
        rows,
        key=lambda r: (
            VERDICT_ORDER.get(r.verdict, 9),
            r.vehicle_id,
            r.start_ns if r.start_ns is not None else -1,
            r.log_id,
            r.path,
        ),
    )
