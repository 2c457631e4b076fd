"""The MCAP record format, as the engine (:mod:`readers._mcap_io`) parses it: opcodes,
record layouts, the damage a byte can cause, and the summary section (footer, chunk
indexes, statistics) used to plan a scan. Nothing here reads a whole file."""

from __future__ import annotations

import contextlib
import mmap
import struct
import zlib
from dataclasses import dataclass

import zstandard

from readers.plugin import McapChannel, McapSchema

_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")


def _advise(mm: mmap.mmap | bytes, option: int, start: int = 0, length: int | None = None) -> None:
    """``mm.madvise`` where it exists (Linux; a hint, so failures are ignored)."""
    if not isinstance(mm, mmap.mmap) or not hasattr(mm, "madvise"):
        return
    size = len(mm)
    if start >= size:
        return
    a = start - start % mmap.PAGESIZE
    stop = size if length is None else min(size, start + length)
    with contextlib.suppress(OSError, ValueError):
        mm.madvise(option, a, stop - a)


MAGIC = b"\x89MCAP0\r\n"
OP_HEADER = 0x01
OP_FOOTER = 0x02
OP_SCHEMA = 0x03
OP_CHANNEL = 0x04
OP_MESSAGE = 0x05
OP_CHUNK = 0x06
OP_MESSAGE_INDEX = 0x07
OP_CHUNK_INDEX = 0x08
OP_ATTACHMENT = 0x09
OP_ATTACHMENT_INDEX = 0x0A
OP_STATISTICS = 0x0B
OP_METADATA = 0x0C
OP_METADATA_INDEX = 0x0D
OP_SUMMARY_OFFSET = 0x0E
OP_DATA_END = 0x0F
_KNOWN_OPS = frozenset(range(0x01, 0x10))

_REC = struct.Struct("<BQ")  # opcode, record length
_MSG_FULL = struct.Struct("<BQH4xQ")  # opcode, length, channel id, (sequence), log time
_MSG = struct.Struct("<H4xQ")
_CHUNK_HEAD = struct.Struct("<QQQI")  # start, end, uncompressed size, uncompressed crc
_STATS = struct.Struct("<QHIIIIQQ")
_CHAN_COUNT = struct.Struct("<HQ")
_FOOTER = struct.Struct("<BQQQI")  # opcode, length, summary start, summary offset start, crc
_CHUNK_INDEX = struct.Struct("<QQQQ")  # message start/end time, chunk offset, chunk length
_DATA_END_LEN = 13  # a DataEnd record: opcode, length, data-section crc
_MESSAGE_INDEX_HEAD = 15  # a MessageIndex record without entries; each entry is 16 bytes

#: What a damaged byte can raise while parsing or decompressing; caught per record/chunk.
_DAMAGE: tuple[type[BaseException], ...] = (
    struct.error,
    ValueError,
    IndexError,
    OverflowError,
    MemoryError,
    RuntimeError,  # lz4.frame errors
    zstandard.ZstdError,
)


class _Damage(Exception):
    """A structural problem found while parsing (kept inside this module)."""


_CATCH: tuple[type[BaseException], ...] = (*_DAMAGE, _Damage)


@dataclass(frozen=True)
class ChunkLimit:
    """The largest uncompressed size a chunk may declare: ``max(floor_bytes, ratio × the
    file's size)``, and never more than ``ceiling_bytes``. A chunk declaring more is damaged
    (skipped, counted, reported): honest chunks are a few MiB and compress less than 50×,
    while a few kilobytes of zstd can declare (and inflate to) gigabytes."""

    floor_bytes: int = 64 << 20
    ratio: float = 50.0
    ceiling_bytes: int = 1 << 31

    def __post_init__(self) -> None:
        if self.floor_bytes < 0 or not self.ratio >= 0 or self.ceiling_bytes < 0:
            raise ValueError("a chunk limit is non-negative")

    def bytes_for(self, file_size: int) -> int:
        """The cap for a file of ``file_size`` bytes."""
        return min(self.ceiling_bytes, max(self.floor_bytes, int(self.ratio * file_size)))


