"""erl_audit.sorting.unique against np.unique."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from erl_audit.sorting import unique


@settings(deadline=None)
@given(
    hnp.arrays(
        st.sampled_from([np.int64, np.int32, np.uint16, np.bool_]),
        st.integers(0, 50),
    )
)
def test_unique_is_np_unique(a: np.ndarray) -> None:
    """Any values (duplicates, negatives, the extremes of the type) and no values at all
    give the values and dtype of ``np.unique``."""
    got, want = unique(a), np.unique(a)
    assert got.dtype == want.dtype
    np.testing.assert_array_equal(got, want)


def test_unique_of_merged_clocks() -> None:
    """Two sorted 10 Hz clocks, merged: each tick once, in order (by hand: ticks 0..9 of
    one clock and 5..14 of the other are 0..14)."""
    ns = 100_000_000
    a = np.arange(10, dtype=np.int64) * ns
    b = np.arange(5, 15, dtype=np.int64) * ns
    assert unique(np.concatenate([a, b])).tolist() == [k * ns for k in range(15)]


def test_unique_refuses_floats() -> None:
    with pytest.raises(TypeError):
        unique(np.array([0.0, -0.0]))
