"""The one number formatter (DESIGN §5), below every module that words something: the
wording engine (:mod:`erl_audit.wording`) builds its sentences with it, and the data-quality
messages of the model and the plausibility checks use it too, so no shown number anywhere
contradicts the comparison it supports.

The rule: a value shown next to a threshold gets as many decimals as it takes for the two
shown numbers, parsed back, to compare as the exact values do (τ = 0.4497 beside τ_safe 0.45
is "0.4497", never "0.450"). Rounding is half away from zero on the shortest decimal form of
the float (0.25 → "0.3", 2.675 → "2.68"), as a person rounds.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from decimal import ROUND_HALF_UP, Context, Decimal

#: the most decimals the formatter tries before falling back to the float's exact repr
MAX_DECIMALS = 15

#: enough digits for any float at MAX_DECIMALS (1.8e308 has 309 integer digits)
_DECIMAL = Context(prec=400)


def _round(v: float, decimals: int) -> str:
    """``v`` with ``decimals`` decimals, rounded half away from zero on its shortest repr."""
    q = Decimal(repr(float(v))).quantize(
        Decimal(1).scaleb(-decimals), rounding=ROUND_HALF_UP, context=_DECIMAL
    )
    s = f"{q:f}"
    return "0" + s[2:] if s.startswith("-0") and Decimal(s) == 0 else s


def _sign(x: float) -> int:
    return (x > 0) - (x < 0)


def _trim(s: str) -> str:
    """Trailing zeros off a decimal string (its value unchanged): "0.4500" → "0.45"."""
    if "." not in s or "e" in s.lower():
        return s
    s = s.rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def decimals_for(value: float, others: Iterable[float], digits: int = 2) -> int | None:
    """The fewest decimals ≥ ``digits`` at which ``value`` and each of ``others``, rounded,
    order as the exact values do (None: not within :data:`MAX_DECIMALS`)."""
    refs = [float(o) for o in others if math.isfinite(o)]
    for d in range(max(digits, 0), MAX_DECIMALS + 1):
        sv = float(_round(value, d))
        if all(_sign(sv - float(_round(r, d))) == _sign(value - r) for r in refs):
            return d
    return None


def fmt_num(value: float | None, digits: int = 2, against: Iterable[float] = ()) -> str:
    """A number for a person: ``digits`` decimals, or more when that is needed so that the
    shown value compares with each of ``against`` (shown with :func:`fmt_threshold` at the
    same precision) as the exact values do. NaN or None: "n/a"; ±inf: "∞"."""
    if value is None or math.isnan(value):
        return "n/a"
    if math.isinf(value):
        return "∞" if value > 0 else "−∞"
    d = decimals_for(value, against, digits)
    return _minus(repr(float(value)) if d is None else _round(value, d))


def _minus(s: str) -> str:
    """A negative number with the minus sign U+2212 ("−3.0"), as every shown number has."""
    return "−" + s[1:] if s.startswith("-") else s


def fmt_threshold(threshold: float, value: float | None = None, digits: int = 2) -> str:
    """A threshold shown beside ``value``: at the precision :func:`fmt_num` gives the value,
    trailing zeros trimmed (0.45, 5)."""
    if math.isinf(threshold) or math.isnan(threshold):
        return fmt_num(threshold)
    if value is None or not math.isfinite(value):
        return _minus(_trim(_round(threshold, max(digits, 0))))
    d = decimals_for(value, [threshold], digits)
    return _minus(repr(float(threshold)) if d is None else _trim(_round(threshold, d)))


def fmt_pair(value: float, threshold: float, digits: int = 2) -> tuple[str, str]:
    """``value`` and ``threshold`` as shown side by side (their comparison preserved)."""
    return fmt_num(value, digits, [threshold]), fmt_threshold(threshold, value, digits)


def fmt_pct(share: float, digits: int = 0, against: Iterable[float] = ()) -> str:
    """A share in [0, 1] as a percentage ("40 %"), with as many decimals as it takes for it to
    compare with each of ``against`` (shares too) as the exact values do."""
    if math.isnan(share):
        return "n/a"
    return f"{fmt_num(100.0 * share, digits, [100.0 * a for a in against])} %"


def fmt_signed(value: float | None, digits: int = 1, unit: str = "m") -> str:
    """A signed quantity ("+12.3 m", "−104.9 m")."""
    if value is None or math.isnan(value):
        return "n/a"
    s = fmt_num(abs(value), digits, [0.0])
    sign = "+" if value > 0 else "−" if value < 0 else ""
    return f"{sign}{s} {unit}".rstrip()


def fmt_m(value: float | None, digits: int = 1) -> str:
    return "n/a" if value is None else f"{fmt_num(value, digits)} m"


def fmt_positive(value: float, digits: int = 1) -> str:
    """A positive excess, never shown as 0 (it supports a "> " comparison)."""
    return fmt_num(value, digits, [0.0])


def fmt_value(v: object) -> str:
    """An evidence value for a person: a number to three significant digits and at least one
    decimal (so −104.9 stays −104.9, as the sentences show it; never in exponent form), a flag
    as yes/no, a missing value as n/a, anything else as it is."""
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if not isinstance(v, int | float):
        return str(v)
    if isinstance(v, int):
        return _minus(str(v))
    if not math.isfinite(v) or v == 0:
        return fmt_num(v, 0)
    d = min(max(2 - math.floor(math.log10(abs(v))), 1), MAX_DECIMALS)
    return _minus(_trim(_round(v, d)))


def fmt_exact(v: object) -> str:
    """A configuration or manifest value as it is (a float in its shortest exact decimal
    form, never rounded: the manifest is for reproducing the audit)."""
    if isinstance(v, bool) or not isinstance(v, float):
        return str(v)
    if not math.isfinite(v):
        return fmt_num(v)
    return _minus(_trim(f"{Decimal(repr(v)):f}"))


def count_words(n: int, word: str, many: str | None = None) -> str:
    """ "1 tick", "16 ticks", "1 stretch", "3 stretches": a count with its noun in number."""
    if n == 1:
        return f"1 {word}"
    return f"{n} {many if many is not None else word + 's'}"
