"""The epistemic integrity monitor, spec v1.1 (DESIGN §3–§4), over whole arrays.

Every function here is pure: it takes arrays or a DriveLog and returns new arrays; none
loops over ticks or samples in Python (loops run over sensors and approaches only).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from erl_audit.config import AuditConfig
from erl_audit.errors import InputError
from erl_audit.model import EXTERNAL_SENSORS, NO_TIME, DriveLog, Plan, StopBar, Table
from erl_audit.numbers import count_words
from erl_audit.signals import SignalView
from erl_audit.sorting import unique

if TYPE_CHECKING:
    from erl_audit.result import MaxAgeRule

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]
BoolA = npt.NDArray[np.bool_]

NS = 1_000_000_000


# --------------------------------------------------------------------------- ticks


def motion_times(log: DriveLog) -> I64:
    """Timestamps of the odometry and belief samples, merged."""
    parts = [log[n].t_ns for n in ("odometry", "belief") if log.has(n)]
    return unique(np.concatenate(parts))


def valid_mask(table: Table) -> BoolA:
    v = table.get("valid")
    return np.ones(len(table), dtype=bool) if v is None else np.asarray(v, dtype=bool)


def first_valid_external_ns(log: DriveLog) -> int | None:
    firsts = []
    for name in EXTERNAL_SENSORS:
        t = log.get(name)
        if t is not None:
            ok = valid_mask(t)
            if ok.any():
                firsts.append(int(t.t_ns[ok][0]))
    return min(firsts) if firsts else None


def make_ticks(log: DriveLog, config: AuditConfig) -> I64:
    """t_k = t_0 + k·dt up to the last odometry/belief sample (DESIGN §3)."""
    mt = motion_times(log)
    first_ext = first_valid_external_ns(log)
    if first_ext is None:
        t0 = int(mt[0])
    else:
        i = int(np.searchsorted(mt, first_ext, side="left"))
        if i >= len(mt):
            raise InputError(
                f"Log {log.meta.log_id!r} has no odometry or belief sample after its first "
                "external position fix, so there is no time to compute trust over."
            )
        t0 = int(mt[i])
    dt_ns = round(config.dt_s * NS)
    n = (int(mt[-1]) - t0) // dt_ns + 1
    check_tick_budget(log, n, len(mt), config)
    return t0 + np.arange(n, dtype=np.int64) * dt_ns


#: The tick grid may hold at most max(MIN_TICK_BUDGET, TICKS_PER_SAMPLE x the odometry and
#: belief samples) ticks: a grid far finer than the motion data holds no information, and
#: its size must follow the log's content, not a stray timestamp (~400 bytes a tick).
MIN_TICK_BUDGET = 200_000
TICKS_PER_SAMPLE = 20


def check_tick_budget(log: DriveLog, n_ticks: int, n_samples: int, config: AuditConfig) -> None:
    """Refuse, in one sentence, a log whose tick grid would exceed its budget."""
    budget = max(MIN_TICK_BUDGET, TICKS_PER_SAMPLE * n_samples)
    if n_ticks > budget:
        span_s = (n_ticks - 1) * config.dt_s
        raise InputError(
            f"Log {log.meta.log_id!r} spans {span_s:.6g} s of odometry/belief time with only "
            f"{count_words(n_samples, 'sample')}: {n_ticks} ticks of {config.dt_s:g} s would exceed the "
            f"limit of {budget} (max({MIN_TICK_BUDGET}, {TICKS_PER_SAMPLE} per sample)); "
            "its timestamps are implausible, or dt_s is too small for it."
        )


def rel_s(t_ns: I64, t_ref: int) -> F64:
    """Seconds since t_ref as float64 (exact for spans up to ~100 days)."""
    return (t_ns - t_ref).astype(np.float64) / NS


# --------------------------------------------------------------------------- belief


@dataclass(frozen=True)
class Belief:
    """The belief as a piecewise-linear function of time, in 1-D (s) or 2-D (x, y)."""

    t_ns: I64
    pos: F64  # shape (n,) for 1-D, (n, 2) for 2-D
    source: str  # "recorded" | "dead_reckoned" | "aligned_odometry"

    @property
    def dims(self) -> int:
        return 1 if self.pos.ndim == 1 else 2

    def at(self, t_ns: I64) -> F64:
        x = rel_s(t_ns, int(self.t_ns[0]))
        xp = rel_s(self.t_ns, int(self.t_ns[0]))
        if self.pos.ndim == 1:
            return np.interp(x, xp, self.pos)
        return np.stack([np.interp(x, xp, self.pos[:, 0]), np.interp(x, xp, self.pos[:, 1])], 1)


def position_of(table: Table) -> F64:
    if "s_m" in table:
        return table.f("s_m")
    return np.stack([table.f("x_m"), table.f("y_m")], 1)


def speed_at(log: DriveLog, belief: Belief, t_ns: I64) -> F64:
    """u at the given times: odometry speed, else the belief's derivative."""
    odo = log.get("odometry")
    if odo is not None:
        t0 = int(odo.t_ns[0])
        return np.interp(rel_s(t_ns, t0), rel_s(odo.t_ns, t0), odo.f("speed_mps"))
    ts = rel_s(belief.t_ns, int(belief.t_ns[0]))
    if len(ts) < 2:
        return np.zeros(len(t_ns))
    if belief.dims == 1:
        v = np.gradient(belief.pos, ts)
    else:
        v = np.hypot(np.gradient(belief.pos[:, 0], ts), np.gradient(belief.pos[:, 1], ts))
    return np.interp(rel_s(t_ns, int(belief.t_ns[0])), ts, v)


