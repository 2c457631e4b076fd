"""Fixtures for the report tests: AuditResult objects built directly (S3-like eco_only).

:func:`make_s3_result` builds a realistic signal-timing-mismatch approach without the
audit pipeline: a 150 m approach, the SPaT extending the red from 15 s to 25 s at 11.2 s,
the semantic residual driving τ below τ_safe at 12.3 s, a vehicle that kept eco authority
and ran the red, and the ERL-gated counterfactual (clearance 15.0 m, 45.8 kJ).
The benchmark reuses it with ``duration_s=3600`` for a 1-hour log.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import replace

import numpy as np
import pytest
from scipy.signal import lfilter

from erl_audit.config import AuditConfig
from erl_audit.evidence import build_evidence
from erl_audit.model import DriveLog, LogMeta, Plan, QualityIssue, Route, StopBar, Table
from erl_audit.result import (
    AUTH_ECO,
    AUTH_FALLBACK,
    CONSTRAINT_NONE,
    CONSTRAINT_STOP_BAR,
    TIMELINE_COLUMNS,
    ApproachResult,
    Attribution,
    AuditResult,
    DriveMetrics,
    Finding,
)

T0_NS = 1_717_243_200_000_000_000  # 2024-06-01T12:00:00Z
DT_NS = 100_000_000
STOP_BAR_M = 150.0
TRIGGER_S = 12.3
SPAT_UPDATE_S = 11.2

PAYLOADS: tuple[str, ...] = (
    "<script>alert(1)</script>",
    '"><img src=x onerror=alert(1)>',
    "'><svg onload=alert(1)>",
    "</title><script>alert(2)</script>",
    "javascript:alert(3)",
    "]]><!--<iframe src=x>",
)


def _ns(t_s: float) -> int:
    return T0_NS + round(t_s * 1e9)


def make_s3_result(**kw: object) -> AuditResult:
    """The AuditResult of :func:`make_s3_log_result`."""
    return make_s3_log_result(**kw)[1]  # type: ignore[arg-type]


def make_s3_log_result(
    *,
    duration_s: float = 30.0,
    seed: int = 0,
    names: Mapping[str, str] | None = None,
    with_spat: bool = True,
    with_truth: bool = True,
) -> tuple[DriveLog, AuditResult]:
    """An S3-like eco_only log and its AuditResult with ``duration_s / 0.1`` ticks.

    ``names`` overrides strings that come from a log (log_id, vehicle_id, topics, stop bar
    name, sentences), for the escaping tests.
    """
    nm = dict(names or {})
    rng = np.random.default_rng(seed)
    cfg = AuditConfig()
    n = round(duration_s / 0.1)
    t_ns = T0_NS + np.arange(n, dtype=np.int64) * DT_NS
    t = np.arange(n) * 0.1
    # speed: 7.1 m/s up to 8.6 m/s cruise, periodic slow-downs on long logs
    u = 8.6 - 1.5 * np.exp(-t / 3.0)
    if duration_s > 60:
        u = u * (1.0 + 0.25 * np.sin(t / 40.0))
    s_true = np.concatenate([[0.0], np.cumsum(u[:-1] * 0.1)])
    bias = 0.7 + 0.02 * (t % 300.0 if duration_s > 60 else t)
    s_hat = s_true + bias + rng.normal(0, 0.05, n)
    gnss = s_true + rng.normal(0, 1.5, n)
    lidar = s_true + rng.normal(0, 0.2, n)
    # GNSS: 10 Hz with a gap from 5 s to 6.5 s
    gnss_ok = ~((t >= 5.0) & (t < 6.5))
    if duration_s > 60:
        gnss_ok &= ~((t % 600) > 590)
    d_g = np.where(gnss_ok, np.abs(s_hat - gnss), np.nan)
    d_l = np.abs(s_hat - lidar)
    both = np.vstack([d_g, d_l])
    avail = np.isfinite(both)
    cnt = avail.sum(axis=0)
    mean = np.nansum(both, axis=0) / np.maximum(cnt, 1)
    var = np.nansum((both - mean) ** 2 * avail, axis=0) / np.maximum(cnt, 1)
    r_pos = np.where(cnt > 0, mean + cfg.gamma * np.sqrt(var), cfg.kappa * cfg.sigma_r_m)
    s_timing = np.where(t >= SPAT_UPDATE_S, 1.0, 0.0) if with_spat else np.zeros(n)
    if duration_s > 60:
        s_timing = np.where((t % 300) > 280, 1.0, s_timing * ((t % 300) < 40))
    s_stale = np.zeros(n)
    s_contra = np.zeros(n)
    s_sem = np.maximum.reduce([s_timing, s_stale, s_contra])
    rho = np.zeros(n)
    r_env = (s_sem + rho) * cfg.w_env * cfg.sigma_r_m
    r = r_pos + r_env

    def ema(x: np.ndarray) -> np.ndarray:
        a = cfg.alpha
        out = np.empty_like(x)
        out[0] = x[0]
        out[1:], _ = lfilter([a], [1, -(1 - a)], x[1:], zi=[(1 - a) * x[0]])
        return out

    r_bar_pos, r_bar_sem, r_bar_int = ema(r_pos), ema(s_sem * cfg.sigma_r_m), ema(rho)
    r_bar = r_bar_pos + r_bar_sem + r_bar_int
    tau = np.exp(-r_bar / cfg.sigma_r_m)
    below = tau < cfg.tau_safe
    trig_k = int(np.argmax(below)) if below.any() else None
    authority = np.ones(n, dtype=np.int64) * AUTH_ECO
    if trig_k is not None:
        authority[trig_k:] = AUTH_FALLBACK
    dist_to_go = STOP_BAR_M - s_hat
    phase = np.where(t < 15.0, "red", "green")
    phase = np.where(t >= SPAT_UPDATE_S, np.where(t < 25.0, "red", "green"), phase)
    active = (phase != "green") & (dist_to_go > 0)
    d_stop = u * cfg.t_r_s + u**2 / (2 * cfg.a_dec_mps2)
    margin = np.where(active, dist_to_go - d_stop, np.nan)
    tau_adm = np.exp(-margin / cfg.sigma_r_m)
    admissible = ~active | (tau >= tau_adm)
    error = np.abs(s_true - s_hat) if with_truth else np.full(n, np.nan)
    cols: dict[str, np.ndarray] = {
        "t_ns": t_ns,
        "approach": np.zeros(n, dtype=np.int64),
        "s_hat_m": s_hat,
        "x_hat_m": np.full(n, np.nan),
        "y_hat_m": np.full(n, np.nan),
        "u_mps": u,
        "delta_gnss_m": d_g,
        "delta_lidar_m": d_l,
        "r_pos_m": r_pos,
        "s_timing": s_timing,
        "s_stale": s_stale,
        "s_contra": s_contra,
        "s_sem": s_sem,
        "rho_lead": rho,
        "rho_priority": rho,
        "rho": rho,
        "r_env_m": r_env,
        "r_m": r,
        "r_bar_m": r_bar,
        "r_bar_pos_m": r_bar_pos,
        "r_bar_sem_m": r_bar_sem,
        "r_bar_int_m": r_bar_int,
        "tau": tau,
        "bound_m": cfg.sigma_r_m * np.log(1 / tau),
        "d_obs_m": np.where(active, STOP_BAR_M, np.nan),
        "constraint": np.where(active, CONSTRAINT_STOP_BAR, CONSTRAINT_NONE),
        "dist_to_go_m": dist_to_go,
        "margin_m": margin,
        "tau_adm": tau_adm,
        "admissible": admissible,
        "authority": authority,
        "authority_recorded": np.full(n, AUTH_ECO, dtype=np.int64),
        "phase": phase,
        "s_true_m": s_true if with_truth else np.full(n, np.nan),
        "error_m": error,
    }
    assert set(cols) == set(TIMELINE_COLUMNS)
    timeline = Table(cols)

    topic = nm.get("topic", "/vehicle/gnss/fix")
    channels: dict[str, Mapping[str, np.ndarray]] = {
        "odometry": {"t_ns": t_ns, "speed_mps": u},
        "belief": {"t_ns": t_ns, "s_m": s_hat},
        "gnss": {
            "t_ns": t_ns[gnss_ok],
            "s_m": gnss[gnss_ok],
            "valid": np.ones(int(gnss_ok.sum()), bool),
        },
        "lidar": {"t_ns": t_ns, "s_m": lidar},
        "control": {"t_ns": t_ns[::10], "mode": np.array(["eco"] * len(t_ns[::10]))},
    }
    if with_truth:
        channels["truth"] = {"t_ns": t_ns, "s_m": s_true}
    if with_spat:
        spat_t = t_ns[::10]
        st = t[::10]
        ph = phase[::10]
        likely = np.where(st < SPAT_UPDATE_S, _ns(15.0), _ns(25.0))
        channels["spat"] = {
            "t_ns": spat_t,
            "signal_group": np.full(len(spat_t), 2, dtype=np.int64),
            "phase": ph,
            "likely_end_ns": np.where(ph == "red", likely, _ns(45.0)).astype(np.int64),
        }
    bar = StopBar(
        STOP_BAR_M, signal_group=2, intersection_id=7, name=nm.get("bar", "Main St / 3rd Ave")
    )
    meta = LogMeta(
        log_id=nm.get("log_id", "S3_eco_only"),
        vehicle_id=nm.get("vehicle_id", "sim-ego-1"),
        source_path=nm.get("source_path", "sample_logs/S3_eco_only.mcap"),
        source_sha256="ab" * 32,
        scenario=nm.get("scenario", "S3"),
        variant="eco_only",
        route=Route((bar,)),
        plan=Plan(green_start_ns=_ns(15.0), green_end_ns=_ns(45.0), planned_arrival_ns=_ns(17.0)),
        channel_map={
            "odometry": "/vehicle/odom",
            "gnss": topic,
            "lidar": "/localization/pose",
            "spat": "/v2x/spat",
            "control": "/eco/mode",
            "truth": "/sim/truth",
        },
        extra={"note": nm.get("extra", "synthetic fixture")},
    )
    quality = (
        QualityIssue(
            "gnss",
            "gap",
            15,
            nm.get("quality", "15 GNSS fixes missing (gap of 1.5 s)"),
            t_start_ns=_ns(5.0),
            t_end_ns=_ns(6.5),
        ),
    )
    log = DriveLog(channels, meta, quality)

    trig_ns = int(t_ns[trig_k]) if trig_k is not None else None
    end_ns = int(t_ns[-1]) + DT_NS
    findings: list[Finding] = [
        Finding(
            "configuration",
            "info",
            int(t_ns[0]),
            end_ns,
            -1,
            "The blackout penalty κ = 0.6 is below ln(1/τ_safe) = 0.80: a total loss of "
            "external sensing never revokes authority on its own.",
            evidence={"kappa": 0.6, "ln_inv_tau_safe": math.log(1 / 0.45)},
        ),
        Finding(
            "data_quality",
            "minor",
            _ns(5.0),
            _ns(6.5),
            -1,
            nm.get("dq_sentence", "GNSS had a gap of 1.5 s (15 fixes missing)."),
            evidence={"channel": "gnss", "count": 15},
        ),
    ]
    if trig_ns is not None:
        k = trig_k if trig_k is not None else 0
        shares = {
            "positional": float(r_bar_pos[k] / r_bar[k]),
            "semantic": float(r_bar_sem[k] / r_bar[k]),
            "interaction": float(r_bar_int[k] / r_bar[k]),
        }
        findings.append(
            Finding(
                "missed_revocation",
                "critical",
                trig_ns,
                end_ns,
                0,
                nm.get(
                    "sentence",
                    f"Trust fell below τ_safe at {TRIGGER_S:.1f} s (semantic residual: the SPaT "
                    "moved the green from 15.0 s to 25.0 s) but the vehicle kept eco authority "
                    "and ran the red.",
                ),
                evidence={"tau": float(tau[k]), "tau_safe": cfg.tau_safe, "ran_red": True},
                attribution=Attribution(
                    "semantic",
                    "timing_mismatch",
                    shares,
                    {"s_timing": 1.0, "g0_start_s": 15.0, "g_start_s": 25.0},
                ),
            )
        )
    inadm = ~admissible & (authority_rec := cols["authority_recorded"] == AUTH_ECO)
    if inadm.any():
        k0 = int(np.argmax(inadm))
        k1 = k0 + int(np.argmax(~inadm[k0:])) if (~inadm[k0:]).any() else n
        findings.append(
            Finding(
                "inadmissible_authority",
                "major",
                int(t_ns[k0]),
                int(t_ns[min(k1, n - 1)]),
                0,
                "Eco authority was held while τ < τ_adm (Theorem 1's threshold).",
                evidence={"min_margin_m": float(np.nanmin(margin))},
            )
        )
    del authority_rec
    recorded = DriveMetrics(
        clearance_m=-112.4,
        rest_s_m=262.4,
        rest_ns=None,
        stopped=False,
        energy_traction_kj=61.2,
        energy_battery_kj=66.5,
        ran_red=True,
        min_gap_m=None,
    )
    counterfactual = DriveMetrics(
        clearance_m=15.0,
        rest_s_m=135.0,
        rest_ns=_ns(19.2),
        stopped=True,
        energy_traction_kj=45.8,
        energy_battery_kj=49.1,
        ran_red=False,
        min_gap_m=None,
    )
    approach = ApproachResult(
        index=0,
        stop_bar=bar,
        t_start_ns=int(t_ns[0]),
        t_end_ns=end_ns,
        tick_start=0,
        tick_stop=n,
        trigger_ns=trig_ns,
        revocation_ns=trig_ns,
        recorded_revocation_ns=None,
        outcome="missed" if trig_ns is not None else "none",
        recorded=recorded,
        counterfactual=counterfactual if trig_ns is not None else None,
        min_tau=float(tau.min()),
        time_below_tau_safe_s=float(below.sum() * 0.1),
        availability={"gnss": float(gnss_ok.mean()), "lidar": 1.0},
        blackout_s=0.0,
        time_to_alert_s=None,
        position_source="truth" if with_truth else "lidar",
    )
    manifest: dict[str, object] = {
        "tool": "erl-audit",
        "tool_version": "0.1.0",
        "spec_version": "1",
        "input": {"path": meta.source_path, "sha256": meta.source_sha256, "format": "mcap"},
        "channel_map": dict(meta.channel_map),
        "config": cfg.to_dict(),
        "generated_at": "2024-06-01T13:00:00Z",
    }
    if "manifest" in nm:
        manifest["source_note"] = nm["manifest"]
    return log, AuditResult(
        config=cfg,
        timeline=timeline,
        approaches=(approach,),
        findings=tuple(findings),
        verdict="FAIL" if trig_ns is not None else "REVIEW",
        manifest=manifest,
        evidence=build_evidence(log, cfg, t_ns, (bar.signal_group,)),
        semantic_available=with_spat,
    )


@pytest.fixture(scope="session")
def s3_result() -> AuditResult:
    return make_s3_result()


@pytest.fixture(scope="session")
def hostile_result() -> AuditResult:
    """Every string that comes from the log carries an injection payload."""
    p = PAYLOADS
    res = make_s3_result(
        names={
            "log_id": p[0],
            "vehicle_id": p[1],
            "topic": p[2],
            "bar": p[3],
            "source_path": p[4],
            "scenario": p[5],
            "sentence": p[0] + " sentence " + p[1],
            "dq_sentence": p[3],
            "quality": p[1],
            "extra": p[2],
            "manifest": p[0],
        }
    )
    # a topic name as a channel-map key too
    ev = res.evidence
    res.evidence = replace(ev, channel_map={**ev.channel_map, "lead": p[1]})
    return res
