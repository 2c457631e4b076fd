"""Property-based fuzzing of the CSV, JSON and ODE SPaT decoders: only erl_audit errors escape."""

from __future__ import annotations

import contextlib
import json
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from erl_audit.errors import ErlAuditError
from readers import foreign_csv, foxglove, mapping, ode_spat, ros2
from readers.plugin import DECODE_ERRORS

FAST = settings(max_examples=600, deadline=None, suppress_health_check=[HealthCheck.too_slow])

json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**70), 2**70) | st.floats() | st.text(max_size=12),
    lambda kids: (
        st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=10), kids, max_size=5)
    ),
    max_leaves=25,
)
ode_keys = st.sampled_from(
    [
        "payload",
        "data",
        "intersectionStateList",
        "intersectionStatelist",
        "states",
        "movementList",
        "signalGroup",
        "state_time_speed",
        "movementEventList",
        "eventState",
        "timing",
        "minEndTime",
        "maxEndTime",
        "likelyTime",
        "moy",
        "timeStamp",
        "id",
        "metadata",
        "odeReceivedAt",
    ]
)
ode_like = st.recursive(
    st.none()
    | st.integers(-5, 40000)
    | st.text(max_size=8)
    | st.sampled_from(["STOP_AND_REMAIN", "DARK", "@MINUTE_OF_YEAR@"]),
    lambda kids: st.lists(kids, max_size=3) | st.dictionaries(ode_keys, kids, max_size=4),
    max_leaves=30,
)


@FAST
@given(st.lists(ode_like, min_size=1, max_size=4), st.integers(-(2**62), 2**62))
def test_ode_decoder(msgs: list[Any], t0: int) -> None:
    cols, skipped, _ = ode_spat.decode_ode_messages(msgs, np.full(len(msgs), t0, dtype=np.int64))
    assert 0 <= skipped <= len(msgs)
    assert len({len(v) for v in cols.values()}) == 1


def _dumps(v: Any) -> bytes:
    return json.dumps(v).encode()  # stdlib: big integers and NaN too (orjson then rejects them)


def _as_engine(fn: Any, payloads: list[bytes]) -> int:
    """Decode as the engine does (batch, then one by one on DECODE_ERRORS); rows returned."""
    t = np.arange(len(payloads), dtype=np.int64)
    try:
        return len(fn(payloads, t)["t_ns"])
    except DECODE_ERRORS:
        rows = 0
        for i, p in enumerate(payloads):
            with contextlib.suppress(*DECODE_ERRORS):
                rows += len(fn([p], t[i : i + 1])["t_ns"])
        return rows


@FAST
@given(st.lists(st.binary(max_size=60) | json_values.map(_dumps), min_size=1, max_size=4))
def test_json_channel_decoders(payloads: list[bytes]) -> None:
    # anything else than the engine's DECODE_ERRORS (counted as undecodable) would escape
    for fn in (
        ode_spat._decode_batch,
        foxglove.decode_location_fix_json,
        foxglove.decode_pose_json,
    ):
        assert _as_engine(fn, payloads) >= 0


@FAST
@given(st.lists(st.binary(max_size=200), min_size=1, max_size=5))
def test_cdr_decoders_never_raise(payloads: list[bytes]) -> None:
    t = np.arange(len(payloads), dtype=np.int64)
    for fn in (
        ros2.decode_navsatfix,
        ros2.decode_odometry,
        ros2.decode_pose,
        ros2.decode_pose_cov,
        ros2.decode_imu,
    ):
        cols = fn(payloads, t)
        n_bad = int(cols.get("__skipped__", np.zeros(1, np.int64))[0])
        assert len(cols["t_ns"]) + n_bad == len(payloads)


cells = st.text(alphabet='0123456789.-+eE:TZ ,"abc\n', max_size=14)


@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.lists(st.lists(cells, min_size=3, max_size=3), max_size=6),
    st.sampled_from([None, "epoch_s", "epoch_ms", "epoch_ns", "iso8601"]),
    st.sampled_from([{}, {"speed_mps": "km/h"}]),
)
def test_foreign_csv(rows: list[list[str]], fmt: str | None, units: dict[str, str]) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        f = Path(tmp) / "odo.csv"
        text = "t,v,w\n" + "\n".join(",".join(r) for r in rows)
        f.write_text(text, encoding="utf-8")
        body: dict[str, Any] = {"time_column": "t", "fields": {"speed_mps": "v"}, "units": units}
        if fmt is not None:
            body["time_format"] = fmt
        lm = mapping.parse_mapping({"channels": {"odometry": body}})
        with contextlib.suppress(ErlAuditError):
            foreign_csv.read_foreign_csv(f, mapping=lm)


@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.lists(st.binary(max_size=80) | ode_like.map(lambda m: b"SPAT,12," + _dumps(m)), max_size=5)
)
def test_spat_file(lines: list[bytes]) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        f = Path(tmp) / "s.jsonl"
        f.write_bytes(b"\n".join(lines))
        with contextlib.suppress(ErlAuditError):
            ode_spat.read_spat_file(f, start_ns=10**18)


@settings(max_examples=300, deadline=None)
@given(st.dictionaries(st.sampled_from(["log", "channels", "x"]), json_values, max_size=3))
def test_mapping_documents(doc: dict[str, Any]) -> None:
    with contextlib.suppress(ErlAuditError):
        mapping.parse_mapping(doc)
