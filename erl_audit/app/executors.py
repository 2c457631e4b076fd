"""Fleet executors: where the unit of work of a fleet run executes (DESIGN §10).

Local processes (:class:`LocalExecutor`, ``concurrent.futures``), a Dask cluster
(:class:`DaskExecutor`, ``dask.distributed``) or this process (:class:`SerialExecutor`).
They share one code path, :func:`erl_audit.app.fleet.run_fleet`; only ``submit`` and
``as_completed`` differ (the :class:`FleetExecutor` protocol). A job that raises becomes a
:class:`JobFailure` (:func:`guarded`), so one bad log fails alone.
"""

from __future__ import annotations

import contextlib
import os
import traceback
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, TypeVar

from erl_audit.errors import ErlAuditError, UsageError

if TYPE_CHECKING:
    pass

T = TypeVar("T")

S = TypeVar("S")


class Handle(Protocol):
    """What ``submit`` returns: ``concurrent.futures.Future`` and ``distributed.Future``."""

    def result(self) -> Any: ...


class FleetExecutor(Protocol):
    """Where fleet jobs run. ``submit`` one call; ``as_completed`` yields handles as they
    finish; ``close`` releases the workers; ``abort`` stops them now (Ctrl-C: jobs running
    are abandoned, jobs not started are cancelled)."""

    name: str
    workers: int

    def submit(self, fn: Callable[..., Any], *args: Any) -> Handle: ...

    def as_completed(self, handles: Sequence[Handle]) -> Iterator[Handle]: ...

    def close(self) -> None: ...

    def abort(self) -> None: ...


@dataclass
class _Deferred:
    """A job of :class:`SerialExecutor`: run when its result is asked for (so that a
    Ctrl-C arrives while the fleet runner waits for a result, as with worker processes)."""

    fn: Callable[..., Any]
    args: tuple[Any, ...]

    def result(self) -> Any:
        return self.fn(*self.args)


class SerialExecutor:
    """Runs each job in this process, in order (debugging, tiny fleets, tests)."""

    name = "serial"
    workers = 1

    def submit(self, fn: Callable[..., Any], *args: Any) -> Handle:
        return _Deferred(fn, args)

    def as_completed(self, handles: Sequence[Handle]) -> Iterator[Handle]:
        return iter(handles)

    def close(self) -> None:
        return None

    def abort(self) -> None:
        return None


#: modules a worker process imports before its first job, once for all workers: in the
#: driver before it forks them, else in the forkserver (a caller adds the reports it
#: writes: :func:`make_executor`'s ``preload``). None starts a thread that a fork breaks
#: (OpenBLAS and Arrow re-create their pools in a forked child). Not pandas: no step of a
#: job needs it (the artifacts are read back without ``pyarrow.dataset``, which imports it:
#: :func:`erl_audit.arrow.read_parquet`); a reader that does imports it itself.
PRELOAD: tuple[str, ...] = (
    "numpy",
    "pyarrow",
    "pyarrow.parquet",
    "erl_audit.engine",
    "erl_audit.output",
    "erl_audit.artifacts",
    "erl_audit.summary",
    "readers",
)

#: modules whose import starts threads of their own (Rust runtimes, an event loop): a
#: driver that imported one before the executor forks no worker. (rerun as a preload is
#: safe for writing .rrd files: its at-fork hook resets its state in the child, and the
#: file sink runs on the child's own threads; a live viewer connection is not, so the
#: CLI preloads it only without --connect.)
_THREADED: tuple[str, ...] = ("rerun", "distributed", "tornado")


def fork_is_safe() -> bool:
    """Whether this process may fork without exec: Linux, and it runs no thread of its own
    and imported no module that starts some (:data:`_THREADED`). The one rule for the
    fleet's workers (:func:`start_method`) and the one-log .rrd writer
    (:func:`erl_audit.app.pipeline.write_reports`)."""
    import sys
    import threading

    return (
        sys.platform.startswith("linux")
        and hasattr(os, "fork")
        and threading.active_count() == 1
        and not any(m in sys.modules for m in _THREADED)
    )


@contextlib.contextmanager
def frozen_heap() -> Iterator[None]:
    """The garbage collector's objects frozen while a fork happens inside: a forked child's
    collections then neither walk the parent's heap nor write to its pages (which would copy
    them, child by child)."""
    import gc

    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


def start_method() -> str | None:
    """How :class:`LocalExecutor` starts its workers: ``fork`` where it is safe
    (:func:`fork_is_safe`), so a worker costs a fork and shares the driver's imports; else
    ``forkserver`` (a clean process per worker even when the caller runs threads); else the
    platform's default."""
    import multiprocessing

    methods = multiprocessing.get_all_start_methods()
    if "fork" in methods and fork_is_safe():
        return "fork"
    return "forkserver" if "forkserver" in methods else None


