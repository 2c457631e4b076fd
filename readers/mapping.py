"""How a foreign log maps onto the data model: the mapping file, and the MCAP reader.

Mapping file (TOML; every key optional; ``erl-audit info LOG --mapping-template F``
writes one to start from)::

    [log]
    time = "log"                  # "log": MCAP log time (default); "header": header stamps
    origin = [42.3758, -71.1474, 0.0]   # WGS84 origin of the local ENU frame
    off_route_m = 10.0            # farther from the route centerline: reported off-route
    log_id = "husky-2015-05-21"
    vehicle_id = "husky"
    ignore = ["/camera/image"]    # topics never read

    [channels.gnss]
    topic = "/fix"                # an MCAP topic ...
    time = "header"               # per channel, overrides [log] time

    [channels.odometry]
    file = "wheels.csv"           # ... or a file of a CSV folder (readers.foreign_csv)
    time_column = "timestamp"
    time_format = "epoch_ms"      # epoch_s | epoch_ms | epoch_us | epoch_ns | iso8601
    fields = { speed_mps = "Speed", yaw_rate_rps = "YawRate" }   # column <- name / path
    units = { speed_mps = "km/h", yaw_rate_rps = "deg/s" }      # unit of the source

For a JSON MCAP topic, ``fields`` are dotted paths into each message
(``"twist.linear.x"``, ``"pos.0"`` for a list element). A channel mapped here takes
precedence over the channel found by schema: another topic that would feed it is ignored.

:func:`read_mcap_log` is the MCAP reader of :func:`readers.open_log`: one pass through
:mod:`readers._mcap_io` with every registered decoder factory (native JSON, ROS 2 CDR,
foxglove, ODE SPaT) behind the mapping, then :func:`finish_channels`, which turns what
the decoders produced into the data model's local frame:

- header stamps replace log times where the mapping asks for them;
- a truth channel keeps only its valid rows;
- an IMU (``_imu``) gives ``odometry.accel_mps2`` only when the odometry has none and the
  IMU is mounted level (gravity on +z within 1 m/s², REP 103: x forward): its x
  acceleration, interpolated at the odometry times. A rotated IMU is not used (the core
  then differentiates the speed) and ``extra["imu"]`` says so;
- WGS84 (lat_deg, lon_deg) becomes local ENU x_m, y_m; the origin is the route's, else
  the mapping's, else the first valid GNSS fix (``LogMeta.geo_origin``);
- with a route centerline, 2-D positions are projected along it: s_m, with the lateral
  offsets summarised in ``extra["route_projection"]`` and off-route samples reported
  (a QualityIssue of kind ``off_route``). Poses (lidar, truth) given as x_m, y_m are taken
  to be in that same local ENU frame.
"""

from __future__ import annotations

import os
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import orjson

from erl_audit.errors import InputError
from erl_audit.model import CHANNELS, POSITION_CHANNELS, DriveLog, LogMeta, QualityIssue, Route
from readers import _mcap_io, _native, routes
from readers._mcap_io import I64, ChannelDecoder, Columns, DecoderFactory, McapChannel

__all__ = [
    "ChannelMapping",
    "LogMapping",
    "convert_units",
    "finish_channels",
    "load_mapping",
    "mapping_factories",
    "read_mcap_log",
    "template",
]

F64 = npt.NDArray[np.float64]

TIME_SOURCES = ("log", "header")
TIME_FORMATS = ("epoch_s", "epoch_ms", "epoch_us", "epoch_ns", "iso8601")

#: unit -> (dimension, factor to the data model's unit)
UNITS: dict[str, tuple[str, float]] = {
    "m/s": ("speed", 1.0),
    "mps": ("speed", 1.0),
    "km/h": ("speed", 1 / 3.6),
    "kph": ("speed", 1 / 3.6),
    "kmh": ("speed", 1 / 3.6),
    "mph": ("speed", 0.44704),
    "kn": ("speed", 0.514444),
    "knots": ("speed", 0.514444),
    "m": ("length", 1.0),
    "cm": ("length", 0.01),
    "mm": ("length", 0.001),
    "km": ("length", 1000.0),
    "ft": ("length", 0.3048),
    "mi": ("length", 1609.344),
    "rad": ("angle", 1.0),
    "deg": ("angle", np.pi / 180),
    "degrees": ("angle", np.pi / 180),
    "rad/s": ("rate", 1.0),
    "deg/s": ("rate", np.pi / 180),
    "m/s2": ("accel", 1.0),
    "m/s^2": ("accel", 1.0),
    "m/s²": ("accel", 1.0),
    "g": ("accel", 9.80665),
    "ns": ("time", 1.0),
    "us": ("time", 1e3),
    "ms": ("time", 1e6),
    "s": ("time", 1e9),
}
_SUFFIX_DIM = {
    "_mps": "speed",
    "_mps2": "accel",
    "_rps": "rate",
    "_rad": "angle",
    "_m": "length",
    "_ns": "time",
    "_deg": "degrees",
}


