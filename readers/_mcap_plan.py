"""Which chunks a scan of an MCAP file does not read: those that hold only channels that
nothing decodes, found by the summary's chunk indexes (see :mod:`readers._mcap_io`)."""

from __future__ import annotations

import mmap
from collections.abc import Callable
from dataclasses import dataclass

from readers._mcap_format import _REC, OP_CHUNK, _advise, _IndexedChunk, _Summary
from readers.plugin import McapChannel


@dataclass(frozen=True)
class _Plan:
    """What a scan with chunks of unneeded channels does not read."""

    unneeded: dict[int, _IndexedChunk]  # the chunks not read, by offset
    #: where the walk resumes after the chunk at an offset: past the chunk (and its message
    #: indexes) for a chunk not read; past the message indexes of a chunk read intact
    resume: dict[int, int]
    ends: dict[int, int]  # where each chunk record ends, by offset (as indexed)
    unread: list[tuple[int, int]]  # the byte ranges not read, in file order


def _make_plan(
    mm: mmap.mmap | bytes,
    summary: _Summary,
    needed: Callable[[McapChannel], bool],
) -> _Plan | None:
    """The chunks that hold only channels nothing decodes, or None when there are none.

    A chunk qualifies when its index names its channels and their message counts, every
    one a summary channel ``needed`` says no to. Without a summary CRC, a Chunk record of
    the indexed length must start at its offset, and the message indexes are walked; with
    one, the index is trusted and the message indexes (16 bytes a message, not needed
    unless a chunk is lost) are stepped over too. None qualifies when the counts exceed
    the statistics'.
    """
    size = len(mm)
    wanted = {cid: needed(ch) for cid, ch in summary.channels.items()}

    def sane(c: _IndexedChunk) -> bool:
        return c.start >= 8 and c.length > 9 and c.end <= c.index_end <= size

    unneeded: dict[int, _IndexedChunk] = {}
    for c in summary.chunks:
        if c.counts and sane(c) and all(wanted.get(cid, True) is False for cid in c.counts):
            unneeded[c.start] = c
    if not unneeded:
        return None
    if not summary.crc_checked:
        for start in unneeded:
            _advise(mm, mmap.MADV_WILLNEED, start, 9)
        unneeded = {
            k: c for k, c in unneeded.items() if _REC.unpack_from(mm, k) == (OP_CHUNK, c.length - 9)
        }
    if summary.channel_counts is not None:
        total: dict[int, int] = {}
        for c in unneeded.values():
            for cid, n in (c.counts or {}).items():
                total[cid] = total.get(cid, 0) + n
        if any(n > summary.channel_counts.get(cid, 0) for cid, n in total.items()):
            return None
    if not unneeded:
        return None
    resume: dict[int, int] = {}
    ends: dict[int, int] = {}
    unread: list[tuple[int, int]] = []
    pos = 0
    for c in summary.chunks:
        if c.start < pos:
            return None  # overlapping index entries: do not trust them
        if c.start in unneeded:
            resume[c.start] = c.index_end if summary.crc_checked else c.end
            unread.append((c.start, resume[c.start]))
        elif summary.crc_checked and c.counts is not None and sane(c) and c.index_end > c.end:
            resume[c.start] = c.index_end
            unread.append((c.end, c.index_end))
        pos = max(c.end, resume.get(c.start, c.end))
        ends[c.start] = c.end
    return _Plan(unneeded, resume, ends, unread)