def inflate(comp: str, recs: memoryview, usize: int, zstd: zstandard.ZstdDecompressor) -> bytes:
    """The records of a chunk, decompressed with its declared size ``usize`` as a hard cap:
    no compression is allowed to produce (or allocate for) more, and a result of another
    length is damage. Raises _Damage (or one of _DAMAGE)."""
    if comp == "zstd":
        try:
            declared = zstandard.frame_content_size(recs)
        except zstandard.ZstdError:
            raise _Damage("the chunk's zstd frame header is corrupt") from None
        if declared == usize:  # the frame says so too: one exact allocation
            data = zstd.decompress(recs, max_output_size=usize)
        elif declared > usize:
            raise _Damage(
                f"the chunk declares {usize} uncompressed bytes, its zstd frame {declared}"
            )
        else:  # no size in the frame, or several frames: at most one byte more than declared
            data = zstd.stream_reader(recs, read_across_frames=True).read(usize + 1)
    elif comp == "lz4":
        import lz4.frame

        dec = lz4.frame.LZ4FrameDecompressor()
        data = dec.decompress(bytes(recs), max_length=usize + 1)
    elif comp == "":
        data = bytes(recs)
    else:
        raise _Damage(f"unknown chunk compression {comp!r}")
    if len(data) != usize:
        more = "more than" if len(data) > usize else "not"
        raise _Damage(f"the chunk decompresses to {more} the {usize} bytes it declares")
    return data


class _Framing(Exception):
    """The record boundaries cannot be trusted from here on: resynchronise."""


def _read_str(buf: bytes | memoryview, p: int) -> tuple[str, int]:
    (n,) = _U32.unpack_from(buf, p)
    p += 4
    raw = bytes(buf[p : p + n])
    if len(raw) != n:
        raise _Damage("a string runs past the end of its record")
    return raw.decode("utf-8"), p + n


def _read_map(buf: bytes | memoryview, p: int) -> tuple[dict[str, str], int]:
    (n,) = _U32.unpack_from(buf, p)
    p += 4
    end = p + n
    if end > len(buf):
        raise _Damage("a map runs past the end of its record")
    out: dict[str, str] = {}
    while p < end:
        k, p = _read_str(buf, p)
        v, p = _read_str(buf, p)
        out[k] = v
    return out, end


def _parse_schema(body: bytes | memoryview) -> McapSchema:
    (sid,) = _U16.unpack_from(body, 0)
    name, p = _read_str(body, 2)
    enc, p = _read_str(body, p)
    (n,) = _U32.unpack_from(body, p)
    data = bytes(body[p + 4 : p + 4 + n])
    if len(data) != n:
        raise _Damage("a schema runs past the end of its record")
    return McapSchema(sid, name, enc, data)


def _parse_channel(body: bytes | memoryview) -> tuple[int, int, str, str, dict[str, str]]:
    """(channel id, schema id, topic, message encoding, metadata) of a Channel record."""
    (cid, sid) = struct.unpack_from("<HH", body, 0)
    topic, p = _read_str(body, 4)
    enc, p = _read_str(body, p)
    meta, _ = _read_map(body, p)
    return cid, sid, topic, enc, meta


@dataclass(frozen=True)
class _IndexedChunk:
    """A chunk as the summary's ChunkIndex describes it."""

    start: int
    length: int  # of the whole Chunk record
    t_start: int
    t_end: int
    #: messages per channel id, from the lengths of the chunk's MessageIndex records;
    #: None when the index does not give them (such a chunk is always read)
    counts: dict[int, int] | None
    index_end: int  # where the chunk's MessageIndex records end

    @property
    def end(self) -> int:
        return self.start + self.length


@dataclass(frozen=True)
class _Summary:
    channels: dict[int, McapChannel]
    chunks: list[_IndexedChunk]
    channel_counts: dict[int, int] | None  # Statistics.channel_message_counts
    crc_checked: bool  # the summary passed its CRC (False: it has none)


def _index_counts(first: int, total: int, offsets: dict[int, int]) -> dict[int, int] | None:
    """Messages per channel of a chunk, from where its MessageIndex records lie: they follow
    the chunk back to back, ``total`` bytes from ``first``, each 15 + 16 × n bytes."""
    if not offsets:
        return None  # the chunk's channels are unknown
    order = sorted(offsets.items(), key=lambda kv: kv[1])
    if order[0][1] != first:
        return None
    out: dict[int, int] = {}
    for i, (cid, at) in enumerate(order):
        nxt = order[i + 1][1] if i + 1 < len(order) else first + total
        n, rest = divmod(nxt - at - _MESSAGE_INDEX_HEAD, 16)
        if n < 0 or rest:
            return None
        out[cid] = n
    return out


