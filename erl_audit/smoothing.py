"""Smoothing shared by the energy and the plausibility checks: a local least-squares line."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

F64 = npt.NDArray[np.float64]

#: Width of the window (s) of the least-squares line that smooths the speed derivative.
SMOOTH_WINDOW_S = 1.0


def local_linear_fit(t_s: F64, y: F64, window_s: float = SMOOTH_WINDOW_S) -> tuple[F64, F64]:
    """Value and slope at each sample of the least-squares line through the samples within
    ±window_s/2 of it (sorted, possibly irregular times; vectorized with cumulative sums).
    A window holding one sample has slope 0."""
    t = np.asarray(t_s, dtype=np.float64)
    v = np.asarray(y, dtype=np.float64)
    n = len(t)
    if n < 2:
        return v.copy(), np.zeros(n)
    tc = t - float(np.mean(t))
    vc = v - float(np.mean(v))

    def csum(x: F64) -> F64:
        return np.concatenate([[0.0], np.cumsum(x)])

    c1, c2, cy, cty = csum(tc), csum(tc * tc), csum(vc), csum(tc * vc)
    lo = np.searchsorted(t, t - window_s / 2, side="left")
    hi = np.searchsorted(t, t + window_s / 2, side="right")
    k = (hi - lo).astype(np.float64)
    s1, s2, sy, sty = c1[hi] - c1[lo], c2[hi] - c2[lo], cy[hi] - cy[lo], cty[hi] - cty[lo]
    den = k * s2 - s1 * s1
    ok = den > 1e-12 * np.maximum(k * s2, 1e-300)
    slope = np.where(ok, (k * sty - s1 * sy) / np.where(ok, den, 1.0), 0.0)
    k = np.maximum(k, 1.0)  # sorted times: every window holds its own sample
    level = sy / k + slope * (tc - s1 / k) + float(np.mean(v))
    return level, slope
