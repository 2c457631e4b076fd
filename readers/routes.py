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

The nearest segment is found through a grid of points along the segments (candidates,
then exact distances; the same segment as comparing every point with every segment, in
O(N log M)). On a centerline that crosses itself (a figure-eight, a loop), a point near
the crossing takes the pass of the point before it (continuity in time). Limitation: a
route that only passes close to itself (a hairpin) without crossing keeps the per-point
nearest segment, which can jump between its passes; split such routes per approach.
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
from erl_audit.sorting import unique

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
BoolA = npt.NDArray[np.bool_]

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


@dataclass(frozen=True)
class _Segments:
    """A centerline's non-degenerate segments: starts, directions, lengths, arc length."""

    a: F64
    d: F64
    ln: F64
    cum: F64
    # 1-D copies: gathers of single columns are much faster than of (m, 2) rows
    a0: F64 = field(init=False)
    a1: F64 = field(init=False)
    d0: F64 = field(init=False)
    d1: F64 = field(init=False)
    ln2: F64 = field(init=False)

    @classmethod
    def of(cls, line_xy_m: npt.ArrayLike) -> _Segments:
        line = np.asarray(line_xy_m, dtype=np.float64).reshape(-1, 2)
        if len(line) < 2:
            raise InputError("A route centerline needs at least two distinct points.")
        seg = np.diff(line, axis=0)
        seg_len = np.hypot(seg[:, 0], seg[:, 1])
        keep = seg_len > 0
        if not keep.any():
            raise InputError("A route centerline needs at least two distinct points.")
        ln = seg_len[keep]
        return cls(line[:-1][keep], seg[keep], ln, np.concatenate([[0.0], np.cumsum(ln)]))

    def __post_init__(self) -> None:
        cols = {"a0": self.a[:, 0], "a1": self.a[:, 1], "d0": self.d[:, 0], "d1": self.d[:, 1]}
        for k, v in cols.items():
            object.__setattr__(self, k, np.ascontiguousarray(v))
        object.__setattr__(self, "ln2", self.ln * self.ln)

    def dist2_t(self, p0: F64, p1: F64, j: npt.NDArray[np.intp]) -> tuple[F64, F64]:
        """Squared distance from points (p0, p1) to segments ``j`` (broadcast), and t_raw."""
        a0, a1 = self.a0[j], self.a1[j]
        d0, d1 = self.d0[j], self.d1[j]
        rel0 = p0 - a0
        rel1 = p1 - a1
        t_raw = (rel0 * d0 + rel1 * d1) / self.ln2[j]
        t = np.clip(t_raw, 0.0, 1.0)
        e0 = p0 - (a0 + t * d0)
        e1 = p1 - (a1 + t * d1)
        return e0**2 + e1**2, t_raw

    def s_t(self, j: npt.NDArray[np.intp], t_raw: F64) -> tuple[F64, F64]:
        """(arc length, t) of the foot on segment ``j``; the end segments are extended."""
        n_seg = len(self.ln)
        if n_seg == 1:
            tj = t_raw
        else:
            tj = np.where(j == 0, np.minimum(t_raw, 1.0), np.clip(t_raw, 0.0, 1.0))
            tj = np.where(j == n_seg - 1, np.maximum(t_raw, 0.0), tj)
        return self.cum[j] + tj * self.ln[j], tj


