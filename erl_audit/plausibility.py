"""Plausibility checks on one channel's own data (DESIGN §5 ``data_quality``).

:class:`erl_audit.model.DriveLog` runs :func:`check_channel` on every channel it validates,
so every reader gets the same checks. An implausible sample is excluded from the
computation (its row dropped, or an optional value set to "not given") and counted in a
:class:`~erl_audit.model.QualityIssue`; nothing is silently used or silently lost.

Checks: a speed above :data:`MAX_SPEED_MPS`; an acceleration beyond :data:`MAX_ACCEL_MPS2`
(given, or of the logged speed: its smoothed derivative, reported without exclusion);
a latitude/longitude out of range, or a fix more than :data:`FAR_FIX_M` from the rest of
the channel; SPaT end times more than :data:`MAX_END_OFFSET_S` from their message (with
the unit the numbers probably are in); every timestamp of a channel identical; gaps of
odometry and belief against their own rate; and, for the log, a boot clock (timestamps
before :data:`WALL_CLOCK_MIN_NS`, so times are shown as seconds from the log start).

Severity follows how much of the channel an issue affects: :data:`MAJOR_SHARE` or more of
its rows (or of its time span, for gaps) is major, less is minor.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from erl_audit.numbers import count_words, fmt_num
from erl_audit.smoothing import SMOOTH_WINDOW_S, local_linear_fit

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]
BoolA = npt.NDArray[np.bool_]

NS = 1_000_000_000
MAX_SPEED_MPS = 70.0
MAX_ACCEL_MPS2 = 15.0
#: A fix this far from the channel's median position is not a position of this drive.
FAR_FIX_M = 1_000_000.0
MAX_END_OFFSET_S = 3600.0
#: 2000-01-01T00:00:00Z: earlier timestamps are a boot (monotonic) clock, not wall time.
WALL_CLOCK_MIN_NS = 946_684_800 * NS
#: A gap is this many times the channel's median sample interval, and at least GAP_MIN_S.
GAP_FACTOR = 10.0
GAP_MIN_S = 1.0
GAP_CHANNELS: tuple[str, ...] = ("odometry", "belief")
MAJOR_SHARE = 0.05
#: Sentinel of an unknown time (erl_audit.model.NO_TIME).
_NO_TIME = int(np.iinfo(np.int64).min)
_EARTH_R_M = 6_371_000.0


def severity_of(share: float) -> str:
    """Major when an issue affects MAJOR_SHARE or more of a channel, else minor."""
    return "major" if share >= MAJOR_SHARE else "minor"


def plausible_geo(lat: F64, lon: F64) -> BoolA:
    """Finite latitude in [-90, 90] and longitude in [-180, 180], and not (0, 0)."""
    lat = np.asarray(lat, dtype=np.float64)
    lon = np.asarray(lon, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(lat) & np.isfinite(lon) & (np.abs(lat) <= 90.0) & (np.abs(lon) <= 180.0)
    return np.asarray(ok & ~((lat == 0.0) & (lon == 0.0)), dtype=bool)


def _far_geo(lat: F64, lon: F64, ok: BoolA) -> BoolA:
    """Fixes (among ``ok``) more than FAR_FIX_M from the median fix (equirectangular)."""
    far = np.zeros(len(lat), dtype=bool)
    if not ok.any():
        return far
    lat0 = float(np.median(lat[ok]))
    lon0 = float(np.median(lon[ok]))
    dlon = (lon[ok] - lon0 + 180.0) % 360.0 - 180.0
    dx = np.radians(dlon) * np.cos(np.radians(lat0)) * _EARTH_R_M
    dy = np.radians(lat[ok] - lat0) * _EARTH_R_M
    far[ok] = np.hypot(dx, dy) > FAR_FIX_M
    return far


def _far_local(out: dict[str, np.ndarray]) -> BoolA | None:
    """Positions more than FAR_FIX_M from the channel's median position (local frame)."""
    if "s_m" in out:
        s = np.asarray(out["s_m"], dtype=np.float64)
        fin = np.isfinite(s)
        if not fin.any():
            return None
        d = np.abs(s - float(np.median(s[fin])))
    elif "x_m" in out and "y_m" in out:
        x = np.asarray(out["x_m"], dtype=np.float64)
        y = np.asarray(out["y_m"], dtype=np.float64)
        fin = np.isfinite(x) & np.isfinite(y)
        if not fin.any():
            return None
        d = np.hypot(x - float(np.median(x[fin])), y - float(np.median(y[fin])))
    else:
        return None
    with np.errstate(invalid="ignore"):
        return np.asarray(fin & (d > FAR_FIX_M))


