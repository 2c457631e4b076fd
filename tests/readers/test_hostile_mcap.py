"""Decompression bombs (issue 13, item 4): every chunk is inflated with its declared size as
a hard cap, and a chunk may not declare more than its file can honestly hold. The bombs are
a few kilobytes on disk; the cap is proved by the loss each one becomes and by the peak RSS
of a fresh interpreter that reads them all."""

from __future__ import annotations

from pathlib import Path

import pytest

from readers import _mcap_io
from readers._mcap_format import ChunkLimit
from readers.native_mcap import read_mcap
from tests.hostile_inputs import (
    chunk_record,
    lz4_zeros,
    peak_rss_mb,
    splice_bomb,
    zstd_zeros,
)

MIB = 1 << 20
T0 = 1_700_000_000_000_000_000


@pytest.fixture(scope="module")
def bombs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    from readers.native_mcap import write_mcap
    from tests.readers.conftest import make_log

    tmp = tmp_path_factory.mktemp("bombs")
    good = write_mcap(make_log(), tmp / "good.mcap", chunk_size=16 * 1024)
    big = 512 * MIB
    chunks = {
        # declares (and holds) 512 MiB in a file of ~0.1 MB: over max(64 MiB, 50 x file)
        "zstd_declared": chunk_record("zstd", zstd_zeros(big, content_size=True), big, T0, T0),
        # declares 1,000 bytes; a zstd frame without a size that inflates to 512 MiB
        "zstd_unsized": chunk_record("zstd", zstd_zeros(big, content_size=False), 1000, T0, T0),
        # declares 1,000 bytes; its zstd frame header says 512 MiB
        "zstd_sized": chunk_record("zstd", zstd_zeros(big, content_size=True), 1000, T0, T0),
        # declares 1,000 bytes; an lz4 frame that inflates to 256 MiB (~1 MB on disk)
        "lz4": chunk_record("lz4", lz4_zeros(256 * MIB), 1000, T0, T0),
    }
    out = {"good": good}
    for name, chunk in chunks.items():
        out[name] = splice_bomb(good, tmp / f"{name}.mcap", chunk)
    return out


@pytest.mark.parametrize(
    ("name", "reason"),
    [
        ("zstd_declared", f"declares {512 * MIB} uncompressed bytes, more than the {64 * MIB}"),
        ("zstd_unsized", "decompresses to more than the 1000 bytes it declares"),
        ("zstd_sized", f"declares 1000 uncompressed bytes, its zstd frame {512 * MIB}"),
        ("lz4", "decompresses to more than the 1000 bytes it declares"),
    ],
)
def test_a_bomb_is_one_damaged_chunk_and_the_rest_is_read(
    bombs: dict[str, Path], name: str, reason: str
) -> None:
    assert bombs[name].stat().st_size < bombs["good"].stat().st_size + 2.5 * MIB
    log = read_mcap(bombs[name])
    ref = read_mcap(bombs["good"])
    (loss,) = [q for q in log.quality if q.kind == "corruption"]
    assert loss.severity == "major"
    assert "a chunk was skipped at byte" in loss.detail and reason in loss.detail
    assert log.message_count == ref.message_count  # every real message is still read


def test_bombs_stay_small_in_memory(bombs: dict[str, Path]) -> None:
    # a fresh interpreter reads the good file, then every bomb: peak RSS must stay far
    # below the 512 MiB any bomb would take if it were inflated
    code = """
    import sys
    from pathlib import Path
    from readers.native_mcap import read_mcap
    for p in sys.argv[1:]:
        read_mcap(Path(p))
    """
    files = [bombs["good"], *(p for k, p in bombs.items() if k != "good")]
    rss, _ = peak_rss_mb(code, *map(str, files))
    base, _ = peak_rss_mb(code)  # the interpreter and its imports alone
    assert rss - base < 128, f"peak RSS {rss:.0f} MB, {base:.0f} MB without reading"


def test_the_chunk_limit_is_relative_to_the_file_and_configurable(
    bombs: dict[str, Path],
) -> None:
    limit = ChunkLimit(floor_bytes=64 * MIB, ratio=50.0)
    assert limit.bytes_for(1000) == 64 * MIB  # the floor
    assert limit.bytes_for(10 * MIB) == 500 * MIB  # 50 x the file
    assert limit.bytes_for(1 << 40) == 1 << 31  # never more than the ceiling
    with pytest.raises(ValueError):
        ChunkLimit(ratio=-1.0)
    # the good file's chunks are 16 KiB uncompressed: a 4 KiB limit refuses every one
    tight = ChunkLimit(floor_bytes=4096, ratio=0.0)
    with pytest.raises(Exception, match="damaged beyond use"):
        _mcap_io.read_mcap_content(bombs["good"], chunk_limit=tight)
    # open_log passes the limit on to the MCAP reader
    import readers

    with pytest.raises(Exception, match="damaged beyond use"):
        readers.open_log(bombs["good"], chunk_limit=tight)
    # a chunk of 512 MiB zeros within a generous limit: inflated, then refused at its
    # first record (opcode 0 has no place in a chunk) rather than walked 60 million times
    loose = ChunkLimit(floor_bytes=1 << 30, ratio=0.0)
    content = _mcap_io.read_mcap_content(bombs["zstd_declared"], chunk_limit=loose)
    (loss,) = [q for q in content.quality if q.kind == "corruption"]
    assert "a record of opcode 0x00, which a chunk cannot hold" in loss.detail
