"""A corruption corpus made from a good native MCAP: salvage, counts, no tracebacks.

Expected counts come from the mcap library reading the *good* file: its chunk index gives
where each chunk lies, and breaking each chunk up gives how many messages (per topic) it
holds. Everything in a chunk that lies wholly before the damage must be recovered.
"""

from __future__ import annotations

import struct
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer

from erl_audit.errors import InputError
from erl_audit.model import DriveLog, QualityIssue
from readers.native_mcap import read_mcap
from tests.readers.conftest import NO_SUMMARY


@dataclass(frozen=True)
class ChunkInfo:
    start: int
    length: int
    t_start: int
    t_end: int
    per_topic: Counter[str]

    @property
    def end(self) -> int:
        return self.start + self.length

    @property
    def n(self) -> int:
        return sum(self.per_topic.values())


def chunk_map(path: Path) -> list[ChunkInfo]:
    with path.open("rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None
    topic = {cid: ch.topic for cid, ch in summary.channels.items()}
    with path.open("rb") as fh:
        chunks = [r for r in StreamReader(fh, emit_chunks=True).records if isinstance(r, Chunk)]
    out = []
    for index, chunk in zip(
        sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset), chunks, strict=True
    ):
        counts = Counter(
            topic[r.channel_id] for r in breakup_chunk(chunk) if isinstance(r, Message)
        )
        out.append(
            ChunkInfo(
                index.chunk_start_offset,
                index.chunk_length,
                index.message_start_time,
                index.message_end_time,
                counts,
            )
        )
    return out


def total(chunks: list[ChunkInfo], keep: object = lambda c: True) -> Counter[str]:
    out: Counter[str] = Counter()
    for c in chunks:
        if keep(c):  # type: ignore[operator]
            out.update(c.per_topic)
    return out


def corruption(log: DriveLog) -> list[QualityIssue]:
    return [q for q in log.quality if q.kind == "corruption"]


def assert_rows(log: DriveLog, expected: Counter[str]) -> None:
    """Row counts per channel equal the messages expected per topic (SPaT: per broadcast)."""
    for channel, topic in log.meta.channel_map.items():
        if channel == "spat":
            assert len(np.unique(log["spat"].t_ns)) == expected[topic]
        else:
            assert len(log[channel]) == expected[topic], channel


def damaged(tmp_path: Path, good: Path, name: str, edit: object) -> Path:
    data = bytearray(good.read_bytes())
    data = edit(data)  # type: ignore[operator]
    out = tmp_path / name
    out.write_bytes(bytes(data))
    return out


@pytest.mark.parametrize("fraction", [0.1, 0.5, 0.9])
def test_truncated_file_is_read_up_to_the_cut(
    tmp_path: Path, good_mcap: Path, fraction: float
) -> None:
    chunks = chunk_map(good_mcap)
    cut = int(good_mcap.stat().st_size * fraction)
    path = damaged(tmp_path, good_mcap, "cut.mcap", lambda d: d[:cut])
    expected = total(chunks, lambda c: c.end <= cut)
    assert sum(expected.values()) > 0
    log = read_mcap(path)
    salvage = log.meta.extra["salvage"]
    assert salvage["messages_recovered"] == sum(expected.values())  # type: ignore[index]
    assert salvage["truncated"] is True  # type: ignore[index]
    assert_rows(log, expected)
    (issue,) = corruption(log)
    assert issue.severity == "major"
    assert issue.t_end_ns is None  # the loss runs to the end of the log
    last_good = max(c.t_end for c in chunks if c.end <= cut)
    assert issue.t_start_ns == last_good
    assert sum(expected.values()) > 1
    assert f"{sum(expected.values())} messages recovered" in issue.detail


