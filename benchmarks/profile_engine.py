"""What the MCAP engine's read would cost with the changes proposed in benchmarks/profiles.md.

A measurement aid for the readers' owner, not a reader: each mode monkeypatches
``readers._mcap_io`` in this process only, reads the file three times (the first cold,
after evicting it from the page cache) and prints time and bytes read from storage.

- ``as-is``: the engine unchanged.
- ``no-whole-file``: no data-section CRC and no sha256 (what the scan itself costs).
- ``threads``: sha256 and a crc32 of the whole file in background threads (both release
  the GIL), overlapping the scan.
- ``skip``: chunks holding only channels without a decoder are skipped by the summary's
  chunk indexes (never decompressed); the map is ``MADV_RANDOM`` (the disk's 8 MiB
  readahead would otherwise pull in the skipped chunks) with ``MADV_WILLNEED`` on each
  needed chunk; no data-section CRC or sha256 (both would read every byte).

    .venv/bin/python benchmarks/profile_engine.py MODE FILE [--heavy-topic /lidar/points]
"""

from __future__ import annotations

import argparse
import hashlib
import mmap
import os
import time
import zlib
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any

import readers
from readers import _mcap_io


def _read_bytes() -> int:
    with open("/proc/self/io", encoding="ascii") as fh:
        for line in fh:
            if line.startswith("read_bytes:"):
                return int(line.split()[1])
    return 0


def _skip_offsets(path: Path, heavy_topic: str) -> set[int]:
    from mcap.reader import make_reader

    with path.open("rb") as fh:
        s = make_reader(fh).get_summary()
    assert s is not None
    heavy = {c for c, ch in s.channels.items() if ch.topic == heavy_topic}
    return {
        ci.chunk_start_offset for ci in s.chunk_indexes if not set(ci.message_index_offsets) - heavy
    }


def patch(mode: str, path: Path, heavy_topic: str) -> None:
    scan: Any = _mcap_io._Scan
    if mode == "as-is":
        return
    real_mmap = mmap.mmap
    pending: dict[str, Future[Any]] = {}
    pool = ThreadPoolExecutor(2)

    def whole_crc_free(self: Any, off: int) -> int:
        return 0

    if mode == "no-whole-file":
        scan._crc_upto = whole_crc_free
        setattr(_mcap_io, "_sha256", lambda mm: "0" * 64)  # noqa: B010
        return
    if mode == "threads":

        def make(*a: Any, **k: Any) -> mmap.mmap:
            m = real_mmap(*a, **k)
            pending["sha"] = pool.submit(lambda: hashlib.sha256(m).hexdigest())
            pending["crc"] = pool.submit(lambda: zlib.crc32(m))
            return m

        def crc_joined(self: Any, off: int) -> int:
            pending.pop("crc").result()
            return 0  # the cost is what is measured; the value is not compared here

        setattr(mmap, "mmap", make)  # noqa: B010
        scan._crc_upto = crc_joined
        setattr(_mcap_io, "_sha256", lambda mm: pending.pop("sha").result())  # noqa: B010
        return
    assert mode == "skip"
    skip = _skip_offsets(path, heavy_topic)
    orig_chunk = scan._chunk

    def make_random(*a: Any, **k: Any) -> mmap.mmap:
        m = real_mmap(*a, **k)
        m.madvise(mmap.MADV_RANDOM)
        return m

    def chunk(self: Any, body: memoryview, off: int, rec_len: int) -> None:
        if off in skip:
            return
        a = off & ~(mmap.PAGESIZE - 1)
        self.mm.madvise(mmap.MADV_WILLNEED, a, min(off + 9 + rec_len, self.size) - a)
        orig_chunk(self, body, off, rec_len)

    setattr(mmap, "mmap", make_random)  # noqa: B010
    scan._chunk = chunk
    scan._crc_upto = whole_crc_free
    setattr(_mcap_io, "_sha256", lambda mm: "0" * 64)  # noqa: B010


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("mode", choices=["as-is", "no-whole-file", "threads", "skip"])
    ap.add_argument("file", type=Path)
    ap.add_argument("--heavy-topic", default="/lidar/points")
    args = ap.parse_args(argv)
    patch(args.mode, args.file, args.heavy_topic)
    fd = os.open(args.file, os.O_RDONLY)
    try:
        os.posix_fadvise(fd, 0, 0, os.POSIX_FADV_DONTNEED)
    finally:
        os.close(fd)
    for label in ("cold", "warm", "warm"):
        b = _read_bytes()
        t = time.perf_counter()
        readers.open_log(args.file)
        dt = time.perf_counter() - t
        mb = (_read_bytes() - b) / 1e6
        print(f"{args.mode:14s} {args.file.name:18s} {label}  {dt:5.2f} s  read {mb:8.1f} MB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