def _brute_nearest(sg: _Segments, pts: F64) -> npt.NDArray[np.intp]:
    """Index of the nearest segment of every point against all segments (blocks of points)."""
    n_seg = len(sg.ln)
    out = np.zeros(len(pts), dtype=np.intp)
    block = max(1, 4_000_000 // n_seg)
    every = np.arange(n_seg)[None, :]
    for i in range(0, len(pts), block):
        p = pts[i : i + block]
        d2, _ = sg.dist2_t(p[:, 0:1], p[:, 1:2], every)
        out[i : i + block] = np.argmin(d2, axis=1)
    return out


@dataclass(frozen=True)
class _Dense:
    """Points spaced at most ``h`` along every segment (densified vertices): any point of
    segment j lies within h/2 of one of j's points."""

    xy: F64
    seg: npt.NDArray[np.intp]
    h: float

    @classmethod
    def of(cls, sg: _Segments) -> _Dense:
        h = float(max(np.median(sg.ln), sg.cum[-1] * 1e-6))
        per = np.ceil(sg.ln / h).astype(np.intp)  # intervals per segment
        seg_of = np.repeat(np.arange(len(sg.ln)), per + 1)
        first = np.repeat(np.concatenate([[0], np.cumsum(per + 1)[:-1]]), per + 1)
        frac = (np.arange(len(seg_of)) - first) / np.repeat(per, per + 1)
        return cls(sg.a[seg_of] + frac[:, None] * sg.d[seg_of], seg_of, h)


#: the most cells a grid lists the start of (4 bytes each: 16 MB); a larger grid (a long
#: diagonal route) finds its cells' entries by binary search
_MAX_LISTED_CELLS = 1 << 22


class _Grid:
    """The segments of the densified points, listed per square cell of side ``g`` (numpy
    only: no spatial-index import at start-up). The 3 × 3 cells around a point p hold
    every densified point closer to p than g, so their segments include every segment at
    distance <= d from p whenever d + h/2 < g."""

    def __init__(self, sg: _Segments, dense: _Dense, g: float) -> None:
        self.g = g
        self.h = dense.h
        self.lo = dense.xy.min(axis=0)
        cells = np.floor((dense.xy - self.lo) / g).astype(np.int64)
        self.nx, self.ny = (int(v) + 1 for v in cells.max(axis=0))
        n_seg = len(sg.ln)
        both = unique(self._key(cells[:, 0], cells[:, 1]) * n_seg + dense.seg)
        self.key = both // n_seg  # sorted, one (cell, segment) entry each
        self.seg = (both % n_seg).astype(np.intp)
        # where each cell's entries begin (cell c: start[c] to start[c + 1]), when the grid
        # is small enough to list every cell: a lookup instead of two binary searches
        n_cells = (self.nx + 4) * (self.ny + 4)
        self.start: npt.NDArray[np.int32] | None = None
        if n_cells <= _MAX_LISTED_CELLS and len(self.key) < 2**31:
            self.start = np.searchsorted(self.key, np.arange(n_cells + 1)).astype(np.int32)

    def _key(self, ix: npt.NDArray[np.int64], iy: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
        return (ix + 2) * (self.ny + 4) + (iy + 2)

    def candidates(
        self, pts: F64
    ) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.intp], npt.NDArray[np.intp], BoolA]:
        """(owner, segment) pairs of the 3 × 3 cells around every point, grouped by owner
        (a segment may repeat), the start of each owner's pairs, and True where the point
        lies on the grid (a point beyond its border is clipped to it: its cells prove
        nothing)."""
        c = np.floor((pts - self.lo) / self.g)
        inside = (c[:, 0] >= -1) & (c[:, 0] <= self.nx) & (c[:, 1] >= -1) & (c[:, 1] <= self.ny)
        ix = np.clip(np.nan_to_num(c[:, 0]), -1, self.nx).astype(np.int64)
        iy = np.clip(np.nan_to_num(c[:, 1]), -1, self.ny).astype(np.int64)
        n = len(pts)
        lo = np.empty((n, 9), dtype=np.intp)
        hi = np.empty((n, 9), dtype=np.intp)
        for m, (dx, dy) in enumerate((x, y) for x in (-1, 0, 1) for y in (-1, 0, 1)):
            k = self._key(ix + dx, iy + dy)
            if self.start is not None:
                lo[:, m] = self.start[k]
                hi[:, m] = self.start[k + 1]
            else:
                lo[:, m] = np.searchsorted(self.key, k, side="left")
                hi[:, m] = np.searchsorted(self.key, k, side="right")
        size = (hi - lo).reshape(-1)
        total = int(size.sum())
        starts = np.concatenate([[0], np.cumsum(size)[:-1]])
        flat = np.repeat(lo.reshape(-1) - starts, size) + np.arange(total)
        owner = np.repeat(np.repeat(np.arange(n), 9), size)
        per_owner = size.reshape(n, 9).sum(axis=1)
        first = np.concatenate([[0], np.cumsum(per_owner)[:-1]])
        return owner, self.seg[flat], first, inside


def _nearest_on(sg: _Segments, grid: _Grid, p: F64) -> tuple[npt.NDArray[np.intp], BoolA]:
    """(segment, proven) per point: the lowest-index nearest segment among the grid's
    candidates, and True where those candidates provably hold the nearest of all."""
    n_seg = len(sg.ln)
    owner, seg, first, inside = grid.candidates(p)
    j = np.full(len(p), n_seg, dtype=np.intp)
    if not len(owner):
        return j, np.zeros(len(p), dtype=bool)
    has = np.bincount(owner, minlength=len(p)) > 0
    d2, _ = sg.dist2_t(p[owner, 0], p[owner, 1], seg)
    f = first[has]
    best2 = np.full(len(p), np.inf)
    best2[has] = np.minimum.reduceat(d2, f)
    # lowest segment index among the exact minima, as np.argmin over all segments
    j[has] = np.minimum.reduceat(np.where(d2 == best2[owner], seg, n_seg), f)
    slack = 1e-9 * (1.0 + grid.g)
    return j, has & inside & (np.sqrt(best2) + grid.h / 2 + slack < grid.g)


