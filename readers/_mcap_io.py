"""Package-internal MCAP engine: one streaming pass over the records, with salvage.

The file is memory-mapped and its records are walked once, in file order. Chunks are
decompressed (zstd, lz4 or none) and their CRC checked; the messages inside are sliced out
with ``struct`` and handed, per MCAP channel and in batches, to a decode callable that a
:data:`DecoderFactory` returned for that channel (STYLE.md §7: the factory is asked once
per channel id, the answer is cached; ``None`` means "not needed": those messages are only
counted, never sliced or decoded).

Damage (DESIGN §7): a chunk whose CRC fails, that does not decompress, or whose records do
not parse is skipped and the rest of the file read; a record that runs past the end of the
file is a truncation; when the record framing is lost mid-file the scan resynchronises on
the next chunk header it can verify. Each loss becomes a ``QualityIssue(kind="corruption",
severity="major")`` with the bytes lost, the time range around it and, when the file's
message indexes or statistics say so, the messages lost. The summary section is never
needed (a file without one is simply streamed); it is used to resolve channels whose
definition sat in a lost chunk, to count losses, and to step over unneeded chunks.

Catching is narrow: the exceptions a damaged byte can raise here (``struct.error``,
``ValueError``, ``IndexError``, ``zstandard.ZstdError``, lz4's ``RuntimeError``,
``OverflowError``, ``MemoryError`` on a garbage size) are caught per record or chunk.
Nothing in a log executes: no eval, no pickle.

Chunks of unneeded topics are not read. When the file ends in a footer whose summary
parses (and passes its CRC when it has one), the summary's channels are shown to the
decoder factories before the scan (and registered then, in channel id order), and a chunk
whose ChunkIndex names only channels without a decoder is stepped over: not read, not
decompressed, not CRC-checked; its messages are counted from the lengths of its
MessageIndex records, which the ChunkIndex gives, so ``undecoded`` stays exact. With a
summary CRC the index is trusted, and the MessageIndex records of every chunk (16 bytes a
message, needed only to count a lost chunk's messages) are stepped over too; without one,
each skipped chunk's record header is checked first and the message indexes are walked.
The kernel is told not to read ahead (``MADV_RANDOM``, and ``MADV_WILLNEED`` on what is
read, 16 MiB ahead of the scan), else its readahead would pull the skipped chunks in
anyway. A file without a valid summary is scanned whole, as before.

Input hash: when no chunk is skipped, the sha256 of the whole file and the data-section
CRC are computed by background threads that overlap the scan (hashlib and zlib release
the GIL) on files of BACKGROUND_HASH_MIN bytes or more. When chunks are skipped the file is
not read whole, so there is no whole-file sha256 (``McapContent.sha256`` is empty) and no
data-section CRC (the chunk CRCs of every chunk read are still checked); instead
``McapContent.fingerprint`` is ``"sha256:<hex>"`` of the file size in decimal and a
newline, then every byte the scan reads, in file order: the file minus the skipped chunks
and the message indexes stepped over (so the header, every chunk read, every other record
of the data section, the summary and the footer). :func:`file_fingerprint` computes the
same value without decoding anything.

Modules: this one scans (records, chunks, damage, resync, decode dispatch in batches);
:mod:`readers._mcap_plan` decides which chunks are not read; :mod:`readers._mcap_content`
joins the decoded batches into columns and reports the losses (``McapContent``);
:mod:`readers._mcap_format` parses records, :mod:`readers._mcap_hash` hashes the input.

Cost of the integrity checks (STYLE.md §9): the chunk CRC (zlib.crc32 of the
decompressed records) and the data-section CRC (one crc32 over the data section) are a few
per cent of the read time on JSON logs; they are always on for the chunks that are read.
"""

from __future__ import annotations

import hashlib
import mmap
import os
import zlib
from pathlib import Path

import numpy as np
import zstandard

