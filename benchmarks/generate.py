"""Large benchmark logs, generated once and cached under ``benchmarks/data/`` (gitignored).

Files (``--small`` makes tiny versions, for the CI smoke test):

- ``drive_1h.mcap``: a 1-hour drive in the native format: odometry and belief at 50 Hz;
  GNSS, LiDAR, SPaT, lead and control at 10 Hz (540,000 messages). The 1-D route has a
  stop bar every 400 m (95 in the hour); every third one is approached on red and the
  vehicle stops, waits and drives on at green; the others are passed on green. Faults are
  sprinkled in: GNSS dropouts with belief drift, GNSS multipath bias, LiDAR outages, stale
  SPaT, a green that ends sooner than announced, recorded fallbacks.
- ``drive_1h_ros2.mcap``: the same drive as ROS 2 CDR (mcap_ros2 writer):
  ``nav_msgs/msg/Odometry`` on ``/odom`` (50 Hz; twist = speed, pose = the odometry pose),
  ``sensor_msgs/msg/NavSatFix`` on ``/gnss/fix``, ``geometry_msgs/msg/
  PoseWithCovarianceStamped`` on ``/localization/lidar_pose``; belief, SPaT, lead and
  control as native ``erl_audit.*`` JSON channels (the reader's native factory takes them in
  any MCAP profile); the route in the ``erl_audit`` metadata record, with a straight east-
  going centerline from ``geo_origin`` so that x = s.
- ``foreign_1h.mcap`` (+ ``foreign_1h.route.geojson``, ``foreign_1h.mapping.toml``): the same
  drive as a foreign robot would record it, written independently of erl-audit's writers:
  a curvy 2-D lane (a GeoJSON centerline of ``FOREIGN_VERTICES`` vertices with a stop bar
  Point every 400 m), ROS 2 CDR ``/gnss/fix`` NavSatFix (lat/lon, 10 Hz), ``/odom``
  Odometry (50 Hz) and ``/localization/lidar_pose`` PoseWithCovarianceStamped (ENU x/y,
  10 Hz), a foxglove ``LocationFix`` JSON reference on ``/rtk/fix`` (10 Hz, the truth),
  ODE SPaT JSON (``OdeSpatPayload``, 4 movements, 10 Hz) on ``/v2x/spat``, and JSON side
  channels the mapping file names (belief on ``/ego/state`` at 50 Hz as x/y, lead on
  ``/perception/lead``, control on ``/vehicle/mode``, 10 Hz).
- ``heavy_own.mcap`` / ``heavy_mixed.mcap``: the native 1-hour drive plus a heavy topic the
  audit does not need (``/lidar/points``, 1 MiB incompressible blobs, about 2 GB in all):
  in ``heavy_own`` each blob sits in a chunk of its own, in ``heavy_mixed`` the blobs share
  chunks with the small messages (the default mcap Writer layout).

Usage: ``.venv/bin/python benchmarks/generate.py [--small] [--data DIR] [--force]``.
Writing the full set takes about a minute; it is done once (the files are reused while
their generator parameters are unchanged).
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from erl_audit.model import DriveLog, LogMeta, Route, StopBar

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "benchmarks" / "data"
NS = 1_000_000_000
T0 = 1_767_000_000 * NS
GEO_ORIGIN = (42.2808, -83.7430, 260.0)  # Ann Arbor, for the ROS 2 file's lat/lon
GENERATOR_VERSION = 2
FOREIGN_VERSION = 1
FOREIGN_VERTICES = 12_000

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]


@dataclass(frozen=True)
class Sizes:
    """What to generate; ``small`` is the CI smoke-test version."""

    seconds: float
    heavy_bytes: int  # total size of the heavy topic
    blob_bytes: int  # one heavy message

    @property
    def tag(self) -> str:
        return f"{int(self.seconds)}s_{self.heavy_bytes >> 20}MiB_{self.blob_bytes >> 10}KiB_v{GENERATOR_VERSION}"


FULL = Sizes(seconds=3600.0, heavy_bytes=2 << 30, blob_bytes=1 << 20)
SMALL = Sizes(seconds=120.0, heavy_bytes=4 << 20, blob_bytes=256 << 10)

CRUISE_MPS = 13.0
DECEL_MPS2 = 1.6
ACCEL_MPS2 = 1.2
BAR_SPACING_M = 400.0
FIRST_BAR_M = 350.0
WAIT_S = 12.0


# ---------------------------------------------------------------------- the drive


def _windows(t_s: F64, starts: F64, length_s: float) -> npt.NDArray[np.bool_]:
    """True where ``t_s`` lies in one of the windows ``[start, start + length)``."""
    i = np.searchsorted(starts, t_s, side="right") - 1
    ok = i >= 0
    out = np.zeros(len(t_s), dtype=bool)
    out[ok] = t_s[ok] < starts[i[ok]] + length_s
    return out


def _ramp(t_s: F64, starts: F64, length_s: float, rate: float) -> F64:
    """``rate * (t - start)`` inside each window, 0 outside."""
    i = np.searchsorted(starts, t_s, side="right") - 1
    out = np.zeros(len(t_s))
    ok = i >= 0
    dt = t_s[ok] - starts[i[ok]]
    out[ok] = np.where(dt < length_s, rate * dt, 0.0)
    return out


@dataclass(frozen=True)
class _Motion:
    seg_t: F64  # segment start times, s
    seg_s: F64
    seg_u: F64
    seg_a: F64
    bars: F64
    stop: npt.NDArray[np.bool_]  # per bar: approached on red, stops
    green_s: F64  # per bar: time its signal turns green (stop bars), else -1


def _motion(seconds: float) -> _Motion:
    """Piecewise constant-acceleration segments (a loop over bars, not samples)."""
    seg: list[tuple[float, float, float, float]] = []
    t, s, u = 0.0, 0.0, CRUISE_MPS
    bars: list[float] = []
    stop: list[bool] = []
    green: list[float] = []
    i = 0
    while t < seconds + 60.0:
        bar = FIRST_BAR_M + BAR_SPACING_M * i
        halt = i % 3 == 1
        bars.append(bar)
        stop.append(halt)
        if not halt:
            seg.append((t, s, u, 0.0))
            t += (bar - s) / u
            s = bar
            green.append(-1.0)
        else:
            rest = bar - 2.0
            brake_at = rest - u * u / (2 * DECEL_MPS2)
            seg.append((t, s, u, 0.0))
            t += (brake_at - s) / u
            s = brake_at
            seg.append((t, s, u, -DECEL_MPS2))
            t += u / DECEL_MPS2
            s, u = rest, 0.0
            seg.append((t, s, 0.0, 0.0))
            t += WAIT_S
            green.append(t)
            seg.append((t, s, 0.0, ACCEL_MPS2))
            dt = CRUISE_MPS / ACCEL_MPS2
            t += dt
            s += 0.5 * ACCEL_MPS2 * dt * dt
            u = CRUISE_MPS
        i += 1
    a = np.array(seg)
    return _Motion(
        a[:, 0], a[:, 1], a[:, 2], a[:, 3], np.array(bars), np.array(stop), np.array(green)
    )


def _kinematics(m: _Motion, t_s: F64) -> tuple[F64, F64, F64]:
    k = np.searchsorted(m.seg_t, t_s, side="right") - 1
    dt = t_s - m.seg_t[k]
    a = m.seg_a[k]
    u = np.maximum(m.seg_u[k] + a * dt, 0.0)
    s = m.seg_s[k] + m.seg_u[k] * dt + 0.5 * a * dt * dt
    return s, u, a


def drive_log(seconds: float, seed: int = 7) -> DriveLog:
    """The benchmark drive: ``seconds`` long, seeded, fully vectorised."""
    rng = np.random.default_rng(seed)
    m = _motion(seconds)
    n50, n10 = int(seconds * 50), int(seconds * 10)
    t50_s = np.arange(n50) / 50.0
    t10_s = np.arange(n10) / 10.0
    t50 = T0 + np.arange(n50, dtype=np.int64) * (NS // 50)
    t10 = T0 + np.arange(n10, dtype=np.int64) * (NS // 10)
    s50, u50, a50 = _kinematics(m, t50_s)
    s10, u10, a10 = _kinematics(m, t10_s)

    # Faults (seconds from the start): windows repeat through the drive.
    period = max(seconds, 1.0)
    dropouts = np.arange(95.0, period, 610.0)  # GNSS dropout, belief drifts 0.9 m/s
    multipath = np.arange(400.0, period, 930.0)  # GNSS +22 m bias
    lidar_out = np.arange(60.0, period, 710.0)  # LiDAR invalid
    stale = np.arange(30.0, period, 520.0)  # no SPaT for 7 s
    fallback = dropouts + 14.0  # the vehicle's own gate revoked (recorded)

    drift50 = _ramp(t50_s, dropouts, 28.0, 0.9)
    belief = s50 + rng.normal(0.0, 0.1, n50) + drift50
    gnss_valid = ~_windows(t10_s, dropouts, 28.0) & (rng.random(n10) > 0.01)
    gnss = s10 + rng.normal(0.0, 1.2, n10) + np.where(_windows(t10_s, multipath, 6.0), 22.0, 0.0)
    lidar_valid = ~_windows(t10_s, lidar_out, 20.0) & ~_windows(t10_s, dropouts, 28.0)
    lidar = s10 + rng.normal(0.0, 0.25, n10)

    # SPaT: one movement per broadcast, the signal group of the bar ahead.
    ahead = np.searchsorted(m.bars, s10, side="right")
    group = (ahead % 4 + 1).astype(np.int64)
    red = m.stop[ahead] & (t10_s < m.green_s[ahead])
    green_ns = T0 + (m.green_s[ahead] * NS).astype(np.int64)
    likely = np.where(red, green_ns, t10 + 25 * NS)
    short = (ahead % 7 == 3) & ~red & ((m.bars[ahead] - s10) < 150.0)  # green ends sooner
    likely = np.where(short, t10 + 4 * NS, likely)
    keep = ~_windows(t10_s, stale, 7.0)
    spat = {
        "t_ns": t10[keep],
        "signal_group": group[keep],
        "phase": np.where(red, "red", "green")[keep],
        "min_end_ns": (likely - 2 * NS)[keep],
        "max_end_ns": (likely + 3 * NS)[keep],
        "likely_end_ns": likely[keep],
    }
    lead_gap = 35.0 + 12.0 * np.sin(2 * np.pi * t10_s / 90.0)
    dgap = 12.0 * 2 * np.pi / 90.0 * np.cos(2 * np.pi * t10_s / 90.0)
    lead_speed = np.maximum(u10 + dgap, 0.0)
    lead_accel = np.gradient(lead_speed, 0.1)
    mode = np.where(_windows(t10_s, fallback, 14.0), "fallback", "eco")
    bars = tuple(StopBar(float(b), int(i % 4 + 1), int(i)) for i, b in enumerate(m.bars))
    end_s = float(s10[-1]) if n10 else 0.0
    route = Route(
        tuple(b for b in bars if b.s_m < end_s + 300.0),
        centerline_xy_m=((0.0, 0.0), (end_s + 500.0, 0.0)),
    )
    return DriveLog(
        {
            "odometry": {
                "t_ns": t50,
                "speed_mps": u50 + rng.normal(0.0, 0.05, n50),
                "accel_mps2": a50 + rng.normal(0.0, 0.05, n50),
            },
            "belief": {"t_ns": t50, "s_m": belief},
            "gnss": {
                "t_ns": t10,
                "s_m": gnss,
                "valid": gnss_valid,
                "h_acc_m": rng.uniform(0.6, 2.5, n10),
            },
            "lidar": {
                "t_ns": t10,
                "s_m": lidar,
                "valid": lidar_valid,
                "score": np.where(lidar_valid, 0.9, 0.2),
            },
            "spat": spat,
            "lead": {
                "t_ns": t10,
                "gap_m": lead_gap,
                "lead_speed_mps": lead_speed,
                "lead_accel_mps2": lead_accel,
            },
            "control": {"t_ns": t10, "mode": mode, "accel_cmd_mps2": a10},
        },
        LogMeta(
            log_id=f"bench-drive-{int(seconds)}s",
            vehicle_id="bench-ego",
            scenario="benchmark",
            route=route,
            geo_origin=GEO_ORIGIN,
        ),
    )


# ---------------------------------------------------------------------- writers


def write_native(log: DriveLog, path: Path) -> Path:
    from readers.native_mcap import write_mcap

    return write_mcap(log, path)


_HEADER = "builtin_interfaces/Time stamp\nstring frame_id\n"
_TIME = "int32 sec\nuint32 nanosec\n"
_SEP = "=" * 80 + "\n"


def _msgdef(main: str, deps: dict[str, str]) -> str:
    return main + "".join(f"{_SEP}MSG: {k}\n{v}" for k, v in deps.items())


_POINT = "float64 x\nfloat64 y\nfloat64 z\n"
_QUAT = "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"
_POSE = "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n"
_POSE_COV = "geometry_msgs/Pose pose\nfloat64[36] covariance\n"
_VEC3 = "float64 x\nfloat64 y\nfloat64 z\n"
_TWIST = "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n"
_TWIST_COV = "geometry_msgs/Twist twist\nfloat64[36] covariance\n"
_COMMON = {"std_msgs/Header": _HEADER, "builtin_interfaces/Time": _TIME}
_GEOM = {
    "geometry_msgs/PoseWithCovariance": _POSE_COV,
    "geometry_msgs/Pose": _POSE,
    "geometry_msgs/Point": _POINT,
    "geometry_msgs/Quaternion": _QUAT,
}
MSGDEFS = {
    "sensor_msgs/msg/NavSatFix": _msgdef(
        "std_msgs/Header header\nsensor_msgs/NavSatStatus status\nfloat64 latitude\n"
        "float64 longitude\nfloat64 altitude\nfloat64[9] position_covariance\n"
        "uint8 position_covariance_type\n",
        {
            **_COMMON,
            "sensor_msgs/NavSatStatus": "int8 status\nuint16 service\n",
        },
    ),
    "nav_msgs/msg/Odometry": _msgdef(
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\n"
        "geometry_msgs/TwistWithCovariance twist\n",
        {
            **_COMMON,
            **_GEOM,
            "geometry_msgs/TwistWithCovariance": _TWIST_COV,
            "geometry_msgs/Twist": _TWIST,
            "geometry_msgs/Vector3": _VEC3,
        },
    ),
    "geometry_msgs/msg/PoseWithCovarianceStamped": _msgdef(
        "std_msgs/Header header\ngeometry_msgs/PoseWithCovariance pose\n", {**_COMMON, **_GEOM}
    ),
}
ROS2_TOPICS = {"odometry": "/odom", "gnss": "/gnss/fix", "lidar": "/localization/lidar_pose"}
CDR_TOPICS = tuple(ROS2_TOPICS.values())


def _stamp(t: int) -> dict[str, int]:
    return {"sec": t // NS, "nanosec": t % NS}


def _odometry_msg(t_ns: int, x: float, u: float, cov36: list[float]) -> dict[str, Any]:
    """A nav_msgs/Odometry of the 1-D drive (position x, forward speed u), as both ROS 2
    logs publish it."""
    return {
        "header": {"stamp": _stamp(t_ns), "frame_id": "odom"},
        "child_frame_id": "base_link",
        "pose": {"pose": {"position": {"x": x, "y": 0.0, "z": 0.0}}, "covariance": cov36},
        "twist": {
            "twist": {
                "linear": {"x": u, "y": 0.0, "z": 0.0},
                "angular": {"x": 0.0, "y": 0.0, "z": 0.0},
            },
            "covariance": cov36,
        },
    }


def _navsatfix_msg(
    t_ns: int, valid: bool, lat: float, lon: float, alt: float, h_acc_m: float
) -> dict[str, Any]:
    """A sensor_msgs/NavSatFix (no fix when not ``valid``; covariance from the horizontal
    accuracy, vertical twice as wide), as both ROS 2 logs publish it."""
    var = h_acc_m**2
    return {
        "header": {"stamp": _stamp(t_ns), "frame_id": "gnss"},
        "status": {"status": 0 if valid else -1, "service": 1},
        "latitude": lat,
        "longitude": lon,
        "altitude": alt,
        "position_covariance": [var, 0.0, 0.0, 0.0, var, 0.0, 0.0, 0.0, 4 * var],
        "position_covariance_type": 2,
    }


def write_ros2(log: DriveLog, path: Path) -> Path:
    """The drive as ROS 2 CDR (sensors) + native JSON (belief, SPaT, lead, control)."""
    import pymap3d
    from mcap_ros2.writer import Writer

    from readers._native import (
        DEFAULT_TOPICS,
        json_schema_bytes,
        metadata_record,
        record_to_strings,
        schema_name,
    )
    from readers.native_mcap import write_mcap

    lat0, lon0, h0 = GEO_ORIGIN
    odo, gnss, lidar = log["odometry"], log["gnss"], log["lidar"]
    odo_x = np.concatenate([[0.0], np.cumsum(odo.f("speed_mps")[1:] * 0.02)])
    g_lat, g_lon, _ = pymap3d.enu2geodetic(gnss.f("s_m"), np.zeros(len(gnss)), 0.0, lat0, lon0, h0)
    rows: list[tuple[int, int, int]] = []  # (t_ns, stream, row)
    streams: list[str] = ["odometry", "gnss", "lidar", "belief", "spat", "lead", "control"]
    # JSON channels: reuse the native writer's payloads by writing a native file of them
    # and copying its messages (one code path for the JSON encoding).
    json_names = streams[3:]
    tmp_native = path.with_name(path.name + ".json-part.mcap")
    write_mcap(DriveLog({k: log[k] for k in json_names}, log.meta), tmp_native)
    json_msgs = _read_messages(tmp_native)
    tmp_native.unlink()
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("wb") as fh:
        w = Writer(fh)
        w.add_metadata("erl_audit", record_to_strings(metadata_record(log.meta)))
        schemas = {name: w.register_msgdef(name, text) for name, text in MSGDEFS.items()}
        raw = w._writer
        jids: dict[str, int] = {}
        for name in json_names:
            sid = raw.register_schema(schema_name(name), "jsonschema", json_schema_bytes(name))
            jids[DEFAULT_TOPICS[name]] = raw.register_channel(
                DEFAULT_TOPICS[name], "json", sid, {"erl_audit.channel": name}
            )
        t_all = [odo.t_ns, gnss.t_ns, lidar.t_ns]
        for k, tk in enumerate(t_all):
            rows.extend(zip(tk.tolist(), [k] * len(tk), range(len(tk)), strict=True))
        rows.extend((t, 3, j) for j, (_, t, _) in enumerate(json_msgs))
        rows.sort()
        ox, ou = odo_x.tolist(), odo.f("speed_mps").tolist()
        otl = odo.t_ns.tolist()
        glat, glon = g_lat.tolist(), g_lon.tolist()
        gval = gnss["valid"].tolist()
        hacc = gnss.f("h_acc_m").tolist()
        lx, lval = lidar.f("s_m").tolist(), lidar["valid"].tolist()
        cov36 = [0.0] * 36
        write = w.write_message
        add = raw.add_message
        for t, k, r in rows:
            if k == 0:
                msg: dict[str, Any] = _odometry_msg(otl[r], ox[r], ou[r], cov36)
                write("/odom", schemas["nav_msgs/msg/Odometry"], msg, log_time=t, sequence=r)
            elif k == 1:
                msg = _navsatfix_msg(t, gval[r], glat[r], glon[r], h0, hacc[r])
                write(
                    "/gnss/fix", schemas["sensor_msgs/msg/NavSatFix"], msg, log_time=t, sequence=r
                )
            elif k == 2:
                if not lval[r]:
                    continue  # an invalid LiDAR pose is simply not published
                msg = {
                    "header": {"stamp": _stamp(t), "frame_id": "map"},
                    "pose": {
                        "pose": {"position": {"x": lx[r], "y": 0.0, "z": 0.0}},
                        "covariance": [0.06] + [0.0] * 6 + [0.06] + [0.0] * 28,
                    },
                }
                write(
                    "/localization/lidar_pose",
                    schemas["geometry_msgs/msg/PoseWithCovarianceStamped"],
                    msg,
                    log_time=t,
                    sequence=r,
                )
            else:
                topic, tj, data = json_msgs[r]
                add(channel_id=jids[topic], log_time=tj, publish_time=tj, sequence=r, data=data)
        w.finish()  # type: ignore[no-untyped-call]
    tmp.replace(path)
    return path


# ---------------------------------------------------------------------- foreign log


@dataclass(frozen=True)
class Lane:
    """A curvy 2-D lane: vertices (ENU, m) and their arc lengths; x grows monotonically
    (the heading stays within ±52° of east), so the lane never crosses itself."""

    xy: F64
    s: F64

    @classmethod
    def make(cls, length_m: float, n_vertices: int) -> Lane:
        s = np.linspace(0.0, length_m, n_vertices)
        heading = 0.55 * np.sin(2 * np.pi * s / 730.0) + 0.35 * np.sin(2 * np.pi * s / 211.0)
        ds = np.diff(s)
        mid = 0.5 * (heading[1:] + heading[:-1])
        xy = np.concatenate(
            [[[0.0, 0.0]], np.cumsum(np.stack([np.cos(mid) * ds, np.sin(mid) * ds], 1), 0)]
        )
        seg = np.hypot(*np.diff(xy, axis=0).T)
        return cls(xy, np.concatenate([[0.0], np.cumsum(seg)]))

    def at(self, s_m: F64, lateral_m: F64 | float = 0.0) -> tuple[F64, F64, F64]:
        """(x, y, heading) at arc length s, offset ``lateral_m`` to the left."""
        k = np.clip(np.searchsorted(self.s, s_m, side="right") - 1, 0, len(self.s) - 2)
        d = self.xy[k + 1] - self.xy[k]
        ln = np.hypot(d[:, 0], d[:, 1])
        f = (s_m - self.s[k]) / ln
        x = self.xy[k, 0] + f * d[:, 0] - lateral_m * d[:, 1] / ln
        y = self.xy[k, 1] + f * d[:, 1] + lateral_m * d[:, 0] / ln
        return x, y, np.arctan2(d[:, 1], d[:, 0])


def ode_spat_layout(
    moy: int, ms: int, movements: list[tuple[int, str, int, int, int | None]], record_id: int
) -> dict[str, Any]:
    """An ODE ``OdeSpatPayload`` message (the ODE's own field layout, as a dict) of one
    intersection at minute of year ``moy`` + ``ms``; ``movements`` are (signal group,
    eventState, minEndTime, maxEndTime, likelyTime) with TimeMarks in tenths of a second
    of the hour (likelyTime None: null)."""
    return {
        "metadata": {
            "recordType": "spatTx",
            "payloadType": "us.dot.its.jpo.ode.model.OdeSpatPayload",
            "serialId": {"streamId": "bench", "bundleSize": 1, "recordId": record_id},
            "schemaVersion": 6,
            "spatSource": "V2X",
            "originIp": "10.11.81.28",
        },
        "payload": {
            "data": {
                "timeStamp": moy,
                "name": None,
                "intersectionStateList": {
                    "intersectionStatelist": [
                        {
                            "name": None,
                            "id": {"region": None, "id": 12101},
                            "revision": 0,
                            "status": {"failureFlash": False, "off": False},
                            "moy": moy,
                            "timeStamp": ms,
                            "states": {
                                "movementList": [
                                    {
                                        "movementName": None,
                                        "signalGroup": g,
                                        "state_time_speed": {
                                            "movementEventList": [
                                                {
                                                    "eventState": st,
                                                    "timing": {
                                                        "startTime": None,
                                                        "minEndTime": mn,
                                                        "maxEndTime": mx,
                                                        "likelyTime": lk,
                                                        "confidence": None,
                                                        "nextTime": None,
                                                    },
                                                    "speeds": None,
                                                }
                                            ]
                                        },
                                        "maneuverAssistList": None,
                                    }
                                    for g, st, mn, mx, lk in movements
                                ]
                            },
                            "maneuverAssistList": None,
                        }
                    ]
                },
            },
            "dataType": "us.dot.its.jpo.ode.plugin.j2735.J2735SPAT",
        },
    }


def ode_spat_message(t_ns: int, group: int, phase: str, ends_ns: tuple[int, int, int]) -> bytes:
    """An ODE SPaT JSON message (:func:`ode_spat_layout`) at time t: the signal group
    ahead with its phase and end times, three more groups held red."""
    year0 = int(_year_start_s(t_ns)) * NS
    moy, ms = divmod((t_ns - year0) // 1_000_000, 60_000)
    hour = t_ns - t_ns % (3600 * NS)

    def tm(e: int) -> int:
        return int((e - hour) // (NS // 10)) % 36_000 if e > 0 else 36_001

    state = "STOP_AND_REMAIN" if phase == "red" else "PROTECTED_MOVEMENT_ALLOWED"
    movements: list[tuple[int, str, int, int, int | None]] = []
    for g in range(1, 5):
        st, mn, mx, lk = (
            (state, *ends_ns) if g == group else ("STOP_AND_REMAIN", ends_ns[1], ends_ns[1], -1)
        )
        movements.append((g, st, tm(mn), tm(mx), tm(lk) if lk > 0 else None))
    msg = ode_spat_layout(int(moy), int(ms), movements, int(moy))
    return json.dumps(msg, separators=(",", ":")).encode()


def _year_start_s(t_ns: int) -> float:
    import datetime as dt

    year = dt.datetime.fromtimestamp(t_ns / NS, tz=dt.UTC).year
    return dt.datetime(year, 1, 1, tzinfo=dt.UTC).timestamp()


FOREIGN_MAPPING = """# erl-audit mapping for the benchmark's foreign log (benchmarks/generate.py)
[log]
log_id = "bench-foreign-1h"
vehicle_id = "bench-robot"

[channels.belief]
topic = "/ego/state"
fields = { x_m = "pose.x", y_m = "pose.y" }

[channels.lead]
topic = "/perception/lead"
fields = { gap_m = "range", lead_speed_mps = "target.speed", lead_accel_mps2 = "target.accel" }

[channels.control]
topic = "/vehicle/mode"
fields = { mode = "mode", accel_cmd_mps2 = "cmd.accel" }
"""


def write_foreign(log: DriveLog, path: Path, n_vertices: int = FOREIGN_VERTICES) -> Path:
    """The drive as a foreign robot records it (see the module doc); writes the route and
    the mapping beside ``path``. Uses only mcap / mcap_ros2 writers and the json module."""
    import pymap3d
    from mcap_ros2.writer import Writer

    lat0, lon0, h0 = GEO_ORIGIN
    rng = np.random.default_rng(23)
    odo, gnss, lidar = log["odometry"], log["gnss"], log["lidar"]
    belief, spat, lead, ctl = log["belief"], log["spat"], log["lead"], log["control"]
    route = log.meta.route
    assert route is not None
    length = float(max(gnss.f("s_m").max(), belief.f("s_m").max())) + 600.0
    lane = Lane.make(length, n_vertices)

    # route: centerline + stop bars as GeoJSON (lon, lat)
    lat, lon, _ = pymap3d.enu2geodetic(lane.xy[:, 0], lane.xy[:, 1], 0.0, lat0, lon0, h0)
    bars_s = np.array([b.s_m for b in route.stop_bars])
    bx, by, _ = lane.at(bars_s)
    blat, blon, _ = pymap3d.enu2geodetic(bx, by, 0.0, lat0, lon0, h0)
    features: list[dict[str, Any]] = [
        {
            "type": "Feature",
            "geometry": {
                "type": "LineString",
                "coordinates": np.round(np.stack([lon, lat], 1), 9).tolist(),
            },
            "properties": {"origin": [lat0, lon0, h0], "name": "bench lane"},
        }
    ]
    for b, la, lo in zip(route.stop_bars, blat.tolist(), blon.tolist(), strict=True):
        features.append(
            {
                "type": "Feature",
                "geometry": {"type": "Point", "coordinates": [round(lo, 9), round(la, 9)]},
                "properties": {
                    "signal_group": b.signal_group,
                    "intersection_id": b.intersection_id,
                    "name": f"bar {b.intersection_id}",
                },
            }
        )
    route_path = path.with_name(path.stem + ".route.geojson")
    route_path.write_text(json.dumps({"type": "FeatureCollection", "features": features}))
    path.with_name(path.stem + ".mapping.toml").write_text(FOREIGN_MAPPING, encoding="utf-8")

    # positions on the lane
    gx, gy, _ = lane.at(gnss.f("s_m"), rng.normal(0.0, 0.8, len(gnss)))
    g_lat, g_lon, _ = pymap3d.enu2geodetic(gx, gy, 0.0, lat0, lon0, h0)
    lx, ly, lyaw = lane.at(lidar.f("s_m"), rng.normal(0.0, 0.15, len(lidar)))
    ex, ey, _ = lane.at(belief.f("s_m"), rng.normal(0.0, 0.05, len(belief)))
    t10 = gnss.t_ns
    tx, ty, _ = lane.at(lidar.f("s_m"))  # the reference: the (unfaulted) LiDAR track
    t_lat, t_lon, _ = pymap3d.enu2geodetic(tx, ty, 0.0, lat0, lon0, h0)
    odo_x = np.concatenate([[0.0], np.cumsum(odo.f("speed_mps")[1:] * 0.02)])

    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("wb") as fh:
        w = Writer(fh)
        schemas = {name: w.register_msgdef(name, text) for name, text in MSGDEFS.items()}
        raw = w._writer
        json_ch: dict[str, int] = {}
        for topic, schema in (
            ("/rtk/fix", "foxglove.LocationFix"),
            ("/v2x/spat", "us.dot.its.jpo.ode.model.OdeSpatPayload"),
            ("/ego/state", "robot_msgs/EgoState"),
            ("/perception/lead", "robot_msgs/LeadTarget"),
            ("/vehicle/mode", "robot_msgs/DriveMode"),
        ):
            sid = raw.register_schema(schema, "jsonschema", b"{}")
            json_ch[topic] = raw.register_channel(topic, "json", sid, {})
        # (t, stream, row), stream order: odom, gnss, lidar, truth, spat, belief, lead, control
        streams = [
            odo.t_ns,
            t10,
            lidar.t_ns,
            lidar.t_ns,
            spat.t_ns,
            belief.t_ns,
            lead.t_ns,
            ctl.t_ns,
        ]
        keys = np.concatenate(
            [np.stack([t, np.full(len(t), k), np.arange(len(t))], 1) for k, t in enumerate(streams)]
        )
        keys = keys[np.lexsort((keys[:, 2], keys[:, 1], keys[:, 0]))].tolist()
        ou, ox, otl = odo.f("speed_mps").tolist(), odo_x.tolist(), odo.t_ns.tolist()
        glat, glon, gval = g_lat.tolist(), g_lon.tolist(), gnss["valid"].tolist()
        hacc = gnss.f("h_acc_m").tolist()
        lxl, lyl, lyawl, lval = lx.tolist(), ly.tolist(), lyaw.tolist(), lidar["valid"].tolist()
        tlat, tlon = t_lat.tolist(), t_lon.tolist()
        exl, eyl = ex.tolist(), ey.tolist()
        sg, sph = spat["signal_group"].tolist(), spat["phase"].tolist()
        smin, smax, slk = (spat[c].tolist() for c in ("min_end_ns", "max_end_ns", "likely_end_ns"))
        gap, lsp, lac = (lead.f(c).tolist() for c in ("gap_m", "lead_speed_mps", "lead_accel_mps2"))
        mode, acmd = ctl["mode"].tolist(), ctl.f("accel_cmd_mps2").tolist()
        cov36 = [0.0] * 36
        write, add = w.write_message, raw.add_message
        dumps = json.dumps
        for t, k, r in keys:
            if k == 0:
                msg: dict[str, Any] = _odometry_msg(otl[r], ox[r], ou[r], cov36)
                write("/odom", schemas["nav_msgs/msg/Odometry"], msg, log_time=t, sequence=r)
            elif k == 1:
                msg = _navsatfix_msg(t, gval[r], glat[r], glon[r], h0, hacc[r])
                write(
                    "/gnss/fix", schemas["sensor_msgs/msg/NavSatFix"], msg, log_time=t, sequence=r
                )
            elif k == 2:
                if not lval[r]:
                    continue
                half = lyawl[r] / 2
                msg = {
                    "header": {"stamp": _stamp(t), "frame_id": "map"},
                    "pose": {
                        "pose": {
                            "position": {"x": lxl[r], "y": lyl[r], "z": 0.0},
                            "orientation": {
                                "x": 0.0,
                                "y": 0.0,
                                "z": float(np.sin(half)),
                                "w": float(np.cos(half)),
                            },
                        },
                        "covariance": [0.06] + [0.0] * 6 + [0.06] + [0.0] * 28,
                    },
                }
                write(
                    "/localization/lidar_pose",
                    schemas["geometry_msgs/msg/PoseWithCovarianceStamped"],
                    msg,
                    log_time=t,
                    sequence=r,
                )
            else:
                if k == 3:
                    topic = "/rtk/fix"
                    data = dumps(
                        {
                            "timestamp": _stamp(t),
                            "frame_id": "rtk",
                            "latitude": tlat[r],
                            "longitude": tlon[r],
                            "altitude": h0,
                            "position_covariance": [0.0004, 0, 0, 0, 0.0004, 0, 0, 0, 0.001],
                            "position_covariance_type": 2,
                        }
                    ).encode()
                elif k == 4:
                    topic = "/v2x/spat"
                    data = ode_spat_message(t, sg[r], sph[r], (smin[r], smax[r], slk[r]))
                elif k == 5:
                    topic = "/ego/state"
                    data = dumps({"stamp": t, "pose": {"x": exl[r], "y": eyl[r]}}).encode()
                elif k == 6:
                    topic = "/perception/lead"
                    data = dumps(
                        {"range": gap[r], "target": {"speed": lsp[r], "accel": lac[r]}}
                    ).encode()
                else:
                    topic = "/vehicle/mode"
                    data = dumps({"mode": mode[r], "cmd": {"accel": acmd[r]}}).encode()
                add(channel_id=json_ch[topic], log_time=t, publish_time=t, sequence=r, data=data)
        w.finish()  # type: ignore[no-untyped-call]
    tmp.replace(path)
    return path


def _read_messages(path: Path) -> list[tuple[str, int, bytes]]:
    from mcap.reader import make_reader

    with path.open("rb") as fh:
        reader = make_reader(fh)
        return [(ch.topic, msg.log_time, msg.data) for _, ch, msg in reader.iter_messages()]


def write_heavy(native: Path, path: Path, sizes: Sizes, *, own_chunks: bool) -> Path:
    """``native`` plus ``/lidar/points`` blobs; ``own_chunks``: each blob in its own chunk."""
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer

    n_blobs = max(1, sizes.heavy_bytes // sizes.blob_bytes)
    rng = np.random.default_rng(11)
    pool = [rng.integers(0, 256, sizes.blob_bytes, dtype=np.uint8).tobytes() for _ in range(8)]
    tmp = path.with_name(path.name + ".tmp")
    with native.open("rb") as src, tmp.open("wb") as fh:
        reader = make_reader(src)
        summary = reader.get_summary()
        assert summary is not None
        w = Writer(fh, compression=CompressionType.ZSTD, enable_crcs=True, enable_data_crcs=True)
        header = reader.get_header()
        w.start(profile=header.profile, library=header.library)
        for meta in reader.iter_metadata():
            w.add_metadata(meta.name, dict(meta.metadata))
        sid_map = {
            sid: w.register_schema(s.name, s.encoding, s.data) for sid, s in summary.schemas.items()
        }
        cid_map = {
            cid: w.register_channel(
                c.topic, c.message_encoding, sid_map[c.schema_id], dict(c.metadata)
            )
            for cid, c in summary.channels.items()
        }
        blob_sid = w.register_schema("bench.PointCloudBlob", "", b"")
        blob_cid = w.register_channel("/lidar/points", "application/octet-stream", blob_sid, {})
        stats = summary.statistics
        assert stats is not None
        t_first, t_last = stats.message_start_time, stats.message_end_time
        blob_t = np.linspace(t_first, t_last, n_blobs + 2)[1:-1].astype(np.int64).tolist()
        b = 0
        for _, ch, msg in reader.iter_messages():
            while b < len(blob_t) and blob_t[b] <= msg.log_time:
                if own_chunks:
                    w.flush()  # type: ignore[no-untyped-call]  # close the chunk of small messages; the blob fills its own
                w.add_message(blob_cid, blob_t[b], pool[b % len(pool)], blob_t[b], b)
                if own_chunks:
                    w.flush()  # type: ignore[no-untyped-call]
                b += 1
            w.add_message(cid_map[ch.id], msg.log_time, msg.data, msg.publish_time, msg.sequence)
        w.finish()  # type: ignore[no-untyped-call]
    tmp.replace(path)
    return path


# ---------------------------------------------------------------------- cache


@dataclass(frozen=True)
class DataSet:
    native: Path
    ros2: Path
    heavy_own: Path
    heavy_mixed: Path
    seconds: float
    heavy_topic: str = "/lidar/points"
    foreign: Path | None = None

    def foreign_options(self) -> tuple[Path, Path]:
        """(mapping, route) files of the foreign log."""
        assert self.foreign is not None
        f = self.foreign
        return f.with_name(f.stem + ".mapping.toml"), f.with_name(f.stem + ".route.geojson")


def _cached(
    path: Path, tag: str, make: Callable[[], Path], force: bool, say: Callable[[str], None]
) -> Path:
    stamp = path.with_name(path.name + ".tag")
    if not force and path.exists() and stamp.exists() and stamp.read_text(encoding="utf-8") == tag:
        return path
    t = time.perf_counter()
    make()
    stamp.write_text(tag, encoding="utf-8")
    say(
        f"wrote {path.name}: {path.stat().st_size / 1e6:,.1f} MB in {time.perf_counter() - t:.1f} s"
    )
    return path


def ensure(
    data: Path = DATA,
    *,
    small: bool = False,
    force: bool = False,
    heavy: bool = True,
    foreign: bool = True,
    say: Callable[[str], None] = print,
) -> DataSet:
    """Generate (or reuse) the benchmark files in ``data``; returns their paths."""
    sizes = SMALL if small else FULL
    data.mkdir(parents=True, exist_ok=True)
    pre = "small_" if small else ""
    paths = DataSet(
        native=data / f"{pre}drive_1h.mcap",
        ros2=data / f"{pre}drive_1h_ros2.mcap",
        heavy_own=data / f"{pre}heavy_own.mcap",
        heavy_mixed=data / f"{pre}heavy_mixed.mcap",
        seconds=sizes.seconds,
        foreign=data / f"{pre}foreign_1h.mcap",
    )
    log: list[DriveLog] = []

    def the_log() -> DriveLog:
        if not log:
            log.append(drive_log(sizes.seconds))
        return log[0]

    _cached(paths.native, sizes.tag, lambda: write_native(the_log(), paths.native), force, say)
    _cached(paths.ros2, sizes.tag, lambda: write_ros2(the_log(), paths.ros2), force, say)
    if foreign:
        fpath = paths.foreign
        assert fpath is not None
        _cached(
            fpath,
            f"{sizes.tag}_f{FOREIGN_VERSION}_{FOREIGN_VERTICES}",
            lambda: write_foreign(the_log(), fpath),
            force,
            say,
        )
    if heavy:
        for path, own in ((paths.heavy_own, True), (paths.heavy_mixed, False)):
            _cached(
                path,
                sizes.tag,
                lambda p=path, o=own: write_heavy(paths.native, p, sizes, own_chunks=o),  # type: ignore[misc]
                force,
                say,
            )
    return paths


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--small", action="store_true", help="tiny versions (CI smoke test)")
    ap.add_argument(
        "--data", type=Path, default=DATA, help="cache folder (default benchmarks/data)"
    )
    ap.add_argument("--force", action="store_true", help="regenerate even when cached")
    ap.add_argument("--no-heavy", action="store_true", help="skip the 2 GB heavy-topic logs")
    args = ap.parse_args(argv)
    ds = ensure(args.data, small=args.small, force=args.force, heavy=not args.no_heavy)
    print(json.dumps({k: str(v) for k, v in ds.__dict__.items()}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
