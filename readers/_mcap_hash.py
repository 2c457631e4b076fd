"""The input's identity: the whole-file sha256 (computed by background threads that overlap
the scan on large files), the data-section CRC, and the fingerprint of a file whose chunks
of unneeded topics were not read (see :mod:`readers._mcap_io`)."""

from __future__ import annotations

import hashlib
import mmap
import threading
import zlib
from collections.abc import Callable

#: What ``meta.extra["input_hash"]`` says when the input hash is a fingerprint.
FINGERPRINT_NOTE = "fingerprint (chunks of unneeded topics not read)"

#: Files at least this large hash in background threads while the scan runs.
BACKGROUND_HASH_MIN = 32 << 20
_HASH_BLOCK = 64 << 20


def _read_ranges(size: int, unread: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """The byte ranges of the file outside ``unread`` (sorted, disjoint), in file order."""
    out: list[tuple[int, int]] = []
    pos = 0
    for a, b in unread:
        if a > pos:
            out.append((pos, a))
        pos = max(pos, b)
    if pos < size:
        out.append((pos, size))
    return out


def _fingerprint(mm: mmap.mmap | bytes, unread: list[tuple[int, int]]) -> str:
    """``sha256:<hex>`` of the file size in decimal and a newline, then every byte of the
    file outside the ``unread`` ranges, in file order."""
    digest = hashlib.sha256(b"%d\n" % len(mm))
    with memoryview(mm) as whole:
        for a, b in _read_ranges(len(mm), unread):
            with whole[a:b] as part:
                digest.update(part)
    return "sha256:" + digest.hexdigest()


class _Hashes:
    """The whole file's sha256 and its data-section CRC, computed by background threads
    while the scan runs (hashlib and zlib release the GIL on large buffers)."""

    def __init__(self, mm: mmap.mmap | bytes, crc_end: int | None) -> None:
        self.mm = mm
        self.crc_end = crc_end
        self._stop = threading.Event()
        self._sha = ""
        self._crc: int | None = None
        self._sha_thread = threading.Thread(target=self._run_sha, name="mcap-sha256", daemon=True)
        self._crc_thread = threading.Thread(target=self._run_crc, name="mcap-crc", daemon=True)
        self._sha_thread.start()
        if crc_end is not None:
            self._crc_thread.start()

    def _blocks(self, end: int, update: Callable[[memoryview], None]) -> bool:
        with memoryview(self.mm) as whole:
            for a in range(0, end, _HASH_BLOCK):
                if self._stop.is_set():
                    return False
                with whole[a : min(a + _HASH_BLOCK, end)] as part:
                    update(part)
        return True

    def _run_sha(self) -> None:
        digest = hashlib.sha256()
        try:
            if self._blocks(len(self.mm), digest.update):
                self._sha = digest.hexdigest()
        except (OSError, ValueError, MemoryError):
            pass  # sha() then hashes in the caller's thread (and raises there)

    def _run_crc(self) -> None:
        crc = 0

        def update(part: memoryview) -> None:
            nonlocal crc
            crc = zlib.crc32(part, crc)

        try:
            if self.crc_end is not None and self._blocks(self.crc_end, update):
                self._crc = crc
        except (OSError, ValueError, MemoryError):
            pass

    def crc(self, end: int) -> int | None:
        """The CRC32 of the file's first ``end`` bytes, when that is what the thread hashed."""
        if end != self.crc_end:
            return None
        self._crc_thread.join()
        return self._crc

    def sha(self) -> str:
        self._sha_thread.join()
        return self._sha or _sha256(self.mm)

    def close(self) -> None:
        """Stop (if still running) and wait: the map must not close under a thread."""
        self._stop.set()
        self._sha_thread.join()
        if self._crc_thread.is_alive():
            self._crc_thread.join()


def _sha256(mm: mmap.mmap | bytes) -> str:
    return hashlib.sha256(mm).hexdigest()
