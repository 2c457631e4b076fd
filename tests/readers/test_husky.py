"""The real Husky recording (ROS 2 MCAP), audited end to end with no mapping file."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import readers
from erl_audit.app.cli import main
from tests.real_data import real

HUSKY = real("husky_ros2", "husky_parking_lot.mcap")

pytestmark = pytest.mark.skipif(
    not HUSKY.is_file(), reason="shared/data/real/husky_ros2 is not present"
)


def test_husky_reads_without_a_mapping() -> None:
    log = readers.open_log(HUSKY)
    assert log.frame == "2d"
    assert len(log["gnss"]) == 989
    assert len(log["odometry"]) == 3952
    assert log["gnss"]["valid"].all()
    np.testing.assert_allclose(log["gnss"]["h_acc_m"][0], 0.9)  # sqrt(0.81)
    lat, lon, _ = log.meta.geo_origin or (0.0, 0.0, 0.0)
    assert lat == pytest.approx(42.375812) and lon == pytest.approx(-71.147394667)
    assert log.meta.channel_map == {"odometry": "/husky_velocity_controller/odom", "gnss": "/fix"}
    assert "not mounted level" in str(log.meta.extra["imu"])  # the IMU is mounted rotated
    assert float(np.max(log["odometry"]["speed_mps"])) == pytest.approx(1.02, abs=0.01)


def test_husky_audit_end_to_end(tmp_path: Path) -> None:
    out = tmp_path / "husky"
    code = main(["audit", str(HUSKY), "-o", str(out)])
    assert code in (0, 1)
    folder = out / "husky_parking_lot"
    assert (folder / "report.html").stat().st_size > 10_000
    assert (folder / "audit.rrd").stat().st_size > 10_000
    doc = json.loads((folder / "audit.json").read_text(encoding="utf-8"))
    man = doc["manifest"]
    assert man["frame"] == "2d" and man["belief_source"] == "aligned_odometry"
    assert man["input"]["rows"] == {"gnss": 989, "odometry": 3952}
    fit = man["alignment"]
    assert fit["rms_m"] == pytest.approx(0.905, abs=0.01)  # the SE(2) fit over the first 30 m
    assert fit["distance_m"] == pytest.approx(30.1, abs=0.2)
    assert fit["fixes_used"] == 80
    (ap,) = doc["approaches"]
    ticks = ap["ticks"][1] - ap["ticks"][0]
    assert ticks * 0.1 == pytest.approx(395.3, abs=0.2)  # the trust timeline spans the drive
    assert ap["min_tau"] == pytest.approx(0.276, abs=0.005)
    assert ap["revocation_s"] == pytest.approx(308.2, abs=0.1)  # the odometry drift revokes