def _exit_with_parent(parent_pid: int) -> None:
    """End this worker when the fleet driver ``parent_pid`` ends, however it ends (kill -9
    included). A forkserver worker's parent is the forkserver, which outlives the driver
    while it has workers (so ``PR_SET_PDEATHSIG`` would not fire): a daemon thread waits on
    the driver itself, on Linux by a pidfd (no polling, no pid reuse), elsewhere by polling.
    The forkserver then exits once its workers have."""
    import select
    import threading
    import time

    try:
        pidfd = os.pidfd_open(parent_pid) if hasattr(os, "pidfd_open") else None
    except ProcessLookupError:
        os._exit(1)
    except OSError:  # pidfd not supported by this kernel
        pidfd = None

    def watch() -> None:
        if pidfd is not None:
            select.select([pidfd], [], [])  # readable when the process has ended
        else:
            while _alive(parent_pid):
                time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="erl-audit-parent-watch", daemon=True).start()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive: another user's process
        pass
    return True


def _init_worker(parent_pid: int) -> None:
    """Initializer of a local worker process.

    - Ctrl-C is the driver's to handle (it keeps the finished logs and stops the workers),
      so a worker ignores SIGINT instead of dying mid-write with a traceback;
    - it exits when the driver dies (:func:`_exit_with_parent`);
    - workers already run one per core: keep the Rust thread pools (rerun's rayon) from
      each starting one thread per core too (measured: 27 ms per rrd alone, 80 ms each with
      two workers oversubscribed, 30–50 ms with one thread each).
    """
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _exit_with_parent(parent_pid)
    os.environ.setdefault("RAYON_NUM_THREADS", "1")


class LocalExecutor:
    """Local worker processes (``concurrent.futures.ProcessPoolExecutor``), started at once
    by :func:`start_method`'s method (``method`` overrides it) with the :data:`PRELOAD`
    modules imported once for all of them (``module:function`` also calls that function of
    the module when the workers fork from the driver: a cache filled for all of them).

    With ``fork`` the driver imports them itself (it needs most of them for the fleet
    tables and index anyway) and the workers share them; with ``forkserver`` the forkserver
    imports them while the driver goes on. Either way a worker's first job imports only what
    is left (rerun: 0.6 s)."""

    name = "local"

    def __init__(
        self, workers: int, preload: Sequence[str] = PRELOAD, method: str | None = None
    ) -> None:
        import importlib
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        self.workers = max(1, workers)
        method = method or start_method()
        self.start_method = method or multiprocessing.get_start_method()
        ctx = multiprocessing.get_context(method)
        modules = [name.partition(":")[0] for name in preload]
        if method == "fork":
            for name in preload:
                module, _, warm = name.partition(":")
                loaded = importlib.import_module(module)
                if warm:
                    getattr(loaded, warm)()
        elif method == "forkserver":
            ctx.set_forkserver_preload(modules)
        self._pool = ProcessPoolExecutor(
            max_workers=self.workers,
            mp_context=ctx,
            initializer=_init_worker,
            initargs=(os.getpid(),),
        )
        # start the workers now (the forkserver's preload overlaps the driver's own work;
        # a fork happens before the driver starts any thread of its own), forked from a
        # frozen heap
        with frozen_heap() if method == "fork" else contextlib.nullcontext():
            self._pool.submit(int)

    def submit(self, fn: Callable[..., Any], *args: Any) -> Handle:
        return self._pool.submit(fn, *args)

    def as_completed(self, handles: Sequence[Handle]) -> Iterator[Handle]:
        from concurrent.futures import Future, as_completed

        futures: list[Future[Any]] = list(handles)  # type: ignore[arg-type]
        return iter(as_completed(futures))

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)

    def abort(self) -> None:
        """Cancel the jobs not started and kill the workers (their partial outputs are in
        staging folders, which the run removes)."""
        procs = list((getattr(self._pool, "_processes", None) or {}).values())
        self._pool.shutdown(wait=False, cancel_futures=True)
        for proc in procs:
            proc.kill()
        for proc in procs:
            proc.join(5)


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
        self._submitted: list[Handle] = []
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
        self._submitted.append(fut)
        return fut

    def as_completed(self, handles: Sequence[Handle]) -> Iterator[Handle]:
        return iter(self._dist.as_completed(list(handles)))

    def close(self) -> None:
        self._client.close()
        if self._cluster is not None:
            self._cluster.close()

    def abort(self) -> None:
        """Cancel every job submitted (``close`` then stops a local cluster)."""
        if self._submitted:
            self._client.cancel(self._submitted)
            self._submitted = []


def make_executor(
    engine: str, jobs: int, scheduler: str | None = None, preload: Sequence[str] = ()
) -> FleetExecutor:
    """``engine`` local | dask | serial; ``jobs`` 0 means one worker per core; ``preload``:
    modules the local workers import once for all, besides :data:`PRELOAD`."""
    n = jobs if jobs > 0 else (os.cpu_count() or 1)
    if engine == "local":
        return LocalExecutor(n, (*PRELOAD, *preload))
    if engine == "dask":
        return DaskExecutor(n, scheduler)
    if engine == "serial":
        return SerialExecutor()
    raise UsageError(f"Unknown engine {engine!r}; choose local or dask.")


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
