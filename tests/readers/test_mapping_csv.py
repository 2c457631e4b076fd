"""Foreign CSV through a mapping: column names, units (km/h, deg, ms), epoch and ISO times."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import readers
from erl_audit.errors import InputError
from readers import foreign_csv, mapping

T0_MS = 1_700_000_000_000
MAPPING = """
[log]
log_id = "foreign-1"
vehicle_id = "car-7"

[channels.odometry]
file = "wheels.csv"
time_column = "stamp_ms"
time_format = "epoch_ms"
fields = { speed_mps = "Speed", yaw_rate_rps = "YawRate" }
units = { speed_mps = "km/h", yaw_rate_rps = "deg/s" }

[channels.gnss]
file = "gps.csv"
time_column = "when"
time_format = "iso8601"
fields = { lat_deg = "Lat", lon_deg = "Lon", h_acc_m = "Acc" }
units = { h_acc_m = "cm" }

[channels.spat]
file = "SPATs.csv"
"""


def _folder(tmp_path: Path) -> Path:
    d = tmp_path / "drive"
    d.mkdir()
    rows = ["stamp_ms,Speed,YawRate"] + [f"{T0_MS + 100 * i}.5,{36.0 + i},{1.8}" for i in range(20)]
    (d / "wheels.csv").write_text("\n".join(rows) + "\n", encoding="utf-8")
    gps = ["when,Lat,Lon,Acc"] + [
        f"2023-11-14T22:13:2{i}.250Z,{42.0 + 1e-5 * i},{-71.0},{150}" for i in range(5)
    ]
    (d / "gps.csv").write_text("\n".join(gps) + "\n", encoding="utf-8")
    (d / "SPATs.csv").write_bytes(
        b'SPAT,500,{"payload":{"data":{"intersectionStateList":{"intersectionStatelist":[{"states":'
        b'{"movementList":[{"signalGroup":4,"state_time_speed":{"movementEventList":[{"eventState":'
        b'"PERMISSIVE_MOVEMENT_ALLOWED","timing":{"minEndTime":36001}}]}}]}}]}}}}\n'
    )
    return d


def test_foreign_folder_with_a_mapping(tmp_path: Path) -> None:
    d = _folder(tmp_path)
    mfile = tmp_path / "map.toml"
    mfile.write_text(MAPPING, encoding="utf-8")
    log = readers.open_log(d, mapping=mapping.load_mapping(mfile))
    assert log.meta.log_id == "foreign-1" and log.meta.vehicle_id == "car-7"
    odo = log["odometry"]
    assert odo.t_ns[0] == T0_MS * 1_000_000 + 500_000  # "….5" ms, exactly
    np.testing.assert_allclose(odo.f("speed_mps")[:2], [10.0, 37.0 / 3.6])
    np.testing.assert_allclose(odo.f("yaw_rate_rps"), np.deg2rad(1.8))
    g = log["gnss"]
    assert g.t_ns[0] == 1_700_000_000_250_000_000  # 2023-11-14T22:13:20.250Z
    assert g.t_ns[1] - g.t_ns[0] == 1_000_000_000
    np.testing.assert_allclose(g.f("h_acc_m"), 1.5)
    assert log.meta.geo_origin == (42.0, -71.0, 0.0)
    assert g["y_m"][1] == pytest.approx(1.1105, abs=0.01)
    spat = log["spat"]
    # the SPaT delay counts from the log start (the earliest other sample)
    assert spat.t_ns[0] == min(int(odo.t_ns[0]), int(g.t_ns[0])) + 500_000_000
    assert spat["phase"].tolist() == ["green"]
    assert log.meta.channel_map == {
        "odometry": "wheels.csv",
        "gnss": "gps.csv",
        "spat": "SPATs.csv",
    }
    # a mapping.toml inside the folder is found without --mapping
    (d / "mapping.toml").write_text(MAPPING, encoding="utf-8")
    assert len(readers.open_log(d)["odometry"]) == 20


def test_single_csv_file_and_epoch_guessing(tmp_path: Path) -> None:
    f = tmp_path / "trip.csv"
    f.write_text(
        "t,v_kmh,lat,lon\n"
        + "".join(f"{1700000000 + i},{72},{42.0},{-71.0 + 1e-5 * i}\n" for i in range(6)),
        encoding="utf-8",
    )
    lm = mapping.parse_mapping(
        {
            "channels": {
                "odometry": {
                    "time_column": "t",
                    "fields": {"speed_mps": "v_kmh"},
                    "units": {"speed_mps": "km/h"},
                },
                "gnss": {"time_column": "t", "fields": {"lat_deg": "lat", "lon_deg": "lon"}},
            }
        }
    )
    log = readers.open_log(f, mapping=lm)
    assert log["odometry"].t_ns[1] == 1_700_000_001_000_000_000  # guessed: epoch seconds
    np.testing.assert_allclose(log["odometry"].f("speed_mps"), 20.0)
    assert log.frame == "2d"


def test_parse_times() -> None:
    assert foreign_csv.parse_times(["1.000000001", "2"], "epoch_s", "x").tolist() == [
        1_000_000_001,
        2 * 10**9,
    ]
    assert foreign_csv.parse_times(["1500"], "epoch_us", "x").tolist() == [1_500_000]
    assert foreign_csv.parse_times(["1970-01-01T00:00:01+01:00"], "iso8601", "x").tolist() == [
        -3599 * 10**9
    ]
    assert foreign_csv.parse_times(["1e3"], "epoch_ms", "x").tolist() == [10**9]
    with pytest.raises(InputError, match="not numbers"):
        foreign_csv.parse_times(["abc"], "epoch_ms", "x")
    # ISO 8601 but beyond int64 nanoseconds (a fuzz find): one sentence, not a pandas error
    with pytest.raises(InputError, match="outside 1677-2262"):
        foreign_csv.parse_times(["0000"], "iso8601", "x")


def test_mapping_errors(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="not a channel"):
        mapping.parse_mapping({"channels": {"wheels": {"topic": "/x"}}})
    with pytest.raises(InputError, match="unknown unit"):
        mapping.parse_mapping({"channels": {"odometry": {"units": {"speed_mps": "furlongs"}}}})
    with pytest.raises(InputError, match="is a length, not a speed"):
        mapping.parse_mapping({"channels": {"odometry": {"units": {"speed_mps": "km"}}}})
    bad = tmp_path / "m.toml"
    bad.write_text("[log\n", encoding="utf-8")
    with pytest.raises(InputError, match="not valid TOML"):
        mapping.load_mapping(bad)
    with pytest.raises(InputError, match="needs a mapping"):
        readers.open_log(_plain_csv(tmp_path))


def _plain_csv(tmp_path: Path) -> Path:
    f = tmp_path / "unknown.csv"
    f.write_text("a,b\n1,2\n", encoding="utf-8")
    return f


def test_describe_and_template_round_trip(tmp_path: Path) -> None:
    from tests.readers.test_ros2 import fixes, odoms, write_ros2

    p = write_ros2(
        tmp_path / "d.mcap",
        {
            "/odom": ("nav_msgs/msg/Odometry", odoms(20)),
            "/fix": ("sensor_msgs/msg/NavSatFix", fixes(20)),
        },
    )
    tpl = tmp_path / "tpl.toml"
    text = readers.describe(p, template=tpl)
    assert "/fix" in text and "sensor_msgs/msg/NavSatFix" in text and "gnss" in text
    assert "frame 2d" in text
    lm = mapping.load_mapping(tpl)  # the template is a valid mapping of the same map
    assert lm.channels["gnss"].topic == "/fix"
    assert lm.channels["odometry"].topic == "/odom"
    assert readers.open_log(p, mapping=lm).meta.channel_map == {"odometry": "/odom", "gnss": "/fix"}
