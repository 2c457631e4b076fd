"""Arrow arrays built from numpy buffers against pyarrow's own conversion."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from erl_audit.arrow import numpy_column, pylist_array, read_parquet, string_runs_array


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


_KINDS = {
    "int64": (pa.int64(), st.integers(-(2**63), 2**63 - 1)),
    "int32": (pa.int32(), st.integers(-(2**31), 2**31 - 1)),
    "float64": (pa.float64(), st.floats(allow_nan=True, allow_infinity=True)),
    "bool": (pa.bool_(), st.booleans()),
    "string": (pa.string(), st.text(max_size=12)),
    "timestamp": (pa.timestamp("ns", tz="UTC"), st.integers(-(2**63), 2**63 - 1)),
}


@settings(deadline=None, max_examples=60)
@given(st.sampled_from(["int64", "int32", "float64", "bool", "string"]), st.data())
def test_numpy_column_is_to_numpy(name: str, data: st.DataObject) -> None:
    """Chunked columns (sliced chunks included), with and without nulls, give the numpy
    array ``to_numpy(zero_copy_only=False)`` gives: the same dtype and values (NaN where
    a float is NaN)."""
    kind, values = _KINDS[name]
    chunks = data.draw(st.lists(st.lists(st.one_of(st.none(), values), max_size=20), max_size=4))
    start = data.draw(st.integers(0, 3))
    arrays = [pa.array(c, type=kind)[start:] for c in chunks]
    column = pa.chunked_array(arrays, type=kind)
    got, want = numpy_column(column), column.to_numpy(zero_copy_only=False)
    assert got.dtype == want.dtype
    assert got.shape == want.shape
    if got.dtype.kind == "f":
        np.testing.assert_array_equal(got, want)  # NaN == NaN here
    else:
        assert got.tolist() == want.tolist()
    assert got.flags.writeable


def test_read_back_imports_no_pandas(tmp_path: Path) -> None:
    """Writing a table of numbers, bools and strings and reading it back as numpy does not
    import pandas (0.35-0.55 s of a report's start-up) or pyarrow.compute (0.09 s)."""
    import subprocess
    import sys

    code = (
        "import sys, numpy as np, pyarrow as pa, pyarrow.parquet as pq\n"
        "from erl_audit.arrow import arrow_array, pylist_array, numpy_column, read_parquet\n"
        "t = pa.table({'x': arrow_array(np.arange(3.0)), 'b': arrow_array(np.ones(3, bool)),\n"
        "              's': pylist_array(['a', 'é', 'a'], pa.string())})\n"
        f"pq.write_table(t, {str(tmp_path / 't.parquet')!r})\n"
        f"back = read_parquet({str(tmp_path / 't.parquet')!r})\n"
        "x, b, s = (numpy_column(back.column(n)) for n in ('x', 'b', 's'))\n"
        "assert x.tolist() == [0.0, 1.0, 2.0] and b.tolist() == [True] * 3\n"
        "assert s.dtype == object and s.tolist() == ['a', 'é', 'a']\n"
        "print('pandas' in sys.modules, 'pyarrow.compute' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False False"


@pytest.mark.parametrize("columns", [None, ["s"], ["x", "s"]])
def test_read_parquet_is_read_table(tmp_path: Path, columns: list[str] | None) -> None:
    """A whole file or some of its columns read as ``pq.read_table`` reads them, with the
    schema's metadata."""
    import pyarrow.parquet as pq

    table = pa.table({"x": [1.5, None, 3.0], "s": ["a", "b", None]}).replace_schema_metadata(
        {"k": "v"}
    )
    pq.write_table(table, tmp_path / "t.parquet", row_group_size=2)
    got = read_parquet(tmp_path / "t.parquet", columns)
    want = pq.read_table(tmp_path / "t.parquet", columns=columns)
    assert got.equals(want, check_metadata=True)
    assert got.column_names == (columns or ["x", "s"])


@settings(deadline=None, max_examples=40)
@given(st.lists(st.sampled_from(["gnss", "lidar", "", "grün"]), max_size=50), st.integers(1, 7))
def test_strings_read_as_dictionary_expand_to_the_plain_strings(
    values: list[str], row_group: int
) -> None:
    """A string column read back as the dictionaries Parquet stores (one a row group)
    expands to the strings ``to_numpy`` gives of the plain column."""
    import io

    import pyarrow.parquet as pq

    buf = io.BytesIO()
    pq.write_table(
        pa.table({"s": pa.array(values, type=pa.string())}), buf, row_group_size=row_group
    )
    buf.seek(0)
    coded = read_parquet(buf, strings_as_dictionary=True)
    buf.seek(0)
    plain = read_parquet(buf)
    assert pa.types.is_dictionary(coded.column("s").type)
    got, want = numpy_column(coded.column("s")), plain.column("s").to_numpy(zero_copy_only=False)
    assert got.dtype == want.dtype == object
    assert got.tolist() == want.tolist() == values
