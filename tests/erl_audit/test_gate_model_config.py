"""Gate policies and approaches, DriveLog validation, AuditConfig, audit.json."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from erl_audit.config import AuditConfig
from erl_audit.engine import audit
from erl_audit.errors import ChannelSchemaError, ConfigError, MissingChannelError
from erl_audit.gate import hysteresis, latch, run_length
from erl_audit.model import DriveLog, LogMeta, Route, StopBar
from erl_audit.output import audit_json, write_core_outputs
from erl_audit.timeline import compute
from tests.erl_audit.conftest import NS, const, make_log, secs, times

CFG = AuditConfig()


def test_latch_per_segment() -> None:
    tau = np.array([0.9, 0.4, 0.9, 0.9, 0.9, 0.3, 0.9])
    seg = np.array([0, 0, 0, 1, 1, 1, 1])
    assert latch(tau, seg, CFG).tolist() == [True, False, False, True, True, False, False]


def test_hysteresis_restores_after_t_restore() -> None:
    cfg = AuditConfig(gate_policy="hysteresis", tau_restore=0.6, t_restore_s=0.3)
    tau = np.array([0.9, 0.4, 0.5, 0.7, 0.7, 0.7, 0.7, 0.5, 0.4, 0.7])
    seg = np.zeros(len(tau), dtype=np.int64)
    # revoked at 1; τ ≥ 0.6 from 3 (t = 0.3 s); held for 0.3 s at 6 (t = 0.6 s): eco again;
    # 0.5 keeps eco (above τ_safe), 0.4 revokes, one tick of 0.7 is not enough
    expect = [True, False, False, False, False, False, True, True, False, False]
    assert hysteresis(tau, seg, cfg).tolist() == expect
    assert run_length(
        np.array([True, True, False, True]), np.zeros(4, dtype=np.int64)
    ).tolist() == [1, 2, 0, 1]


def test_hysteresis_config_needs_restore_above_safe() -> None:
    with pytest.raises(ConfigError, match="tau_restore"):
        AuditConfig(gate_policy="hysteresis", tau_restore=0.4)
    with pytest.raises(ConfigError, match="gate_policy"):
        AuditConfig(gate_policy="nope")


def test_two_stop_bars_give_two_approaches_and_the_latch_resets() -> None:
    # 10 m/s from 0 m; bars at 150 m and 600 m; approach 2 starts 300 m before bar 2 (at 300 m,
    # which is past bar 1): at t = 30 s. A priority request 5–8 s revokes approach 1 only.
    tp = times(60, 10.0)
    pri = {"t_ns": tp, "active": (secs(tp) >= 5) & (secs(tp) < 8)}
    log = DriveLog(
        {
            "odometry": {"t_ns": times(60, 50.0), "speed_mps": np.full(3001, 10.0)},
            "belief": {"t_ns": times(60, 50.0), "s_m": 10.0 * secs(times(60, 50.0))},
            "lidar": {"t_ns": tp, "s_m": 10.0 * secs(tp)},
            "priority": pri,
        },
        LogMeta("two", route=Route((StopBar(600.0, 2), StopBar(150.0, 1)))),
    )
    res = audit(log, CFG)
    assert len(res.approaches) == 2
    a1, a2 = res.approaches
    assert a1.stop_bar is not None and a1.stop_bar.s_m == 150.0
    assert (a2.t_start_ns - log.start_ns) / NS == pytest.approx(30.0)
    assert a1.revocation_ns is not None and a1.trigger_ns is not None
    assert a2.revocation_ns is None
    auth = res.timeline["authority"]
    assert auth[a1.tick_stop - 1] == 0 and auth[a2.tick_start] == 1


def test_the_drive_speed_is_fitted_once_for_every_approach(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The odometry's acceleration (a least-squares fit of the whole drive) does not depend
    on the approach: two approaches, one fit, and both see the same values."""
    from erl_audit import metrics
    from erl_audit.energy import acceleration as real

    calls: list[int] = []

    def counting(*args: object, **kw: object) -> object:
        calls.append(1)
        return real(*args, **kw)  # type: ignore[arg-type]

    monkeypatch.setattr(metrics, "acceleration", counting)
    t = times(60, 50.0)
    log = DriveLog(
        {
            "odometry": {"t_ns": t, "speed_mps": 10.0 + 0.5 * np.sin(secs(t))},
            "belief": {"t_ns": t, "s_m": 10.0 * secs(t)},
            "lidar": {"t_ns": times(60, 10.0), "s_m": 10.0 * secs(times(60, 10.0))},
        },
        LogMeta("two", route=Route((StopBar(600.0, 2), StopBar(150.0, 1)))),
    )
    res = audit(log, CFG)
    assert len(res.approaches) == 2 and len(calls) == 1