from erl_audit.errors import InputError
from erl_audit.model import MAX_PLAUSIBLE_NS
from readers._mcap_content import McapContent, _assemble, _concat, _Loss
from readers._mcap_format import (
    _CATCH,
    _CHUNK_HEAD,
    _KNOWN_OPS,
    _MSG,
    _MSG_FULL,
    _REC,
    _STATS,
    _U32,
    _U64,
    MAGIC,
    OP_ATTACHMENT,
    OP_CHANNEL,
    OP_CHUNK,
    OP_DATA_END,
    OP_FOOTER,
    OP_HEADER,
    OP_MESSAGE,
    OP_MESSAGE_INDEX,
    OP_METADATA,
    OP_SCHEMA,
    OP_STATISTICS,
    ChunkLimit,
    _advise,
    _Damage,
    _data_end,
    _Framing,
    _IndexedChunk,
    _parse_channel,
    _parse_schema,
    _read_map,
    _read_str,
    _read_summary,
    _Summary,
    inflate,
)
from readers._mcap_hash import BACKGROUND_HASH_MIN, _fingerprint, _Hashes, _read_ranges, _sha256
from readers._mcap_plan import _make_plan
from readers.plugin import (
    DECODE_ERRORS,
    DECODER_FACTORIES,
    I64,
    SKIPPED_KEY,
    ChannelDecoder,
    Columns,
    DecoderFactory,
    McapChannel,
    McapSchema,
)

__all__ = ["CHUNK_LIMIT", "McapContent", "file_fingerprint", "read_mcap_content"]

#: The default cap on a chunk's declared uncompressed size (see ChunkLimit).
CHUNK_LIMIT = ChunkLimit()
_INT64_MAX = int(np.iinfo(np.int64).max)

#: How far ahead of the scan the kernel is asked to read when chunks are skipped.
_PREFETCH = 16 << 20
#: A JSON attachment larger than this is not a route and is not read.
_ATTACHMENT_MAX = 16 << 20


