"""Route projection: the fast (grid-candidate) projection against the brute-force one it
replaced, and continuity on a self-crossing figure-eight."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from readers import routes

F64 = npt.NDArray[np.float64]


def brute_project(xy_m: F64, line_xy_m: F64, off_route_m: float = 10.0) -> routes.Projection:
    """The previous implementation, verbatim: every point against every segment."""
    with np.errstate(invalid="ignore"):  # it warned on infinite points
        return _brute_project(xy_m, line_xy_m, off_route_m)


def _brute_project(xy_m: F64, line_xy_m: F64, off_route_m: float) -> routes.Projection:
    pts = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
    line = np.asarray(line_xy_m, dtype=np.float64).reshape(-1, 2)
    seg = np.diff(line, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    keep = seg_len > 0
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
        rel = p[:, None, :] - a[None, :, :]
        t_raw = (rel[..., 0] * d[:, 0] + rel[..., 1] * d[:, 1]) / (ln * ln)
        t = np.clip(t_raw, 0.0, 1.0)
        foot = a[None] + t[..., None] * d[None]
        dist2 = np.sum((p[:, None, :] - foot) ** 2, axis=2)
        dist2 = np.where(np.isnan(dist2), np.inf, dist2)
        j = np.argmin(dist2, axis=1)
        rows = np.arange(len(p))
        tj = t_raw[rows, j]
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
    return routes.Projection(s, lat, off & ~bad)


def curvy_route(seed: int, n: int, step_m: float, turn_rad: float) -> F64:
    """A random walk with smoothly varying heading: curves, never a reversal."""
    rng = np.random.default_rng(seed)
    heading = np.cumsum(rng.normal(0.0, turn_rad, n))
    steps = rng.uniform(0.3, 1.7, n) * step_m
    xy = np.cumsum(np.stack([np.cos(heading) * steps, np.sin(heading) * steps], axis=1), axis=0)
    return np.concatenate([[[0.0, 0.0]], xy])


def _crosses(line: F64) -> bool:
    sg = routes._Segments.of(line)
    return routes._crossings(sg, routes._Dense.of(sg))


def _assert_same(pts: F64, line: F64) -> None:
    fast = routes.project(pts, line)
    ref = brute_project(pts, line)
    np.testing.assert_allclose(fast.s_m, ref.s_m, rtol=0.0, atol=1e-9, equal_nan=True)
    np.testing.assert_allclose(fast.lateral_m, ref.lateral_m, rtol=0.0, atol=1e-9, equal_nan=True)
    assert np.array_equal(fast.off_route, ref.off_route)


@settings(max_examples=30, deadline=None)
@given(
    st.integers(0, 2**31 - 1),
    st.integers(2, 3000),
    st.floats(0.5, 30.0),
    st.floats(0.0, 0.2),
    st.floats(0.1, 60.0),
)
def test_same_as_brute_force_on_random_curvy_routes(
    seed: int, n_vertices: int, step_m: float, turn_rad: float, spread_m: float
) -> None:
    line = curvy_route(seed, n_vertices - 1, step_m, turn_rad)
    if _crosses(line):  # continuity applies there; compared below on routes that do not
        return
    rng = np.random.default_rng(seed + 1)
    # points along the route (a drive with lateral noise), far away ones and NaNs
    k = rng.integers(0, len(line), 400)
    near = line[k] + rng.normal(0.0, spread_m, (400, 2))
    lo, hi = line.min(axis=0) - 200.0, line.max(axis=0) + 200.0
    far = rng.uniform(lo, hi, (100, 2))
    pts = np.concatenate([near, far, [[np.nan, 0.0], [0.0, np.inf]]])
    _assert_same(pts, line)


@pytest.mark.slow  # the brute-force reference is O(N·M) on 10,000 vertices
def test_same_as_brute_force_on_a_10000_vertex_route() -> None:
    line = curvy_route(3, 9_999, 5.0, 0.03)
    assert not _crosses(line)
    rng = np.random.default_rng(4)
    k = rng.integers(0, len(line), 3_000)
    pts = line[k] + rng.normal(0.0, 2.0, (3_000, 2))
    _assert_same(pts, line)


def test_exact_ties_take_the_lower_segment() -> None:
    # a right angle: (5, 5) is 5 m from both legs; the first leg wins, as before
    line = np.array(
        [[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]] + [[10.0, 10.0 + i] for i in range(1, 30)]
    )
    pts = np.array([[5.0, 5.0], [5.0, 5.0]])
    _assert_same(pts, line)
    assert routes.project(pts, line).s_m[0] == 5.0


def figure_eight(n: int = 2_000, r_m: float = 100.0) -> F64:
    """A lemniscate of Gerono, (r·sin φ, r·sin φ·cos φ) for φ in [0, 2π]: it crosses
    itself at (0, 0), at φ = π (half way along) and at its two ends."""
    phi = np.linspace(0.0, 2 * np.pi, n + 1)
    return np.stack([r_m * np.sin(phi), r_m * np.sin(phi) * np.cos(phi)], axis=1)


def test_figure_eight_keeps_the_pass_through_the_crossing() -> None:
    line = figure_eight()
    assert _crosses(line)
    sg = routes._Segments.of(line)
    total = float(sg.cum[-1])
    # the two passes through (0, 0): at φ = π (half way) and at φ = 0 / 2π (the ends).
    # Drive the second pass: from φ = π − 0.3 to π + 0.3, sampled densely, with a lateral
    # wobble that puts some samples nearer the first pass's arm than their own.
    phi = np.linspace(np.pi - 0.3, np.pi + 0.3, 601)
    on = np.stack([100 * np.sin(phi), 100 * np.sin(phi) * np.cos(phi)], axis=1)
    tangent = np.stack([np.cos(phi), np.cos(2 * phi)], axis=1)
    normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1) / np.hypot(*tangent.T)[:, None]
    side = np.where(np.arange(601) % 2 == 0, 1.5, -1.5)  # ±1.5 m across the lane
    pts = on + side[:, None] * normal
    pr = routes.project(pts, line)
    # on the second pass s grows through the crossing (the polyline is symmetric: the
    # crossing is half way along)
    half = total / 2
    assert np.all(np.diff(pr.s_m) > 0)  # never jumps to the other pass (s near 0 or total)
    assert abs(float(pr.s_m[300]) - half) < 2.0  # at the crossing: half the route
    assert float(pr.s_m[0]) < half < float(pr.s_m[-1])
    # by hand: arc length of the lemniscate from φ = π to π + 0.3 is ∫ |dr/dφ| dφ
    f = np.linspace(np.pi, np.pi + 0.3, 100_001)
    speed = 100 * np.hypot(np.cos(f), np.cos(2 * f))
    arc = float(np.sum((speed[1:] + speed[:-1]) / 2 * np.diff(f)))
    assert abs(float(pr.s_m[-1]) - (half + arc)) < 2.0
    # the brute-force nearest does jump here (the reason for continuity)
    ref = brute_project(pts, line)
    assert np.any(np.abs(np.diff(ref.s_m)) > 100.0)


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(2, 2000), st.floats(0.5, 30.0))
def test_listed_cells_and_binary_search_find_the_same(
    seed: int, n_vertices: int, step_m: float
) -> None:
    """A grid small enough to list its cells' starts looks them up; a larger one searches
    its sorted keys: both give the same projection, bit for bit."""
    line = curvy_route(seed, n_vertices - 1, step_m, 0.1)
    rng = np.random.default_rng(seed)
    k = rng.integers(0, len(line), 300)
    pts = np.concatenate([line[k] + rng.normal(0.0, 5.0, (300, 2)), [[np.nan, 0.0]]])
    listed = routes.project(pts, line)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(routes, "_MAX_LISTED_CELLS", 0)
        searched = routes.project(pts, line)
    assert np.array_equal(listed.s_m, searched.s_m, equal_nan=True)
    assert np.array_equal(listed.lateral_m, searched.lateral_m, equal_nan=True)
    assert np.array_equal(listed.off_route, searched.off_route)