@dataclass(frozen=True)
class ChannelMapping:
    """Where one data-model channel comes from."""

    channel: str
    topic: str | None = None
    file: str | None = None
    time: str | None = None  # None: the [log] default
    time_column: str | None = None
    time_format: str | None = None
    fields: Mapping[str, str] = field(default_factory=dict)
    units: Mapping[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class LogMapping:
    """A loaded mapping file."""

    channels: Mapping[str, ChannelMapping] = field(default_factory=dict)
    time: str = "log"
    origin: tuple[float, float, float] | None = None
    off_route_m: float = routes.OFF_ROUTE_M
    log_id: str = ""
    vehicle_id: str = ""
    ignore: tuple[str, ...] = ()
    source: str = ""

    def time_of(self, channel: str) -> str:
        cm = self.channels.get(channel)
        return cm.time if cm is not None and cm.time is not None else self.time

    def by_topic(self) -> dict[str, ChannelMapping]:
        return {c.topic: c for c in self.channels.values() if c.topic is not None}

    def has_files(self) -> bool:
        return any(c.file is not None for c in self.channels.values())


def _str(v: object, what: str, where: str) -> str:
    if not isinstance(v, str):
        raise InputError(f"{where}: {what} must be text, not {v!r}.")
    return v


def _str_map(v: object, what: str, where: str) -> dict[str, str]:
    if v is None:
        return {}
    if not isinstance(v, Mapping) or not all(
        isinstance(k, str) and isinstance(x, str) for k, x in v.items()
    ):
        raise InputError(f"{where}: {what} must be a table of text values.")
    return dict(v)


def parse_mapping(doc: Mapping[str, Any], where: str = "Mapping") -> LogMapping:
    """A LogMapping from a parsed TOML document (validated; one-sentence InputErrors)."""
    known_top = {"log", "channels"}
    extra_keys = set(doc) - known_top
    if extra_keys:
        raise InputError(
            f"{where}: unknown section(s) {', '.join(sorted(extra_keys))} (known: [log], "
            "[channels.<name>])."
        )
    log = doc.get("log", {})
    if not isinstance(log, Mapping):
        raise InputError(f"{where}: [log] must be a table.")
    time = _str(log.get("time", "log"), "[log] time", where)
    if time not in TIME_SOURCES:
        raise InputError(f"{where}: [log] time must be 'log' or 'header', not {time!r}.")
    origin: tuple[float, float, float] | None = None
    if "origin" in log:
        o = log["origin"]
        if (
            not isinstance(o, list)
            or len(o) not in (2, 3)
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in o)
        ):
            raise InputError(f"{where}: [log] origin must be [lat_deg, lon_deg, alt_m].")
        origin = (float(o[0]), float(o[1]), float(o[2]) if len(o) == 3 else 0.0)
    off = log.get("off_route_m", routes.OFF_ROUTE_M)
    if isinstance(off, bool) or not isinstance(off, int | float) or not off > 0:
        raise InputError(f"{where}: [log] off_route_m must be a positive number.")
    ignore = log.get("ignore", [])
    if not isinstance(ignore, list) or not all(isinstance(t, str) for t in ignore):
        raise InputError(f"{where}: [log] ignore must be a list of topic names.")
    chans_raw = doc.get("channels", {})
    if not isinstance(chans_raw, Mapping):
        raise InputError(f"{where}: [channels] must be a table of [channels.<name>] tables.")
    channels: dict[str, ChannelMapping] = {}
    allowed = {"topic", "file", "time", "time_column", "time_format", "fields", "units"}
    for name, body in chans_raw.items():
        if name not in CHANNELS:
            raise InputError(
                f"{where}: [channels.{name}] is not a channel of the data model "
                f"(known: {', '.join(CHANNELS)})."
            )
        if not isinstance(body, Mapping):
            raise InputError(f"{where}: [channels.{name}] must be a table.")
        bad = set(body) - allowed
        if bad:
            raise InputError(
                f"{where}: [channels.{name}] has unknown key(s) {', '.join(sorted(bad))} "
                f"(known: {', '.join(sorted(allowed))})."
            )
        ch_time = body.get("time")
        if ch_time is not None and ch_time not in TIME_SOURCES:
            raise InputError(f"{where}: [channels.{name}] time must be 'log' or 'header'.")
        fmt = body.get("time_format")
        if fmt is not None and fmt not in TIME_FORMATS:
            raise InputError(
                f"{where}: [channels.{name}] time_format must be one of {', '.join(TIME_FORMATS)}."
            )
        units = _str_map(body.get("units"), f"[channels.{name}] units", where)
        for col, unit in units.items():
            _factor(col, unit, f"{where}: [channels.{name}] units")
        topic = body.get("topic")
        file = body.get("file")
        channels[name] = ChannelMapping(
            channel=name,
            topic=None if topic is None else _str(topic, f"[channels.{name}] topic", where),
            file=None if file is None else _str(file, f"[channels.{name}] file", where),
            time=ch_time,
            time_column=None
            if body.get("time_column") is None
            else _str(body["time_column"], "time_column", where),
            time_format=fmt,
            fields=_str_map(body.get("fields"), f"[channels.{name}] fields", where),
            units=units,
        )
    topics = [c.topic for c in channels.values() if c.topic is not None]
    dup = {t for t in topics if topics.count(t) > 1}
    if dup:
        raise InputError(f"{where}: topic(s) {', '.join(sorted(dup))} are mapped to two channels.")
    return LogMapping(
        channels=channels,
        time=time,
        origin=origin,
        off_route_m=float(off),
        log_id=_str(log.get("log_id", ""), "[log] log_id", where),
        vehicle_id=_str(log.get("vehicle_id", ""), "[log] vehicle_id", where),
        ignore=tuple(ignore),
    )