class _Scan:
    """State of one pass over a memory-mapped MCAP file."""

    def __init__(
        self,
        mm: mmap.mmap | bytes,
        factories: list[DecoderFactory],
        limit: ChunkLimit = CHUNK_LIMIT,
    ) -> None:
        self.mm = mm
        self.size = len(mm)
        self.max_chunk = limit.bytes_for(self.size)
        self.factories = factories
        self.schemas: dict[int, McapSchema] = {}
        self.channels: dict[int, McapChannel] = {}
        self.decoders: dict[int, ChannelDecoder] = {}
        self.pend: dict[int, tuple[list[bytes], list[int]]] = {}
        self.parts: dict[int, list[Columns]] = {}
        self.skipped: dict[int, int] = {}  # channel id -> messages counted, not decoded
        self.orphans: dict[int, tuple[list[bytes], list[int]]] = {}
        self.undecodable: dict[int, int] = {}  # messages a decoder rejected
        # channel id -> (what was redefined, messages after it, not decoded)
        self.redefined: dict[int, tuple[str, int]] = {}
        self.msg_count: dict[int, int] = {}  # messages handed to a decoder, per channel id
        self.metadata: dict[str, dict[str, str]] = {}
        self.attachments: dict[str, bytes] = {}  # small JSON attachments, by name
        self.losses: list[_Loss] = []
        self.stats_count: int | None = None
        self.profile = ""
        self.library = ""
        self.footer = False
        self.data_end = False
        self.last_good_t: int | None = None
        self.chunks_ok = 0
        self._open_loss: _Loss | None = None  # a skipped chunk awaiting its message indexes
        self._loss_waiting_t_end: list[_Loss] = []
        self._zstd = zstandard.ZstdDecompressor()
        # factory answers given before the scan (for the summary's channels)
        self._answers: dict[int, tuple[McapChannel, ChannelDecoder | None]] = {}
        self.unneeded: dict[int, _IndexedChunk] = {}  # chunks not read, by offset
        self.resume: dict[int, int] = {}  # see _Plan
        self.ends: dict[int, int] = {}
        self.unread_ranges: list[tuple[int, int]] = []
        self.summary_channels: dict[int, McapChannel] = {}  # set when chunks are not read
        self.unread: dict[int, int] = {}  # channel id -> messages in chunks not read
        self.chunks_unread = 0
        self.hashes: _Hashes | None = None
        self._ranges: list[tuple[int, int]] = []  # what is read, for MADV_WILLNEED
        self._adv_i = 0
        self._adv_pos = 0

    # ------------------------------------------------------------------ the plan
    def _ask(self, ch: McapChannel) -> ChannelDecoder | None:
        """The factories' answer for ``ch`` (asked once per channel id)."""
        known = self._answers.get(ch.id)
        if known is not None and known[0] == ch:
            return known[1]
        decoder = None
        for factory in self.factories:
            decoder = factory(ch)
            if decoder is not None:
                break
        self._answers[ch.id] = (ch, decoder)
        return decoder

    def plan(self, summary: _Summary) -> None:
        """Ask the factories about the summary's channels; choose the chunks not to read."""
        plan = _make_plan(self.mm, summary, lambda ch: self._ask(ch) is not None)
        if plan is None:
            return
        self.unneeded, self.resume, self.ends = plan.unneeded, plan.resume, plan.ends
        self.unread_ranges = plan.unread
        self.summary_channels = summary.channels
        # a definition may sit in a chunk that is not read: the summary's copies stand in,
        # all of them now (channel id order), so the order does not depend on the skips
        for ch in summary.channels.values():
            self._register(ch)
        self._ranges = _read_ranges(self.size, plan.unread)
        self._prefetch(0)

    def _prefetch(self, pos: int) -> None:
        """Ask the kernel for what the scan reads in the next _PREFETCH bytes after ``pos``."""
        target = min(pos + _PREFETCH, self.size)
        ranges = self._ranges
        while self._adv_i < len(ranges):
            a, b = ranges[self._adv_i]
            a = max(a, self._adv_pos)
            if a >= target:
                break
            stop = min(b, target)
            if stop > a:
                _advise(self.mm, mmap.MADV_WILLNEED, a, stop - a)
            self._adv_pos = stop
            if stop < b:
                break
            self._adv_i += 1

    def _step_over(self, c: _IndexedChunk) -> None:
        """A chunk of unneeded channels: count its messages, do not read it."""
        for cid, n in (c.counts or {}).items():
            self.unread[cid] = self.unread.get(cid, 0) + n
        self.chunks_unread += 1
        if -MAX_PLAUSIBLE_NS <= c.t_start <= c.t_end <= MAX_PLAUSIBLE_NS:
            self._good_time(c.t_start, c.t_end)

    # ------------------------------------------------------------------ channels
    def _schema(self, body: bytes | memoryview) -> None:
        schema = _parse_schema(body)
        if schema.id not in self.schemas:
            self.schemas[schema.id] = schema

    def _channel(self, body: bytes | memoryview) -> None:
        cid, sid, topic, enc, meta = _parse_channel(body)
        known = self.channels.get(cid)
        if known is not None:
            old_sid = known.schema.id if known.schema is not None else 0
            if (old_sid, known.topic) != (sid, topic) and cid not in self.redefined:
                self._redefine(known, sid, topic)
            return
        if sid != 0 and sid not in self.schemas:
            return  # its schema is not known (yet): a later copy (summary) may resolve it
        self._register(McapChannel(cid, topic, enc, meta, self.schemas.get(sid)))

    def _redefine(self, known: McapChannel, sid: int, topic: str) -> None:
        """Channel id ``known.id`` defined again with another schema or topic: the messages
        already read keep the first definition; later ones cannot be told apart, so they are
        counted (``redefined``) and not decoded."""
        cid = known.id
        if cid in self.pend:
            self._flush(cid)
            self.pend.pop(cid)
        new = self.schemas.get(sid)
        self.redefined[cid] = (
            f"channel id {cid} ({known.topic!r}, schema "
            f"{known.schema.name if known.schema else 'none'!r}) is defined again as {topic!r} "
            f"with schema {new.name if new else sid!r}",
            0,
        )
        self.skipped.pop(cid, None)

    def _register(self, ch: McapChannel) -> None:
        cid = ch.id
        self.channels[cid] = ch
        decoder = self._ask(ch)
        waiting = self.orphans.pop(cid, None)
        if decoder is None:
            self.skipped[cid] = len(waiting[1]) if waiting else 0
            return
        self.decoders[cid] = decoder
        if not decoder.payloads:
            waiting = (_Discard(), waiting[1]) if waiting else None
        self.pend[cid] = waiting if waiting else self._new_pend(cid)
        self.parts[cid] = []

    def _other_message(self, cid: int, data: bytes | memoryview, a: int, b: int, t: int) -> None:
        if cid in self.redefined:
            what, k = self.redefined[cid]
            self.redefined[cid] = (what, k + 1)
            return
        if cid in self.skipped:
            self.skipped[cid] += 1
            return
        orphan = self.orphans.get(cid)
        if orphan is None:
            orphan = self.orphans[cid] = ([], [])
        orphan[0].append(bytes(data[a:b]))
        orphan[1].append(t)

    # ------------------------------------------------------------------ messages
    def _scan_records(self, data: bytes) -> None:
        """Walk the records of a decompressed chunk (or an unchunked data section)."""
        n = len(data)
        off = 0
        full = _MSG_FULL.unpack_from
        rec = _REC.unpack_from
        pend_get = self.pend.get
        while off < n:
            if off + 23 <= n:
                op, ln, cid, lt = full(data, off)
            else:
                op, ln = rec(data, off)
                cid = lt = 0
            nxt = off + 9 + ln
            if nxt > n:
                raise _Damage("a record runs past the end of its chunk")
            if op == OP_MESSAGE:
                p = pend_get(cid)
                if p is not None:
                    p[0].append(data[off + 31 : nxt])
                    p[1].append(lt)
                else:
                    self._other_message(cid, data, off + 31, nxt, lt)
            elif op == OP_CHANNEL:
                self._channel(data[off + 9 : nxt])
            elif op == OP_SCHEMA:
                self._schema(data[off + 9 : nxt])
            elif op < 0x80:  # zeros, or a record that has no place in a chunk
                raise _Damage(
                    f"a chunk holds a record of opcode {op:#04x}, which a chunk cannot hold"
                )
            off = nxt

    def _new_pend(self, cid: int) -> tuple[list[bytes], list[int]]:
        dec = self.decoders.get(cid)
        return (_Discard() if dec is not None and not dec.payloads else [], [])

    def _flush(self, cid: int) -> None:
        payloads, times = self.pend[cid]
        if not times:
            return
        self.pend[cid] = self._new_pend(cid)
        decoder = self.decoders[cid]
        self.msg_count[cid] = self.msg_count.get(cid, 0) + len(times)
        t = np.array(
            [min(x, _INT64_MAX) for x in times] if max(times) > _INT64_MAX else times,
            dtype=np.int64,
        )
        cols: Columns | None
        try:
            cols = decoder.decode(payloads, t)
        except DECODE_ERRORS:
            cols = self._decode_each(cid, decoder, payloads, t)
        if cols is not None and SKIPPED_KEY in cols:
            self.undecodable[cid] = self.undecodable.get(cid, 0) + int(cols.pop(SKIPPED_KEY)[0])
        if cols is not None and len(cols.get("t_ns", ())):
            self.parts[cid].append(cols)

    def _decode_each(
        self, cid: int, decoder: ChannelDecoder, payloads: list[bytes], t: I64
    ) -> Columns | None:
        good: list[Columns] = []
        bad = 0
        for i, payload in enumerate(payloads):
            try:
                one = decoder.decode([payload], t[i : i + 1])
            except DECODE_ERRORS:
                bad += 1
                continue
            if SKIPPED_KEY in one:
                bad += int(one.pop(SKIPPED_KEY)[0])
            good.append(one)
        self.undecodable[cid] = self.undecodable.get(cid, 0) + bad
        return _concat(decoder.channel, good) if good else None

    def _flush_full(self) -> None:
        for cid, (_, times) in self.pend.items():
            if len(times) >= self.decoders[cid].batch:
                self._flush(cid)

    # ------------------------------------------------------------------ chunks
    def _chunk(self, body: memoryview, off: int, rec_len: int) -> None:
        try:
            start, end, usize, crc = _CHUNK_HEAD.unpack_from(body, 0)
            comp, p = _read_str(body, 28)
            (rlen,) = _U64.unpack_from(body, p)
        except _CATCH as err:
            raise _Framing(f"the chunk header is corrupt ({type(err).__name__})") from None
        if rec_len != p + 8 + rlen:
            raise _Framing("the chunk's length fields disagree")
        plausible = start <= end <= MAX_PLAUSIBLE_NS
        recs = body[p + 8 :]
        try:
            if usize > self.max_chunk:
                raise _Damage(
                    f"the chunk declares {usize} uncompressed bytes, more than the "
                    f"{self.max_chunk} allowed for a file of {self.size} bytes"
                )
            data = inflate(comp, recs, usize, self._zstd)
            if crc != 0 and zlib.crc32(data) != crc:
                raise _Damage("the chunk failed its CRC check")
            self._scan_records(data)
        except _CATCH as err:
            reason = (
                str(err)
                if isinstance(err, _Damage)
                else f"the chunk is corrupt ({type(err).__name__})"
            )
            loss = _Loss(
                "chunk",
                off,
                9 + rec_len,
                reason,
                t_start=start if plausible else None,
                t_end=end if plausible else None,
            )
            self._add_loss(loss)
            self._open_loss = loss
            return
        finally:
            recs.release()
        self.chunks_ok += 1
        if plausible:
            self._good_time(start, end)
        self._flush_full()

    def _good_time(self, start: int, end: int) -> None:
        """Intact data spanning [start, end] was read: it bounds the losses before it."""
        for loss in self._loss_waiting_t_end:
            if loss.t_end is None:
                loss.t_end = start
        self._loss_waiting_t_end.clear()
        self.last_good_t = end if self.last_good_t is None else max(self.last_good_t, end)

    def _add_loss(self, loss: _Loss) -> None:
        """Record a loss; without a (plausible) time range of its own, it spans from the last
        intact data before it to the first intact data after it (None: the end of the log)."""
        if loss.t_start is None:
            loss.t_start = self.last_good_t
        if loss.t_end is None and loss.kind in ("chunk", "unreadable"):
            self._loss_waiting_t_end.append(loss)
        self.losses.append(loss)

    # ------------------------------------------------------------------ top level
    def _resync(self, start: int) -> int | None:
        """The offset of the next verifiable chunk record at or after ``start``, if any."""
        best: int | None = None
        mm = self.mm
        for pat in (b"\x04\x00\x00\x00zstd", b"\x03\x00\x00\x00lz4"):
            clen = len(pat) - 4
            pos = mm.find(pat, start + 37)
            while pos != -1 and (best is None or pos - 37 < best):
                q = pos - 37
                if mm[q] == OP_CHUNK:
                    (length,) = _U64.unpack_from(mm, q + 1)
                    rpos = pos + len(pat)
                    if q + 9 + length <= self.size and rpos + 8 <= self.size:
                        (rlen,) = _U64.unpack_from(mm, rpos)
                        if length == 32 + clen + 8 + rlen:
                            best = q
                            break
                pos = mm.find(pat, pos + 1)
        return best

    def run(self) -> None:
        mm = self.mm
        size = self.size
        if size < 8 or mm[:8] != MAGIC:
            raise _NotMcap
        view = memoryview(mm)
        off = 8
        try:
            while off < size:
                if self._ranges:
                    if off + _PREFETCH // 2 >= self._adv_pos:
                        self._prefetch(off)
                    hop = self.unneeded.get(off)
                    if hop is not None:
                        self._open_loss = None
                        self._step_over(hop)
                        off = self.resume[off]
                        continue
                if off + 9 > size:
                    self._add_loss(
                        _Loss("truncated", off, size - off, "the file ends inside a record")
                    )
                    break
                op, length = _REC.unpack_from(mm, off)
                end = off + 9 + length
                if end > size or (op not in _KNOWN_OPS and op < 0x80):
                    nxt = self._resync(off + 1)
                    if nxt is None:
                        why = (
                            "the file ends inside a record"
                            if end > size and op in _KNOWN_OPS
                            else "the record structure is corrupt up to the end of the file"
                        )
                        self._add_loss(_Loss("truncated", off, size - off, why))
                        break
                    self._add_loss(
                        _Loss(
                            "unreadable",
                            off,
                            nxt - off,
                            "the record structure is corrupt up to the next chunk",
                        )
                    )
                    off = nxt
                    continue
                if op != OP_MESSAGE_INDEX:
                    self._open_loss = None
                body = view[off + 9 : end]
                try:
                    self._record(op, body, off, length)
                except _Framing as err:
                    nxt = self._resync(off + 1)
                    if nxt is None:
                        self._add_loss(
                            _Loss(
                                "truncated", off, size - off, f"{err}, and no intact chunk follows"
                            )
                        )
                        break
                    self._add_loss(_Loss("chunk", off, nxt - off, str(err)))
                    self._open_loss = None
                    off = nxt
                    continue
                except _CATCH as err:
                    reason = str(err) if isinstance(err, _Damage) else type(err).__name__
                    self._add_loss(
                        _Loss(
                            "record",
                            off,
                            9 + length,
                            f"a record is corrupt ({reason})",
                            severity="minor",
                        )
                    )
                finally:
                    body.release()
                if op == OP_FOOTER:
                    self.footer = True
                    break
                if op == OP_CHUNK and self._open_loss is None and self.ends.get(off) == end:
                    end = self.resume.get(off, end)  # a chunk read intact: skip its indexes
                off = end
        finally:
            view.release()
        if not self.footer and not any(x.kind == "truncated" for x in self.losses):
            if self.data_end:
                self.losses.append(
                    _Loss(
                        "no_footer",
                        size,
                        0,
                        "the file ends after its data section without a summary or footer",
                        severity="minor",
                    )
                )
            else:
                self._add_loss(
                    _Loss(
                        "no_footer",
                        size,
                        0,
                        "the file ends without a data-end record or footer "
                        "(the recording may have been cut)",
                    )
                )
        for cid in list(self.pend):
            self._flush(cid)

    def _crc_upto(self, off: int) -> int:
        """CRC32 of the file's first ``off`` bytes, without copying them."""
        done = None if self.hashes is None else self.hashes.crc(off)
        if done is not None:
            return done
        with memoryview(self.mm) as whole, whole[:off] as head:
            return zlib.crc32(head)

    def _record(self, op: int, body: memoryview, off: int, length: int) -> None:
        if op == OP_CHUNK:
            self._chunk(body, off, length)
        elif op == OP_MESSAGE_INDEX:
            if self._open_loss is not None:
                (n,) = _U32.unpack_from(body, 2)
                loss = self._open_loss
                loss.messages = (loss.messages or 0) + n // 16
        elif op == OP_MESSAGE:
            cid, lt = _MSG.unpack_from(body, 0)
            data = bytes(body)
            pending = self.pend.get(cid)
            if pending is not None:
                pending[0].append(data[22:])
                pending[1].append(lt)
            else:
                self._other_message(cid, data, 22, len(data), lt)
            if lt <= MAX_PLAUSIBLE_NS:  # a stray stamp never bounds a loss
                self._good_time(lt, lt)
        elif op == OP_SCHEMA:
            self._schema(body)
        elif op == OP_CHANNEL:
            self._channel(body)
        elif op == OP_ATTACHMENT:
            self._attachment(body)
        elif op == OP_METADATA:
            name, pos = _read_str(body, 0)
            meta, _ = _read_map(body, pos)
            self.metadata[name] = meta
        elif op == OP_HEADER:
            self.profile, pos = _read_str(body, 0)
            self.library, _ = _read_str(body, pos)
        elif op == OP_STATISTICS:
            fields = _STATS.unpack_from(body, 0)
            self.stats_count = int(fields[0])
        elif op == OP_DATA_END:
            self.data_end = True
            (crc,) = _U32.unpack_from(body, 0)
            if crc != 0 and not self.losses and not self.unneeded and self._crc_upto(off) != crc:
                self.losses.append(
                    _Loss(
                        "data_crc",
                        off,
                        0,
                        "the data section failed its CRC check although every chunk passed its own "
                        "(damage outside the message data, e.g. in an index)",
                        severity="minor",
                    )
                )

    def _attachment(self, body: memoryview) -> None:
        """Keep a small JSON attachment (a GeoJSON route, say); others are not read."""
        try:
            name, pos = _read_str(body, 16)  # after log_time and create_time
            media, pos = _read_str(body, pos)
            (n,) = _U64.unpack_from(body, pos)
        except _CATCH:
            return
        low = (name.lower(), media.lower())
        if n > _ATTACHMENT_MAX or not (low[0].endswith((".geojson", ".json")) or "json" in low[1]):
            return
        self.attachments[name] = bytes(body[pos + 8 : pos + 8 + n])


