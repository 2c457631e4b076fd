"""Arrow arrays built from numpy buffers against pyarrow's own conversion."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
from hypothesis import given, settings
from hypothesis import strategies as st

from erl_audit.arrow import string_runs_array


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
