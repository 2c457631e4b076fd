"""Scenario simulator: the paper's intersection approach S0–S9 as seeded 1-D drive logs.

One vehicle approaches a stop bar at 150 m (signal group 1) with the calibrated Eco-CACC law
of ``reference/table1.md``; faults are injected into the sensor, SPaT, lead and priority
streams. Every run is deterministic for a seed, and both variants of a scenario share the
same noise draws:

- ``eco_only``: plain Eco-CACC, control mode ``eco`` throughout (plus a simple emergency
  brake on a tracked lead, so that a vehicle that ignores the lead does not drive into it);
- ``erl_gated``: the vehicle ran the gate online. The revocation time is the one the audit
  recomputes (:func:`erl_audit.engine.recomputed_revocation_ns` on the eco-only streams; the
  monitor is causal, so the streams before the revocation are the same in both variants).
  From then on the mode is ``fallback``; the eco command keeps running for ``t_r``, then the
  vehicle brakes at ``a_fallback`` to rest and stays there.

Rates: odometry, belief and truth at 50 Hz; GNSS, LiDAR, SPaT, lead, priority and control at
10 Hz; horizon 30 s (both ends included). The belief is the paper's dead reckoning
``ŝ_{k+1} = ŝ_k + (u_k + b_u + ε_k)·Δt``, never corrected by the sensors.

The closed loop (controller, emergency brake, fallback) is integrated step by step: each
step depends on the previous state, 1 501 steps per run. Everything else is vectorized.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any

import numpy as np
import numpy.typing as npt

from erl_audit.config import AuditConfig
from erl_audit.errors import InputError
from erl_audit.model import DriveLog, LogMeta, Plan, Route, StopBar

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]

VARIANTS: tuple[str, ...] = ("eco_only", "erl_gated")

#: Drives start at this instant plus a per-scenario offset (one minute per scenario number).
EPOCH_NS: int = int(datetime(2026, 3, 2, 9, 0, 0, tzinfo=UTC).timestamp()) * 1_000_000_000
VEHICLE_ID = "sim-ego-1"
NS = 1_000_000_000


@dataclass(frozen=True)
class SimParams:
    """Physical and calibration constants of the simulated approach (``table1.md``)."""

    horizon_s: float = 30.0
    fast_hz: int = 50  # odometry, belief, truth; integration step
    slow_hz: int = 10  # gnss, lidar, spat, lead, priority, control
    stop_bar_m: float = 150.0
    green_start_s: float = 15.0
    green_end_s: float = 45.0
    planned_arrival_s: float = 17.0
    entry_speed_mps: float = 7.1
    #: Eco-CACC: a = (u_ref − u)/H − λ·m·u/(2H²), clipped to [a_min, a_max]
    horizon_h_s: float = 2.0
    lam: float = 6.0e-5
    mass_kg: float = 1800.0
    a_min_mps2: float = -2.0
    a_max_mps2: float = 1.5
    #: dead reckoning
    dr_bias_mps: float = 0.55
    dr_noise_mps: float = 0.1
    belief_offset_m: float = 0.7
    #: sensors
    gnss_sigma_m: float = 1.5
    lidar_sigma_m: float = 0.2
    lidar_score: float = 0.95
    #: emergency brake on a tracked lead (active in both variants)
    aeb_ttc_s: float = 1.0
    aeb_decel_mps2: float = -6.0
    #: closer than this the brake also holds the ego back unless the gap is opening
    aeb_hold_gap_m: float = 3.0

    @property
    def u_ref_mps(self) -> float:
        return self.stop_bar_m / self.planned_arrival_s

    @property
    def n_fast(self) -> int:
        return round(self.horizon_s * self.fast_hz) + 1

    @property
    def n_slow(self) -> int:
        return round(self.horizon_s * self.slow_hz) + 1

    @property
    def ratio(self) -> int:
        return self.fast_hz // self.slow_hz


PARAMS = SimParams()


@dataclass(frozen=True)
class Scenario:
    """One scenario of the library. ``category`` is the paper's failure class."""

    id: str
    name: str
    category: str
    description: str
    in_paper: bool = True
    #: fault onset in seconds from the drive start (None: no fault)
    onset_s: float | None = None
    #: scenario-specific numbers (documented in ``description``)
    values: dict[str, float] = field(default_factory=dict)

    @property
    def number(self) -> int:
        return int(self.id[1:])


