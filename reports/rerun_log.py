"""Rerun output of an audit: ``audit.rrd`` files and live streaming (the viewer process
behind ``erl-audit view`` is :mod:`reports.viewer`).

This is the only module of erl-audit that imports ``rerun``. It reads an
:class:`~erl_audit.result.AuditResult` and never recomputes anything: audit values come
from ``result.timeline`` (one row per tick), sensor streams from ``result.evidence`` (the artifact ``evidence.parquet``)
at their own timestamps. Everything is sent as columns (``send_columns``); styles
(names, colours, widths) are logged once as static data.

Recording: application id ``erl_audit``; recording id = the log id by default, so the
files of a fleet can be opened side by side in one viewer (``erl-audit view OUT_DIR``).

Timelines (both on every time-varying entity):

- ``time``: absolute log time (timestamp, ns precision);
- ``t_rel``: duration since the log start (``result.start_ns``, the earliest
  timestamp among the channels read), the seconds the HTML report shows.

Entity layout:

==================================  ==================================================
entity                              content
==================================  ==================================================
``audit/trust/tau``                 trust τ per tick (timeline ``tau``)
``audit/trust/tau_safe``            the gate threshold τ_safe (constant, per tick)
``audit/trust/tau_adm``             Theorem 1 threshold τ_adm (NaN: no active constraint)
``audit/residual/pos``              positional residual ``r_pos_m``
``audit/residual/env``              environment residual ``r_env_m``
``audit/residual/total``            total residual ``r_m``
``audit/residual/smoothed``         EMA-smoothed residual ``r_bar_m``
``audit/innovation/gnss``           GNSS innovation ``delta_gnss_m`` (NaN while no fix
                                    is available: a gap in the line)
``audit/innovation/lidar``          LiDAR innovation ``delta_lidar_m`` (same)
``audit/indicator/semantic``        semantic indicator ``s_sem`` in [0, 1]
``audit/indicator/interaction``     interaction indicator ``rho`` in [0, 1]
``audit/authority/recomputed``      recomputed authority: 1 eco, 0 fallback
``audit/authority/recorded``        recorded control: 1 eco, 0 fallback, 2 manual
                                    (unknown, code −1, is NaN: a gap)
``audit/admissibility/margin``      ``margin_m`` = D_obs − ŝ − d_stop(u) (NaN: none)
``audit/findings``                  one TextLog per finding at its onset ``t_start_ns``;
                                    level: info → INFO, minor → WARN, major → ERROR,
                                    critical → CRITICAL
``world/position/{belief, gnss,     position per channel sample: ``s_m`` (1-D logs) or
lidar, truth}``                     two series ``x``/``y`` (2-D logs); the belief is the
                                    log's belief channel, else the timeline's ŝ (dead
                                    reckoned); GNSS/LiDAR samples with ``valid`` false
                                    are omitted
``world/speed``                     odometry ``speed_mps`` (else the timeline's u)
``world/signal/phase``              SPaT phase code of the audited signal group
                                    (the first approach's; the monitor's choice):
                                    0 red, 1 yellow, 2 green, 3 dark, 4 unknown
``world/signal/group_<g>``          the same for the group of a later approach, if
                                    it audits another one
``world/map/{belief, gnss, lidar,   the drive on a map, one point per sample (at most
truth}``                            one per tick period, 0.1 s). WGS84
                                    (``rr.GeoPoints``, a map view) when a channel has
                                    ``lat_deg``/``lon_deg`` or the log has a
                                    ``geo_origin`` to convert local ENU back; else
                                    local metres (``rr.Points2D``, a 2-D view), 1-D
                                    logs along the route centerline when there is
                                    one, else at (s, 0)
``world/map/track``                 static line of the whole belief path
``world/map/stop_bars``             static points of the route's stop bars
==================================  ==================================================

The default blueprint (saved into the file) opens on the trust view, with residuals and
positions below it, innovations, indicators, authority, admissibility, speed and signal
in tabs under those, and the map and the findings log on the right.

Nothing here contacts a viewer or the network unless asked: :func:`write_rrd` writes a
file; :func:`stream_to` connects only when called (the CLI's explicit ``--connect``);
:func:`reports.viewer.serve_viewer` starts a local viewer bound to 127.0.0.1 with analytics
disabled.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
import rerun as rr
import rerun.blueprint as rrb
import rerun_bindings
from rerun.blueprint.encodings import TimelineColumn

from erl_audit.errors import UsageError
from erl_audit.model import PHASES, Table
from erl_audit.plausibility import boot_clock
from erl_audit.result import AuditResult
from erl_audit.wording import finding_event_text

__all__ = [
    "APPLICATION_ID",
    "ENTITY_PATHS",
    "LEVEL_OF_SEVERITY",
    "PHASE_CODES",
    "build_blueprint",
    "stream_to",
    "write_rrd",
]

APPLICATION_ID = "erl_audit"

#: TextLog level of each finding severity.
LEVEL_OF_SEVERITY: dict[str, str] = {
    "info": "INFO",
    "minor": "WARN",
    "major": "ERROR",
    "critical": "CRITICAL",
}

#: Numeric code of each signal phase on ``world/signal/*``.
PHASE_CODES: dict[str, int] = {p: i for i, p in enumerate(PHASES)}

#: Authority code of the timeline meaning "unknown" (shown as a gap).
_AUTH_UNKNOWN = -1

#: Every entity path of the layout (see the module docstring); the map entities depend
#: on which channels a log has.
ENTITY_PATHS: tuple[str, ...] = (
    "audit/trust/tau",
    "audit/trust/tau_safe",
    "audit/trust/tau_adm",
    "audit/residual/pos",
    "audit/residual/env",
    "audit/residual/total",
    "audit/residual/smoothed",
    "audit/innovation/gnss",
    "audit/innovation/lidar",
    "audit/indicator/semantic",
    "audit/indicator/interaction",
    "audit/authority/recomputed",
    "audit/authority/recorded",
    "audit/admissibility/margin",
    "audit/findings",
    "world/position/belief",
    "world/position/gnss",
    "world/position/lidar",
    "world/position/truth",
    "world/speed",
    "world/signal/phase",
    "world/map/belief",
    "world/map/gnss",
    "world/map/lidar",
    "world/map/truth",
    "world/map/track",
    "world/map/stop_bars",
)

_Color = tuple[int, int, int]
_COLORS: dict[str, _Color] = {
    "tau": (30, 160, 60),
    "tau_safe": (220, 40, 40),
    "tau_adm": (150, 60, 200),
    "pos": (40, 110, 220),
    "env": (240, 150, 20),
    "total": (90, 90, 90),
    "smoothed": (0, 0, 0),
    "gnss": (240, 130, 0),
    "lidar": (0, 170, 170),
    "belief": (40, 90, 230),
    "truth": (120, 120, 120),
    "semantic": (200, 50, 150),
    "interaction": (120, 80, 30),
    "recomputed": (30, 160, 60),
    "recorded": (230, 120, 0),
    "margin": (150, 60, 200),
    "speed": (40, 90, 230),
    "phase": (200, 160, 0),
    "stop_bar": (220, 0, 0),
}

_F64 = npt.NDArray[np.float64]
_I64 = npt.NDArray[np.int64]


# --------------------------------------------------------------------------- writing


def write_rrd(
    result: AuditResult, path: str | os.PathLike[str], *, recording_id: str | None = None
) -> Path:
    """Write the audit of one log as a Rerun recording (with its default blueprint) to ``path``.

    The recording id defaults to the log id. Returns the path written.
    """
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)

    try:
        _send(
            result,
            recording_id,
            lambda blueprint, rec: rerun_bindings.save(
                path=str(out), default_blueprint=blueprint, recording=rec
            ),
        )
    finally:
        _release_recordings()
    return out


def _send(
    result: AuditResult,
    recording_id: str | None,
    attach: Callable[[Any, Any], None],
    timeout_s: float = 1e38,
) -> None:
    """Log the recording of ``result`` to the sink ``attach(blueprint, recording)`` gives it
    (a rerun binding's ``save`` or ``connect_grpc``: the default blueprint's in-memory
    storage, the native recording), flush it within ``timeout_s`` and disconnect."""
    rec = _recording(result, recording_id)
    tracks = _map_tracks(result)
    with _blueprint_storage(build_blueprint(result, _tracks=tracks)) as storage:
        attach(storage, rec.to_native())
    try:
        _log_result(rec, result, tracks)
        rec.flush(timeout_sec=timeout_s)
    finally:
        rec.disconnect()


@contextlib.contextmanager
def _blueprint_storage(blueprint: rrb.Blueprint) -> Iterator[Any]:
    """The blueprint as the in-memory recording a sink takes as its default blueprint: what
    rerun 0.41's ``rr.save`` / ``rr.connect_grpc`` build (``create_in_memory_blueprint``),
    with the blueprint's own stream disconnected once the sink holds it. Rerun leaves that
    stream running otherwise, two threads and its buffers per file, which
    :func:`_release_recordings` does not end."""
    stream = rr.RecordingStream._from_native(
        rerun_bindings.new_blueprint(
            application_id=APPLICATION_ID,
            make_default=False,
            make_thread_default=False,
            default_enabled=True,
        )
    )
    try:
        stream.set_time("blueprint", sequence=0)
        blueprint._log_to_stream(stream)
        yield stream.memory_recording().storage
    finally:
        stream.disconnect()


def _release_recordings() -> None:
    """End the recordings no Python object refers to any more (the one just written, once
    its function returned, and its blueprint stream). Rerun 0.41 keeps a dropped
    RecordingStream's two threads and buffers otherwise (``rr.init`` runs the same sweep):
    ~4 threads and ~2.5 MB per log, 2,000 threads and 1.4 GB after 500 logs in one fleet
    worker."""
    rerun_bindings.flush_and_cleanup_orphaned_recordings()


def stream_to(
    result: AuditResult,
    url: str,
    *,
    recording_id: str | None = None,
    timeout_s: float = 10.0,
) -> None:
    """Stream the same recording as :func:`write_rrd` to a running viewer at ``url``.

    ``url`` is a Rerun gRPC URL (``rerun+http://127.0.0.1:9876/proxy``) or a bare port.
    Only ever called on an explicit request (``--connect``). Raises
    :class:`~erl_audit.errors.UsageError` when the viewer cannot be reached.
    """
    grpc_url = _grpc_url(url)
    try:
        _send(
            result,
            recording_id,
            lambda blueprint, rec: rerun_bindings.connect_grpc(
                url=grpc_url, default_blueprint=blueprint, recording=rec
            ),
            timeout_s,
        )
    except RuntimeError as err:
        raise UsageError(
            f"Could not stream to the Rerun viewer at {grpc_url!r} ({err}); start one "
            "(`rerun`, or `erl-audit view`) or leave out --connect."
        ) from None
    finally:
        _release_recordings()


def _grpc_url(url: str) -> str:
    text = url.strip()
    if text.isdigit():
        return f"rerun+http://127.0.0.1:{int(text)}/proxy"
    if not text.startswith(("rerun://", "rerun+http://", "rerun+https://")):
        raise UsageError(
            f"The viewer URL {url!r} is not a Rerun gRPC URL; give one like "
            "'rerun+http://127.0.0.1:9876/proxy' or a port number."
        )
    return text


def _recording(result: AuditResult, recording_id: str | None) -> rr.RecordingStream:
    rid = recording_id if recording_id is not None else result.log_id
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=rid)
    rec.send_recording_name(result.log_id)
    return rec


def _log_result(rec: rr.RecordingStream, result: AuditResult, tracks: _MapTracks) -> None:
    _log_audit(rec, result)
    _log_findings(rec, result)
    _log_world(rec, result)
    _log_map(rec, result, tracks)


def _indexes(t_ns: npt.NDArray[Any], start_ns: int) -> list[rr.TimeColumn]:
    t = np.ascontiguousarray(t_ns, dtype=np.int64)
    if boot_clock(start_ns):  # no wall time: a duration since boot, never a 1970 date
        wall = rr.TimeColumn("time", duration=t.astype("timedelta64[ns]"))
    else:
        wall = rr.TimeColumn("time", timestamp=t.view("datetime64[ns]"))
    return [
        wall,
        rr.TimeColumn("t_rel", duration=(t - np.int64(start_ns)).astype("timedelta64[ns]")),
    ]


def _style(
    rec: rr.RecordingStream,
    entity: str,
    names: str | list[str],
    colors: _Color | list[_Color],
    *,
    points: bool = False,
    width: float = 1.5,
) -> None:
    if points:
        rec.log(
            entity,
            rr.SeriesPoints(colors=colors, names=names, markers="circle", marker_sizes=1.5),
            static=True,
        )
    else:
        rec.log(entity, rr.SeriesLines(colors=colors, names=names, widths=width), static=True)


def _scalars(
    rec: rr.RecordingStream,
    entity: str,
    t_ns: npt.NDArray[Any],
    values: npt.NDArray[Any],
    start_ns: int,
    *,
    drop_nan: bool = False,
) -> None:
    """Send a (n,) or (n, k) float array as one scalar series (or k series) per row."""
    vals = np.asarray(values, dtype=np.float64)
    t = np.asarray(t_ns, dtype=np.int64)
    if drop_nan:
        keep = np.isfinite(vals) if vals.ndim == 1 else np.isfinite(vals).all(axis=1)
        vals, t = vals[keep], t[keep]
    if len(t) == 0:
        return
    cols = rr.Scalars.columns(scalars=vals)
    if vals.ndim == 2:
        cols = cols.partition(np.full(len(t), vals.shape[1], dtype=np.int32))
    rec.send_columns(entity, indexes=_indexes(t, start_ns), columns=cols)


def _log_audit(rec: rr.RecordingStream, result: AuditResult) -> None:
    tl = result.timeline
    t = tl.t_ns
    start = result.start_ns
    n = len(t)

    def col(name: str) -> _F64:
        v = tl.get(name)
        if v is None:
            return np.full(n, np.nan)
        return np.asarray(v, dtype=np.float64)

    series: list[tuple[str, str, str, _F64, bool]] = [
        # entity, legend name, colour key, values, drawn as points (NaN rows dropped);
        # lines keep every tick, NaN (a value that does not exist) shows as a gap
        ("audit/trust/tau", "τ", "tau", col("tau"), False),
        ("audit/trust/tau_safe", "τ_safe", "tau_safe", np.full(n, result.config.tau_safe), False),
        ("audit/trust/tau_adm", "τ_adm", "tau_adm", col("tau_adm"), False),
        ("audit/residual/pos", "r_pos [m]", "pos", col("r_pos_m"), False),
        ("audit/residual/env", "r_env [m]", "env", col("r_env_m"), False),
        ("audit/residual/total", "r [m]", "total", col("r_m"), False),
        ("audit/residual/smoothed", "r̄ [m]", "smoothed", col("r_bar_m"), False),
        ("audit/innovation/gnss", "δ_gnss [m]", "gnss", col("delta_gnss_m"), False),
        ("audit/innovation/lidar", "δ_lidar [m]", "lidar", col("delta_lidar_m"), False),
        ("audit/indicator/semantic", "s (semantic)", "semantic", col("s_sem"), False),
        ("audit/indicator/interaction", "ρ (interaction)", "interaction", col("rho"), False),
        ("audit/authority/recomputed", "recomputed", "recomputed", col("authority"), False),
        ("audit/authority/recorded", "recorded", "recorded", _recorded_authority(tl, n), False),
        ("audit/admissibility/margin", "margin [m]", "margin", col("margin_m"), False),
    ]
    for entity, name, color, values, points in series:
        width = 2.5 if entity == "audit/trust/tau" else 1.5
        _style(rec, entity, name, _COLORS[color], points=points, width=width)
        _scalars(rec, entity, t, values, start, drop_nan=points)


def _recorded_authority(tl: Table, n: int) -> _F64:
    raw = tl.get("authority_recorded")
    if raw is None:
        return np.full(n, np.nan)
    v = np.asarray(raw, dtype=np.float64)
    return np.where(v == _AUTH_UNKNOWN, np.nan, v)


def _log_findings(rec: rr.RecordingStream, result: AuditResult) -> None:
    findings = result.findings
    if not findings:
        return
    order = sorted(range(len(findings)), key=lambda i: findings[i].t_start_ns)
    t = np.array([findings[i].t_start_ns for i in order], dtype=np.int64)
    texts = []
    levels = []
    for i in order:
        f = findings[i]
        texts.append(finding_event_text(f))
        levels.append(LEVEL_OF_SEVERITY.get(f.severity, "INFO"))
    rec.send_columns(
        "audit/findings",
        indexes=_indexes(t, result.start_ns),
        columns=rr.TextLog.columns(text=texts, level=levels),
    )


def _valid_rows(table: Table) -> Table:
    valid = table.get("valid")
    if valid is None:
        return table
    return table.take(np.asarray(valid, dtype=bool))


def _belief_table(result: AuditResult) -> Table | None:
    """The log's belief channel, else the audited belief at the ticks (dead reckoning)."""
    belief = result.evidence.get("belief")
    if belief is not None:
        return belief
    tl = result.timeline
    if result.evidence.frame == "1d" and "s_hat_m" in tl:
        return Table({"t_ns": tl.t_ns, "s_m": tl["s_hat_m"]})
    if "x_hat_m" in tl and "y_hat_m" in tl:
        return Table({"t_ns": tl.t_ns, "x_m": tl["x_hat_m"], "y_m": tl["y_hat_m"]})
    return None


def _position_tables(result: AuditResult) -> dict[str, Table]:
    out: dict[str, Table] = {}
    belief = _belief_table(result)
    if belief is not None:
        out["belief"] = belief
    for name in ("gnss", "lidar", "truth"):
        table = result.evidence.get(name)
        if table is not None:
            out[name] = _valid_rows(table)
    return out


def _log_world(rec: rr.RecordingStream, result: AuditResult) -> None:
    start = result.start_ns
    for name, table in _position_tables(result).items():
        entity = f"world/position/{name}"
        color = _COLORS[name]
        if "s_m" in table:
            _style(rec, entity, f"{name} s [m]", color, points=name in ("gnss", "lidar"))
            _scalars(rec, entity, table.t_ns, table.f("s_m"), start, drop_nan=True)
        elif "x_m" in table and "y_m" in table:
            dark = (color[0] // 2, color[1] // 2, color[2] // 2)
            _style(rec, entity, [f"{name} x [m]", f"{name} y [m]"], [color, dark])
            xy = np.stack([table.f("x_m"), table.f("y_m")], axis=1)
            _scalars(rec, entity, table.t_ns, xy, start, drop_nan=True)

    odo = result.evidence.get("odometry")
    if odo is not None:
        t_u, u = odo.t_ns, odo.f("speed_mps")
    elif "u_mps" in result.timeline:
        t_u, u = result.timeline.t_ns, result.timeline.f("u_mps")
    else:
        t_u, u = np.zeros(0, dtype=np.int64), np.zeros(0)
    if len(t_u):
        _style(rec, "world/speed", "speed [m/s]", _COLORS["speed"])
        _scalars(rec, "world/speed", t_u, u, start, drop_nan=True)

    spat = result.evidence.get("spat")
    if spat is not None and len(spat):
        groups = np.asarray(spat["signal_group"], dtype=np.int64)
        primary = next((g for g in result.evidence.signal_groups if g is not None), None)
        codes = _phase_codes(np.asarray(spat["phase"]))
        for g in np.unique(groups):
            entity = "world/signal/phase" if g == primary else f"world/signal/group_{int(g)}"
            rows = groups == g
            _style(rec, entity, f"phase (group {int(g)})", _COLORS["phase"], points=True)
            _scalars(rec, entity, spat.t_ns[rows], codes[rows], start)


def _phase_codes(phases: npt.NDArray[Any]) -> _F64:
    codes = np.full(len(phases), float(PHASE_CODES["unknown"]))
    for phase, code in PHASE_CODES.items():
        codes[phases == phase] = code
    return codes


# --------------------------------------------------------------------------- map


@dataclass(frozen=True)
class _Track:
    t_ns: _I64
    pts: _F64  # (n, 2): (lat, lon) in degrees or (x, y) in metres


def _along_to_xy(result: AuditResult, s: _F64) -> _F64:
    """1-D along-track positions to local (x, y): along the centerline when there is one."""
    line = np.asarray(result.evidence.centerline_xy_m, dtype=np.float64).reshape(-1, 2)
    if line.ndim == 2 and len(line) >= 2:
        arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(line, axis=0).T))])
        return np.stack([np.interp(s, arc, line[:, 0]), np.interp(s, arc, line[:, 1])], axis=1)
    return np.stack([s, np.zeros_like(s)], axis=1)


