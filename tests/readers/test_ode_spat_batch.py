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
