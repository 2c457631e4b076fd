"""Decoder output -> the data model's channels in one local frame.

Both MCAP (:mod:`readers.mcap_reader`) and foreign CSV (:mod:`readers.foreign_csv`) pass
what their decoders produced through :func:`finish_channels`:

- header stamps replace log times where the mapping asks for them;
- a truth channel keeps only its valid rows;
- an IMU (``_imu``) gives ``odometry.accel_mps2`` only when the odometry has none and the
  IMU is mounted level (gravity on +z within 1 m/s², REP 103: x forward): its x
  acceleration, interpolated at the odometry times. A rotated IMU is not used (the core
  then differentiates the speed) and ``extra["imu"]`` says so;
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

from erl_audit.errors import InputError
from erl_audit.model import POSITION_CHANNELS, QualityIssue, Route
from readers import routes
from readers.plugin import Columns

__all__ = ["finish_channels"]

from readers.mapping import LogMapping

F64 = npt.NDArray[np.float64]


def _imu_accel(odo: Columns, imu: Columns, extra: dict[str, object]) -> None:
    """odometry.accel_mps2 from a level IMU (see the module docstring)."""
    if "accel_mps2" in odo or len(imu.get("t_ns", ())) < 2 or len(odo["t_ns"]) < 2:
        return
    ax, ay, az = (np.asarray(imu[k], dtype=np.float64) for k in ("ax_mps2", "ay_mps2", "az_mps2"))
    g = (float(np.nanmedian(ax)), float(np.nanmedian(ay)), float(np.nanmedian(az)))
    level = abs(g[2] - 9.80665) < 1.0 and abs(g[0]) < 1.0 and abs(g[1]) < 1.0
    if not level:
        extra["imu"] = (
            "not used for accel_mps2: the IMU is not mounted level (median acceleration "
            f"x {g[0]:.2f}, y {g[1]:.2f}, z {g[2]:.2f} m/s²; gravity should be on +z); the audit "
            "differentiates the odometry speed instead"
        )
        return
    t_imu = np.asarray(imu["t_ns"], dtype=np.int64)
    t_odo = np.asarray(odo["t_ns"], dtype=np.int64)
    t0 = int(t_odo[0])
    ok = np.isfinite(ax)
    odo["accel_mps2"] = np.interp(
        (t_odo - t0).astype(np.float64), (t_imu[ok] - t0).astype(np.float64), ax[ok]
    )
    extra["imu"] = "accel_mps2 is the level IMU's x acceleration, interpolated at odometry times"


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
    for name in ("gnss", "truth"):
        c = cols.get(name)
        if c is None or "lat_deg" not in c:
            continue
        lat = np.asarray(c["lat_deg"], dtype=np.float64)
        lon = np.asarray(c["lon_deg"], dtype=np.float64)
        ok = np.isfinite(lat) & np.isfinite(lon)
        if "valid" in c:
            ok &= np.asarray(c["valid"], dtype=bool)
        idx = np.flatnonzero(ok)
        if len(idx):
            i = int(np.argmin(np.asarray(c["t_ns"])[idx]))
            j = int(idx[i])
            alt = float(c["alt_m"][j]) if "alt_m" in c and np.isfinite(c["alt_m"][j]) else 0.0
            return (float(lat[j]), float(lon[j]), alt)
    return None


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
                    t = np.asarray(c["t_ns"], dtype=np.int64)[pr.off_route]
                    quality.append(
                        QualityIssue(
                            name,
                            "off_route",
                            n_off,
                            f"{n_off} of {len(pr.s_m)} sample(s) lie off the route (beyond its "
                            f"ends or more than {off_m:g} m from the centerline)",
                            int(t.min()),
                            int(t.max()),
                        )
                    )
            extra["route_projection"] = summary
    return cols, origin, extra, quality