def test_flipped_bytes_inside_a_chunk_skip_that_chunk_only(tmp_path: Path, good_mcap: Path) -> None:
    chunks = chunk_map(good_mcap)
    bad = chunks[len(chunks) // 2]

    def flip(d: bytearray) -> bytearray:
        mid = bad.start + bad.length // 2
        for i in range(mid, mid + 16):
            d[i] ^= 0xA5
        return d

    log = read_mcap(damaged(tmp_path, good_mcap, "flipped.mcap", flip))
    expected = total(chunks, lambda c: c is not bad)
    assert_rows(log, expected)
    salvage = log.meta.extra["salvage"]
    assert salvage["chunks_skipped"] == 1  # type: ignore[index]
    assert salvage["messages_lost"] == bad.n  # type: ignore[index]
    assert salvage["bytes_unreadable"] == bad.length  # type: ignore[index]
    (issue,) = corruption(log)
    assert (issue.severity, issue.count) == ("major", bad.n)
    assert (issue.t_start_ns, issue.t_end_ns) == (bad.t_start, bad.t_end)


def test_crc_mismatch_skips_the_chunk(tmp_path: Path, good_mcap: Path) -> None:
    chunks = chunk_map(good_mcap)
    bad = chunks[3]

    def wrong_crc(d: bytearray) -> bytearray:
        at = bad.start + 9 + 24  # opcode, length, start, end, uncompressed size
        (crc,) = struct.unpack_from("<I", d, at)
        struct.pack_into("<I", d, at, crc ^ 1)
        return d

    log = read_mcap(damaged(tmp_path, good_mcap, "crc.mcap", wrong_crc))
    assert_rows(log, total(chunks, lambda c: c is not bad))
    (issue,) = corruption(log)
    assert "CRC" in issue.detail and issue.count == bad.n


def test_broken_chunk_length_resynchronises_on_the_next_chunk(
    tmp_path: Path, good_mcap: Path
) -> None:
    chunks = chunk_map(good_mcap)
    bad = chunks[2]

    def wrong_length(d: bytearray) -> bytearray:
        (length,) = struct.unpack_from("<Q", d, bad.start + 1)
        struct.pack_into("<Q", d, bad.start + 1, length + 777)
        return d

    log = read_mcap(damaged(tmp_path, good_mcap, "len.mcap", wrong_length))
    assert_rows(log, total(chunks, lambda c: c is not bad))
    salvage = log.meta.extra["salvage"]
    assert salvage["messages_lost"] == bad.n  # type: ignore[index]  # from the statistics
    (issue,) = corruption(log)
    # the broken header gives no time range: the loss spans the intact data around it
    assert (issue.t_start_ns, issue.t_end_ns) == (chunks[1].t_end, chunks[3].t_start)


def test_missing_summary_loses_nothing(tmp_path: Path, good_mcap: Path) -> None:
    chunks = chunk_map(good_mcap)
    size = good_mcap.stat().st_size
    data = good_mcap.read_bytes()
    summary_start = struct.unpack_from("<Q", data, size - 8 - 29 + 9)[
        0
    ]  # footer (29 bytes) before magic
    assert 0 < summary_start < size
    log = read_mcap(damaged(tmp_path, good_mcap, "nosummary.mcap", lambda d: d[:summary_start]))
    assert_rows(log, total(chunks))
    (issue,) = corruption(log)
    assert issue.severity == "minor" and "no message lost" in issue.detail


def rewrite(good: Path, out: Path, **options: Any) -> Path:
    """The same messages written by the mcap library's own Writer with other options."""
    with good.open("rb") as src, out.open("wb") as dst:
        reader = make_reader(src)
        writer = Writer(dst, **options)
        writer.start()
        for m in reader.iter_metadata():
            writer.add_metadata(m.name, m.metadata)
        ids: dict[int, int] = {}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if channel.id not in ids:
                assert schema is not None
                sid = writer.register_schema(schema.name, schema.encoding, schema.data)
                ids[channel.id] = writer.register_channel(
                    channel.topic, channel.message_encoding, sid
                )
            writer.add_message(
                ids[channel.id], message.log_time, message.data, message.publish_time
            )
        writer.finish()  # type: ignore[no-untyped-call]
    return out


def test_valid_file_without_summary_is_streamed_silently(tmp_path: Path, good_mcap: Path) -> None:
    plain = rewrite(
        good_mcap,
        tmp_path / "plain.mcap",
        **NO_SUMMARY,
        chunk_size=8192,
    )
    log = read_mcap(plain)
    ref = read_mcap(good_mcap)
    assert log.quality == ()
    assert log.message_count == ref.message_count
    assert log.meta.log_id == "drive-001"


@pytest.mark.parametrize(
    "options",
    [
        {"compression": CompressionType.LZ4},
        {"compression": CompressionType.NONE, "chunk_size": 4096},
        {"use_chunking": False},
    ],
    ids=["lz4", "uncompressed", "unchunked"],
)
def test_other_layouts_read_the_same(
    tmp_path: Path, good_mcap: Path, options: dict[str, Any]
) -> None:
    log = read_mcap(rewrite(good_mcap, tmp_path / "other.mcap", **options))
    ref = read_mcap(good_mcap)
    assert log.quality == ()
    for name, table in ref.channels.items():
        for col, values in table.items():
            np.testing.assert_array_equal(log[name][col], values)


def test_truncated_unchunked_file_keeps_every_whole_message(
    tmp_path: Path, good_mcap: Path
) -> None:
    plain = rewrite(good_mcap, tmp_path / "plain.mcap", use_chunking=False)
    data = plain.read_bytes()
    cut = len(data) // 2
    (tmp_path / "cut.mcap").write_bytes(data[:cut])
    expected = 0  # messages whose record ends before the cut (walk the record framing)
    off = 8
    while off + 9 <= cut:
        opcode, length = struct.unpack_from("<BQ", data, off)
        off += 9 + length
        expected += opcode == 0x05 and off <= cut
    log = read_mcap(tmp_path / "cut.mcap")
    assert log.meta.extra["salvage"]["messages_recovered"] == expected  # type: ignore[index]
    assert expected > 1000


def test_unreadable_files_raise_input_error(tmp_path: Path, good_mcap: Path) -> None:
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    with pytest.raises(InputError, match=r"is empty \(0 bytes\)\."):
        read_mcap(empty)
    text = tmp_path / "text.mcap"
    text.write_text("this is not an mcap file\n", encoding="utf-8")
    with pytest.raises(InputError, match="is not an MCAP file"):
        read_mcap(text)
    garbage = tmp_path / "garbage.mcap"
    rng = np.random.default_rng(3)
    garbage.write_bytes(b"\x89MCAP0\r\n" + rng.integers(0, 256, 5000, dtype=np.uint8).tobytes())
    with pytest.raises(InputError, match="damaged beyond use: no message could be recovered"):
        read_mcap(garbage)
    head_only = damaged(tmp_path, good_mcap, "head.mcap", lambda d: d[:200])
    with pytest.raises(InputError, match="no message could be recovered"):
        read_mcap(head_only)


def test_random_byte_flips_never_raise_anything_but_input_error(
    tmp_path: Path, good_mcap: Path
) -> None:
    chunks = chunk_map(good_mcap)
    all_msgs = sum(total(chunks).values())
    rng = np.random.default_rng(11)
    size = good_mcap.stat().st_size
    positions = rng.integers(8, size, 40).tolist()
    outcomes: Counter[str] = Counter()
    for k, pos in enumerate(positions):
        path = damaged(tmp_path, good_mcap, f"flip{k}.mcap", lambda d, p=pos: _xor(d, p))
        try:
            log = read_mcap(path)
        except InputError:
            outcomes["input_error"] += 1
            continue
        recovered = log.meta.extra.get("salvage", {}).get("messages_recovered", all_msgs)  # type: ignore[attr-defined]
        before = sum(total(chunks, lambda c, p=pos: c.end <= p).values())
        assert recovered >= before, pos
        outcomes["read"] += 1
    assert outcomes["read"] >= 35  # a flip in the first chunk's channel records may cost all


def _xor(d: bytearray, pos: int) -> bytearray:
    d[pos] ^= 0xFF
    return d


def test_damage_outside_chunks_is_caught_by_the_data_section_crc(
    tmp_path: Path, good_mcap: Path
) -> None:
    chunks = chunk_map(good_mcap)
    after = chunks[4].end + 20  # inside the message index records that follow chunk 4
    log = read_mcap(damaged(tmp_path, good_mcap, "index.mcap", lambda d: _xor(d, after)))
    assert_rows(log, total(chunks))  # nothing lost
    (issue,) = corruption(log)
    assert issue.severity == "minor" and "data section failed its CRC" in issue.detail
