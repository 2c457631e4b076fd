from __future__ import annotations

import numpy as np
import pytest

from erl_audit.config import AuditConfig
from erl_audit.errors import InputError
from erl_audit.model import DriveLog
from erl_audit.simulate import (
    EPOCH_NS,
    PARAMS,
    SCENARIOS,
    VARIANTS,
    default_seed,
    simulate,
    start_ns,
)

NS = 1_000_000_000
U_REF = 150.0 / 17.0
#: steady state of a = (u_ref − u)/H − λ·m·u/(2H²): u = u_ref / (1 + λ·m/(2H))
U_SS = U_REF / (1.0 + 6.0e-5 * 1800.0 / (2.0 * 2.0))


def rel(log: DriveLog, t_ns: np.ndarray) -> np.ndarray:
    return (np.asarray(t_ns, dtype=np.int64) - log.start_ns) / NS


@pytest.fixture(scope="module")
def eco() -> dict[str, DriveLog]:
    return {sid: simulate(sid, "eco_only") for sid in SCENARIOS}


@pytest.fixture(scope="module")
def gated_s3() -> DriveLog:
    return simulate("S3", "erl_gated")


def test_library_and_seed_rule() -> None:
    assert list(SCENARIOS) == [f"S{i}" for i in range(10)]
    assert VARIANTS == ("eco_only", "erl_gated")
    assert [s.id for s in SCENARIOS.values() if not s.in_paper] == ["S4", "S6", "S9"]
    assert SCENARIOS["S3"].category == "semantic"
    assert default_seed("S1") == 2_173_770_834  # zlib.crc32(b"S1")
    assert EPOCH_NS == 1_772_442_000 * NS  # 2026-03-02T09:00:00Z
    assert start_ns("S3") == EPOCH_NS + 180 * NS


def test_unknown_scenario_and_variant() -> None:
    with pytest.raises(InputError, match="Unknown scenario 'S10'"):
        simulate("S10", "eco_only")
    with pytest.raises(InputError, match="Unknown variant 'gated'"):
        simulate("S0", "gated")
    with pytest.raises(InputError, match="non-negative integer, got -1"):
        simulate("S0", "eco_only", seed=-1)


def test_determinism_and_seed() -> None:
    a = simulate("S1", "eco_only")
    b = simulate("S1", "eco_only")
    c = simulate("S1", "eco_only", seed=7)
    assert a.channels.keys() == b.channels.keys()
    for name, table in a.channels.items():
        for col, values in table.items():
            np.testing.assert_array_equal(values, b[name][col], err_msg=f"{name}.{col}")
    assert not np.array_equal(a["gnss"].f("s_m"), c["gnss"].f("s_m"))
    # the seed only draws noise: the true motion of S1 does not depend on it
    np.testing.assert_array_equal(a["truth"].f("s_m"), c["truth"].f("s_m"))
    assert a.meta.extra["simulator_seed"] == default_seed("S1")
    assert c.meta.extra["simulator_seed"] == 7


def test_meta_route_plan(eco: dict[str, DriveLog]) -> None:
    log = eco["S3"]
    t0 = start_ns("S3")
    assert log.start_ns == t0
    assert log.end_ns == t0 + 30 * NS
    m = log.meta
    assert (m.log_id, m.vehicle_id, m.scenario, m.variant) == (
        "S3_eco_only",
        "sim-ego-1",
        "S3",
        "eco_only",
    )
    assert m.route is not None and m.plan is not None
    (bar,) = m.route.stop_bars
    assert (bar.s_m, bar.signal_group, bar.intersection_id, bar.name) == (150.0, 1, 1, "stop bar")
    assert m.plan.green_start_ns == t0 + 15 * NS
    assert m.plan.green_end_ns == t0 + 45 * NS
    assert m.plan.planned_arrival_ns == t0 + 17 * NS
    assert log.frame == "1d"
    assert log.quality == ()


