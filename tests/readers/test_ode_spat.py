"""J2735 SPaT in the ODE JSON shape: the real SPATs.csv, TimeMarks, phases, an MCAP channel."""

from __future__ import annotations

import datetime as dt
from pathlib import Path

import numpy as np
import orjson
import pytest
from mcap.writer import Writer

from erl_audit.model import NO_TIME
from readers import _mcap_io, ode_spat
from tests.real_data import real

REAL = real("ode_spat", "SPATs.csv")
NS = 10**9


@pytest.fixture(scope="module")
def spat() -> tuple[dict[str, np.ndarray], list[object]]:
    if not REAL.is_file():
        pytest.skip("shared/data/real/ode_spat is not present")
    cols, issues, facts = ode_spat.read_spat_file(REAL)
    assert facts == {"messages": 34, "intersections": [12101]}
    return cols, list(issues)


def test_every_message_decoded(spat: tuple[dict[str, np.ndarray], list[object]]) -> None:
    cols, issues = spat
    assert issues == []
    lines = REAL.read_text(encoding="utf-8").splitlines()
    assert len(lines) == 34
    n_mov = sum(
        len(
            orjson.loads(ln.split(",", 2)[2])["payload"]["data"]["intersectionStateList"][
                "intersectionStatelist"
            ][0]["states"]["movementList"]
        )
        for ln in lines
    )
    assert len(cols["t_ns"]) == n_mov == 272
    # the log time is start + delay_ms: the first message at 12 ms, the last at 3717 ms
    assert cols["t_ns"][0] == 12_000_000
    assert cols["t_ns"][-1] == 3_717_000_000
    assert set(np.unique(cols["t_ns"]).tolist()) == {
        int(ln.split(",")[1]) * 1_000_000 for ln in lines
    }


def test_hand_checked_values(spat: tuple[dict[str, np.ndarray], list[object]]) -> None:
    cols, _ = spat
    first = cols["t_ns"] == 12_000_000
    g = cols["signal_group"][first].tolist()
    assert g == [1, 2, 3, 4, 5, 6, 7, 8]
    ph = dict(zip(g, cols["phase"][first].tolist(), strict=True))
    assert ph[1] == "red"  # STOP_AND_REMAIN
    assert ph[3] == "green"  # PROTECTED_MOVEMENT_ALLOWED
    # group 1: minEndTime 1901 tenths after the hour of the log time (epoch 0 here): 190.1 s
    assert cols["min_end_ns"][first][0] == 190_100_000_000
    # group 3: minEndTime 1184, maxEndTime 1191
    assert cols["min_end_ns"][first][2] == 118_400_000_000
    assert cols["max_end_ns"][first][2] == 119_100_000_000
    assert (cols["likely_end_ns"] == NO_TIME).all()  # likelyTime is null throughout
    assert sorted(set(cols["phase"].tolist())) == ["green", "red", "yellow"]


def test_phase_mapping() -> None:
    assert ode_spat.phase_of("STOP_AND_REMAIN") == "red"
    assert ode_spat.phase_of("stop-And-Remain") == "red"
    assert ode_spat.phase_of("PERMISSIVE_MOVEMENT_ALLOWED") == "green"
    assert ode_spat.phase_of("protected-Movement-Allowed") == "green"
    assert ode_spat.phase_of("PROTECTED_CLEARANCE") == "yellow"
    assert ode_spat.phase_of("permissive-clearance") == "yellow"
    assert ode_spat.phase_of("DARK") == "dark"
    assert ode_spat.phase_of("STOP_THEN_PROCEED") == "unknown"
    assert ode_spat.phase_of("PRE_MOVEMENT") == "unknown"
    assert ode_spat.phase_of(None) == "unknown"
    assert ode_spat.phase_of(3) == "red"
    assert ode_spat.phase_of(6) == "green"
    assert ode_spat.phase_of(8) == "yellow"