def cumulative_distance(log: DriveLog) -> tuple[I64, F64]:
    """∫u dt over the odometry samples (trapezoid), starting at 0."""
    odo = log["odometry"]
    t = odo.t_ns
    u = odo.f("speed_mps")
    dt = np.diff(rel_s(t, int(t[0])))
    d = np.concatenate([[0.0], np.cumsum(0.5 * (u[1:] + u[:-1]) * dt)])
    return t, d


def external_fixes(log: DriveLog) -> tuple[I64, F64]:
    """All valid external position samples (GNSS and LiDAR), time-sorted; LiDAR first on ties."""
    ts: list[I64] = []
    ps: list[F64] = []
    for name in ("lidar", "gnss"):
        t = log.get(name)
        if t is not None:
            ok = valid_mask(t)
            ts.append(t.t_ns[ok])
            ps.append(position_of(t)[ok])
    if not ts:
        return np.zeros(0, dtype=np.int64), np.zeros(0)
    t_all = np.concatenate(ts)
    p_all = np.concatenate(ps)
    order = np.argsort(t_all, kind="stable")
    return t_all[order], p_all[order]


@dataclass(frozen=True)
class DeadReckoning:
    """What a dead-reckoned 1-D belief is built from: ∫u dt at the odometry samples and the
    valid external fixes it anchors on."""

    t_ns: I64
    dist_m: F64
    fix_t_ns: I64
    fix_s_m: F64

    @classmethod
    def of(cls, log: DriveLog) -> DeadReckoning:
        t, d = cumulative_distance(log)
        ft, fp = external_fixes(log)
        return cls(t, d, ft, fp)

    def first(self, anchor_ns: int) -> F64:
        """s anchored on the first valid fix at or after ``anchor_ns``, extrapolated back
        by ∫u dt before that fix (along-track from 0 when there is no fix at all; anchored
        on the first fix when none comes at or after ``anchor_ns``)."""
        d = self.dist_m
        if not len(self.fix_t_ns):
            return d.copy()
        s = np.full(len(d), np.nan)
        self.reanchor(s, anchor_ns)
        ok = np.isfinite(s)
        if not ok.any():
            return d + float(self.fix_s_m[0])
        s[~ok] = s[ok][0] - (d[ok][0] - d[~ok])
        return s

    def reanchor(self, s: F64, anchor_ns: int) -> None:
        """Re-anchor ``s`` in place from the first valid fix at or after ``anchor_ns`` on
        (nothing changes when there is no such fix)."""
        j = int(np.searchsorted(self.fix_t_ns, anchor_ns, side="left"))
        if j >= len(self.fix_t_ns):
            return
        ta = int(self.fix_t_ns[j])
        t0 = int(self.t_ns[0])
        da = float(np.interp(rel_s(np.array([ta]), t0), rel_s(self.t_ns, t0), self.dist_m)[0])
        seg = self.t_ns >= ta
        s[seg] = float(self.fix_s_m[j]) + self.dist_m[seg] - da