def load_mapping(path: str | os.PathLike[str]) -> LogMapping:
    """Read a mapping TOML file (see the module docstring)."""
    p = Path(path)
    where = f"Mapping file {str(p)!r}"
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as err:
        raise InputError(f"{where} cannot be read ({err.strerror}).") from None
    except UnicodeDecodeError:
        raise InputError(f"{where} is not UTF-8 text.") from None
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise InputError(f"{where} is not valid TOML ({err}).") from None
    m = parse_mapping(doc, where)
    return LogMapping(**{**m.__dict__, "source": str(p)})


def checked_mapping(mapping: object) -> LogMapping | None:
    """A mapping option: None, a LogMapping, or a path to load."""
    if mapping is None or isinstance(mapping, LogMapping):
        return mapping
    if isinstance(mapping, str | os.PathLike):
        return load_mapping(mapping)
    raise InputError(f"The mapping option must be a mapping file or LogMapping, not {mapping!r}.")


def _factor(column: str, unit: str, where: str) -> float:
    u = unit.strip()
    if column.endswith("_deg"):
        if u.lower() in ("deg", "degrees"):
            return 1.0
        if u.lower() == "rad":
            return 180 / np.pi
        raise InputError(f"{where}: {column} is in degrees; unit {unit!r} is not an angle.")
    entry = UNITS.get(u) or UNITS.get(u.lower())
    if entry is None:
        raise InputError(f"{where}: unknown unit {unit!r} (known: {', '.join(UNITS)}).")
    want = next(
        (d for s, d in sorted(_SUFFIX_DIM.items(), key=lambda x: -len(x[0])) if column.endswith(s)),
        None,
    )
    if want is None:
        raise InputError(f"{where}: column {column!r} takes no unit.")
    if entry[0] != want:
        raise InputError(f"{where}: unit {unit!r} of {column} is a {entry[0]}, not a {want}.")
    return entry[1]


def convert_units(cols: Columns, units: Mapping[str, str], where: str) -> Columns:
    """Columns with each ``units[column]`` converted into the data model's unit."""
    out = dict(cols)
    for col, unit in units.items():
        if col in out:
            f = _factor(col, unit, where)
            if f != 1.0:
                v = np.asarray(out[col], dtype=np.float64)
                out[col] = v * f
    return out


