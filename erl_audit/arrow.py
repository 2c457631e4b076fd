"""Arrow arrays from numpy buffers, for every Parquet artifact the core writes."""

from __future__ import annotations

from typing import Any

import numpy as np
import pyarrow as pa

__all__ = ["arrow_array", "pylist_array", "string_runs_array"]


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
