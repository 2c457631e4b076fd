"""Arrow arrays from numpy buffers, for every Parquet artifact the core writes."""

from __future__ import annotations

from collections.abc import Sequence
from os import PathLike
from typing import IO, Any

import numpy as np
import pyarrow as pa

__all__ = ["arrow_array", "numpy_column", "pylist_array", "read_parquet", "string_runs_array"]


def read_parquet(
    source: str | PathLike[str] | IO[bytes],
    columns: Sequence[str] | None = None,
    *,
    strings_as_dictionary: bool = False,
) -> pa.Table:
    """The table of one Parquet file (``columns`` of it, or all), as ``pq.read_table`` reads
    it. Through ``pq.ParquetFile``: ``pq.read_table`` imports ``pyarrow.dataset``, whose
    import pulls in pandas (0.35-0.55 s) though no artifact needs it.

    ``strings_as_dictionary``: string columns come as the dictionary arrays they are stored
    as (each distinct string once a row group), for :func:`numpy_column` to expand: a
    1-hour log's evidence reads in 0.07 s CPU instead of 0.17 s."""
    import pyarrow.parquet as pq

    wanted = list(columns) if columns is not None else None
    with pq.ParquetFile(source) as f:
        if not strings_as_dictionary:
            return f.read(columns=wanted)
        strings = [c.name for c in f.schema_arrow if _is_text(c.type)]
    if hasattr(source, "seek"):
        source.seek(0)
    with pq.ParquetFile(source, read_dictionary=strings) as f:
        return f.read(columns=wanted)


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
        got = _string_array(v.tolist(), None)
        if got is not None:
            return got
    return pa.array(v)


def _validity(null: np.ndarray) -> pa.Buffer | None:
    """The validity bitmap of a column whose rows ``null`` are nulls (none if no row is)."""
    if not null.any():
        return None
    return pa.py_buffer(np.packbits(~null, bitorder="little"))


def _string_array(strings: list[str], validity: pa.Buffer | None) -> pa.Array | None:
    """A string array of ``strings`` (None if its bytes overflow 32-bit offsets)."""
    encoded = [x.encode() for x in strings]
    ends = np.cumsum([len(b) for b in encoded], dtype=np.int64)
    if len(ends) and ends[-1] >= 2**31:
        return None
    offsets = np.concatenate([[0], ends]).astype(np.int32)
    data = pa.py_buffer(b"".join(encoded))
    return pa.Array.from_buffers(pa.string(), len(strings), [validity, pa.py_buffer(offsets), data])


_INT_TYPES = {
    pa.int8(): np.int8,
    pa.int16(): np.int16,
    pa.int32(): np.int32,
    pa.int64(): np.int64,
}


def _numpy_dtype(t: pa.DataType) -> Any:
    if pa.types.is_timestamp(t):
        return np.int64
    return _INT_TYPES.get(t)


def pylist_array(values: list[Any], t: pa.DataType) -> pa.Array:
    """``pa.array(values, type=t)`` for a list of Python values (None: a null), built from
    numpy buffers for strings, bools, float64, integers and timestamps of plain values in
    range: the same array, without the pandas import of ``pa.array``'s first call. Anything
    else (another type, a value of another kind, an integer out of range) goes through
    ``pa.array``, which converts it or raises its own error."""
    null = np.fromiter((v is None for v in values), dtype=bool, count=len(values))
    present = [v for v in values if v is not None]
    validity = _validity(null)
    n = len(values)
    if t == pa.string() and all(type(v) is str for v in present):
        got = _string_array([v if v is not None else "" for v in values], validity)
        if got is not None:
            return got
    elif t == pa.bool_() and all(isinstance(v, bool | np.bool_) for v in present):
        bits = np.packbits(np.array([bool(v) for v in values], dtype=bool), bitorder="little")
        return pa.Array.from_buffers(t, n, [validity, pa.py_buffer(bits)])
    elif t == pa.float64() and all(
        isinstance(v, float) or (type(v) is int and abs(v) <= 2**53) for v in present
    ):
        data = np.array([0.0 if v is None else float(v) for v in values], dtype=np.float64)
        return pa.Array.from_buffers(t, n, [validity, pa.py_buffer(data)])
    elif (dt := _numpy_dtype(t)) is not None:
        info = np.iinfo(dt)
        if all(type(v) is int and info.min <= v <= info.max for v in present):
            data = np.array([0 if v is None else v for v in values], dtype=dt)
            return pa.Array.from_buffers(t, n, [validity, pa.py_buffer(data)])
    return pa.array(values, type=t)


