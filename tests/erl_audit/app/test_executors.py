"""Fleet executors: how local workers start, the order jobs are submitted in, and that the
number of workers never changes an output."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from erl_audit.app import executors, fleet
from erl_audit.simulate import simulate
from readers.native_mcap import write_mcap

ROOT = Path(__file__).resolve().parents[3]

linux = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="fork: Linux only")


def _start_method_after(code: str) -> str:
    """What :func:`executors.start_method` says in a fresh interpreter after ``code``."""
    script = f"{code}\nfrom erl_audit.app.executors import start_method\nprint(start_method())"
    done = subprocess.run(
        [sys.executable, "-c", script],
        env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
        capture_output=True,
        text=True,
        check=True,
        timeout=120,
    )
    return done.stdout.strip()


@linux
def test_a_driver_without_threads_forks_its_workers() -> None:
    assert _start_method_after("import numpy, pyarrow") == "fork"


@linux
@pytest.mark.parametrize(
    "code",
    [
        # a thread of the caller's own: a fork would copy its locks, not the thread
        "import threading; threading.Thread(target=threading.Event().wait, daemon=True).start()",
        # rerun's import starts a Rust runtime's threads
        "import rerun",
    ],
    ids=["python-thread", "rerun-imported"],
)
def test_a_driver_with_threads_uses_the_forkserver(code: str) -> None:
    assert _start_method_after(code) == "forkserver"


class _Recorder(executors.SerialExecutor):
    """Runs jobs in this process and records the order they were submitted in."""

    def __init__(self) -> None:
        self.submitted: list[Any] = []

    def submit(self, fn: Callable[..., Any], *args: Any) -> executors.Handle:
        self.submitted.append(args[1])  # guarded(job, item)
        return super().submit(fn, *args)


def test_costliest_jobs_are_submitted_first_results_keep_their_order() -> None:
    ex = _Recorder()
    items = [3, 10, 1, 7, 10]
    out = fleet.run_fleet(items, lambda x: x * 2, ex, lambda i, f: -i, cost=float)
    assert ex.submitted == [10, 10, 7, 3, 1]
    assert out == [6, 20, 2, 14, 20]


def test_task_cost_is_the_size_of_the_log(tmp_path: Path) -> None:
    (tmp_path / "a.mcap").write_bytes(b"x" * 300)
    folder = tmp_path / "b_csv"
    (folder / "sub").mkdir(parents=True)
    (folder / "one.csv").write_bytes(b"y" * 20)
    (folder / "sub" / "two.csv").write_bytes(b"z" * 5)
    cost = [
        fleet.task_cost(fleet.FleetTask(p, tmp_path / "s")) for p in (tmp_path / "a.mcap", folder)
    ]
    assert cost == [300.0, 25.0]
    assert fleet.task_cost(fleet.FleetTask(tmp_path / "gone.mcap", tmp_path / "s")) == 0.0


_STAMP = re.compile(rb"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\+00:00")


def _rrd_content(path: Path) -> list[str]:
    """Every chunk of a recording as text (entity, static, timelines and components), sorted:
    what the viewer shows, without rerun's row ids and the recording's start time (fresh in
    every file)."""
    from rerun.chunk import RrdReader

    chunks = []
    for chunk in RrdReader(path).stream():
        rb = chunk.to_record_batch()
        skip = ("RowId", "RecordingInfo:start_time")  # ids; when the file was written
        cols = {
            n: rb.column(n).to_pylist()
            for n in sorted(rb.column_names)
            if not any(k in n for k in skip)
        }
        chunks.append(json.dumps([chunk.entity_path, chunk.is_static, cols], default=str))
    return sorted(chunks)


@pytest.mark.slow
def test_one_and_two_workers_write_the_same_outputs(tmp_path: Path) -> None:
    src = tmp_path / "src"
    src.mkdir()
    for s, v in (("S0", "erl_gated"), ("S3", "eco_only"), ("S5", "erl_gated")):
        write_mcap(simulate(s, v), src / f"{s}_{v}.mcap")
    outs = {}
    for jobs in (1, 2):
        out = tmp_path / f"out{jobs}"
        cmd = [sys.executable, "-m", "erl_audit.app.cli", "audit", str(src), "-o", str(out)]
        subprocess.run(  # a fresh driver, as a user's: its workers fork (Linux)
            [*cmd, "--jobs", str(jobs), "-q"],
            env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
            check=False,
            capture_output=True,
            timeout=600,
        )
        outs[jobs] = out
    files = sorted(p.relative_to(outs[1]) for p in outs[1].glob("*/*"))
    names = {f.name for f in files}
    assert {"audit.json", "timeline.parquet", "report.html", "audit.rrd"} <= names
    assert len(files) == 3 * len(names)
    assert files == sorted(p.relative_to(outs[2]) for p in outs[2].glob("*/*"))
    for f in files:
        a, b = outs[1] / f, outs[2] / f
        if f.name == "audit.rrd":
            assert _rrd_content(a) == _rrd_content(b), f
        elif f.name != "job.json":  # job.json: the sha256 of the (time-stamped) outputs
            assert _STAMP.sub(b"", a.read_bytes()) == _STAMP.sub(b"", b.read_bytes()), f
    # and a forked worker's recording (rerun imported before the fork) is the one this
    # process writes from the same audit
    from erl_audit.artifacts import load_result
    from reports.rerun_log import write_rrd

    folder = outs[2] / "S3_eco_only"
    here = write_rrd(load_result(folder), tmp_path / "here.rrd")
    assert _rrd_content(here) == _rrd_content(folder / "audit.rrd")


_WARM = """
import sys
from erl_audit.app.executors import LocalExecutor
import reports.page as page
ex = LocalExecutor(1, ("reports.html:preload",), method=sys.argv[1])
try:
    assert ex.submit(abs, -3).result(timeout=120) == 3
finally:
    ex.close()
print(sorted(k[1] for k in page._env().cache.keys()))
"""


@pytest.mark.slow  # starts worker pools
@linux
@pytest.mark.parametrize(("method", "compiled"), [("fork", ["report.html.j2"]), ("forkserver", [])])
def test_a_preload_function_runs_in_the_driver_before_a_fork(
    method: str, compiled: list[str]
) -> None:
    """``module:function``: imported, then called where the workers fork from (the
    forkserver imports the module only)."""
    done = subprocess.run(
        [sys.executable, "-c", _WARM, method],
        env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
        capture_output=True,
        text=True,
        check=True,
        timeout=300,
    )
    assert done.stdout.split("\n")[-2] == repr(compiled)