# ---------------------------------------------------------------------- JSON field paths


def _path_get(obj: Any, path: tuple[str, ...]) -> Any:
    for part in path:
        if type(obj) is dict or isinstance(obj, Mapping):  # a dict first: no ABC check
            obj = obj.get(part)
        elif isinstance(obj, list) and part.lstrip("-").isdigit():
            i = int(part)
            obj = obj[i] if -len(obj) <= i < len(obj) else None
        else:
            return None
        if obj is None:
            return None
    return obj


def _as_number(v: Any) -> float:
    if isinstance(v, bool):
        return float(v)
    if isinstance(v, int | float):
        return float(v)
    return float("nan")


@_native.without_gc
def _json_fields_decode(
    channel: str, fields: Mapping[str, str], payloads: list[bytes], t_ns: I64
) -> Columns:
    rows = _native.loads_batch(payloads)
    spec = CHANNELS[channel]
    out: Columns = {"t_ns": t_ns}
    for col, path in fields.items():
        parts = tuple(path.split("."))
        vals = _path_values(rows, parts)
        cs = spec.column(col)
        kind = cs.kind if cs is not None else "float"
        if kind == "str":
            out[col] = np.array(["" if v is None else str(v) for v in vals], dtype=np.str_)
        elif kind == "bool":
            out[col] = np.array([bool(v) for v in vals], dtype=bool)
        elif kind == "int":
            nums = np.array([_as_number(v) for v in vals])
            ok = np.isfinite(nums)
            out[col] = np.where(ok, nums, -1).astype(np.int64)
        else:
            out[col] = _numbers(vals)
    return out


def _path_values(rows: list[Any], parts: tuple[str, ...]) -> list[Any]:
    """``_path_get`` of every row; plain subscripts first (every row a dict down the path),
    the general walk when one row is not."""
    try:
        if len(parts) == 1:
            (a,) = parts
            return [r[a] for r in rows]
        if len(parts) == 2:
            a, b = parts
            return [r[a][b] for r in rows]
        if len(parts) == 3:
            a, b, c = parts
            return [r[a][b][c] for r in rows]
    except (KeyError, TypeError, IndexError):
        pass
    return [_path_get(r, parts) for r in rows]


def _numbers(vals: list[Any]) -> npt.NDArray[np.float64]:
    """``_as_number`` of every value; one numpy conversion when all are floats."""
    if all(type(v) is float for v in vals):
        return np.array(vals, dtype=np.float64)
    return np.array([_as_number(v) for v in vals], dtype=np.float64)


def _ros_fields_decode(
    channel: str,
    fields: Mapping[str, str],
    decoder: Any,
    payloads: list[bytes],
    t_ns: I64,
) -> Columns:
    """Any ROS 2 type, by field path, through mcap_ros2 (slow: one message at a time)."""
    msgs = [decoder(p) for p in payloads]
    out: Columns = {"t_ns": t_ns}
    for col, path in fields.items():
        parts = path.split(".")
        vals = []
        for m in msgs:
            obj: Any = m
            for part in parts:
                obj = obj[int(part)] if part.isdigit() else getattr(obj, part, None)
                if obj is None:
                    break
            vals.append(_as_number(obj))
        out[col] = np.array(vals, dtype=np.float64)
    return out


def _field_decoder(ch: McapChannel, cm: ChannelMapping) -> ChannelDecoder | None:
    if ch.message_encoding == "json":
        return ChannelDecoder(
            cm.channel, partial(_json_fields_decode, cm.channel, dict(cm.fields)), "json fields"
        )
    if ch.message_encoding == "cdr" and ch.schema is not None:
        from mcap_ros2.decoder import DecoderFactory as Ros2Factory

        dec = Ros2Factory().decoder_for(ch.message_encoding, ch.schema)  # type: ignore[arg-type]
        if dec is None:
            return None
        return ChannelDecoder(
            cm.channel,
            partial(_ros_fields_decode, cm.channel, dict(cm.fields), dec),
            "ros2 fields (mcap_ros2)",
        )
    return None


def _with_units(dec: ChannelDecoder, units: Mapping[str, str]) -> ChannelDecoder:
    if not units:
        return dec
    where = f"mapping of channel {dec.channel!r}"

    def decode(payloads: list[bytes], t_ns: I64) -> Columns:
        return convert_units(dec.decode(payloads, t_ns), units, where)

    return ChannelDecoder(dec.channel, decode, dec.name)


