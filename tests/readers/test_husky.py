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


@pytest.mark.slow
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


def test_husky_energy_within_bounds_derived_from_the_odometry() -> None:
    """The recorded traction energy ∫max(P, 0) dt from the smoothed speed derivative (the IMU
    is not verified) lies between rolling + drag over the odometry's own distance (a lower
    bound: the net kinetic change over a drive from rest to rest is ~0) and that plus the
    kinetic energy gained on a 1 s moving average of the speed (an upper bound)."""
    from erl_audit.engine import audit

    log = readers.open_log(HUSKY)
    res = audit(log)
    assert str(res.manifest["energy_acceleration"]).startswith("the smoothed derivative")
    o = log["odometry"]
    t = (o.t_ns - o.t_ns[0]) / 1e9
    u = o.f("speed_mps")
    m, g, cr, k = 1800.0, 9.81, 0.010, 0.5 * 1.2 * 0.66
    dt = np.diff(t)
    roll = m * g * cr * float(np.sum(0.5 * (u[1:] + u[:-1]) * dt))
    drag = k * float(np.sum(0.5 * (u[1:] ** 3 + u[:-1] ** 3) * dt))
    us = np.convolve(u, np.ones(11) / 11, mode="same")
    d_ke = np.diff(0.5 * m * us**2)
    gained = float(np.sum(d_ke[d_ke > 0]))
    (ap,) = res.approaches
    e = ap.recorded.energy_traction_kj * 1e3
    assert (roll + drag) / 1e3 == pytest.approx(63.50, abs=0.05)  # 358.9 m
    assert roll + drag <= e <= roll + drag + gained  # 63.5 kJ ≤ E ≤ 73.3 kJ
