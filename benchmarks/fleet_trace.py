"""``erl-audit`` with timestamps: the child process of ``benchmarks/fleet_bench.py --whole``.

Runs ``erl_audit.app.cli.main`` on the command-line arguments, as the console script does,
and appends one JSON line per event to the file named by ``$ERL_FLEET_TRACE``: ``t`` (epoch
seconds), ``pid``, ``cpu`` (user + sys of that process so far) and ``what``:

- in the driver: ``start`` (after the interpreter's start), ``executor0`` / ``executor1``
  around the executor's creation (the preload, when the workers fork from the driver),
  ``fleet0`` / ``fleet1`` around :func:`erl_audit.app.fleet.run_fleet`, ``end``;
- in a worker: ``job0`` / ``job1`` around each log's job.

``$ERL_FLEET_START`` (``fork`` | ``forkserver``) forces the executors' start method.
Nothing else changes: the job is the CLI's :func:`erl_audit.app.pipeline.process_log`.
"""

from __future__ import annotations

import json
import os
import resource
import sys
import time
from collections.abc import Callable
from typing import Any


def mark(what: str) -> None:
    r = resource.getrusage(resource.RUSAGE_SELF)
    rec = {"t": time.time(), "pid": os.getpid(), "cpu": r.ru_utime + r.ru_stime, "what": what}
    with open(os.environ["ERL_FLEET_TRACE"], "a", encoding="utf-8") as fh:
        fh.write(json.dumps(rec) + "\n")


def traced_job(task: Any, opts: Any) -> Any:
    """The CLI's unit of work between two marks (module level: workers unpickle it)."""
    from erl_audit.app.pipeline import process_log

    mark("job0")
    try:
        return process_log(task, opts)
    finally:
        mark("job1")


def _between(name: str, fn: Callable[..., Any]) -> Callable[..., Any]:
    def wrapped(*args: Any, **kwargs: Any) -> Any:
        mark(name + "0")
        try:
            return fn(*args, **kwargs)
        finally:
            mark(name + "1")

    return wrapped


def main() -> int:
    mark("start")
    from erl_audit.app import cli, executors, fleet

    forced = os.environ.get("ERL_FLEET_START")
    if forced:
        executors.start_method = lambda: forced
    setattr(cli, "process_log", traced_job)  # noqa: B010 (the name the CLI calls)
    executors.make_executor = _between("executor", executors.make_executor)
    fleet.run_fleet = _between("fleet", fleet.run_fleet)
    code = cli.main(sys.argv[1:])
    mark("end")
    return code


if __name__ == "__main__":
    sys.exit(main())
