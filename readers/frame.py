"""Decoder output -> the data model's channels in one local frame.

Both MCAP (:mod:`readers.mcap_reader`) and foreign CSV (:mod:`readers.foreign_csv`) pass
what their decoders produced through :func:`finish_channels`:

- header stamps replace log times where the mapping asks for them;
- a truth channel keeps only its valid rows;
- an IMU (``_imu``) gives ``odometry.accel_mps2`` only when the odometry has none and the
  IMU's mounting is verified (gravity on its vertical axis, REP 103: x forward, and its x
  acceleration agreeing with the derivative of the logged speed; :func:`_imu_accel`). An
  unverified IMU is not used (the core then uses the smoothed speed derivative) and
  ``extra["imu"]`` says so, with the numbers;
- WGS84 (lat_deg, lon_deg) becomes local ENU x_m, y_m; the origin is the route's, else
  the mapping's, else the first valid GNSS fix (``LogMeta.geo_origin``);
- with a route centerline, 2-D positions are projected along it: s_m, with the lateral
  offsets summarised in ``extra["route_projection"]`` and off-route samples reported
  (a QualityIssue of kind ``off_route``). Poses (lidar, truth) given as x_m, y_m are taken
  to be in that same local ENU frame.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import numpy.typing as npt

from erl_audit.energy import SMOOTH_WINDOW_S, SPEED_DERIVATIVE, local_linear_fit
from erl_audit.errors import InputError
from erl_audit.model import POSITION_CHANNELS, QualityIssue, Route
from erl_audit.numbers import count_words
from erl_audit.plausibility import plausible_geo
from erl_audit.sorting import unique
from readers import routes
from readers.plugin import Columns

__all__ = ["finish_channels", "resolve_route"]

from readers.mapping import LogMapping

F64 = npt.NDArray[np.float64]


#: Mounting check of an IMU (DESIGN §6): at rest (or over the drive when it never rests),
#: gravity within GRAVITY_TOL of 9.81 m/s² on z and at most LEVEL_TOL on x and y together;
#: and its smoothed x acceleration agreeing with the smoothed derivative of the logged
#: speed: median difference within AGREE_BIAS, RMS difference within AGREE_RMS and, when
#: the speed changes (derivative spread at least GAIN_MIN_SPREAD), the least-squares gain of
#: the IMU on the speed derivative within AGREE_GAIN.
GRAVITY_TOL = 0.5
LEVEL_TOL = 0.3
AGREE_BIAS = 0.2
AGREE_RMS = 0.3
AGREE_GAIN = (0.8, 1.25)
GAIN_MIN_SPREAD = 0.2
_G = 9.80665
#: Speeds at or below this are "at rest" for the gravity check (AuditConfig.rest_speed_mps).
REST_SPEED_MPS = 0.1


def _imu_accel(odo: Columns, imu: Columns, extra: dict[str, object]) -> None:
    """odometry.accel_mps2 from an IMU whose mounting is verified (constants above): its
    x acceleration, smoothed like the speed derivative and interpolated at the odometry
    times. Otherwise the core uses the smoothed speed derivative; ``extra["imu"]`` says
    which, with the numbers."""
    if "accel_mps2" in odo or len(imu.get("t_ns", ())) < 2 or len(odo["t_ns"]) < 2:
        return
    ax, ay, az = (np.asarray(imu[k], dtype=np.float64) for k in ("ax_mps2", "ay_mps2", "az_mps2"))
    t_imu = np.asarray(imu["t_ns"], dtype=np.int64)
    t_odo = np.asarray(odo["t_ns"], dtype=np.int64)
    t0 = int(t_odo[0])
    ti = (t_imu - t0).astype(np.float64) / 1e9
    to = (t_odo - t0).astype(np.float64) / 1e9
    ok = np.isfinite(ax) & np.isfinite(ay) & np.isfinite(az)
    if ok.sum() < 2:
        return
    ti, ax, ay, az = ti[ok], ax[ok], ay[ok], az[ok]
    u = np.asarray(odo["speed_mps"], dtype=np.float64)
    fin = np.isfinite(u)
    if fin.sum() < 2:
        return
    at_rest = np.abs(np.interp(ti, to[fin], u[fin])) <= REST_SPEED_MPS
    sel = at_rest if at_rest.sum() >= 10 else np.ones(len(ti), dtype=bool)
    ax_s = local_linear_fit(ti, ax)[0]
    a_imu = np.interp(to[fin], ti, ax_s)
    a_speed = local_linear_fit(to[fin], u[fin])[1]
    diff = a_imu - a_speed
    bias = float(np.median(diff))
    rms = float(np.sqrt(np.mean(diff**2)))
    # gravity on x is seen at rest; a vehicle that never rests has its x judged by the
    # agreement with the speed derivative alone
    resting = sel is at_rest
    g = (float(np.median(ax[sel])), float(np.median(ay[sel])), float(np.median(az[sel])))
    where = "at rest" if resting else "over the drive"
    tilt = float(np.hypot(g[0], g[1])) if resting else abs(g[1])
    level = abs(g[2] - _G) <= GRAVITY_TOL and tilt <= LEVEL_TOL
    agree = abs(bias) <= AGREE_BIAS and rms <= AGREE_RMS
    facts = (
        f"median acceleration {where} x {g[0]:.2f}, y {g[1]:.2f}, z {g[2]:.2f} m/s²; x against "
        f"the speed derivative: bias {bias:+.2f}, RMS {rms:.2f} m/s²"
    )
    dev = a_speed - float(np.mean(a_speed))
    if float(np.std(a_speed)) >= GAIN_MIN_SPREAD:
        gain = float(np.sum(dev * (a_imu - float(np.mean(a_imu)))) / np.sum(dev * dev))
        agree = agree and AGREE_GAIN[0] <= gain <= AGREE_GAIN[1]
        facts += f", gain {gain:.2f}"
    if not (level and agree):
        why = (
            "gravity is not on its vertical axis (it is not mounted level)"
            if not level
            else "its x acceleration disagrees with the derivative of the logged speed"
        )
        extra["imu"] = (
            f"not used for accel_mps2: {why} ({facts}); energy uses {SPEED_DERIVATIVE} instead"
        )
        return
    odo["accel_mps2"] = np.interp(to, ti, ax_s)
    extra["imu"] = (
        f"accel_mps2 is the IMU's x acceleration, mounting verified ({facts}), smoothed over "
        f"{SMOOTH_WINDOW_S:g} s and interpolated at odometry times"
    )


def _first_fix(cols: Mapping[str, Columns]) -> tuple[float, float, float | None] | None:
    """(lat, lon, alt or None) of the earliest valid, plausible GNSS (else truth) fix."""
    for name in ("gnss", "truth"):
        c = cols.get(name)
        if c is None or "lat_deg" not in c:
            continue
        lat = np.asarray(c["lat_deg"], dtype=np.float64)
        lon = np.asarray(c["lon_deg"], dtype=np.float64)
        ok = plausible_geo(lat, lon)  # a 91° latitude is no origin (DriveLog drops it)
        if "valid" in c:
            ok &= np.asarray(c["valid"], dtype=bool)
        idx = np.flatnonzero(ok)
        if len(idx):
            i = int(np.argmin(np.asarray(c["t_ns"])[idx]))
            j = int(idx[i])
            alt = float(c["alt_m"][j]) if "alt_m" in c and np.isfinite(c["alt_m"][j]) else None
            return (float(lat[j]), float(lon[j]), alt)
    return None


def _origin(
    cols: Mapping[str, Columns],
    route: Route | None,
    mapping: LogMapping | None,
    given: tuple[float, float, float] | None,
) -> tuple[float, float, float] | None:
    if isinstance(route, routes.GeoRoute):
        return route.origin
    if mapping is not None and mapping.origin is not None:
        return mapping.origin
    if given is not None:
        return given
    fix = _first_fix(cols)
    return None if fix is None else (fix[0], fix[1], fix[2] if fix[2] is not None else 0.0)


def resolve_route(
    route: Route | None, columns: Mapping[str, Columns], source: str
) -> tuple[Route | None, dict[str, object]]:
    """The route a reader found (``source`` says where: "--route FILE", "MCAP attachment
    'x'", ...) with its origin's altitude settled: a route that states none takes the first
    valid GNSS fix's. Returns the route and what the manifest says about it."""
    if route is None:
        return None, {}
    extra: dict[str, object] = {"route_source": source}
    if isinstance(route, routes.GeoRoute):
        if not route.alt_given:
            fix = _first_fix(columns)
            if fix is not None and fix[2] is not None:
                route = routes.with_altitude(route, fix[2], source)
                extra["origin_altitude"] = (
                    f"{fix[2]:.2f} m, from the first valid GNSS fix (the route states none)"
                )
            else:
                extra["origin_altitude"] = "0 m (neither the route nor a GNSS fix gives one)"
        else:
            extra["origin_altitude"] = f"{route.origin[2]:.2f} m, as the route states"
    return route, extra


#: The GNSS trace is smoothed over this window (s) and sampled every PATH_STEP_M metres
#: into the centerline of a path built from it; it is extended PATH_EXTEND_M at both ends.
PATH_WINDOW_S = 2.0
PATH_STEP_M = 1.0
PATH_EXTEND_M = 20.0
#: A GNSS trace shorter than this (the vehicle hardly moved) gives no path.
PATH_MIN_M = 10.0


def _needs_gnss_path(cols: Mapping[str, Columns]) -> bool:
    """2-D GNSS, an odometry without a pose and no belief: nothing else places the vehicle."""
    odo, gnss = cols.get("odometry"), cols.get("gnss")
    return (
        odo is not None
        and gnss is not None
        and "belief" not in cols
        and not ("x_m" in odo and "y_m" in odo)
        and "x_m" in gnss
        and "s_m" not in gnss
    )


def gnss_path(gnss: Columns) -> tuple[Route | None, str]:
    """A route centerline built from the GNSS trace (valid fixes, smoothed over
    PATH_WINDOW_S, one vertex per PATH_STEP_M, extended PATH_EXTEND_M at both ends), for a
    log that has GNSS and speed-only odometry and no route; (None, why) when the trace is
    too short. The path follows the GNSS, so it audits the dead-reckoned speed against the
    fixes along it, not lateral errors."""
    t = np.asarray(gnss["t_ns"], dtype=np.int64)
    x = np.asarray(gnss["x_m"], dtype=np.float64)
    y = np.asarray(gnss["y_m"], dtype=np.float64)
    ok = np.isfinite(x) & np.isfinite(y)
    if "valid" in gnss:
        ok &= np.asarray(gnss["valid"], dtype=bool)
    order = np.argsort(t[ok], kind="stable")
    ts = (t[ok][order] - (int(t[ok][order][0]) if ok.any() else 0)).astype(np.float64) / 1e9
    xs, ys = x[ok][order], y[ok][order]
    if len(ts) < 3:
        return None, ""
    sx = local_linear_fit(ts, xs, PATH_WINDOW_S)[0]
    sy = local_linear_fit(ts, ys, PATH_WINDOW_S)[0]
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(sx), np.diff(sy)))])
    if cum[-1] < PATH_MIN_M:
        return None, ""
    idx = unique(
        np.concatenate([np.searchsorted(cum, np.arange(0.0, cum[-1], PATH_STEP_M)), [len(cum) - 1]])
    )
    line = np.stack([sx[idx], sy[idx]], axis=1)
    seg = np.hypot(*np.diff(line, axis=0).T)
    line = line[np.concatenate([[True], seg > 0])]
    if len(line) < 2:
        return None, ""

    def extend(a: F64, b: F64) -> F64:
        d = a - b
        return a + d / float(np.hypot(*d)) * PATH_EXTEND_M

    line = np.vstack([extend(line[0], line[1]), line, extend(line[-1], line[-2])])
    note = (
        f"a path built from the smoothed GNSS trace ({len(ts)} fixes, {cum[-1]:.0f} m, smoothed "
        f"over {PATH_WINDOW_S:g} s): no route was given and the odometry has speed only, so "
        "positions are along that path"
    )
    return Route(centerline_xy_m=tuple((float(a), float(b)) for a, b in line)), note