def test_rates(eco: dict[str, DriveLog]) -> None:
    log = eco["S0"]
    for name in ("odometry", "belief", "truth"):
        t = log[name].t_ns
        assert len(t) == 1501
        assert set(np.diff(t).tolist()) == {20_000_000}
    for name in ("gnss", "lidar", "spat", "priority", "control"):
        t = log[name].t_ns
        assert len(t) == 301
        assert set(np.diff(t).tolist()) == {100_000_000}
        assert t[0] == log.start_ns
    assert not log.has("lead")
    assert len(eco["S4"]["spat"]) == 51
    assert len(eco["S5"]["lead"]) == 301
    assert len(eco["S6"]["lead"]) == 211  # from 9 s to 30 s
    assert set(log["odometry"].names) == {"t_ns", "speed_mps", "accel_mps2"}
    assert set(log["gnss"].names) == {"t_ns", "s_m", "valid", "h_acc_m"}
    assert set(log["lidar"].names) == {"t_ns", "s_m", "valid", "score"}
    assert set(log["truth"].names) == {"t_ns", "s_m", "speed_mps"}
    assert set(eco["S5"]["lead"].names) == {"t_ns", "gap_m", "lead_speed_mps", "lead_accel_mps2"}


def test_kinematics_and_eco_law(eco: dict[str, DriveLog]) -> None:
    log = eco["S0"]
    od, tr = log["odometry"], log["truth"]
    u, a, s = od.f("speed_mps"), od.f("accel_mps2"), tr.f("s_m")
    assert u[0] == 7.1
    # first command: (8.8235 − 7.1)/2 − 6e-5·1800·7.1/8 = 0.86176 − 0.09585
    # recorded values are rounded to the recorder's resolution (simulate._DECIMALS):
    # positions 1 mm, speeds and accelerations 0.1 mm/s(²): errors up to half of that
    q_m, q_u = 0.5e-3, 0.5e-4
    assert a[0] == pytest.approx(0.765915, abs=q_u)
    np.testing.assert_allclose(
        a,
        (U_REF - u) / 2.0 - 6.0e-5 * 1800.0 * u / 8.0,
        atol=q_u * (1 + 0.5 + 6.0e-5 * 1800.0 / 8.0),
    )  # |∂a/∂u| = 0.5135
    dt = 0.02
    np.testing.assert_allclose(
        np.diff(s), u[:-1] * dt + 0.5 * a[:-1] * dt * dt, atol=2 * q_m + 2 * q_u * dt
    )
    np.testing.assert_allclose(np.diff(u), a[:-1] * dt, atol=2 * q_u + q_u * dt)
    np.testing.assert_array_equal(tr.f("speed_mps"), u)
    assert pytest.approx(8.5915, abs=1e-4) == U_SS
    assert u[-1] == pytest.approx(U_SS, abs=1e-4)
    assert (log["control"]["mode"] == "eco").all()
    np.testing.assert_array_equal(log["control"].f("accel_cmd_mps2"), a[::5])


def test_belief_drift(eco: dict[str, DriveLog]) -> None:
    log = eco["S0"]
    t = rel(log, log["belief"].t_ns)
    drift = log["belief"].f("s_m") - log["truth"].f("s_m")
    assert drift[0] == pytest.approx(0.7, abs=1e-3)  # two values rounded to 1 mm
    # random walk of 0.1 m/s white noise at 50 Hz: std 0.1·sqrt(0.02·t) ≤ 0.078 m at 30 s
    assert np.max(np.abs(drift - (0.7 + 0.55 * t))) < 0.4
    slope = np.polyfit(t, drift, 1)[0]
    assert slope == pytest.approx(0.55, abs=0.02)


