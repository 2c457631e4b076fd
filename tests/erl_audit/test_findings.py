"""Findings facts derived once (issue 11): integrity tick counts, intervals clipped to the
log, the red crossing shared by ``ran_red`` and ``recorded_hazard``, the attribution's
figures — on constructed logs whose values are set by hand."""

from __future__ import annotations

import re
from collections.abc import Iterable

import numpy as np
import numpy.typing as npt
import pytest

from erl_audit.config import AuditConfig
from erl_audit.engine import audit
from erl_audit.model import DriveLog
from erl_audit.result import INTEGRITY_CLASSES, Finding
from tests.erl_audit.conftest import NS, T0, lead_table, make_log, secs, spat_table, times

CFG = AuditConfig()
F64 = npt.NDArray[np.float64]


def _truth_log() -> DriveLog:
    # belief = GNSS = 10 t: r_pos = 0, τ = 1, the trust bound 0. Truth is 3 m ahead on
    # [2, 4) s (misleading: 3 m ≤ AL 11.98 m) and 20 m ahead on [6, 7) s (hazardously
    # misleading: bound 0 < AL < 20 m): 20 and 10 of the ticks 0.0, 0.1, …, 10.0
    to = times(10, 50)
    x = secs(to)
    off = np.where((x >= 2) & (x < 4), 3.0, 0.0) + np.where((x >= 6) & (x < 7), 20.0, 0.0)
    return make_log(
        duration_s=10,
        speed=10.0,
        belief=lambda t: 10 * t,
        gnss=lambda t: 10 * t,
        extra={"truth": {"t_ns": to, "s_m": 10 * x + off}},
    )


def test_integrity_ticks_by_hand_and_equal_to_the_findings() -> None:
    res = audit(_truth_log(), CFG)
    assert dict(res.integrity_ticks) == {
        "misleading": 20,
        "hazardously_misleading": 10,
        "misleading_while_unavailable": 0,
        "evaluated": 101,
    }
    # the findings count the same ticks (one derivation)
    for cls in INTEGRITY_CLASSES:
        n = sum(
            int(str(f.evidence["ticks"]))
            for f in res.findings
            if f.kind == "bound_violation" and f.evidence["class"] == cls
        )
        assert n == res.integrity_ticks[cls]


def test_a_finding_never_runs_past_the_log() -> None:
    # a lead 2 m ahead (below g_min 5 m) for the whole 5 s log: the hazard runs to 5.0 s,
    # not to the last tick + 0.1 s
    tl_ = times(5, 10)
    log = make_log(
        duration_s=5,
        speed=10.0,
        belief=lambda x: 10 * x,
        lidar=lambda x: 10 * x,
        extra={"lead": lead_table(tl_, 2.0, 10.0, 0.0)},
    )
    res = audit(log, CFG)
    end = log.end_ns
    assert end == T0 + 5 * NS
    hz = [f for f in res.findings if f.kind == "recorded_hazard"]
    assert len(hz) == 1
    assert hz[0].t_end_ns == end
    assert "to 5.0 s" in hz[0].sentence
    for f in res.findings:
        assert f.t_end_ns <= end and all(b <= end for _, b in f.spans())


def _red_log(spat_until_s: float) -> DriveLog:
    # 10 m/s from s = 0, the bar (signal group 1) at 50 m: crossing at 5.0 s. SPaT says red
    # once a second from 0 s up to spat_until_s
    return make_log(
        duration_s=8,
        speed=10.0,
        belief=lambda x: 10 * x,
        lidar=lambda x: 10 * x,
        bar_s_m=50.0,
        extra={
            "truth": {"t_ns": times(8, 50), "s_m": 10 * secs(times(8, 50))},
            "spat": spat_table(times(spat_until_s, 1), "red"),
            "control": {"t_ns": times(8, 10), "mode": np.full(81, "eco")},
        },
    )


@pytest.mark.parametrize(("spat_until_s", "fresh"), [(8.0, True), (2.0, False)])
def test_ran_red_and_the_hazard_share_one_fresh_spat_rule(spat_until_s: float, fresh: bool) -> None:
    res = audit(_red_log(spat_until_s), CFG)
    ap = res.approaches[0]
    assert ap.signal.group == 1 and ap.signal.chosen_by == "stop_bar"
    assert ap.recorded.bar_crossing_ns == T0 + 5 * NS
    crossing = [f for f in res.findings if f.kind == "recorded_hazard" and "crossed" in f.sentence]
    if fresh:
        assert ap.recorded.bar_crossing_phase == "red"
        assert ap.recorded.ran_red and ap.recorded.red_crossing_ns == T0 + 5 * NS
        assert len(crossing) == 1 and crossing[0].severity == "critical"  # eco held
    else:
        # the last message (2 s) is 3 s old at the crossing: older than stale_after 2 s
        assert ap.recorded.bar_crossing_phase == "unknown"
        assert not ap.recorded.ran_red
        assert crossing == []


