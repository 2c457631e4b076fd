"""The number formatter (erl_audit/numbers.py): the rule of DESIGN §5 (a shown number never
contradicts the comparison it supports), with hypothesis and on values chosen by hand."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from erl_audit import numbers as wd

finite = st.floats(allow_nan=False, allow_infinity=False)
#: values near the thresholds people read (τ, metres, seconds)
near = st.floats(min_value=-1e3, max_value=1e3, allow_nan=False)
digits = st.integers(min_value=0, max_value=4)


def num(shown: str) -> float:
    """A shown number read back (its minus sign is U+2212)."""
    return float(shown.replace("−", "-"))


@given(finite, finite, digits)
def test_shown_pair_orders_as_the_values_do(v: float, t: float, d: int) -> None:
    sv, stv = wd.fmt_pair(v, t, d)
    pv, pt = num(sv), num(stv)
    if v < t:
        assert pv < pt
    elif v > t:
        assert pv > pt
    else:
        assert pv == pt
    # ≤ and ≥ follow from the strict cases and equality
    assert (pv <= pt) == (v <= t)
    assert (pv >= pt) == (v >= t)


@given(finite, st.lists(finite, min_size=1, max_size=4), digits)
def test_a_value_orders_against_every_reference(v: float, refs: list[float], d: int) -> None:
    dec = wd.decimals_for(v, refs, d)
    if dec is None:  # beyond MAX_DECIMALS the value is shown exactly (its repr)
        assert num(wd.fmt_num(v, d, refs)) == v
        return
    shown = num(wd.fmt_num(v, d, refs))
    for r in refs:
        shown_r = num(wd.fmt_num(r, dec))  # each reference at the value's precision
        assert (shown > shown_r) == (v > r)
        assert (shown < shown_r) == (v < r)


@given(near, st.floats(min_value=-0.01, max_value=0.01), digits)
def test_values_close_to_their_threshold(t: float, eps: float, d: int) -> None:
    v = t + eps  # within rounding distance: the case that used to contradict
    sv, stv = wd.fmt_pair(v, t, d)
    assert (num(sv) < num(stv)) == (v < t)
    assert (num(sv) > num(stv)) == (v > t)


def test_huge_and_tiny_values_are_shown_exactly_enough() -> None:
    assert num(wd.fmt_num(1e300, 2, [1e300 * (1 + 1e-15)])) == 1e300
    assert num(wd.fmt_num(1e-300, 2, [0.0])) > 0.0


def test_rounding_is_half_away_from_zero_on_the_decimal_form() -> None:
    assert wd.fmt_num(0.25, 1) == "0.3"
    assert wd.fmt_num(0.75, 1) == "0.8"
    assert wd.fmt_num(2.675, 2) == "2.68"  # the float is 2.67499999…, written 2.675
    assert wd.fmt_num(-0.25, 1) == "−0.3"  # the minus sign, as every shown number
    assert wd.fmt_num(-0.001, 2) == "0.00"  # no "-0.00"
    assert wd.fmt_num(float("nan")) == "n/a" and wd.fmt_num(None) == "n/a"


def test_positive_excess_never_shows_as_zero() -> None:
    assert wd.fmt_positive(0.04) == "0.04"
    assert wd.fmt_positive(0.3) == "0.3"
    assert wd.fmt_signed(-104.9) == "−104.9 m"
    assert wd.fmt_signed(15.3) == "+15.3 m"


def test_percent_shares_that_differ_never_read_equal() -> None:
    assert wd.fmt_pct(0.4) == "40 %"
    assert wd.fmt_pct(0.401, 0, [0.404]) == "40.1 %"
    assert wd.fmt_pct(0.404, 0, [0.401]) == "40.4 %"


def test_counts_carry_their_noun_in_number() -> None:
    assert wd.count_words(1, "tick") == "1 tick"
    assert wd.count_words(16, "tick") == "16 ticks"
    assert wd.count_words(0, "tick") == "0 ticks"
    assert wd.count_words(1, "stretch", "stretches") == "1 stretch"
    assert wd.count_words(3, "stretch", "stretches") == "3 stretches"


def test_evidence_and_manifest_values() -> None:
    # evidence: three significant digits, at least one decimal (the sentence says −104.9 m)
    assert wd.fmt_value(-104.9) == "−104.9"
    assert wd.fmt_value(0.79850769) == "0.799"
    assert wd.fmt_value(12.0) == "12"
    assert wd.fmt_value(1.5e-5) == "0.000015"
    assert wd.fmt_value(7) == "7" and wd.fmt_value(True) == "yes" and wd.fmt_value(False) == "no"
    assert wd.fmt_value(None) == "n/a"  # a missing value, never Python's None
    # manifest and configuration: exact, never rounded, never in exponent form
    assert wd.fmt_exact(1e-5) == "0.00001"
    assert wd.fmt_exact(0.1) == "0.1"
    assert wd.fmt_exact(-2.5) == "−2.5"
    assert wd.fmt_exact(1800.0) == "1800"
