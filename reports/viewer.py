"""The Rerun viewer process behind ``erl-audit view``: find the viewer binary, start it
bound to 127.0.0.1 with analytics disabled (native window when a display exists, else the
web viewer), wait for it, and stop it cleanly (Ctrl-C included).

It never imports ``rerun`` (the one module that does is :mod:`reports.rerun_log`): it runs
the viewer binary shipped with the ``rerun-sdk`` package as a child process.
"""

from __future__ import annotations

import importlib.util
import os
import re
import shutil
import signal
import socket
import subprocess
import tempfile
import threading
import time
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType, TracebackType
from typing import Literal

from erl_audit.errors import InputError, UsageError
from erl_audit.numbers import count_words

__all__ = ["ViewerHandle", "run_view", "serve_viewer"]


def _rerun_binary() -> Path:
    """The real viewer binary (not the venv's Python wrapper, so that stopping it stops it)."""
    spec = importlib.util.find_spec("rerun_cli")
    if spec is not None and spec.origin is not None:
        candidate = Path(spec.origin).parent / ("rerun.exe" if os.name == "nt" else "rerun")
        if candidate.is_file():
            return candidate
    found = shutil.which("rerun")
    if found is None:
        raise UsageError(
            "The Rerun viewer binary was not found; reinstall rerun-sdk (pip install rerun-sdk)."
        )
    return Path(found)


def _rrd_files(rrd_path: str | os.PathLike[str] | Sequence[str | os.PathLike[str]]) -> list[Path]:
    items = [rrd_path] if isinstance(rrd_path, str | os.PathLike) else list(rrd_path)
    files: list[Path] = []
    for item in items:
        p = Path(item)
        if p.is_dir():
            found = sorted(p.rglob("*.rrd"))
            if not found:
                raise InputError(
                    f"The folder {str(p)!r} holds no .rrd file; run `erl-audit audit` first."
                )
            files.extend(found)
        elif p.is_file():
            files.append(p)
        else:
            raise InputError(f"The recording {str(p)!r} does not exist.")
    if not files:
        raise InputError("No recording to view was given.")
    for f in files:
        if not _is_rrd(f):
            raise InputError(
                f"{str(f)!r} is not a Rerun recording (an .rrd file starts with the RRF "
                "header); give an .rrd written by erl-audit, or a log to audit and view."
            )
    return files


#: first bytes of a Rerun recording file ("RRF" and a format digit: RRF2 since 0.2x)
_RRD_MAGIC = b"RRF"


def _is_rrd(path: Path) -> bool:
    """Whether ``path`` is a regular file starting with the Rerun recording header."""
    if not path.is_file():
        return False
    with path.open("rb") as fh:
        head = fh.read(4)
    return head[:3] == _RRD_MAGIC and head[3:4].isdigit()


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


#: how many ports after a busy one :func:`_pick_port` tries
PORT_TRIES = 20


