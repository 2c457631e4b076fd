"""Routes carried by the log (DESIGN §7): an MCAP attachment or metadata record holding
GeoJSON is used without --route and the manifest says so; a named route that is missing is a
data_quality finding; the stated origin altitude is honoured; a route the drive never comes
near is major."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import orjson
import pytest

import readers
from erl_audit.engine import audit
from readers import routes
from tests.readers.test_ros2 import fixes, odoms, write_ros2

LAT0, LON0, ALT0 = 48.137, 11.575, 2000.0
A, E2 = 6378137.0, 6.69437999014e-3


def _north_m_per_deg(lat: float, alt: float) -> float:
    """Metres per degree of latitude at altitude alt (meridian radius M + h)."""
    s = math.sin(math.radians(lat))
    m = A * (1 - E2) / (1 - E2 * s * s) ** 1.5
    return float((m + alt) * math.radians(1.0))


def _route(origin: object | None, *, bar_dlat: float = 0.004, alt: float | None = ALT0) -> bytes:
    """A lane due north from (LAT0, LON0), 0.01° (≈1.1 km) long, a stop bar bar_dlat° in."""
    z = [] if alt is None else [alt]
    line: dict[str, Any] = {
        "type": "Feature",
        "properties": {},
        "geometry": {
            "type": "LineString",
            "coordinates": [[LON0, LAT0, *z], [LON0, LAT0 + 0.01, *z]],
        },
    }
    bar = {
        "type": "Feature",
        "properties": {"signal_group": 4},
        "geometry": {"type": "Point", "coordinates": [LON0, LAT0 + bar_dlat, *z]},
    }
    doc: dict[str, Any] = {"type": "FeatureCollection", "features": [line, bar]}
    if origin is not None:
        doc["origin"] = origin
    return orjson.dumps(doc)


def _drive(n: int = 50, dlat: float = 1e-4, alt: float = ALT0, dlon: float = 0.0) -> dict[str, Any]:
    """Fixes due north every 0.1 s (dlat° per fix), at altitude alt, and odometry."""
    fx = fixes(n)
    for i, f in enumerate(fx):
        f["latitude"] = LAT0 + dlat * i
        f["longitude"] = LON0 + dlon
        f["altitude"] = alt
        f["status"]["status"] = 1
    od = odoms(n)
    return {
        "/odom": ("nav_msgs/msg/Odometry", od),
        "/fix": ("sensor_msgs/msg/NavSatFix", fx),
    }


def test_attached_route_is_used_and_the_manifest_says_so(tmp_path: Path) -> None:
    p = write_ros2(
        tmp_path / "a.mcap",
        _drive(),
        attachments={"route.geojson": _route({"lat": LAT0, "lon": LON0, "alt": ALT0})},
    )
    log = readers.open_log(p)
    assert log.frame == "1d"
    assert log.meta.extra["route_source"] == "MCAP attachment 'route.geojson'"
    assert log.meta.extra["origin_altitude"] == "2000.00 m, as the route states"
    assert log.meta.geo_origin == (LAT0, LON0, ALT0)
    (bar,) = log.stop_bars()
    assert bar.signal_group == 4
    # the bar 0.004° north: (M + h)·Δφ, at the stated 2000 m
    assert bar.s_m == pytest.approx(0.004 * _north_m_per_deg(LAT0 + 0.002, ALT0), abs=0.01)
    # fix 40 is exactly at the bar (0.004° north, same altitude): at the bar's s, to 1 mm
    assert float(log["gnss"].f("s_m")[40]) == pytest.approx(bar.s_m, abs=1e-3)
    man = audit(log).manifest
    assert man["frame"] == "1d"
    assert man["extra"]["route_source"] == "MCAP attachment 'route.geojson'"  # type: ignore[index]


def test_origin_spellings(tmp_path: Path) -> None:
    for origin in (
        [LAT0, LON0, ALT0],
        {"latitude": LAT0, "longitude": LON0, "altitude": ALT0},
        {"lat_deg": LAT0, "lon_deg": LON0, "alt_m": ALT0},
    ):
        r = routes.parse_route(_route(origin), "test route")
        assert isinstance(r, routes.GeoRoute)
        assert (r.origin, r.alt_given) == ((LAT0, LON0, ALT0), True)
    # on the line's properties instead of the collection
    doc = orjson.loads(_route(None))
    doc["features"][0]["properties"]["origin"] = {"lat": LAT0, "lon": LON0, "alt": 12.5}
    r = routes.parse_route(orjson.dumps(doc), "test route")
    assert isinstance(r, routes.GeoRoute) and r.origin == (LAT0, LON0, 12.5)


def test_route_without_altitude_takes_the_first_fix(tmp_path: Path) -> None:
    p = write_ros2(
        tmp_path / "b.mcap",
        _drive(alt=ALT0),
        metadata={"map": {"route": _route([LAT0, LON0], alt=None).decode()}},
    )
    log = readers.open_log(p)
    assert log.meta.extra["route_source"] == "MCAP metadata 'map' key 'route'"
    assert log.meta.extra["origin_altitude"] == (
        "2000.00 m, from the first valid GNSS fix (the route states none)"
    )
    assert log.meta.geo_origin == (LAT0, LON0, ALT0)
    (bar,) = log.stop_bars()
    # the 2-D route lies at the origin's altitude: the fix at the bar has the bar's s
    assert float(log["gnss"].f("s_m")[40]) == pytest.approx(bar.s_m, abs=1e-3)


def test_named_route_missing_is_a_finding(tmp_path: Path) -> None:
    p = write_ros2(
        tmp_path / "c.mcap", _drive(), metadata={"drive": {"route_file": "lane.geojson"}}
    )
    log = readers.open_log(p)
    assert log.frame == "2d"
    (q,) = [q for q in log.quality if q.kind == "route_missing"]
    assert q.severity == "major" and "'lane.geojson'" in q.detail
    res = audit(log)
    assert res.verdict == "REVIEW"
    # beside the log, the named file is found and used
    (tmp_path / "lane.geojson").write_bytes(_route([LAT0, LON0, ALT0]))
    log = readers.open_log(p)
    assert log.frame == "1d" and not [q for q in log.quality if q.kind == "route_missing"]
    assert log.meta.extra["route_source"] == "MCAP metadata 'drive' key 'route_file': lane.geojson"


def test_route_the_drive_never_comes_near_is_major(tmp_path: Path) -> None:
    # the drive runs parallel to the lane 0.001° of longitude east: ~74 m to the side
    p = write_ros2(tmp_path / "d.mcap", _drive(dlon=0.001))
    rf = tmp_path / "r.geojson"
    rf.write_bytes(_route([LAT0, LON0, ALT0]))
    log = readers.open_log(p, route=rf)
    (q,) = [q for q in log.quality if q.kind == "off_route"]
    assert q.severity == "major" and q.count == 50
    east = 0.001 * math.radians(1) * A / math.sqrt(1 - E2 * math.sin(math.radians(LAT0)) ** 2)
    assert f"median {east * math.cos(math.radians(LAT0)):.0f} m" in q.detail  # 74 m
    assert log.meta.extra["route_source"] == f"--route {rf}"
