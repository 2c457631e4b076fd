"""``erl-audit view`` against busy ports, other viewers and files that are not recordings
(issue 13, item 10). The web viewer is the real Rerun binary on 127.0.0.1."""

from __future__ import annotations

import http.server
import os
import signal
import subprocess
import sys
import threading
import urllib.parse
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import pytest

from erl_audit.app import cli
from erl_audit.app.exit_codes import EXIT_INPUT
from erl_audit.engine import audit
from erl_audit.errors import InputError, UsageError
from erl_audit.simulate import simulate
from readers.native_mcap import write_mcap
from reports import rerun_log, viewer
from tests.viewer_process import wait_for_url

pytestmark = pytest.mark.slow  # integration: the CLI (runs, interrupts, viewer) end to end

ROOT = Path(__file__).resolve().parents[3]


@pytest.fixture(scope="module")
def rrd(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return rerun_log.write_rrd(
        audit(simulate("S3", "eco_only")), tmp_path_factory.mktemp("rrd") / "audit.rrd"
    )


class _Impostor(http.server.BaseHTTPRequestHandler):
    def do_GET(self) -> None:
        body = b"<html>impostor</html>"
        self.send_response(200)
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    def log_message(self, format: str, *args: object) -> None:
        return None


@pytest.fixture
def impostor() -> Iterator[int]:
    """Another program's web server on a port of 127.0.0.1, answering 200 to everything."""
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), _Impostor)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield int(server.server_address[1])
    finally:
        server.shutdown()
        server.server_close()


def _page(url: str) -> bytes:
    port = urllib.parse.urlsplit(url).port
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10) as resp:
        data: bytes = resp.read()
    return data


def test_a_file_that_is_not_a_recording_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    fake = tmp_path / "fake.rrd"
    fake.write_bytes(b"PK\x03\x04 a zip, not a recording")
    with pytest.raises(InputError, match="is not a Rerun recording"):
        viewer.serve_viewer(fake, open_native=False)
    assert cli.main(["view", str(fake), "--web"]) == EXIT_INPUT
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "is not a Rerun recording" in err
    assert err.count("\n") == 1
    (tmp_path / "folder").mkdir()
    (tmp_path / "folder" / "x.rrd").write_bytes(b"")
    with pytest.raises(InputError, match="is not a Rerun recording"):
        viewer.serve_viewer(tmp_path / "folder", open_native=False)


def test_port_ownership_is_checked_by_process(impostor: int) -> None:
    assert viewer._owns_port(os.getpid(), impostor)  # the impostor runs in this process
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        assert not viewer._owns_port(child.pid, impostor)
    finally:
        child.kill()
        child.wait()
    assert not viewer._port_free(impostor)


def test_a_busy_port_moves_to_the_next_free_one(rrd: Path, impostor: int) -> None:
    """A port held by another program: the viewer takes the next free port and says so;
    the page served is the viewer's, never the other program's."""
    handle = viewer.serve_viewer(rrd, web_port=impostor, grpc_port=0, open_native=False)
    try:
        port = urllib.parse.urlsplit(handle.url).port
        assert port is not None and port > impostor
        assert handle.notes == (
            f"Port {impostor} (--web-port) is in use by another program; using {port}.",
        )
        assert b"impostor" not in _page(handle.url)
        assert viewer._owns_port(handle.process.pid, port)
    finally:
        handle.stop()


def test_a_second_view_gets_its_own_viewer(rrd: Path, tmp_path: Path) -> None:
    """The reproduction: a second view on the default ports while the first runs."""
    web, grpc = viewer._free_port(), viewer._free_port()
    first = viewer.serve_viewer(rrd, web_port=web, grpc_port=grpc, open_native=False)
    try:
        second = viewer.serve_viewer(rrd, web_port=web, grpc_port=grpc, open_native=False)
        try:
            assert first.running and second.running
            assert second.url != first.url and second.grpc_url != first.grpc_url
            assert len(second.notes) == 2
            for h in (first, second):
                port = urllib.parse.urlsplit(h.url).port
                assert port is not None and viewer._owns_port(h.process.pid, port)
        finally:
            second.stop()
    finally:
        first.stop()


def test_all_ports_busy_is_one_sentence(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(viewer, "_port_free", lambda port: False)
    with pytest.raises(UsageError) as err:
        viewer._pick_port(9090, "--web-port")
    assert str(err.value) == (
        "Ports 9090-9110 on 127.0.0.1 are all in use; give a free --web-port port "
        "(0: any free port)."
    )


def test_viewer_messages_lose_their_colour_codes(tmp_path: Path) -> None:
    log = tmp_path / "viewer.log"
    log.write_text(
        "\x1b[2mstarting\x1b[0m\n\x1b[31mERROR\x1b[0m address in use\x07\n\n", encoding="utf-8"
    )
    assert viewer._viewer_said(log) == "ERROR address in use"


def test_the_temporary_recording_is_removed_on_exit(tmp_path: Path) -> None:
    """`view LOG` audits it into a temporary .rrd, which is gone once the viewer ends."""
    log = tmp_path / "S3.mcap"
    write_mcap(simulate("S3", "eco_only"), log)
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    code = "import sys; from erl_audit.app.cli import main; sys.exit(main())"
    args = ["view", str(log), "--web", "--web-port", "0", "--grpc-port", "0"]
    env = {**os.environ, "PYTHONPATH": str(ROOT), "TMPDIR": str(tmp)}
    with subprocess.Popen(
        [sys.executable, "-c", code, *args],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    ) as proc:
        try:
            line = wait_for_url(proc, 90)
            assert "http://127.0.0.1:" in line, line
            made = list(tmp.glob("erl-audit-view-*/*/audit.rrd"))
            assert len(made) == 1 and viewer._is_rrd(made[0])
            proc.send_signal(signal.SIGINT)
            assert proc.wait(timeout=30) == 0
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait(timeout=10)
    assert not list(tmp.glob("erl-audit-view-*"))
