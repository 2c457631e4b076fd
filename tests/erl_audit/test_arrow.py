"""Arrow arrays built from numpy buffers against pyarrow's own conversion."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from erl_audit.arrow import pylist_array, string_runs_array


@settings(deadline=None)  # the first pa.array imports pandas
@given(st.lists(st.sampled_from(["", "belief", "gnss", "red", "grün", "x" * 40]), max_size=60))
def test_string_runs_array_is_the_plain_string_array(values: list[str]) -> None:
    """Runs of equal neighbours, non-ASCII text, empty strings and no rows at all give the
    string array pyarrow builds from the Python strings themselves."""
    got = string_runs_array(np.array(values, dtype=object))
    assert got.type == pa.string()
    assert got.null_count == 0
    assert got.equals(pa.array(values, type=pa.string()))


def test_string_runs_array_of_a_fixed_width_array() -> None:
    got = string_runs_array(np.array(["a", "a", "bc", "a"]))
    assert got.to_pylist() == ["a", "a", "bc", "a"]


_TYPES_AND_VALUES = [
    (pa.string(), st.text(max_size=8)),
    (pa.bool_(), st.booleans()),
    (pa.float64(), st.floats(allow_nan=False) | st.integers(-(2**53), 2**53)),
    (pa.int8(), st.integers(-128, 127)),
    (pa.int32(), st.integers(-(2**31), 2**31 - 1)),
    (pa.int64(), st.integers(-(2**63), 2**63 - 1)),
    (pa.timestamp("ns", tz="UTC"), st.integers(-(2**63), 2**63 - 1)),
]


@settings(deadline=None)
@given(
    st.sampled_from(range(len(_TYPES_AND_VALUES))).flatmap(
        lambda i: st.tuples(
            st.just(_TYPES_AND_VALUES[i][0]),
            st.lists(st.none() | _TYPES_AND_VALUES[i][1], max_size=30),
        )
    )
)
def test_pylist_array_is_pa_array(case: tuple[pa.DataType, list[object]]) -> None:
    """Nulls anywhere (or everywhere), the extremes of each integer type, exact integers in
    a float column and non-ASCII text give the array ``pa.array`` builds, nulls included."""
    t, values = case
    got = pylist_array(values, t)
    got.validate(full=True)
    want = pa.array(values, type=t)
    assert got.type == want.type
    assert got.null_count == want.null_count == sum(v is None for v in values)
    assert got.equals(want)


def test_pylist_array_nan_and_numpy_scalars() -> None:
    got = pylist_array([float("nan"), np.float64(1.5), None], pa.float64())
    assert got.null_count == 1
    assert repr(got.to_pylist()) == "[nan, 1.5, None]"
    assert pylist_array([np.bool_(True), None, False], pa.bool_()).to_pylist() == [
        True,
        None,
        False,
    ]


@pytest.mark.parametrize(
    ("values", "t", "want"),
    [
        ([2**63], pa.int64(), OverflowError),  # out of range
        ([128], pa.int8(), pa.ArrowInvalid),
        ([True], pa.int64(), pa.ArrowTypeError),  # a bool is not an integer to pyarrow
        ([1], pa.bool_(), pa.ArrowInvalid),
        ([2**53 + 1], pa.float64(), pa.ArrowInvalid),  # not exactly a double
        ([3], pa.string(), pa.ArrowTypeError),
    ],
)
def test_pylist_array_leaves_what_it_cannot_hold_to_pa_array(
    values: list[object], t: pa.DataType, want: type[Exception]
) -> None:
    """A value the fast path does not take raises what ``pa.array`` raises (the fleet
    tables turn that error into a failed row: erl_audit.app.fleet.fit_for_tables)."""
    with pytest.raises(want):
        pylist_array(values, t)


@pytest.mark.parametrize(
    ("values", "t", "want"),
    [([2.0, None], pa.int64(), [2, None]), ([np.int64(7)], pa.int32(), [7])],
)
def test_pylist_array_converts_what_pa_array_converts(
    values: list[object], t: pa.DataType, want: list[object]
) -> None:
    assert pylist_array(values, t).to_pylist() == want
