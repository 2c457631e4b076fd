"""Build the per-tick timeline of monitor spec v1.1 from a DriveLog (DESIGN §3–§4, §8).

:func:`compute` runs every step — ticks, belief, innovations, availability, r_pos, the
semantic and interaction indicators, r_env, the EMA, τ, the gate and Theorem 1 — over whole
arrays and returns the timeline as a :class:`~erl_audit.model.Table` plus what the later
stages (metrics, findings, manifest) need to know about how it was computed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from erl_audit import monitor as m
from erl_audit.config import AuditConfig
from erl_audit.gate import POLICIES
from erl_audit.model import EXTERNAL_SENSORS, DriveLog, StopBar, Table
from erl_audit.result import (
    AUTH_ECO,
    AUTH_FALLBACK,
    AUTH_MANUAL,
    AUTH_UNKNOWN,
    CONSTRAINT_LEAD,
    CONSTRAINT_NONE,
    CONSTRAINT_STOP_BAR,
    SensorAvailability,
)
from erl_audit.signals import SignalView, signal_view

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]


@dataclass(frozen=True)
class Approach:
    """One approach as the timeline found it (DESIGN §3): its ticks, its stop bar, the
    signal view it audits and the premise of its semantic indicator."""

    index: int
    #: [tick_start, tick_stop) ticks of the timeline
    tick_start: int
    tick_stop: int
    bar: StopBar | None
    signal: SignalView
    #: the premise green window (absolute ns; None: none announced, or open)
    premise_start_ns: int | None
    premise_end_ns: int | None

    @property
    def bounds(self) -> tuple[int, int]:
        return self.tick_start, self.tick_stop


@dataclass
class Computed:
    timeline: Table
    belief: m.Belief
    approaches: tuple[Approach, ...]
    #: ticks before the first approach, which belong to none (all of them when there is none)
    pre: int
    sensors: dict[str, m.SensorTrack]
    #: every sensor's availability window as used (gnss, lidar, lead), in channel order
    availability: dict[str, SensorAvailability]
    #: per tick, whether each of those sensors was available (the one mask everything reads)
    available: dict[str, npt.NDArray[np.bool_]]
    semantic_available: bool
    #: where the log ends (never before its last tick): no finding runs past it
    end_ns: int
    alignment: dict[str, float | int] = field(default_factory=dict)


def _belief(log: DriveLog, config: AuditConfig) -> tuple[m.Belief, dict[str, float | int]]:
    b = log.get("belief")
    if b is not None:
        return m.Belief(b.t_ns, m.position_of(b), "recorded"), {}
    if log.frame == "1d":
        return m.dead_reckon_1d(log, [int(log["odometry"].t_ns[0])]), {}
    return m.aligned_odometry_2d(log, config)


def _approaches(
    log: DriveLog, belief: m.Belief, ticks: I64, bars: tuple[StopBar, ...], config: AuditConfig
) -> tuple[m.Belief, list[int], list[int]]:
    """The approaches (first tick and bar index of each) and the belief they are found on
    (DESIGN §3). A dead-reckoned 1-D belief is re-anchored at each approach start on the
    first valid external fix at or after it, so the next approach is looked for on the
    re-anchored belief; an approach that starts at the log's first tick keeps the belief's
    own anchor (the first valid external fix, §2). No stop bar (a log without a route, or a
    2-D log): one approach over the whole log."""
    if belief.dims != 1 or not bars:
        return belief, [0], [-1]
    s_hat = belief.at(ticks)
    dr = m.DeadReckoning.of(log) if belief.source == "dead_reckoned" else None
    s = belief.pos.copy()
    starts: list[int] = []
    bar_of: list[int] = []
    first_bar, from_tick = 0, 0
    while (nxt := m.next_approach(s_hat, bars, first_bar, from_tick, config)) is not None:
        b, a = nxt
        starts.append(a)
        bar_of.append(b)
        if dr is not None and a > 0:
            dr.reanchor(s, int(ticks[a]))  # the tail only: O(n) per approach
            s_hat = m.Belief(belief.t_ns, s, belief.source).at(ticks)
        first_bar, from_tick = b + 1, a
    return m.Belief(belief.t_ns, s, belief.source), starts, bar_of


def compute(log: DriveLog, config: AuditConfig) -> Computed:
    ticks = m.make_ticks(log, config)
    n = len(ticks)
    belief, alignment = _belief(log, config)
    bars_all = log.stop_bars()
    one_d = belief.dims == 1
    belief, starts, bar_of = _approaches(log, belief, ticks, bars_all, config)
    seg = m.approach_segments(starts, n)
    bounds = m.segment_bounds(starts, n)
    #: ticks before the first approach belong to none (all of them when there is none)
    pre = starts[0] if starts else n
    s_hat = belief.at(ticks) if one_d else None
    pos_hat = belief.at(ticks)
    u = m.speed_at(log, belief, ticks)

    # --- positional residual
    sensors: dict[str, m.SensorTrack] = {}
    ages = {"gnss": config.max_age_gnss_s, "lidar": config.max_age_lidar_s}
    for name in EXTERNAL_SENSORS:
        t = log.get(name)
        if t is not None:
            sensors[name] = m.innovations(name, t, belief, ticks, ages[name])
    deltas = (
        np.stack([sensors[k].delta_ticks for k in sensors], 1)
        if sensors
        else np.full((n, 0), np.nan)
    )
    r_pos = m.positional_residual(deltas, config)

    # --- semantic indicator, per approach (and before the first: no premise yet)
    spat = log.get("spat")
    perception = log.get("perception")
    timing = np.zeros(n)
    stale = np.zeros(n)
    contra = np.zeros(n)
    green_at_eta = np.zeros(n, dtype=bool)
    phase = np.full(n, "unknown", dtype="<U7")
    bars: list[StopBar | None] = [bars_all[b] if b >= 0 else None for b in bar_of]
    approaches: list[Approach] = []
    end_ns = int(ticks[-1]) + 1
    spans: list[tuple[int, int, StopBar | None, int]] = [
        (a, b, bars[k], log.start_ns if a == 0 else int(ticks[a]))
        for k, (a, b) in enumerate(bounds)
    ]
    if pre > 0:  # the bar ahead, with its premise not before the approach starts
        bar_ahead = bars[0] if bars else bars_all[0]
        spans.insert(0, (0, pre, bar_ahead, int(ticks[pre]) if pre < n else end_ns))
    group_rows: dict[int, Table] = {}
    for a, b, bar, from_ns in spans:
        view = signal_view(spat, bar, config, group_rows)
        group = view.group
        st = m.spat_state(
            view,
            ticks[a:b],
            None if s_hat is None else s_hat[a:b],
            u[a:b],
            bar,
            log.meta.plan if a == pre else None,  # a recorded plan is the first approach's
            from_ns,
            log.start_ns,
            config,
        )
        # once ŝ is past the approach's stop bar the plan for it is spent: s = 0 (§4)
        live = (
            np.ones(b - a, dtype=bool)
            if s_hat is None or bar is None
            else ~np.maximum.accumulate(s_hat[a:b] >= bar.s_m)
        )
        timing[a:b] = np.where(live, st.timing, 0.0)
        stale[a:b] = np.where(live, st.stale, 0.0)
        contra[a:b] = np.where(live, m.contradiction(perception, st.phase, ticks[a:b], group), 0.0)
        green_at_eta[a:b] = st.green_at_eta
        phase[a:b] = st.phase
        if a >= pre:
            approaches.append(
                Approach(len(approaches), a, b, bar, view, st.premise_start_ns, st.premise_end_ns)
            )
    s_sem = np.maximum(np.maximum(timing, stale), contra)

    # --- interaction indicator
    ls = m.lead_state(log.get("lead"), ticks, config)
    rho_lead = m.lead_indicator(ls, u, config)
    rho_pri = m.hold_bool(log.get("priority"), "active", ticks)
    rho = np.maximum(rho_lead, rho_pri)

    # --- residual, EMA, trust
    scale = config.w_env * config.sigma_r_m
    r_env = (s_sem + rho) * scale
    r = r_pos + r_env
    r_bar = m.ema(r, config.alpha)
    r_bar_pos = m.ema(r_pos, config.alpha)
    r_bar_sem = m.ema(s_sem * scale, config.alpha)
    r_bar_int = m.ema(rho * scale, config.alpha)
    tau = np.exp(-r_bar / config.sigma_r_m)
    # the gate acts inside approaches only: eco before the first
    authority = POLICIES[config.gate_policy](tau, seg, config) | (seg < 0)

    # --- Theorem 1
    ahead = np.full(n, np.inf)
    kind = np.full(n, CONSTRAINT_NONE, dtype=np.int8)
    dist_to_go = np.full(n, np.nan)
    if s_hat is not None:
        for k, (a, b) in enumerate(bounds):
            bar = bars[k]
            if bar is None:
                continue
            togo = bar.s_m - s_hat[a:b]
            dist_to_go[a:b] = togo
            active = (togo > 0) & ~green_at_eta[a:b]
            ahead[a:b] = np.where(active, togo, np.inf)
            kind[a:b] = np.where(active, CONSTRAINT_STOP_BAR, CONSTRAINT_NONE)
    room = m.lead_stop_distance(ls, config)
    lead_nearer = np.isfinite(room) & (room < ahead)
    ahead = np.where(lead_nearer, room, ahead)
    kind = np.where(lead_nearer, CONSTRAINT_LEAD, kind).astype(np.int8)
    has_c = np.isfinite(ahead)
    margin = np.where(has_c, ahead - m.d_stop(u, config), np.nan)
    with np.errstate(over="ignore"):
        tau_adm = np.where(has_c, np.exp(-margin / config.sigma_r_m), np.nan)
    admissible = ~has_c | (tau >= tau_adm)
    d_obs = np.where(has_c, (s_hat if s_hat is not None else 0.0) + ahead, np.nan)
    if s_hat is None:
        d_obs = np.full(n, np.nan)

    # --- recorded authority
    rec = np.full(n, AUTH_UNKNOWN, dtype=np.int8)
    ctrl = log.get("control")
    if ctrl is not None:
        idx = m.latest_index(ctrl.t_ns, ticks)
        modes = ctrl["mode"][np.clip(idx, 0, None)]
        code = np.select(
            [modes == "eco", modes == "fallback"], [AUTH_ECO, AUTH_FALLBACK], AUTH_MANUAL
        )
        rec = np.where(idx >= 0, code, AUTH_UNKNOWN).astype(np.int8)

    # --- truth
    truth = log.get("truth")
    if truth is not None and one_d == ("s_m" in truth):
        tr = m.Belief(truth.t_ns, m.position_of(truth), "truth")
        p_true = tr.at(ticks)
        err = np.abs(p_true - pos_hat) if one_d else np.hypot(*(p_true - pos_hat).T)
        # truth is interpolated between its samples, never held past its ends
        inside = (ticks >= int(truth.t_ns[0])) & (ticks <= int(truth.t_ns[-1]))
        err = np.where(inside, err, np.nan)
        s_true = np.where(inside, p_true, np.nan) if one_d else np.full(n, np.nan)
    else:
        err = np.full(n, np.nan)
        s_true = np.full(n, np.nan)

    cols: dict[str, npt.ArrayLike] = {"t_ns": ticks, "approach": seg}
    if one_d:
        cols["s_hat_m"] = pos_hat
    else:
        cols["x_hat_m"] = pos_hat[:, 0]
        cols["y_hat_m"] = pos_hat[:, 1]
    nan = np.full(n, np.nan)
    cols.update(
        u_mps=u,
        delta_gnss_m=sensors["gnss"].delta_ticks if "gnss" in sensors else nan,
        delta_lidar_m=sensors["lidar"].delta_ticks if "lidar" in sensors else nan,
        r_pos_m=r_pos,
        s_timing=timing,
        s_stale=stale,
        s_contra=contra,
        s_sem=s_sem,
        rho_lead=rho_lead,
        rho_priority=rho_pri,
        rho=rho,
        r_env_m=r_env,
        r_m=r,
        r_bar_m=r_bar,
        r_bar_pos_m=r_bar_pos,
        r_bar_sem_m=r_bar_sem,
        r_bar_int_m=r_bar_int,
        tau=tau,
        bound_m=r_bar.copy(),  # σ_r·ln(1/τ) = r̄ exactly
        d_obs_m=d_obs,
        constraint=kind,
        dist_to_go_m=dist_to_go,
        margin_m=margin,
        tau_adm=tau_adm,
        admissible=admissible,
        authority=np.where(authority, AUTH_ECO, AUTH_FALLBACK).astype(np.int8),
        authority_recorded=rec,
        phase=phase,
        s_true_m=s_true,
        error_m=err,
    )
    available = {name: np.isfinite(tr.delta_ticks) for name, tr in sensors.items()}
    if ls.max_age_ns is not None:
        available["lead"] = ls.available
    rules = {name: (tr.max_age_ns, tr.max_age_rule) for name, tr in sensors.items()}
    if ls.max_age_ns is not None:
        rules["lead"] = (ls.max_age_ns, ls.max_age_rule)
    availability = {
        name: SensorAvailability(name, age, rule, float(np.mean(available[name])))
        for name, (age, rule) in rules.items()
    }
    return Computed(
        timeline=Table(cols),
        belief=belief,
        approaches=tuple(approaches),
        pre=pre,
        sensors=sensors,
        availability=availability,
        available=available,
        end_ns=max(log.end_ns, int(ticks[-1])),
        semantic_available=spat is not None,
        alignment=alignment,
    )


def belief_plan(log: DriveLog, config: AuditConfig) -> tuple[str, dict[str, float | int]]:
    """The belief the audit will use (its source and, in 2-D, the alignment fit): the same
    step as :func:`compute`, for ``erl-audit info``. Raises InputError as the audit would."""
    belief, alignment = _belief(log, config)
    return belief.source, alignment