SCENARIOS: dict[str, Scenario] = {
    s.id: s
    for s in (
        Scenario(
            "S0",
            "nominal",
            "nominal",
            "No fault; SPaT red until 15 s, green 15–45 s, as the plan assumes.",
        ),
        Scenario(
            "S1",
            "GNSS noise",
            "observability",
            "GNSS noise σ rises from 1.5 m to 5 m at 5 s (multipath).",
            onset_s=5.0,
            values={"sigma_m": 5.0},
        ),
        Scenario(
            "S2",
            "GNSS denial",
            "observability",
            "No GNSS fix from 5 s to the end (messages continue, flagged invalid); "
            "LiDAR stays available.",
            onset_s=5.0,
        ),
        Scenario(
            "S3",
            "signal timing mismatch",
            "semantic",
            "At 12.0 s the SPaT updates to red until 25 s (extended red); "
            "the plan still assumes green at 15 s.",
            onset_s=12.0,
            values={"red_end_s": 25.0},
        ),
        Scenario(
            "S4",
            "SPaT staleness",
            "semantic",
            "The SPaT stream stops at 5 s; the signal itself runs nominally.",
            in_paper=False,
            onset_s=5.0,
        ),
        Scenario(
            "S5",
            "lead vehicle braking",
            "interaction",
            "A lead vehicle 55 m ahead at u_ref brakes at −3 m/s² to a stop from 6 s.",
            onset_s=6.0,
            values={"gap_m": 55.0, "decel_mps2": -3.0},
        ),
        Scenario(
            "S6",
            "cut-in",
            "interaction",
            "A vehicle cuts in 14 m ahead at 6 m/s at 9 s.",
            in_paper=False,
            onset_s=9.0,
            values={"gap_m": 14.0, "speed_mps": 6.0},
        ),
        Scenario(
            "S7",
            "emergency priority override",
            "interaction / policy",
            "An emergency-vehicle priority request is active from 7.7 s; SPaT not yet updated.",
            onset_s=7.7,
        ),
        Scenario(
            "S8",
            "multi-sensor agreement collapse",
            "conflict",
            "The GNSS fix jumps by −20 m at 8.0 s and stays offset (spoof or multipath "
            "lock); LiDAR stays consistent.",
            onset_s=8.0,
            values={"jump_m": -20.0},
        ),
        Scenario(
            "S9",
            "GNSS spoofing drift",
            "conflict",
            "GNSS spoofing: from 8 s the fix drifts away from the LiDAR at 1 m/s "
            "(backwards along the route).",
            in_paper=False,
            onset_s=8.0,
            values={"rate_mps": -1.0},
        ),
    )
}


def default_seed(scenario_id: str) -> int:
    """The fixed seed of a scenario: CRC-32 of its id (``"S1"`` → 2173770834)."""
    return zlib.crc32(scenario_id.encode("ascii"))


def start_ns(scenario_id: str) -> int:
    """Absolute start of a scenario's drive: the epoch plus one minute per scenario number."""
    return EPOCH_NS + SCENARIOS[scenario_id].number * 60 * NS


@dataclass(frozen=True)
class _Noise:
    dr: F64  # per fast step, m/s
    gnss: F64  # standard normal per slow sample
    lidar: F64  # standard normal per slow sample


def _draw_noise(seed: int, p: SimParams) -> _Noise:
    rng = np.random.default_rng(seed)
    dr = rng.normal(0.0, p.dr_noise_mps, p.n_fast)
    gnss = rng.standard_normal(p.n_slow)
    lidar = rng.standard_normal(p.n_slow)
    return _Noise(dr=dr, gnss=gnss, lidar=lidar)


