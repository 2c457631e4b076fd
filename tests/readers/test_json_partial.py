"""readers._json_partial: the screen lets through only what msgspec decodes as orjson does."""

from __future__ import annotations

import json
from typing import Any

import msgspec
import orjson
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from readers import _json_partial as jp


class _Doc(msgspec.Struct):
    a: Any = None


_decode = msgspec.json.Decoder(_Doc).decode


def _orjson_a(p: bytes) -> tuple[bool, Any]:
    try:
        v = orjson.loads(p)
    except orjson.JSONDecodeError:
        return False, None
    return True, v.get("a") if isinstance(v, dict) else None


# each of these is rejected by orjson, while msgspec would skip the bad part of it
@pytest.mark.parametrize(
    "payload",
    [
        b'{"a":1,"x":1e400}',
        b'{"a":1,"x":-2.5E+309}',
        b'{"a":1,"x":[0.1e999]}',
        b'{"a":1,"x":' + b"9" * 400 + b"}",
        b'{"a":1,"x":"\xff"}',
        b'{"a":1,"x":"\xed\xa0\x80"}',
        b'{"a":1,"x":' + b"[" * 1100 + b"]" * 1100 + b"}",
    ],
)
def test_what_orjson_rejects_is_never_decoded_partially(payload: bytes) -> None:
    assert _orjson_a(payload)[0] is False
    out, rest = jp.decode_partial(_decode, [payload])
    assert out == [None] and rest == [0]


@pytest.mark.parametrize(
    ("payload", "safe"),
    [
        (b'{"a":1,"x":1.5e-7,"y":1e99}', True),  # exponents of 1-2 digits: finite
        (b'{"a":1,"x":1.5e-12}', False),  # sign and 2 digits: a harmless false alarm
        (b'{"a":"c98e5b03-e123-40e4","b":"x1e400"}', True),  # e-digits inside words
        (b'{"a":123456789012345678}', True),  # 18 digits: an int64 for both parsers
        (b'{"a":1234567890123456789}', False),  # 19 digits: maybe not
        (b'{"a":"x: 1e400"}', False),  # looks like a number: a harmless false alarm
        (b'{"a":"\xc3\xa9"}', False),  # not ASCII
    ],
)
def test_screen(payload: bytes, safe: bool) -> None:
    assert jp.safe([payload]) == [safe]


def test_screen_of_a_batch() -> None:
    """The batch is screened in one pass: each payload keeps its own verdict, whatever its
    neighbours (a digit run or an exponent split between two payloads is in neither)."""
    batch = [
        b'{"a":1}',
        b'{"x":1e400}',  # a big exponent
        b'{"a":2}',
        b'{"a":1234567890',  # 10 digits, then 9 at the start of the next payload
        b"123456789}",
        b"1",
        b"e400",  # no mantissa in this payload: not a number's exponent
        b"1e400",  # a mantissa at the start of the payload
        b'{"a":"\xc3\xa9"}',  # not ASCII
        b'{"a":' + b"9" * 19 + b"}",
        b"",
    ]
    assert jp.safe(batch) == [True, False, True, True, True, True, True, False, False, False, True]
    assert jp.safe([]) == []


_piece = st.sampled_from(
    [b"1", b"e", b"E", b"+", b"-", b".", b"0" * 9, b"9" * 19, b" ", b",", b":", b'"', b"a"]
)
_pieces = st.one_of(_piece, st.sampled_from([b"\xc3\xa9", b"[", b"\n"]))


@settings(max_examples=300, deadline=None)
@given(st.lists(st.lists(_pieces, max_size=8).map(b"".join), max_size=8))
def test_screen_of_a_batch_is_that_of_each_payload(batch: list[bytes]) -> None:
    assert jp.safe(batch) == [jp.safe([p])[0] for p in batch]


def test_depth_counted_where_msgspec_may_nest_deeper(monkeypatch: pytest.MonkeyPatch) -> None:
    deep = b'{"a":1,"x":' + b"[" * 1000 + b"]" * 1000 + b"}"
    monkeypatch.setattr(jp, "_DEPTH_SAFE", False)
    assert jp.safe([deep, b'{"a":1}']) == [False, True]


_leaf = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(2**70), 2**70),
    st.floats(allow_nan=False, allow_infinity=False),
    st.text(max_size=8),
)
_value = st.recursive(
    _leaf,
    lambda c: st.one_of(
        st.lists(c, max_size=3), st.dictionaries(st.text(max_size=3), c, max_size=3)
    ),
    max_leaves=8,
)
_noise = st.sampled_from(
    [b"1e400", b"-1E+999", b"9" * 320, b'"\xff"', b'"\\ud800"', b"01", b"1.", b"[1,]", b"tru"]
)


@settings(max_examples=300, deadline=None)
@given(
    st.lists(st.tuples(st.text(max_size=3), _value), max_size=5),
    st.one_of(st.none(), _noise),
    st.sampled_from(["", " ", "\n", "\t"]),
)
def test_partial_equals_full_parse(
    items: list[tuple[str, Any]], noise: bytes | None, ws: str
) -> None:
    """A document with key "a" among others (duplicates, any values, hostile number or
    string tokens, whitespace): decoded partially, "a" is orjson's "a", or it is left to
    the full parse."""
    body = ",".join(f"{json.dumps(k)}:{ws}{json.dumps(v)}" for k, v in items).encode()
    if noise is not None:
        body = (body + b"," if body else b"") + b'"n":' + noise
    payload = ws.encode() + b"{" + body + b"}" + ws.encode()
    ok, a = _orjson_a(payload)
    out, rest = jp.decode_partial(_decode, [payload])
    if rest:
        return  # the full parse decides: nothing to compare
    assert ok, payload
    got = out[0]
    assert got is not None and type(got.a) is type(a) and got.a == a, payload
