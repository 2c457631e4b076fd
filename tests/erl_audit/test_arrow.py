"""Arrow arrays built from numpy buffers against pyarrow's own conversion."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from erl_audit.arrow import arrow_from_values, numpy_column, read_parquet, string_runs_array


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


_KINDS = {
    "int64": (pa.int64(), st.integers(-(2**63), 2**63 - 1)),
    "int32": (pa.int32(), st.integers(-(2**31), 2**31 - 1)),
    "float64": (pa.float64(), st.floats(allow_nan=True, allow_infinity=True)),
    "bool": (pa.bool_(), st.booleans()),
    "string": (pa.string(), st.text(max_size=12)),
    "timestamp": (pa.timestamp("ns", tz="UTC"), st.integers(-(2**63), 2**63 - 1)),
}


@settings(deadline=None, max_examples=60)
@given(st.sampled_from(sorted(_KINDS)), st.data())
def test_arrow_from_values_is_pa_array(name: str, data: st.DataObject) -> None:
    """Columns with and without nulls (None), of every kind the fleet tables hold, give the
    array ``pa.array`` gives, nulls in the same slots."""
    kind, values = _KINDS[name]
    got_values = data.draw(st.lists(st.one_of(st.none(), values), max_size=40))
    got = arrow_from_values(got_values, kind)
    want = pa.array(got_values, type=kind)
    assert got.type == kind
    assert got.null_count == want.null_count
    assert got.is_null().equals(want.is_null())
    assert _nan_marked(got.to_pylist()) == _nan_marked(want.to_pylist())
    assert _parquet_bytes(got) == _parquet_bytes(want)  # the fleet tables' files


def _nan_marked(values: list[object]) -> list[object]:
    return ["NaN" if isinstance(v, float) and v != v else v for v in values]


def _parquet_bytes(column: pa.Array) -> bytes:
    import io

    import pyarrow.parquet as pq

    buf = io.BytesIO()
    pq.write_table(pa.table({"c": column}), buf)
    return buf.getvalue()


@pytest.mark.parametrize(
    ("values", "kind"),
    [
        ([2**31], pa.int32()),  # out of range: pa.array's OverflowError / ArrowInvalid
        ([1e300], pa.int64()),  # a float in an integer column
        ([2**53 + 1], pa.float64()),  # an int in a float column: pa.array's conversion
        ([1, "a"], pa.string()),
    ],
)
def test_arrow_from_values_leaves_conversions_to_pa_array(
    values: list[object], kind: pa.DataType
) -> None:
    """A value not exactly of the column's Python type is pa.array's to convert or refuse:
    the same error type, or the same array."""
    try:
        want: object = pa.array(values, type=kind)
    except (OverflowError, ValueError, TypeError) as err:
        with pytest.raises(type(err)):
            arrow_from_values(values, kind)
        return
    assert arrow_from_values(values, kind).equals(want)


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
    import pandas (0.35-0.55 s of a report's start-up)."""
    import subprocess
    import sys

    code = (
        "import sys, numpy as np, pyarrow as pa, pyarrow.parquet as pq\n"
        "from erl_audit.arrow import arrow_array, arrow_from_values, numpy_column, read_parquet\n"
        "t = pa.table({'x': arrow_array(np.arange(3.0)), 'b': arrow_array(np.ones(3, bool)),\n"
        "              's': arrow_from_values(['a', None, 'c'], pa.string())})\n"
        f"pq.write_table(t, {str(tmp_path / 't.parquet')!r})\n"
        f"back = read_parquet({str(tmp_path / 't.parquet')!r})\n"
        "cols = [numpy_column(back.column(n)) for n in ('x', 'b')]\n"
        "assert cols[0].tolist() == [0.0, 1.0, 2.0] and cols[1].tolist() == [True] * 3\n"
        "print('pandas' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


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
