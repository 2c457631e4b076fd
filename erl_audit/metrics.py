"""Per-approach metrics (the paper's Table I columns and more) for the recorded drive and
its ERL-gated counterfactual: the recorded motion until t_trig + t_r, then a_fallback to
rest (DESIGN §6)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from erl_audit import events as ev
from erl_audit import monitor as m
from erl_audit.config import AuditConfig
from erl_audit.energy import acceleration, battery_energy_j, fallback_stop, traction_energy_j
from erl_audit.model import DriveLog, StopBar
from erl_audit.result import (
    AUTH_FALLBACK,
    AUTH_MANUAL,
    AUTH_UNKNOWN,
    ApproachResult,
    DriveMetrics,
    Outcome,
    PositionSource,
    Stop,
)
from erl_audit.signals import SignalView
from erl_audit.timeline import Computed

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]
NS = m.NS


@dataclass(frozen=True)
class Motion:
    """What the vehicle really did: position (best source), speed and acceleration."""

    t_pos_ns: I64
    s_m: F64
    source: PositionSource
    t_ns: I64
    u_mps: F64
    a_mps2: F64


def _covers(t: I64, t0: int, t1: int) -> bool:
    """Whether samples span [t0, t1] (to within a second at either end)."""
    return len(t) >= 2 and int(t[0]) <= t0 + NS and int(t[-1]) >= t1 - NS


def own_interval(log: DriveLog, c: Computed, t0: int, t1: int) -> tuple[int, int]:
    """The approach's own interval (DESIGN §6): [t0, t1] clipped to the vehicle's own motion
    record (odometry, else the belief), so that a SPaT or lead stream starting before the
    drive or outlasting it does not widen the span a position source must cover."""
    odo = log.get("odometry")
    t = odo.t_ns if odo is not None else c.belief.t_ns
    if not len(t):
        return t0, t1
    a, b = max(t0, int(t[0])), min(t1, int(t[-1]))
    return (a, b) if a <= b else (t0, t1)


def speed_track(log: DriveLog, c: Computed) -> tuple[I64, F64, F64]:
    """The drive's (times, speed, acceleration): the odometry's, else the belief's; one
    for every approach of the audit (it does not depend on the approach)."""
    odo = log.get("odometry")
    if odo is not None:
        t, u = odo.t_ns, odo.f("speed_mps")
        acc = odo.get("accel_mps2")
        a_given = None if acc is None else np.asarray(acc, dtype=np.float64)
    else:
        t = c.belief.t_ns
        u = m.speed_at(log, c.belief, t)
        a_given = None
    a, _ = acceleration(t, u, a_given)
    return t, u, a


def motion(
    log: DriveLog, c: Computed, t0: int, t1: int, track: tuple[I64, F64, F64] | None = None
) -> Motion:
    """Positions from the first source that covers the approach's own interval: truth, then
    the best external sensor (LiDAR, GNSS), else the belief — never a stream held past its
    end. ``track``: :func:`speed_track` of the log, when already computed."""
    t_pos: I64
    src: PositionSource
    name: PositionSource
    own = own_interval(log, c, t0, t1)
    for name in ("truth", "lidar", "gnss"):
        tab = log.get(name)
        if tab is None or "s_m" not in tab:
            continue
        ok = m.valid_mask(tab)
        if _covers(tab.t_ns[ok], *own):
            t_pos, s, src = tab.t_ns[ok], tab.f("s_m")[ok], name
            break
    else:
        b = c.belief
        t_pos = b.t_ns
        s = b.pos if b.dims == 1 else np.full(len(b.t_ns), np.nan)
        src = "belief"
    t, u, a = speed_track(log, c) if track is None else track
    return Motion(t_pos, s, src, t, u, a)


def _interp(t_q: I64, t: I64, v: F64) -> F64:
    t0 = int(t[0])
    return np.interp(m.rel_s(t_q, t0), m.rel_s(t, t0), v)


def _window(t: I64, t0: int, t1: int) -> npt.NDArray[np.bool_]:
    return (t >= t0) & (t <= t1)


def _min_gap(log: DriveLog, t0: int, t1: int, shift: tuple[I64, F64] | None = None) -> float | None:
    """Minimum lead gap in [t0, t1]; with ``shift`` (times, extra distance the ego is
    behind its recorded position), the counterfactual gap."""
    lead = log.get("lead")
    if lead is None:
        return None
    w = _window(lead.t_ns, t0, t1)
    if not w.any():
        return None
    gap = lead.f("gap_m")[w]
    if shift is not None:
        gap = gap + _interp(lead.t_ns[w], shift[0], shift[1])
    return float(np.min(gap))


@dataclass(frozen=True)
class Span:
    """One approach as its metrics see it: the log, the vehicle's motion, the stop bar and
    signal view it is audited against, and its interval [t0, t1]."""

    log: DriveLog
    mo: Motion
    bar: StopBar | None
    view: SignalView
    t0: int
    t1: int


def _metrics(
    sp: Span,
    config: AuditConfig,
    trajectory: tuple[F64, F64, F64],
    x: int | None,
    *,
    clearance_m: float | None,
    rest_s_m: float | None,
    rest_ns: int | None,
    stopped: bool,
    min_gap_m: float | None,
    stops: tuple[Stop, ...] = (),
) -> DriveMetrics:
    """The metrics of a drive (recorded or counterfactual) from its ``trajectory`` (seconds
    since t0, speed, acceleration) and its stop-bar crossing ``x``: the energies of the
    trajectory, the signal phase at the crossing and whether that was a red crossing."""
    ts, u, a = trajectory
    x_phase = ev.crossing_phase(sp.view, x)
    red_x = x if x_phase == "red" else None
    return DriveMetrics(
        clearance_m=clearance_m,
        rest_s_m=rest_s_m,
        rest_ns=rest_ns,
        stopped=stopped,
        energy_traction_kj=traction_energy_j(ts, u, a, config) / 1e3,
        energy_battery_kj=battery_energy_j(ts, u, a, config) / 1e3,
        ran_red=red_x is not None,
        min_gap_m=min_gap_m,
        red_crossing_ns=red_x,
        bar_crossing_ns=x,
        bar_crossing_phase=x_phase,
        stops=stops,
    )


def drive_metrics(sp: Span, config: AuditConfig) -> DriveMetrics:
    """Metrics of the recorded drive within [t0, t1]."""
    mo, bar, t0, t1 = sp.mo, sp.bar, sp.t0, sp.t1
    w = _window(mo.t_ns, t0, t1)
    t, u, a = mo.t_ns[w], mo.u_mps[w], mo.a_mps2[w]
    at_rest = ev.rest(t, u, config.rest_speed_mps, t1)
    rest_ns = at_rest.t_ns
    rest_s = float(ev.position_at(np.array([rest_ns]), mo.t_pos_ns, mo.s_m)[0])
    rest_s_m = rest_s if np.isfinite(rest_s) else None
    x: int | None = None
    if bar is not None and np.isfinite(mo.s_m).all():
        pw = _window(mo.t_pos_ns, t0, t1)
        x = ev.crossing_ns(mo.t_pos_ns[pw], mo.s_m[pw], bar) if pw.any() else None
    return _metrics(
        sp,
        config,
        (m.rel_s(t, t0), u, a),
        x,
        clearance_m=None if bar is None or rest_s_m is None else bar.s_m - rest_s_m,
        rest_s_m=rest_s_m,
        rest_ns=rest_ns,
        stopped=at_rest.stopped,
        min_gap_m=_min_gap(sp.log, t0, t1),
        stops=ev.stops(t, u, config.rest_speed_mps, mo.t_pos_ns, mo.s_m),
    )


def counterfactual_metrics(sp: Span, t_trig: int, config: AuditConfig) -> DriveMetrics:
    """The recorded motion until t_trig + t_r, then a_fallback to rest."""
    log, mo, bar, t0, t1 = sp.log, sp.mo, sp.bar, sp.t0, sp.t1
    # brake t_r after the trigger; if the data end first, from the last recorded state
    t_b = min(t_trig + round(config.t_r_s * NS), int(mo.t_ns[-1]), int(mo.t_pos_ns[-1]))
    w = _window(mo.t_ns, t0, t_b)
    t, u, a = mo.t_ns[w], mo.u_mps[w], mo.a_mps2[w]
    u_b = float(_interp(np.array([t_b]), mo.t_ns, mo.u_mps)[0])
    s_b = float(_interp(np.array([t_b]), mo.t_pos_ns, mo.s_m)[0])
    stop = fallback_stop(s_b, u_b, config)
    ts_drive = m.rel_s(t, t0)
    ts_stop = (t_b - t0) / NS + stop.t_s
    t_all = np.concatenate([ts_drive, ts_stop])
    u_all = np.concatenate([u, stop.u_mps])
    a_all = np.concatenate([a, stop.a_mps2])
    x: int | None = None
    if bar is not None and bar.s_m > s_b and stop.rest_s_m > bar.s_m:
        x = int(t_b + round(float(np.interp(bar.s_m, stop.s_m, stop.t_s)) * NS))
    elif bar is not None and s_b >= bar.s_m:
        pw = _window(mo.t_pos_ns, t0, t_b)
        x = ev.crossing_ns(mo.t_pos_ns[pw], mo.s_m[pw], bar) if pw.any() else None
    # counterfactual lead gap: the ego is behind its recorded position after t_b
    t_grid = np.concatenate([[t_b], t_b + np.round(stop.t_s * NS).astype(np.int64)[1:]])
    s_cf = np.concatenate([[s_b], stop.s_m[1:]])
    behind = _interp(t_grid, mo.t_pos_ns, mo.s_m) - s_cf
    lead = log.get("lead")
    min_gap = _min_gap(log, t0, t_b)
    if lead is not None:
        after = _min_gap(
            log,
            t_b,
            t1,
            (
                np.concatenate([t_grid, [max(t1, int(t_grid[-1]) + 1)]]),
                np.concatenate([behind, [behind[-1]]]),
            ),
        )
        if after is not None:
            min_gap = after if min_gap is None else min(min_gap, after)
    return _metrics(
        sp,
        config,
        (t_all, u_all, a_all),
        x,
        clearance_m=None if bar is None else bar.s_m - stop.rest_s_m,
        rest_s_m=stop.rest_s_m if np.isfinite(stop.rest_s_m) else None,  # 2-D: no along-track s
        rest_ns=t_b + round(stop.duration_s * NS),
        stopped=True,
        min_gap_m=min_gap,
    )


def _first(flag: npt.NDArray[np.bool_], t: I64) -> int | None:
    hit = np.nonzero(flag)[0]
    return int(t[hit[0]]) if len(hit) else None


def _recorded_revocation(
    rec: npt.NDArray[np.generic], t: I64, not_before: int | None
) -> int | None:
    """When the recorded control gave up eco authority (fallback or a manual takeover): the
    start of the first non-eco run that is still on at or after ``not_before`` (so an earlier,
    unrelated fallback that ended does not count), or the first non-eco run at all."""
    non_eco = (rec == AUTH_FALLBACK) | (rec == AUTH_MANUAL)
    if not non_eco.any():
        return None
    idx = np.arange(len(rec))
    starts = non_eco & ~np.concatenate([[False], non_eco[:-1]])
    run_start = np.maximum.accumulate(np.where(starts, idx, -1))
    if not_before is None:
        j = int(np.argmax(non_eco))
    else:
        hit = np.nonzero(non_eco & (t >= not_before))[0]
        if not len(hit):
            return None
        j = int(hit[0])
    return int(t[run_start[j]])


def approach_results(log: DriveLog, c: Computed, config: AuditConfig) -> tuple[ApproachResult, ...]:
    tl = c.timeline
    ticks = tl.t_ns
    out: list[ApproachResult] = []
    n_app = len(c.approaches)
    dt = config.dt_s
    track = speed_track(log, c) if n_app else None
    for k, app in enumerate(c.approaches):
        a, b = app.bounds
        bar = app.bar
        # an approach that starts at the first tick covers the log from its start
        t_start = log.start_ns if a == 0 else int(ticks[a])
        t_end = log.end_ns if k == n_app - 1 else int(ticks[b])
        auth = tl["authority"][a:b]
        t_app = ticks[a:b]
        prev = np.concatenate([[1], auth[:-1]])
        revoke = (auth == AUTH_FALLBACK) & (prev != AUTH_FALLBACK)
        revocation_ns = _first(revoke, t_app)
        if "s_hat_m" in tl and bar is not None:
            before = tl.f("s_hat_m")[a:b] < bar.s_m
            trigger_ns = _first(revoke & before, t_app)
        else:
            trigger_ns = revocation_ns
        mo = motion(log, c, t_start, t_end, track)
        tol = round(config.revocation_tolerance_s * NS)
        rec = tl["authority_recorded"][a:b]
        has_control = bool((rec != AUTH_UNKNOWN).any())
        recorded_rev = _recorded_revocation(
            rec, t_app, None if revocation_ns is None else revocation_ns - tol
        )
        span = Span(log, mo, bar, app.signal, t_start, t_end)
        recorded = drive_metrics(span, config)
        cf = (
            counterfactual_metrics(span, revocation_ns, config)
            if revocation_ns is not None
            else None
        )
        outcome: Outcome
        if revocation_ns is None:
            outcome = "none"
        elif not has_control:
            outcome = "required"
        elif recorded_rev is not None and recorded_rev <= revocation_ns + tol:
            outcome = "confirmed"
        elif recorded_rev is not None:
            outcome = "late"
        else:
            outcome = "missed"
        tta = (
            (recorded_rev - revocation_ns) / NS
            if recorded_rev is not None and revocation_ns is not None
            else None
        )
        mask = {name: v[a:b] for name, v in c.available.items()}
        avail = {name: float(np.mean(v)) if len(v) else 0.0 for name, v in mask.items()}
        pos = [mask[name] for name in c.sensors]  # the external position sensors
        blackout = ~np.any(np.stack(pos), axis=0) if pos else np.ones(b - a, dtype=bool)
        tau = tl.f("tau")[a:b]
        out.append(
            ApproachResult(
                index=k,
                stop_bar=bar,
                t_start_ns=t_start,
                t_end_ns=t_end,
                tick_start=a,
                tick_stop=b,
                trigger_ns=trigger_ns,
                revocation_ns=revocation_ns,
                recorded_revocation_ns=recorded_rev,
                outcome=outcome,
                recorded=recorded,
                counterfactual=cf,
                min_tau=float(tau.min()),
                time_below_tau_safe_s=float(np.sum(tau < config.tau_safe) * dt),
                availability=avail,
                blackout_s=float(np.sum(blackout) * dt),
                time_to_alert_s=tta,
                position_source=mo.source,
                signal=app.signal.choice,
            )
        )
    return tuple(out)