def dead_reckon_1d(log: DriveLog, anchors_ns: list[int]) -> Belief:
    """1-D s = s0 + ∫u dt, anchored on the first valid external fix at or after the first
    anchor time and re-anchored the same way at each later one (the approach starts)."""
    dr = DeadReckoning.of(log)
    s = dr.first(anchors_ns[0])
    if len(dr.fix_t_ns):
        for a in anchors_ns[1:]:
            dr.reanchor(s, a)
    return Belief(dr.t_ns, s, "dead_reckoned")


def fit_se2(src: F64, dst: F64) -> tuple[float, F64, float]:
    """Least-squares rotation angle and translation with R·src + t ≈ dst; returns
    (theta_rad, t_xy, rms_m)."""
    cs = src.mean(0)
    cd = dst.mean(0)
    a = src - cs
    b = dst - cd
    h = a.T @ b
    theta = float(np.arctan2(h[0, 1] - h[1, 0], h[0, 0] + h[1, 1]))
    r = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
    tr = cd - r @ cs
    res = dst - (src @ r.T + tr)
    return theta, tr, float(np.sqrt(np.mean(np.sum(res**2, 1))))


def aligned_odometry_2d(
    log: DriveLog, config: AuditConfig
) -> tuple[Belief, dict[str, float | int]]:
    """The odometry pose aligned once to the external sensors by an SE(2) least-squares
    fit over the first stretch in which the vehicle moved align_distance_m; never
    corrected afterwards."""
    odo = log["odometry"]
    if "x_m" not in odo or "y_m" not in odo:
        raise InputError(
            f"Log {log.meta.log_id!r} is 2-D without a belief channel and its odometry has no "
            "pose (x_m, y_m); give a belief, an odometry pose, or a route."
        )
    t = odo.t_ns
    p = np.stack([odo.f("x_m"), odo.f("y_m")], 1)
    ft, fp = external_fixes(log)
    if len(ft) < 3:
        raise InputError(
            f"Log {log.meta.log_id!r} has fewer than 3 valid external fixes, too few to align "
            "the odometry pose to them."
        )
    t0 = int(t[0])
    ft_in = ft[(ft >= t[0]) & (ft <= t[-1])]
    fp_in = fp[(ft >= t[0]) & (ft <= t[-1])]
    if len(ft_in) < 3:
        raise InputError(f"Log {log.meta.log_id!r}: no external fixes overlap the odometry.")
    po = np.stack(
        [
            np.interp(rel_s(ft_in, t0), rel_s(t, t0), p[:, 0]),
            np.interp(rel_s(ft_in, t0), rel_s(t, t0), p[:, 1]),
        ],
        1,
    )
    path = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(po, axis=0).T))])
    moved = np.nonzero(path >= config.align_distance_m)[0]
    end = int(moved[0]) + 1 if len(moved) else len(po)
    end = max(end, 3)
    theta, tr, rms = fit_se2(po[:end], fp_in[:end])
    r = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
    fit = {
        "theta_rad": theta,
        "tx_m": float(tr[0]),
        "ty_m": float(tr[1]),
        "rms_m": rms,
        "fixes_used": end,
        "distance_m": float(path[end - 1]),
        "t_end_ns": int(ft_in[end - 1]),
    }
    return Belief(t, p @ r.T + tr, "aligned_odometry"), fit


# --------------------------------------------------------------------------- approaches


def next_approach(
    s_hat: F64, bars: tuple[StopBar, ...], first_bar: int, from_tick: int, config: AuditConfig
) -> tuple[int, int] | None:
    """The next approach at or after tick ``from_tick``, to a bar at or after ``first_bar``:
    (bar index, start tick), or None when the belief never reaches one (DESIGN §3).

    The approach to bar b starts at the first tick with ŝ ≥ D_b − approach_m (the first tick
    of the search when the belief is already nearer), and not before ŝ has passed bar b−1;
    of several bars reached at the same tick (bars already behind), the last one is the
    approach's bar."""
    found: tuple[int, int] | None = None
    start = from_tick
    for b in range(first_bar, len(bars)):
        reach = bars[b].s_m - config.approach_m
        if b > 0:
            reach = max(reach, bars[b - 1].s_m)
        hit = np.nonzero(s_hat[start:] >= reach)[0]
        if not len(hit) or (found is not None and int(hit[0]) > 0):
            break
        start += int(hit[0])
        found = (b, start)
    return found


