"""Native MCAP: round trip, file layout (checked with the mcap library), registry dispatch."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import orjson
import pytest
from mcap.reader import make_reader

import readers
from erl_audit.errors import InputError
from erl_audit.model import NO_TIME, DriveLog, LogMeta, Route, StopBar
from readers import _mcap_io
from readers.native_csv import write_csv
from readers.native_mcap import DEFAULT_TOPICS, read_mcap, schema_name, write_mcap
from readers.plugin import I64, ChannelDecoder, Columns, McapChannel
from tests.readers.conftest import T0_NS, make_log


def assert_same_log(a: DriveLog, b: DriveLog) -> None:
    """Every channel, every column, every value (NaN == NaN), and the metadata."""
    assert list(a.channels) == list(b.channels)
    for name, ta in a.channels.items():
        tb = b[name]
        assert ta.names == tb.names, name
        for col, va in ta.items():
            vb = tb[col]
            assert va.dtype.kind == vb.dtype.kind, (name, col)
            if va.dtype.kind == "f":
                np.testing.assert_array_equal(va, vb, err_msg=f"{name}.{col}")
            else:
                assert np.array_equal(va, vb), (name, col)
    for field in ("log_id", "vehicle_id", "scenario", "variant", "route", "plan", "geo_origin"):
        assert getattr(a.meta, field) == getattr(b.meta, field), field
    assert dict(a.meta.extra) == dict(b.meta.extra)


def test_round_trip_every_channel_and_column(drive_log: DriveLog, good_mcap: Path) -> None:
    back = read_mcap(good_mcap)
    assert_same_log(drive_log, back)
    assert back.quality == ()
    # the tricky values made it: unknown ends, NaN, bools, strings
    spat = back["spat"]
    assert int(spat["min_end_ns"][0]) == NO_TIME
    assert int(np.count_nonzero(spat["min_end_ns"] == NO_TIME)) == len(spat) // 3 + (
        len(spat) % 3 > 0
    )
    assert np.isnan(back["odometry"]["accel_mps2"][0])
    assert back["gnss"]["valid"].dtype == np.bool_
    assert set(back["control"]["mode"].tolist()) == {"eco", "fallback"}
    assert back.meta.source_path == str(good_mcap)
    assert back.meta.source_sha256 == hashlib.sha256(good_mcap.read_bytes()).hexdigest()
    assert dict(back.meta.channel_map) == DEFAULT_TOPICS


def test_file_layout_seen_by_the_mcap_library(drive_log: DriveLog, good_mcap: Path) -> None:
    with good_mcap.open("rb") as fh:
        reader = make_reader(fh, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None
        topics = {c.topic: summary.schemas[c.schema_id] for c in summary.channels.values()}
        assert set(topics) == set(DEFAULT_TOPICS.values())
        for channel, topic in DEFAULT_TOPICS.items():
            schema = topics[topic]
            assert schema.name == schema_name(channel)
            assert schema.encoding == "jsonschema"
            js = orjson.loads(schema.data)
            assert js["title"] == schema_name(channel)
            assert js["type"] == "object"
        assert {c.message_encoding for c in summary.channels.values()} == {"json"}
        assert {ci.compression for ci in summary.chunk_indexes} == {"zstd"}
        assert len(summary.chunk_indexes) > 10
        assert summary.statistics is not None
        n_spat_msgs = len(np.unique(drive_log["spat"].t_ns))
        n_rows = drive_log.message_count - len(drive_log["spat"]) + n_spat_msgs
        assert summary.statistics.message_count == n_rows
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        rec = meta["erl_audit"]
        assert rec["log_id"] == "drive-001"
        assert rec["vehicle_id"] == "veh-7"
        assert orjson.loads(rec["route"])["stop_bars"][0] == {
            "s_m": 150.0,
            "signal_group": 1,
            "intersection_id": 101,
            "name": "Main & 1st",
        }
        assert orjson.loads(rec["plan"]) == {
            "green_start_ns": T0_NS + 12_000_000_000,
            "green_end_ns": None,
            "planned_arrival_ns": T0_NS + 14_500_000_000,
        }
        # messages: log time = t_ns, one SPaT message per broadcast holding its movements
        spat = [
            (m.log_time, orjson.loads(m.data))
            for _, _, m in reader.iter_messages(topics=["/v2x/spat"])
        ]
        odo = [
            (m.log_time, orjson.loads(m.data)) for _, _, m in reader.iter_messages(topics=["/odom"])
        ]
    assert len(spat) == n_spat_msgs
    t0, first = spat[0]
    assert t0 == int(drive_log["spat"].t_ns[0])
    assert [m["signal_group"] for m in first["movements"]] == [1, 2]
    assert first["movements"][0]["min_end_ns"] is None  # NO_TIME <-> null
    assert first["movements"][0]["max_end_ns"] == int(drive_log["spat"]["max_end_ns"][0])
    assert odo[0][0] == int(drive_log["odometry"].t_ns[0])
    assert odo[0][1]["accel_mps2"] is None  # NaN <-> null
    assert odo[1][1]["speed_mps"] == float(drive_log["odometry"]["speed_mps"][1])
    assert set(odo[1][1]) == {"speed_mps", "accel_mps2", "yaw_rate_rps"}


def test_writing_is_deterministic(tmp_path: Path, drive_log: DriveLog) -> None:
    a = write_mcap(drive_log, tmp_path / "a.mcap")
    b = write_mcap(make_log(), tmp_path / "b.mcap")
    assert a.read_bytes() == b.read_bytes()
    c = write_mcap(make_log(seed=1), tmp_path / "c.mcap")
    assert c.read_bytes() != a.read_bytes()
    assert not list(tmp_path.glob("*.tmp"))


def test_minimal_log_and_custom_topics(tmp_path: Path) -> None:
    t = np.array([10, 20, 30], dtype=np.int64)
    log = DriveLog(
        {"odometry": {"t_ns": t, "speed_mps": [1.0, 2.5, 0.1]}},
        LogMeta(log_id="tiny"),
    )
    p = write_mcap(log, tmp_path / "tiny.mcap", topics={"odometry": "/vehicle/odom"})
    back = read_mcap(p)
    assert back.meta.channel_map == {"odometry": "/vehicle/odom"}
    assert back["odometry"]["speed_mps"].tolist() == [1.0, 2.5, 0.1]
    assert back["odometry"].t_ns.tolist() == [10, 20, 30]
    assert back.meta.route is None and back.meta.plan is None


def test_route_option_replaces_the_recorded_route(good_mcap: Path) -> None:
    route = Route((StopBar(99.0, 3),))
    assert readers.open_log(good_mcap, route=route, mapping=None).meta.route == route


def test_decoder_factory_is_asked_once_per_channel_and_unknown_channels_are_counted(
    good_mcap: Path,
) -> None:
    asked: list[str] = []

    def lead_only(ch: McapChannel) -> ChannelDecoder | None:
        asked.append(ch.topic)
        if ch.topic != "/odom":
            return None

        def decode(payloads: list[bytes], t_ns: I64) -> Columns:
            rows = [orjson.loads(p) for p in payloads]
            return {"t_ns": t_ns, "speed_mps": np.array([r["speed_mps"] * 2 for r in rows])}

        return ChannelDecoder("odometry", decode, "test")

    content = _mcap_io.read_mcap_content(good_mcap, factories=[lead_only])
    assert sorted(asked) == sorted(DEFAULT_TOPICS.values())  # once each, despite many chunks
    assert list(content.columns) == ["odometry"]
    assert content.undecoded["/gnss"] == 200  # 10 Hz for 20 s: counted, never decoded
    assert content.undecoded["/v2x/spat"] == 40
    log = read_mcap(good_mcap, factories=[lead_only])
    ref = read_mcap(good_mcap)
    np.testing.assert_array_equal(log["odometry"]["speed_mps"], 2 * ref["odometry"]["speed_mps"])
    assert log.meta.extra["undecoded_topics"]["/lead"] == 200  # type: ignore[index]


def test_a_decoder_rejecting_some_messages_skips_only_those(good_mcap: Path) -> None:
    def picky(ch: McapChannel) -> ChannelDecoder | None:
        if ch.topic != "/odom":
            return None

        def decode(payloads: list[bytes], t_ns: I64) -> Columns:
            rows = [orjson.loads(p) for p in payloads]
            if any(r["speed_mps"] > 11.0 for r in rows):
                raise ValueError("too fast")
            return {"t_ns": t_ns, "speed_mps": np.array([r["speed_mps"] for r in rows])}

        return ChannelDecoder("odometry", decode, "picky")

    ref = read_mcap(good_mcap)["odometry"].f("speed_mps")
    log = read_mcap(good_mcap, factories=[picky])
    assert len(log["odometry"]) == int(np.count_nonzero(ref <= 11.0))
    (issue,) = [q for q in log.quality if q.kind == "skipped"]
    assert issue.count == int(np.count_nonzero(ref > 11.0))
    assert issue.channel == "odometry"


# ---------------------------------------------------------------------- registry


def test_open_log_dispatches_on_the_path(
    tmp_path: Path, drive_log: DriveLog, good_mcap: Path
) -> None:
    assert readers.reader_for(good_mcap) == ".mcap"
    folder = write_csv(drive_log, tmp_path / "csv_log")
    assert readers.reader_for(folder) == "csv-dir"
    assert readers.open_log(str(good_mcap)).meta.channel_map["gnss"] == "/gnss"
    assert readers.open_log(folder).meta.channel_map["gnss"] == "gnss.csv"
    upper = tmp_path / "LOUD.MCAP"
    upper.write_bytes(good_mcap.read_bytes())
    assert len(readers.open_log(upper)["odometry"]) == 1000


def test_registered_reader_takes_precedence(
    tmp_path: Path, drive_log: DriveLog, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(readers, "READERS", dict(readers.READERS))
    monkeypatch.setattr(readers, "_DETECTORS", dict(readers._DETECTORS))
    seen: list[Path] = []

    def fake(path: Path) -> DriveLog:
        seen.append(path)
        return drive_log

    readers.register_reader(".drv", fake)
    p = tmp_path / "x.drv"
    p.write_text("anything", encoding="utf-8")
    assert readers.open_log(p) is drive_log
    assert seen == [p]
    readers.register_reader("special-dir", fake, detect=lambda q: q.is_dir() and q.name == "sp")
    (tmp_path / "sp").mkdir()
    assert readers.open_log(tmp_path / "sp") is drive_log
    with pytest.raises(ValueError, match="needs detect"):
        readers.register_reader("no-suffix", fake)


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda d: d / "missing.mcap", "does not exist"),
        (lambda d: _write(d / "empty.mcap", b""), r"is empty \(0 bytes\)"),
        (lambda d: _write(d / "fake.mcap", b"t_ns,speed_mps\n1,2\n"), "is not an MCAP file"),
        (lambda d: _write(d / "notes.txt", b"hello"), "is not a log erl-audit can read"),
        (lambda d: _mkdir(d / "empty_dir"), "is not a CSV log"),
    ],
)
def test_open_log_errors_are_one_sentence(tmp_path: Path, make: object, match: str) -> None:
    path = make(tmp_path)  # type: ignore[operator]
    with pytest.raises(InputError, match=match) as info:
        readers.open_log(path)
    text = str(info.value)
    assert text.endswith(".") and "\n" not in text


def _write(p: Path, data: bytes) -> Path:
    p.write_bytes(data)
    return p


def _mkdir(p: Path) -> Path:
    p.mkdir()
    return p


def test_find_logs_lists_mcap_files_and_csv_folders_sorted(
    tmp_path: Path, drive_log: DriveLog
) -> None:
    write_mcap(drive_log, tmp_path / "b" / "two.mcap")
    write_mcap(drive_log, tmp_path / "a.mcap")
    write_csv(drive_log, tmp_path / "b" / "c_csv")
    (tmp_path / "b" / "c_csv" / "stray.mcap").write_bytes(b"")  # inside a log: not separate
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "readme.txt").write_text("x", encoding="utf-8")
    (tmp_path / ".hidden").mkdir()
    write_mcap(drive_log, tmp_path / ".hidden" / "h.mcap")
    found = readers.find_logs(tmp_path)
    assert found == [tmp_path / "a.mcap", tmp_path / "b" / "c_csv", tmp_path / "b" / "two.mcap"]
    assert readers.find_logs(tmp_path / "b" / "c_csv") == [tmp_path / "b" / "c_csv"]
    with pytest.raises(InputError, match="is not a folder"):
        readers.find_logs(tmp_path / "a.mcap")


def test_import_is_light() -> None:
    import subprocess
    import sys

    code = "import sys, readers; readers.open_log; print('rerun' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
