"""Arrow arrays from numpy buffers, for every Parquet artifact the core writes."""

from __future__ import annotations

from collections.abc import Sequence
from os import PathLike
from typing import IO, Any

import numpy as np
import pyarrow as pa

__all__ = ["arrow_array", "arrow_from_values", "numpy_column", "read_parquet", "string_runs_array"]


def arrow_from_values(values: Sequence[Any], kind: pa.DataType) -> pa.Array:
    """``pa.array(values, type=kind)`` for a list of Python values with ``None`` for nulls,
    built from buffers when every value is exactly of the column's Python type (``int`` in
    range for integers and timestamps, ``float``, ``bool``, ``str``); anything else, and any
    value ``pa.array`` would convert or refuse, goes through ``pa.array`` itself, so its
    conversions and errors are unchanged (and pandas is imported only then)."""
    present = [v for v in values if v is not None]
    nulls = len(values) - len(present)
    dtype: Any  # what numpy makes of the values, the nulls filled
    fill: Any
    if pa.types.is_boolean(kind) and all(type(v) is bool for v in present):
        dtype, fill = bool, False
    elif pa.types.is_string(kind) and all(type(v) is str for v in present):
        dtype, fill = str, ""
    elif pa.types.is_float64(kind) and all(type(v) is float for v in present):
        dtype, fill = np.float64, 0.0
    elif (pa.types.is_integer(kind) or pa.types.is_timestamp(kind)) and all(
        type(v) is int for v in present
    ):
        dtype = np.int64 if pa.types.is_timestamp(kind) else kind.to_pandas_dtype()
        info = np.iinfo(dtype)
        if present and not (info.min <= min(present) and max(present) <= info.max):
            return pa.array(values, type=kind)
        fill = 0
    else:
        return pa.array(values, type=kind)
    filled = [fill if v is None else v for v in values]
    dense = arrow_array(np.array(filled, dtype=dtype))
    validity = None
    if nulls:
        valid = np.array([v is not None for v in values], dtype=bool)
        validity = pa.py_buffer(np.packbits(valid, bitorder="little"))
    buffers = dense.buffers()
    return pa.Array.from_buffers(kind, len(values), [validity, *buffers[1:]], null_count=nulls)


def read_parquet(
    source: str | PathLike[str] | IO[bytes], columns: Sequence[str] | None = None
) -> pa.Table:
    """The table of one Parquet file (``columns`` of it, or all), as ``pq.read_table`` reads
    it. Through ``pq.ParquetFile``: ``pq.read_table`` imports ``pyarrow.dataset``, whose
    import pulls in pandas (0.35-0.55 s) though no artifact needs it."""
    import pyarrow.parquet as pq

    with pq.ParquetFile(source) as f:
        return f.read(columns=list(columns) if columns is not None else None)


def arrow_array(values: Any) -> pa.Array:
    """The Arrow array ``pa.array`` makes of a 1-D numpy array, built from its buffers.

    ``pa.array`` (and ``pa.table``) import pandas on first use to check for pandas types
    (~0.5 s of start-up); numbers, bools and strings are laid out here instead. Anything
    else goes through ``pa.array``.
    """
    v = np.asarray(values)
    n = len(v)
    if v.ndim == 1 and v.dtype.kind in "iuf":
        data = np.ascontiguousarray(v)
        return pa.Array.from_buffers(pa.from_numpy_dtype(v.dtype), n, [None, pa.py_buffer(data)])
    if v.ndim == 1 and v.dtype.kind == "b":
        bits = np.packbits(v, bitorder="little")
        return pa.Array.from_buffers(pa.bool_(), n, [None, pa.py_buffer(bits)])
    if v.ndim == 1 and v.dtype.kind == "U":
        encoded = [x.encode() for x in v.tolist()]
        ends = np.cumsum([len(b) for b in encoded], dtype=np.int64)
        if not len(ends) or ends[-1] < 2**31:
            offsets = np.concatenate([[0], ends]).astype(np.int32)
            return pa.Array.from_buffers(
                pa.string(), n, [None, pa.py_buffer(offsets), pa.py_buffer(b"".join(encoded))]
            )
    return pa.array(v)


def string_runs_array(values: Any) -> pa.Array:
    """The Arrow string array of ``values`` (an object or str array, each element as ``str``
    gives it), built from its runs of equal neighbours: one string per run is encoded, the
    rows take their run's code (a Dictionary array cast to plain strings). The same array
    as :func:`arrow_array` of ``values.astype(str)``, without a fixed-width copy or a bytes
    object per row: for long columns of few values (a series name, a phase)."""
    v = np.asarray(values)
    n = len(v)
    if not n:
        return arrow_array(np.zeros(0, dtype="<U1"))
    head = np.ones(n, dtype=bool)
    head[1:] = v[1:] != v[:-1]
    run_values = v[head].astype(str)
    uniq, code_of_run = np.unique(run_values, return_inverse=True)
    codes = code_of_run.astype(np.int32)[np.cumsum(head) - 1]
    dictionary = arrow_array(uniq)
    indices = arrow_array(codes)
    return pa.DictionaryArray.from_arrays(indices, dictionary).cast(pa.string())


def numpy_column(column: pa.Array | pa.ChunkedArray) -> np.ndarray:
    """The numpy array ``column.to_numpy(zero_copy_only=False)`` gives, built from its
    buffers: the inverse of :func:`arrow_array`, for the artifacts read back.

    Numbers and bools without nulls come out as their dtype, strings as an object array of
    ``str``; anything else (nulls, other types) goes through ``to_numpy``. Like ``pa.array``,
    ``to_numpy`` imports pandas on first use (0.35-0.55 s of every report's start-up).
    """
    chunks = column.chunks if isinstance(column, pa.ChunkedArray) else [column]
    kind = column.type
    if not all(c.null_count == 0 for c in chunks) or not (
        pa.types.is_integer(kind)
        or pa.types.is_floating(kind)
        or pa.types.is_boolean(kind)
        or pa.types.is_string(kind)
        or pa.types.is_large_string(kind)
    ):
        return column.to_numpy(zero_copy_only=False)  # type: ignore[no-any-return]
    parts = [_chunk_values(c) for c in chunks]
    if not parts:
        return column.to_numpy(zero_copy_only=False)  # type: ignore[no-any-return]
    return np.concatenate(parts) if len(parts) > 1 else parts[0].copy()


def _chunk_values(chunk: pa.Array) -> np.ndarray:
    n, off = len(chunk), chunk.offset
    if pa.types.is_boolean(chunk.type):
        bits = np.frombuffer(chunk.buffers()[1], dtype=np.uint8)
        return np.unpackbits(bits, count=off + n, bitorder="little")[off:].astype(bool)
    if pa.types.is_string(chunk.type) or pa.types.is_large_string(chunk.type):
        coded = chunk.dictionary_encode()
        words = np.array(coded.dictionary.to_pylist(), dtype=object)
        return words[_chunk_values(coded.indices)]  # type: ignore[no-any-return]
    dtype = np.dtype(chunk.type.to_pandas_dtype())
    return np.frombuffer(chunk.buffers()[1], dtype=dtype, count=n, offset=off * dtype.itemsize)