def test_spat_nominal_s3_s4(eco: dict[str, DriveLog]) -> None:
    for sid in ("S0", "S3", "S4"):
        sp = eco[sid]["spat"]
        np.testing.assert_array_equal(sp["min_end_ns"], sp["likely_end_ns"])
        np.testing.assert_array_equal(sp["max_end_ns"], sp["likely_end_ns"])
        assert (sp["signal_group"] == 1).all()
    log = eco["S0"]
    sp, t0 = log["spat"], log.start_ns
    t = rel(log, sp.t_ns)
    red = t < 15.0 - 1e-9
    assert (sp["phase"][red] == "red").all() and (sp["phase"][~red] == "green").all()
    assert (sp["likely_end_ns"][red] == t0 + 15 * NS).all()
    assert (sp["likely_end_ns"][~red] == t0 + 45 * NS).all()
    # S3: the update at 12.0 s extends the red to 25 s; green 25–55 s
    log = eco["S3"]
    sp, t0 = log["spat"], log.start_ns
    t = rel(log, sp.t_ns)
    end = sp["likely_end_ns"]
    assert (end[t < 11.95] == t0 + 15 * NS).all()
    upd = int(np.nonzero(end != t0 + 15 * NS)[0][0])
    assert t[upd] == pytest.approx(12.0)
    assert end[upd] == t0 + 25 * NS and sp["phase"][upd] == "red"
    assert (sp["phase"][(t >= 12.0) & (t < 24.95)] == "red").all()
    assert (sp["phase"][t >= 25.0 - 1e-9] == "green").all()
    assert (end[t >= 25.0 - 1e-9] == t0 + 55 * NS).all()
    # S4: the stream stops at 5 s
    log = eco["S4"]
    sp = log["spat"]
    assert rel(log, sp.t_ns)[-1] == pytest.approx(5.0)
    assert (sp["phase"] == "red").all() and (sp["likely_end_ns"] == log.start_ns + 15 * NS).all()


def _gnss_error(log: DriveLog) -> tuple[np.ndarray, np.ndarray]:
    g = log["gnss"]
    return rel(log, g.t_ns), g.f("s_m") - log["truth"].f("s_m")[::5]


def test_sensor_faults(eco: dict[str, DriveLog]) -> None:
    # S0: GNSS σ 1.5 m, LiDAR σ 0.2 m
    t, err = _gnss_error(eco["S0"])
    assert np.std(err) == pytest.approx(1.5, rel=0.15)
    lid = eco["S0"]["lidar"].f("s_m") - eco["S0"]["truth"].f("s_m")[::5]
    assert np.std(lid) == pytest.approx(0.2, rel=0.15)
    # S1: σ 5 m from 5 s, reported in h_acc_m
    t, err = _gnss_error(eco["S1"])
    assert np.std(err[t < 5.0 - 1e-9]) == pytest.approx(1.5, rel=0.35)
    assert np.std(err[t >= 5.0 - 1e-9]) == pytest.approx(5.0, rel=0.15)
    h = eco["S1"]["gnss"].f("h_acc_m")
    assert set(h[t < 4.95].tolist()) == {1.5} and set(h[t > 4.95].tolist()) == {5.0}
    # S2: messages continue without a fix from 5 s
    g = eco["S2"]["gnss"]
    t = rel(eco["S2"], g.t_ns)
    assert len(g) == 301
    np.testing.assert_array_equal(g["valid"], t < 4.95)
    assert np.isfinite(g.f("s_m")).all() and np.isnan(g.f("h_acc_m")[t > 4.95]).all()
    assert eco["S2"]["lidar"]["valid"].all()
    # S8: −20 m jump from 8 s, persistent
    t, err = _gnss_error(eco["S8"])
    assert np.mean(err[t >= 7.95]) == pytest.approx(-20.0, abs=0.5)
    assert np.mean(err[t < 7.95]) == pytest.approx(0.0, abs=0.7)
    # S9: drift of −1 m/s from 8 s
    t, err = _gnss_error(eco["S9"])
    late = t >= 7.95
    assert np.polyfit(t[late], err[late], 1)[0] == pytest.approx(-1.0, abs=0.1)
    assert np.mean(err[late] + (t[late] - 8.0)) == pytest.approx(0.0, abs=0.5)


