"""erl_audit.model.Table: values derived once per table."""

from __future__ import annotations

import numpy as np
import pytest

from erl_audit import monitor
from erl_audit.model import Table


def test_derived_is_computed_once_per_table_and_key() -> None:
    calls: list[int] = []

    def make(t: Table) -> int:
        calls.append(len(t))
        return len(t) * 10

    a = Table({"t_ns": np.arange(3, dtype=np.int64)})
    b = a.take(np.array([0, 1]))
    assert a.derived("n", make) == 30
    assert a.derived("n", make) == 30
    assert b.derived("n", make) == 20  # another table: its own value
    assert calls == [3, 2]


def test_green_windows_shared_and_read_only() -> None:
    """Every approach to a group reads the same windows; no reader can change them. By
    hand: red (likely end 5 s), then green from 5 s (likely end 20 s): the red announces
    the window [5 s, open), the green dates its start from the red's announced end."""
    s = 1_000_000_000
    rows = Table(
        {
            "t_ns": np.array([0, 6 * s], dtype=np.int64),
            "phase": np.array(["red", "green"]),
            "likely_end_ns": np.array([5 * s, 20 * s], dtype=np.int64),
        }
    )
    g_s, g_e, cycle = monitor.green_windows(rows)
    assert g_s.tolist() == [5 * s, 5 * s]
    assert g_e.tolist() == [np.inf, 20 * s]
    assert cycle.tolist() == [1, 1]
    again = monitor.green_windows(rows)
    assert all(x is y for x, y in zip(again, (g_s, g_e, cycle), strict=True))
    with pytest.raises(ValueError):
        g_s[0] = 0.0
