"""Fleet executors: where the unit of work of a fleet run executes (DESIGN §10).

Local processes (:class:`LocalExecutor`, ``concurrent.futures``), a Dask cluster
(:class:`DaskExecutor`, ``dask.distributed``) or this process (:class:`SerialExecutor`).
They share one code path, :func:`erl_audit.app.fleet.run_fleet`; only ``submit`` and
``as_completed`` differ (the :class:`FleetExecutor` protocol). A job that raises becomes a
:class:`JobFailure` (:func:`guarded`), so one bad log fails alone.
"""

from __future__ import annotations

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
PRELOAD: tuple[str, ...] = ("numpy", "pandas", "pyarrow", "erl_audit.engine")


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