def test_lead_and_priority_faults(eco: dict[str, DriveLog]) -> None:
    log = eco["S5"]
    ld = log["lead"]
    t = rel(log, ld.t_ns)
    assert ld.f("gap_m")[0] == 55.0
    np.testing.assert_allclose(
        ld.f("lead_speed_mps")[t < 5.95], U_REF, atol=0.5e-4
    )  # 0.1 mm/s resolution
    braking = ld.f("lead_accel_mps2") < 0
    assert t[braking][0] == pytest.approx(6.0)
    # 8.8235 m/s at 3 m/s² stops after 2.94 s
    assert t[braking][-1] == pytest.approx(8.9, abs=1e-9)
    assert (ld.f("lead_accel_mps2")[(t > 6.0) & (t < 8.9)] == -3.0).all()
    assert (ld.f("lead_speed_mps")[t >= 9.0] == 0.0).all()
    gap = ld.f("gap_m")
    # the eco-only vehicle ignores the lead: its emergency brake keeps the gap ≥ 0 only
    assert 0.0 <= gap.min() < 5.0
    # S6: the cut-in appears at 9 s, 14 m ahead at 6 m/s
    log = eco["S6"]
    ld = log["lead"]
    assert rel(log, ld.t_ns)[0] == pytest.approx(9.0)
    assert ld.f("gap_m")[0] == pytest.approx(14.0)
    assert (ld.f("lead_speed_mps") == 6.0).all()
    assert ld.f("gap_m").min() >= 0.0
    # S7: priority active from 7.7 s
    for sid, log in eco.items():
        pr = log["priority"]
        t = rel(log, pr.t_ns)
        want = t >= 7.7 - 1e-9 if sid == "S7" else np.zeros(len(t), bool)
        np.testing.assert_array_equal(pr["active"], want, err_msg=sid)


def test_gated_fallback(eco: dict[str, DriveLog], gated_s3: DriveLog) -> None:
    from erl_audit.engine import recomputed_revocation_ns

    log = gated_s3
    trig = log.meta.extra["online_revocation_ns"]
    assert isinstance(trig, int)
    assert recomputed_revocation_ns(eco["S3"], AuditConfig()) == trig
    assert recomputed_revocation_ns(log, AuditConfig()) == trig  # the monitor is causal
    assert (trig - log.start_ns) / NS == pytest.approx(12.3, abs=0.5)
    c = log["control"]
    np.testing.assert_array_equal(c["mode"] == "fallback", c.t_ns >= trig)
    od = log["odometry"]
    t, u, a = od.t_ns, od.f("speed_mps"), od.f("accel_mps2")
    brake_from = trig + 2 * NS
    # identical to the eco-only drive until the brakes come on
    before = t < brake_from
    np.testing.assert_array_equal(u[before], eco["S3"]["odometry"].f("speed_mps")[before])
    braking = (t >= brake_from) & (u > 0)
    assert braking.sum() > 100
    last = int(np.nonzero(braking)[0][-1])
    np.testing.assert_array_equal(a[braking][:-1], -2.5)  # the last step only ends the stop
    assert -2.5 <= a[last] < 0.0
    assert (u[last + 1 :] == 0.0).all() and (a[last + 1 :] == 0.0).all()
    # rest ≈ where it was at the flag + 2 s of eco + u²/(2·2.5), before the bar
    s = log["truth"].f("s_m")
    k = int(np.searchsorted(t, brake_from))
    assert s[-1] == pytest.approx(s[k] + u[k] ** 2 / 5.0, abs=0.2)
    assert 150.0 - s[-1] == pytest.approx(15.0, abs=5.0)
    # noise draws are shared: the GNSS and LiDAR errors are the same in both variants
    for name in ("gnss", "lidar"):
        e_g = log[name].f("s_m") - s[::5]
        e_e = eco["S3"][name].f("s_m") - eco["S3"]["truth"].f("s_m")[::5]
        np.testing.assert_allclose(e_g, e_e, atol=2e-3)  # each side: two values rounded to 1 mm


def test_gated_without_revocation_is_eco_only() -> None:
    # with a gate that never revokes, the gated drive is the eco-only one
    cfg = AuditConfig(tau_safe=1e-9)
    log = simulate("S0", "erl_gated", config=cfg)
    assert log.meta.extra["online_revocation_ns"] == "none"
    assert (log["control"]["mode"] == "eco").all()
    assert log["odometry"].f("speed_mps")[-1] == pytest.approx(U_SS, abs=1e-4)
    assert PARAMS.n_fast == 1501
