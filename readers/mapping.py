"""How a foreign log maps onto the data model: the mapping file, its unit conversions and
field-path decoders, and the mapping template.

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

The MCAP reader is :mod:`readers.mcap_reader`; the local frame (ENU, along-track) is
:mod:`readers.frame`.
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

from erl_audit.errors import InputError
from erl_audit.model import CHANNELS
from readers import _native, plugin, routes
from readers.plugin import I64, ChannelDecoder, Columns, DecoderFactory, McapChannel

__all__ = [
    "ChannelMapping",
    "LogMapping",
    "convert_units",
    "guess_csv",
    "load_mapping",
    "mapping_factories",
    "template",
    "toml_str",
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


def shown(name: str, width: int = 60) -> str:
    """A name from a log (a header field, a file name) as an error may show it: quoted,
    control characters escaped, at most ``width`` characters."""
    text = repr(name[: width + 1])
    return text if len(name) <= width else text[:-1] + "…" + text[-1]


def field_names(header: list[str], limit: int = 12) -> str:
    """The first ``limit`` header field names of a file the log owns, each :func:`shown`."""
    more = f", … ({len(header) - limit} more)" if len(header) > limit else ""
    return ", ".join(shown(h, 40) for h in header[:limit]) + more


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
    except RecursionError:
        raise InputError(f"{where} nests its arrays or tables too deep to read.") from None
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


def _path_get(obj: Any, path: tuple[str, ...] | list[str]) -> Any:
    """The value at a dotted path (object keys, list indexes, message attributes) or None."""
    for part in path:
        obj = _step(obj, part)
        if obj is None:
            return None
    return obj


def _as_number(v: Any) -> float:
    if isinstance(v, bool):
        return float(v)
    if isinstance(v, int | float):
        return float(v)
    return float("nan")


def _fields_at(obj: Any) -> list[str]:
    """The field names of a decoded message object (JSON object, ROS 2 message, list)."""
    if isinstance(obj, Mapping):
        return [str(k) for k in obj]
    if isinstance(obj, list | tuple):
        return [f"0..{len(obj) - 1}"] if obj else []
    slots = getattr(type(obj), "__slots__", None)
    if slots:
        return [str(s) for s in slots if not str(s).startswith("_")]
    return [k for k in vars(obj) if not k.startswith("_")] if hasattr(obj, "__dict__") else []


def _step(obj: Any, part: str) -> Any:
    if type(obj) is dict or isinstance(obj, Mapping):  # a dict first: no ABC check
        return obj.get(part)
    if isinstance(obj, list | tuple):
        if part.lstrip("-").isdigit() and -len(obj) <= int(part) < len(obj):
            return obj[int(part)]
        return None
    return getattr(obj, part, None)


def missing_path_error(channel: str, col: str, path: str, sample: Any, topic: str) -> InputError:
    """The error for a mapped field path found in no message: names the channel, the path
    and the fields that exist where the path stops."""
    obj, done = sample, list[str]()
    for part in path.split("."):
        nxt = _step(obj, part)
        if nxt is None:
            break
        obj, done = nxt, [*done, part]
    at = ".".join(done) or "the message"
    have = _fields_at(obj)
    return InputError(
        f"The mapping gives channel {channel!r} column {col} from field {path!r} of topic "
        f"{topic!r}, which its messages do not have: {at} has "
        + (f"the fields {', '.join(have[:30])}." if have else "no fields below it.")
    )


@_native.without_gc
def _json_fields_decode(
    channel: str, fields: Mapping[str, str], topic: str, payloads: list[bytes], t_ns: I64
) -> Columns:
    rows = _native.loads_batch(payloads)
    spec = CHANNELS[channel]
    out: Columns = {"t_ns": t_ns}
    for col, path in fields.items():
        parts = tuple(path.split("."))
        vals = _path_values(rows, parts)
        if rows and all(v is None for v in vals):
            raise missing_path_error(channel, col, path, rows[0], topic)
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
    topic: str,
    decoder: Any,
    payloads: list[bytes],
    t_ns: I64,
) -> Columns:
    """Any ROS 2 type, by field path, through mcap_ros2 (slow: one message at a time)."""
    msgs = [decoder(p) for p in payloads]
    out: Columns = {"t_ns": t_ns}
    for col, path in fields.items():
        parts = path.split(".")
        vals = [_path_get(m, parts) for m in msgs]
        if msgs and all(v is None for v in vals):
            raise missing_path_error(channel, col, path, msgs[0], topic)
        out[col] = np.array([_as_number(v) for v in vals], dtype=np.float64)
    return out


def _field_decoder(ch: McapChannel, cm: ChannelMapping) -> ChannelDecoder | None:
    if ch.message_encoding == "json":
        return ChannelDecoder(
            cm.channel,
            partial(_json_fields_decode, cm.channel, dict(cm.fields), ch.topic),
            "json fields",
        )
    if ch.message_encoding == "cdr" and ch.schema is not None:
        from mcap_ros2.decoder import DecoderFactory as Ros2Factory

        dec = Ros2Factory().decoder_for(ch.message_encoding, ch.schema)  # type: ignore[arg-type]
        if dec is None:
            return None
        return ChannelDecoder(
            cm.channel,
            partial(_ros_fields_decode, cm.channel, dict(cm.fields), ch.topic, dec),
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
    base = list(plugin.DECODER_FACTORIES)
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


# ---------------------------------------------------------------------- template


def toml_str(value: str) -> str:
    """A TOML basic string holding ``value`` exactly, whatever it contains (quotes,
    backslashes, control characters, DEL)."""
    out = []
    for ch in value:
        code = ord(ch)
        if ch in ('"', "\\"):
            out.append("\\" + ch)
        elif code < 0x20 or code == 0x7F:
            out.append(f"\\u{code:04X}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


#: A proposal for one channel of a template: where it comes from and, for a CSV file, its
#: time column and format, fields and units (missing keys are left commented).
Proposal = Mapping[str, object]


def _inline(table: Mapping[str, str]) -> str:
    return "{ " + ", ".join(f"{k} = {toml_str(v)}" for k, v in table.items()) + " }"


def template(
    channel_topics: Mapping[str, str | Proposal], *, files: bool = False, header: str = ""
) -> str:
    """A mapping file to start from: every channel recognised (a topic, or a file with its
    time column, fields and units), the others commented; valid TOML whatever the names."""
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
        raw = channel_topics.get(name)
        if raw is None:
            lines.append(f"# [channels.{name}]")
            lines.append('# topic = ""' if not files else '# file = ""')
            lines.append("")
            continue
        prop: Proposal = raw if isinstance(raw, Mapping) else {"file" if files else "topic": raw}
        lines.append(f"[channels.{name}]")
        key = "file" if "file" in prop else "topic"
        lines.append(f"{key} = {toml_str(str(prop[key]))}")
        if key == "topic":
            lines.append('# time = "header"')
        else:
            tc, tf = prop.get("time_column"), prop.get("time_format")
            lines.append(f"time_column = {toml_str(str(tc))}" if tc else '# time_column = "t"')
            lines.append(
                f"time_format = {toml_str(str(tf))}"
                if tf
                else '# time_format = "epoch_s"   # epoch_s|epoch_ms|epoch_us|epoch_ns|iso8601'
            )
        fields, units = prop.get("fields"), prop.get("units")
        if isinstance(fields, Mapping) and fields:
            lines.append(f"fields = {_inline(fields)}")
        else:
            lines.append('# fields = { }   # column = "source name or dotted.path"')
        if isinstance(units, Mapping) and units:
            lines.append(f"units = {_inline(units)}")
        else:
            lines.append('# units = { }    # column = "km/h" | "deg" | "ms" ...')
        lines.append("")
    return "\n".join(lines)


#: CSV header names recognised for a template: (channel, column, pattern on the lowercased
#: name). The first channel column a header matches wins; a header is used once.
_GUESSES: tuple[tuple[str, str, str], ...] = (
    ("gnss", "lat_deg", r"^(gps[ _]?|gnss[ _]?)?lat(itude)?(_deg)?(?![a-z])"),
    ("gnss", "lon_deg", r"^(gps[ _]?|gnss[ _]?)?(lon|lng|long|longitude)(_deg)?(?![a-z])"),
    ("gnss", "h_acc_m", r"^(h_?acc|horizontal[ _]accuracy)"),
    ("gnss", "alt_m", r"^(alt|altitude|height|elevation)(?![a-z])"),
    ("lead", "lead_speed_mps", r"^lead[ _]?(speed|vel)"),
    ("lead", "gap_m", r"^(gap|headway|lead[ _]?(gap|dist))"),
    ("odometry", "speed_mps", r"^(vehicle[ _]?|wheel[ _]?|ego[ _]?)?(speed|velocity|vel)(?![a-z])"),
    ("odometry", "yaw_rate_rps", r"^(yaw[ _]?rate|gyro[ _]?z)"),
    ("spat", "signal_group", r"^(signal[ _]?group|sg)(?![a-z])"),
    ("spat", "phase", r"^(phase|signal[ _]?state|event[ _]?state)(?![a-z])"),
    ("control", "mode", r"^(control[ _]?mode|drive[ _]?mode|mode)(?![a-z])"),
)
#: A channel is proposed only when its required columns are recognised.
_NEEDS: dict[str, tuple[str, ...]] = {
    "gnss": ("lat_deg", "lon_deg"),
    "odometry": ("speed_mps",),
    "lead": ("gap_m", "lead_speed_mps"),
    "spat": ("signal_group", "phase"),
    "control": ("mode",),
}
_UNIT_HINTS: tuple[tuple[str, str], ...] = (
    ("km/h", "km/h"),
    ("kph", "km/h"),
    ("kmh", "km/h"),
    ("mph", "mph"),
    ("deg/s", "deg/s"),
    ("knots", "kn"),
)
_TIME_HINTS: tuple[tuple[str, str], ...] = (
    (r"(\(ms\)|_ms\b|msec|millis)", "epoch_ms"),
    (r"(\(us\)|_us\b|usec|micros)", "epoch_us"),
    (r"(\(ns\)|_ns\b|nsec|nanos)", "epoch_ns"),
    (r"(\(s\)|_s\b|sec)", "epoch_s"),
)


def guess_csv(file: str, header: list[str]) -> dict[str, dict[str, object]]:
    """Template proposals for the channels a CSV file's header names (see _GUESSES)."""
    import re

    low = [h.strip().lower() for h in header]
    time_col = next(
        (
            h
            for h, lo in zip(header, low, strict=True)
            if re.match(
                r"^(t_ns|t_s|t|time|timestamp|stamp|utc|gps[ _]?time|date[ _]?time)(?![a-z])", lo
            )
        ),
        None,
    )
    found: dict[str, dict[str, str]] = {}
    used: set[int] = set()
    for channel, column, pat in _GUESSES:
        if column in found.get(channel, {}):
            continue
        for i, lo in enumerate(low):
            if i in used or header[i] == time_col or not re.match(pat, lo):
                continue
            found.setdefault(channel, {})[column] = header[i]
            used.add(i)
            break
    out: dict[str, dict[str, object]] = {}
    for channel, fields in found.items():
        if not all(c in fields for c in _NEEDS.get(channel, ())):
            continue
        units = {
            col: unit
            for col, src in fields.items()
            for hint, unit in _UNIT_HINTS
            if hint in src.lower()
        }
        prop: dict[str, object] = {"file": file, "fields": dict(fields)}
        if units:
            prop["units"] = units
        if time_col is not None:
            prop["time_column"] = time_col
            fmt = next((f for pat, f in _TIME_HINTS if re.search(pat, time_col.lower())), None)
            if fmt is not None:
                prop["time_format"] = fmt
        out[channel] = prop
    return out
