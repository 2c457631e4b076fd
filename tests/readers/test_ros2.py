"""ROS 2 CDR: round trips through mcap_ros2's writer, read back with the numpy decoders."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap_ros2.writer import Writer as Ros2Writer

import readers
from erl_audit.errors import InputError
from readers import _mcap_io, ros2
from readers.mapping import LogMapping, parse_mapping

T0 = 1_700_000_000_000_000_000
ORIGIN = (48.137, 11.575, 520.0)


def _header(i: int, frame: str) -> dict[str, Any]:
    t = T0 + i * 100_000_000 + 7
    return {"stamp": {"sec": t // 10**9, "nanosec": t % 10**9}, "frame_id": frame}


def write_ros2(
    path: Path,
    topics: dict[str, tuple[str, list[dict[str, Any]]]],
    *,
    attachments: dict[str, bytes] | None = None,
    metadata: dict[str, dict[str, str]] | None = None,
) -> Path:
    """Write each topic's messages (at 10 Hz from T0, log time = stamp + 1 ms), and the
    given attachments and metadata records."""
    with path.open("wb") as fh, Ros2Writer(fh) as w:
        for name, data in (attachments or {}).items():
            w.add_attachment(T0, T0, name, "application/geo+json", data)
        for name, values in (metadata or {}).items():
            w.add_metadata(name, values)
        schemas = {t: w.register_msgdef(ty, ros2.MSGDEFS[ty]) for t, (ty, _) in topics.items()}
        n = max(len(m) for _, m in topics.values())
        for i in range(n):
            for topic, (_, msgs) in topics.items():
                if i < len(msgs):
                    w.write_message(
                        topic,
                        schemas[topic],
                        msgs[i],
                        log_time=T0 + i * 100_000_000 + 1_000_000,
                        publish_time=T0 + i * 100_000_000,
                        sequence=i,
                    )
    return path


def fixes(n: int, frame: str = "gps") -> list[dict[str, Any]]:
    out = []
    for i in range(n):
        out.append(
            {
                "header": _header(i, frame if i % 3 else frame + "_long_name"),  # lengths vary
                "status": {"status": -1 if i == 5 else 1, "service": 1},
                "latitude": ORIGIN[0] + 1e-5 * i,
                "longitude": ORIGIN[1] + 2e-5 * i,
                "altitude": ORIGIN[2] + 0.1 * i,
                "position_covariance": [4.0, 0, 0, 0, 9.0, 0, 0, 0, 16.0],
                "position_covariance_type": 2 if i != 7 else 0,
            }
        )
    return out


def odoms(n: int) -> list[dict[str, Any]]:
    out = []
    for i in range(n):
        yaw = 0.01 * i
        out.append(
            {
                "header": _header(i, "odom"),
                "child_frame_id": "base_link" if i % 2 else "b",
                "pose": {
                    "pose": {
                        "position": {"x": 1.5 * i, "y": -0.25 * i, "z": 0.0},
                        "orientation": {
                            "x": 0.0,
                            "y": 0.0,
                            "z": math.sin(yaw / 2),
                            "w": math.cos(yaw / 2),
                        },
                    },
                    "covariance": [0.0] * 36,
                },
                "twist": {
                    "twist": {
                        "linear": {"x": 10.0 + 0.5 * i, "y": 0.0, "z": 0.0},
                        "angular": {"x": 0.0, "y": 0.0, "z": 0.02 * i},
                    },
                    "covariance": [0.0] * 36,
                },
            }
        )
    return out


def poses(n: int, cov: bool) -> list[dict[str, Any]]:
    out = []
    for i in range(n):
        pose = {
            "position": {"x": 3.0 * i, "y": 100.0 - i, "z": 1.0},
            "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
        }
        if cov:
            c = [0.0] * 36
            c[0], c[7] = 0.25, 0.25
            out.append({"header": _header(i, "map"), "pose": {"pose": pose, "covariance": c}})
        else:
            out.append({"header": _header(i, "m"), "pose": pose})
    return out


def imus(n: int, level: bool, ax0: float = 5.0) -> list[dict[str, Any]]:
    """Level: x reads ax0 + 0.01·i (odoms() accelerates at 5 m/s²), z gravity; else rotated."""
    g = {"x": ax0, "y": 0.0, "z": 9.81} if level else {"x": 0.0, "y": 9.81, "z": 0.3}
    return [
        {
            "header": _header(i, "imu"),
            "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
            "orientation_covariance": [0.0] * 9,
            "angular_velocity": {"x": 0.0, "y": 0.0, "z": 0.1},
            "angular_velocity_covariance": [0.0] * 9,
            "linear_acceleration": {**g, "x": g["x"] + 0.01 * i} if level else g,
            "linear_acceleration_covariance": [0.0] * 9,
        }
        for i in range(n)
    ]


def _content(path: Path) -> _mcap_io.McapContent:
    return _mcap_io.read_mcap_content(path, [ros2.ros2_factory], aux=True)


def test_navsatfix_round_trip(tmp_path: Path) -> None:
    msgs = fixes(40)
    p = write_ros2(tmp_path / "f.mcap", {"/gps/fix": ("sensor_msgs/msg/NavSatFix", msgs)})
    g = _content(p).columns["gnss"]
    np.testing.assert_array_equal(g["lat_deg"], [m["latitude"] for m in msgs])
    np.testing.assert_array_equal(g["lon_deg"], [m["longitude"] for m in msgs])
    np.testing.assert_array_equal(g["alt_m"], [m["altitude"] for m in msgs])
    assert g["valid"].tolist() == [i != 5 for i in range(40)]
    h = g["h_acc_m"]
    assert h[0] == pytest.approx(math.sqrt((4.0 + 9.0) / 2))  # sqrt of the mean E/N variance
    assert np.isnan(h[7])  # covariance type UNKNOWN
    assert g["stamp_ns"][3] == T0 + 300_000_007
    assert g["t_ns"][3] == T0 + 301_000_000


@pytest.mark.parametrize("one_size", [False, True])
def test_odometry_round_trip(tmp_path: Path, one_size: bool) -> None:
    """Messages of varying sizes (fields gathered by offset) and of one size (fields read
    as a strided view) decode alike."""
    msgs = odoms(30)
    if one_size:
        for m in msgs:
            m["child_frame_id"] = "base_link"
    p = write_ros2(tmp_path / "o.mcap", {"/odom": ("nav_msgs/msg/Odometry", msgs)})
    o = _content(p).columns["odometry"]
    np.testing.assert_array_equal(o["speed_mps"], [10.0 + 0.5 * i for i in range(30)])
    np.testing.assert_array_equal(o["yaw_rate_rps"], [0.02 * i for i in range(30)])
    np.testing.assert_array_equal(o["x_m"], [1.5 * i for i in range(30)])
    np.testing.assert_array_equal(o["y_m"], [-0.25 * i for i in range(30)])
    np.testing.assert_allclose(o["yaw_rad"], [0.01 * i for i in range(30)], atol=1e-12)


@pytest.mark.parametrize("cov", [True, False])
def test_pose_round_trip_feeds_lidar_or_truth(tmp_path: Path, cov: bool) -> None:
    ty = "geometry_msgs/msg/PoseWithCovarianceStamped" if cov else "geometry_msgs/msg/PoseStamped"
    p = write_ros2(
        tmp_path / "p.mcap",
        {"/localizer/pose": (ty, poses(12, cov)), "/ground_truth/pose": (ty, poses(12, cov))},
    )
    cols = _content(p).columns
    np.testing.assert_array_equal(cols["lidar"]["x_m"], [3.0 * i for i in range(12)])
    np.testing.assert_array_equal(cols["lidar"]["y_m"], [100.0 - i for i in range(12)])
    np.testing.assert_array_equal(cols["truth"]["x_m"], cols["lidar"]["x_m"])
    if cov:
        np.testing.assert_allclose(cols["lidar"]["h_acc_m"], 0.5)


def test_imu_round_trip_and_accel_only_from_a_verified_imu(tmp_path: Path) -> None:
    base = {
        "/odom": ("nav_msgs/msg/Odometry", odoms(20)),  # speed 10 + 0.5·i at 10 Hz: 5 m/s²
        "/fix": ("sensor_msgs/msg/NavSatFix", fixes(20)),
    }
    p = write_ros2(tmp_path / "l.mcap", {**base, "/imu": ("sensor_msgs/msg/Imu", imus(20, True))})
    imu = _content(p).columns["_imu"]
    np.testing.assert_allclose(imu["ax_mps2"], [5.0 + 0.01 * i for i in range(20)])
    assert imu["az_mps2"][0] == 9.81
    log = readers.open_log(p)
    # same log times for IMU and odometry; a straight line is its own least-squares smoothing
    np.testing.assert_allclose(log["odometry"].f("accel_mps2"), [5.0 + 0.01 * i for i in range(20)])
    assert "mounting verified" in str(log.meta.extra["imu"])
    q = write_ros2(tmp_path / "r.mcap", {**base, "/imu": ("sensor_msgs/msg/Imu", imus(20, False))})
    log2 = readers.open_log(q)
    assert "accel_mps2" not in log2["odometry"]
    assert "not mounted level" in str(log2.meta.extra["imu"])
    # level, but reading 0.3 m/s² while the speed rises at 5 m/s²: not used
    w = write_ros2(
        tmp_path / "w.mcap", {**base, "/imu": ("sensor_msgs/msg/Imu", imus(20, True, 0.3))}
    )
    log3 = readers.open_log(w)
    assert "accel_mps2" not in log3["odometry"]
    assert "disagrees with the derivative of the logged speed" in str(log3.meta.extra["imu"])


def test_ros2_log_reads_as_2d_enu_from_the_first_valid_fix(tmp_path: Path) -> None:
    p = write_ros2(
        tmp_path / "d.mcap",
        {
            "/odom": ("nav_msgs/msg/Odometry", odoms(20)),
            "/fix": ("sensor_msgs/msg/NavSatFix", fixes(20)),
            "/rtk/fix": ("sensor_msgs/msg/NavSatFix", fixes(20)),
        },
    )
    log = readers.open_log(p)
    assert log.frame == "2d"
    assert log.meta.geo_origin == (ORIGIN[0], ORIGIN[1], ORIGIN[2])
    assert log.meta.channel_map == {"odometry": "/odom", "gnss": "/fix", "truth": "/rtk/fix"}
    g = log["gnss"]
    assert g["x_m"][0] == pytest.approx(0.0, abs=1e-9)
    # 2e-5 deg of longitude at 48.137 N: N(φ)·cos φ·Δλ (WGS84), by hand
    a, e2 = 6378137.0, 6.69437999014e-3
    phi = math.radians(ORIGIN[0])
    n_rad = a / math.sqrt(1 - e2 * math.sin(phi) ** 2)
    assert g["x_m"][1] == pytest.approx(n_rad * math.cos(phi) * math.radians(2e-5), abs=0.005)
    assert len(log["truth"]) == 19  # the no-fix row is not a truth sample


def test_header_time_from_the_mapping(tmp_path: Path) -> None:
    p = write_ros2(tmp_path / "h.mcap", {"/odom": ("nav_msgs/msg/Odometry", odoms(5))})
    log = readers.open_log(p, mapping=parse_mapping({"log": {"time": "header"}}))
    assert log["odometry"].t_ns[2] == T0 + 200_000_007
    assert readers.open_log(p)["odometry"].t_ns[2] == T0 + 201_000_000


def test_mapping_moves_a_topic_to_another_channel(tmp_path: Path) -> None:
    p = write_ros2(
        tmp_path / "m.mcap",
        {
            "/odom": ("nav_msgs/msg/Odometry", odoms(10)),
            "/a": ("sensor_msgs/msg/NavSatFix", fixes(10)),
            "/b": ("sensor_msgs/msg/NavSatFix", fixes(10)),
        },
    )
    lm = parse_mapping({"channels": {"gnss": {"topic": "/b"}, "truth": {"topic": "/a"}}})
    assert isinstance(lm, LogMapping)
    log = readers.open_log(p, mapping=lm)
    assert log.meta.channel_map["gnss"] == "/b"
    assert log.meta.channel_map["truth"] == "/a"


def test_unneeded_schemas_are_counted_and_damaged_payloads_skipped(tmp_path: Path) -> None:
    from mcap.writer import Writer

    p = tmp_path / "x.mcap"
    good = write_ros2(tmp_path / "g.mcap", {"/odom": ("nav_msgs/msg/Odometry", odoms(6))})
    payloads = [rec for rec in _payloads(good)]
    with p.open("wb") as fh:
        w = Writer(fh)
        w.start(profile="ros2", library="test")
        sid = w.register_schema(
            "nav_msgs/msg/Odometry", "ros2msg", ros2.MSGDEFS["nav_msgs/msg/Odometry"].encode()
        )
        cid = w.register_channel("/odom", "cdr", sid)
        sid2 = w.register_schema("sensor_msgs/msg/Image", "ros2msg", b"uint8[] data")
        cid2 = w.register_channel("/camera", "cdr", sid2)
        for i, data in enumerate(payloads):
            if i == 2:
                data = data[:40]  # truncated payload
            if i == 4:
                data = b"\x00\x00" + data[2:]  # big-endian marker
            w.add_message(cid, log_time=T0 + i, data=data, publish_time=T0 + i)
            w.add_message(cid2, log_time=T0 + i, data=b"\x00\x01\x00\x00", publish_time=T0 + i)
        w.finish()  # type: ignore[no-untyped-call]
    log = readers.open_log(p)
    assert len(log["odometry"]) == 4
    assert log.meta.extra["undecoded_topics"] == {"/camera": 6}
    skipped = [q for q in log.quality if q.kind == "skipped"]
    assert skipped[0].count == 2


def _payloads(path: Path) -> list[bytes]:
    from mcap.reader import make_reader

    with path.open("rb") as fh:
        return [m.data for _, _, m in make_reader(fh).iter_messages()]


def test_truncated_ros2_file_is_salvaged(tmp_path: Path) -> None:
    from mcap.writer import CompressionType
    from mcap_ros2.writer import Writer as W

    p = tmp_path / "t.mcap"
    with p.open("wb") as fh, W(fh, chunk_size=4096, compression=CompressionType.ZSTD) as w:
        s1 = w.register_msgdef("nav_msgs/msg/Odometry", ros2.MSGDEFS["nav_msgs/msg/Odometry"])
        for i, m in enumerate(odoms(400)):
            w.write_message("/odom", s1, m, log_time=T0 + i * 10**8, publish_time=T0, sequence=i)
    data = p.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    log = readers.open_log(cut)
    assert 100 < len(log["odometry"]) < 400
    np.testing.assert_array_equal(log["odometry"]["x_m"], 1.5 * np.arange(len(log["odometry"])))
    assert any(q.kind == "corruption" for q in log.quality)
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(data[:8] + b"\xff" * 64)
    with pytest.raises(InputError, match=r"damaged beyond use|no channel"):
        readers.open_log(junk)


def test_ros_type_and_truth_names() -> None:
    assert ros2.ros_type("sensor_msgs/NavSatFix") == "sensor_msgs/msg/NavSatFix"
    assert ros2.is_truth_topic("/ground_truth/odom")
    assert ros2.is_truth_topic("/gps_RTK/fix")
    assert ros2.is_truth_topic("/reference/pose")
    assert not ros2.is_truth_topic("/gps/fix")
