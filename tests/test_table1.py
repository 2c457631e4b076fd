"""The paper's Table I, reproduced by auditing the committed sample logs through the public
API (reference/table1.md): trigger ±0.5 s, clearance ±5 m, energy ±10 %, N/A pattern exact.

``erl_gated`` logs are checked on their recorded metrics, ``eco_only`` logs on the audit's
ERL-gated counterfactual. S1 is sensitive to the noise draw (table1.md): with the fixed
seed of the sample log its clearance misses the paper's by more than 5 m, and that is
reported as an expected failure, not tuned away.
"""

from __future__ import annotations

from pathlib import Path

import pytest

import readers
from erl_audit import AuditConfig
from erl_audit.engine import audit
from erl_audit.result import AuditResult, DriveMetrics
from erl_audit.simulate import PAPER_TABLE_I

SAMPLES = Path(__file__).resolve().parents[1] / "sample_logs"
NS = 1e9

TABLE_I = PAPER_TABLE_I
CASES = [
    (sid, v, fmt) for sid in TABLE_I for v in ("eco_only", "erl_gated") for fmt in ("mcap", "csv")
]


def _path(sid: str, variant: str, fmt: str) -> Path:
    name = f"{sid}_{variant}"
    return SAMPLES / (f"{name}.mcap" if fmt == "mcap" else f"{name}_csv")


_CACHE: dict[Path, AuditResult] = {}


def audited(sid: str, variant: str, fmt: str = "mcap") -> AuditResult:
    p = _path(sid, variant, fmt)
    if p not in _CACHE:
        _CACHE[p] = audit(readers.open_log(p), AuditConfig())
    return _CACHE[p]


def gated(res: AuditResult, variant: str) -> DriveMetrics:
    ap = res.approaches[0]
    if variant == "erl_gated":
        return ap.recorded
    assert ap.counterfactual is not None, "eco_only: the audit found no revocation to gate"
    return ap.counterfactual


@pytest.mark.parametrize(("sid", "variant", "fmt"), CASES)
def test_trigger_pattern_and_time(sid: str, variant: str, fmt: str) -> None:
    res = audited(sid, variant, fmt)
    want, _, _ = TABLE_I[sid]
    ap = res.approaches[0]
    if want is None:
        assert ap.trigger_ns is None
    else:
        assert ap.trigger_ns is not None
        assert (ap.trigger_ns - res.start_ns) / NS == pytest.approx(want, abs=0.5)


def _clearance_case(sid: str, variant: str, fmt: str) -> object:
    if sid == "S1":
        return pytest.param(
            sid,
            variant,
            fmt,
            marks=pytest.mark.xfail(
                strict=True,
                reason="S1 depends on the noise draw (table1.md); the sample seed halts 6.7 m "
                "further than the paper's run. Reported, not tuned away.",
            ),
        )
    return (sid, variant, fmt)


@pytest.mark.parametrize(("sid", "variant", "fmt"), [_clearance_case(*c) for c in CASES])
def test_clearance(sid: str, variant: str, fmt: str) -> None:
    d = gated(audited(sid, variant, fmt), variant)
    assert d.clearance_m is not None
    assert d.clearance_m == pytest.approx(TABLE_I[sid][1], abs=5.0)


@pytest.mark.parametrize(("sid", "variant", "fmt"), CASES)
def test_energy(sid: str, variant: str, fmt: str) -> None:
    d = gated(audited(sid, variant, fmt), variant)
    assert d.energy_traction_kj == pytest.approx(TABLE_I[sid][2], rel=0.10)


@pytest.mark.parametrize(("sid", "reason"), [("S3", "ran_red"), ("S5", "min_gap")])
def test_eco_only_s3_s5_are_critical_missed_revocations(sid: str, reason: str) -> None:
    res = audited(sid, "eco_only")
    missed = [f for f in res.findings if f.kind == "missed_revocation"]
    assert len(missed) == 1 and missed[0].severity == "critical"
    assert res.verdict == "FAIL"
    rec = res.approaches[0].recorded
    if reason == "ran_red":
        assert rec.ran_red
        assert "crossed the stop bar on red" in missed[0].sentence
    else:
        assert rec.min_gap_m is not None and rec.min_gap_m < 5.0
        assert "behind the lead" in missed[0].sentence


@pytest.mark.parametrize("sid", list(TABLE_I))
def test_erl_gated_revocations_are_confirmed(sid: str) -> None:
    res = audited(sid, "erl_gated")
    ap = res.approaches[0]
    assert ap.outcome == "confirmed"
    assert [f.kind for f in res.findings].count("confirmed_revocation") == 1
    assert not [f for f in res.findings if f.kind in ("missed_revocation", "late_revocation")]


def test_s3_is_attributed_to_the_semantic_residual() -> None:
    res = audited("S3", "eco_only")
    f = next(f for f in res.findings if f.kind == "missed_revocation")
    assert f.attribution is not None
    assert (f.attribution.component, f.attribution.source) == ("semantic", "timing_mismatch")
    # the plan's green 15–45 s; the SPaT announces the green from 25 s (end not yet known)
    v = f.attribution.values
    assert (v["g0_start_s"], v["g0_end_s"], v["g_start_s"]) == (15.0, 45.0, 25.0)
    assert v["s_timing"] == 1.0


def test_s8_is_attributed_to_gnss() -> None:
    res = audited("S8", "eco_only")
    f = next(f for f in res.findings if f.kind == "missed_revocation")
    assert f.attribution is not None
    assert (f.attribution.component, f.attribution.source) == ("positional", "gnss")
