"""Each formula of monitor spec v1 against a case computed by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from erl_audit.config import AuditConfig
from erl_audit.energy import battery_energy_j, fallback_stop, power_w, traction_energy_j
from erl_audit.engine import audit
from erl_audit.monitor import d_stop, ema
from erl_audit.timeline import compute
from tests.erl_audit.conftest import NS, T0, const, make_log, secs, times

CFG = AuditConfig()


def test_two_sensors_mean_plus_gamma_std() -> None:
    # δ_gnss = 3 m, δ_lidar = 5 m: mean 4, population std 1
    log = make_log(belief=const(0.0), gnss=const(3.0), lidar=const(-5.0))
    for gamma in (1.0, 2.5):
        tl = compute(log, CFG.with_values(gamma=gamma)).timeline
        assert np.allclose(tl.f("r_pos_m"), 4.0 + gamma * 1.0)
        assert np.allclose(tl.f("delta_gnss_m"), 3.0)
        assert np.allclose(tl.f("delta_lidar_m"), 5.0)


def test_no_sensor_is_blackout_penalty() -> None:
    log = make_log(belief=const(0.0))
    tl = compute(log, CFG).timeline
    assert np.allclose(tl.f("r_pos_m"), 0.6 * 15.0)
    # trust under a pure blackout: exp(−κ) = 0.5488 > τ_safe: the configuration finding
    assert np.allclose(tl.f("tau"), math.exp(-0.6))
    kinds = [f.kind for f in audit(log, CFG).findings]
    assert "configuration" in kinds
    assert "configuration" not in [f.kind for f in audit(log, CFG.with_values(kappa=0.9)).findings]


def test_ema_step_response() -> None:
    alpha = 0.1
    r = np.concatenate([[0.0], np.ones(50)])
    out = ema(r, alpha)
    n = np.arange(51)
    assert np.allclose(out, 1 - (1 - alpha) ** n)
    assert out[0] == 0.0


def test_tau_is_one_half_at_sigma_ln2() -> None:
    r = 15.0 * math.log(2.0)
    log = make_log(belief=const(0.0), gnss=const(r))
    tl = compute(log, CFG).timeline
    assert np.allclose(tl.f("r_bar_m"), r)
    assert np.allclose(tl.f("tau"), 0.5)
    assert np.allclose(tl.f("bound_m"), r)


def test_tau_adm_at_margin_15_is_exp_minus_one() -> None:
    # standing still (u = 0, d_stop = 0) 15 m before a stop bar, no SPaT: the bar counts
    log = make_log(belief=const(0.0), lidar=const(0.0), bar_s_m=15.0)
    tl = compute(log, CFG).timeline
    assert np.allclose(tl.f("margin_m"), 15.0)
    assert np.allclose(tl.f("tau_adm"), math.exp(-1.0))
    assert np.all(tl["constraint"] == 1)
    assert np.allclose(tl.f("d_obs_m"), 15.0)


def test_d_stop() -> None:
    u = np.array([0.0, 8.6, 10.0])
    assert np.allclose(d_stop(u, CFG), [0.0, 8.6 * 2 + 8.6**2 / 5, 10 * 2 + 100 / 5])


def test_counterfactual_stop_travels_reaction_plus_braking() -> None:
    # constant 8.6 m/s, truth s = 8.6 t; a priority request from 3 s revokes authority
    u0 = 8.6
    tp = times(20.0, 10.0)
    active = secs(tp) >= 3.0
    log = make_log(
        duration_s=20.0,
        speed=u0,
        belief=lambda x: u0 * x,
        lidar=lambda x: u0 * x,
        extra={
            "truth": {"t_ns": times(20.0, 50.0), "s_m": u0 * secs(times(20.0, 50.0))},
            "priority": {"t_ns": tp, "active": active},
        },
        bar_s_m=400.0,
    )
    res = audit(log, CFG)
    ap = res.approaches[0]
    assert ap.revocation_ns is not None and ap.counterfactual is not None
    t_rev = (ap.revocation_ns - T0) / NS
    travelled = ap.counterfactual.rest_s_m - u0 * t_rev  # type: ignore[operator]
    assert travelled == pytest.approx(8.6 * 2 + 8.6**2 / 5, abs=1e-6)
    assert ap.counterfactual.clearance_m == pytest.approx(400.0 - u0 * t_rev - travelled, abs=1e-6)
    # the stop itself lasts u0 / a_dec
    assert ap.counterfactual.rest_ns is not None
    assert (ap.counterfactual.rest_ns - ap.revocation_ns) / NS == pytest.approx(
        2 + 8.6 / 2.5, abs=1e-6
    )


def test_fallback_stop_kinematics() -> None:
    st = fallback_stop(10.0, 8.6, CFG)
    assert st.rest_s_m == pytest.approx(10.0 + 8.6**2 / 5)
    assert st.duration_s == pytest.approx(8.6 / 2.5)
    assert st.s_m[-1] == pytest.approx(st.rest_s_m)
    assert st.u_mps[-1] == pytest.approx(0.0, abs=1e-12)


def test_traction_energy_constant_speed_is_road_load_times_distance() -> None:
    u = 8.6
    t = np.linspace(0.0, 10.0, 501)
    road_load = 1800 * 9.81 * 0.010 + 0.5 * 1.2 * 0.66 * u**2  # N
    e = traction_energy_j(t, np.full(501, u), np.zeros(501), CFG)
    assert e == pytest.approx(road_load * u * 10.0)
    # battery: drawn through η_drive
    assert battery_energy_j(t, np.full(501, u), np.zeros(501), CFG) == pytest.approx(
        road_load * u * 10 / 0.9
    )


def test_power_formula_and_regeneration() -> None:
    # braking at −2.5 m/s² at 5 m/s: P = (1800·−2.5 + 176.58 + 0.396·25)·5 < 0
    p = power_w(np.array([5.0]), np.array([-2.5]), CFG)[0]
    assert p == pytest.approx((1800 * -2.5 + 1800 * 9.81 * 0.01 + 0.5 * 1.2 * 0.66 * 25) * 5)
    t = np.array([0.0, 1.0])
    assert traction_energy_j(t, np.array([5.0, 5.0]), np.array([-2.5, -2.5]), CFG) == 0.0
    assert battery_energy_j(t, np.array([5.0, 5.0]), np.array([-2.5, -2.5]), CFG) == pytest.approx(
        p * 0.7
    )


def test_recorded_energy_of_constant_speed_log() -> None:
    u = 8.6
    log = make_log(duration_s=10.0, speed=u, belief=lambda x: u * x, lidar=lambda x: u * x)
    ap = audit(log, CFG).approaches[0]
    road_load = 1800 * 9.81 * 0.010 + 0.5 * 1.2 * 0.66 * u**2
    # no accel column: the gradient of a constant speed is 0
    assert ap.recorded.energy_traction_kj == pytest.approx(road_load * u * 10.0 / 1e3)


def test_ticks_start_at_first_external_fix() -> None:
    # LiDAR only from 2.05 s: t_0 is the first odometry sample at or after it (2.06 s at 50 Hz)
    to = times(10.0, 50.0)
    tl_ = times(10.0, 10.0, start_s=2.05)[:-1]
    log = make_log(
        duration_s=10.0,
        belief=const(0.0),
        extra={"lidar": {"t_ns": tl_, "s_m": np.zeros(len(tl_))}},
    )
    tl = compute(log, CFG).timeline
    assert int(tl.t_ns[0]) == T0 + round(2.06 * NS)
    assert np.all(np.diff(tl.t_ns) == NS // 10)
    assert int(tl.t_ns[-1]) <= int(to[-1])


def test_max_age_auto_keeps_a_1hz_gnss_available() -> None:
    tg = times(10.0, 1.0)
    log = make_log(belief=const(0.0), extra={"gnss": {"t_ns": tg, "s_m": np.full(len(tg), 2.0)}})
    tl = compute(log, CFG).timeline
    # 1.5 × 1 s median period: available everywhere, δ = 2 everywhere
    assert np.allclose(tl.f("delta_gnss_m"), 2.0)
    # with max_age 0.5 s configured: unavailable in the second half of every period
    tl2 = compute(log, CFG.with_values(max_age_gnss_s=0.5)).timeline
    frac = float(np.mean(np.isfinite(tl2.f("delta_gnss_m"))))
    assert frac == pytest.approx(0.5, abs=0.02)