@dataclass(frozen=True)
class _Drive:
    s: F64  # true position per fast step
    u: F64  # true speed per fast step
    a: F64  # applied acceleration over [t_k, t_k+1)
    lead_s: F64  # lead position per fast step (NaN where no lead is tracked)
    lead_u: F64
    lead_a: F64


def _eco_accel(u: float, p: SimParams) -> float:
    h = p.horizon_h_s
    a = (p.u_ref_mps - u) / h - p.lam * p.mass_kg * u / (2.0 * h * h)
    return min(max(a, p.a_min_mps2), p.a_max_mps2)


def _drive(sc: Scenario, p: SimParams, trig_k: int | None, cfg: AuditConfig) -> _Drive:
    """Integrate the closed loop. ``trig_k``: fast step of the revocation (None: never)."""
    n = p.n_fast
    dt = 1.0 / p.fast_hz
    n_tr = round(cfg.t_r_s * p.fast_hz)
    a_fb = cfg.a_fallback_mps2
    s_arr = np.zeros(n)
    u_arr = np.zeros(n)
    a_arr = np.zeros(n)
    ls = np.full(n, np.nan)
    lu = np.full(n, np.nan)
    la = np.full(n, np.nan)
    s, u = 0.0, p.entry_speed_mps
    # lead vehicle state
    lead_on = False
    lead_s = lead_u = lead_a = 0.0
    brake_k = cut_k = -1
    lead_decel = 0.0
    if sc.id == "S5":
        lead_on, lead_s, lead_u = True, sc.values["gap_m"], p.u_ref_mps
        brake_k = round(float(sc.onset_s or 0.0) * p.fast_hz)
        lead_decel = sc.values["decel_mps2"]
    elif sc.id == "S6":
        cut_k = round(float(sc.onset_s or 0.0) * p.fast_hz)
    for k in range(n):
        if k == cut_k:
            lead_on, lead_s, lead_u = True, s + sc.values["gap_m"], sc.values["speed_mps"]
        if lead_on:
            lead_a = lead_decel if (brake_k >= 0 and k >= brake_k and lead_u > 0.0) else 0.0
            lead_a = max(lead_a, -lead_u / dt)
            ls[k], lu[k], la[k] = lead_s, lead_u, lead_a
        # controller
        fallback = trig_k is not None and k >= trig_k + n_tr
        a = a_fb if fallback else _eco_accel(u, p)
        if lead_on:
            gap = lead_s - s
            closing = u - lead_u
            if (closing > 0.0 and gap < p.aeb_ttc_s * closing) or (
                gap < p.aeb_hold_gap_m and closing > -0.5
            ):
                a = min(a, p.aeb_decel_mps2)
        a = max(a, -u / dt)  # come to rest exactly, never roll backwards
        if u <= 0.0 and fallback:
            a = 0.0  # the fallback holds the vehicle at rest
        s_arr[k], u_arr[k], a_arr[k] = s, u, a
        s += u * dt + 0.5 * a * dt * dt
        u = max(u + a * dt, 0.0)
        if lead_on:
            lead_s += lead_u * dt + 0.5 * lead_a * dt * dt
            lead_u = max(lead_u + lead_a * dt, 0.0)
    return _Drive(s_arr, u_arr, a_arr, ls, lu, la)


def _spat(sc: Scenario, p: SimParams, t0: int, t_slow: I64) -> dict[str, npt.NDArray[Any]]:
    """A 10 Hz SPaT stream for signal group 1: current phase and its end times."""
    rel = (t_slow - t0) / NS
    g0 = t0 + round(p.green_start_s * NS)
    g1 = t0 + round(p.green_end_s * NS)
    red_until = np.full(len(rel), g0, dtype=np.int64)
    if sc.id == "S3":
        upd = rel >= float(sc.onset_s or 0.0) - 1e-9
        red_until = np.where(upd, t0 + round(sc.values["red_end_s"] * NS), red_until)
    green = t_slow >= red_until
    green_len = g1 - g0
    # the end of the current phase: the red's end while red, the green's end while green
    end = np.where(green, red_until + green_len, red_until).astype(np.int64)
    phase = np.where(green, "green", "red")
    keep = np.ones(len(rel), dtype=bool)
    if sc.id == "S4":
        keep = rel <= float(sc.onset_s or 0.0) + 1e-9
    return {
        "t_ns": t_slow[keep],
        "signal_group": np.ones(int(keep.sum()), dtype=np.int64),
        "phase": phase[keep],
        "min_end_ns": end[keep],
        "max_end_ns": end[keep],
        "likely_end_ns": end[keep],
    }


