"""Partial JSON decoding: only the fields a decoder needs, with orjson's verdict kept.

A ``msgspec`` decoder typed with the few fields a channel decoder reads skips everything
else without building Python objects for it, several times faster than a full parse. It is
used only where its answer is provably the one of ``orjson.loads`` followed by the
decoder's walk over the parsed dicts; every other payload goes to the full parse:

- msgspec validates the JSON syntax of what it skips (numbers, literals, escapes, control
  characters in strings, trailing data, surrogates in ``\\u`` escapes) as orjson does, and
  keeps the last of duplicated keys as orjson does; what it does not check in skipped
  values -- invalid UTF-8, a number that overflows a double (orjson rejects it), nesting
  deeper than orjson's 1,024 levels -- is screened here in the raw bytes (:func:`safe`):
  payloads that are not ASCII, that hold a run of 19 or more digits or a number with an
  exponent of 3 or more characters (sign included), or (where msgspec's depth limit is not below orjson's)
  1,000 or more brackets, are not decoded partially. Below 19 digits every integer is an
  int64, so the values msgspec gives are those orjson gives.
- the msgspec types name the canonical layout only (required keys, exact types): a payload
  that does not fit fails msgspec's validation and is parsed in full.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any, TypeVar

import msgspec

__all__ = ["decode_partial", "safe"]

_T = TypeVar("_T")

# digits, '.' and signs -> '0', e/E -> 'e', what may precede a number -> ' ', everything
# else -> 'a': a number stands out as ' ' '0'... ['e' '0'...]
_TABLE = bytearray(b"a" * 256)
for _c in b"0123456789.+-":
    _TABLE[_c] = ord("0")
for _c in b"eE":
    _TABLE[_c] = ord("e")
for _c in b" \t\r\n:,[":
    _TABLE[_c] = ord(" ")
_TRANSLATE = bytes(_TABLE)
_LONG_RUN = b"0" * 19
_EXPONENT = b"e000"  # also an exponent sign and 2 digits: a few harmless false alarms
#: msgspec counts nesting against the interpreter's recursion limit, below orjson's 1,024
#: on CPython 3.11 with the default limit; elsewhere the brackets are counted.
_DEPTH_SAFE = sys.version_info < (3, 12)
_MAX_BRACKETS = 1000


def _big_exponent(tr: bytes) -> bool:
    """A number token (a delimiter or the start, then a mantissa) with an exponent of 3+
    characters in translated text (see _TABLE). Searched from the end: ``rfind`` skips
    through this text faster than ``find`` (it meets a rare 'e' first, not a '0')."""
    i = tr.rfind(_EXPONENT)
    while i >= 0:
        j = i - 1
        while j >= 0 and tr[j] == 0x30:  # '0'
            j -= 1
        if j < i - 1 and (j < 0 or tr[j] == 0x20):  # ' '
            return True
        i = tr.rfind(_EXPONENT, 0, i + len(_EXPONENT) - 1)  # those starting before i
    return False


def _safe_one(p: bytes, count: bool) -> bool:
    if not p.isascii():
        return False
    tr = p.translate(_TRANSLATE)
    if _LONG_RUN in tr or _big_exponent(tr):
        return False
    return count or p.count(b"[") + p.count(b"{") < _MAX_BRACKETS


def safe(payloads: list[bytes]) -> list[bool]:
    """Per payload: may it be decoded partially (see the module doc)?"""
    count = _DEPTH_SAFE and sys.getrecursionlimit() <= 1024
    return [_safe_one(p, count) for p in payloads]


def decode_partial(
    decode: Callable[[bytes], _T], payloads: list[bytes]
) -> tuple[list[_T | None], list[int]]:
    """``decode`` (a msgspec decoder's ``decode``) of each payload that :func:`safe` lets
    through and that fits its types; returns (results with None at the others, the indexes
    of the others, which need the full parse)."""
    out: list[_T | None] = []
    rest: list[int] = []
    for i, (p, ok) in enumerate(zip(payloads, safe(payloads), strict=True)):
        r: Any = None
        if ok:
            try:
                r = decode(p)
            except (msgspec.DecodeError, RecursionError):
                r = None
        if r is None:
            rest.append(i)
        out.append(r)
    return out, rest
