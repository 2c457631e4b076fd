"""Table cells and the log clock of the report's narrative and figures, over the wording
engine's formatter (:mod:`erl_audit.wording`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from erl_audit.model import Table
from erl_audit.wording import fmt_num, fmt_utc, seconds

F64 = npt.NDArray[np.float64]


def _f(v: float | None, digits: int = 1, unit: str = "") -> str:
    """A table cell: the wording engine's number (so the page agrees with audit.json and the
    sentences), a narrow no-break space and the unit."""
    if v is None or not math.isfinite(v):
        return "n/a"
    s = fmt_num(v, digits)
    return f"{s}\u202f{unit}" if unit else s


def _signed(v: float | None, digits: int = 1, unit: str = "m") -> str:
    if v is None or not math.isfinite(v):
        return "n/a"
    return ("+" if v > 0 else "") + _f(v, digits, unit)


@dataclass(frozen=True)
class _Clock:
    start_ns: int

    def s(self, t_ns: int) -> float:
        return seconds(t_ns, self.start_ns)

    def label(self, t_ns: int) -> str:
        return _f(self.s(t_ns), 1, "s")

    def both(self, t_ns: int) -> str:
        return f"{self.label(t_ns)} ({fmt_utc(t_ns, short=True)})"

    def arr(self, t_ns: npt.NDArray[np.int64]) -> F64:
        return (t_ns - self.start_ns).astype(np.float64) / 1e9


def _col(tl: Table, name: str, n: int) -> F64:
    v = tl.get(name)
    if v is None:
        return np.full(n, np.nan)
    return np.asarray(v, dtype=np.float64)


def _tick_at(tl: Table, t_ns: int) -> int:
    i = int(np.searchsorted(tl.t_ns, t_ns, side="right")) - 1
    return min(max(i, 0), len(tl) - 1)