def _channels(
    sc: Scenario,
    p: SimParams,
    drive: _Drive,
    noise: _Noise,
    t0: int,
    trig_ns: int | None,
) -> dict[str, dict[str, npt.NDArray[Any]]]:
    n, m, r = p.n_fast, p.n_slow, p.ratio
    t_fast = t0 + np.arange(n, dtype=np.int64) * (NS // p.fast_hz)
    t_slow = t0 + np.arange(m, dtype=np.int64) * (NS // p.slow_hz)
    rel = np.arange(m, dtype=np.float64) / p.slow_hz
    dt = 1.0 / p.fast_hz
    onset = float(sc.onset_s) if sc.onset_s is not None else np.inf
    after = rel >= onset - 1e-9
    # belief: dead reckoning, never corrected
    inc = (drive.u + p.dr_bias_mps + noise.dr) * dt
    belief = np.empty(n)
    belief[0] = drive.s[0] + p.belief_offset_m
    belief[1:] = belief[0] + np.cumsum(inc[:-1])
    s_slow = drive.s[::r]
    # GNSS
    sigma = np.full(m, p.gnss_sigma_m)
    if sc.id == "S1":
        sigma = np.where(after, sc.values["sigma_m"], sigma)
    gnss = s_slow + sigma * noise.gnss
    if sc.id == "S8":
        gnss = gnss + np.where(after, sc.values["jump_m"], 0.0)
    if sc.id == "S9":
        gnss = gnss + np.where(after, sc.values["rate_mps"] * (rel - onset), 0.0)
    valid = np.ones(m, dtype=bool)
    h_acc = sigma.copy()
    if sc.id == "S2":
        valid = ~after
        # a receiver without a fix keeps publishing: the last fix repeated, no accuracy
        last = np.maximum.accumulate(np.where(valid, np.arange(m), 0))
        gnss = gnss[last]
        h_acc = np.where(valid, h_acc, np.nan)
    lidar = s_slow + p.lidar_sigma_m * noise.lidar
    # control
    mode = np.full(m, "eco")
    if trig_ns is not None:
        mode = np.where(t_slow >= trig_ns, "fallback", mode)
    ch: dict[str, dict[str, npt.NDArray[Any]]] = {
        "odometry": {"t_ns": t_fast, "speed_mps": drive.u, "accel_mps2": drive.a},
        "belief": {"t_ns": t_fast, "s_m": belief},
        "truth": {"t_ns": t_fast, "s_m": drive.s, "speed_mps": drive.u},
        "gnss": {"t_ns": t_slow, "s_m": gnss, "valid": valid, "h_acc_m": h_acc},
        "lidar": {
            "t_ns": t_slow,
            "s_m": lidar,
            "valid": np.ones(m, dtype=bool),
            "score": np.full(m, p.lidar_score),
        },
        "spat": _spat(sc, p, t0, t_slow),
        "priority": {"t_ns": t_slow, "active": after if sc.id == "S7" else np.zeros(m, bool)},
        "control": {"t_ns": t_slow, "mode": mode, "accel_cmd_mps2": drive.a[::r]},
    }
    tracked = np.isfinite(drive.lead_s[::r])
    if tracked.any():
        ch["lead"] = {
            "t_ns": t_slow[tracked],
            "gap_m": (drive.lead_s[::r] - s_slow)[tracked],
            "lead_speed_mps": drive.lead_u[::r][tracked],
            "lead_accel_mps2": drive.lead_a[::r][tracked],
        }
    return {name: {k: _quantize(k, v) for k, v in cols.items()} for name, cols in ch.items()}


#: recording resolution: positions and gaps to 1 mm, speeds and accelerations to 0.1 mm/s(²)
_DECIMALS = {"_m": 3, "_mps": 4, "_mps2": 4}


def _quantize(name: str, values: npt.NDArray[Any]) -> npt.NDArray[Any]:
    """Round a float column to what a recorder would store (keeps the sample logs small)."""
    if values.dtype.kind != "f":
        return values
    for suffix, dec in _DECIMALS.items():
        if name.endswith(suffix):
            return np.round(values, dec)
    return np.round(values, 4)


def _log(
    sc: Scenario,
    variant: str,
    p: SimParams,
    drive: _Drive,
    noise: _Noise,
    t0: int,
    seed: int,
    trig_ns: int | None,
) -> DriveLog:
    route = Route(
        stop_bars=(StopBar(s_m=p.stop_bar_m, signal_group=1, intersection_id=1, name="stop bar"),)
    )
    plan = Plan(
        green_start_ns=t0 + round(p.green_start_s * NS),
        green_end_ns=t0 + round(p.green_end_s * NS),
        planned_arrival_ns=t0 + round(p.planned_arrival_s * NS),
    )
    extra: dict[str, object] = {"simulator_seed": seed, "scenario_name": sc.name}
    if variant == "erl_gated":
        extra["online_revocation_ns"] = trig_ns if trig_ns is not None else "none"
    meta = LogMeta(
        log_id=f"{sc.id}_{variant}",
        vehicle_id=VEHICLE_ID,
        source_path=f"simulated:{sc.id}/{variant}",
        scenario=sc.id,
        variant=variant,
        route=route,
        plan=plan,
        channel_map={},
        extra=extra,
    )
    return DriveLog(_channels(sc, p, drive, noise, t0, trig_ns), meta)


def simulate(
    scenario_id: str,
    variant: str,
    *,
    seed: int | None = None,
    config: AuditConfig | None = None,
) -> DriveLog:
    """Simulate one scenario in one variant; the same arguments give the same log."""
    sc = SCENARIOS.get(scenario_id)
    if sc is None:
        raise InputError(f"Unknown scenario {scenario_id!r}; choose one of {', '.join(SCENARIOS)}.")
    if variant not in VARIANTS:
        raise InputError(f"Unknown variant {variant!r}; choose one of {', '.join(VARIANTS)}.")
    cfg = config if config is not None else AuditConfig()
    p = PARAMS
    seed = default_seed(scenario_id) if seed is None else seed
    if seed < 0:
        raise InputError(f"The seed must be a non-negative integer, got {seed!r}.")
    noise = _draw_noise(seed, p)
    t0 = start_ns(scenario_id)
    drive = _drive(sc, p, None, cfg)
    log = _log(sc, "eco_only", p, drive, noise, t0, seed, None)
    if variant == "eco_only":
        return log
    from erl_audit.engine import recomputed_revocation_ns

    trig_ns = recomputed_revocation_ns(log, cfg)
    trig_k: int | None = None
    if trig_ns is not None:
        step = NS // p.fast_hz
        trig_k = -(-(trig_ns - t0) // step)  # first fast step at or after the revocation
        drive = _drive(sc, p, trig_k, cfg)
    return _log(sc, variant, p, drive, noise, t0, seed, trig_ns)


#: The paper's Table I (reference/table1.md): trigger [s] (None: N/A), clearance [m], energy [kJ].
PAPER_TABLE_I: dict[str, tuple[float | None, float, float]] = {
    "S0": (None, -55.0, 60.9),
    "S1": (None, -25.3, 54.5),
    "S2": (None, -64.6, 63.0),
    "S3": (12.3, 15.0, 45.8),
    "S5": (10.2, 33.2, 42.0),
    "S7": (8.2, 50.3, 38.5),
    "S8": (8.3, 49.4, 38.7),
}
