"""A slow, obviously-correct per-tick reference of monitor spec v1 (positional residual,
priority indicator, EMA, τ, latch), and property tests that the vectorized monitor equals
it on random logs: random rates, gaps, blackouts, jittered timestamps."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from erl_audit.config import AuditConfig
from erl_audit.model import DriveLog, LogMeta
from erl_audit.timeline import compute

NS = 1_000_000_000
T0 = 1_767_225_600 * NS


def reference(log: DriveLog, cfg: AuditConfig) -> dict[str, list[float]]:
    """Spec v1, one tick at a time, in plain Python."""
    odo_t = [int(x) for x in log["belief"].t_ns]
    bel = [float(x) for x in log["belief"]["s_m"]]

    def belief_at(t: int) -> float:
        if t <= odo_t[0]:
            return bel[0]
        if t >= odo_t[-1]:
            return bel[-1]
        for j in range(1, len(odo_t)):
            if odo_t[j] >= t:
                w = (t - odo_t[j - 1]) / (odo_t[j] - odo_t[j - 1])
                return bel[j - 1] + w * (bel[j] - bel[j - 1])
        raise AssertionError

    sensors: dict[str, list[tuple[int, float, bool]]] = {}
    max_age: dict[str, float] = {}
    for name in ("gnss", "lidar"):
        tab = log.get(name)
        if tab is None:
            continue
        rows = [
            (int(t), float(s), bool(v))
            for t, s, v in zip(tab.t_ns, tab["s_m"], tab["valid"], strict=True)
        ]
        sensors[name] = rows
        periods = sorted(rows[i + 1][0] - rows[i][0] for i in range(len(rows) - 1))
        if periods:
            k = len(periods)
            med = periods[k // 2] if k % 2 else (periods[k // 2 - 1] + periods[k // 2]) / 2
        else:
            med = 0
        max_age[name] = max(0.5 * NS, 1.5 * med)
    first_fix = min((t for rows in sensors.values() for t, _, v in rows if v), default=None)
    t0 = next(t for t in odo_t if first_fix is None or t >= first_fix)
    dt = round(cfg.dt_s * NS)
    pri = log.get("priority")
    out: dict[str, list[float]] = {"t": [], "r_pos": [], "tau": [], "eco": []}
    r_bar = None
    revoked = False
    k = 0
    while t0 + k * dt <= odo_t[-1]:
        t = t0 + k * dt
        deltas = []
        for name, rows in sensors.items():
            latest = None
            for ts, s, v in rows:
                if v and ts <= t:
                    latest = (ts, s)
            if latest is not None and t - latest[0] < max_age[name]:
                deltas.append(abs(belief_at(latest[0]) - latest[1]))
        if deltas:
            mean = sum(deltas) / len(deltas)
            std = math.sqrt(sum((d - mean) ** 2 for d in deltas) / len(deltas))
            r_pos = mean + cfg.gamma * std
        else:
            r_pos = cfg.kappa * cfg.sigma_r_m
        rho = 0.0
        if pri is not None:
            for ts, a in zip(pri.t_ns, pri["active"], strict=True):
                if int(ts) <= t:
                    rho = 1.0 if bool(a) else 0.0
        r = r_pos + rho * cfg.w_env * cfg.sigma_r_m
        r_bar = r if r_bar is None else (1 - cfg.alpha) * r_bar + cfg.alpha * r
        tau = math.exp(-r_bar / cfg.sigma_r_m)
        if tau < cfg.tau_safe:
            revoked = True
        out["t"].append(float(t))
        out["r_pos"].append(r_pos)
        out["tau"].append(tau)
        out["eco"].append(0.0 if revoked else 1.0)
        k += 1
    return out


def _stream(
    draw: Any, duration_ns: int, hz_choices: list[float], gaps: bool = True
) -> npt.NDArray[np.int64]:
    hz = draw(st.sampled_from(hz_choices))
    period = round(NS / hz)
    n = duration_ns // period + 1
    jitter = draw(st.integers(min_value=0, max_value=period // 5))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    t = T0 + np.arange(n, dtype=np.int64) * period + rng.integers(0, jitter + 1, n)
    # a random gap
    if gaps and draw(st.booleans()) and n > 10:
        a = int(rng.integers(0, n - 5))
        b = int(rng.integers(a + 1, min(n, a + 40)))
        t = np.concatenate([t[:a], t[b:]])
    return np.unique(t)


@st.composite
def random_log(draw: Any) -> DriveLog:
    duration_ns = draw(st.integers(3, 12)) * NS
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    tb = _stream(draw, duration_ns + NS, [10.0, 20.0, 50.0], gaps=False)
    drift = draw(st.floats(0.0, 2.0))
    ch: dict[str, Any] = {
        "belief": {"t_ns": tb, "s_m": drift * (tb - T0) / NS + rng.normal(0, 0.3, len(tb))},
        "odometry": {"t_ns": tb, "speed_mps": np.full(len(tb), 5.0)},
    }
    for name, sigma in (("gnss", 3.0), ("lidar", 0.3)):
        if draw(st.booleans()):
            ts = _stream(draw, duration_ns, [1.0, 2.5, 5.0, 10.0])
            valid = rng.random(len(ts)) > draw(st.floats(0.0, 0.6))
            # a blackout stretch: every sample invalid
            if draw(st.booleans()):
                lo, hi = sorted(rng.integers(0, len(ts), 2))
                valid[lo:hi] = False
            ch[name] = {"t_ns": ts, "s_m": rng.normal(0, sigma, len(ts)), "valid": valid}
    if draw(st.booleans()):
        tp = _stream(draw, duration_ns, [1.0, 10.0])
        ch["priority"] = {"t_ns": tp, "active": rng.random(len(tp)) > 0.7}
    return DriveLog(ch, LogMeta("random"))


SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@SETTINGS
@given(random_log(), st.floats(0.3, 0.7), st.floats(0.05, 0.5))
def test_vectorized_equals_reference(log: DriveLog, tau_safe: float, alpha: float) -> None:
    cfg = AuditConfig(tau_safe=tau_safe, alpha=alpha)
    tl = compute(log, cfg).timeline
    ref = reference(log, cfg)
    assert len(ref["t"]) == len(tl)
    assert np.array_equal(np.array(ref["t"], dtype=np.float64), tl.t_ns.astype(np.float64))
    assert np.allclose(ref["r_pos"], tl.f("r_pos_m"), rtol=1e-9, atol=1e-9)
    assert np.allclose(ref["tau"], tl.f("tau"), rtol=1e-9, atol=1e-12)
    # ties at τ == τ_safe are measure-zero; compare the gate where τ is not within 1e-9 of it
    assert np.array_equal(np.array(ref["eco"]) == 1.0, tl["authority"] == 1)


@SETTINGS
@given(random_log())
def test_tau_in_unit_interval_and_latch_never_restores(log: DriveLog) -> None:
    tl = compute(log, AuditConfig()).timeline
    tau = tl.f("tau")
    assert np.all(tau > 0.0) and np.all(tau <= 1.0)
    eco = tl["authority"] == 1
    # once fallback, never eco again (one approach: no stop bar)
    first_fb = np.nonzero(~eco)[0]
    if len(first_fb):
        assert not eco[first_fb[0] :].any()


@SETTINGS
@given(random_log(), st.integers(0, 2**31 - 1))
def test_shuffling_rows_changes_nothing(log: DriveLog, seed: int) -> None:
    rng = np.random.default_rng(seed)
    shuffled = {}
    for name, tab in log.channels.items():
        perm = rng.permutation(len(tab))
        shuffled[name] = {k: np.asarray(v)[perm] for k, v in tab.items()}
    log2 = DriveLog(shuffled, log.meta)
    a = compute(log, AuditConfig()).timeline
    b = compute(log2, AuditConfig()).timeline
    for name, col in a.items():
        other = b[name]
        if col.dtype.kind == "f":
            assert np.array_equal(col, other, equal_nan=True), name
        else:
            assert np.array_equal(col, other), name