class _Discard(list[bytes]):
    """The payload list of a times-only decoder: appending keeps nothing."""

    def append(self, item: bytes) -> None:
        return None


class _NotMcap(Exception):
    pass


def read_mcap_content(
    path: Path,
    factories: list[DecoderFactory] | None = None,
    *,
    aux: bool = False,
    chunk_limit: ChunkLimit = CHUNK_LIMIT,
) -> McapContent:
    """One pass over ``path``; raises InputError when nothing in it can be used.

    A chunk declaring more uncompressed bytes than ``chunk_limit`` allows for the file's
    size is damaged (skipped and reported, like a chunk failing its CRC); every chunk is
    decompressed with its declared size as a hard cap.

    Decoders may feed auxiliary channels whose name starts with ``_`` (an IMU, say) that a
    reader merges into the data model's channels itself; they are returned only when
    ``aux`` is true (otherwise they are dropped, as a DriveLog would reject them).
    """
    name = str(path)
    try:
        size = path.stat().st_size
    except OSError as err:
        raise InputError(f"MCAP file {name!r} cannot be opened ({err.strerror}).") from None
    if size == 0:
        raise InputError(f"MCAP file {name!r} is empty (0 bytes).")
    fingerprint = ""
    try:
        with path.open("rb") as fh, mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as mm:
            # no readahead until it is known what will be read (a summary at the end of a
            # file of unneeded chunks would otherwise pull megabytes around it)
            _advise(mm, mmap.MADV_RANDOM)
            scan = _Scan(
                mm, list(DECODER_FACTORIES if factories is None else factories), chunk_limit
            )
            summary = _read_summary(mm) if mm[:8] == MAGIC else None
            if summary is not None:
                scan.plan(summary)
            if not scan.unneeded:
                _advise(mm, mmap.MADV_NORMAL)
                if size >= BACKGROUND_HASH_MIN and mm[:8] == MAGIC:
                    end = _data_end(mm)
                    scan.hashes = _Hashes(mm, None if end is None or end[1] == 0 else end[0])
            try:
                scan.run()
                if scan.unneeded:
                    sha, fingerprint = "", _fingerprint(mm, scan.unread_ranges)
                else:
                    sha = _sha256(mm) if scan.hashes is None else scan.hashes.sha()
            except _NotMcap:
                raise InputError(
                    f"File {name!r} is not an MCAP file (it does not start with the MCAP magic bytes)."
                ) from None
            finally:
                if scan.hashes is not None:
                    scan.hashes.close()
    except OSError as err:
        raise InputError(f"MCAP file {name!r} cannot be read ({err.strerror}).") from None
    return _assemble(scan, name, sha, aux, fingerprint)


