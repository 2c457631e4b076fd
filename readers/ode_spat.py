"""J2735 SPaT in the USDOT ODE JSON shape: inside an MCAP JSON channel, or in a file.

Shape (``us.dot.its.jpo.ode.model.OdeSpatPayload``)::

    {"metadata": {"odeReceivedAt": ...},
     "payload": {"data": {"timeStamp": <minute of year>,
       "intersectionStateList": {"intersectionStatelist": [
         {"id": {"id": 12101}, "moy": <minute of year>, "timeStamp": <ms of the minute>,
          "states": {"movementList": [
            {"signalGroup": 1, "state_time_speed": {"movementEventList": [
              {"eventState": "STOP_AND_REMAIN",
               "timing": {"minEndTime": 1901, "maxEndTime": 1901, "likelyTime": null}}]}}]}}]}}}}

One spat row per movement (the first movement event is the current state), at the
message's log time. Also accepted: the ``payload`` or ``data`` object alone.

Phases: STOP_AND_REMAIN -> red; PROTECTED_/PERMISSIVE_MOVEMENT_ALLOWED -> green;
PROTECTED_/PERMISSIVE_CLEARANCE -> yellow; DARK -> dark; anything else (UNAVAILABLE,
STOP_THEN_PROCEED, PRE_MOVEMENT, CAUTION_CONFLICTING_TRAFFIC, unknown text) -> unknown.
ASN.1 spellings (``stop-And-Remain``) and the numeric codes 0-9 are accepted.

TimeMarks (minEndTime, maxEndTime, likelyTime) are tenths of a second after the start
of the current UTC hour; 36001 means unknown (-> NO_TIME), 36000 is a leap second (the
end of the hour). The hour is that of the message's own time -- ``moy`` (minute of the
year, of the year of the log time, the nearest such year) plus ``timeStamp`` (ms of the
minute) of the intersection -- or, when those are absent or template placeholders
(``"@MINUTE_OF_YEAR@"``), of the row's log time. A TimeMark more than 30 minutes before
that reference time belongs to the next hour (an end time announced across the hour).

Files (:func:`read_spat_file`): JSON lines (one ODE message per line; the time is
``metadata.odeReceivedAt`` (ISO 8601), else the message's moy/timeStamp), or the
``SPAT,<delay_ms>,<json>`` lines of the ODE test scripts (``SPATs.csv``), whose time is
``start_ns + delay_ms`` (``start_ns``: the log start, or 0). Messages without the shape
are skipped and counted, never fatal.
"""

from __future__ import annotations

import datetime as _dt
import os
import re
from collections.abc import Callable, Mapping
from itertools import chain
from operator import attrgetter, itemgetter
from pathlib import Path
from typing import Annotated, Any, NamedTuple, cast

import msgspec
import numpy as np
import orjson

from erl_audit.errors import InputError
from erl_audit.model import NO_TIME, QualityIssue
from erl_audit.numbers import count_words
from readers import plugin
from readers._json_partial import decode_partial
from readers._native import get_path, without_gc
from readers.plugin import I64, SKIPPED_KEY, ChannelDecoder, Columns, McapChannel

__all__ = [
    "PHASES",
    "decode_ode_messages",
    "ode_spat_factory",
    "phase_of",
    "read_spat_file",
    "timemark_to_ns",
]

NS = 1_000_000_000
HOUR_NS = 3600 * NS
TM_UNKNOWN = 36001