def _first(factories: list[DecoderFactory], ch: McapChannel) -> ChannelDecoder | None:
    for f in factories:
        d = f(ch)
        if d is not None:
            return d
    return None


def mapping_factories(mapping: LogMapping | None) -> list[DecoderFactory]:
    """The decoder factories of one read: the registered ones, behind the mapping."""
    base = list(_mcap_io.DECODER_FACTORIES)
    if mapping is None:
        return base
    by_topic = mapping.by_topic()
    claimed = {c.channel for c in mapping.channels.values() if c.topic or c.file}
    ignore = set(mapping.ignore)

    def factory(ch: McapChannel) -> ChannelDecoder | None:
        if ch.topic in ignore:
            return None
        cm = by_topic.get(ch.topic)
        if cm is not None:
            dec = _field_decoder(ch, cm) if cm.fields else _first(base, ch)
            if dec is None:
                raise InputError(
                    f"The mapping maps topic {ch.topic!r} to {cm.channel!r}, but erl-audit "
                    f"cannot decode its messages ({ch.message_encoding}, schema "
                    f"{ch.schema.name if ch.schema else 'none'!r}); give fields = {{...}} paths."
                )
            return _with_units(ChannelDecoder(cm.channel, dec.decode, dec.name), cm.units)
        dec = _first(base, ch)
        if dec is None or dec.channel in claimed:
            return None
        return dec

    return [factory]


# ---------------------------------------------------------------------- finishing


def _imu_accel(odo: Columns, imu: Columns, extra: dict[str, object]) -> None:
    """odometry.accel_mps2 from a level IMU (see the module docstring)."""
    if "accel_mps2" in odo or len(imu.get("t_ns", ())) < 2 or len(odo["t_ns"]) < 2:
        return
    ax, ay, az = (np.asarray(imu[k], dtype=np.float64) for k in ("ax_mps2", "ay_mps2", "az_mps2"))
    g = (float(np.nanmedian(ax)), float(np.nanmedian(ay)), float(np.nanmedian(az)))
    level = abs(g[2] - 9.80665) < 1.0 and abs(g[0]) < 1.0 and abs(g[1]) < 1.0
    if not level:
        extra["imu"] = (
            "not used for accel_mps2: the IMU is not mounted level (median acceleration "
            f"x {g[0]:.2f}, y {g[1]:.2f}, z {g[2]:.2f} m/s²; gravity should be on +z); the audit "
            "differentiates the odometry speed instead"
        )
        return
    t_imu = np.asarray(imu["t_ns"], dtype=np.int64)
    t_odo = np.asarray(odo["t_ns"], dtype=np.int64)
    t0 = int(t_odo[0])
    ok = np.isfinite(ax)
    odo["accel_mps2"] = np.interp(
        (t_odo - t0).astype(np.float64), (t_imu[ok] - t0).astype(np.float64), ax[ok]
    )
    extra["imu"] = "accel_mps2 is the level IMU's x acceleration, interpolated at odometry times"


def _origin(
    cols: Mapping[str, Columns],
    route: Route | None,
    mapping: LogMapping | None,
    given: tuple[float, float, float] | None,
) -> tuple[float, float, float] | None:
    if isinstance(route, routes.GeoRoute):
        return route.origin
    if mapping is not None and mapping.origin is not None:
        return mapping.origin
    if given is not None:
        return given
    for name in ("gnss", "truth"):
        c = cols.get(name)
        if c is None or "lat_deg" not in c:
            continue
        lat = np.asarray(c["lat_deg"], dtype=np.float64)
        lon = np.asarray(c["lon_deg"], dtype=np.float64)
        ok = np.isfinite(lat) & np.isfinite(lon)
        if "valid" in c:
            ok &= np.asarray(c["valid"], dtype=bool)
        idx = np.flatnonzero(ok)
        if len(idx):
            i = int(np.argmin(np.asarray(c["t_ns"])[idx]))
            j = int(idx[i])
            alt = float(c["alt_m"][j]) if "alt_m" in c and np.isfinite(c["alt_m"][j]) else 0.0
            return (float(lat[j]), float(lon[j]), alt)
    return None