#: ``add(kind, count, detail, t_start_ns, t_end_ns, severity)`` records one issue.
AddIssue = Callable[[str, int, str, int | None, int | None, str], None]


def _span(t: I64, flag: BoolA) -> tuple[int | None, int | None]:
    if not flag.any():
        return None, None
    sel = t[flag]
    return int(sel.min()), int(sel.max())


def _unit_hint(end: I64, t: I64) -> str:
    """Which unit the end times were probably written in (seconds, ms, µs), if any fits."""
    for factor, unit, key in (
        (1e9, "seconds", "s"),
        (1e6, "milliseconds", "ms"),
        (1e3, "µs", "us"),
    ):
        off = np.abs(end.astype(np.float64) * factor - t.astype(np.float64))
        if float(np.median(off)) <= MAX_END_OFFSET_S * NS:
            return f'; they look like {unit} (set units = "{key}" for them in the mapping)'
    return ""


def check_channel(
    name: str, out: dict[str, np.ndarray], add: AddIssue, *, position: bool
) -> dict[str, np.ndarray]:
    """Plausibility of one validated channel's columns ``out`` (finite, coerced, unsorted
    allowed); returns the columns with implausible samples excluded, each exclusion passed
    to ``add(kind, count, detail, t_start_ns, t_end_ns, severity)``."""
    t = np.asarray(out["t_ns"], dtype=np.int64)
    n = len(t)
    if n == 0:
        return out
    drop = np.zeros(n, dtype=bool)
    # magnitudes: a required column drops the row, an optional one becomes "not given"
    bounds = (
        ("speed_mps", f"above {MAX_SPEED_MPS:g} m/s", MAX_SPEED_MPS, "m/s", name == "odometry"),
        ("lead_speed_mps", f"above {MAX_SPEED_MPS:g} m/s", MAX_SPEED_MPS, "m/s", True),
        ("accel_mps2", f"beyond ±{MAX_ACCEL_MPS2:g} m/s²", MAX_ACCEL_MPS2, "m/s²", False),
        ("lead_accel_mps2", f"beyond ±{MAX_ACCEL_MPS2:g} m/s²", MAX_ACCEL_MPS2, "m/s²", False),
    )
    for col, beyond, limit, unit, required in bounds:
        if col not in out:
            continue
        v = np.asarray(out[col], dtype=np.float64)
        with np.errstate(invalid="ignore"):
            bad = np.abs(v) > limit
        if bad.any():
            k = int(bad.sum())
            worst = float(np.nanmax(np.abs(v[bad])))
            a, b = _span(t, bad)
            what = "rows dropped" if required else "values ignored"
            add(
                "implausible",
                k,
                f"{count_words(k, col + ' sample')} {beyond} (up to {fmt_num(worst, 1, [limit])} {unit}): "
                f"{what}",
                a,
                b,
                severity_of(k / n),
            )
            if required:
                drop |= bad
            else:
                out[col] = np.where(bad, np.nan, v)
    # positions: out-of-range WGS84, or a fix thousands of km from the rest
    if "lat_deg" in out and "lon_deg" in out:
        lat = np.asarray(out["lat_deg"], dtype=np.float64)
        lon = np.asarray(out["lon_deg"], dtype=np.float64)
        given = np.isfinite(lat) | np.isfinite(lon)
        ok = plausible_geo(lat, lon)
        bad = given & ~ok
        if bad.any():
            k = int(bad.sum())
            a, b = _span(t, bad)
            add(
                "implausible",
                k,
                f"{k} fix(es) with latitude/longitude out of range (or at 0°, 0°): rows dropped",
                a,
                b,
                severity_of(k / n),
            )
            drop |= bad
        far: BoolA | None = _far_geo(lat, lon, ok)
    else:
        far = _far_local(out) if position else None
    if far is not None and far.any():
        k = int(far.sum())
        a, b = _span(t, far)
        add(
            "implausible",
            k,
            f"{count_words(k, 'fix', 'fixes')} more than {FAR_FIX_M / 1e3:g} km from the rest of the channel: rows "
            "dropped",
            a,
            b,
            severity_of(k / n),
        )
        drop |= far
    # SPaT end times more than an hour from their message
    for col in ("min_end_ns", "max_end_ns", "likely_end_ns"):
        if col not in out:
            continue
        end = np.asarray(out[col], dtype=np.int64)
        known = end != _NO_TIME
        off = np.abs(end.astype(np.float64) - t.astype(np.float64))
        bad = known & (off > MAX_END_OFFSET_S * NS)
        if bad.any():
            k = int(bad.sum())
            a, b = _span(t, bad)
            add(
                "implausible",
                k,
                f"{count_words(k, col + ' value')} more than {MAX_END_OFFSET_S / 3600:g} h from their message, "
                f"read as unknown{_unit_hint(end[bad], t[bad])}",
                a,
                b,
                severity_of(k / n),
            )
            out[col] = np.where(bad, _NO_TIME, end)
    if drop.any():
        out = {k: v[~drop] for k, v in out.items()}
    return out