#: A route off which this share of a channel's samples lie is not this drive's route.
NOT_THIS_ROUTE_SHARE = 0.5


def _off_route_issue(name: str, c: Columns, pr: routes.Projection, off_m: float) -> QualityIssue:
    """Off-route samples of one channel: minor, or major when most of the drive is off it."""
    n_off = int(pr.off_route.sum())
    n = len(pr.s_m)
    t = np.asarray(c["t_ns"], dtype=np.int64)[pr.off_route]
    never = n_off >= NOT_THIS_ROUTE_SHARE * n
    detail = (
        f"{n_off} of {count_words(n, 'sample')} lie off the route (beyond its ends or more than {off_m:g} m "
        "from the centerline)"
    )
    if never:
        fin = np.isfinite(pr.lateral_m)
        med = float(np.median(np.abs(pr.lateral_m[fin]))) if fin.any() else float("nan")
        detail += (
            f": the drive never comes near this route (median {med:.0f} m from its centerline); "
            "is it the route of this log?"
        )
    return QualityIssue(
        name, "off_route", n_off, detail, int(t.min()), int(t.max()), "major" if never else "minor"
    )


def finish_channels(
    columns: Mapping[str, Columns],
    *,
    route: Route | None,
    mapping: LogMapping | None,
    geo_origin: tuple[float, float, float] | None = None,
) -> tuple[
    dict[str, Columns], tuple[float, float, float] | None, dict[str, object], list[QualityIssue]
]:
    """Decoder output -> data-model channels in one local frame (see the module docstring).

    Returns (channels, geo_origin, extra, quality).
    """
    cols: dict[str, Columns] = {k: dict(v) for k, v in columns.items()}
    extra: dict[str, object] = {}
    quality: list[QualityIssue] = []
    # time source
    for name, c in cols.items():
        if mapping is not None and mapping.time_of(name.lstrip("_")) == "header":
            if "stamp_ns" not in c:
                raise InputError(
                    f"The mapping asks for header time on channel {name!r}, but its messages "
                    "carry no header stamp."
                )
            c["t_ns"] = np.asarray(c["stamp_ns"], dtype=np.int64)
    # truth keeps its valid rows only
    truth = cols.get("truth")
    if truth is not None and "valid" in truth:
        ok = np.asarray(truth["valid"], dtype=bool)
        cols["truth"] = {k: v[ok] for k, v in truth.items() if k != "valid"}
    imu = cols.pop("_imu", None)
    if imu is not None and "odometry" in cols:
        _imu_accel(cols["odometry"], imu, extra)
    for k in [k for k in cols if k.startswith("_")]:
        cols.pop(k)
    # WGS84 -> local ENU
    origin = _origin(cols, route, mapping, geo_origin)
    for name in POSITION_CHANNELS:
        pc = cols.get(name)
        if pc is None or "lat_deg" not in pc or "lon_deg" not in pc:
            continue
        c = pc
        if "x_m" in c and "y_m" in c and "s_m" not in c and not isinstance(route, routes.GeoRoute):
            continue
        if origin is None:
            continue
        alt = c.get("alt_m", np.full(len(c["t_ns"]), np.nan))
        e, n, _ = routes.wgs84_to_enu(c["lat_deg"], c["lon_deg"], alt, origin)
        c["x_m"], c["y_m"] = e, n
    # GNSS and speed-only odometry, no route: a path from the smoothed GNSS trace
    if route is None and _needs_gnss_path(cols):
        route, note = gnss_path(cols["gnss"])
        if route is not None:
            extra["route_source"] = note
    # a route with a centerline: 2-D -> 1-D along-track
    if route is not None:
        two_d = [
            n for n in POSITION_CHANNELS if n in cols and "s_m" not in cols[n] and "x_m" in cols[n]
        ]
        if two_d and len(route.centerline_xy_m) < 2:
            raise InputError(
                "The route has no centerline, so the 2-D positions of this log cannot be placed "
                "along it; give a GeoJSON route with a LineString lane centerline."
            )
        if two_d:
            line = np.asarray(route.centerline_xy_m, dtype=np.float64)
            off_m = mapping.off_route_m if mapping is not None else routes.OFF_ROUTE_M
            summary: dict[str, object] = {}
            for name in two_d:
                c = cols[name]
                pr = routes.project(np.stack([c["x_m"], c["y_m"]], axis=1), line, off_m)
                c["s_m"] = pr.s_m
                for k in ("x_m", "y_m"):
                    c.pop(k)
                fin = np.isfinite(pr.lateral_m)
                summary[name] = {
                    "samples": len(pr.s_m),
                    "off_route": int(pr.off_route.sum()),
                    "lateral_rms_m": float(np.sqrt(np.mean(pr.lateral_m[fin] ** 2)))
                    if fin.any()
                    else None,
                    "lateral_max_m": float(np.max(np.abs(pr.lateral_m[fin])))
                    if fin.any()
                    else None,
                }
                n_off = int(pr.off_route.sum())
                if n_off:
                    quality.append(_off_route_issue(name, c, pr, off_m))
            extra["route_projection"] = summary
    return cols, origin, extra, quality