def test_timemarks() -> None:
    hour = int(dt.datetime(2024, 5, 1, 14, tzinfo=dt.UTC).timestamp()) * NS
    ref = np.full(4, hour + 600 * NS, dtype=np.int64)  # 14:10:00
    tm = np.array([6300, 36001, 100, 36000], dtype=np.int64)
    out = ode_spat.timemark_to_ns(tm, ref)
    assert out[0] == hour + 630 * NS  # 14:10:30
    assert out[1] == NO_TIME  # unknown
    assert out[2] == hour + 10 * NS  # 14:00:10 is before 14:10 but within the half hour
    assert out[3] == hour + 3600 * NS  # leap-second mark: the end of the hour
    late = np.array([hour + 3590 * NS], dtype=np.int64)  # 14:59:50, end mark 15:00:10
    assert ode_spat.timemark_to_ns(np.array([100]), late)[0] == hour + 3610 * NS


def _ode(moy: object, ms: object, state: str, min_end: int) -> bytes:
    return orjson.dumps(
        {
            "metadata": {"odeReceivedAt": "@ISO_DATE_TIME@"},
            "payload": {
                "data": {
                    "timeStamp": moy,
                    "intersectionStateList": {
                        "intersectionStatelist": [
                            {
                                "id": {"id": 7},
                                "moy": moy,
                                "timeStamp": ms,
                                "states": {
                                    "movementList": [
                                        {
                                            "signalGroup": 2,
                                            "state_time_speed": {
                                                "movementEventList": [
                                                    {
                                                        "eventState": state,
                                                        "timing": {
                                                            "minEndTime": min_end,
                                                            "maxEndTime": 36001,
                                                        },
                                                    }
                                                ]
                                            },
                                        }
                                    ]
                                },
                            }
                        ]
                    },
                }
            },
        }
    )


def test_mcap_json_channel_uses_the_message_minute_of_year(tmp_path: Path) -> None:
    log_t = int(dt.datetime(2024, 3, 1, 8, 0, 5, tzinfo=dt.UTC).timestamp()) * NS
    moy = (31 + 29) * 1440 + 8 * 60  # 2024-03-01 08:00 (leap year)
    p = tmp_path / "s.mcap"
    with p.open("wb") as fh:
        w = Writer(fh)
        w.start(profile="", library="test")
        sid = w.register_schema("OdeSpatPayload", "jsonschema", b"{}")
        cid = w.register_channel("/v2x/spat", "json", sid)
        w.add_message(
            cid,
            log_time=log_t,
            data=_ode(moy, 4000, "PROTECTED_MOVEMENT_ALLOWED", 150),
            publish_time=log_t,
        )
        w.add_message(
            cid,
            log_time=log_t + NS,
            data=_ode("@MINUTE_OF_YEAR@", "@MILLI_OF_MINUTE@", "DARK", 200),
            publish_time=log_t,
        )
        w.add_message(cid, log_time=log_t + 2 * NS, data=b'{"payload": {}}', publish_time=log_t)
        w.finish()  # type: ignore[no-untyped-call]
    content = _mcap_io.read_mcap_content(p, [ode_spat.ode_spat_factory])
    s = content.columns["spat"]
    hour = int(dt.datetime(2024, 3, 1, 8, tzinfo=dt.UTC).timestamp()) * NS
    assert s["phase"].tolist() == ["green", "dark"]
    assert s["min_end_ns"].tolist() == [hour + 15 * NS, hour + 20 * NS]
    assert s["max_end_ns"].tolist() == [NO_TIME, NO_TIME]
    assert [q.count for q in content.quality if q.kind == "skipped"] == [1]


def test_json_lines_file(tmp_path: Path) -> None:
    f = tmp_path / "spat.jsonl"
    msg = orjson.loads(_ode(100, 0, "STOP_AND_REMAIN", 36001))
    msg["metadata"]["odeReceivedAt"] = "2024-01-01T01:40:00.5Z"
    f.write_bytes(orjson.dumps(msg) + b"\nnot json\n")
    cols, issues, _ = ode_spat.read_spat_file(f)
    t = int(dt.datetime(2024, 1, 1, 1, 40, tzinfo=dt.UTC).timestamp()) * NS + NS // 2
    assert cols["t_ns"].tolist() == [t]
    assert cols["min_end_ns"].tolist() == [NO_TIME]
    assert issues[0].count == 1