#: points per block of the grid search: ~20 candidate pairs each, ten float arrays of them
#: live at once (~27 MB at 16,384; 65,536 lifted a 1-hour audit's peak by ~80 MB)
_BLOCK = 16_384


def _nearest(sg: _Segments, pts: F64, dense: _Dense | None) -> npt.NDArray[np.intp]:
    """The same segment as the brute-force argmin over all segments (lowest index among
    exact ties): exact distances to the segments of the grid cells around each point, on
    grids 4× coarser for the points whose cells do not provably hold the nearest segment,
    and the full comparison for the few left (far from the route)."""
    if dense is None or not len(pts):
        return _brute_nearest(sg, pts)
    out = np.zeros(len(pts), dtype=np.intp)
    todo = np.arange(len(pts))
    g = 2.0 * dense.h
    for _ in range(3):
        if not len(todo):
            break
        grid = _Grid(sg, dense, g)
        done = np.zeros(len(todo), dtype=bool)
        for i in range(0, len(todo), _BLOCK):  # bounded memory
            j, ok = _nearest_on(sg, grid, pts[todo[i : i + _BLOCK]])
            out[todo[i : i + _BLOCK][ok]] = j[ok]
            done[i : i + _BLOCK] = ok
        todo = todo[~done]
        g *= 4.0
    if len(todo):
        out[todo] = _brute_nearest(sg, pts[todo])
    return out


def _crossings(sg: _Segments, dense: _Dense) -> bool:
    """True when two non-adjacent segments intersect (the centerline crosses itself): both
    have densified points within h/2 of the crossing, so in neighbouring cells of side h."""
    grid = _Grid(sg, dense, dense.h * (1 + 1e-9))
    owner, seg, _, _ = grid.candidates(dense.xy)
    i, j = dense.seg[owner], seg
    i, j = np.minimum(i, j), np.maximum(i, j)
    far = j - i > 1
    if not far.any():
        return False
    key = unique(i[far] * len(sg.ln) + j[far])
    i, j = key // len(sg.ln), key % len(sg.ln)

    def orient(o: F64, p: F64, q: F64) -> F64:
        return np.asarray(
            (p[:, 0] - o[:, 0]) * (q[:, 1] - o[:, 1]) - (p[:, 1] - o[:, 1]) * (q[:, 0] - o[:, 0])
        )

    a0, a1, b0, b1 = sg.a[i], sg.a[i] + sg.d[i], sg.a[j], sg.a[j] + sg.d[j]
    o1, o2 = orient(a0, a1, b0), orient(a0, a1, b1)
    o3, o4 = orient(b0, b1, a0), orient(b0, b1, a1)
    return bool(np.any((o1 * o2 <= 0) & (o3 * o4 <= 0)))


#: On a self-crossing centerline, segments within this of the nearest one are alternatives.
CROSSING_MARGIN_M = OFF_ROUTE_M


