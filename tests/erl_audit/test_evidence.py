"""The evidence artifact: the effective availability windows, the audited signal group and
the per-tick flags the report's lanes show, and its Parquet round trip."""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq

from erl_audit.config import AuditConfig
from erl_audit.engine import audit
from erl_audit.evidence import evidence_from_table, evidence_table
from tests.erl_audit.conftest import NS, T0, const, lead_table, make_log, spat_table, times


def _lead_log() -> object:
    # lead at 10 Hz for 0–3 s and 5–10 s: a 2 s hole; GNSS at 10 Hz
    t = times(10.0, 10.0)
    t = t[(t < T0 + 3 * NS + 1) | (t >= T0 + 5 * NS)]
    return make_log(
        speed=5.0,
        belief=lambda x: 5.0 * x,
        gnss=lambda x: 5.0 * x,
        extra={"lead": lead_table(t, 30.0, 5.0, 0.0)},
    )


def test_lead_lane_uses_the_monitors_auto_window() -> None:
    # max_age_lead_s = 0 means auto: max(0.5 s, 1.5 x the median period 0.1 s) = 0.5 s
    res = audit(_lead_log(), AuditConfig(max_age_lead_s=0.0))  # type: ignore[arg-type]
    ev = res.evidence
    assert ev.max_age_s["lead"] == 0.5
    assert ev.max_age_s["gnss"] == 0.5
    flags = ev.get("lead_available")
    assert flags is not None
    t = (flags.t_ns - T0) / NS
    avail = np.asarray(flags["active"], dtype=bool)
    # the last sample before the hole is at 3.0 s: available while the age is < 0.5 s
    np.testing.assert_array_equal(avail, (t < 3.5 - 1e-9) | (t >= 5.0 - 1e-9))


def test_audit_json_documents_index_group_and_windows() -> None:
    from erl_audit.output import result_dict

    log = make_log(
        speed=5.0,
        belief=lambda x: 5.0 * x,
        gnss=const(0.0),
        bar_s_m=80.0,
        extra={"spat": spat_table(times(10.0, 1.0), "green")},
    )
    res = audit(log)
    doc = result_dict(res)
    assert "count from 0" in doc["approach_index"] and "index + 1" in doc["approach_index"]
    # the stop bar's group, stated once (the core's signal view)
    assert [a["signal"] for a in doc["approaches"]] == [{"group": 1, "chosen_by": "stop_bar"}]
    assert all("signal_group" not in a for a in doc["approaches"])
    # the windows are stated once in audit.json (sensors) and the evidence carries the same
    assert "availability_max_age_s" not in doc
    assert doc["sensors"]["gnss"]["max_age_s"] == 0.5
    assert res.evidence.max_age_s == {"gnss": 0.5, "spat": AuditConfig().stale_after_s}


def test_evidence_parquet_round_trip(tmp_path: object) -> None:
    res = audit(_lead_log())  # type: ignore[arg-type]
    path = f"{tmp_path}/evidence.parquet"
    pq.write_table(evidence_table(res.evidence), path)
    back = evidence_from_table(pq.read_table(path))
    assert back.columns == res.evidence.columns
    assert dict(back.channel_rows) == dict(res.evidence.channel_rows)
    assert back.max_age_s == res.evidence.max_age_s
    for name in res.evidence.columns:
        a, b = res.evidence.get(name), back.get(name)
        assert a is not None and b is not None
        for col in a.names:
            np.testing.assert_array_equal(np.asarray(a[col]), np.asarray(b[col]), err_msg=name)


def test_evidence_keeps_the_audited_signal_group_only() -> None:
    # SPaT for two groups; group 2 is broadcast three times as often, but the stop bar is
    # controlled by group 1: the monitor audits group 1, and so does the evidence
    t1 = times(10.0, 1.0)
    t2 = times(10.0, 3.0)
    spat = {
        "t_ns": np.concatenate([t1, t2]),
        "signal_group": np.concatenate([np.ones(len(t1), np.int64), np.full(len(t2), 2)]),
        "phase": np.array(["green"] * len(t1) + ["red"] * len(t2)),
    }
    order = np.argsort(spat["t_ns"], kind="stable")
    spat = {k: np.asarray(v)[order] for k, v in spat.items()}
    log = make_log(speed=5.0, belief=lambda x: 5.0 * x, bar_s_m=80.0, extra={"spat": spat})
    ev = audit(log).evidence
    assert ev.signal_groups == (1,)
    rows = ev.get("spat")
    assert rows is not None and len(rows) == len(t1)
    assert set(np.asarray(rows["signal_group"]).tolist()) == {1}
    assert set(np.asarray(rows["phase"]).tolist()) == {"green"}


def test_get_takes_a_series_block_or_its_scattered_rows() -> None:
    """A series in one block of rows (as the evidence is built) and one whose rows are
    scattered (a hand-made table) give the same rows as comparing every row's series."""
    from dataclasses import replace

    from erl_audit.model import Table

    ev = audit(_lead_log()).evidence  # type: ignore[arg-type]
    names = np.asarray(ev.samples["series"])
    order = np.argsort(np.arange(len(names)) % 2, kind="stable")  # even rows first, then odd
    shuffled = replace(
        ev, samples=Table({c: np.asarray(ev.samples[c])[order] for c in ev.samples.names})
    )
    for e in (ev, shuffled):
        for name in ev.columns:
            got = e.get(name)
            want = np.asarray(e.samples["series"]) == name
            assert got is not None and len(got) == int(want.sum()) > 0, name
            np.testing.assert_array_equal(np.asarray(got.t_ns), np.asarray(e.samples.t_ns)[want])
    assert ev.get("no such series") is None