def approach_segments(starts: list[int], n: int) -> I64:
    """Approach index per tick from the approaches' first ticks: −1 before the first
    approach (ticks that belong to none), k from the start of approach k to the next."""
    seg = np.full(n, -1, dtype=np.int64)
    for k, a in enumerate(starts):
        seg[a:] = k
    return seg


def segment_bounds(starts: list[int], n: int) -> list[tuple[int, int]]:
    """[first, stop) tick ranges of the approaches that start at ``starts``."""
    return [(a, b) for a, b in zip(starts, [*starts[1:], n], strict=True)] if starts else []


# --------------------------------------------------------------------------- sampling


def latest_index(t_samples: I64, t_ticks: I64) -> I64:
    """Index of the latest sample at or before each tick (−1: none yet)."""
    return np.searchsorted(t_samples, t_ticks, side="right").astype(np.int64) - 1


def auto_max_age_ns(t_samples: I64) -> int:
    """max(0.5 s, 1.5 × the median sample period)."""
    if len(t_samples) < 2:
        return NS // 2
    med = float(np.median(np.diff(t_samples)))
    return max(NS // 2, round(1.5 * med))


def effective_max_age(configured_s: float, t_samples: I64) -> tuple[int, MaxAgeRule]:
    """The availability window a stream is judged with (DESIGN §3.2): the configured value,
    or for "auto" (0) the rate-based default of :func:`auto_max_age_ns` resolved on the
    stream's own timestamps — the one place the monitor and every report get it from."""
    if configured_s > 0:
        return round(configured_s * NS), "configured"
    return auto_max_age_ns(t_samples), "auto"


@dataclass(frozen=True)
class SensorTrack:
    """One external sensor's innovations at its own samples and at the ticks."""

    name: str
    delta_samples: F64
    t_samples: I64
    delta_ticks: F64  # NaN where unavailable
    max_age_ns: int
    max_age_rule: MaxAgeRule = "auto"


def innovations(
    name: str, table: Table, belief: Belief, ticks: I64, max_age_s: float
) -> SensorTrack:
    ok = valid_mask(table)
    t_all = table.t_ns
    t = t_all[ok]
    p = position_of(table)[ok]
    b = belief.at(t)
    delta = np.abs(b - p) if p.ndim == 1 else np.hypot(*(b - p).T)
    max_age, rule = effective_max_age(max_age_s, t_all)
    idx = latest_index(t, ticks)
    safe = np.clip(idx, 0, None)
    avail = (idx >= 0) & (ticks - t[safe] < max_age) if len(t) else np.zeros(len(ticks), bool)
    d_ticks = np.where(avail, delta[safe] if len(t) else 0.0, np.nan)
    return SensorTrack(name, delta, t, d_ticks, max_age, rule)


def positional_residual(deltas: F64, config: AuditConfig) -> F64:
    """r_pos per tick from a (ticks × sensors) matrix of innovations, NaN = unavailable."""
    n_av = np.sum(np.isfinite(deltas), axis=1)
    filled = np.where(np.isfinite(deltas), deltas, 0.0)
    mean = np.divide(filled.sum(1), n_av, out=np.zeros(len(n_av)), where=n_av > 0)
    var = np.divide(
        (np.where(np.isfinite(deltas), (filled - mean[:, None]) ** 2, 0.0)).sum(1),
        n_av,
        out=np.zeros(len(n_av)),
        where=n_av > 0,
    )
    return np.where(n_av > 0, mean + config.gamma * np.sqrt(var), config.kappa * config.sigma_r_m)


def _linear_recurrence(x: F64, a: float, y_before: float) -> F64:
    """y_k = a·y_{k−1} + x_k with y_{−1} = ``y_before``, for 0 ≤ a ≤ 1, by blocks.

    Each block of ``_EMA_BLOCK`` samples is solved from a zero start by the lower-triangular
    matrix of powers a^(k−j) (no division, no growing factor: exact to rounding for any
    length); the block ends then follow the same recurrence with factor a^B, solved
    recursively, and each block adds its start's decay a^(k+1)·y_end of the block before.
    Sums are plain numpy reductions (no BLAS), so the result is the same on every run.
    """
    n = len(x)
    b = _EMA_BLOCK
    k = np.arange(b)
    powers = a ** k.astype(np.float64)  # a^0 .. a^(B-1)
    if n <= b:
        tri = np.where(k[:, None] >= k[None, :], powers[np.abs(k[:, None] - k[None, :])], 0.0)
        return np.asarray((tri[:n, :n] * x[None, :]).sum(axis=1) + a * powers[:n] * y_before)
    nb = -(-n // b)
    blocks = np.zeros(nb * b)
    blocks[:n] = x
    xb = blocks.reshape(nb, b)
    tri = np.where(k[:, None] >= k[None, :], powers[np.abs(k[:, None] - k[None, :])], 0.0)
    z = np.empty((nb, b))
    for i in range(0, nb, _EMA_ROWS):  # bounded memory: _EMA_ROWS × B × B products at a time
        z[i : i + _EMA_ROWS] = (xb[i : i + _EMA_ROWS, None, :] * tri[None, :, :]).sum(axis=2)
    ends = _linear_recurrence(z[:, -1], a * powers[-1], y_before)  # a^B
    starts = np.concatenate([[y_before], ends[:-1]])
    y = z + starts[:, None] * (a * powers)[None, :]
    return np.asarray(y.reshape(-1)[:n])


_EMA_BLOCK = 32
_EMA_ROWS = 1024


def _settle(y: F64, x: F64, a: float, y_before: float) -> F64:
    """Make ``y`` the exact sequential y_k = fl(fl(a·y_{k−1}) + x_k), starting near it.

    The sequence is the unique fixed point of that map (y_0 is fixed by y_{−1}, y_1 by y_0,
    ...), so repeating the map until nothing changes reproduces the Python loop bit for bit.
    Only the samples after a change are recomputed, and the first unsettled sample settles
    on every pass, so this ends; from the blocked scan's 1-ulp start it takes a few passes
    over a shrinking set of samples.
    """
    idx = np.arange(len(y))
    while len(idx):
        prev = np.where(idx > 0, y[np.maximum(idx - 1, 0)], y_before)
        new = a * prev + x[idx]
        moved = (new != y[idx]) & ~(np.isnan(new) & np.isnan(y[idx]))
        changed = idx[moved]
        y[changed] = new[moved]
        idx = changed[changed + 1 < len(y)] + 1
    return y


def ema(r: F64, alpha: float) -> F64:
    """r̄_0 = r_0, r̄_k = (1−α)·r̄_{k−1} + α·r_k, exactly as the sequential loop (no Python
    loop per tick): a blocked scan, then settled to the loop's own rounding."""
    r = np.asarray(r, dtype=np.float64)
    if not len(r):
        return r.copy()
    # r̄_{−1} := r_0 makes r̄_0 = (1−α)·r_0 + α·r_0 = r_0
    x = alpha * r
    c = 1.0 - alpha
    return _settle(_linear_recurrence(x, c, float(r[0])), x, c, float(r[0]))


# --------------------------------------------------------------------------- SPaT


@dataclass(frozen=True)
class SpatState:
    """The approach's signal group per tick (from its latest SPaT message)."""

    phase: npt.NDArray[np.str_]
    timing: F64  # timing mismatch indicator
    stale: F64
    green_at_eta: BoolA
    premise_start_ns: int | None
    premise_end_ns: int | None


def _known(a: I64) -> BoolA:
    return np.asarray(a != NO_TIME, dtype=bool)


def green_windows(rows: Table) -> tuple[F64, F64, I64]:
    """Per SPaT message of one group: the green window it announces (start, end; ±inf when
    open or unknown, in ns as float relative to the first message) and the green cycle it
    refers to (green: this green; yellow: the green that just ended; red: the next).
    Computed once per group's rows (read-only arrays), however many approaches read it."""
    return rows.derived("green_windows", _green_windows)


def _read_only(*arrays: npt.NDArray[Any]) -> None:
    for a in arrays:
        a.setflags(write=False)


def _green_windows(rows: Table) -> tuple[F64, F64, I64]:
    t = rows.t_ns
    n = len(t)
    ref = int(t[0])
    tf = (t - ref).astype(np.float64)
    phase = rows["phase"]
    green = phase == "green"
    yellow = phase == "yellow"
    red = phase == "red"

    def end_col(name: str) -> F64:
        col = rows.get(name)
        if col is None:
            return np.full(n, np.nan)
        c = np.asarray(col, dtype=np.int64)
        return np.where(_known(c), (c - ref).astype(np.float64), np.nan)

    likely, lo, hi = end_col("likely_end_ns"), end_col("min_end_ns"), end_col("max_end_ns")
    idx = np.arange(n)
    g_start_flag = green & ~np.concatenate([[False], green[:-1]])
    run_start = np.maximum.accumulate(np.where(g_start_flag, idx, -1))
    cycles = np.cumsum(g_start_flag)
    y_start_flag = yellow & ~np.concatenate([[False], yellow[:-1]])
    y_run = np.maximum.accumulate(np.where(y_start_flag, idx, -1))
    # red: the next green starts no earlier than now: [max(now, likely | min | now), open]
    red_end = np.where(np.isfinite(likely), likely, np.where(np.isfinite(lo), lo, tf))
    red_start = np.maximum(tf, red_end)
    # a green is dated like the premise (§4): from the end the preceding red announced (the
    # latest red message since the last green or yellow, with a known end), else from its
    # first message; never later than that first message (a green that came early began
    # when it was first reported)
    last_red = np.maximum.accumulate(np.where(red, idx, -1))
    last_gy = np.maximum.accumulate(np.where(green | yellow, idx, -1))
    prev_red = np.concatenate([[-1], last_red[:-1]])
    prev_gy = np.concatenate([[-1], last_gy[:-1]])
    j = np.clip(prev_red, 0, None)
    announced = (prev_red > prev_gy) & (np.isfinite(likely) | np.isfinite(lo))[j]
    dated = np.where(announced, np.minimum(red_start[j], tf), tf)
    # the start of the last green run, as seen from a green or a yellow
    green_began = np.where(run_start >= 0, dated[np.clip(run_start, 0, None)], -np.inf)
    g_s = np.full(n, np.nan)
    g_e = np.full(n, np.nan)
    # green: [start of this green, likely | max | open]
    g_s[green] = green_began[green]
    ge_green = np.where(np.isfinite(likely), likely, np.where(np.isfinite(hi), hi, np.inf))
    g_e[green] = ge_green[green]
    g_s[red] = red_start[red]
    g_e[red] = np.inf
    # yellow: the green that began at its run start ended when the yellow began
    g_s[yellow] = green_began[yellow]
    g_e[yellow] = tf[np.clip(y_run, 0, None)][yellow]
    cycle = np.where(red, cycles + 1, cycles)
    cycle = np.where(green | yellow | red, cycle, -1)
    out = g_s + ref, g_e + ref, cycle.astype(np.int64)
    _read_only(*out)
    return out


def spat_state(
    view: SignalView,
    ticks: I64,
    s_hat: F64 | None,
    u: F64,
    bar: StopBar | None,
    plan: Plan | None,
    approach_start_ns: int,
    log_start_ns: int,
    config: AuditConfig,
) -> SpatState:
    n = len(ticks)
    none_phase = np.full(n, "unknown", dtype="<U7")
    if not len(view.stream_t_ns):
        return SpatState(none_phase, np.zeros(n), np.zeros(n), np.zeros(n, bool), None, None)
    if view.group is None:
        # several signal groups and none named for this approach: the stream's timing cannot
        # be attributed, so only its staleness counts and the stop bar is never "green"
        return SpatState(
            none_phase,
            np.zeros(n),
            staleness(view.stream_t_ns, ticks, config),
            np.zeros(n, bool),
            None,
            None,
        )
    rows = view.rows
    if rows is None or not len(rows):
        return SpatState(none_phase, np.zeros(n), np.zeros(n), np.zeros(n, bool), None, None)
    t = rows.t_ns
    idx = latest_index(t, ticks)
    have = idx >= 0
    safe = np.clip(idx, 0, None)
    stale = staleness(t, ticks, config)
    fresh = view.fresh_at(ticks)
    phase = view.phase_at(ticks)
    timing = np.zeros(n)
    p_start: int | None = None
    p_end: int | None = None
    g_s, g_e, cycle = green_windows(rows)
    # the premise: a recorded plan, else the window first announced inside the approach
    first = np.nonzero((t >= approach_start_ns) & (cycle >= 0))[0]
    if len(first):
        j0 = int(first[0])
        c0 = int(cycle[j0])
        if plan is not None and plan.green_start_ns is not None:
            g0s = float(plan.green_start_ns)
            g0e = float(plan.green_end_ns) if plan.green_end_ns is not None else np.inf
        else:
            g0s, g0e = float(g_s[j0]), float(g_e[j0])
        p_start = round(g0s)
        p_end = None if not np.isfinite(g0e) else round(g0e)
        with np.errstate(invalid="ignore"):
            late = np.where(np.isfinite(g_s), g_s - g0s, 0.0)
            early = np.where(np.isfinite(g_e) & np.isfinite(g0e), g0e - g_e, 0.0)
        m = np.clip(np.maximum(np.maximum(late, early), 0.0) / (config.t_s_s * NS), 0.0, 1.0)
        m = np.where(cycle == c0, m, 0.0)
        # after the premise cycle, the mismatch stays where it was when that green ended
        in_c0 = np.nonzero(cycle == c0)[0]
        if len(in_c0):
            m = np.where(cycle > c0, m[in_c0[-1]], m)
        m = np.where(np.arange(len(m)) >= j0, m, 0.0)
        timing = np.where(have, m[safe], 0.0)
    # prediction of the phase at the ETA
    green_at_eta = np.zeros(n, dtype=bool)
    if s_hat is not None and bar is not None:
        eta = ticks + np.round((bar.s_m - s_hat) / np.maximum(u, config.eta_min_speed_mps) * NS)

        g_end, r_end = rows.derived("phase_ends", _phase_ends)
        ph = rows["phase"][safe]
        # a stale SPaT says nothing about the phase at the ETA
        green_at_eta = fresh & (
            ((ph == "green") & (eta < g_end[safe])) | ((ph == "red") & (eta >= r_end[safe]))
        )
    return SpatState(phase, timing, stale, green_at_eta, p_start, p_end)


def _phase_ends(rows: Table) -> tuple[F64, F64]:
    """Per SPaT message: the conservative end of its green (no later than its max_end) and
    of its red (which may last to its max_end), in ns as float; once per group's rows."""

    def col(name: str) -> I64:
        c = rows.get(name)
        return (
            np.full(len(rows), NO_TIME, dtype=np.int64)
            if c is None
            else np.asarray(c, dtype=np.int64)
        )

    likely, lo, hi = col("likely_end_ns"), col("min_end_ns"), col("max_end_ns")
    big = float(np.iinfo(np.int64).max)
    g_end = np.where(
        _known(likely), likely, np.where(_known(lo), lo, np.where(_known(hi), hi, big))
    ).astype(np.float64)
    r_end = np.where(_known(likely), likely, np.where(_known(hi), hi, big)).astype(np.float64)
    _read_only(g_end, r_end)
    return g_end, r_end


def staleness(t_msgs: I64, ticks: I64, config: AuditConfig) -> F64:
    """clip((age − 2 s)/8 s, 0, 1) of the latest message; 0 before the first one (a vehicle
    entering V2I range has no SPaT yet, which is not stale SPaT)."""
    idx = latest_index(t_msgs, ticks)
    age = np.where(idx >= 0, (ticks - t_msgs[np.clip(idx, 0, None)]) / NS, 0.0)
    return np.clip((age - config.stale_after_s) / config.stale_span_s, 0.0, 1.0)


def contradiction(
    perception: Table | None,
    spat_phase: npt.NDArray[np.str_],
    ticks: I64,
    group: int | None = None,
) -> F64:
    """1 while a perceived signal phase (of the approach's group, when perception names
    groups) contradicts SPaT (green vs red/yellow)."""
    if perception is None:
        return np.zeros(len(ticks))
    if group is not None and "signal_group" in perception:
        perception = perception.take(perception["signal_group"] == group)
        if not len(perception):
            return np.zeros(len(ticks))
    t = perception.t_ns
    idx = latest_index(t, ticks)
    safe = np.clip(idx, 0, None)
    fresh = (idx >= 0) & (ticks - t[safe] < auto_max_age_ns(t))
    seen = np.where(fresh, perception["phase"][safe], "unknown")
    stop = np.isin(spat_phase, ("red", "yellow"))
    seen_stop = np.isin(seen, ("red", "yellow"))
    clash = ((spat_phase == "green") & seen_stop) | (stop & (seen == "green"))
    return np.asarray(clash, dtype=np.float64)


# --------------------------------------------------------------------------- interaction


@dataclass(frozen=True)
class LeadState:
    available: BoolA
    gap_m: F64
    speed_mps: F64
    accel_mps2: F64
    #: the effective availability window (None: no lead channel)
    max_age_ns: int | None = None
    max_age_rule: MaxAgeRule = "auto"


def lead_state(lead: Table | None, ticks: I64, config: AuditConfig) -> LeadState:
    n = len(ticks)
    if lead is None:
        z = np.full(n, np.nan)
        return LeadState(np.zeros(n, bool), z, z, z)
    t = lead.t_ns
    idx = latest_index(t, ticks)
    safe = np.clip(idx, 0, None)
    max_age, rule = effective_max_age(config.max_age_lead_s, t)
    avail = (idx >= 0) & (ticks - t[safe] < max_age)
    acc = lead.get("lead_accel_mps2")
    if acc is None or not np.isfinite(np.asarray(acc, dtype=np.float64)).any():
        ts = rel_s(t, int(t[0]))
        acc_v = np.gradient(lead.f("lead_speed_mps"), ts) if len(t) > 1 else np.zeros(len(t))
    else:
        acc_v = np.nan_to_num(np.asarray(acc, dtype=np.float64))
    nan = np.nan
    return LeadState(
        avail,
        np.where(avail, lead.f("gap_m")[safe], nan),
        np.where(avail, lead.f("lead_speed_mps")[safe], nan),
        np.where(avail, acc_v[safe], nan),
        max_age,
        rule,
    )


def lead_stop_distance(ls: LeadState, config: AuditConfig) -> F64:
    """gap + v_L²/(2|a_L|) − g_min: room to stop behind a braking lead (NaN: not braking)."""
    braking = ls.available & (ls.accel_mps2 < config.lead_brake_mps2)
    with np.errstate(divide="ignore", invalid="ignore"):
        room = ls.gap_m + ls.speed_mps**2 / (2 * np.abs(ls.accel_mps2)) - config.g_min_m
    return np.where(braking, room, np.nan)


def lead_indicator(ls: LeadState, u: F64, config: AuditConfig) -> F64:
    """ρ_lead = clip(a_req / a_dec, 0, 1) (DESIGN §4)."""
    room_brake = lead_stop_distance(ls, config)
    braking = np.isfinite(room_brake)
    slower = ls.available & ~braking & (ls.speed_mps < u)
    room_slow = ls.gap_m - config.g_min_m
    with np.errstate(divide="ignore", invalid="ignore"):
        a_brake = np.where(room_brake > 0, u**2 / (2 * room_brake), np.inf)
        a_slow = np.where(room_slow > 0, (u - ls.speed_mps) ** 2 / (2 * room_slow), np.inf)
    a_req = np.where(braking, a_brake, np.where(slower, a_slow, 0.0))
    return np.clip(np.nan_to_num(a_req / config.a_dec_mps2, nan=0.0, posinf=1.0), 0.0, 1.0)


def hold_bool(table: Table | None, column: str, ticks: I64) -> F64:
    """A boolean state held from its latest sample (0 before the first)."""
    if table is None:
        return np.zeros(len(ticks))
    idx = latest_index(table.t_ns, ticks)
    vals = np.asarray(table[column], dtype=bool)
    return np.where(idx >= 0, vals[np.clip(idx, 0, None)], False).astype(np.float64)


def d_stop(u: F64, config: AuditConfig) -> F64:
    """Stopping distance with latency: u·t_r + u²/(2·a_dec)."""
    return u * config.t_r_s + u**2 / (2 * config.a_dec_mps2)