def _continuous(
    sg: _Segments, pts: F64, j: npt.NDArray[np.intp], dense: _Dense, margin_m: float
) -> npt.NDArray[np.intp]:
    """On a self-crossing centerline: where another pass of the route is about as near as
    the nearest one (within ``margin_m``, and farther along the route than the two feet
    could be apart on one pass), keep the pass of the previous sample: the nearest segment
    among those no farther along the route from the previous sample's foot than one pass
    allows (the nearest of all when there is none, e.g. after a long gap).

    Runs of such ambiguous samples are resolved in step (one pass per position in the run,
    all runs at once); a run's first sample follows the sample before it. The grid cells
    (side 2·margin + h) hold every alternative of a point within ``margin_m`` of the route.
    """
    fin = np.flatnonzero(np.isfinite(pts).all(axis=1))
    if len(fin) < 2:
        return j
    p = pts[fin]
    jf = j[fin]
    d2b, tb = sg.dist2_t(p[:, 0], p[:, 1], jf)
    sb, _ = sg.s_t(jf, tb)
    db = np.sqrt(d2b)
    owner, seg, _, _ = _Grid(sg, dense, 2 * margin_m + dense.h).candidates(p)
    key = unique(owner * len(sg.ln) + seg)
    row, seg = key // len(sg.ln), key % len(sg.ln)
    d2, t_raw = sg.dist2_t(p[row, 0], p[row, 1], seg)
    s_c, _ = sg.s_t(seg, t_raw)
    near = np.sqrt(d2) <= db[row] + margin_m
    other = near & (np.abs(s_c - sb[row]) > 2 * (db[row] + margin_m))
    amb = np.zeros(len(p), dtype=bool)
    amb[row[other]] = True
    amb[0] = False  # the first sample has no previous one: nearest
    if not amb.any():
        return j
    row, seg, s_c, d2n = row[near], seg[near], s_c[near], d2[near]
    chosen_s = sb.copy()
    chosen_j = jf.copy()
    first_of = np.searchsorted(row, np.arange(len(p)))
    last_of = np.searchsorted(row, np.arange(len(p)), side="right")
    edges = np.diff(np.concatenate([[0], amb.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    for step in range(int((stops - starts).max())):
        r = starts[starts + step < stops] + step
        lo, size = first_of[r], last_of[r] - first_of[r]
        offsets = np.concatenate([[0], np.cumsum(size)[:-1]])
        flat = np.repeat(lo - offsets, size) + np.arange(int(size.sum()))
        owner_r = np.repeat(np.arange(len(r)), size)
        # the pass of the previous sample: candidates no farther along the route from it
        # than one pass allows; among them the nearest segment (lowest index on ties)
        reach = 2 * (db[r] + margin_m)[owner_r]
        away = np.abs(s_c[flat] - chosen_s[r - 1][owner_r]) > reach
        order = np.lexsort((seg[flat], d2n[flat], away, owner_r))
        pick = flat[order[np.searchsorted(owner_r[order], np.arange(len(r)))]]
        chosen_j[r] = seg[pick]
        chosen_s[r] = s_c[pick]
    out = j.copy()
    out[fin] = chosen_j
    return out


def project(
    xy_m: npt.ArrayLike, line_xy_m: npt.ArrayLike, off_route_m: float = OFF_ROUTE_M
) -> Projection:
    """Project points (n, 2), in time order, onto a polyline (m >= 2, 2): arc length, signed
    lateral offset.

    The nearest segment per point, found through a KD-tree of points along the segments and
    exact distances to its candidates (the same segment as a comparison against every
    segment); on a centerline that crosses itself, ambiguous points near a crossing keep
    the pass of the previous point (see :func:`_continuous`). NaN points give NaN.
    """
    return _project(xy_m, _Segments.of(line_xy_m), off_route_m)


def _project(xy_m: npt.ArrayLike, sg: _Segments, off_route_m: float = OFF_ROUTE_M) -> Projection:
    """:func:`project` onto the segments of a polyline (derived once for many calls)."""
    pts = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
    bad: BoolA = ~np.all(np.isfinite(pts), axis=1)
    safe = np.where(bad[:, None], 0.0, pts)
    dense = _Dense.of(sg) if len(pts) > 1 else None
    j = _nearest(sg, safe, dense)
    if dense is not None and _crossings(sg, dense):
        j = _continuous(sg, np.where(bad[:, None], np.nan, pts), j, dense, CROSSING_MARGIN_M)
    rel0 = safe[:, 0] - sg.a[j, 0]
    rel1 = safe[:, 1] - sg.a[j, 1]
    _, t_raw = sg.dist2_t(safe[:, 0], safe[:, 1], j)
    s, tj = sg.s_t(j, t_raw)
    cross = sg.d[j, 0] * rel1 - sg.d[j, 1] * rel0
    foot0 = sg.a[j, 0] + tj * sg.d[j, 0]
    foot1 = sg.a[j, 1] + tj * sg.d[j, 1]
    dist = np.hypot(safe[:, 0] - foot0, safe[:, 1] - foot1)
    lat = np.where(cross < 0, -dist, dist)
    s[bad] = np.nan
    lat[bad] = np.nan
    with np.errstate(invalid="ignore"):
        off = (np.abs(lat) > off_route_m) | (s < 0.0) | (s > sg.cum[-1])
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
    sg = _Segments.of(xy)  # once for all the stop bars (~0.5 ms each for 12,000 vertices)
    for j, (pt, bprops) in enumerate(points):
        if pt is None:
            s_val = bprops.get("s_m")
            if isinstance(s_val, bool) or not isinstance(s_val, int | float):
                raise InputError(f"{where}: stop bar {j} has neither a Point nor a numeric s_m.")
            bars.append(_bar(float(s_val), bprops, where))
            continue
        p_alt = float(pt[2]) if len(pt) == 3 else origin[2]
        pe, pn, _ = wgs84_to_enu(pt[1], pt[0], p_alt, origin)
        proj = _project(np.array([[float(pe), float(pn)]]), sg)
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
