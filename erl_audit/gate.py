"""Gate policies: turn the trust timeline into eco authority, per approach.

A policy is a function ``(tau, segment, config) -> eco`` over whole arrays: ``segment``
numbers the approach of every tick (non-decreasing), and the gate's state resets at each
new segment. Policies register in :data:`POLICIES`; ``AuditConfig.gate_policy`` names one.

- ``latch`` (the paper's): eco until the first tick with τ < τ_safe in the approach,
  fallback from then on.
- ``hysteresis`` (the paper's "online trust re-initialization"): fallback at τ < τ_safe,
  eco again once τ ≥ τ_restore has held for T_restore.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from erl_audit.config import AuditConfig

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]
BoolA = npt.NDArray[np.bool_]

GatePolicy = Callable[[F64, I64, "AuditConfig"], BoolA]


def last_index_where(flag: BoolA, segment: I64) -> I64:
    """For every tick, the index of the latest tick ≤ it in the same segment with ``flag``
    set, or −1."""
    n = len(flag)
    idx = np.where(flag, np.arange(n, dtype=np.int64), -1)
    last = np.maximum.accumulate(idx) if n else idx
    seg_start = segment_starts(segment)
    return np.where(last >= seg_start, last, -1)


def segment_starts(segment: I64) -> I64:
    """For every tick, the index of the first tick of its segment."""
    n = len(segment)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    new = np.ones(n, dtype=bool)
    new[1:] = segment[1:] != segment[:-1]
    starts = np.where(new, np.arange(n, dtype=np.int64), 0)
    return np.maximum.accumulate(starts)


def latch(tau: F64, segment: I64, config: AuditConfig) -> BoolA:
    below = tau < config.tau_safe
    return last_index_where(below, segment) < 0


def run_length(flag: BoolA, segment: I64) -> I64:
    """Length of the run of consecutive set flags ending at each tick (0 where unset),
    runs cut at segment boundaries."""
    n = len(flag)
    idx = np.arange(n, dtype=np.int64)
    breaks = ~flag
    last_break = last_index_where(breaks, segment)
    start = np.maximum(last_break + 1, segment_starts(segment))
    return np.where(flag, idx - start + 1, 0)


def hysteresis(tau: F64, segment: I64, config: AuditConfig) -> BoolA:
    below = tau < config.tau_safe
    # τ ≥ τ_restore held for T_restore: a run of ticks spanning T_restore, i.e. T/dt + 1 ticks
    need = round(config.t_restore_s / config.dt_s) + 1
    ready = run_length(tau >= config.tau_restore, segment) >= need
    # a restore-ready tick has τ ≥ τ_restore > τ_safe, so it is never also a revoking tick
    return last_index_where(below, segment) <= last_index_where(ready, segment)


POLICIES: dict[str, GatePolicy] = {"latch": latch, "hysteresis": hysteresis}
