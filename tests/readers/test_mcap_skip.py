"""Chunks of unneeded topics are not read: the same DriveLog, exact counts, a fingerprint.

The files are written by the mcap library's own Writer: the messages of a native log plus
blocks of ``/lidar/points`` blobs (no decoder) that fill chunks of their own. The first
block also holds the definitions of the blob channel and of the odometry channel, so a
needed channel's definition sits in a chunk that is not read (its summary copy stands in).
Expected values are computed here from the mcap library's view of the file.
"""

from __future__ import annotations

import hashlib
import shutil
import threading
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, IndexType, Writer

from erl_audit.app import pipeline
from erl_audit.errors import InputError
from erl_audit.model import DriveLog
from readers import _mcap_hash, _mcap_io
from readers._mcap_io import file_fingerprint
from readers.mcap_reader import read_mcap_log
from readers.native_mcap import DEFAULT_TOPICS, native_factory, read_mcap
from readers.plugin import ChannelDecoder, McapChannel
from tests.readers.conftest import NO_SUMMARY

BLOB_TOPIC = "/lidar/points"
BLOCKS = 3
PER_BLOCK = 12  # 1,500-byte blobs, chunk_size 2,048: two blobs a chunk
FINGERPRINT_KEYS = ("input_fingerprint", "input_hash")


