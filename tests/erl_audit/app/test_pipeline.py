"""The one-log pipeline (:mod:`erl_audit.app.pipeline`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from erl_audit import artifacts
from erl_audit.app import pipeline
from erl_audit.app.fleet import FleetTask
from tests.conftest import SAMPLES


@pytest.mark.parametrize(
    ("html", "connect"),
    [(True, None), (False, "rerun+http://127.0.0.1:9/proxy"), (False, None)],
)
def test_the_reports_and_the_live_viewer_render_one_load_of_the_artifacts(
    html: bool, connect: str | None, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``--connect`` streams the result the reports were written from: the artifacts are
    loaded once, whether a viewer is connected or not; a run with neither reports nor a
    viewer does not load them at all (the core outputs alone)."""
    import reports.rerun_log

    loads: list[Path] = []
    rendered: list[tuple[str, Any]] = []
    real_load = artifacts.load_result

    def counting_load(folder: str | Path) -> Any:
        loads.append(Path(folder))
        return real_load(folder)

    def fake_write_reports(
        result: Any, folder: Path, *, html: bool, rrd: bool, writer: Any = None
    ) -> None:
        rendered.append(("reports", result))
        if html:  # the job record lists it
            (folder / "report.html").write_text("", encoding="utf-8")

    def fake_stream_to(result: Any, url: str) -> None:
        assert url == connect
        rendered.append(("viewer", result))

    monkeypatch.setattr(artifacts, "load_result", counting_load)
    monkeypatch.setattr(pipeline, "write_reports", fake_write_reports)
    monkeypatch.setattr(reports.rerun_log, "stream_to", fake_stream_to)
    task = FleetTask(path=SAMPLES / "S3_eco_only.mcap", staging=tmp_path / "staging")
    opts = pipeline.AuditOptions(
        paths=(task.path,), out=tmp_path / "out", html=html, rrd=False, connect=connect
    )
    pipeline.process_log(task, opts)
    if not html and connect is None:
        assert loads == [] and rendered == []
        return
    (folder,) = loads  # one load, of the folder the core outputs were written to
    assert folder.parent == task.staging and (folder / "audit.json").is_file()
    want = ["reports", "viewer"] if connect else ["reports"]
    assert [who for who, _ in rendered] == want
    assert all(result is rendered[0][1] for _, result in rendered)


# a stand-in .rrd writer (rerun not imported) that fails in a forked child, not here
_FLAKY = """
if mode.endswith("child-fails"):
    import importlib, types
    parent = os.getpid()
    def flaky(result, path):
        if os.getpid() != parent:
            raise RuntimeError("the forked writer fails")
        del sys.modules["reports.rerun_log"]
        importlib.import_module("reports.rerun_log").write_rrd(result, path)
    sys.modules["reports.rerun_log"] = types.SimpleNamespace(write_rrd=flaky)
"""

_WRITE = (
    """
import os, sys
from pathlib import Path
from erl_audit import artifacts
from erl_audit.app import pipeline
mode, src, dst = sys.argv[1:4]
if mode == "in-process":
    import rerun  # rerun's threads started: no fork, both written here
"""
    + _FLAKY
    + """
forked = []
real_fork = pipeline.RrdChild.fork
def counting_fork(result=None):
    forked.append(real_fork(result))
    return forked[-1]
pipeline.RrdChild.fork = counting_fork
pipeline.write_reports(artifacts.load_result(src), Path(dst))
print("forked" if forked and forked[0] is not None else "not forked")
"""
)


@pytest.mark.slow  # three fresh interpreters
def test_the_forked_rrd_writer_writes_what_an_in_process_one_does(tmp_path: Path) -> None:
    import subprocess
    import sys

    from erl_audit.app.cli import main
    from tests.erl_audit.app.test_executors import _rrd_content

    out = tmp_path / "core"
    assert (
        main(
            [
                "audit",
                str(SAMPLES / "S3_eco_only.mcap"),
                "-o",
                str(out),
                "--no-html",
                "--no-rrd",
                "--fail-on",
                "never",
                "-q",
            ]
        )
        == 0
    )
    (src,) = (p.parent for p in out.glob("*/audit.json"))
    said = {}
    for mode in ("fork", "in-process", "child-fails"):
        dst = tmp_path / mode
        dst.mkdir()
        run = subprocess.run(
            [sys.executable, "-c", _WRITE, mode, str(src), str(dst)],
            capture_output=True,
            text=True,
            check=True,
            cwd=Path(__file__).parents[3],
        )
        said[mode] = run.stdout.strip()
    assert said == {"fork": "forked", "in-process": "not forked", "child-fails": "forked"}
    want = _rrd_content(tmp_path / "in-process" / "audit.rrd")
    html = (tmp_path / "in-process" / "report.html").read_bytes()
    for mode in ("fork", "child-fails"):  # the child's file, or the parent's second write
        assert _rrd_content(tmp_path / mode / "audit.rrd") == want
        assert (tmp_path / mode / "report.html").read_bytes() == html