PHASES: dict[str, str] = {
    "STOP_AND_REMAIN": "red",
    "PROTECTED_MOVEMENT_ALLOWED": "green",
    "PERMISSIVE_MOVEMENT_ALLOWED": "green",
    "PROTECTED_CLEARANCE": "yellow",
    "PERMISSIVE_CLEARANCE": "yellow",
    "DARK": "dark",
}
#: J2735 MovementPhaseState numeric codes.
_CODES: dict[int, str] = {
    0: "UNAVAILABLE",
    1: "DARK",
    2: "STOP_THEN_PROCEED",
    3: "STOP_AND_REMAIN",
    4: "PRE_MOVEMENT",
    5: "PERMISSIVE_MOVEMENT_ALLOWED",
    6: "PROTECTED_MOVEMENT_ALLOWED",
    7: "PERMISSIVE_CLEARANCE",
    8: "PROTECTED_CLEARANCE",
    9: "CAUTION_CONFLICTING_TRAFFIC",
}
_CAMEL = re.compile(r"(?<=[a-z])(?=[A-Z])")


def phase_of(event_state: object) -> str:
    """The data model's phase of a J2735 eventState (text or numeric code)."""
    if isinstance(event_state, bool):
        return "unknown"
    if isinstance(event_state, int):
        event_state = _CODES.get(event_state, "")
    if not isinstance(event_state, str):
        return "unknown"
    key = _CAMEL.sub("_", event_state.strip()).replace("-", "_").upper()
    key = re.sub(r"_+", "_", key)
    return PHASES.get(key, "unknown")


