"""Native CSV folders: round trip, file content, time columns, determinism, errors."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import orjson
import pytest

from erl_audit.errors import InputError
from erl_audit.model import NO_TIME, DriveLog
from readers.native_csv import read_csv, write_csv
from readers.native_mcap import read_mcap, write_mcap
from tests.readers.conftest import T0_NS, make_log
from tests.readers.test_native_mcap import assert_same_log


def test_round_trip_every_channel_and_column(tmp_path: Path, drive_log: DriveLog) -> None:
    folder = write_csv(drive_log, tmp_path / "log")
    back = read_csv(folder)
    assert_same_log(drive_log, back)
    assert back.quality == ()
    assert back.meta.channel_map["spat"] == "spat.csv"
    assert back.meta.source_path == str(folder)


def test_mcap_and_csv_agree(tmp_path: Path, drive_log: DriveLog) -> None:
    via_mcap = read_mcap(write_mcap(drive_log, tmp_path / "x.mcap"))
    via_csv = read_csv(write_csv(via_mcap, tmp_path / "x_csv"))
    assert_same_log(via_mcap, via_csv)


def test_file_content(tmp_path: Path, drive_log: DriveLog) -> None:
    folder = write_csv(drive_log, tmp_path / "log")
    names = sorted(p.name for p in folder.iterdir())
    assert names == sorted([f"{c}.csv" for c in drive_log.channels] + ["metadata.json"])
    spat = (folder / "spat.csv").read_text(encoding="utf-8").splitlines()
    assert spat[0] == "t_ns,signal_group,phase,min_end_ns,max_end_ns,likely_end_ns"
    first = spat[1].split(",")
    t_first = int(drive_log["spat"].t_ns[0])
    assert first[0] == str(t_first) and first[1] == "1" and first[3] == ""  # NO_TIME -> empty
    assert spat[2].split(",")[0] == str(t_first) and spat[2].split(",")[1] == "2"  # per movement
    assert len(spat) == 1 + len(drive_log["spat"])
    odo = (folder / "odometry.csv").read_text(encoding="utf-8").splitlines()
    assert odo[0] == "t_ns,speed_mps,accel_mps2,yaw_rate_rps"
    cells = odo[2].split(",")
    assert cells[1] == repr(float(drive_log["odometry"]["speed_mps"][1]))
    assert odo[1].split(",")[2] == ""  # NaN -> empty
    gnss = (folder / "gnss.csv").read_text(encoding="utf-8").splitlines()
    assert {row.split(",")[2] for row in gnss[1:]} == {"true", "false"}
    meta = orjson.loads((folder / "metadata.json").read_bytes())
    assert meta["log_id"] == "drive-001" and meta["format_version"] == 1
    assert meta["route"]["stop_bars"][1] == {
        "s_m": 420.5,
        "signal_group": 2,
        "intersection_id": None,
        "name": "",
    }
    assert meta["plan"]["green_start_ns"] == T0_NS + 12_000_000_000


def test_writing_is_deterministic_and_hash_covers_the_files(tmp_path: Path) -> None:
    a = write_csv(make_log(), tmp_path / "a")
    b = write_csv(make_log(), tmp_path / "b")
    for p in sorted(a.iterdir()):
        assert p.read_bytes() == (b / p.name).read_bytes(), p.name
    digest = hashlib.sha256()
    for p in sorted(a.iterdir(), key=lambda q: q.name):
        data = p.read_bytes()
        digest.update(f"{p.name}\0{len(data)}\0".encode())
        digest.update(data)
    assert read_csv(a).meta.source_sha256 == digest.hexdigest() == read_csv(b).meta.source_sha256
    # rewriting a smaller log removes the channels it no longer has
    small = DriveLog({"odometry": make_log()["odometry"]}, make_log().meta)
    write_csv(small, a)
    assert sorted(p.name for p in a.iterdir()) == ["metadata.json", "odometry.csv"]


def test_t_s_and_iso_time_columns(tmp_path: Path) -> None:
    folder = tmp_path / "foreign"
    folder.mkdir()
    (folder / "odometry.csv").write_text(
        "t_s,speed_mps,extra_col\n1700000000.000000001,1.5,x\n1700000000.1,2.0,y\n1700000000.25,2.5,z\n",
        encoding="utf-8",
    )
    (folder / "gnss.csv").write_text(
        "time,s_m,valid\n2023-11-14T22:13:20.5Z,3.0,1\n2023-11-14T23:13:21+01:00,4.0,0\n"
        "2023-11-14T22:13:22.000000123,5.0,true\n",
        encoding="utf-8",
    )
    log = read_csv(folder)
    base = 1_700_000_000_000_000_000
    assert log["odometry"].t_ns.tolist() == [base + 1, base + 100_000_000, base + 250_000_000]
    assert log["odometry"]["speed_mps"].tolist() == [1.5, 2.0, 2.5]
    assert log["gnss"].t_ns.tolist() == [
        base + 500_000_000,
        base + 1_000_000_000,
        base + 2_000_000_123,
    ]
    assert log["gnss"]["valid"].tolist() == [True, False, True]
    assert log.meta.log_id == "foreign"  # no metadata.json: the folder's name
    assert log.meta.extra == {"ignored_columns": {"odometry": ["extra_col"]}}


def test_empty_cells_and_bad_rows(tmp_path: Path) -> None:
    folder = tmp_path / "gaps"
    folder.mkdir()
    (folder / "odometry.csv").write_text(
        "t_ns,speed_mps\n10,1.0\n,2.0\n30,\n40,4.0\n", encoding="utf-8"
    )
    (folder / "spat.csv").write_text(
        "t_ns,signal_group,phase,min_end_ns\n10,1,RED,\n10,2,green,99\n20,,red,5\n",
        encoding="utf-8",
    )
    log = read_csv(folder)
    assert log["odometry"].t_ns.tolist() == [10, 40]  # empty time dropped, NaN speed dropped
    assert log["spat"]["phase"].tolist() == ["red", "green"]
    assert log["spat"]["min_end_ns"].tolist() == [NO_TIME, 99]
    kinds = sorted((q.channel, q.kind, q.count) for q in log.quality)
    assert kinds == [
        ("*", "boot_clock", 1),  # t_ns 10: nanoseconds after boot, not wall time
        ("odometry", "non_finite", 1),
        ("odometry", "non_finite", 1),
        ("spat", "non_finite", 1),
    ]


@pytest.mark.parametrize(
    ("files", "match"),
    [
        ({"odometry.csv": "speed_mps\n1.0\n"}, "has no time column"),
        ({"odometry.csv": ""}, "is empty"),
        ({"odometry.csv": "t_ns,speed_mps\n1,fast\n"}, "cannot be read"),
        (
            {"odometry.csv": "t_ns,speed_mps\n1,1\n", "metadata.json": "{not json"},
            "is not valid JSON",
        ),
        (
            {
                "odometry.csv": "t_ns,speed_mps\n1,1\n",
                "metadata.json": '{"route": {"stop_bars": [{"s_m": "far"}]}}',
            },
            "must be a number",
        ),
        ({"odometry.csv": "time,speed_mps\nyesterday,1\n"}, "is not ISO 8601"),
        # year 0 and 1500 are ISO 8601 but beyond int64 ns (1677-2262): a sentence (fuzz find)
        ({"odometry.csv": "time,speed_mps\n0000,1\n"}, "outside 1677-2262"),
        ({"odometry.csv": "time,speed_mps\n1500-01-01T00:00:00Z,1\n"}, "outside 1677-2262"),
        ({"notes.txt": "x"}, "is not a CSV log"),
    ],
)
def test_bad_folders_raise_one_sentence(tmp_path: Path, files: dict[str, str], match: str) -> None:
    folder = tmp_path / "bad"
    folder.mkdir()
    for name, text in files.items():
        (folder / name).write_text(text, encoding="utf-8")
    with pytest.raises(InputError, match=match) as info:
        read_csv(folder)
    assert "\n" not in str(info.value) and str(info.value).endswith(".")


def test_floats_round_trip_exactly(tmp_path: Path) -> None:
    rng = np.random.default_rng(2)
    values = np.concatenate(
        [
            rng.normal(0, 1e6, 500),
            rng.normal(0, 1e-9, 500),
            # the largest double the data model takes (|v| <= 1e9; 17 significant digits)
            [0.1, -0.0, 5e-324, float(np.nextafter(1e9, 0.0)), -1e9],
        ]
    )
    t = np.arange(len(values), dtype=np.int64)
    # in a column without plausibility bounds (a speed of 1e308 m/s would be dropped)
    odo = {"t_ns": t, "speed_mps": np.zeros(len(t)), "yaw_rate_rps": values}
    log = DriveLog({"odometry": odo}, make_log().meta)
    back = read_csv(write_csv(log, tmp_path / "f"))
    assert back["odometry"]["yaw_rate_rps"].tobytes() == values.tobytes()
    # beyond it a value is implausible: treated as non-finite (its row dropped), counted
    big = DriveLog(
        {"odometry": {"t_ns": t[:2], "speed_mps": [1.7976931348623157e308, 1.0]}},
        make_log().meta,
    )
    assert len(big["odometry"]) == 1
    assert ("implausible_value", 1) in [(q.kind, q.count) for q in big.quality]


@pytest.mark.parametrize(
    "huge",
    ["99999999999999999999", "-99999999999999999999.5", "9300000000", "1e300"],
)
def test_seconds_beyond_int64_ns_are_dropped_and_counted(tmp_path: Path, huge: str) -> None:
    # int64 ns ends at 9.22e9 s: such a t_s cannot be a time; it must neither crash the
    # reader (OverflowError) nor wrap into a plausible-looking time
    folder = tmp_path / "log"
    folder.mkdir()
    (folder / "odometry.csv").write_text(
        f"t_s,s_m,speed_mps\n1700000000.0,0.0,1.0\n1700000000.1,0.1,1.0\n{huge},0.2,1.0\n"
        "1700000000.2,0.2,1.0\n",
        encoding="utf-8",
    )
    log = read_csv(folder)
    base = 1_700_000_000_000_000_000
    assert log["odometry"].t_ns.tolist() == [base, base + 100_000_000, base + 200_000_000]
    dropped = [q for q in log.quality if q.kind == "implausible_time"]
    assert [(q.channel, q.count) for q in dropped] == [("odometry", 1)]
