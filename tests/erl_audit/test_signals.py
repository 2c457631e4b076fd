"""The signal view (erl_audit/signals.py): which signal group is audited, by one rule, and
its phase and freshness at any time — on hand-made SPaT tables."""

from __future__ import annotations

import numpy as np
import pytest

from erl_audit.config import AuditConfig
from erl_audit.model import StopBar, Table
from erl_audit.result import SignalChoice
from erl_audit.signals import choose_group, signal_view
from tests.erl_audit.conftest import NS, T0

CFG = AuditConfig()


def _spat(groups: list[int], phases: list[str], t_s: list[float]) -> Table:
    return Table(
        {
            "t_ns": T0 + np.round(np.array(t_s) * NS).astype(np.int64),
            "signal_group": np.array(groups, dtype=np.int64),
            "phase": np.array(phases),
        }
    )


@pytest.mark.parametrize(
    ("groups", "bar_group", "configured", "expected"),
    [
        ([1, 2], 2, -1, SignalChoice(2, "stop_bar")),  # the bar names it
        ([1, 2], None, 1, SignalChoice(1, "configured")),
        ([4, 4], None, -1, SignalChoice(4, "only_group")),
        ([1, 2], None, -1, SignalChoice(None, "unresolved")),  # never "the most common"
    ],
)
def test_one_rule_for_the_audited_group(
    groups: list[int], bar_group: int | None, configured: int, expected: SignalChoice
) -> None:
    spat = _spat(groups, ["red"] * len(groups), [0.0, 1.0])
    bar = StopBar(100.0, bar_group, 1, "bar")
    assert choose_group(spat, bar, CFG.with_values(signal_group=configured)) == expected


def test_no_spat() -> None:
    assert choose_group(None, StopBar(100.0, 3, 1, "b"), CFG) == SignalChoice(3, "no_spat")
    v = signal_view(None, None, CFG)
    assert v.phase_at(np.array([T0])).tolist() == ["unknown"]
    assert v.fresh_at(np.array([T0])).tolist() == [False]


def test_phase_and_freshness_at_any_time() -> None:
    # group 1: red at 0 s, green at 4 s, then silent; group 2 (not audited) green at 1 s
    spat = _spat([1, 2, 1], ["red", "green", "green"], [0.0, 1.0, 4.0])
    v = signal_view(spat, StopBar(100.0, 1, 1, "bar"), CFG)
    t = T0 + np.round(np.array([-1.0, 0.0, 1.5, 2.0, 2.5, 4.0, 6.0, 6.5]) * NS).astype(np.int64)
    assert v.phase_at(t).tolist() == [
        "unknown", "red", "red", "red", "red", "green", "green", "green",
    ]  # fmt: skip
    # stale after 2 s (stale_after_s): age 2.0 s is still fresh, 2.5 s is not
    assert v.fresh_at(t).tolist() == [False, True, True, True, False, True, True, False]
    assert v.fresh_phase_at_one(int(t[4])) == "unknown"
    assert v.fresh_phase_at_one(int(t[6])) == "green"


def test_unresolved_group_has_no_phase_but_its_stream_ages() -> None:
    spat = _spat([1, 2], ["red", "green"], [0.0, 1.0])
    v = signal_view(spat, StopBar(100.0, None, 1, "bar"), CFG)
    assert v.group is None and v.rows is None
    assert v.phase_at(np.array([T0 + 2 * NS])).tolist() == ["unknown"]
    assert v.stream_t_ns.tolist() == [T0, T0 + NS]


def test_views_of_one_group_share_its_rows() -> None:
    """Approaches auditing the same group share one copy of its rows (the table is taken
    once per audit); another group gets its own, and the rows are that group's only."""
    spat = _spat([1, 2, 1, 2], ["red", "green", "green", "red"], [0.0, 1.0, 2.0, 3.0])
    shared: dict[int, Table] = {}
    a = signal_view(spat, StopBar(100.0, 1, 1, "a"), CFG, shared)
    b = signal_view(spat, StopBar(300.0, 1, 1, "b"), CFG, shared)
    c = signal_view(spat, StopBar(500.0, 2, 1, "c"), CFG, shared)
    assert a.rows is b.rows and a.rows is not c.rows
    assert a.rows is not None and c.rows is not None
    assert a.rows["phase"].tolist() == ["red", "green"]
    assert c.rows["phase"].tolist() == ["green", "red"]
    assert sorted(shared) == [1, 2]