def _port_free(port: int) -> bool:
    """Whether a server could listen on 127.0.0.1:``port`` now (bound as servers bind,
    with SO_REUSEADDR, so a port held by a listener is busy, one in TIME_WAIT is not)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def _pick_port(port: int, what: str, avoid: int = -1) -> tuple[int, str]:
    """``port`` when free (0: any free port), else the next free one after it; with a
    sentence saying so when it moved. A usage error when none of them is free."""
    if port == 0:
        return _free_port(), ""
    for candidate in range(port, min(port + PORT_TRIES, 65535) + 1):
        if candidate != avoid and _port_free(candidate):
            moved = (
                f"Port {port} ({what}) is in use by another program; using {candidate}."
                if candidate != port
                else ""
            )
            return candidate, moved
    raise UsageError(
        f"Ports {port}-{port + PORT_TRIES} on 127.0.0.1 are all in use; give a free {what} "
        "port (0: any free port)."
    )


def _listening_inodes(port: int) -> set[str] | None:
    """Socket inodes listening on TCP ``port`` (Linux ``/proc/net/tcp*``); None elsewhere."""
    found: set[str] = set()
    tables = [Path("/proc/net/tcp"), Path("/proc/net/tcp6")]
    if not tables[0].exists():
        return None
    for table in tables:
        try:
            lines = table.read_text(encoding="ascii").splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            cols = line.split()
            if len(cols) > 9 and cols[3] == "0A" and int(cols[1].rsplit(":", 1)[1], 16) == port:
                found.add(cols[9])
    return found


def _owns_port(pid: int, port: int) -> bool:
    """Whether process ``pid`` holds the socket listening on ``port`` (True where this
    cannot be checked: no ``/proc``)."""
    inodes = _listening_inodes(port)
    if inodes is None:
        return True
    try:
        fds = os.listdir(f"/proc/{pid}/fd")
    except OSError:
        return False
    for fd in fds:
        try:
            target = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if target.startswith("socket:[") and target[8:-1] in inodes:
            return True
    return False


_ANSI = re.compile(r"\x1b\[[0-?]*[ -/]*[@-~]|\x1b[@-_]|[\x00-\x08\x0b-\x1f\x7f]")


def _viewer_said(log: Path) -> str:
    """The last line the viewer wrote, without terminal colour codes (for one sentence)."""
    text = _ANSI.sub("", log.read_text(encoding="utf-8", errors="replace"))
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    return lines[-1][-300:] if lines else "nothing"


def _has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


@dataclass
class ViewerHandle:
    """A running viewer started by :func:`serve_viewer`; stop it with :meth:`stop` (or ``with``).

    ``url`` is the web viewer's address (web mode) or the first file shown (native mode).
    """

    url: str
    mode: Literal["web", "native"]
    process: subprocess.Popen[bytes]
    files: tuple[Path, ...]
    grpc_url: str | None = None
    _home: tempfile.TemporaryDirectory[str] | None = field(default=None, repr=False)
    #: sentences for the user (e.g. a busy port replaced by the next free one)
    notes: tuple[str, ...] = ()

    @property
    def running(self) -> bool:
        return self.process.poll() is None

    def wait(self, timeout: float | None = None) -> int:
        return self.process.wait(timeout)

    def stop(self, timeout: float = 10.0) -> int:
        """Stop the viewer (SIGTERM, SIGKILL after ``timeout`` seconds); return its exit code."""
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout)
        if self._home is not None:
            self._home.cleanup()
            self._home = None
        return int(self.process.returncode)

    def __enter__(self) -> ViewerHandle:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()


def _quiet_env(home: str) -> dict[str, str]:
    env = dict(os.environ)
    env["XDG_CONFIG_HOME"] = str(Path(home) / "config")
    env["XDG_DATA_HOME"] = str(Path(home) / "data")
    env["XDG_CACHE_HOME"] = str(Path(home) / "cache")
    return env


def serve_viewer(
    rrd_path: str | os.PathLike[str] | Sequence[str | os.PathLike[str]],
    *,
    web_port: int = 9090,
    grpc_port: int = 9876,
    open_native: bool | None = None,
    startup_timeout_s: float = 30.0,
) -> ViewerHandle:
    """Show one or more .rrd files (a folder means every .rrd in it) in a Rerun viewer.

    With a display (``DISPLAY``/``WAYLAND_DISPLAY``; or ``open_native=True``) this opens
    the native viewer. Otherwise it serves the web viewer on 127.0.0.1 only, waits until
    it answers HTTP, checks that the process listening on the ports is the viewer it
    started (not another program, nor an earlier ``erl-audit view``), and returns a handle
    whose ``url`` opens the recording in a browser. A port of 0 picks a free one; a busy
    port is replaced by the next free one (``handle.notes`` says so). Analytics of the
    viewer go to a temporary config with analytics disabled, so nothing is sent anywhere.
    """
    files = _rrd_files(rrd_path)
    native = _has_display() if open_native is None else open_native
    binary = _rerun_binary()
    home = tempfile.TemporaryDirectory(prefix="erl-audit-rerun-")
    env = _quiet_env(home.name)
    try:
        subprocess.run(
            [str(binary), "analytics", "disable"],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            timeout=30,
            check=False,
        )
        if native:
            proc = subprocess.Popen([str(binary), *map(str, files)], env=env)
            return ViewerHandle(str(files[0]), "native", proc, tuple(files), None, home)
        web, moved_web = _pick_port(web_port, "--web-port")
        grpc, moved_grpc = _pick_port(grpc_port, "--grpc-port", avoid=web)
        notes = tuple(n for n in (moved_web, moved_grpc) if n)
        grpc_url = f"rerun+http://127.0.0.1:{grpc}/proxy"
        cmd = [
            str(binary),
            *map(str, files),
            "--serve-web",
            "--bind",
            "127.0.0.1",
            "--port",
            str(grpc),
            "--web-viewer-port",
            str(web),
            "--hide-welcome-screen",
        ]
        log = Path(home.name) / "viewer.log"
        with log.open("wb") as sink:
            proc = subprocess.Popen(cmd, env=env, stdout=sink, stderr=subprocess.STDOUT)
        url = f"http://127.0.0.1:{web}/?url={urllib.parse.quote(grpc_url, safe='')}"
        handle = ViewerHandle(url, "web", proc, tuple(files), grpc_url, home, notes)
    except BaseException:
        home.cleanup()
        raise
    try:
        _wait_http(f"http://127.0.0.1:{web}/", proc, startup_timeout_s)
    except BaseException:
        said = _viewer_said(log)
        handle.stop()
        raise UsageError(
            f"The Rerun web viewer did not start on 127.0.0.1:{web} (gRPC {grpc}); "
            f"try other --web-port/--grpc-port values (the viewer said: {said})."
        ) from None
    if not (_owns_port(proc.pid, web) and _owns_port(proc.pid, grpc)):
        handle.stop()
        raise UsageError(
            f"Another program answers on 127.0.0.1:{web} or {grpc}, not the viewer erl-audit "
            "started; give free ports with --web-port/--grpc-port (0: any free port)."
        )
    return handle


def _wait_http(url: str, proc: subprocess.Popen[bytes], timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"viewer exited with code {proc.returncode}")
        try:
            with urllib.request.urlopen(url, timeout=2.0) as resp:
                if resp.status == 200:
                    return
        except (urllib.error.URLError, ConnectionError, TimeoutError, OSError):
            pass
        time.sleep(0.1)
    raise TimeoutError(f"no answer from {url} within {timeout_s} s")


def run_view(
    rrd_path: str | os.PathLike[str] | Sequence[str | os.PathLike[str]],
    *,
    web_port: int = 9090,
    grpc_port: int = 9876,
    open_native: bool | None = None,
    echo: Callable[[str], object] | None = None,
) -> int:
    """``erl-audit view PATH``: start the viewer, say where it is, block until it ends or Ctrl-C.

    Returns the exit code for the CLI: 0 when stopped by Ctrl-C (or SIGTERM) or closed
    normally. The viewer process is stopped in every case.
    """
    say = echo if echo is not None else (lambda text: print(text, flush=True))
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _raise_interrupt) if main_thread else None
    try:
        handle = serve_viewer(
            rrd_path, web_port=web_port, grpc_port=grpc_port, open_native=open_native
        )
        try:
            for note in handle.notes:
                say(note)
            if handle.mode == "web":
                say(f"Rerun web viewer (127.0.0.1 only): {handle.url}")
                say("Press Ctrl-C to stop.")
            else:
                say(
                    f"Opened {count_words(len(handle.files), 'recording')} in the native Rerun viewer."
                )
            code = handle.wait()
            return 0 if code in (0, -signal.SIGTERM, -signal.SIGINT) else code
        except KeyboardInterrupt:
            return 0
        finally:
            handle.stop()
    finally:
        if main_thread and previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _raise_interrupt(signum: int, frame: FrameType | None) -> None:
    raise KeyboardInterrupt