def _speed_jumps(t: I64, u: F64, add: AddIssue) -> None:
    """A logged speed changing faster than MAX_ACCEL_MPS2 (its smoothed derivative): no
    vehicle moves so; reported (which sample is wrong cannot be told), and the energy's
    smoothed derivative does not clip it away silently."""
    sel = np.isfinite(u)
    if sel.sum() < 3:
        return
    ts = (t[sel] - int(t[sel][0])).astype(np.float64) / NS
    slope = local_linear_fit(ts, u[sel])[1]
    bad = np.abs(slope) > MAX_ACCEL_MPS2
    if not bad.any():
        return
    k = int(bad.sum())
    a, b = _span(t[sel], bad)
    add(
        "implausible",
        k,
        f"{count_words(k, 'sample')} where the speed changes faster than ±{MAX_ACCEL_MPS2:g} m/s² "
        f"(up to {fmt_num(float(np.max(np.abs(slope))), 1, [MAX_ACCEL_MPS2])} m/s², smoothed over {SMOOTH_WINDOW_S:g} s): not a "
        "vehicle's motion (a stop or a start missing from the record?)",
        a,
        b,
        severity_of(k / len(ts)),
    )


def check_times(
    name: str,
    t: I64,
    add: AddIssue,
    *,
    spat_unique_groups: int = 1,
    speed: F64 | None = None,
) -> None:
    """Checks of one channel sorted by time: every timestamp identical; gaps of odometry and
    belief longer than GAP_FACTOR times their own median interval (and GAP_MIN_S); a
    ``speed`` changing faster than MAX_ACCEL_MPS2."""
    n = len(t)
    if n < 2:
        return
    if speed is not None and int(t[0]) != int(t[-1]):
        _speed_jumps(t, speed, add)
    if int(t[0]) == int(t[-1]) and n > spat_unique_groups:
        add(
            "constant_time",
            n,
            f"all {n} rows carry the same timestamp (t_ns {int(t[0])}): the channel has no time "
            "axis, one row kept",
            int(t[0]),
            int(t[0]),
            "major",
        )
        return
    if name not in GAP_CHANNELS:
        return
    dt = np.diff(t)
    pos = dt[dt > 0]
    if not len(pos):
        return
    limit = max(GAP_FACTOR * float(np.median(pos)), GAP_MIN_S * NS)
    big = np.nonzero(dt > limit)[0]
    if not len(big):
        return
    span = int(t[-1] - t[0])
    total = int(dt[big].sum())
    longest = int(dt[big].max())
    add(
        "gap",
        len(big),
        f"{count_words(len(big), 'gap')} longer than {fmt_num(limit / NS, 2)} s ({GAP_FACTOR:g}× its "
        f"median interval), the longest {fmt_num(longest / NS, 1, [limit / NS])} s, "
        f"{fmt_num(total / NS, 1)} s in all",
        int(t[big[0]]),
        int(t[big[-1] + 1]),
        severity_of(total / span if span > 0 else 1.0),
    )


def boot_clock(start_ns: int) -> bool:
    """Whether a log's time is a boot (monotonic) clock rather than wall time."""
    return start_ns < WALL_CLOCK_MIN_NS