def _local_xy(result: AuditResult, table: Table) -> _F64 | None:
    if "x_m" in table and "y_m" in table:
        return np.stack([table.f("x_m"), table.f("y_m")], axis=1)
    if "s_m" in table:
        return _along_to_xy(result, table.f("s_m"))
    return None


def _has_centerline(result: AuditResult) -> bool:
    return len(result.evidence.centerline_xy_m) >= 2


def _enu_to_geo(result: AuditResult, xy: _F64) -> _F64:
    import pymap3d

    origin = result.evidence.geo_origin
    assert origin is not None
    lat, lon, _ = pymap3d.enu2geodetic(
        xy[:, 0], xy[:, 1], np.zeros(len(xy)), origin[0], origin[1], origin[2]
    )
    return np.stack([np.asarray(lat, dtype=np.float64), np.asarray(lon, dtype=np.float64)], axis=1)


_MapTracks = tuple[Literal["geo", "local"], dict[str, _Track]]


def _map_tracks(result: AuditResult) -> _MapTracks:
    tables = _position_tables(result)
    start, period = result.start_ns, round(result.config.dt_s * 1e9)
    origin_ok = result.evidence.geo_origin is not None and (
        result.evidence.frame == "2d" or _has_centerline(result)
    )
    geo: dict[str, _Track] = {}
    for name, table in tables.items():
        if "lat_deg" in table and "lon_deg" in table:
            ll = np.stack([table.f("lat_deg"), table.f("lon_deg")], axis=1)
            geo[name] = _thin(_Track(table.t_ns, ll), start, period)
        elif origin_ok:
            xy = _local_xy(result, table)
            if xy is not None:
                geo[name] = _geo_thinned(result, _Track(table.t_ns, xy), start, period)
    if geo:
        return "geo", geo
    local: dict[str, _Track] = {}
    for name, table in tables.items():
        xy = _local_xy(result, table)
        if xy is not None:
            local[name] = _thin(_Track(table.t_ns, xy), start, period)
    return "local", local


