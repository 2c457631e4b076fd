"""Hostile inputs, small on disk, shared by the regression tests and benchmarks/bombs.py.

A *bomb* is an MCAP Chunk record whose compressed records are a few kilobytes of zeros
that inflate to far more than the chunk (or the file) can honestly hold. It is spliced into
a good native MCAP right after the Header record, and the footer's summary offset is
cleared so that the file is streamed record by record, the bomb first.
"""

from __future__ import annotations

import struct
import subprocess
import sys
import textwrap
from pathlib import Path

import zstandard

_BLOCK = 1 << 20


def zstd_zeros(n_bytes: int, *, content_size: bool) -> bytes:
    """One zstd frame of ``n_bytes`` zeros (with or without the size in its header),
    compressed in 1 MiB steps so that the zeros never sit in memory."""
    cctx = zstandard.ZstdCompressor(level=1, write_content_size=content_size)
    cobj = cctx.compressobj(size=n_bytes if content_size else -1)
    zeros = bytes(_BLOCK)
    parts = [cobj.compress(zeros[: min(_BLOCK, n_bytes - a)]) for a in range(0, n_bytes, _BLOCK)]
    parts.append(cobj.flush())
    return b"".join(parts)


def lz4_zeros(n_bytes: int) -> bytes:
    """One lz4 frame of ``n_bytes`` zeros (lz4 compresses zeros ~250:1 at most)."""
    import lz4.frame

    with lz4.frame.LZ4FrameCompressor() as comp:
        zeros = bytes(_BLOCK)
        parts = [comp.begin()]
        parts += [
            comp.compress(zeros[: min(_BLOCK, n_bytes - a)]) for a in range(0, n_bytes, _BLOCK)
        ]
        parts.append(comp.flush())
    return b"".join(parts)


def chunk_record(compression: str, records: bytes, declared: int, t0: int, t1: int) -> bytes:
    """An MCAP Chunk record (opcode 0x06) declaring ``declared`` uncompressed bytes, no CRC."""
    comp = compression.encode()
    body = (
        struct.pack("<QQQI", t0, t1, declared, 0)
        + struct.pack("<I", len(comp))
        + comp
        + struct.pack("<Q", len(records))
        + records
    )
    return struct.pack("<BQ", 0x06, len(body)) + body


def splice_bomb(good: Path, out: Path, chunk: bytes) -> Path:
    """``good`` with ``chunk`` inserted after its Header record, streamed (no summary)."""
    data = bytearray(good.read_bytes())
    (header_len,) = struct.unpack_from("<Q", data, 9)
    at = 8 + 9 + header_len
    data[at:at] = chunk
    footer = len(data) - 8 - 29  # opcode, length, summary start, summary offset start, crc
    assert data[footer] == 0x02
    struct.pack_into("<QQI", data, footer + 9, 0, 0, 0)
    out.write_bytes(bytes(data))
    return out


#: The child's own peak RSS: VmHWM, the high-water mark of its address space, which
#: starts afresh at exec. (``getrusage(RUSAGE_SELF).ru_maxrss`` does not: Linux carries
#: the parent's peak across fork and exec into it, so a child of a 2 GB pytest reports
#: 2 GB whatever it does.) ru_maxrss where /proc is missing.
_REPORT = """
def _peak_kb():
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1])
    except OSError:
        pass
    import resource
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print("PEAK_RSS_KB", _peak_kb())
"""


def peak_rss_mb(code: str, *args: str) -> tuple[float, str]:
    """Run ``code`` (Python, with ``sys.argv[1:] = args``) in a fresh interpreter; return
    its own peak RSS in MB (measured at its end, see _REPORT) and the rest of its stdout."""
    repo = Path(__file__).resolve().parents[1]
    proc = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code) + _REPORT, *args],
        capture_output=True,
        text=True,
        cwd=repo,
        env={"PYTHONPATH": str(repo), "PATH": "/usr/bin:/bin"},
        check=False,
        timeout=300,
    )
    if proc.returncode != 0:
        raise AssertionError(f"child failed ({proc.returncode}): {proc.stderr[-2000:]}")
    head, _, kb = proc.stdout.rpartition("PEAK_RSS_KB ")
    return int(kb) / 1024, head
