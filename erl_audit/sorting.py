"""Sorted distinct values of a 1-D array, by one stable sort."""

from __future__ import annotations

from typing import TypeVar

import numpy as np
import numpy.typing as npt

__all__ = ["unique"]

G = TypeVar("G", bound=np.generic)


def unique(values: npt.NDArray[G]) -> npt.NDArray[G]:
    """``np.unique`` of a 1-D array of integers or bools: one stable sort and a neighbour
    comparison (floats are refused: which of 0.0 and -0.0 stays would depend on the sort).

    NumPy 2.3+'s ``np.unique`` puts the values in a hash set first and sorts the distinct
    ones: ~1 µs a value when most values are distinct (0.6-0.8 s for 720,000 int64
    timestamps on this project's machine, against ~10 ms for the sort). A stable sort of
    concatenated sorted parts is a merge of their runs. For few distinct values (signal
    groups) the hash set is the faster: keep ``np.unique`` there.
    """
    a = np.sort(np.asarray(values).ravel(), kind="stable")
    if a.dtype.kind not in "iub":
        raise TypeError(f"unique() sorts integers and bools, not {a.dtype}")
    if len(a) < 2:
        return a
    keep = np.empty(len(a), dtype=bool)
    keep[0] = True
    np.not_equal(a[1:], a[:-1], out=keep[1:])
    return a[keep]
