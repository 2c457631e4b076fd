"""Motion events of a drive, each derived once (DESIGN §6): its stops, the rest, and the
stop-bar crossing with the signal phase then (the one fresh-SPaT rule the ``ran_red``
metric and the ``recorded_hazard`` finding share)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from erl_audit.model import StopBar
from erl_audit.result import Stop
from erl_audit.signals import SignalView

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]
NS = 1_000_000_000


def _runs(flag: npt.NDArray[np.bool_]) -> list[tuple[int, int]]:
    """[i_start, i_stop) of each run of set flags."""
    f = np.concatenate([[False], flag, [False]]).astype(np.int8)
    d = np.diff(f)
    return list(zip(np.nonzero(d == 1)[0].tolist(), np.nonzero(d == -1)[0].tolist(), strict=True))


def position_at(t_q: I64, t_pos: I64, s_pos: F64) -> F64:
    """Positions interpolated at ``t_q`` (NaN without positions)."""
    if not len(t_pos):
        return np.full(len(t_q), np.nan)
    t0 = int(t_pos[0])
    return np.interp((t_q - t0) / NS, (t_pos - t0) / NS, s_pos)


def stops(t: I64, u: F64, rest_speed_mps: float, t_pos: I64, s_pos: F64) -> tuple[Stop, ...]:
    """Every halt (a run of samples with speed ≤ rest_speed), where it began."""
    runs = _runs(u <= rest_speed_mps)
    if not runs:
        return ()
    t_start = np.array([t[a] for a, _ in runs], dtype=np.int64)
    where = position_at(t_start, t_pos, s_pos)
    return tuple(
        Stop(
            int(t[a]),
            int(t[b - 1]),
            float(where[k]) if np.isfinite(where[k]) else None,
        )
        for k, (a, b) in enumerate(runs)
    )


@dataclass(frozen=True)
class Rest:
    """Where a drive came to rest (DESIGN §6): the last stop of the window from which it did
    not move again before the window ended (``stopped``), else where it was at the end."""

    t_ns: int
    stopped: bool


def rest(t: I64, u: F64, rest_speed_mps: float, t_end_ns: int) -> Rest:
    """The rest of a drive sampled at ``t`` with speeds ``u`` (a window that holds no sample
    rests nowhere in particular: its end). A stop short of the bar that the drive left again
    is a stop, not the rest."""
    if not len(t):
        return Rest(t_end_ns, False)
    if u[-1] > rest_speed_mps:
        return Rest(int(t[-1]), False)
    moving = np.nonzero(u > rest_speed_mps)[0]
    first = int(moving[-1]) + 1 if len(moving) else 0
    return Rest(int(t[first]), True)


def crossing_ns(t: I64, s: F64, bar: StopBar) -> int | None:
    """When the positions first reach the bar from before it (None: they never do, or were
    at or past it from the first sample: no crossing inside the window)."""
    hit = np.nonzero(s >= bar.s_m)[0]
    if not len(hit) or int(hit[0]) == 0:
        return None
    j = int(hit[0])
    frac = (bar.s_m - s[j - 1]) / (s[j] - s[j - 1]) if s[j] != s[j - 1] else 0.0
    return int(t[j - 1] + round(frac * (int(t[j]) - int(t[j - 1]))))


def crossing_phase(view: SignalView, t_ns: int | None) -> str | None:
    """The signal phase at a bar crossing per the fresh SPaT of the audited group ("unknown"
    when stale or unresolved; None: no crossing)."""
    return None if t_ns is None else view.fresh_phase_at_one(t_ns)
