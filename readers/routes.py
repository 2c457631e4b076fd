"""Routes: a GeoJSON lane centerline with stop bars, WGS84 -> local ENU, along-track projection.

A route file (GeoJSON, RFC 7946: coordinates are ``[lon, lat]`` or ``[lon, lat, alt]``):

- one ``LineString`` feature: the lane centerline in the direction of travel; its
  ``properties.origin`` (or the collection's ``origin``) may give the local ENU frame's
  origin as ``[lat_deg, lon_deg, alt_m]`` or an object with lat/lon/alt keys (default:
  its first vertex); an origin without an altitude takes the first valid GNSS fix's;
- ``Point`` features: stop bars, with ``properties`` ``signal_group``, ``intersection_id``
  and ``name`` (all optional); each is placed at its along-track position on the
  centerline. For a 1-D log, a stop bar may instead give ``properties.s_m`` (no geometry
  needed) and the file no centerline.

:func:`load_route` returns a :class:`GeoRoute` (a :class:`~erl_audit.model.Route` that
also knows its WGS84 origin). :func:`wgs84_to_enu` uses pymap3d (WGS84 ellipsoid);
:func:`project` is the vectorized along-track projection: the nearest centerline segment
per point, the arc length ``s`` to the foot of the perpendicular and the signed lateral
offset (positive to the left of the direction of travel). A point before the first or
past the last vertex extends the end segment (s < 0 or s > length) and counts as off the
route, as does one farther than ``off_route_m`` from the centerline.

Limitation: the nearest segment is chosen per point, without continuity in time, so a
route that passes close to itself (a loop, a hairpin) can make a projection jump between
its two passes; such routes should be split into one route per approach.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import orjson

from erl_audit.errors import InputError
from erl_audit.model import Route, StopBar

__all__ = [
    "GeoRoute",
    "Projection",
    "enu_to_wgs84",
    "load_route",
    "looks_like_geojson",
    "parse_route",
    "project",
    "wgs84_to_enu",
]

F64 = npt.NDArray[np.float64]

#: A stop bar farther than this from the centerline is an error in the route file.
STOP_BAR_MAX_OFFSET_M = 50.0
#: Points farther than this from the centerline are reported as off the route.
OFF_ROUTE_M = 10.0


@dataclass(frozen=True)
class GeoRoute(Route):
    """A route whose centerline came from WGS84: ``origin`` is its local ENU frame."""

    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    #: The route file, for the manifest.
    source: str = ""
    #: Whether the route stated its origin's altitude (else it was 0 m or a GNSS fix's).
    alt_given: bool = True
    #: The GeoJSON text the route was read from (to re-read it with another altitude).
    geojson: str = field(default="", repr=False, compare=False)

    @property
    def length_m(self) -> float:
        line = np.asarray(self.centerline_xy_m, dtype=np.float64)
        if len(line) < 2:
            return 0.0
        return float(np.sum(np.hypot(*np.diff(line, axis=0).T)))


def wgs84_to_enu(
    lat_deg: npt.ArrayLike,
    lon_deg: npt.ArrayLike,
    alt_m: npt.ArrayLike,
    origin: tuple[float, float, float],
) -> tuple[F64, F64, F64]:
    """East, north, up (m) of WGS84 points in the ENU frame at ``origin`` (lat, lon, alt)."""
    import pymap3d

    lat = np.asarray(lat_deg, dtype=np.float64)
    lon = np.asarray(lon_deg, dtype=np.float64)
    alt = np.asarray(alt_m, dtype=np.float64)
    alt = np.where(np.isfinite(alt), alt, origin[2])
    e, n, u = pymap3d.geodetic2enu(lat, lon, alt, origin[0], origin[1], origin[2])
    return (
        np.asarray(e, dtype=np.float64),
        np.asarray(n, dtype=np.float64),
        np.asarray(u, dtype=np.float64),
    )


def enu_to_wgs84(
    e_m: npt.ArrayLike, n_m: npt.ArrayLike, u_m: npt.ArrayLike, origin: tuple[float, float, float]
) -> tuple[F64, F64, F64]:
    """WGS84 latitude, longitude (degrees) and altitude (m) of local ENU points."""
    import pymap3d

    lat, lon, alt = pymap3d.enu2geodetic(
        np.asarray(e_m, dtype=np.float64),
        np.asarray(n_m, dtype=np.float64),
        np.asarray(u_m, dtype=np.float64),
        origin[0],
        origin[1],
        origin[2],
    )
    return (
        np.asarray(lat, dtype=np.float64),
        np.asarray(lon, dtype=np.float64),
        np.asarray(alt, dtype=np.float64),
    )


@dataclass(frozen=True)
class Projection:
    """Along-track positions of points projected onto a centerline."""

    s_m: F64
    lateral_m: F64
    #: True where the point is off the route (beyond an end, or too far to the side).
    off_route: npt.NDArray[np.bool_]


def project(
    xy_m: npt.ArrayLike, line_xy_m: npt.ArrayLike, off_route_m: float = OFF_ROUTE_M
) -> Projection:
    """Project points (n, 2) onto a polyline (m >= 2, 2): arc length, signed lateral offset.

    Vectorized over points and segments in blocks (memory bounded); NaN points give NaN.
    """
    pts = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
    line = np.asarray(line_xy_m, dtype=np.float64).reshape(-1, 2)
    if len(line) < 2:
        raise InputError("A route centerline needs at least two distinct points.")
    seg = np.diff(line, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    keep = seg_len > 0
    if not keep.any():
        raise InputError("A route centerline needs at least two distinct points.")
    a = line[:-1][keep]
    d = seg[keep]
    ln = seg_len[keep]
    cum = np.concatenate([[0.0], np.cumsum(ln)])
    n_seg = len(ln)
    n = len(pts)
    s = np.full(n, np.nan)
    lat = np.full(n, np.nan)
    block = max(1, 4_000_000 // n_seg)
    for i in range(0, n, block):
        p = pts[i : i + block]
        rel = p[:, None, :] - a[None, :, :]  # (b, k, 2)
        t_raw = (rel[..., 0] * d[:, 0] + rel[..., 1] * d[:, 1]) / (ln * ln)
        t = np.clip(t_raw, 0.0, 1.0)
        foot = a[None] + t[..., None] * d[None]
        dist2 = np.sum((p[:, None, :] - foot) ** 2, axis=2)
        dist2 = np.where(np.isnan(dist2), np.inf, dist2)
        j = np.argmin(dist2, axis=1)
        rows = np.arange(len(p))
        tj = t_raw[rows, j]
        # inside a segment, clip; before the start / past the end, extend the end segment
        tj = np.where(j == 0, np.minimum(tj, 1.0), np.clip(tj, 0.0, 1.0)) if n_seg > 1 else tj
        if n_seg > 1:
            last = j == n_seg - 1
            tj = np.where(last, np.maximum(t_raw[rows, j], 0.0), tj)
        s[i : i + block] = cum[j] + tj * ln[j]
        cross = d[j, 0] * rel[rows, j, 1] - d[j, 1] * rel[rows, j, 0]
        foot_j = a[j] + tj[:, None] * d[j]
        dist = np.hypot(p[:, 0] - foot_j[:, 0], p[:, 1] - foot_j[:, 1])
        lat[i : i + block] = np.where(cross < 0, -dist, dist)
    bad = ~np.isfinite(pts).all(axis=1)
    s[bad] = np.nan
    lat[bad] = np.nan
    with np.errstate(invalid="ignore"):
        off = (np.abs(lat) > off_route_m) | (s < 0.0) | (s > cum[-1])
    return Projection(s, lat, off & ~bad)


# ---------------------------------------------------------------------- GeoJSON


def _features(doc: Any, where: str) -> list[Mapping[str, Any]]:
    if not isinstance(doc, Mapping):
        raise InputError(f"{where} is not a GeoJSON object.")
    kind = doc.get("type")
    if kind == "FeatureCollection":
        feats = doc.get("features")
        if not isinstance(feats, list):
            raise InputError(f"{where}: a FeatureCollection needs a 'features' list.")
        return [f for f in feats if isinstance(f, Mapping)]
    if kind == "Feature":
        return [doc]
    if kind in ("LineString", "Point"):
        return [{"type": "Feature", "geometry": doc, "properties": {}}]
    raise InputError(
        f"{where} is not GeoJSON (type {kind!r}); give a FeatureCollection with a LineString "
        "centerline and stop-bar Points."
    )


def _coords(geom: Mapping[str, Any], where: str) -> F64:
    try:
        arr = np.array(geom.get("coordinates"), dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(
            f"{where}: a {geom.get('type')} has coordinates that are not numbers."
        ) from None
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] not in (2, 3) or not np.isfinite(arr).all():
        raise InputError(f"{where}: coordinates must be [lon, lat] or [lon, lat, alt] numbers.")
    if (np.abs(arr[:, 1]) > 90).any() or (np.abs(arr[:, 0]) > 180).any():
        raise InputError(
            f"{where}: a coordinate is outside WGS84 bounds (GeoJSON order is [lon, lat])."
        )
    return arr


def _opt_int(props: Mapping[str, Any], key: str, where: str) -> int | None:
    v = props.get(key)
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, int | float) or float(v) != int(v):
        if isinstance(v, str) and v.strip().lstrip("-").isdigit():
            return int(v)
        raise InputError(f"{where}: stop bar property {key!r} must be an integer, not {v!r}.")
    return int(v)


def load_route(path: str | os.PathLike[str]) -> GeoRoute | Route:
    """Read a GeoJSON route (centerline + stop bars) into a GeoRoute in local ENU metres.

    Without a centerline, stop bars must carry ``properties.s_m`` and a plain Route
    (along-track only, for 1-D logs) is returned. Raises InputError with one sentence.
    """
    p = Path(path)
    where = f"Route file {str(p)!r}"
    try:
        raw = p.read_bytes()
    except OSError as err:
        raise InputError(f"{where} cannot be read ({err.strerror}).") from None
    return parse_route(raw, where, str(p))


_LAT_KEYS = ("lat", "lat_deg", "latitude")
_LON_KEYS = ("lon", "lon_deg", "lng", "long", "longitude")
_ALT_KEYS = ("alt", "alt_m", "altitude", "height", "elevation")


def _origin_of(raw: object, where: str) -> tuple[float, float, float | None]:
    """An origin as ``[lat, lon(, alt)]`` or an object with lat/lon(/alt) keys; alt None
    when not given."""
    vals: list[object]
    if isinstance(raw, Mapping):
        low = {str(k).lower(): v for k, v in raw.items()}

        def pick(keys: tuple[str, ...]) -> object:
            return next((low[k] for k in keys if k in low), None)

        vals = [pick(_LAT_KEYS), pick(_LON_KEYS)]
        alt = pick(_ALT_KEYS)
        if alt is not None:
            vals.append(alt)
    elif isinstance(raw, list | tuple):
        vals = list(raw)
    else:
        vals = []
    try:
        o = [float(v) for v in vals]  # type: ignore[arg-type]
    except (TypeError, ValueError):
        o = []
    if len(o) not in (2, 3) or not all(np.isfinite(o)) or abs(o[0]) > 90 or abs(o[1]) > 180:
        raise InputError(
            f"{where}: the origin must be [lat_deg, lon_deg, alt_m] or an object with lat, lon "
            f"(and alt) keys, not {raw!r}."
        )
    return o[0], o[1], (o[2] if len(o) == 3 else None)


def _stated_origin(doc: Any, line_props: Mapping[str, Any]) -> object | None:
    """The origin the route states: on the line's properties, else on the collection
    (top level or its properties)."""
    for holder in (line_props, doc, doc.get("properties") if isinstance(doc, Mapping) else None):
        if isinstance(holder, Mapping) and holder.get("origin") is not None:
            found: object = holder["origin"]
            return found
    return None


def parse_route(
    raw: bytes | str, where: str, source: str = "", *, default_alt_m: float | None = None
) -> GeoRoute | Route:
    """A GeoJSON route from its text (see :func:`load_route`). The ENU origin is the stated
    one (``origin``, on the line or the collection), else the first vertex; an origin
    without an altitude takes ``default_alt_m`` (e.g. the first GNSS fix's), else 0 m, and
    the route says so (``GeoRoute.alt_given``)."""
    try:
        doc = orjson.loads(raw)
    except orjson.JSONDecodeError:
        raise InputError(f"{where} is not valid JSON.") from None
    lines: list[tuple[F64, Mapping[str, Any]]] = []
    points: list[tuple[F64 | None, Mapping[str, Any]]] = []
    for i, feat in enumerate(_features(doc, where)):
        geom = feat.get("geometry")
        props = feat.get("properties") or {}
        if not isinstance(props, Mapping):
            raise InputError(f"{where}: feature {i} has properties that are not an object.")
        kind = geom.get("type") if isinstance(geom, Mapping) else None
        if kind == "LineString" and isinstance(geom, Mapping):
            lines.append((_coords(geom, where), props))
        elif kind == "Point" and isinstance(geom, Mapping):
            points.append((_coords(geom, where)[0], props))
        elif geom is None and "s_m" in props:
            points.append((None, props))
        elif kind is not None:
            raise InputError(
                f"{where}: feature {i} is a {kind}; a route holds one LineString and Points."
            )
    if len(lines) > 1:
        raise InputError(f"{where} has {len(lines)} LineStrings; give one lane centerline.")
    if not lines:
        bars = []
        for j, (_, props) in enumerate(points):
            s_val = props.get("s_m")
            if isinstance(s_val, bool) or not isinstance(s_val, int | float):
                raise InputError(
                    f"{where} has no LineString centerline, so stop bar {j} needs a numeric "
                    "properties.s_m (its along-track position)."
                )
            bars.append(_bar(float(s_val), props, where))
        if not bars:
            raise InputError(f"{where} holds neither a centerline nor stop bars.")
        return Route(stop_bars=tuple(bars))
    line, props = lines[0]
    stated = _stated_origin(doc, props)
    if stated is not None:
        lat0, lon0, alt0 = _origin_of(stated, where)
    else:
        lat0, lon0 = float(line[0, 1]), float(line[0, 0])
        alt0 = float(line[0, 2]) if line.shape[1] == 3 else None
    alt_given = alt0 is not None
    if alt0 is None:
        alt0 = default_alt_m if default_alt_m is not None else 0.0
    origin = (lat0, lon0, float(alt0))
    alt = line[:, 2] if line.shape[1] == 3 else np.full(len(line), origin[2])
    e, n, _ = wgs84_to_enu(line[:, 1], line[:, 0], alt, origin)
    xy = np.stack([e, n], axis=1)
    if len(xy) < 2 or not (np.hypot(*np.diff(xy, axis=0).T) > 0).any():
        raise InputError(f"{where}: the centerline needs at least two distinct points.")
    bars = []
    for j, (pt, bprops) in enumerate(points):
        if pt is None:
            s_val = bprops.get("s_m")
            if isinstance(s_val, bool) or not isinstance(s_val, int | float):
                raise InputError(f"{where}: stop bar {j} has neither a Point nor a numeric s_m.")
            bars.append(_bar(float(s_val), bprops, where))
            continue
        p_alt = float(pt[2]) if len(pt) == 3 else origin[2]
        pe, pn, _ = wgs84_to_enu(pt[1], pt[0], p_alt, origin)
        proj = project(np.array([[float(pe), float(pn)]]), xy)
        if abs(float(proj.lateral_m[0])) > STOP_BAR_MAX_OFFSET_M:
            raise InputError(
                f"{where}: stop bar {j} lies {abs(float(proj.lateral_m[0])):.0f} m from the "
                f"centerline (more than {STOP_BAR_MAX_OFFSET_M:.0f} m); is it on this lane?"
            )
        bars.append(_bar(float(proj.s_m[0]), bprops, where))
    return GeoRoute(
        stop_bars=tuple(sorted(bars, key=lambda b: b.s_m)),
        centerline_xy_m=tuple((float(x), float(y)) for x, y in xy),
        origin=origin,
        source=source,
        alt_given=alt_given,
        geojson=raw.decode("utf-8", "replace") if isinstance(raw, bytes) else raw,
    )


def looks_like_geojson(raw: bytes | str) -> bool:
    """Whether ``raw`` parses as a GeoJSON object with a route's geometry types."""
    try:
        doc = orjson.loads(raw)
    except orjson.JSONDecodeError:
        return False
    return isinstance(doc, Mapping) and doc.get("type") in (
        "FeatureCollection",
        "Feature",
        "LineString",
    )


def with_altitude(route: GeoRoute, alt_m: float, where: str) -> GeoRoute | Route:
    """The same route re-read with ``alt_m`` as the altitude of its origin (a route that
    states none takes the first valid GNSS fix's)."""
    return parse_route(route.geojson, where, route.source, default_alt_m=alt_m)


def _bar(s_m: float, props: Mapping[str, Any], where: str) -> StopBar:
    name = props.get("name", "")
    return StopBar(
        s_m=s_m,
        signal_group=_opt_int(props, "signal_group", where),
        intersection_id=_opt_int(props, "intersection_id", where),
        name=name if isinstance(name, str) else str(name),
    )