def finish_channels(
    columns: Mapping[str, Columns],
    *,
    route: Route | None,
    mapping: LogMapping | None,
    geo_origin: tuple[float, float, float] | None = None,
) -> tuple[
    dict[str, Columns], tuple[float, float, float] | None, dict[str, object], list[QualityIssue]
]:
    """Decoder output -> data-model channels in one local frame (see the module docstring).

    Returns (channels, geo_origin, extra, quality).
    """
    cols: dict[str, Columns] = {k: dict(v) for k, v in columns.items()}
    extra: dict[str, object] = {}
    quality: list[QualityIssue] = []
    # time source
    for name, c in cols.items():
        if mapping is not None and mapping.time_of(name.lstrip("_")) == "header":
            if "stamp_ns" not in c:
                raise InputError(
                    f"The mapping asks for header time on channel {name!r}, but its messages "
                    "carry no header stamp."
                )
            c["t_ns"] = np.asarray(c["stamp_ns"], dtype=np.int64)
    # truth keeps its valid rows only
    truth = cols.get("truth")
    if truth is not None and "valid" in truth:
        ok = np.asarray(truth["valid"], dtype=bool)
        cols["truth"] = {k: v[ok] for k, v in truth.items() if k != "valid"}
    imu = cols.pop("_imu", None)
    if imu is not None and "odometry" in cols:
        _imu_accel(cols["odometry"], imu, extra)
    for k in [k for k in cols if k.startswith("_")]:
        cols.pop(k)
    # WGS84 -> local ENU
    origin = _origin(cols, route, mapping, geo_origin)
    for name in POSITION_CHANNELS:
        pc = cols.get(name)
        if pc is None or "lat_deg" not in pc or "lon_deg" not in pc:
            continue
        c = pc
        if "x_m" in c and "y_m" in c and "s_m" not in c and not isinstance(route, routes.GeoRoute):
            continue
        if origin is None:
            continue
        alt = c.get("alt_m", np.full(len(c["t_ns"]), np.nan))
        e, n, _ = routes.wgs84_to_enu(c["lat_deg"], c["lon_deg"], alt, origin)
        c["x_m"], c["y_m"] = e, n
    # a route with a centerline: 2-D -> 1-D along-track
    if route is not None:
        two_d = [
            n for n in POSITION_CHANNELS if n in cols and "s_m" not in cols[n] and "x_m" in cols[n]
        ]
        if two_d and len(route.centerline_xy_m) < 2:
            raise InputError(
                "The route has no centerline, so the 2-D positions of this log cannot be placed "
                "along it; give a GeoJSON route with a LineString lane centerline."
            )
        if two_d:
            line = np.asarray(route.centerline_xy_m, dtype=np.float64)
            off_m = mapping.off_route_m if mapping is not None else routes.OFF_ROUTE_M
            summary: dict[str, object] = {}
            for name in two_d:
                c = cols[name]
                pr = routes.project(np.stack([c["x_m"], c["y_m"]], axis=1), line, off_m)
                c["s_m"] = pr.s_m
                for k in ("x_m", "y_m"):
                    c.pop(k)
                fin = np.isfinite(pr.lateral_m)
                summary[name] = {
                    "samples": len(pr.s_m),
                    "off_route": int(pr.off_route.sum()),
                    "lateral_rms_m": float(np.sqrt(np.mean(pr.lateral_m[fin] ** 2)))
                    if fin.any()
                    else None,
                    "lateral_max_m": float(np.max(np.abs(pr.lateral_m[fin])))
                    if fin.any()
                    else None,
                }
                n_off = int(pr.off_route.sum())
                if n_off:
                    t = np.asarray(c["t_ns"], dtype=np.int64)[pr.off_route]
                    quality.append(
                        QualityIssue(
                            name,
                            "off_route",
                            n_off,
                            f"{n_off} of {len(pr.s_m)} sample(s) lie off the route (beyond its "
                            f"ends or more than {off_m:g} m from the centerline)",
                            int(t.min()),
                            int(t.max()),
                        )
                    )
            extra["route_projection"] = summary
    return cols, origin, extra, quality


# ---------------------------------------------------------------------- the MCAP reader


