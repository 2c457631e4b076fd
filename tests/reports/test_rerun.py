"""Tests of the Rerun output: write an .rrd from a hand-built AuditResult, read it back."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest
import rerun as rr
from rerun.chunk import RrdReader

from erl_audit.config import AuditConfig
from erl_audit.errors import UsageError
from erl_audit.evidence import build_evidence
from erl_audit.model import DriveLog, LogMeta, Route, StopBar, Table
from erl_audit.result import TIMELINE_COLUMNS, AuditResult, Finding
from reports import rerun_log

T0 = 1_700_000_000_000_000_000  # log start, ns
TICK0 = T0 + 200_000_000  # first tick 0.2 s after the log start
N_TICKS = 50
DT = 100_000_000


@pytest.fixture(autouse=True)
def _strict() -> Iterator[None]:
    rr.set_strict_mode(True)
    yield


def _log_1d(*, geo: bool = False) -> DriveLog:
    t50 = T0 + np.arange(300, dtype=np.int64) * 20_000_000  # 6 s at 50 Hz
    t10 = T0 + 10_000_000 + np.arange(60, dtype=np.int64) * DT  # 10 Hz, first at +10 ms
    s_true = 10.0 * (t50 - T0) / 1e9
    valid = np.ones(60, dtype=bool)
    valid[5] = False
    channels: dict[str, dict[str, npt.ArrayLike]] = {
        "odometry": {"t_ns": t50, "speed_mps": np.full(300, 10.0)},
        "belief": {"t_ns": t50, "s_m": s_true + 0.5},
        "gnss": {"t_ns": t10, "s_m": 10.0 * (t10 - T0) / 1e9 + 1.0, "valid": valid},
        "lidar": {"t_ns": t10 + 5_000_000, "s_m": 10.0 * (t10 + 5_000_000 - T0) / 1e9},
        "truth": {"t_ns": t50, "s_m": s_true},
        "spat": {
            "t_ns": T0 + np.arange(6, dtype=np.int64) * 1_000_000_000,
            "signal_group": np.ones(6, dtype=np.int64),
            "phase": np.array(["red", "red", "green", "green", "yellow", "red"]),
        },
    }
    route = Route(
        stop_bars=(StopBar(50.0, 1, name="bar A"),),
        centerline_xy_m=((0.0, 0.0), (100.0, 0.0)) if geo else (),
    )
    meta = LogMeta(
        log_id="drive-007",
        route=route,
        geo_origin=(48.0, 11.0, 500.0) if geo else None,
    )
    return DriveLog(channels, meta)


def _timeline() -> Table:
    t = TICK0 + np.arange(N_TICKS, dtype=np.int64) * DT
    k = np.arange(N_TICKS, dtype=np.float64)
    cols: dict[str, npt.ArrayLike] = {}
    for name in TIMELINE_COLUMNS:
        cols[name] = np.full(N_TICKS, np.nan)
    cols["t_ns"] = t
    cols["approach"] = np.zeros(N_TICKS, dtype=np.int64)
    cols["s_hat_m"] = 2.0 + k
    cols["u_mps"] = np.full(N_TICKS, 10.0)
    gnss = 1.0 + 0.01 * k
    gnss[10:15] = np.nan  # an outage
    cols["delta_gnss_m"] = gnss
    cols["delta_lidar_m"] = 0.5 + 0.0 * k
    cols["r_pos_m"] = 0.5 + 0.1 * k
    cols["r_env_m"] = np.where(k >= 25, 7.5, 0.0)
    cols["r_m"] = np.asarray(cols["r_pos_m"]) + np.asarray(cols["r_env_m"])
    cols["r_bar_m"] = 0.4 * k
    cols["tau"] = np.exp(-0.4 * k / 15.0)
    cols["s_sem"] = np.where(k >= 25, 0.5, 0.0)
    cols["rho"] = np.zeros(N_TICKS)
    margin = np.where(k < 20, np.nan, 40.0 - k)
    cols["margin_m"] = margin
    cols["tau_adm"] = np.exp(-margin / 15.0)
    cols["authority"] = np.where(k < 30, 1, 0).astype(np.int64)
    rec = np.where(k < 35, 1, 0).astype(np.int64)
    rec[:3] = -1
    cols["authority_recorded"] = rec
    cols["phase"] = np.array(["red"] * N_TICKS)
    cols["admissible"] = np.ones(N_TICKS, dtype=bool)
    cols["constraint"] = np.ones(N_TICKS, dtype=np.int64)
    return Table(cols)


FINDINGS = (
    Finding(
        kind="late_revocation",
        severity="critical",
        t_start_ns=TICK0 + 30 * DT,
        t_end_ns=TICK0 + 35 * DT,
        approach=0,
        sentence="The vehicle kept eco authority 0.5 s after trust fell below τ_safe.",
    ),
    Finding(
        kind="data_quality",
        severity="minor",
        t_start_ns=TICK0 + 10 * DT,
        t_end_ns=TICK0 + 15 * DT,
        approach=-1,
        sentence="GNSS had a 0.5 s gap.",
    ),
)


def _result(log: DriveLog | None = None) -> AuditResult:
    log = log if log is not None else _log_1d()
    timeline = _timeline()
    return AuditResult(
        config=AuditConfig(),
        timeline=timeline,
        approaches=(),
        findings=FINDINGS,
        verdict="FAIL",
        manifest={},
        evidence=build_evidence(log, AuditConfig(), timeline.t_ns, (1,)),
    )


class _Entity:
    """Rows of one entity read back from an .rrd (non-static chunks, in time order)."""

    def __init__(self) -> None:
        self.time: list[npt.NDArray[np.int64]] = []
        self.t_rel: list[npt.NDArray[np.int64]] = []
        self.cols: dict[str, list[list[Any]]] = {}

    def add(self, rb: Any) -> None:
        self.time.append(np.asarray(rb.column("time").cast("int64").to_numpy(), dtype=np.int64))
        self.t_rel.append(np.asarray(rb.column("t_rel").cast("int64").to_numpy(), dtype=np.int64))
        for name in rb.column_names:
            if ":" in name:
                self.cols.setdefault(name, []).append(rb.column(name).to_pylist())

    @property
    def order(self) -> npt.NDArray[np.intp]:
        return np.argsort(np.concatenate(self.time), kind="stable")

    @property
    def times(self) -> npt.NDArray[np.int64]:
        return np.concatenate(self.time)[self.order]

    @property
    def rel(self) -> npt.NDArray[np.int64]:
        return np.concatenate(self.t_rel)[self.order]

    def rows(self, column: str) -> list[Any]:
        flat = [row for part in self.cols[column] for row in part]
        return [flat[i] for i in self.order]

    def scalars(self) -> npt.NDArray[np.float64]:
        return np.array([r[0] for r in self.rows("Scalars:scalars")], dtype=np.float64)

    def __len__(self) -> int:
        return int(sum(len(t) for t in self.time))


def _read(path: Path) -> tuple[dict[str, _Entity], dict[str, dict[str, list[Any]]]]:
    """(time-varying entities, static entities) of the recording, keyed without the '/'."""
    temporal: dict[str, _Entity] = {}
    static: dict[str, dict[str, list[Any]]] = {}
    for chunk in RrdReader(path).stream():
        entity = chunk.entity_path.lstrip("/")
        rb = chunk.to_record_batch()
        if chunk.is_static:
            cols = static.setdefault(entity, {})
            for name in rb.column_names:
                if ":" in name:
                    cols[name] = rb.column(name).to_pylist()
        else:
            temporal.setdefault(entity, _Entity()).add(rb)
    return temporal, static


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, AuditResult]:
    rr.set_strict_mode(True)
    result = _result()
    path = rerun_log.write_rrd(result, tmp_path_factory.mktemp("rrd") / "out" / "audit.rrd")
    return path, result


@pytest.fixture(scope="module")
def data(
    written: tuple[Path, AuditResult],
) -> tuple[dict[str, _Entity], dict[str, dict[str, list[Any]]]]:
    return _read(written[0])


TICK_ENTITIES = {
    "audit/trust/tau": "tau",
    "audit/trust/tau_adm": "tau_adm",
    "audit/residual/pos": "r_pos_m",
    "audit/residual/env": "r_env_m",
    "audit/residual/total": "r_m",
    "audit/residual/smoothed": "r_bar_m",
    "audit/innovation/gnss": "delta_gnss_m",
    "audit/innovation/lidar": "delta_lidar_m",
    "audit/indicator/semantic": "s_sem",
    "audit/indicator/interaction": "rho",
    "audit/authority/recomputed": "authority",
    "audit/admissibility/margin": "margin_m",
}


def test_every_entity_of_the_layout_is_present(data: Any) -> None:
    temporal, static = data
    assert set(rerun_log.ENTITY_PATHS) <= set(temporal) | set(static)
    # time-varying entities carry data, and have their style logged once as static
    for entity in rerun_log.ENTITY_PATHS:
        if entity not in ("world/map/track", "world/map/stop_bars", "audit/findings"):
            assert entity in temporal, entity
    assert static["world/position/belief"]["SeriesLines:names"] == [["belief s [m]"]]


def test_recording_identity_and_blueprint(written: tuple[Path, AuditResult]) -> None:
    reader = RrdReader(written[0])
    (rec,) = reader.recordings()
    assert rec.application_id == "erl_audit"
    assert rec.recording_id == "drive-007"  # the log id: a fleet opens side by side
    (bp,) = reader.blueprints()
    views: dict[str, str] = {}
    timeline = None
    for chunk in reader.stream(store=bp):
        rb = chunk.to_record_batch()
        if "ViewBlueprint:display_name" in rb.column_names:
            name = rb.column("ViewBlueprint:display_name").to_pylist()[0][0]
            views[name] = rb.column("ViewBlueprint:class_identifier").to_pylist()[0][0]
        if "TimePanelBlueprint:timeline" in rb.column_names:
            timeline = rb.column("TimePanelBlueprint:timeline").to_pylist()[0][0]
    assert views["Trust τ"] == "TimeSeries"
    assert views["Residuals [m]"] == "TimeSeries"
    assert views["Positions [m]"] == "TimeSeries"
    assert views["Findings"] == "TextLog"
    assert views["Map (local frame, m)"] == "2D"
    assert timeline == "time"


def test_tick_series_match_the_timeline(data: Any) -> None:
    temporal, _ = data
    tl = _timeline()
    t = tl.t_ns
    for entity, column in TICK_ENTITIES.items():
        e = temporal[entity]
        assert len(e) == N_TICKS, entity
        np.testing.assert_array_equal(e.times, t, err_msg=entity)
        np.testing.assert_array_equal(e.rel, t - T0, err_msg=entity)
        np.testing.assert_array_equal(
            e.scalars(), np.asarray(tl[column], dtype=np.float64), err_msg=entity
        )
    tau = temporal["audit/trust/tau"]
    assert tau.scalars()[0] == 1.0
    assert tau.scalars()[10] == pytest.approx(np.exp(-4.0 / 15.0), abs=0.0)
    assert tau.rel[0] == 200_000_000  # first tick 0.2 s after the log start
    assert np.all(temporal["audit/trust/tau_safe"].scalars() == 0.45)
    # NaN (no fix available) stays as a gap at its tick
    gnss = temporal["audit/innovation/gnss"].scalars()
    assert np.isnan(gnss[10:15]).all() and np.isfinite(gnss[:10]).all()


def test_recorded_authority_unknown_is_a_gap(data: Any) -> None:
    temporal, _ = data
    v = temporal["audit/authority/recorded"].scalars()
    assert len(v) == N_TICKS
    assert np.isnan(v[:3]).all()
    np.testing.assert_array_equal(v[3:], np.where(np.arange(3, N_TICKS) < 35, 1.0, 0.0))


def test_findings_are_events_at_their_onset(data: Any) -> None:
    temporal, _ = data
    f = temporal["audit/findings"]
    np.testing.assert_array_equal(f.times, [TICK0 + 10 * DT, TICK0 + 30 * DT])
    np.testing.assert_array_equal(f.rel, [1_200_000_000, 3_200_000_000])
    assert [r[0] for r in f.rows("TextLog:level")] == ["WARN", "CRITICAL"]
    texts = [r[0] for r in f.rows("TextLog:text")]
    assert texts[0] == "data_quality (minor, whole log): GNSS had a 0.5 s gap."
    # approach index 0 in the result is "approach 1" to a person (as in the HTML)
    assert texts[1].startswith("late_revocation (critical, approach 1): The vehicle kept")
    assert rerun_log.LEVEL_OF_SEVERITY == {
        "info": "INFO",
        "minor": "WARN",
        "major": "ERROR",
        "critical": "CRITICAL",
    }


def test_world_channels_at_their_own_timestamps(data: Any) -> None:
    temporal, static = data
    log = _log_1d()
    gnss = log["gnss"]
    valid = np.asarray(gnss["valid"], dtype=bool)
    e = temporal["world/position/gnss"]
    assert len(e) == 59  # the one invalid fix is omitted
    np.testing.assert_array_equal(e.times, gnss.t_ns[valid])
    np.testing.assert_allclose(e.scalars(), gnss.f("s_m")[valid], rtol=0, atol=0)
    belief = temporal["world/position/belief"]
    np.testing.assert_array_equal(belief.times, log["belief"].t_ns)
    assert belief.scalars()[50] == pytest.approx(10.0 * 1.0 + 0.5)  # s at +1 s
    speed = temporal["world/speed"]
    assert len(speed) == 300 and np.all(speed.scalars() == 10.0)
    phase = temporal["world/signal/phase"]
    np.testing.assert_array_equal(phase.scalars(), [0, 0, 2, 2, 1, 0])
    np.testing.assert_array_equal(phase.rel, np.arange(6) * 1_000_000_000)
    # 1-D log without a centerline: the map has points at (s, 0), at most one per tick
    truth = temporal["world/map/truth"]
    pts = np.array(truth.rows("Points2D:positions"))[:, 0, :]
    np.testing.assert_array_equal(truth.times, log["truth"].t_ns[::5])
    np.testing.assert_allclose(pts[:, 1], 0.0)
    np.testing.assert_allclose(pts[:, 0], log["truth"].f("s_m")[::5], rtol=1e-6)
    assert static["world/map/stop_bars"]["Points2D:positions"] == [[[50.0, 0.0]]]
    assert static["world/map/stop_bars"]["Points2D:labels"] == [["bar A"]]


def test_recording_id_override_and_stable_file(tmp_path: Path) -> None:
    path = rerun_log.write_rrd(_result(), tmp_path / "a.rrd", recording_id="fleet-night-3")
    (rec,) = RrdReader(path).recordings()
    assert rec.recording_id == "fleet-night-3"


def test_geographic_map_from_geo_origin(tmp_path: Path) -> None:
    result = _result(_log_1d(geo=True))
    path = rerun_log.write_rrd(result, tmp_path / "geo.rrd")
    temporal, static = _read(path)
    ll = np.array(temporal["world/map/belief"].rows("GeoPoints:positions"))[:, 0, :]
    assert len(ll) == 60  # 50 Hz belief, one point per 0.1 s tick period
    # east along the centerline from (48 N, 11 E): latitude stays, longitude grows
    np.testing.assert_allclose(ll[:, 0], 48.0, atol=1e-6)
    assert ll[0, 1] == pytest.approx(11.0 + 0.5 / (111_320 * np.cos(np.radians(48.0))), abs=1e-7)
    assert np.all(np.diff(ll[:, 1]) > 0)
    assert "GeoLineStrings:line_strings" in static["world/map/track"]
    (bp,) = RrdReader(path).blueprints()
    kinds = set()
    for chunk in RrdReader(path).stream(store=bp):
        rb = chunk.to_record_batch()
        if "ViewBlueprint:class_identifier" in rb.column_names:
            kinds.add(rb.column("ViewBlueprint:class_identifier").to_pylist()[0][0])
    assert "Map" in kinds and "2D" not in kinds


def test_two_dimensional_positions(tmp_path: Path) -> None:
    t = T0 + np.arange(100, dtype=np.int64) * 20_000_000
    x = np.linspace(0.0, 20.0, 100)
    log = DriveLog(
        {
            "odometry": {"t_ns": t, "speed_mps": np.full(100, 10.0)},
            "belief": {"t_ns": t, "x_m": x, "y_m": 2.0 * x},
            "gnss": {"t_ns": t[::5], "x_m": x[::5] + 1.0, "y_m": 2.0 * x[::5]},
        },
        LogMeta(log_id="planar"),
    )
    path = rerun_log.write_rrd(_result(log), tmp_path / "xy.rrd")
    temporal, static = _read(path)
    belief = temporal["world/position/belief"]
    xy = np.array(belief.rows("Scalars:scalars"))
    assert xy.shape == (100, 2)
    np.testing.assert_array_equal(xy[:, 0], x)
    np.testing.assert_array_equal(xy[:, 1], 2.0 * x)
    assert static["world/position/belief"]["SeriesLines:names"] == [
        ["belief x [m]", "belief y [m]"]
    ]
    pts = np.array(temporal["world/map/gnss"].rows("Points2D:positions"))[:, 0, :]
    np.testing.assert_allclose(pts[:, 0], x[::5] + 1.0, rtol=1e-6)


def test_stream_to_rejects_a_bad_url() -> None:
    with pytest.raises(UsageError, match="not a Rerun gRPC URL"):
        rerun_log.stream_to(_result(), "http://example.invalid")


def _check_against_result(path: Path, result: AuditResult) -> None:
    temporal, _ = _read(path)
    tl = result.timeline
    for entity, column in TICK_ENTITIES.items():
        e = temporal[entity]
        assert len(e) == len(tl), entity
        np.testing.assert_array_equal(e.times, tl.t_ns, err_msg=entity)
        np.testing.assert_array_equal(e.rel, tl.t_ns - result.start_ns, err_msg=entity)
        np.testing.assert_array_equal(
            e.scalars(), np.asarray(tl[column], dtype=np.float64), err_msg=entity
        )
    onsets = sorted(
        (f.t_start_ns, rerun_log.LEVEL_OF_SEVERITY[f.severity]) for f in result.findings
    )
    f = temporal["audit/findings"]
    np.testing.assert_array_equal(f.times, [t for t, _ in onsets])
    assert sorted(zip(f.times.tolist(), [r[0] for r in f.rows("TextLog:level")], strict=True)) == (
        onsets
    )
    for name in ("belief", "gnss", "truth"):
        table = result.evidence.get(name)
        assert table is not None
        valid = table.get("valid")
        n = int(np.count_nonzero(valid)) if valid is not None else len(table)
        assert len(temporal[f"world/position/{name}"]) == n


def test_simulated_scenario_through_the_real_audit(tmp_path: Path) -> None:
    simulate = pytest.importorskip("erl_audit.simulate").simulate
    audit = pytest.importorskip("erl_audit.engine").audit
    result = audit(simulate("S3", "eco_only"))
    assert len(result.findings) >= 2
    path = rerun_log.write_rrd(result, tmp_path / "S3" / "audit.rrd")
    (rec,) = RrdReader(path).recordings()
    assert rec.recording_id == result.log_id
    _check_against_result(path, result)


_ALL_SAMPLES = sorted((Path(__file__).parents[2] / "sample_logs").glob("*.mcap"))
#: a failing and a gated drive when committed (else the first two), to keep the run short
SAMPLE_LOGS = [p for p in _ALL_SAMPLES if p.stem in ("S3_eco_only", "S5_erl_gated")] or (
    _ALL_SAMPLES[:2]
)


@pytest.mark.parametrize("sample", SAMPLE_LOGS, ids=[p.stem for p in SAMPLE_LOGS])
def test_committed_sample_log(sample: Path, tmp_path: Path) -> None:
    readers = pytest.importorskip("readers")
    open_log = getattr(readers, "open_log", None)
    if open_log is None:
        pytest.skip("readers.open_log does not exist yet")
    audit = pytest.importorskip("erl_audit.engine").audit
    result = audit(open_log(sample))
    path = rerun_log.write_rrd(result, tmp_path / "audit.rrd")
    _check_against_result(path, result)


def test_signal_phase_is_the_audited_group_only(tmp_path: Path) -> None:
    # group 2 is broadcast more often than the audited group 1: Rerun shows group 1 (the
    # evidence's, i.e. the monitor's choice), not the commonest
    base = _log_1d()
    spat = base["spat"]
    t2 = T0 + 500_000_000 + np.arange(12, dtype=np.int64) * 500_000_000
    t = np.concatenate([spat.t_ns, t2])
    order = np.argsort(t, kind="stable")
    groups = np.concatenate([np.asarray(spat["signal_group"]), np.full(12, 2)])[order]
    phases = np.concatenate([np.asarray(spat["phase"]), np.array(["red"] * 12)])[order]
    chans = {k: dict(v.items()) for k, v in base.channels.items()}
    chans["spat"] = {"t_ns": t[order], "signal_group": groups, "phase": phases}
    log = DriveLog(chans, base.meta)
    path = rerun_log.write_rrd(_result(log), tmp_path / "groups.rrd")
    temporal, _ = _read(path)
    assert len(temporal["world/signal/phase"]) == 6  # the six group-1 messages
    assert not any(e.startswith("world/signal/group_") for e in temporal)


_MANY = """
import os, sys
from erl_audit.artifacts import load_result
from reports.rerun_log import write_rrd
result = load_result(sys.argv[1])
def threads():
    return len(os.listdir("/proc/self/task"))