_PROCESS = (
    """
import os, sys
from pathlib import Path
from erl_audit.app import pipeline
from erl_audit.app.fleet import FleetTask
mode, log, dst = sys.argv[1:4]
"""
    + _FLAKY
    + """
forked = []
real_fork = pipeline.RrdChild.fork
def counting_fork(result=None):
    forked.append((result is None, "rerun" in sys.modules, real_fork(result) ))
    return forked[-1][2]
pipeline.RrdChild.fork = counting_fork
from erl_audit import artifacts
me, loads, real_load = os.getpid(), [], artifacts.load_result
def counting_load(folder):
    if os.getpid() == me:
        loads.append(folder)
    return real_load(folder)
artifacts.load_result = counting_load
task = FleetTask(path=Path(log), staging=Path(dst))
opts = pipeline.AuditOptions(paths=(task.path,), out=Path(dst), html=not mode.startswith("rrd"))
try:
    pipeline.process_log(task, opts)
except Exception as err:
    print(type(err).__name__)
try:
    os.waitpid(-1, os.WNOHANG)
    print("a child is left")
except ChildProcessError:
    print("no child left")
print([(early, rerun, child is not None) for early, rerun, child in forked])
print("parent loads", len(loads))
"""
)


@pytest.mark.slow  # fresh interpreters
def test_the_rrd_writer_forked_before_the_read_writes_what_an_in_process_one_does(
    tmp_path: Path,
) -> None:
    """A one-log audit forks its .rrd writer before it reads the log (rerun not imported
    yet: the child imports it while the parent reads) and tells it the folder once the core
    outputs are written: the child's file is the one written in-process from the same
    artifacts; if the child fails, the parent writes it; if the log cannot be read, the
    child is reaped and nothing is left running. With the .rrd the only report, the parent
    loads nothing unless the child failed."""
    import subprocess
    import sys

    from erl_audit.artifacts import load_result
    from reports.rerun_log import write_rrd
    from tests.erl_audit.app.test_executors import _STAMP, _rrd_content

    bad = tmp_path / "truncated.mcap"
    bad.write_bytes((SAMPLES / "S3_eco_only.mcap").read_bytes()[:9])
    said = {}
    for mode, log in (
        ("fork", SAMPLES / "S3_eco_only.mcap"),
        ("child-fails", SAMPLES / "S3_eco_only.mcap"),
        ("bad-log", bad),
        ("rrd-only", SAMPLES / "S3_eco_only.mcap"),
        ("rrd-only-child-fails", SAMPLES / "S3_eco_only.mcap"),
    ):
        run = subprocess.run(
            [sys.executable, "-c", _PROCESS, mode, str(log), str(tmp_path / mode)],
            capture_output=True,
            text=True,
            check=True,
            cwd=Path(__file__).parents[3],
        )
        said[mode] = run.stdout.strip().splitlines()
    # forked once, before the read (no result yet), rerun not imported; no second fork
    forked_early = ["no child left", "[(True, False, True)]"]
    assert said["fork"] == said["child-fails"] == [*forked_early, "parent loads 1"]
    assert said["bad-log"] == ["InputError", *forked_early, "parent loads 0"]
    assert said["rrd-only"] == [*forked_early, "parent loads 0"]
    assert said["rrd-only-child-fails"] == [*forked_early, "parent loads 1"]
    (folder,) = (p.parent for p in (tmp_path / "fork").glob("*/audit.json"))
    here = write_rrd(load_result(folder), tmp_path / "here.rrd")
    want = _rrd_content(here)
    assert _rrd_content(folder / "audit.rrd") == want
    (again,) = (p.parent for p in (tmp_path / "child-fails").glob("*/audit.json"))
    assert _rrd_content(again / "audit.rrd") == want
    for mode in ("rrd-only", "rrd-only-child-fails"):
        (alone,) = (p.parent for p in (tmp_path / mode).glob("*/audit.json"))
        assert _rrd_content(alone / "audit.rrd") == want
        assert not (alone / "report.html").exists()
    html = [_STAMP.sub(b"", (f / "report.html").read_bytes()) for f in (folder, again)]
    assert html[0] == html[1]  # the audits' time stamps aside


@pytest.mark.parametrize("log", ["S3_eco_only.mcap", "S3_eco_only_csv"])
def test_a_fresh_audit_hashes_its_input_once(
    log: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """With no previous audit to compare with, an MCAP log is hashed by its reader only
    (the job record takes the reader's sha256, which is the file's); a CSV folder, whose
    reader hashes names and sizes too, is hashed for the job record as before."""
    import hashlib
    import json

    import readers
    from erl_audit.app import fleet

    hashed: list[Path] = []
    real = fleet.input_sha256

    def counting(path: Path | str) -> str:
        hashed.append(Path(path))
        return real(path)

    monkeypatch.setattr(fleet, "input_sha256", counting)
    task = FleetTask(path=SAMPLES / log, staging=tmp_path / "staging")
    opts = pipeline.AuditOptions(paths=(task.path,), out=tmp_path / "out", html=False, rrd=False)
    pipeline.process_log(task, opts)
    (job,) = (json.loads(p.read_text()) for p in task.staging.glob("*/job.json"))
    if task.path.is_file():
        assert task.path not in hashed
        assert job["input_sha256"] == hashlib.sha256(task.path.read_bytes()).hexdigest()
    else:
        assert hashed.count(task.path) == 1
        assert job["input_sha256"] == readers.folder_sha256(task.path)
