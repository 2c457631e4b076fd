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

    def fake_write_reports(result: Any, folder: Path, *, html: bool, rrd: bool) -> None:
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


_WRITE = """
import os, sys
from pathlib import Path
from erl_audit import artifacts
from erl_audit.app import pipeline
mode, src, dst = sys.argv[1:4]
if mode == "in-process":
    import rerun  # rerun's threads started: no fork, both written here
if mode == "child-fails":  # a stand-in writer (rerun not imported) that fails in the child
    import importlib, types
    parent = os.getpid()
    def flaky(result, path):
        if os.getpid() != parent:
            raise RuntimeError("the forked writer fails")
        del sys.modules["reports.rerun_log"]
        importlib.import_module("reports.rerun_log").write_rrd(result, path)
    sys.modules["reports.rerun_log"] = types.SimpleNamespace(write_rrd=flaky)
forked = []
real_fork = pipeline._fork_rrd_writer
pipeline._fork_rrd_writer = lambda r, f: forked.append(real_fork(r, f)) or forked[-1]
pipeline.write_reports(artifacts.load_result(src), Path(dst))
print("forked" if forked and forked[0] is not None else "not forked")
"""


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