write_rrd(result, sys.argv[2])
after_one = threads()
for _ in range(40):
    write_rrd(result, sys.argv[2])
print(after_one, threads())
"""


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="counts threads in /proc")
def test_recordings_are_released_after_each_file(tmp_path: Path) -> None:
    """A fleet worker writes one recording per log: 40 more files leave no thread behind
    (rerun 0.41 kept each dropped recording's threads and buffers, ~4 threads a file)."""
    import subprocess
    import sys

    from erl_audit.app.cli import main
    from tests.conftest import SAMPLES

    out = tmp_path / "out"
    args = ["audit", str(SAMPLES / "S0_eco_only.mcap"), "-o", str(out), "--no-html", "--no-rrd"]
    assert main([*args, "-q"]) == 0
    (folder,) = (p.parent for p in out.glob("*/audit.json"))
    done = subprocess.run(
        [sys.executable, "-c", _MANY, str(folder), str(tmp_path / "x.rrd")],
        capture_output=True,
        text=True,
        check=True,
        cwd=Path(__file__).parents[2],
    )
    after_one, after_41 = map(int, done.stdout.split())
    assert after_41 <= after_one  # the recording threads of each file ended with it


@pytest.mark.parametrize("bad_first", [False, True])
def test_geo_track_converted_at_kept_points_is_the_whole_conversion_thinned(
    bad_first: bool,
) -> None:
    """Converting only the points the map keeps gives the track that converting every
    point and thinning after gives, also when a kept point converts to no position (a
    1e300 m offset: pymap3d gives NaN), where the next point of its tick is kept."""
    from types import SimpleNamespace

    from erl_audit.config import AuditConfig

    result: Any = SimpleNamespace(evidence=SimpleNamespace(geo_origin=(48.0, 11.0, 500.0)))
    t = np.int64(T0) + np.arange(50, dtype=np.int64) * 20_000_000  # 50 Hz, 1 s
    xy = np.stack([np.linspace(0.0, 10.0, 50), np.linspace(0.0, -3.0, 50)], axis=1)
    if bad_first:
        xy[0, 0] = 1e300
    period = round(AuditConfig().dt_s * 1e9)
    with np.errstate(over="ignore", invalid="ignore"):  # pymap3d's squares of 1e300
        got = rerun_log._geo_thinned(result, rerun_log._Track(t, xy), T0, period)
        whole = rerun_log._Track(t, rerun_log._enu_to_geo(result, xy))
    want = rerun_log._thin(whole, T0, period)
    np.testing.assert_array_equal(got.t_ns, want.t_ns)
    np.testing.assert_array_equal(got.pts, want.pts)
    assert len(want.t_ns) == 10 and (want.t_ns[0] == t[1]) == bad_first
