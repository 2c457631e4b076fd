"""Routes: WGS84 -> ENU by hand, along-track projection to the centimetre, GeoJSON loading."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import orjson
import pytest

import readers
from erl_audit.errors import InputError
from erl_audit.model import Route
from readers import routes
from readers.frame import finish_channels

A, E2 = 6378137.0, 6.69437999014e-3
LAT0, LON0 = 42.376, -71.147


def _radii(lat_deg: float) -> tuple[float, float]:
    s = math.sin(math.radians(lat_deg))
    n = A / math.sqrt(1 - E2 * s * s)
    m = A * (1 - E2) / (1 - E2 * s * s) ** 1.5
    return n, m


def test_wgs84_to_enu_against_a_hand_computed_short_baseline() -> None:
    # 0.001 deg north and 0.001 deg east of the origin: north = M(φ_mid)·Δφ, east = N·cos φ·Δλ
    n0, _ = _radii(LAT0)
    _, m_mid = _radii(LAT0 + 0.0005)
    e, n, _ = routes.wgs84_to_enu(
        [LAT0 + 0.001, LAT0], [LON0, LON0 + 0.001], [0.0, 0.0], (LAT0, LON0, 0.0)
    )
    assert n[0] == pytest.approx(m_mid * math.radians(0.001), abs=0.01)  # 111.08 m
    assert n[0] == pytest.approx(111.08, abs=0.01)
    assert e[1] == pytest.approx(n0 * math.cos(math.radians(LAT0)) * math.radians(0.001), abs=0.01)
    assert e[1] == pytest.approx(82.36, abs=0.01)
    lat, _lon, _ = routes.enu_to_wgs84(e, n, [0.0, 0.0], (LAT0, LON0, 0.0))
    np.testing.assert_allclose(lat, [LAT0 + 0.001, LAT0], atol=1e-9)


def test_projection_on_a_known_polyline() -> None:
    line = np.array([[0.0, 0.0], [100.0, 0.0], [100.0, 50.0], [40.0, 130.0]])
    pts = np.array(
        [
            [37.25, 1.5],
            [101.0, 20.0],
            [-4.0, 0.5],
            [70.0, 90.0],
            [40.0 - 0.6, 130.0 + 0.8],
            [np.nan, 1.0],
        ]
    )
    pr = routes.project(pts, line)
    # third segment: from (100, 50) along (-0.6, 0.8); (70, 90) lies on it 50 m in
    np.testing.assert_allclose(pr.s_m[:5], [37.25, 120.0, -4.0, 200.0, 251.0], atol=0.005)
    np.testing.assert_allclose(pr.lateral_m[:5], [1.5, -1.0, 0.5, 0.0, 0.0], atol=0.005)
    assert pr.off_route.tolist() == [False, False, True, False, True, False]
    assert np.isnan(pr.s_m[5])


def _route_file(tmp_path: Path) -> Path:
    # a straight lane due east from the origin, 0.003 deg of longitude long (246.5 m)
    doc = {
        "type": "FeatureCollection",
        "features": [
            {
                "type": "Feature",
                "properties": {"name": "lane 1"},
                "geometry": {
                    "type": "LineString",
                    "coordinates": [[LON0, LAT0], [LON0 + 0.003, LAT0]],
                },
            },
            {
                "type": "Feature",
                "properties": {"signal_group": 2, "intersection_id": 12101, "name": "bar A"},
                "geometry": {"type": "Point", "coordinates": [LON0 + 0.002, LAT0 + 0.00001]},
            },
        ],
    }
    p = tmp_path / "route.geojson"
    p.write_bytes(orjson.dumps(doc))
    return p


def test_load_route_places_stop_bars_along_the_centerline(tmp_path: Path) -> None:
    r = routes.load_route(_route_file(tmp_path))
    assert isinstance(r, routes.GeoRoute)
    assert r.origin == (LAT0, LON0, 0.0)
    (bar,) = r.stop_bars
    assert bar.signal_group == 2 and bar.intersection_id == 12101 and bar.name == "bar A"
    n0, _ = _radii(LAT0)
    # the line is (almost) a parallel; its chord differs from the arc by far less than 1 cm
    assert bar.s_m == pytest.approx(
        n0 * math.cos(math.radians(LAT0)) * math.radians(0.002), abs=0.01
    )


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b'{"type": "Polygon", "coordinates": []}', "not GeoJSON"),
        (b"{", "not valid JSON"),
        (
            orjson.dumps({"type": "LineString", "coordinates": [[LAT0, 200.0], [0, 0]]}),
            "outside WGS84",
        ),
    ],
)
def test_bad_route_files(tmp_path: Path, content: bytes, message: str) -> None:
    bad = tmp_path / "bad.geojson"
    bad.write_bytes(content)
    with pytest.raises(InputError, match=message):
        routes.load_route(bad)


def test_a_route_of_stop_bars_only(tmp_path: Path) -> None:
    one_d = tmp_path / "bars.geojson"
    one_d.write_bytes(
        orjson.dumps(
            {
                "type": "FeatureCollection",
                "features": [
                    {
                        "type": "Feature",
                        "geometry": None,
                        "properties": {"s_m": 250.0, "signal_group": 1},
                    }
                ],
            }
        )
    )
    r = routes.load_route(one_d)
    assert type(r) is Route and r.stop_bars[0].s_m == 250.0


def test_route_makes_positions_along_track_and_reports_off_route(tmp_path: Path) -> None:
    route = routes.load_route(_route_file(tmp_path))
    t = np.arange(5, dtype=np.int64) * 10**9
    gnss = {
        "t_ns": t,
        "lat_deg": np.array([LAT0, LAT0, LAT0 + 0.0002, LAT0, LAT0]),
        "lon_deg": LON0 + np.array([0.0, 0.001, 0.001, 0.002, 0.004]),
        "valid": np.ones(5, bool),
    }
    odo = {"t_ns": t, "speed_mps": np.full(5, 10.0)}
    cols, origin, extra, quality = finish_channels(
        {"gnss": gnss, "odometry": odo}, route=route, mapping=None
    )
    assert isinstance(route, routes.GeoRoute) and origin == route.origin
    s = cols["gnss"]["s_m"]
    n0, _ = _radii(LAT0)
    per = n0 * math.cos(math.radians(LAT0)) * math.radians(0.001)
    np.testing.assert_allclose(s[[0, 1, 3]], [0.0, per, 2 * per], atol=0.01)
    assert "x_m" not in cols["gnss"]
    proj = extra["route_projection"]["gnss"]  # type: ignore[index]
    assert proj["off_route"] == 2  # 22 m to the side, and past the end of the lane
    (q,) = quality
    assert q.kind == "off_route" and q.count == 2 and q.t_start_ns == 2 * 10**9


def test_open_log_with_a_route_file(tmp_path: Path) -> None:
    from tests.readers.test_ros2 import fixes, odoms, write_ros2

    p = write_ros2(
        tmp_path / "d.mcap",
        {
            "/odom": ("nav_msgs/msg/Odometry", odoms(10)),
            "/fix": ("sensor_msgs/msg/NavSatFix", fixes(10)),
        },
    )
    route = _route_file(tmp_path)
    log = readers.open_log(p, route=route)
    assert log.frame == "1d"
    assert log.stop_bars()[0].signal_group == 2
    assert "s_m" in log["gnss"]
