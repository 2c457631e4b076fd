"""Motion events (erl_audit/events.py) and the rest of DESIGN §6 as the metrics report it,
on drives whose stops are placed by hand."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import pytest

from erl_audit import events as ev
from erl_audit.config import AuditConfig
from erl_audit.engine import audit
from erl_audit.model import StopBar
from erl_audit.result import Stop
from tests.erl_audit.conftest import NS, T0, make_log, secs, times

CFG = AuditConfig()
F64 = npt.NDArray[np.float64]


def test_rest_is_the_last_stop_not_left_again() -> None:
    t = T0 + np.arange(8, dtype=np.int64) * NS
    #           moving, halt (left again), moving, halt to the end
    u = np.array([3.0, 0.0, 0.0, 2.0, 2.0, 0.0, 0.0, 0.0])
    assert ev.rest(t, u, 0.1, int(t[-1])) == ev.Rest(int(t[5]), True)
    # still moving at the end: no rest, the end
    assert ev.rest(t, np.array([3.0, 0.0, 0.0, 2.0, 2.0, 2.0, 2.0, 2.0]), 0.1, 0) == ev.Rest(
        int(t[-1]), False
    )
    # standing the whole window: at rest from its start
    assert ev.rest(t, np.zeros(8), 0.1, 0) == ev.Rest(int(t[0]), True)
    assert ev.rest(t[:0], u[:0], 0.1, 42) == ev.Rest(42, False)


def test_stops_are_every_halt_where_it_began() -> None:
    t = T0 + np.arange(8, dtype=np.int64) * NS
    u = np.array([3.0, 0.0, 0.0, 2.0, 2.0, 0.0, 0.0, 0.0])
    s = np.array([0.0, 3.0, 3.0, 3.0, 5.0, 7.0, 7.0, 7.0])
    assert ev.stops(t, u, 0.1, t, s) == (
        Stop(int(t[1]), int(t[2]), 3.0),
        Stop(int(t[5]), int(t[7]), 7.0),
    )


def test_crossing_interpolates_between_samples() -> None:
    t = T0 + np.arange(4, dtype=np.int64) * NS
    s = np.array([40.0, 45.0, 55.0, 60.0])
    # 50 m is half-way between the samples at 1 s and 2 s
    assert ev.crossing_ns(t, s, StopBar(50.0)) == T0 + NS + NS // 2
    assert ev.crossing_ns(t, s, StopBar(30.0)) is None  # past it from the first sample
    assert ev.crossing_ns(t, s, StopBar(70.0)) is None


def _pause_drive(pause_then_halt: bool) -> tuple[F64, F64]:
    """4 m/s to 20.4 m (5.1 s), a pause to 10 s, 4 m/s again: to 84.2 m at 25.95 s and halt
    there (pause_then_halt), or on to the end of the 40 s log."""
    end = 25.95 if pause_then_halt else 41.0  # past the 40 s log: still moving at its end

    def u(x: F64) -> F64:
        return np.where((x < 5.1) | ((x >= 10.0) & (x < end)), 4.0, 0.0)

    def s(x: F64) -> F64:
        return 4.0 * np.clip(x, 0, 5.1) + 4.0 * np.clip(x - 10.0, 0, end - 10.0)

    return u(secs(times(40, 100))), s(secs(times(40, 100)))


@pytest.mark.parametrize("halts_at_the_end", [True, False])
def test_a_pause_is_a_stop_not_the_rest(halts_at_the_end: bool) -> None:
    u, s = _pause_drive(halts_at_the_end)
    to = times(40, 100)
    log = make_log(
        duration_s=40,
        odo_hz=100,
        speed=lambda x: u,
        belief=lambda x: s,
        extra={"truth": {"t_ns": to, "s_m": s}, "gnss": {"t_ns": to[::10], "s_m": s[::10]}},
        bar_s_m=150.0,
    )
    ap = audit(log, CFG).approaches[0]
    rec = ap.recorded
    assert ap.position_source == "truth"
    assert rec.stops[0].s_m == pytest.approx(20.4)
    assert rec.stops[0].t_start_ns == T0 + round(5.1 * NS)
    if halts_at_the_end:
        # paused at 20.4 m, drove on, came to rest at 84.2 m: the rest is 84.2 m
        assert rec.stopped
        assert rec.rest_s_m == pytest.approx(84.2)
        assert rec.rest_ns == T0 + round(25.95 * NS)
        assert rec.clearance_m == pytest.approx(150.0 - 84.2)
        assert len(rec.stops) == 2
    else:
        # its only halt came before it drove on to the end (4·5.1 + 4·30 = 140.4 m): not at rest
        assert not rec.stopped
        assert rec.rest_s_m == pytest.approx(140.4)
        assert rec.rest_ns == T0 + 40 * NS
        assert len(rec.stops) == 1