def _geo_thinned(result: AuditResult, local: _Track, start_ns: int, period_ns: int) -> _Track:
    """The local track in latitude and longitude, converted only at the points the map
    keeps (:func:`_thin` of the local track: one a tick of 50 Hz GNSS, a fifth of the
    conversions); should a kept point convert to no finite position, every point is
    converted and then thinned, as the map's rule says (the next point of that tick kept)."""
    kept = _thin(local, start_ns, period_ns)
    ll = _enu_to_geo(result, kept.pts)
    if np.isfinite(ll).all():
        return _Track(kept.t_ns, ll)
    return _thin(_Track(local.t_ns, _enu_to_geo(result, local.pts)), start_ns, period_ns)


def _thin(track: _Track, start_ns: int, period_ns: int) -> _Track:
    """Finite points only, at most one per tick period (the map needs no 50 Hz)."""
    keep = np.isfinite(track.pts).all(axis=1)
    t, pts = np.asarray(track.t_ns, dtype=np.int64)[keep], track.pts[keep]
    bucket = (t - np.int64(start_ns)) // np.int64(max(period_ns, 1))
    first = np.ones(len(t), dtype=bool)
    first[1:] = bucket[1:] != bucket[:-1]
    return _Track(t[first], pts[first])


def _log_map(rec: rr.RecordingStream, result: AuditResult, map_tracks: _MapTracks) -> None:
    mode, tracks = map_tracks
    start = result.start_ns
    for name, track in tracks.items():
        if not len(track.t_ns):
            continue
        entity = f"world/map/{name}"
        color = _COLORS[name]
        if mode == "geo":
            rec.log(
                entity,
                rr.GeoPoints.from_fields(colors=[color], radii=rr.Radius.ui_points(5.0)),
                static=True,
            )
            cols = rr.GeoPoints.columns(positions=track.pts)
        else:
            rec.log(
                entity,
                rr.Points2D.from_fields(colors=[color], radii=rr.Radius.ui_points(5.0)),
                static=True,
            )
            cols = rr.Points2D.columns(positions=track.pts)
        rec.send_columns(entity, indexes=_indexes(track.t_ns, start), columns=cols)
    path = tracks.get("belief") or next(iter(tracks.values()), None)
    if path is not None and len(path.pts) >= 2:
        if mode == "geo":
            rec.log(
                "world/map/track",
                rr.GeoLineStrings(
                    lat_lon=[path.pts], colors=[_COLORS["belief"]], radii=rr.Radius.ui_points(1.5)
                ),
                static=True,
            )
        else:
            rec.log(
                "world/map/track",
                rr.LineStrips2D(
                    [path.pts], colors=[_COLORS["belief"]], radii=rr.Radius.ui_points(1.0)
                ),
                static=True,
            )
    bars = result.evidence.stop_bars
    if bars:
        s = np.array([b.s_m for b in bars], dtype=np.float64)
        labels = [b.name or f"stop bar {b.s_m:.0f} m" for b in bars]
        xy = _along_to_xy(result, s)
        if mode == "geo" and result.evidence.geo_origin is not None and _has_centerline(result):
            rec.log(
                "world/map/stop_bars",
                rr.GeoPoints(
                    lat_lon=_enu_to_geo(result, xy),
                    colors=[_COLORS["stop_bar"]],
                    radii=rr.Radius.ui_points(7.0),
                ),
                static=True,
            )
        elif mode == "local":
            rec.log(
                "world/map/stop_bars",
                rr.Points2D(
                    xy, colors=[_COLORS["stop_bar"]], radii=rr.Radius.ui_points(7.0), labels=labels
                ),
                static=True,
            )


