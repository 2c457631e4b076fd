"""The Rerun viewer process (``erl-audit view``): local only, stoppable, no analytics."""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import time
import urllib.parse
import urllib.request
from pathlib import Path

import pytest

from erl_audit.errors import InputError
from erl_audit.result import AuditResult
from reports import rerun_log, viewer
from tests.reports.test_rerun import _result
from tests.viewer_process import wait_for_url

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, AuditResult]:
    result = _result()
    return rerun_log.write_rrd(result, tmp_path_factory.mktemp("rrd") / "audit.rrd"), result


def test_view_rejects_missing_input(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="does not exist"):
        viewer.serve_viewer(tmp_path / "nope.rrd", open_native=False)
    with pytest.raises(InputError, match=r"holds no \.rrd file"):
        viewer.serve_viewer(tmp_path, open_native=False)


def _port_open(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.settimeout(1.0)
        return s.connect_ex(("127.0.0.1", port)) == 0


def test_view_serves_the_web_viewer_on_loopback_and_stops(
    written: tuple[Path, AuditResult], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    home = tmp_path / "home"
    monkeypatch.setenv("HOME", str(home))  # nothing may land in the real home
    path, result = written
    begun = time.monotonic()
    handle = viewer.serve_viewer(path, web_port=0, grpc_port=0, open_native=False)
    try:
        assert handle.mode == "web" and handle.running
        url = urllib.parse.urlsplit(handle.url)
        assert url.hostname == "127.0.0.1"
        assert handle.grpc_url is not None and handle.grpc_url.startswith("rerun+http://127.0.0.1:")
        with urllib.request.urlopen(f"http://127.0.0.1:{url.port}/", timeout=10) as resp:
            assert resp.status == 200
            assert b"<html" in resp.read().lower()
        # the viewer's own gRPC server is running: streaming to it must succeed
        rerun_log.stream_to(result, handle.grpc_url, recording_id="live", timeout_s=10)
        assert url.port is not None and _port_open(url.port)
    finally:
        code = handle.stop(timeout=10)
    assert time.monotonic() - begun < 30
    assert not handle.running and code is not None
    assert not _port_open(url.port)
    assert not (home / ".config" / "rerun").exists()  # analytics went to a temp dir


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "sigterm"])
def test_run_view_blocks_until_interrupted_and_stops_the_viewer(
    written: tuple[Path, AuditResult], sig: signal.Signals
) -> None:
    code = (
        "import sys; from reports.viewer import run_view; "
        f"sys.exit(run_view({str(written[0])!r}, web_port=0, grpc_port=0, open_native=False))"
    )
    with subprocess.Popen(
        [sys.executable, "-c", code],
        cwd=Path(__file__).parents[2],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        encoding="utf-8",
    ) as proc:
        try:
            line = wait_for_url(proc, 30)
            assert "http://127.0.0.1:" in line, line
            url = urllib.parse.urlsplit(line.split(": ", 1)[1].strip())
            with urllib.request.urlopen(f"http://127.0.0.1:{url.port}/", timeout=10) as resp:
                assert resp.status == 200
            proc.send_signal(sig)
            assert proc.wait(timeout=30) == 0
            assert url.port is not None and not _port_open(url.port)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait(timeout=10)