def write_with_blobs(good: Path, out: Path, **options: Any) -> Path:
    """``good``'s messages plus BLOCKS blocks of PER_BLOCK blobs in chunks of their own."""
    rng = np.random.default_rng(3)
    blobs = [rng.integers(0, 256, 1500, dtype=np.uint8).tobytes() for _ in range(4)]
    with good.open("rb") as src, out.open("wb") as dst:
        reader = make_reader(src)
        summary = reader.get_summary()
        assert summary is not None
        messages = list(reader.iter_messages())
        w = Writer(dst, chunk_size=2048, compression=CompressionType.ZSTD, **options)
        w.start(profile="", library="test")
        for meta in reader.iter_metadata():
            w.add_metadata(meta.name, dict(meta.metadata))
        ids: dict[int, int] = {}

        def register(cid: int) -> None:
            ch = summary.channels[cid]
            s = summary.schemas[ch.schema_id]
            sid = w.register_schema(s.name, s.encoding, s.data)
            ids[cid] = w.register_channel(ch.topic, ch.message_encoding, sid, dict(ch.metadata))

        blob_cid = w.register_channel(BLOB_TOPIC, "application/octet-stream", 0)
        odometry = next(
            c for c, ch in summary.channels.items() if ch.topic == DEFAULT_TOPICS["odometry"]
        )
        at = {0, len(messages) // 3, 2 * len(messages) // 3}
        n = 0
        for i, (_, ch, msg) in enumerate(messages):
            if i in at:
                w.flush()  # type: ignore[no-untyped-call]
                for _ in range(PER_BLOCK):
                    w.add_message(blob_cid, msg.log_time, blobs[n % 4], msg.log_time, n)
                    if n == 0:
                        register(odometry)  # defined inside the first block of blobs
                    n += 1
                w.flush()  # type: ignore[no-untyped-call]
            if ch.id not in ids:
                register(ch.id)
            w.add_message(ids[ch.id], msg.log_time, msg.data, msg.publish_time, msg.sequence)
        w.finish()  # type: ignore[no-untyped-call]
    return out


@pytest.fixture
def blob_mcap(tmp_path: Path, good_mcap: Path) -> Path:
    return write_with_blobs(good_mcap, tmp_path / "blobs.mcap")


def chunk_layout(path: Path) -> tuple[list[Any], set[int]]:
    """(the chunk indexes in file order, the offsets of the chunks holding only blobs)."""
    with path.open("rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None
    blob = {c for c, ch in summary.channels.items() if ch.topic == BLOB_TOPIC}
    index = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    only = {
        c.chunk_start_offset
        for c in index
        if c.message_index_offsets and set(c.message_index_offsets) <= blob
    }
    return index, only


def expected_fingerprint(path: Path) -> str:
    """The documented fingerprint, by hand: size, newline, every byte outside the chunks of
    blobs (with their message indexes) and the other chunks' message indexes."""
    data = path.read_bytes()
    index, only = chunk_layout(path)
    unread = []
    for c in index:
        end = c.chunk_start_offset + c.chunk_length
        if c.chunk_start_offset in only:
            unread.append((c.chunk_start_offset, end + c.message_index_length))
        else:
            unread.append((end, end + c.message_index_length))
    digest = hashlib.sha256(f"{len(data)}\n".encode())
    pos = 0
    for a, b in unread:
        digest.update(data[pos:a])
        pos = b
    digest.update(data[pos:])
    return "sha256:" + digest.hexdigest()


def read_whole(path: Path, monkeypatch: pytest.MonkeyPatch) -> DriveLog:
    """The read with chunk skipping disabled (as for a file without a valid summary)."""
    with monkeypatch.context() as m:
        m.setattr(_mcap_io, "_read_summary", lambda mm: None)
        return read_mcap(path)


def assert_same(a: DriveLog, b: DriveLog) -> None:
    assert list(a.channels) == list(b.channels)
    for name, ta in a.channels.items():
        assert ta.names == b[name].names, name
        for col, va in ta.items():
            np.testing.assert_array_equal(va, b[name][col], err_msg=f"{name}.{col}")
    for f in ("log_id", "vehicle_id", "scenario", "variant", "route", "plan", "channel_map"):
        assert getattr(a.meta, f) == getattr(b.meta, f), f
    strip = {k: v for k, v in a.meta.extra.items() if k not in FINGERPRINT_KEYS}
    assert strip == {k: v for k, v in b.meta.extra.items() if k not in FINGERPRINT_KEYS}
    assert a.quality == b.quality


def test_the_file_has_the_layout_the_tests_need(blob_mcap: Path) -> None:
    index, only = chunk_layout(blob_mcap)
    assert len(only) >= BLOCKS * PER_BLOCK // 2 and len(index) > len(only) + 10
    with blob_mcap.open("rb") as fh:
        chunks = [r for r in StreamReader(fh, emit_chunks=True).records if isinstance(r, Chunk)]
    blobs = 0
    odometry_defined_in = []
    for c, chunk in zip(index, chunks, strict=True):
        records = breakup_chunk(chunk)
        topics = {r.channel_id for r in records if isinstance(r, Message)}
        if c.chunk_start_offset in only:
            assert topics == {1}  # the blob channel, registered first
            blobs += sum(isinstance(r, Message) for r in records)
        if any(isinstance(r, Channel) and r.topic == DEFAULT_TOPICS["odometry"] for r in records):
            odometry_defined_in.append(c.chunk_start_offset)
    assert blobs == BLOCKS * PER_BLOCK
    assert len(odometry_defined_in) == 1 and odometry_defined_in[0] in only


def test_unneeded_chunks_are_not_read_and_the_log_is_the_same(
    blob_mcap: Path, good_mcap: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    log = read_mcap(blob_mcap)
    whole = read_whole(blob_mcap, monkeypatch)
    assert_same(log, whole)
    ref = read_mcap(good_mcap)
    for name, table in ref.channels.items():  # the blobs changed nothing else
        for col, values in table.items():
            np.testing.assert_array_equal(log[name][col], values)
    assert log.quality == ()
    assert log.meta.extra["undecoded_topics"] == {BLOB_TOPIC: BLOCKS * PER_BLOCK}
    assert log.meta.source_sha256 == ""
    fp = expected_fingerprint(blob_mcap)
    assert log.meta.extra["input_fingerprint"] == fp
    assert log.meta.extra["input_hash"] == "fingerprint (chunks of unneeded topics not read)"
    assert file_fingerprint(blob_mcap) == fp
    assert read_mcap_log(blob_mcap).meta.extra["input_fingerprint"] == fp  # the registry's reader
    # read whole: the full sha256, no fingerprint
    assert whole.meta.source_sha256 == hashlib.sha256(blob_mcap.read_bytes()).hexdigest()
    assert not set(FINGERPRINT_KEYS) & set(whole.meta.extra)


def _xor(data: bytearray, pos: int) -> None:
    data[pos] ^= 0xFF


def test_skipped_chunks_are_never_touched_but_damage_to_a_needed_one_is_reported(
    tmp_path: Path, blob_mcap: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    index, only = chunk_layout(blob_mcap)
    good = read_mcap(blob_mcap)
    data = bytearray(blob_mcap.read_bytes())
    for c in index:
        if c.chunk_start_offset in only:  # the compressed bytes and the message indexes
            _xor(data, c.chunk_start_offset + c.chunk_length - 100)
            _xor(data, c.chunk_start_offset + c.chunk_length + 20)
    broken = tmp_path / "broken_blobs.mcap"
    broken.write_bytes(bytes(data))
    log = read_mcap(broken)
    assert_same(log, good)
    assert log.quality == ()
    assert log.meta.extra["input_fingerprint"] == good.meta.extra["input_fingerprint"]
    # the damage is real: read whole, every chunk of blobs fails its check
    whole = read_whole(broken, monkeypatch)
    lost = [q for q in whole.quality if q.kind == "corruption"]
    assert len(lost) == len(only) and all("chunk was skipped" in q.detail for q in lost)
    # the same damage in a needed chunk is found (and the rest still skipped)
    needed = next(c for c in index[1:] if c.chunk_start_offset not in only)
    data = bytearray(blob_mcap.read_bytes())
    _xor(data, needed.chunk_start_offset + needed.chunk_length - 100)
    hurt = tmp_path / "hurt.mcap"
    hurt.write_bytes(bytes(data))
    log = read_mcap(hurt)
    (issue,) = [q for q in log.quality if q.kind == "corruption"]
    assert f"a chunk was skipped at byte {needed.chunk_start_offset}" in issue.detail
    salvage = log.meta.extra["salvage"]
    assert isinstance(salvage, dict)
    assert salvage["chunks_not_read"] == len(only)
    assert len(only) > 1
    assert salvage["data_crc"] == f"not verified ({len(only)} chunks of unneeded topics not read)"
    assert salvage["chunks_skipped"] == 1
    # the statistics minus what was read and counted: exactly the damaged chunk's messages
    with blob_mcap.open("rb") as fh:
        chunks = [r for r in StreamReader(fh, emit_chunks=True).records if isinstance(r, Chunk)]
    at = [c.chunk_start_offset for c in index].index(needed.chunk_start_offset)
    in_chunk = sum(isinstance(r, Message) for r in breakup_chunk(chunks[at]))
    assert in_chunk > 0 and salvage["messages_lost"] == in_chunk == issue.count
    assert log.meta.extra["undecoded_topics"] == {BLOB_TOPIC: BLOCKS * PER_BLOCK}


def test_a_file_without_summary_or_with_a_bad_one_is_read_whole(
    tmp_path: Path, good_mcap: Path, blob_mcap: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    ref = read_whole(blob_mcap, monkeypatch)
    plain = write_with_blobs(
        good_mcap,
        tmp_path / "plain.mcap",
        **NO_SUMMARY,
    )
    data = bytearray(blob_mcap.read_bytes())
    summary_start = int.from_bytes(data[-8 - 29 + 9 : -8 - 29 + 17], "little")
    _xor(data, summary_start + 30)  # inside the summary: it fails its CRC
    bad = tmp_path / "bad_summary.mcap"
    bad.write_bytes(bytes(data))
    for path in (plain, bad):
        log = read_mcap(path)
        for name, table in ref.channels.items():
            for col, values in table.items():
                np.testing.assert_array_equal(log[name][col], values)
        assert log.meta.extra["undecoded_topics"] == {BLOB_TOPIC: BLOCKS * PER_BLOCK}
        assert log.meta.source_sha256 == hashlib.sha256(path.read_bytes()).hexdigest()
        assert "input_fingerprint" not in log.meta.extra
        assert file_fingerprint(path) == log.meta.source_sha256


def test_a_summary_without_crc_is_checked_against_the_chunks(
    tmp_path: Path, good_mcap: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = write_with_blobs(good_mcap, tmp_path / "nocrc.mcap", enable_crcs=False)
    assert int.from_bytes(path.read_bytes()[-12:-8], "little") == 0  # no summary CRC
    log = read_mcap(path)
    assert_same(log, read_whole(path, monkeypatch))
    assert log.meta.extra["undecoded_topics"] == {BLOB_TOPIC: BLOCKS * PER_BLOCK}
    # without a CRC the message indexes are walked, so only the blob chunks are not read
    data = path.read_bytes()
    index, only = chunk_layout(path)
    digest = hashlib.sha256(f"{len(data)}\n".encode())
    pos = 0
    for c in index:
        if c.chunk_start_offset in only:
            digest.update(data[pos : c.chunk_start_offset])
            pos = c.chunk_start_offset + c.chunk_length
    digest.update(data[pos:])
    assert log.meta.extra["input_fingerprint"] == "sha256:" + digest.hexdigest()
    assert file_fingerprint(path) == log.meta.extra["input_fingerprint"]


def test_a_mapping_that_needs_the_topic_reads_its_chunks(tmp_path: Path, blob_mcap: Path) -> None:
    seen: list[int] = []

    def blob_factory(ch: McapChannel) -> ChannelDecoder | None:
        if ch.topic != BLOB_TOPIC:
            return native_factory(ch)

        def decode(payloads: list[bytes], t: Any) -> dict[str, Any]:
            seen.extend(len(p) for p in payloads)
            return {"t_ns": t, "ax_mps2": np.zeros(len(t))}

        return ChannelDecoder("_imu", decode, "test blobs")

    content = _mcap_io.read_mcap_content(blob_mcap, [blob_factory], aux=True)
    assert seen == [1500] * (BLOCKS * PER_BLOCK)
    assert content.sha256 == hashlib.sha256(blob_mcap.read_bytes()).hexdigest()
    assert content.fingerprint == "" and content.undecoded == {}
    assert file_fingerprint(blob_mcap, [blob_factory]) == content.sha256


def test_background_hashes_match_and_catch_damage_outside_chunks(
    tmp_path: Path, good_mcap: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(_mcap_io, "BACKGROUND_HASH_MIN", 0)
    monkeypatch.setattr(_mcap_hash, "_HASH_BLOCK", 4096)
    log = read_mcap(good_mcap)
    assert log.meta.source_sha256 == hashlib.sha256(good_mcap.read_bytes()).hexdigest()
    assert log.quality == ()
    with good_mcap.open("rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None
    c = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)[4]
    data = bytearray(good_mcap.read_bytes())
    _xor(data, c.chunk_start_offset + c.chunk_length + 20)  # in a message index
    broken = tmp_path / "index.mcap"
    broken.write_bytes(bytes(data))
    log = read_mcap(broken)
    (issue,) = [q for q in log.quality if q.kind == "corruption"]
    assert issue.severity == "minor" and "data section failed its CRC" in issue.detail
    assert log.meta.source_sha256 == hashlib.sha256(bytes(data)).hexdigest()


def test_an_error_mid_scan_stops_the_hash_threads(
    tmp_path: Path, good_mcap: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(_mcap_io, "BACKGROUND_HASH_MIN", 0)
    plain = write_with_blobs(
        good_mcap, tmp_path / "plain.mcap", index_types=IndexType.NONE, repeat_channels=False
    )

    def refuse(ch: McapChannel) -> ChannelDecoder | None:
        raise InputError(f"no decoder for {ch.topic}")

    with pytest.raises(InputError, match="no decoder for"):
        _mcap_io.read_mcap_content(plain, [refuse])
    assert not [t for t in threading.enumerate() if t.name.startswith("mcap-")]


def test_the_cli_fingerprints_large_inputs_only(tmp_path: Path, blob_mcap: Path) -> None:
    sha = hashlib.sha256(blob_mcap.read_bytes()).hexdigest()
    assert pipeline._file_sha(blob_mcap) == sha
    assert pipeline._file_sha(blob_mcap, fingerprint_above=0) == expected_fingerprint(blob_mcap)
    assert pipeline._file_sha(None) is None
    other = tmp_path / "notes.txt"
    other.write_text("not a log\n", encoding="utf-8")
    assert (
        pipeline._file_sha(other, fingerprint_above=0) == hashlib.sha256(b"not a log\n").hexdigest()
    )
    copy = tmp_path / "copy.mcap"
    shutil.copy(blob_mcap, copy)
    assert pipeline._file_sha(copy, fingerprint_above=0) == pipeline._file_sha(
        blob_mcap, fingerprint_above=0
    )