def _parse_chunk_index(body: memoryview) -> _IndexedChunk:
    t0, t1, start, length = _CHUNK_INDEX.unpack_from(body, 0)
    (nbytes,) = _U32.unpack_from(body, 32)
    p, end = 36, 36 + nbytes
    if end + 8 > len(body) or nbytes % _CHAN_COUNT.size:
        raise _Damage("a chunk index is corrupt")
    offsets: dict[int, int] = {}
    while p < end:
        cid, at = _CHAN_COUNT.unpack_from(body, p)
        offsets[cid] = at
        p += _CHAN_COUNT.size
    (index_len,) = _U64.unpack_from(body, end)
    counts = _index_counts(start + length, index_len, offsets)
    return _IndexedChunk(start, length, t0, t1, counts, start + length + index_len)


def _parse_channel_counts(body: memoryview) -> dict[int, int]:
    (nbytes,) = _U32.unpack_from(body, _STATS.size)
    p, end = _STATS.size + 4, _STATS.size + 4 + nbytes
    if end > len(body) or nbytes % _CHAN_COUNT.size:
        raise _Damage("the statistics are corrupt")
    out: dict[int, int] = {}
    while p < end:
        cid, n = _CHAN_COUNT.unpack_from(body, p)
        out[cid] = n
        p += _CHAN_COUNT.size
    return out


def _footer(mm: mmap.mmap | bytes) -> tuple[int, int, int] | None:
    """(footer offset, summary start, summary crc) when the file ends in a footer."""
    size = len(mm)
    at = size - 8 - _FOOTER.size
    if at < 8 or mm[size - 8 :] != MAGIC:
        return None
    op, length, start, _, crc = _FOOTER.unpack_from(mm, at)
    if op != OP_FOOTER or length != _FOOTER.size - 9 or start > at or 0 < start < 8:
        return None
    return at, start, crc


def _data_end(mm: mmap.mmap | bytes) -> tuple[int, int] | None:
    """(offset, crc) of the DataEnd record when it sits where the footer says it must."""
    foot = _footer(mm)
    if foot is None:
        return None
    at = (foot[1] or foot[0]) - _DATA_END_LEN
    if at < 8 or _REC.unpack_from(mm, at) != (OP_DATA_END, 4):
        return None
    return at, int(_U32.unpack_from(mm, at + 9)[0])


def _read_summary(mm: mmap.mmap | bytes) -> _Summary | None:
    """The summary's channels, chunk indexes and message counts; None when the file has no
    summary, or it fails its CRC or does not parse (the file is then scanned whole)."""
    foot = _footer(mm)
    if foot is None or foot[1] == 0:
        return None
    at, start, crc = foot
    _advise(mm, mmap.MADV_WILLNEED, start, len(mm) - start)
    schemas: dict[int, McapSchema] = {}
    raw: list[tuple[int, int, str, str, dict[str, str]]] = []
    chunks: list[_IndexedChunk] = []
    counts: dict[int, int] | None = None
    with memoryview(mm) as whole, whole[start:at] as summary:
        if crc != 0:
            with whole[start : len(mm) - 12] as covered:
                if zlib.crc32(covered) != crc:
                    return None
        p, n = 0, len(summary)
        try:
            while p < n:
                op, length = _REC.unpack_from(summary, p)
                end = p + 9 + length
                if end > n:
                    return None
                with summary[p + 9 : end] as body:
                    if op == OP_SCHEMA:
                        schema = _parse_schema(body)
                        schemas.setdefault(schema.id, schema)
                    elif op == OP_CHANNEL:
                        raw.append(_parse_channel(body))
                    elif op == OP_CHUNK_INDEX:
                        chunks.append(_parse_chunk_index(body))
                    elif op == OP_STATISTICS:
                        counts = _parse_channel_counts(body)
                p = end
        except _CATCH:
            return None
    channels: dict[int, McapChannel] = {}
    for cid, sid, topic, enc, meta in raw:
        if cid not in channels and (sid == 0 or sid in schemas):
            channels[cid] = McapChannel(cid, topic, enc, meta, schemas.get(sid))
    chunks.sort(key=lambda c: c.start)
    return _Summary(channels, chunks, counts, crc != 0)
