"""The EMA r̄_k = (1−α)·r̄_{k−1} + α·r_k (DESIGN §3) against the plain sequential loop."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from erl_audit.monitor import ema


def loop_ema(r: npt.NDArray[np.float64], alpha: float) -> npt.NDArray[np.float64]:
    """The definition, one tick at a time (r̄_0 = r_0)."""
    out = np.empty(len(r))
    y = float(r[0])
    for i, v in enumerate(r.tolist()):
        y = (1.0 - alpha) * y + alpha * v
        out[i] = y
    return out


def test_hand_computed_values() -> None:
    # α = 0.5: 4, (4+0)/2 = 2, (2+8)/2 = 5, (5+1)/2 = 3
    assert ema(np.array([4.0, 0.0, 8.0, 1.0]), 0.5).tolist() == [4.0, 2.0, 5.0, 3.0]
    assert ema(np.array([], dtype=np.float64), 0.1).tolist() == []
    assert ema(np.array([7.0]), 0.3).tolist() == [7.0]
    # α = 1: the input itself; α = 0: the first value held
    assert ema(np.array([1.0, 2.0, 3.0]), 1.0).tolist() == [1.0, 2.0, 3.0]
    assert ema(np.array([1.0, 2.0, 3.0]), 0.0).tolist() == [1.0, 1.0, 1.0]


@pytest.mark.parametrize("alpha", [0.01, 0.1, 0.5, 0.999])
@pytest.mark.parametrize("n", [31, 32, 33, 1000, 36_000])
def test_long_series_equal_the_loop(n: int, alpha: float) -> None:
    rng = np.random.default_rng(n)
    r = rng.lognormal(0.0, 2.0, n)  # residuals span decades
    r[n // 3 : n // 3 + 50] = 40.0  # a plateau, then a fall back
    ref = loop_ema(r, alpha)
    got = ema(r, alpha)
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=0.0)
    # the settle step makes it the loop's own rounding, bit for bit
    assert np.array_equal(got, ref)


def test_nan_propagates_like_the_loop() -> None:
    r = np.array([1.0, 2.0, np.nan, 3.0, 4.0])
    assert np.array_equal(ema(r, 0.2), loop_ema(r, 0.2), equal_nan=True)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(0.0, 1e6, allow_nan=False), min_size=1, max_size=400),
    st.floats(0.0, 1.0),
)
def test_random_inputs_equal_the_loop(values: list[float], alpha: float) -> None:
    r = np.array(values)
    ref = loop_ema(r, alpha)
    got = ema(r, alpha)
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=0.0)
    assert np.array_equal(got, ref)