def read_mcap_log(
    path: str | os.PathLike[str],
    *,
    route: Route | str | os.PathLike[str] | None = None,
    mapping: LogMapping | str | os.PathLike[str] | None = None,
) -> DriveLog:
    """Read any MCAP log erl-audit decodes (native, ROS 2, foxglove, ODE SPaT), salvaging damage.

    ``route`` (a Route, or a route file) replaces a recorded route and, with a centerline,
    makes the log 1-D along it; ``mapping`` (a LogMapping or a TOML file) overrides how
    topics become channels. Raises InputError (one sentence) when nothing usable is in it.
    """
    import readers

    readers._load_plugins()
    p = Path(path)
    lmap = checked_mapping(mapping)
    rt: Route | None = None
    if route is not None:
        rt = route if isinstance(route, Route) else routes.load_route(route)
    content = _mcap_io.read_mcap_content(p, mapping_factories(lmap), aux=True)
    where = f"MCAP file {str(p)!r}"
    fields: dict[str, Any] = {}
    raw = content.metadata.get(_native.METADATA_NAME)
    if raw is not None:
        fields = _native.meta_fields(_native.strings_to_record(raw, where), where)
    extra = dict(fields.pop("extra", {}))
    if rt is not None:
        fields["route"] = rt
    cols, origin, more, quality = finish_channels(
        content.columns,
        route=fields.get("route") if rt is not None or _has_line(fields.get("route")) else None,
        mapping=lmap,
        geo_origin=fields.pop("geo_origin", None),
    )
    extra.update(more)
    if content.undecoded:
        extra["undecoded_topics"] = content.undecoded
    if content.fingerprint:
        extra["input_fingerprint"] = content.fingerprint
        extra["input_hash"] = _mcap_io.FINGERPRINT_NOTE
    if content.decoders:
        extra["decoders"] = dict(content.decoders)
    if any(q.kind == "corruption" for q in content.quality):
        extra["salvage"] = content.salvage
    if lmap is not None:
        if lmap.vehicle_id:
            fields["vehicle_id"] = lmap.vehicle_id
        if lmap.source:
            extra["mapping"] = lmap.source
    if isinstance(rt, routes.GeoRoute) and rt.source:
        extra["route_file"] = rt.source
    log_id = (
        (lmap.log_id if lmap is not None and lmap.log_id else "")
        or fields.pop("log_id", "")
        or p.stem
    )
    fields.pop("log_id", None)
    meta = LogMeta(
        log_id=log_id,
        source_path=str(p),
        source_sha256=content.sha256,
        channel_map={k: v for k, v in content.channel_map.items() if not k.startswith("_")},
        geo_origin=origin,
        extra=extra,
        **fields,
    )
    log: DriveLog = _native.build_log(
        cols, meta, tuple(content.quality) + tuple(quality), where, "salvage" in extra
    )
    return log


def _has_line(route: object) -> bool:
    return isinstance(route, Route) and len(route.centerline_xy_m) >= 2


# ---------------------------------------------------------------------- template


def template(channel_topics: Mapping[str, str], *, files: bool = False, header: str = "") -> str:
    """A mapping file to start from: the inferred channel -> topic (or file) map, commented."""
    lines = [
        "# erl-audit mapping (TOML). Every key is optional; delete what you do not need.",
        *(f"# {h}" for h in header.splitlines() if h),
        "",
        "[log]",
        'time = "log"              # "log": MCAP log time; "header": header stamps',
        "# origin = [lat_deg, lon_deg, alt_m]   # local ENU origin (default: first GNSS fix)",
        f"# off_route_m = {routes.OFF_ROUTE_M:g}",
        '# log_id = ""',
        '# vehicle_id = ""',
        "# ignore = []             # topics never read",
        "",
    ]
    for name in CHANNELS:
        src = channel_topics.get(name)
        if src is None:
            lines.append(f"# [channels.{name}]")
            lines.append('# topic = ""' if not files else '# file = ""')
            lines.append("")
            continue
        lines.append(f"[channels.{name}]")
        key = "file" if files else "topic"
        lines.append(f"{key} = {orjson.dumps(src).decode()}")
        if not files:
            lines.append('# time = "header"')
        else:
            lines.append('# time_column = "t"')
            lines.append('# time_format = "epoch_s"   # epoch_s|epoch_ms|epoch_us|epoch_ns|iso8601')
        lines.append('# fields = { }   # column = "source name or dotted.path"')
        lines.append('# units = { }    # column = "km/h" | "deg" | "ms" ...')
        lines.append("")
    return "\n".join(lines)
