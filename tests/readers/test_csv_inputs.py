"""CSV inputs as people write them (DESIGN §2, §7): lat_deg/lon_deg in the native CSV; a
metadata.json route given as a path relative to the folder; GNSS and speed-only odometry
without a route audited along a path built from the smoothed GNSS trace."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import orjson
import pytest

from erl_audit.engine import audit
from erl_audit.errors import InputError
from readers import routes
from readers.native_csv import read_csv

LAT0, LON0 = 42.376, -71.147
A, E2 = 6378137.0, 6.69437999014e-3
T0 = 1_767_225_600_000_000_000
NS = 1_000_000_000


def _north_m_per_deg(lat: float) -> float:
    s = math.sin(math.radians(lat))
    return float(A * (1 - E2) / (1 - E2 * s * s) ** 1.5 * math.radians(1.0))


def _folder(tmp_path: Path, n: int = 101, dlat: float = 1e-5, meta: object = None) -> Path:
    """10 Hz: fixes dlat° north per step, odometry at the matching speed (speed only)."""
    root = tmp_path / "log"
    root.mkdir()
    t = T0 + np.arange(n, dtype=np.int64) * NS // 10
    v = dlat * _north_m_per_deg(LAT0 + dlat * n / 2) * 10  # m/s
    rows = "\n".join(f"{t[i]},{LAT0 + dlat * i:.9f},{LON0:.9f}" for i in range(n))
    (root / "gnss.csv").write_text(f"t_ns,lat_deg,lon_deg\n{rows}\n", encoding="utf-8")
    rows = "\n".join(f"{t[i]},{v!r}" for i in range(n))
    (root / "odometry.csv").write_text(f"t_ns,speed_mps\n{rows}\n", encoding="utf-8")
    if meta is not None:
        (root / "metadata.json").write_bytes(orjson.dumps(meta))
    return root


def _route(path: Path) -> None:
    doc = {
        "type": "FeatureCollection",
        "origin": {"lat": LAT0, "lon": LON0, "alt": 0.0},
        "features": [
            {
                "type": "Feature",
                "properties": {},
                "geometry": {
                    "type": "LineString",
                    "coordinates": [[LON0, LAT0], [LON0, LAT0 + 0.002]],
                },
            },
            {
                "type": "Feature",
                "properties": {"signal_group": 1},
                "geometry": {"type": "Point", "coordinates": [LON0, LAT0 + 0.0008]},
            },
        ],
    }
    path.write_bytes(orjson.dumps(doc))


def test_native_csv_reads_lat_lon(tmp_path: Path) -> None:
    root = _folder(tmp_path)
    _route(root / "route.geojson")
    log = read_csv(root, route=routes.load_route(root / "route.geojson"))
    assert log.frame == "1d"
    assert log.meta.geo_origin == (LAT0, LON0, 0.0)
    assert log.meta.extra["route_source"] == f"--route {root / 'route.geojson'}"
    # along the lane due north: fix k is k·1e-5° north, (M + 0)·Δφ metres
    step = 1e-5 * _north_m_per_deg(LAT0)
    np.testing.assert_allclose(log["gnss"].f("s_m")[:3], [0.0, step, 2 * step], atol=2e-3)


def test_metadata_route_as_a_relative_path(tmp_path: Path) -> None:
    root = _folder(tmp_path, meta={"log_id": "walk", "route": "maps/route.geojson"})
    (root / "maps").mkdir()
    _route(root / "maps" / "route.geojson")
    log = read_csv(root)
    assert log.meta.extra["route_source"] == "metadata.json route 'maps/route.geojson'"
    (bar,) = log.stop_bars()
    assert bar.s_m == pytest.approx(0.0008 * _north_m_per_deg(LAT0 + 0.0004), abs=0.01)
    res = audit(log)
    (ap,) = res.approaches
    # the vehicle passes fix 80 (0.0008° north) at 8.0 s: it crossed the bar, clearance < 0
    assert ap.recorded.clearance_m == pytest.approx(
        bar.s_m - 100 * 1e-5 * _north_m_per_deg(LAT0), abs=0.05
    )


def test_metadata_route_missing_is_a_finding(tmp_path: Path) -> None:
    root = _folder(tmp_path, meta={"route": "route.geojson"})
    log = read_csv(root)
    (q,) = [q for q in log.quality if q.kind == "route_missing"]
    assert q.severity == "major" and "'route.geojson'" in q.detail
    assert audit(log).verdict == "REVIEW"


def test_gnss_and_speed_only_run_along_the_gnss_path(tmp_path: Path) -> None:
    root = _folder(tmp_path)
    log = read_csv(root)
    assert log.frame == "1d"
    src = str(log.meta.extra["route_source"])
    assert src.startswith("a path built from the smoothed GNSS trace (101 fixes, 111 m")
    # a straight trace: the path is the line itself, extended 20 m before the first fix
    step = 1e-5 * _north_m_per_deg(LAT0)
    s = log["gnss"].f("s_m")
    np.testing.assert_allclose(s - s[0], np.arange(101) * step, atol=1e-3)
    assert s[0] == pytest.approx(20.0, abs=1e-6)
    res = audit(log)
    assert res.manifest["belief_source"] == "dead_reckoned"
    # the speed matches the fixes: trust stays at its maximum; nothing above minor
    assert res.verdict == "PASS"


def test_gnss_standing_still_stops_with_a_sentence(tmp_path: Path) -> None:
    root = _folder(tmp_path, dlat=1e-8)  # 0.1 m in all: no path can be built
    with pytest.raises(InputError, match="odometry has no pose") as info:
        audit(read_csv(root))
    assert "\n" not in str(info.value)
