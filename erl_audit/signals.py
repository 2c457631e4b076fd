"""The signal view of an approach: which signal group is audited, its SPaT rows, and the
phase and freshness at any time — derived once, here, for the monitor, the metrics, the
findings and every report (DESIGN §1, §4).

The one rule for the audited group: the stop bar's signal group; else the group the
configuration names (``signal_group``); else the only group in the stream; else none
(unresolved: the stream's timing cannot be attributed to this bar, so its phase is
"unknown" and only its staleness counts).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from erl_audit.config import AuditConfig
from erl_audit.model import StopBar, Table
from erl_audit.result import GroupRule, SignalChoice

I64 = npt.NDArray[np.int64]
BoolA = npt.NDArray[np.bool_]
StrA = npt.NDArray[np.str_]
NS = 1_000_000_000


def choose_group(spat: Table | None, bar: StopBar | None, config: AuditConfig) -> SignalChoice:
    """The audited signal group of an approach to ``bar`` and the step of the rule that chose it."""
    rule: GroupRule
    if spat is None:
        return SignalChoice(
            bar.signal_group if bar is not None and bar.signal_group is not None else None,
            "no_spat",
        )
    if bar is not None and bar.signal_group is not None:
        return SignalChoice(bar.signal_group, "stop_bar")
    if config.signal_group >= 0:
        return SignalChoice(config.signal_group, "configured")
    groups = np.unique(spat["signal_group"])
    if len(groups) == 1:
        return SignalChoice(int(groups[0]), "only_group")
    rule = "unresolved"
    return SignalChoice(None, rule)


@dataclass(frozen=True)
class SignalView:
    """The audited group's SPaT of one approach. ``rows`` are that group's messages (empty
    when there is no SPaT or the group is unresolved); ``stream_t_ns`` are the times of every
    message the staleness is judged on (the group's, or the whole stream when unresolved)."""

    choice: SignalChoice
    rows: Table | None
    stream_t_ns: I64
    stale_after_ns: int

    @property
    def group(self) -> int | None:
        return self.choice.group

    def latest(self, t_ns: I64) -> I64:
        """Index into ``rows`` of the latest message at or before each time (−1: none)."""
        if self.rows is None or not len(self.rows):
            return np.full(len(t_ns), -1, dtype=np.int64)
        return np.searchsorted(self.rows.t_ns, t_ns, side="right").astype(np.int64) - 1

    def phase_at(self, t_ns: I64) -> StrA:
        """The phase per the latest message at each time ("unknown" before the first)."""
        idx = self.latest(t_ns)
        if self.rows is None or not len(self.rows):
            return np.full(len(t_ns), "unknown", dtype="<U7")
        ph = self.rows["phase"][np.clip(idx, 0, None)]
        return np.where(idx >= 0, ph, "unknown").astype("<U7")

    def fresh_at(self, t_ns: I64) -> BoolA:
        """Whether the latest message at each time is at most ``stale_after`` old."""
        idx = self.latest(t_ns)
        if self.rows is None or not len(self.rows):
            return np.zeros(len(t_ns), dtype=bool)
        age = t_ns - self.rows.t_ns[np.clip(idx, 0, None)]
        return np.asarray((idx >= 0) & (age <= self.stale_after_ns), dtype=bool)

    def fresh_phase_at(self, t_ns: I64) -> StrA:
        """The phase where the latest message is fresh, else "unknown": a stream that stopped
        says nothing about later. The one rule for red crossings (metrics and findings)."""
        return np.where(self.fresh_at(t_ns), self.phase_at(t_ns), "unknown").astype("<U7")

    def fresh_phase_at_one(self, t_ns: int) -> str:
        return str(self.fresh_phase_at(np.array([t_ns], dtype=np.int64))[0])


def signal_view(
    spat: Table | None,
    bar: StopBar | None,
    config: AuditConfig,
    group_rows: dict[int, Table] | None = None,
) -> SignalView:
    """The signal view of an approach to ``bar``. ``group_rows`` (group -> its SPaT rows),
    shared by the views of one audit, holds each group's rows once however many approaches
    audit it (views never modify their rows)."""
    choice = choose_group(spat, bar, config)
    stale = round(config.stale_after_s * NS)
    if spat is None:
        return SignalView(choice, None, np.zeros(0, dtype=np.int64), stale)
    if choice.group is None:
        return SignalView(choice, None, spat.t_ns, stale)
    cache: dict[int, Table] = {} if group_rows is None else group_rows
    rows = cache.get(choice.group)
    if rows is None:
        rows = cache[choice.group] = spat.take(spat["signal_group"] == choice.group)
    return SignalView(choice, rows, rows.t_ns, stale)