def test_dead_reckoned_belief_anchors_on_first_fix() -> None:
    # no belief channel: s = s0 + ∫u dt, s0 = first LiDAR fix (20 m)
    log = make_log(speed=5.0, lidar=lambda x: 20.0 + 5.0 * x)
    c = compute(log, CFG)
    assert c.belief.source == "dead_reckoned"
    assert np.allclose(c.timeline.f("s_hat_m"), 20.0 + 5.0 * secs(c.timeline.t_ns), atol=1e-9)
    assert np.allclose(c.timeline.f("r_pos_m"), 0.0, atol=1e-9)


def test_drivelog_repairs_are_counted() -> None:
    t = np.array([3, 1, 1, 2, 4], dtype=np.int64) * NS
    log = DriveLog(
        {
            "odometry": {"t_ns": t, "speed_mps": [1.0, 2.0, 2.5, np.nan, np.inf]},
            "gnss": {
                "t_ns": t,
                "s_m": [0.0, 1.0, 2.0, 3.0, 4.0],
                "h_acc_m": [1.0, np.inf, 1.0, 1.0, 1.0],
            },
        },
        LogMeta("x"),
    )
    odo = log["odometry"]
    assert odo.t_ns.tolist() == [1 * NS, 3 * NS]
    assert odo.f("speed_mps").tolist() == [2.0, 1.0]
    kinds = {(q.channel, q.kind): q.count for q in log.quality}
    assert kinds[("odometry", "non_finite")] == 2
    assert kinds[("odometry", "unsorted")] == 1
    assert kinds[("odometry", "duplicate")] == 1
    assert kinds[("gnss", "non_finite")] == 1  # the infinite h_acc set to NaN, row kept
    assert len(log["gnss"]) == 4


def test_drivelog_rejections() -> None:
    with pytest.raises(MissingChannelError, match="neither an odometry nor a belief"):
        DriveLog({"gnss": {"t_ns": [1], "s_m": [0.0]}}, LogMeta("x"))
    with pytest.raises(ChannelSchemaError, match="required column"):
        DriveLog({"odometry": {"t_ns": [1]}}, LogMeta("x"))
    with pytest.raises(ChannelSchemaError, match="no position"):
        DriveLog(
            {"odometry": {"t_ns": [1], "speed_mps": [0.0]}, "gnss": {"t_ns": [1]}}, LogMeta("x")
        )
    with pytest.raises(ChannelSchemaError, match="not a channel"):
        DriveLog(
            {"odometry": {"t_ns": [1], "speed_mps": [0.0]}, "radar": {"t_ns": [1]}}, LogMeta("x")
        )


def test_config_toml_round_trip(tmp_path: Path) -> None:
    cfg = AuditConfig(tau_safe=0.5, kappa=0.9)
    p = tmp_path / "c.toml"
    p.write_text(cfg.to_toml(), encoding="utf-8")
    assert AuditConfig.from_toml(p) == cfg


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[audit]\ntau_safe = 1.2\n", r"'tau_safe' must lie in \(0, 1\), got 1.2"),
        ("[audit]\ntau_sa = 0.4\n", "'tau_sa' is not a configuration key"),
        ("[audit]\nkappa = 'x'\n", "must be a float"),
        ("not toml [", "not valid TOML"),
    ],
)
def test_bad_config_toml_is_a_config_error(tmp_path: Path, text: str, message: str) -> None:
    p = tmp_path / "c.toml"
    p.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigError, match=message):
        AuditConfig.from_toml(p)


def test_audit_json_is_deterministic_and_versioned(tmp_path: Path) -> None:
    log = make_log(
        speed=5.0,
        belief=lambda x: 5.0 * x + 0.5 * x,
        lidar=lambda x: 5.0 * x,
        bar_s_m=150.0,
        duration_s=30.0,
    )
    a = json.loads(audit_json(audit(log, CFG)))
    b = json.loads(audit_json(audit(log, CFG)))
    a["manifest"].pop("generated_at")
    b["manifest"].pop("generated_at")
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)
    assert a["schema_version"] == "2"
    assert a["manifest"]["config"]["tau_safe"] == 0.45
    # bytes equal apart from the one generated-at line
    t1 = audit_json(audit(log, CFG)).splitlines()
    t2 = audit_json(audit(log, CFG)).splitlines()
    diff = [i for i, (x, y) in enumerate(zip(t1, t2, strict=True)) if x != y]
    assert all("generated_at" in t1[i] for i in diff)
    folder = write_core_outputs(audit(log, CFG), tmp_path)
    import pyarrow.parquet as pq

    tab = pq.read_table(folder / "timeline.parquet")
    res = audit(log, CFG)
    assert tab.num_rows == len(res.timeline)
    assert np.array_equal(tab.column("tau").to_numpy(), res.timeline.f("tau"))
    assert tab.schema.metadata[b"erl_audit.schema_version"] == b"2"