def timemark_to_ns(tm: I64, ref_ns: I64) -> I64:
    """Absolute int64 ns of J2735 TimeMarks relative to the hour of ``ref_ns`` (see above)."""
    tm = np.asarray(tm, dtype=np.int64)
    ref = np.asarray(ref_ns, dtype=np.int64)
    ok = (tm >= 0) & (tm <= 36000) & (ref != NO_TIME)
    hour = ref - np.mod(ref, HOUR_NS)
    t = hour + tm * (NS // 10)
    t = np.where(t < ref - HOUR_NS // 2, t + HOUR_NS, t)
    return np.where(ok, t, NO_TIME).astype(np.int64)


def _int(v: object) -> int | None:
    if isinstance(v, bool):
        return None
    if isinstance(v, int):
        return v
    if isinstance(v, float) and np.isfinite(v) and v == int(v):
        return int(v)
    if isinstance(v, str) and v.strip().isdigit():
        return int(v.strip())
    return None


def _year_start_ns(t_ns: int) -> int:
    year = _dt.datetime.fromtimestamp(t_ns / NS, tz=_dt.UTC).year
    return int(_dt.datetime(year, 1, 1, tzinfo=_dt.UTC).timestamp()) * NS


def _year_starts(log_ns: int) -> tuple[int, ...] | None:
    """Starts (ns) of the year of ``log_ns`` and of the years before and after it."""
    if not -(1 << 62) < log_ns < (1 << 62):
        return None
    try:
        y0 = _year_start_ns(log_ns)
        year = _dt.datetime.fromtimestamp(log_ns / NS, tz=_dt.UTC).year
        starts = [y0]
        for dy in (-1, 1):
            if 1 <= year + dy <= 9998:
                starts.append(int(_dt.datetime(year + dy, 1, 1, tzinfo=_dt.UTC).timestamp()) * NS)
    except (ValueError, OverflowError, OSError):
        return None
    return tuple(starts)


class _YearCache:
    """:func:`_year_starts` of the last year seen, reused for log times well inside it."""

    def __init__(self) -> None:
        self.lo = self.hi = 0
        self.starts: tuple[int, ...] | None = None

    def __call__(self, log_ns: int) -> tuple[int, ...] | None:
        if self.lo <= log_ns < self.hi:
            return self.starts
        starts = _year_starts(log_ns)
        if starts is not None and len(starts) == 3:
            # one second inside the year's bounds: the float year of log_ns is the same
            self.lo, self.hi = starts[0] + NS, starts[2] - NS
            self.starts = starts
        return starts


def _moy_time(
    moy: int | None, ms: int | None, log_ns: int, years: _YearCache | None = None
) -> int | None:
    """The absolute time of minute-of-year ``moy`` + ``ms``, in the year nearest the log time."""
    if moy is None or not 0 <= moy <= 527040:
        return None
    starts = years(log_ns) if years is not None else _year_starts(log_ns)
    if starts is None:
        return None
    off = moy * 60 * NS + (ms if ms is not None and 0 <= ms <= 60999 else 0) * 1_000_000
    return min((s + off for s in starts), key=lambda t: abs(t - log_ns))


_get = get_path


def _data(msg: Any) -> Mapping[str, Any] | None:
    """The J2735 SPAT object of an ODE message, a payload, or a bare data object."""
    if type(msg) is dict:  # the usual ODE message, without ABC checks
        payload = msg.get("payload")
        d = payload.get("data") if type(payload) is dict else None
        if type(d) is dict and type(d.get("intersectionStateList")) in (dict, list):
            return d
    for path in (("payload", "data"), ("data",), ()):
        d = _get(msg, *path) if path else msg
        if isinstance(d, Mapping) and isinstance(d.get("intersectionStateList"), Mapping | list):
            return d
    return None


def _intersections(data: Mapping[str, Any]) -> list[Any]:
    lst = data.get("intersectionStateList")
    if type(lst) is dict or isinstance(lst, Mapping):
        lst = lst.get("intersectionStatelist", lst.get("intersectionState"))
    return lst if isinstance(lst, list) else []


def _movements(inter: Mapping[str, Any]) -> list[Any]:
    states = inter.get("states")
    if type(states) is dict or isinstance(states, Mapping):
        states = states.get("movementList", states.get("movementState"))
    return states if isinstance(states, list) else []


def _as_int(v: object) -> int | None:
    """:func:`_int` with the common case (an int, not a bool) first."""
    return v if type(v) is int else _int(v)


def _mark(v: object) -> int:
    """A TimeMark value: an int in range, else TM_UNKNOWN (missing, null, not a number)."""
    v = v if type(v) is int else _int(v)
    return TM_UNKNOWN if v is None or not -(1 << 62) < v < (1 << 62) else v


def _is_map(v: object) -> bool:
    return type(v) is dict or isinstance(v, Mapping)


def decode_ode_messages(
    messages: list[Any], t_ns: I64, counts: list[int] | None = None
) -> tuple[Columns, int, set[int]]:
    """Spat rows of parsed ODE messages at log times ``t_ns``.

    Returns (columns, messages skipped, intersection ids seen); ``counts``, if given, gets
    each message's row count. One pass over the messages and their movements; phases,
    years and the common int case are looked up, not redone.
    """
    t_out: list[int] = []
    ref_out: list[int] = []
    groups: list[int] = []
    phases: list[str] = []
    mins: list[int] = []
    maxs: list[int] = []
    likes: list[int] = []
    skipped = 0
    ids: set[int] = set()
    years = _YearCache()
    phase_cache: dict[str, str] = {}
    lim = 1 << 62
    for msg, log_t in zip(messages, np.asarray(t_ns, dtype=np.int64).tolist(), strict=True):
        data = _data(msg)
        if data is None:
            skipped += 1
            if counts is not None:
                counts.append(0)
            continue
        rows_before = len(groups)
        for inter in _intersections(data):
            if not _is_map(inter):
                continue
            idv = inter.get("id")
            iid = _as_int(idv.get("id")) if _is_map(idv) else None
            if iid is not None:
                ids.add(iid)
            moy = _as_int(inter.get("moy"))
            if moy is None:
                moy = _as_int(data.get("timeStamp"))
            ref = _moy_time(moy, _as_int(inter.get("timeStamp")), log_t, years)
            ref_t = log_t if ref is None else ref
            for mv in _movements(inter):
                if type(mv) is not dict and not isinstance(mv, Mapping):
                    continue
                grp = mv.get("signalGroup")
                if type(grp) is not int:
                    grp = _int(grp)
                sts = mv.get("state_time_speed")
                events = (
                    sts.get("movementEventList")
                    if type(sts) is dict or isinstance(sts, Mapping)
                    else None
                )
                if grp is None or not isinstance(events, list) or not events:
                    continue
                ev = events[0]
                if type(ev) is not dict and not isinstance(ev, Mapping):
                    continue
                timing = ev.get("timing")
                state = ev.get("eventState")
                if type(state) is str:
                    phase = phase_cache.get(state)
                    if phase is None:
                        phase = phase_cache[state] = phase_of(state)
                else:
                    phase = phase_of(state)
                t_out.append(log_t)
                ref_out.append(ref_t)
                groups.append(grp if -lim < grp < lim else -1)
                phases.append(phase)
                if type(timing) is dict or isinstance(timing, Mapping):
                    a, b, c = (
                        timing.get("minEndTime"),
                        timing.get("maxEndTime"),
                        timing.get("likelyTime"),
                    )
                    mins.append(a if type(a) is int and 0 <= a <= 36001 else _mark(a))
                    maxs.append(b if type(b) is int and 0 <= b <= 36001 else _mark(b))
                    likes.append(c if type(c) is int and 0 <= c <= 36001 else _mark(c))
                else:
                    mins.append(TM_UNKNOWN)
                    maxs.append(TM_UNKNOWN)
                    likes.append(TM_UNKNOWN)
        if counts is not None:
            counts.append(len(groups) - rows_before)
        if len(groups) == rows_before:
            skipped += 1
    ref_a = np.array(ref_out, dtype=np.int64)
    cols: Columns = {
        "t_ns": np.array(t_out, dtype=np.int64),
        "signal_group": np.array(groups, dtype=np.int64),
        "phase": np.array(phases, dtype=np.str_) if phases else np.zeros(0, dtype="<U7"),
        "min_end_ns": timemark_to_ns(np.array(mins, dtype=np.int64), ref_a),
        "max_end_ns": timemark_to_ns(np.array(maxs, dtype=np.int64), ref_a),
        "likely_end_ns": timemark_to_ns(np.array(likes, dtype=np.int64), ref_a),
    }
    return cols, skipped, ids


#: Messages decoded at once: bounds the memory of the decoded JSON.
SUB_BATCH = 2048
#: Messages decoded and walked together (:func:`_walk`): the structs just decoded are
#: still in the CPU cache when the walk reads them (walking 2,048 decoded messages at once
#: took about twice as long); the columns are then built once per sub-batch.
CHUNK = 128

#: ints in the range in which the walk keeps them as they are (beyond it: the full parse)
_INT = Annotated[int, msgspec.Meta(gt=-(1 << 62), lt=1 << 62)]
_NULL_MARK: dict[object, int] = {None: TM_UNKNOWN}


class _Timing(msgspec.Struct, gc=False):
    minEndTime: _INT | None = None
    maxEndTime: _INT | None = None
    likelyTime: _INT | None = None


class _Event(msgspec.Struct, gc=False):
    eventState: str
    timing: _Timing


class _StateTimeSpeed(msgspec.Struct, gc=False):
    movementEventList: Annotated[list[_Event], msgspec.Meta(min_length=1)]


class _Movement(msgspec.Struct, gc=False):
    signalGroup: _INT
    state_time_speed: _StateTimeSpeed


class _States(msgspec.Struct, gc=False):
    movementList: list[_Movement]


class _Intersection(msgspec.Struct, gc=False):
    states: _States
    moy: Any = None
    timeStamp: Any = None


class _StateList(msgspec.Struct, gc=False):
    intersectionStatelist: list[_Intersection]


class _Data(msgspec.Struct, gc=False):
    intersectionStateList: _StateList
    timeStamp: Any = None


class _Payload(msgspec.Struct, gc=False):
    data: _Data


class _Message(msgspec.Struct, gc=False):
    """The canonical ODE layout, the fields :func:`decode_ode_messages` reads: required
    where the walk has an alternative (a missing key, a null, another type), so that a
    message that fits gives the walk's rows and one that does not is parsed in full."""

    payload: _Payload


_decode_canonical = msgspec.json.Decoder(_Message).decode
_intersections_of = attrgetter("payload.data.intersectionStateList.intersectionStatelist")
_movements_of = attrgetter("states.movementList")
_events_of = attrgetter("state_time_speed.movementEventList")
_MARKS = tuple(map(attrgetter, ("minEndTime", "maxEndTime", "likelyTime")))
_PHASE_NAMES = ("red", "green", "yellow", "dark", "unknown")


class _PhaseCode(dict[str, int]):
    """eventState text -> index of its phase in _PHASE_NAMES (phase_of, looked up once)."""

    def __missing__(self, state: str) -> int:
        code = self[state] = _PHASE_NAMES.index(phase_of(state))
        return code


_PHASE_CODE = _PhaseCode()


def _year_bounds(t: I64) -> tuple[I64, I64, I64] | None:
    """Starts of the year of each time and of the years before and after it, exactly as
    :func:`_year_starts` gives them, or None if a time is within a second of a new year or
    out of its range (there the scalar path decides)."""
    if not len(t) or not ((t > -(1 << 62)) & (t < (1 << 62))).all():
        return None
    year = t.astype("datetime64[ns]").astype("datetime64[Y]")
    y0, y_prev, y_next = (
        y.astype("datetime64[ns]").astype(np.int64) for y in (year, year - 1, year + 1)
    )
    if not ((t >= y0 + NS) & (t < y_next - NS)).all():
        return None
    return y0, y_prev, y_next


def _per_intersection(msgs: list[_Message], n_inter: I64) -> list[Any]:
    """Each message's data.timeStamp, once per intersection of the message."""
    ts = np.empty(len(msgs), dtype=object)
    ts[:] = [m.payload.data.timeStamp for m in msgs]
    return list(np.repeat(ts, n_inter))


def _ref_times(inters: list[_Intersection], data_ts: Callable[[], list[Any]], log_t: I64) -> I64:
    """The reference time of each intersection (see :func:`_ref_times_of`)."""
    moy_raw = list(map(attrgetter("moy"), inters))
    return _ref_times_of(moy_raw, list(map(attrgetter("timeStamp"), inters)), data_ts, log_t)


def _ref_times_of(
    moy_raw: list[Any], ms_raw: list[Any], data_ts: Callable[[], list[Any]], log_t: I64
) -> I64:
    """The reference time of each intersection of moy ``moy_raw`` and timeStamp ``ms_raw``
    (else the log time and ``data_ts()``, the data.timeStamp of each), as
    :func:`decode_ode_messages` computes it; vectorized when moy and timeStamp are ints."""
    bounds = _year_bounds(log_t)
    if bounds is not None and {type(v) for v in moy_raw + ms_raw} == {int}:
        moy, ms = np.array(moy_raw, dtype=np.int64), np.array(ms_raw, dtype=np.int64)
        valid = (moy >= 0) & (moy <= 527040)
        ms = np.where((ms >= 0) & (ms <= 60999), ms, 0)
        off = np.where(valid, moy, 0) * (60 * NS) + ms * 1_000_000
        cands = np.stack([y + off for y in bounds])  # in the order of _year_starts
        pick = np.argmin(np.abs(cands - log_t), axis=0)
        return np.where(valid, cands[pick, np.arange(len(off))], log_t)
    years = _YearCache()
    out: list[int] = []
    for m, ms_v, dts, t in zip(moy_raw, ms_raw, data_ts(), log_t.tolist(), strict=True):
        moy_i = _as_int(m)
        if moy_i is None:
            moy_i = _as_int(dts)
        ref = _moy_time(moy_i, _as_int(ms_v), t, years)
        out.append(t if ref is None else ref)
    return np.array(out, dtype=np.int64)


class _Walk(NamedTuple):
    """What the rows need from a chunk of messages in the canonical layout: per message
    its intersection count; per intersection its moy, timeStamp, data.timeStamp (None
    where moy is an int: not read then) and movement count; per movement its signal
    group, phase code and TimeMarks (a null one unknown)."""

    n_inter: I64
    moy: list[Any]
    ms: list[Any]
    data_ts: list[Any]
    n_mv: I64
    groups: I64
    codes: I64
    marks: tuple[I64, I64, I64]


def _walk(msgs: list[_Message]) -> _Walk:
    """:class:`_Walk` of decoded messages, by C-level maps over their intersections and
    movements (read while the structs just decoded are still in the CPU cache)."""
    lists = list(map(_intersections_of, msgs))
    n_inter = np.fromiter(map(len, lists), np.int64, len(lists))
    inters = list(chain.from_iterable(lists))
    moy = list(map(attrgetter("moy"), inters))
    if all(type(m) is int for m in moy):
        data_ts: list[Any] = [None] * len(inters)
    else:
        data_ts = _per_intersection(msgs, n_inter)
    mv_lists = list(map(_movements_of, inters))
    mvs = list(chain.from_iterable(mv_lists))
    n = len(mvs)
    events = list(map(itemgetter(0), map(_events_of, mvs)))
    timings = list(map(attrgetter("timing"), events))
    marks = []
    for get in _MARKS:
        got = list(map(get, timings))
        marks.append(np.fromiter(map(_NULL_MARK.get, got, got), np.int64, n))
    states = map(attrgetter("eventState"), events)
    return _Walk(
        n_inter=n_inter,
        moy=moy,
        ms=list(map(attrgetter("timeStamp"), inters)),
        data_ts=data_ts,
        n_mv=np.fromiter(map(len, mv_lists), np.int64, len(mv_lists)),
        groups=np.fromiter(map(attrgetter("signalGroup"), mvs), np.int64, n),
        codes=np.fromiter(map(_PHASE_CODE.__getitem__, states), np.int64, n),
        marks=(marks[0], marks[1], marks[2]),
    )


def _canonical_rows(msgs: list[_Message], t_ns: I64) -> tuple[Columns, I64]:
    """The rows of messages in the canonical layout; also each message's row count."""
    return _walk_rows([_walk(msgs)], t_ns)


def _walk_rows(walks: list[_Walk], t_ns: I64) -> tuple[Columns, I64]:
    """The rows of the messages of ``walks`` (in order; at log times ``t_ns``), column by
    column; also each message's row count."""

    def cat(arrays: list[I64]) -> I64:
        return np.concatenate(arrays) if arrays else np.zeros(0, dtype=np.int64)

    n_inter = cat([w.n_inter for w in walks])
    counts = cat([w.n_mv for w in walks])
    log_i = np.repeat(t_ns, n_inter)
    ref_i = _ref_times_of(
        list(chain.from_iterable(w.moy for w in walks)),
        list(chain.from_iterable(w.ms for w in walks)),
        lambda: list(chain.from_iterable(w.data_ts for w in walks)),
        log_i,
    )
    ref = np.repeat(ref_i, counts)
    codes = cat([w.codes for w in walks])
    if len(codes):
        width = max(len(_PHASE_NAMES[c]) for c in np.unique(codes).tolist())
        phase = np.array(_PHASE_NAMES, dtype=f"<U{width}")[codes]
    else:
        phase = np.zeros(0, dtype="<U7")
    ends = [timemark_to_ns(cat([w.marks[k] for w in walks]), ref) for k in range(3)]
    cols: Columns = {
        "t_ns": np.repeat(log_i, counts),
        "signal_group": cat([w.groups for w in walks]),
        "phase": phase,
        "min_end_ns": ends[0],
        "max_end_ns": ends[1],
        "likely_end_ns": ends[2],
    }
    msg_of = np.repeat(np.arange(len(t_ns)), n_inter)
    per_msg = np.bincount(msg_of, weights=counts, minlength=len(t_ns)).astype(np.int64)
    return cols, per_msg


def _full_parse(payloads: list[bytes], t_ns: I64) -> tuple[Columns, int, I64]:
    """Each payload parsed whole by orjson and walked: (columns, messages lost, each row's
    index in ``payloads``)."""
    msgs: list[Any] = []
    keep: list[int] = []
    for i, p in enumerate(payloads):
        try:
            msgs.append(orjson.loads(p))
            keep.append(i)
        except orjson.JSONDecodeError:
            pass
    counts: list[int] = []
    cols, skipped, _ = decode_ode_messages(msgs, t_ns[keep], counts)
    rows_of = np.repeat(np.array(keep, dtype=np.int64), np.array(counts, dtype=np.int64))
    return cols, len(payloads) - len(keep) + skipped, rows_of


def _merge(parts: list[tuple[Columns, I64]]) -> Columns:
    """Rows of several parts in the order of their messages (stable within a message);
    parts without rows are left out (their "<U7" phase would widen the strings' dtype)."""
    full = [p for p in parts if len(p[1])] or parts[:1]
    if len(full) == 1:
        return full[0][0]
    rows = np.concatenate([r for _, r in full])
    cols = {k: np.concatenate([c[k] for c, _ in full]) for k in full[0][0]}
    if (rows[1:] >= rows[:-1]).all():  # in order already (the sub-batches of a batch)
        return cols
    order = np.argsort(rows, kind="stable")
    return {k: v[order] for k, v in cols.items()}


@without_gc
def _decode_batch(payloads: list[bytes], t_ns: I64) -> Columns:
    """Spat rows of a batch of ODE messages, :data:`SUB_BATCH` at a time: those in the
    canonical layout decoded partially (:mod:`readers._json_partial`), the others parsed
    in full; the rows are those of :func:`decode_ode_messages` over the full parse."""
    t_all = np.asarray(t_ns, dtype=np.int64)
    parts: list[Columns] = []
    lost = 0
    for i in range(0, len(payloads), SUB_BATCH):
        cols, n_lost = _decode_sub(payloads[i : i + SUB_BATCH], t_all[i : i + SUB_BATCH])
        parts.append(cols)
        lost += n_lost
    out = _merge([(p, np.full(len(p["t_ns"]), k)) for k, p in enumerate(parts)])
    if lost:
        out[SKIPPED_KEY] = np.array([lost], dtype=np.int64)
    return out


def _decode_sub(payloads: list[bytes], t_ns: I64) -> tuple[Columns, int]:
    walks: list[_Walk] = []
    rest: list[int] = []
    for i in range(0, len(payloads), CHUNK):
        decoded, rest_c = decode_partial(_decode_canonical, payloads[i : i + CHUNK])
        if rest_c:
            rest += [i + k for k in rest_c]
            decoded = [m for m in decoded if m is not None]
        walks.append(_walk(cast(list[_Message], decoded)))
    if not rest:
        cols, per_msg = _walk_rows(walks, t_ns)
        return cols, int(np.count_nonzero(per_msg == 0))
    fast = np.setdiff1d(np.arange(len(payloads)), rest)
    cols, per_msg = _walk_rows(walks, t_ns[fast])
    fast_rows = np.repeat(fast, per_msg)
    slow, lost, slow_rows = _full_parse([payloads[i] for i in rest], t_ns[rest])
    slow_rows = np.array(rest, dtype=np.int64)[slow_rows]
    empty = int(np.count_nonzero(per_msg == 0))
    return _merge([(cols, fast_rows), (slow, slow_rows)]), empty + lost


def ode_spat_factory(channel: McapChannel) -> ChannelDecoder | None:
    """A JSON channel of ODE SPaT messages (schema or topic named like SPaT), else None."""
    if channel.message_encoding != "json":
        return None
    schema = channel.schema
    name = schema.name if schema is not None else ""
    if name.startswith("erl_audit."):
        return None
    if "spat" in name.lower() or "spat" in channel.topic.lower():
        return ChannelDecoder("spat", _decode_batch, "ode spat json", batch=SUB_BATCH)
    return None


plugin.register_decoder_factory(ode_spat_factory)


# ---------------------------------------------------------------------- files


def _iso_ns(v: object) -> int | None:
    if not isinstance(v, str) or not v or "@" in v:
        return None
    try:
        d = _dt.datetime.fromisoformat(v.replace("Z", "+00:00").replace("[UTC]", ""))
    except ValueError:
        return None
    if d.tzinfo is None:
        d = d.replace(tzinfo=_dt.UTC)
    try:
        return int(d.timestamp()) * NS + d.microsecond * 1000
    except (OverflowError, OSError, ValueError):
        return None


def _own_time(msg: Any, year_ref_ns: int) -> int | None:
    t = _iso_ns(_get(msg, "metadata", "odeReceivedAt"))
    if t is not None:
        return t
    data = _data(msg)
    if data is None:
        return None
    for inter in _intersections(data):
        if isinstance(inter, Mapping):
            moy = _int(inter.get("moy"))
            if moy is None:
                moy = _int(data.get("timeStamp"))
            return _moy_time(moy, _int(inter.get("timeStamp")), year_ref_ns)
    return None


def read_spat_file(
    path: str | os.PathLike[str], *, start_ns: int = 0
) -> tuple[Columns, list[QualityIssue], dict[str, object]]:
    """Spat columns from a JSON-lines or ``SPAT,<delay_ms>,<json>`` file (see above).

    Returns (columns, quality issues, facts for the manifest). Raises InputError when the
    file cannot be read or holds no SPaT message at all.
    """
    p = Path(path)
    where = f"SPaT file {str(p)!r}"
    try:
        raw = p.read_bytes()
    except OSError as err:
        raise InputError(f"{where} cannot be read ({err.strerror}).") from None
    msgs: list[Any] = []
    times: list[int] = []
    bad = 0
    timeless = 0
    # the year of a bare minute-of-year: that of start_ns, else of today
    year_ref = start_ns or int(_dt.datetime.now(_dt.UTC).timestamp()) * NS
    lines = [ln.strip() for ln in raw.splitlines()]
    lines = [ln for ln in lines if ln]
    for line in lines:
        if line[:5].upper() == b"SPAT,":
            parts = line.split(b",", 2)
            delay = _int(parts[1].decode("ascii", "replace")) if len(parts) == 3 else None
            if delay is None:
                bad += 1
                continue
            try:
                msg = orjson.loads(parts[2])
            except orjson.JSONDecodeError:
                bad += 1
                continue
            t = start_ns + delay * 1_000_000
        else:
            try:
                msg = orjson.loads(line)
            except orjson.JSONDecodeError:
                bad += 1
                continue
            own = _own_time(msg, year_ref)
            if own is None:
                timeless += 1
                continue
            t = own
        if not -(1 << 62) < t < (1 << 62):
            bad += 1
            continue
        msgs.append(msg)
        times.append(t)
    cols, skipped, ids = decode_ode_messages(msgs, np.array(times, dtype=np.int64))
    if not len(cols["t_ns"]):
        raise InputError(
            f"{where} holds no SPaT message erl-audit can read (ODE JSON lines or "
            "SPAT,<delay_ms>,<json> lines)."
        )
    issues: list[QualityIssue] = []
    lost = bad + skipped + timeless
    if lost:
        issues.append(
            QualityIssue(
                "spat",
                "skipped",
                lost,
                f"{lost} of {count_words(len(lines), 'line')} in {p.name} skipped ({bad} unreadable, "
                f"{skipped} without SPaT movements, {timeless} without a usable time)",
            )
        )
    facts: dict[str, object] = {
        "messages": len(msgs) - skipped,
        "intersections": sorted(ids),
    }
    return cols, issues, facts
