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
  int64, so the values msgspec gives are those orjson gives. A batch is screened in one
  pass over its payloads joined (fewer, larger C calls), each keeping its own verdict.
- the msgspec types name the canonical layout only (required keys, exact types): a payload
  that does not fit fails msgspec's validation and is parsed in full.
"""

from __future__ import annotations

import sys
from bisect import bisect_right
from collections.abc import Callable
from itertools import accumulate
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


def _mantissa_before(tr: bytes, i: int) -> bool:
    """Is the exponent at ``i`` of translated text (see _TABLE) that of a number token (a
    delimiter or the start, then a mantissa)?"""
    j = i - 1
    while j >= 0 and tr[j] == 0x30:  # '0'
        j -= 1
    return j < i - 1 and (j < 0 or tr[j] == 0x20)  # ' '


def _flag(tr: bytes, ends: list[int], needle: bytes, ok: list[bool], exponent: bool) -> None:
    """``ok[k] = False`` for each payload k of joined translated text ``tr`` (``ends``: the
    offset after each payload's separator) that holds ``needle`` (as an exponent of a number
    token if ``exponent``). Searched from the end: ``rfind`` skips through this text faster
    than ``find`` (it meets a rare 'e' first, not a '0'); a flagged payload is not searched
    further."""
    i = tr.rfind(needle)
    while i >= 0:
        if exponent and not _mantissa_before(tr, i):
            i = tr.rfind(needle, 0, i + len(needle) - 1)  # those starting before i
            continue
        k = bisect_right(ends, i)
        ok[k] = False
        i = tr.rfind(needle, 0, ends[k - 1] if k else 0)


def safe(payloads: list[bytes]) -> list[bool]:
    """Per payload: may it be decoded partially (see the module doc)? One pass over the
    payloads joined by a separator that translates to a delimiter, which no needle holds:
    each match lies inside one payload, where the payload alone matches the same way."""
    joined = b"\n".join(payloads)
    ok = [True] * len(payloads) if joined.isascii() else [p.isascii() for p in payloads]
    tr = joined.translate(_TRANSLATE)
    ends = list(accumulate(len(p) + 1 for p in payloads))
    _flag(tr, ends, _LONG_RUN, ok, exponent=False)
    _flag(tr, ends, _EXPONENT, ok, exponent=True)
    if not (_DEPTH_SAFE and sys.getrecursionlimit() <= 1024):
        brackets = [p.count(b"[") + p.count(b"{") for p in payloads]
        ok = [k and n < _MAX_BRACKETS for k, n in zip(ok, brackets, strict=True)]
    return ok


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
