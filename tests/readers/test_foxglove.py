"""foxglove LocationFix / PoseInFrame: protobuf (mcap_protobuf writer) and JSON round trips."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import orjson
import pytest
from foxglove_schemas_protobuf.LocationFix_pb2 import LocationFix
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from mcap.writer import Writer
from mcap_protobuf.writer import Writer as PbWriter

from readers import _mcap_io, foxglove
from readers.frame import finish_channels

T0 = 1_700_000_000_000_000_000
N = 25


def _fix(i: int) -> LocationFix:
    m = LocationFix(latitude=37.0 + 1e-5 * i, longitude=-122.0 - 1e-5 * i, altitude=10.0 + i)
    m.timestamp.FromNanoseconds(T0 + i * 10**8 + 3)
    m.position_covariance.extend([1.0, 0, 0, 0, 9.0, 0, 0, 0, 4.0])
    m.position_covariance_type = (
        LocationFix.PositionCovarianceType.DIAGONAL_KNOWN
        if i
        else LocationFix.PositionCovarianceType.UNKNOWN
    )
    return m


def _pose(i: int) -> PoseInFrame:
    m = PoseInFrame(frame_id="map")
    m.timestamp.FromNanoseconds(T0 + i * 10**8)
    m.pose.position.x = 2.0 * i
    m.pose.position.y = -1.0 * i
    m.pose.orientation.z = math.sin(0.2)
    m.pose.orientation.w = math.cos(0.2)
    return m


def test_protobuf_round_trip(tmp_path: Path) -> None:
    p = tmp_path / "pb.mcap"
    with p.open("wb") as fh, PbWriter(fh) as w:
        for i in range(N):
            w.write_message("/gnss", _fix(i), log_time=T0 + i * 10**8, publish_time=T0)
            w.write_message(
                "/localization/pose", _pose(i), log_time=T0 + i * 10**8, publish_time=T0
            )
            w.write_message("/truth/pose", _pose(i), log_time=T0 + i * 10**8, publish_time=T0)
    cols = _mcap_io.read_mcap_content(p, [foxglove.foxglove_factory]).columns
    g = cols["gnss"]
    np.testing.assert_array_equal(g["lat_deg"], [37.0 + 1e-5 * i for i in range(N)])
    np.testing.assert_array_equal(g["lon_deg"], [-122.0 - 1e-5 * i for i in range(N)])
    np.testing.assert_array_equal(g["alt_m"], [10.0 + i for i in range(N)])
    assert np.isnan(g["h_acc_m"][0])
    assert g["h_acc_m"][1] == pytest.approx(math.sqrt(5.0))
    assert g["stamp_ns"][2] == T0 + 2 * 10**8 + 3
    lid = cols["lidar"]
    np.testing.assert_array_equal(lid["x_m"], [2.0 * i for i in range(N)])
    np.testing.assert_allclose(lid["yaw_rad"], 0.4)
    np.testing.assert_array_equal(cols["truth"]["y_m"], [-1.0 * i for i in range(N)])


def test_json_round_trip(tmp_path: Path) -> None:
    p = tmp_path / "js.mcap"
    with p.open("wb") as fh:
        w = Writer(fh)
        w.start(profile="", library="test")
        s1 = w.register_schema("foxglove.LocationFix", "jsonschema", b"{}")
        s2 = w.register_schema("foxglove.PoseInFrame", "jsonschema", b"{}")
        c1 = w.register_channel("/fix", "json", s1)
        c2 = w.register_channel("/pose", "json", s2)
        for i in range(N):
            fix = {
                "timestamp": {"sec": T0 // 10**9 + i, "nsec": 5},
                "frame_id": "gps",
                "latitude": 37.0 + 1e-5 * i,
                "longitude": -122.0,
                "altitude": 3.0,
                "position_covariance": [4.0, 0, 0, 0, 4.0, 0, 0, 0, 1.0],
                "position_covariance_type": 2,
            }
            pose = {
                "timestamp": {"sec": 1, "nsec": 0},
                "frame_id": "map",
                "pose": {
                    "position": {"x": i, "y": 2 * i, "z": 0},
                    "orientation": {"x": 0, "y": 0, "z": 0, "w": 1},
                },
            }
            w.add_message(c1, log_time=T0 + i * 10**9, data=orjson.dumps(fix), publish_time=T0)
            w.add_message(c2, log_time=T0 + i * 10**9, data=orjson.dumps(pose), publish_time=T0)
        w.add_message(c1, log_time=T0 + N * 10**9, data=b"[1, 2]", publish_time=T0)  # not an object
        w.finish()  # type: ignore[no-untyped-call]
    content = _mcap_io.read_mcap_content(p, [foxglove.foxglove_factory])
    cols, origin, _, _ = finish_channels(content.columns, route=None, mapping=None)
    assert len(cols["gnss"]["t_ns"]) == N
    np.testing.assert_allclose(cols["gnss"]["h_acc_m"], 2.0)
    assert cols["gnss"]["stamp_ns"][1] == T0 + 10**9 + 5
    np.testing.assert_array_equal(cols["lidar"]["x_m"], np.arange(N, dtype=float))
    assert origin == (37.0, -122.0, 3.0)
    assert cols["gnss"]["y_m"][1] == pytest.approx(1.1099, abs=0.01)  # 1e-5 deg of latitude
    assert [q.count for q in content.quality if q.kind == "skipped"] == [1]


def test_location_fix_json_numbers_of_every_kind() -> None:
    """Floats, integers, and what is not a number (a bool, a string, null, a missing field,
    a covariance of the wrong length) in one batch: floats and integers are their values,
    the rest NaN (by hand)."""
    import math

    import numpy as np

    from readers.foxglove import decode_location_fix_json

    msgs = [
        {
            "latitude": 48.5,
            "longitude": 11,
            "altitude": 500.25,
            "position_covariance": [4.0, 0, 0, 0, 9, 0, 0, 0, 16.0],
            "position_covariance_type": 2,
        },
        {
            "latitude": True,
            "longitude": "11.0",
            "altitude": None,
            "position_covariance": [1.0, 0.0],
            "position_covariance_type": 2,
        },
        {
            "longitude": 11.5,
            "position_covariance": [False, 0, 0, 0, 1.0, 0, 0, 0, 1.0],
            "position_covariance_type": 2,
        },
    ]
    cols = decode_location_fix_json([orjson.dumps(m) for m in msgs], np.arange(3, dtype=np.int64))
    assert repr(cols["lat_deg"].tolist()) == "[48.5, nan, nan]"
    assert repr(cols["lon_deg"].tolist()) == "[11.0, nan, 11.5]"
    assert repr(cols["alt_m"].tolist()) == "[500.25, nan, nan]"
    # h_acc = sqrt((var_e + var_n) / 2): sqrt(6.5); no covariance; NaN east variance
    assert repr(cols["h_acc_m"].tolist()) == f"[{math.sqrt(6.5)!r}, nan, nan]"
    assert cols["valid"].tolist() == [True, False, False]