def test_attribution_carries_the_figures_of_its_rule() -> None:
    # LiDAR 20 m off from 3 s: the positional part of r̄ rises, nothing else does
    log = make_log(
        duration_s=10,
        speed=10.0,
        belief=lambda x: 10 * x,
        lidar=lambda x: 10 * x + np.where(x >= 3, 20.0, 0.0),
    )
    res = audit(log, CFG)
    f = next(f for f in res.findings if f.attribution is not None)
    att = f.attribution
    assert att is not None
    assert att.component == "positional" and att.source == "lidar"
    assert att.window_s == pytest.approx(3.0)
    # r = 20 m from tick 30 (3.0 s): r̄_k = 20·(1 − 0.9^(k−29)); τ < 0.45 ⇔ r̄ > 15·ln(1/0.45)
    # = 11.98 m ⇔ 0.9^(k−29) < 0.401 ⇔ k − 29 ≥ 9: the onset is tick 38 (3.8 s), and the
    # window starts 30 ticks earlier, at tick 8, where r̄ = 0
    assert f.t_start_ns == T0 + round(3.8 * NS)
    assert att.parts_m["positional"] == pytest.approx(20 * (1 - 0.9**9))
    assert att.parts_before_m["positional"] == 0.0
    assert att.shares["positional"] == pytest.approx(1.0)
    assert att.shares_before["positional"] == 0.0
    assert "rose most over the 3 s before (from 0.0 m to 12.3 m; its share from 0 % to 100 %)" in (
        f.sentence
    )


#: sentence patterns whose two numbers support a comparison: (regex, relation of the groups)
_COMPARISONS: tuple[tuple[str, str], ...] = (
    (r"Trust fell to ([-−]?[\d.]+) \(< τ_safe ([-−]?[\d.]+)\)", "<"),
    (r"closed to ([-−]?[\d.]+) m behind the lead \(g_min ([-−]?[\d.]+) m\)", "<"),
    (r"trust ([-−]?[\d.]+) was below the Theorem 1 threshold τ_adm up to ([-−]?[\d.]+)", "<"),
    (r"at or above τ_safe ([-−]?[\d.]+) \(min ([-−]?[\d.]+)\)", "<="),
    (r"by up to ([-−]?[\d.]+) m", ">0"),
)


def _num(shown: str) -> float:
    return float(shown.replace("−", "-"))  # a shown minus is U+2212


def sentence_comparisons(sentence: str) -> list[tuple[float, float, str]]:
    """Every (shown a, shown b, relation) a sentence states."""
    out = []
    for pat, rel in _COMPARISONS:
        for m_ in re.finditer(pat, sentence):
            if rel == ">0":
                out.append((_num(m_.group(1)), 0.0, ">"))
            else:
                out.append((_num(m_.group(1)), _num(m_.group(2)), rel))
    return out


def assert_sentences_agree(findings: Iterable[Finding]) -> int:
    n = 0
    for f in findings:
        for a, b, rel in sentence_comparisons(f.sentence):
            n += 1
            ok = {"<": a < b, "<=": a <= b, ">": a > b}[rel]
            assert ok, f"{a} {rel} {b} shown false in: {f.sentence}"
    return n


def test_shown_numbers_support_their_comparisons_on_constructed_logs() -> None:
    checked = 0
    for log in (_truth_log(), _red_log(8.0)):
        checked += assert_sentences_agree(audit(log, CFG).findings)
    # τ just below τ_safe: LiDAR 11.99 m off from the first tick, so r̄ = r = 11.99 m (the
    # EMA starts at r_0) > AL 11.978 m and τ = exp(−11.99/15) = 0.44963: at three decimals
    # "0.450", which would contradict "< 0.45"; four decimals are shown
    log = make_log(
        duration_s=40,
        speed=10.0,
        belief=lambda x: 10 * x,
        lidar=lambda x: 10 * x + 11.99,
    )
    res = audit(log, CFG)
    checked += assert_sentences_agree(res.findings)
    rev = [f for f in res.findings if f.kind == "revocation_required"]
    assert rev and rev[0].sentence.startswith("Trust fell to 0.4496 (< τ_safe 0.45) at t = 0.0 s")
    assert checked >= 3


@pytest.mark.slow
def test_shown_numbers_support_their_comparisons_on_the_sample_logs() -> None:
    from pathlib import Path

    from readers import open_log

    logs = sorted((Path(__file__).resolve().parents[2] / "sample_logs").glob("S*.mcap"))
    assert len(logs) == 20
    checked = sum(assert_sentences_agree(audit(open_log(p), CFG).findings) for p in logs)
    assert checked > 20
