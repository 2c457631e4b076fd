"""Number, time and clock formatting shared by the report's narrative and figures."""

from __future__ import annotations

import datetime as dt
import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from erl_audit.model import Table
from erl_audit.plausibility import boot_clock
from erl_audit.wording import fmt_num

F64 = npt.NDArray[np.float64]


def _utc(t_ns: int) -> str:
    if boot_clock(t_ns):  # no wall time: never a 1970 date
        return f"boot clock +{t_ns / 1e9:.3f} s"
    t = dt.datetime.fromtimestamp(t_ns // 1_000_000_000, tz=dt.UTC)
    ms = (t_ns % 1_000_000_000) // 1_000_000
    return t.strftime("%Y-%m-%d %H:%M:%S") + f".{ms:03d} UTC"


def _utc_short(t_ns: int, suffix: str = " UTC") -> str:
    if boot_clock(t_ns):
        return f"boot +{t_ns / 1e9:.3f} s"
    t = dt.datetime.fromtimestamp(t_ns // 1_000_000_000, tz=dt.UTC)
    ms = (t_ns % 1_000_000_000) // 1_000_000
    return t.strftime("%H:%M:%S") + f".{ms:03d}{suffix}"


def _f(v: float | None, digits: int = 1, unit: str = "") -> str:
    if v is None or not math.isfinite(v):
        return "n/a"
    s = fmt_num(v, digits)  # the wording engine's rounding: the page agrees with audit.json
    if s.startswith("-") and float(s) == 0:
        s = s[1:]
    return f"{s}\u202f{unit}" if unit else s


def _compared(v: float, threshold: float, digits: int = 2) -> str:
    """``v`` with at least ``digits`` decimals and as many more as it takes for the shown
    number to compare with ``threshold`` as ``v`` does (0.4497 < 0.45 shows "0.4497",
    never "0.45")."""
    if not math.isfinite(v):
        return "n/a"
    for d in range(digits, 10):
        shown = float(f"{v:.{d}f}")
        if (shown < threshold) == (v < threshold) and (shown > threshold) == (v > threshold):
            return f"{v:.{d}f}"
    return repr(v)


def _signed(v: float | None, digits: int = 1, unit: str = "m") -> str:
    if v is None or not math.isfinite(v):
        return "n/a"
    return ("+" if v > 0 else "") + _f(v, digits, unit)


@dataclass(frozen=True)
class _Clock:
    start_ns: int

    def s(self, t_ns: int) -> float:
        return (int(t_ns) - self.start_ns) / 1e9

    def label(self, t_ns: int) -> str:
        return _f(self.s(t_ns), 1, "s")

    def both(self, t_ns: int) -> str:
        return f"{self.label(t_ns)} ({_utc_short(t_ns)})"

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


def _fmtv(v: object) -> str:
    if isinstance(v, float):
        return f"{v:.3g}" if abs(v) < 1e4 else f"{v:.0f}"
    return str(v)
