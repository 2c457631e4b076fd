"""Shared by the viewer tests: wait for a viewer process to print the URL it serves."""

from __future__ import annotations

import select
import subprocess
import time


def wait_for_url(proc: subprocess.Popen[str], timeout_s: float) -> str:
    """The first stdout line of ``proc`` naming an http:// URL (or the last line read when
    ``timeout_s`` passed first: the caller's assertion shows it)."""
    assert proc.stdout is not None
    deadline = time.monotonic() + timeout_s
    line = ""
    while "http://" not in line and time.monotonic() < deadline:
        ready, _, _ = select.select([proc.stdout], [], [], 1.0)
        if ready:
            line = proc.stdout.readline()
    return line
