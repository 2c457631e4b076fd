"""The batch ODE SPaT decoder against the per-message decoder it replaced (kept here as
the reference): the real SPATs.csv messages and generated ones with every oddity the
reader accepts (strings for numbers, numeric event codes, placeholders, broken JSON)."""

from __future__ import annotations

import datetime as dt
import gc
from pathlib import Path
from typing import Any

import numpy as np
import orjson
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from readers import ode_spat
from readers.plugin import SKIPPED_KEY

HERE = Path(__file__).resolve()
REAL = next(
    (
        p / "shared" / "data" / "real" / "ode_spat" / "SPATs.csv"
        for p in HERE.parents
        if (p / "shared" / "data" / "real" / "ode_spat" / "SPATs.csv").is_file()
    ),
    None,
)
NS = 10**9


def reference_decode(payloads: list[bytes], t_ns: np.ndarray) -> dict[str, np.ndarray]:
    """The previous decoder's logic: one orjson call and one walk per message."""
    msgs: list[Any] = []
    keep: list[int] = []
    bad = 0
    for i, p in enumerate(payloads):
        try:
            msgs.append(orjson.loads(p))
            keep.append(i)
        except orjson.JSONDecodeError:
            bad += 1
    t_out: list[int] = []
    ref_out: list[int] = []
    groups: list[int] = []
    phases: list[str] = []
    tms: list[tuple[int, int, int]] = []
    skipped = 0
    get, to_int = ode_spat._get, ode_spat._int
    for msg, log_t in zip(msgs, np.asarray(t_ns)[keep].tolist(), strict=True):
        data = ode_spat._data(msg)
        if data is None:
            skipped += 1
            continue
        rows_before = len(groups)
        for inter in ode_spat._intersections(data):
            if not isinstance(inter, dict):
                continue
            moy = to_int(inter.get("moy"))
            if moy is None:
                moy = to_int(data.get("timeStamp"))
            ref = ode_spat._moy_time(moy, to_int(inter.get("timeStamp")), log_t)
            ref_t = log_t if ref is None else ref
            for mv in ode_spat._movements(inter):
                if not isinstance(mv, dict):
                    continue
                grp = to_int(mv.get("signalGroup"))
                events = get(mv, "state_time_speed", "movementEventList")
                if grp is None or not isinstance(events, list) or not events:
                    continue
                ev = events[0]
                if not isinstance(ev, dict):
                    continue
                timing = ev.get("timing")
                marks = []
                for key in ("minEndTime", "maxEndTime", "likelyTime"):
                    v = to_int(get(timing, key)) if isinstance(timing, dict) else None
                    marks.append(
                        ode_spat.TM_UNKNOWN if v is None or not -(1 << 62) < v < (1 << 62) else v
                    )
                t_out.append(log_t)
                ref_out.append(ref_t)
                groups.append(grp if -(1 << 62) < grp < (1 << 62) else -1)
                phases.append(ode_spat.phase_of(ev.get("eventState")))
                tms.append((marks[0], marks[1], marks[2]))
        if len(groups) == rows_before:
            skipped += 1
    ref_a = np.array(ref_out, dtype=np.int64)
    tm = np.array(tms, dtype=np.int64).reshape(-1, 3)
    cols = {
        "t_ns": np.array(t_out, dtype=np.int64),
        "signal_group": np.array(groups, dtype=np.int64),
        "phase": np.array(phases, dtype=np.str_) if phases else np.zeros(0, dtype="<U7"),
        "min_end_ns": ode_spat.timemark_to_ns(tm[:, 0], ref_a),
        "max_end_ns": ode_spat.timemark_to_ns(tm[:, 1], ref_a),
        "likely_end_ns": ode_spat.timemark_to_ns(tm[:, 2], ref_a),
    }
    if bad + skipped:
        cols[SKIPPED_KEY] = np.array([bad + skipped], dtype=np.int64)
    return cols