def file_fingerprint(
    path: str | os.PathLike[str],
    factories: list[DecoderFactory] | None = None,
    *,
    mapping: object | None = None,
) -> str:
    """What a read of the MCAP file ``path`` records as its input hash, computed without
    decoding anything: the fingerprint (``"sha256:<hex>"``, see the module docstring) when
    chunks of unneeded topics would not be read, else the sha256 (hex) of the whole file.

    ``factories`` default to those of ``readers.open_log`` with ``mapping`` (a mapping file
    or LogMapping; None: the registered factories, every reader plugin loaded). Reads only
    what such a read reads. Any other file (not an MCAP file, no valid summary) gets the
    sha256 of its bytes. Raises InputError when it cannot be read.
    """
    if factories is None:
        import readers
        from readers.mapping import checked_mapping, mapping_factories

        readers._load_plugins()
        factories = mapping_factories(checked_mapping(mapping))
    p = Path(path)
    if factories is None:
        import readers

        readers._load_plugins()
        factories = list(DECODER_FACTORIES)
    try:
        if p.stat().st_size == 0:
            return hashlib.sha256(b"").hexdigest()
        with p.open("rb") as fh, mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as mm:
            _advise(mm, mmap.MADV_RANDOM)
            summary = _read_summary(mm) if mm[:8] == MAGIC else None
            if summary is not None:
                scan = _Scan(mm, list(factories))
                plan = _make_plan(mm, summary, lambda ch: scan._ask(ch) is not None)
                if plan is not None:
                    for a, b in _read_ranges(len(mm), plan.unread):
                        _advise(mm, mmap.MADV_WILLNEED, a, b - a)
                    return _fingerprint(mm, plan.unread)
            _advise(mm, mmap.MADV_SEQUENTIAL)
            return _sha256(mm)
    except OSError as err:
        raise InputError(f"File {str(p)!r} cannot be read ({err.strerror}).") from None