def test_drift_revocation_is_attributed_to_position() -> None:
    # belief drifts 1 m/s from the LiDAR: r̄ crosses 15·ln(1/0.45) = 11.98 m around 13 s;
    # the bar is nearer than approach_m (spec v1.1: the gate acts inside an approach only)
    log = make_log(
        duration_s=30.0, speed=5.0, belief=lambda x: 6.0 * x, lidar=lambda x: 5.0 * x, bar_s_m=250.0
    )
    res = audit(log, CFG)
    f = next(f for f in res.findings if f.kind == "revocation_required")
    assert f.attribution is not None
    assert (f.attribution.component, f.attribution.source) == ("positional", "lidar")
    assert f.severity == "major"  # before the bar, no control channel
    assert "positional residual" in f.sentence
    ap = res.approaches[0]
    assert (ap.trigger_ns - res.start_ns) / NS == pytest.approx(12.9, abs=0.11)  # type: ignore[operator]


def test_blackout_penalty_never_revokes_with_defaults() -> None:
    log = make_log(duration_s=20.0, belief=const(0.0))
    res = audit(log, CFG)
    assert res.approaches[0].revocation_ns is None
    assert res.approaches[0].blackout_s == pytest.approx(20.0, abs=0.11)


def _control_log(fallback_from_s: float | None, priority_from_s: float | None) -> DriveLog:
    u0 = 8.0
    tc = times(20.0, 10.0)
    mode = np.where(
        (secs(tc) >= fallback_from_s) if fallback_from_s is not None else np.zeros(len(tc), bool),
        "fallback",
        "eco",
    )
    extra: dict[str, object] = {"control": {"t_ns": tc, "mode": mode}}
    if priority_from_s is not None:
        extra["priority"] = {"t_ns": tc, "active": secs(tc) >= priority_from_s}
    return make_log(
        duration_s=20.0,
        speed=u0,
        belief=lambda x: u0 * x,
        lidar=lambda x: u0 * x,
        extra=extra,  # type: ignore[arg-type]
        bar_s_m=300.0,  # the drive (0–160 m) is one approach from its start (spec v1.1)
    )


def test_late_revocation_has_its_time_to_alert() -> None:
    res = audit(_control_log(fallback_from_s=7.0, priority_from_s=3.0), CFG)
    ap = res.approaches[0]
    assert ap.outcome == "late" and ap.revocation_ns is not None
    t_rev = (ap.revocation_ns - res.start_ns) / NS
    assert ap.time_to_alert_s == pytest.approx(7.0 - t_rev)
    f = next(f for f in res.findings if f.kind == "late_revocation")
    assert f.severity == "major"  # nothing was broken: no red, no lead
    assert f.evidence["time_to_alert_s"] == pytest.approx(7.0 - t_rev)
    assert (f.t_end_ns - res.start_ns) / NS == pytest.approx(7.0)
    assert res.verdict == "REVIEW"


def test_revocation_within_tolerance_is_confirmed() -> None:
    log = _control_log(fallback_from_s=None, priority_from_s=3.0)
    ap = audit(log, CFG).approaches[0]
    assert ap.revocation_ns is not None
    t_rev = (ap.revocation_ns - log.start_ns) / NS
    res = audit(_control_log(fallback_from_s=t_rev + 0.4, priority_from_s=3.0), CFG)
    assert res.approaches[0].outcome == "confirmed"
    assert [f.kind for f in res.findings].count("confirmed_revocation") == 1


def test_spurious_revocation_when_trust_stays_high() -> None:
    res = audit(_control_log(fallback_from_s=5.0, priority_from_s=None), CFG)
    ap = res.approaches[0]
    assert ap.revocation_ns is None and ap.outcome == "none"
    f = next(f for f in res.findings if f.kind == "spurious_revocation")
    assert f.severity == "minor"
    assert (f.t_start_ns - res.start_ns) / NS == pytest.approx(5.0)
    assert f.evidence["duration_s"] == pytest.approx(15.0, abs=0.11)
    assert res.verdict == "PASS"


def test_missed_revocation_without_broken_constraint_is_major() -> None:
    res = audit(_control_log(fallback_from_s=None, priority_from_s=3.0), CFG)
    f = next(f for f in res.findings if f.kind == "missed_revocation")
    assert f.severity == "major"  # before the bar, but no red run, no lead
    assert f.attribution is not None and f.attribution.source == "priority"