def string_runs_array(values: Any) -> pa.Array:
    """The Arrow string array of ``values`` (an object or str array, each element as ``str``
    gives it), built from its runs of equal neighbours: one string per run is encoded and
    repeated over its run's rows, the offsets are the cumulative sum of each row's run's
    byte length. The same array as :func:`arrow_array` of ``values.astype(str)``, without
    a fixed-width copy or a bytes object per row: for long columns of few values (a series
    name, a phase)."""
    v = np.asarray(values)
    n = len(v)
    if not n:
        return arrow_array(np.zeros(0, dtype="<U1"))
    head = np.ones(n, dtype=bool)
    head[1:] = v[1:] != v[:-1]
    encoded = [x.encode() for x in v[head].astype(str).tolist()]
    run_rows = np.diff(np.append(np.flatnonzero(head), n))
    ends = np.cumsum(np.repeat(np.array([len(b) for b in encoded], dtype=np.int64), run_rows))
    if ends[-1] >= 2**31:
        return pa.array(v.astype(str))
    offsets = np.empty(n + 1, dtype=np.int32)
    offsets[0] = 0
    offsets[1:] = ends
    data = b"".join(b * k for b, k in zip(encoded, run_rows.tolist(), strict=True))
    return pa.Array.from_buffers(pa.string(), n, [None, pa.py_buffer(offsets), pa.py_buffer(data)])


def numpy_column(column: pa.Array | pa.ChunkedArray) -> np.ndarray:
    """The numpy array ``column.to_numpy(zero_copy_only=False)`` gives, built from its
    buffers: the inverse of :func:`arrow_array`, for the artifacts read back.

    Numbers and bools without nulls come out as their dtype, strings as an object array of
    ``str``; anything else (nulls, other types) goes through ``to_numpy``. Like ``pa.array``,
    ``to_numpy`` imports pandas on first use (0.35-0.55 s of every report's start-up).
    """
    chunks = column.chunks if isinstance(column, pa.ChunkedArray) else [column]
    kind = column.type
    if pa.types.is_dictionary(kind) and _is_text(kind.value_type):
        kind = kind.value_type  # expanded below: one str a distinct value of a chunk
    if not all(c.null_count == 0 for c in chunks) or not (
        pa.types.is_integer(kind)
        or pa.types.is_floating(kind)
        or pa.types.is_boolean(kind)
        or _is_text(kind)
    ):
        return column.to_numpy(zero_copy_only=False)  # type: ignore[no-any-return]
    parts = [_chunk_values(c) for c in chunks]
    if not parts:
        return column.to_numpy(zero_copy_only=False)  # type: ignore[no-any-return]
    return np.concatenate(parts) if len(parts) > 1 else parts[0].copy()


def _is_text(kind: pa.DataType) -> bool:
    return bool(pa.types.is_string(kind) or pa.types.is_large_string(kind))


def _chunk_values(chunk: pa.Array) -> np.ndarray:
    n, off = len(chunk), chunk.offset
    if pa.types.is_dictionary(chunk.type):
        words = np.array(chunk.dictionary.to_pylist(), dtype=object)
        return words[_chunk_values(chunk.indices)]  # type: ignore[no-any-return]
    if pa.types.is_boolean(chunk.type):
        bits = np.frombuffer(chunk.buffers()[1], dtype=np.uint8)
        return np.unpackbits(bits, count=off + n, bitorder="little")[off:].astype(bool)
    if _is_text(chunk.type):
        # (not dictionary_encode: it imports pyarrow.compute, ~0.09 s, and takes longer)
        return np.array(chunk.to_pylist(), dtype=object)
    dtype = np.dtype(chunk.type.to_pandas_dtype())
    return np.frombuffer(chunk.buffers()[1], dtype=dtype, count=n, offset=off * dtype.itemsize)
