"""Arrow arrays from numpy buffers, for every Parquet artifact the core writes."""

from __future__ import annotations

from typing import Any

import numpy as np
import pyarrow as pa

__all__ = ["arrow_array", "string_runs_array"]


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