# --------------------------------------------------------------------------- blueprint


def _local_bounds(tracks: dict[str, _Track]) -> rrb.VisualBounds2D | None:
    """Frame the whole drive (with a margin; 1-D drives get some height) in the 2-D map."""
    pts = [t.pts for t in tracks.values() if len(t.pts)]
    if not pts:
        return None
    allp = np.concatenate(pts)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    span = float(max(hi[0] - lo[0], hi[1] - lo[1], 10.0))
    cx, cy = (lo + hi) / 2.0
    half = 0.55 * span
    return rrb.VisualBounds2D(
        x_range=(float(cx) - half, float(cx) + half), y_range=(float(cy) - half, float(cy) + half)
    )


def build_blueprint(result: AuditResult, *, _tracks: _MapTracks | None = None) -> rrb.Blueprint:
    """The default layout: trust first, residuals and positions below, map and findings right."""
    link = rrb.TimeAxis(link="LinkToGlobal")

    def series(origin: str, name: str, **kw: Any) -> rrb.TimeSeriesView:
        return rrb.TimeSeriesView(origin=origin, name=name, axis_x=link, **kw)

    trust = series(
        "/audit/trust", "Trust τ", axis_y=rrb.ScalarAxis(range=(0.0, 1.05), zoom_lock=False)
    )
    below = rrb.Horizontal(
        series("/audit/residual", "Residuals [m]"),
        series("/world/position", "Positions [m]"),
    )
    tabs = rrb.Tabs(
        series("/audit/innovation", "Innovations [m]"),
        series("/audit/indicator", "Indicators", axis_y=rrb.ScalarAxis(range=(0.0, 1.05))),
        series("/audit/authority", "Authority", axis_y=rrb.ScalarAxis(range=(-0.1, 2.1))),
        series("/audit/admissibility", "Admissibility margin [m]"),
        series("/world/speed", "Speed [m/s]"),
        series("/world/signal", "Signal phase", axis_y=rrb.ScalarAxis(range=(-0.2, 4.2))),
    )
    mode, tracks = _tracks if _tracks is not None else _map_tracks(result)
    if mode == "geo":
        map_view: rrb.MapView | rrb.Spatial2DView = rrb.MapView(origin="/world/map", name="Map")
    else:
        map_view = rrb.Spatial2DView(
            origin="/world/map", name="Map (local frame, m)", visual_bounds=_local_bounds(tracks)
        )
    findings = rrb.TextLogView(
        origin="/audit/findings",
        name="Findings",
        columns=rrb.TextLogColumns(
            timeline_columns=[TimelineColumn("t_rel"), TimelineColumn("time", visible=False)],
            text_log_columns=["loglevel", "body"],
        ),
    )
    layout = rrb.Horizontal(
        rrb.Vertical(trust, below, tabs, row_shares=[2.0, 1.6, 1.3]),
        rrb.Vertical(map_view, findings, row_shares=[1.0, 1.2]),
        column_shares=[2.2, 1.3],
    )
    return rrb.Blueprint(
        layout,
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline="time"),
        auto_layout=False,
        auto_views=False,
    )