def assert_same(payloads: list[bytes], t_ns: np.ndarray) -> dict[str, np.ndarray]:
    got = ode_spat._decode_batch(payloads, t_ns)
    want = reference_decode(payloads, t_ns)
    assert sorted(got) == sorted(want)
    for k, v in want.items():
        assert got[k].dtype == v.dtype, k
        assert np.array_equal(got[k], v), k
    return got


def _real_payloads() -> list[bytes]:
    if REAL is None:
        pytest.skip("shared/data/real/ode_spat is not present")
    return [ln.split(b",", 2)[2] for ln in REAL.read_bytes().splitlines() if ln.strip()]


def test_real_messages_as_published_and_filled_in() -> None:
    raw = _real_payloads()
    t0 = int(dt.datetime(2026, 12, 14, 10, tzinfo=dt.UTC).timestamp()) * NS
    t = t0 + np.arange(len(raw), dtype=np.int64) * (NS // 10)
    got = assert_same(raw, t)  # placeholders: the hour of the log time
    assert len(got["t_ns"]) == 272 and SKIPPED_KEY not in got
    moy = (t0 - int(dt.datetime(2026, 1, 1, tzinfo=dt.UTC).timestamp()) * NS) // (60 * NS)
    filled = [
        p.replace(b'"@MINUTE_OF_YEAR@"', str(moy + i % 3).encode()).replace(
            b'"@MILLI_OF_MINUTE@"', str(997 * i).encode()
        )
        for i, p in enumerate(raw)
    ]
    assert_same(filled * 40, t0 + np.arange(len(filled) * 40, dtype=np.int64) * (NS // 10))
    # one unreadable payload: the rest still decoded, the bad one counted
    broken = [*filled[:5], filled[5][:-40], *filled[6:]]
    got = assert_same(broken, t[: len(broken)])
    assert got[SKIPPED_KEY].tolist() == [1]


def test_sub_batches_join_to_the_same_columns(monkeypatch: pytest.MonkeyPatch) -> None:
    raw = _real_payloads()
    t = np.arange(len(raw) * 3, dtype=np.int64) * (NS // 10)
    batch = [*raw, b"{broken", *raw, b"[]", *raw][: len(t)]
    monkeypatch.setattr(ode_spat, "SUB_BATCH", 7)
    got = assert_same(batch, t)
    assert got[SKIPPED_KEY].tolist() == [2]
    only_bad = [b"{broken"] * 9 + raw[:3]  # the first sub-batches yield no rows at all
    assert_same(only_bad, t[: len(only_bad)])


def test_chunks_join_to_the_same_columns(monkeypatch: pytest.MonkeyPatch) -> None:
    """Messages decoded and walked a few at a time (a chunk of only unreadable or fully
    parsed messages among them) give the rows of one walk over the sub-batch."""
    filled = _filled(_real_payloads())
    batch = [*filled[:5], b"{broken", b"[]", b"{broken", *filled[5:9], filled[9][:-3]]
    t0 = int(dt.datetime(2026, 12, 14, 10, tzinfo=dt.UTC).timestamp()) * NS
    t = t0 + np.arange(len(batch), dtype=np.int64) * (NS // 10)
    monkeypatch.setattr(ode_spat, "CHUNK", 2)
    got = assert_same(batch, t)
    assert got[SKIPPED_KEY].tolist() == [4]
    assert len(got["t_ns"]) == 8 * 9


def test_gc_state_restored() -> None:
    raw = _real_payloads()
    assert gc.isenabled()
    ode_spat._decode_batch(raw, np.zeros(len(raw), dtype=np.int64))
    assert gc.isenabled()
    gc.disable()
    try:
        ode_spat._decode_batch(raw, np.zeros(len(raw), dtype=np.int64))
        assert not gc.isenabled()
    finally:
        gc.enable()


_num = st.one_of(
    st.integers(-5, 40_000),
    st.sampled_from([36001, 36000, None, True, "1901", " 12 ", "@MILLI_OF_MINUTE@", 1.0, 2.5]),
)
_state = st.one_of(
    st.sampled_from(
        [
            "STOP_AND_REMAIN",
            "stop-And-Remain",
            "PROTECTED_MOVEMENT_ALLOWED",
            "permissive-clearance",
            "DARK",
            "UNAVAILABLE",
            "bogus",
        ]
    ),
    st.integers(-1, 11),
    st.none(),
    st.just(True),
)
_event = st.fixed_dictionaries(
    {"eventState": _state},
    optional={
        "timing": st.one_of(
            st.none(),
            st.fixed_dictionaries(
                {}, optional={"minEndTime": _num, "maxEndTime": _num, "likelyTime": _num}
            ),
        )
    },
)
_movement = st.one_of(
    st.fixed_dictionaries(
        {
            "signalGroup": st.one_of(st.integers(-3, 300), st.sampled_from(["4", None, 2**63])),
            "state_time_speed": st.one_of(
                st.fixed_dictionaries({"movementEventList": st.lists(_event, max_size=2)}),
                st.none(),
            ),
        }
    ),
    st.just("not a movement"),
)
_inter = st.fixed_dictionaries(
    {"states": st.fixed_dictionaries({"movementList": st.lists(_movement, max_size=4)})},
    optional={
        "id": st.fixed_dictionaries({"id": st.one_of(st.integers(0, 65535), st.just("x"))}),
        "moy": st.one_of(st.integers(-1, 530_000), st.sampled_from(["@MINUTE_OF_YEAR@", None])),
        "timeStamp": _num,
    },
)
_data = st.fixed_dictionaries(
    {
        "intersectionStateList": st.one_of(
            st.fixed_dictionaries({"intersectionStatelist": st.lists(_inter, max_size=2)}),
            st.lists(_inter, max_size=2),
        )
    },
    optional={"timeStamp": st.one_of(st.integers(0, 527_040), st.just("@MINUTE_OF_YEAR@"))},
)
_message = st.one_of(
    st.builds(lambda d: {"metadata": {"x": 1}, "payload": {"data": d}}, _data),
    st.builds(lambda d: {"data": d}, _data),
    _data,
    st.just({"metadata": {}}),
)
_year_edges = [
    int(dt.datetime(y, 1, 1, tzinfo=dt.UTC).timestamp()) * NS for y in (2025, 2026, 2027)
]
_time = st.one_of(
    st.integers(0, 2**62),
    st.builds(lambda e, d: e + d, st.sampled_from(_year_edges), st.integers(-3 * NS, 3 * NS)),
)


@settings(max_examples=120, deadline=None)
@given(
    st.lists(
        st.tuples(st.one_of(_message, st.just(b"{not json"), st.just(b"")), _time),
        min_size=1,
        max_size=30,
    )
)
def test_generated_batches_decode_as_before(batch: list[tuple[Any, int]]) -> None:
    payloads = [m if isinstance(m, bytes) else orjson.dumps(m) for m, _ in batch]
    t = np.array(sorted(t for _, t in batch), dtype=np.int64)
    assert_same(payloads, t)


# ------------------------------------------------- the partial decode of the canonical layout


def _filled(raw: list[bytes]) -> list[bytes]:
    """The real messages with their time templates filled in (moy of 2026-12-14)."""
    return [
        p.replace(b'"@MINUTE_OF_YEAR@"', b"499020").replace(b'"@MILLI_OF_MINUTE@"', b"1234")
        for p in raw
    ]


def test_canonical_messages_are_decoded_partially(monkeypatch: pytest.MonkeyPatch) -> None:
    """The real ODE messages, filled in, never reach the full parse (and give its rows)."""
    filled = _filled(_real_payloads())
    t = int(dt.datetime(2026, 12, 14, 10, tzinfo=dt.UTC).timestamp()) * NS
    t_ns = t + np.arange(len(filled), dtype=np.int64) * (NS // 10)
    want = reference_decode(filled, t_ns)

    def no_full_parse(*_: object) -> None:
        raise AssertionError("a canonical message went to the full parse")

    monkeypatch.setattr(ode_spat, "_full_parse", no_full_parse)
    got = ode_spat._decode_batch(filled, t_ns)
    assert len(got["t_ns"]) == 8 * len(filled)
    for k, v in want.items():
        assert got[k].dtype == v.dtype and np.array_equal(got[k], v), k


def _reordered(obj: Any, rnd: Any) -> Any:
    if isinstance(obj, dict):
        keys = list(obj)
        rnd.shuffle(keys)
        return {k: _reordered(obj[k], rnd) for k in keys}
    if isinstance(obj, list):
        return [_reordered(v, rnd) for v in obj]
    return obj


# text edits of one canonical message: (old, new), the first occurrence replaced
def _values(key: bytes, old: bytes, *new: bytes) -> list[tuple[bytes, bytes]]:
    """Edits that give ``"key":old`` each of the ``new`` value texts."""
    return [(b'"' + key + b'":' + old, b'"' + key + b'":' + v) for v in new]


_EDITS = [
    # a duplicated key, a retyped or out-of-range value
    *_values(b"likelyTime", b"null", b'null,"minEndTime":77', b'null,"minEndTime":"77"'),
    *_values(b"likelyTime", b"null", b'null,"minEndTime":null', b"4.0", b"true", b"36001"),
    *_values(b"likelyTime", b"null", b"-5"),
    (b'"likelyTime":null,', b""),  # a missing key
    (b'"timing":{', b'"timing":null,"x":{'),
    *_values(b"eventState", b'"STOP_AND_REMAIN"', b"3", b'"stop-And-Remain"', b"null"),
    *_values(b"eventState", b'"STOP_AND_REMAIN"', b'"STOP\\u005fAND_REMAIN"'),
    (b'"eventState":"STOP_AND_REMAIN",', b""),
    (b'"signalGroup":1', b'"signalGroup":4611686018427387904'),  # 2**62
    (b'"signalGroup":1', b'"signalGroup":4611686018427387903'),
    (b'"signalGroup":1', b'"signalGroup":"1"'),
    (b'"signalGroup":1', b'"signalGroup":1.0'),
    (b'"signalGroup":1,', b""),
    (b'"movementName":null', b'"movementName":"\xc3\xa9"'),  # not ASCII
    (b'"movementName":null', b'"movementName":"\xff"'),  # not UTF-8: unreadable
    (b'"movementName":null', b'"movementName":"\\ud800"'),  # a lone surrogate: unreadable
    (b'"confidence":null', b'"confidence":1e400'),  # infinite: unreadable
    (b'"confidence":null', b'"confidence":' + b"9" * 400),
    (b'"confidence":null', b'"confidence":12345678901234567890123'),  # a float for orjson
    (b'"confidence":null', b'"confidence":1.5e-12'),
    (b'"speeds":null', b'"speeds":' + b"[" * 1030 + b"]" * 1030),  # too deep: unreadable
    (b'"speeds":null', b'"speeds":' + b"[" * 900 + b"]" * 900),
    (b'"movementEventList":[', b'"movementEventList":[],"y":['),  # no event
    (b'"movementList":[', b'"movementState":[],"movementList":['),
    (b'"movementList":[', b'"movementList":null,"z":['),
    (b'"states":{', b'"states":null,"w":{'),
    (b'"moy":499020', b'"moy":"@MINUTE_OF_YEAR@"'),
    (b'"moy":499020', b'"moy":null'),
    (b'"moy":499020', b'"moy":600000'),
    (b'"moy":499020,', b""),
    (b'"timeStamp":1234', b'"timeStamp":99999'),
    # the last minute of an hour: where moy / ms land decides the TimeMarks' hour
    (b'"moy":499020,"timeStamp":1234', b'"moy":499079,"timeStamp":99999'),
    (b'"moy":499020,"timeStamp":1234', b'"moy":499079,"timeStamp":60999'),
    (b'"moy":499020,"timeStamp":1234', b'"moy":499079,"timeStamp":-1'),
    (b'"moy":499020,"timeStamp":1234', b'"moy":527040,"timeStamp":59000'),
    (b'"moy":499020,"timeStamp":1234', b'"moy":527041,"timeStamp":59000'),
    (b'"payload":{', b'"payload":{"data":5},"payload":{'),
    (b'"payload":{', b'"payload":7,"data":{'),
    (b'"intersectionStatelist":[', b'"intersectionStatelist":[],"v":['),
    (b'"intersectionStatelist":[{', b'"intersectionStatelist":[5,{'),
    (b'"dataType"', b'"dataType":1,"dataType"'),
    (b"}}", b"} }"),
    (b":", b" : "),
]


@settings(max_examples=150, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.integers(0, 33),  # which real message
            st.lists(st.integers(0, len(_EDITS) - 1), max_size=3),
            st.one_of(st.none(), st.integers(0, 2**32)),  # reorder keys with this seed
            st.booleans(),  # whitespace between the tokens
        ),
        min_size=1,
        max_size=12,
    ),
    st.sampled_from([1, 3, 2048]),
)
def test_varied_canonical_messages_decode_as_the_full_parse(
    batch: list[tuple[int, list[int], int | None, bool]], sub_batch: int
) -> None:
    """Real messages with edits (duplicated, missing, retyped keys, hostile tokens in fields
    the partial decode skips), reordered keys and whitespace: the rows and the count of
    messages lost are those of the full parse, in every sub-batch layout."""
    import random

    filled = _filled(_real_payloads())
    payloads = []
    for k, edits, seed, spaced in batch:
        p = filled[k % len(filled)]
        if seed is not None:
            p = orjson.dumps(_reordered(orjson.loads(p), random.Random(seed)))
        for e in edits:
            old, new = _EDITS[e]
            p = p.replace(old, new, 1)
        if spaced:
            p = p.replace(b",", b", ").replace(b":", b" :\n\t").replace(b"{", b"{\r\n")
        payloads.append(p)
    t0 = int(dt.datetime(2026, 12, 14, 10, tzinfo=dt.UTC).timestamp()) * NS
    t = t0 + np.arange(len(payloads), dtype=np.int64) * (NS // 10)
    old_sub = ode_spat.SUB_BATCH
    ode_spat.SUB_BATCH = sub_batch
    try:
        assert_same(payloads, t)
    finally:
        ode_spat.SUB_BATCH = old_sub


@settings(max_examples=200, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.integers(-2, 527_042),
            st.integers(-2, 61_001),
            st.integers(15 * 10**17, 19 * 10**17),  # 2017-2030
            st.integers(0, 527_040),
        ),
        min_size=1,
        max_size=20,
    )
)
def test_reference_times_vectorized_as_one_by_one(rows: list[tuple[int, int, int, int]]) -> None:
    """The intersections' reference times, column-wise, are those of _moy_time one by one
    (minute of year and ms of the minute in or out of range; near a new year the one by one
    path is taken, which the batch tests above cover)."""
    from types import SimpleNamespace

    inters = [SimpleNamespace(moy=m, timeStamp=ms) for m, ms, _, _ in rows]
    log_t = np.array([t for _, _, t, _ in rows], dtype=np.int64)
    want = []
    for m, ms, t, _ in rows:
        ref = ode_spat._moy_time(m, ms, t)
        want.append(t if ref is None else ref)
    data_ts = [d for *_, d in rows]
    got = ode_spat._ref_times(inters, lambda: data_ts, log_t)  # type: ignore[arg-type]
    assert got.tolist() == want
