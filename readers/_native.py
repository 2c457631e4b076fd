"""Package-internal pieces shared by the native MCAP and CSV formats.

- schema names (``erl_audit.<Channel>``) and one JSON Schema per channel;
- the metadata record (log id, vehicle, scenario, variant, route, plan), the same content
  in an MCAP metadata record named ``erl_audit`` and in a CSV folder's ``metadata.json``;
- turning columns into JSON-ready Python lists (unknown times -> null) and back.
"""

from __future__ import annotations

import gc
import hashlib
import math
import os
import stat
from collections.abc import Callable, Iterable, Iterator, Mapping
from contextlib import contextmanager
from functools import wraps
from pathlib import Path
from typing import Any, ParamSpec, TypedDict, TypeVar

import numpy as np
import numpy.typing as npt
import orjson

from erl_audit.errors import InputError
from erl_audit.model import (
    CHANNELS,
    MAX_MAGNITUDE,
    MAX_PLAUSIBLE_NS,
    NO_TIME,
    ChannelSpec,
    LogMeta,
    Plan,
    Route,
    StopBar,
)

FORMAT = "erl_audit.native"
FORMAT_VERSION = 1
SCHEMA_PREFIX = "erl_audit."
METADATA_NAME = "erl_audit"

DEFAULT_TOPICS: dict[str, str] = {
    "odometry": "/odom",
    "belief": "/belief",
    "gnss": "/gnss",
    "lidar": "/lidar/pose",
    "spat": "/v2x/spat",
    "perception": "/perception",
    "lead": "/lead",
    "priority": "/v2x/priority",
    "control": "/control",
    "truth": "/truth",
}

#: Units and meaning of every column, for the JSON Schemas (and people reading them).
_DESCRIPTIONS: dict[str, str] = {
    "speed_mps": "speed over ground, m/s",
    "accel_mps2": "longitudinal acceleration, m/s²",
    "yaw_rate_rps": "yaw rate, rad/s",
    "x_m": "east, m, local ENU frame",
    "y_m": "north, m, local ENU frame",
    "yaw_rad": "heading, rad",
    "s_m": "along-track position, m",
    "lat_deg": "WGS84 latitude, degrees",
    "lon_deg": "WGS84 longitude, degrees",
    "valid": "the sample is usable",
    "h_acc_m": "horizontal accuracy (1 sigma), m",
    "score": "localizer match score",
    "signal_group": "signal group id",
    "phase": "signal phase",
    "min_end_ns": "earliest end of the phase, ns (null: unknown)",
    "max_end_ns": "latest end of the phase, ns (null: unknown)",
    "likely_end_ns": "likeliest end of the phase, ns (null: unknown)",
    "gap_m": "bumper-to-bumper gap to the lead vehicle, m",
    "lead_speed_mps": "lead vehicle speed, m/s",
    "lead_accel_mps2": "lead vehicle acceleration, m/s²",
    "active": "a priority / preemption request is active",
    "mode": "what the vehicle actually did",
    "accel_cmd_mps2": "commanded acceleration, m/s²",
}
_ENUMS: dict[str, list[str]] = {
    "phase": ["red", "yellow", "green", "dark", "unknown"],
    "mode": ["eco", "fallback", "manual"],
}


def schema_name(channel: str) -> str:
    """``odometry`` -> ``erl_audit.Odometry``."""
    return SCHEMA_PREFIX + channel.capitalize()


SCHEMA_CHANNELS: dict[str, str] = {schema_name(c): c for c in CHANNELS}


def _property(name: str, kind: str) -> dict[str, object]:
    json_type: object = {
        "float": ["number", "null"],
        "time": ["integer", "null"],
        "int": "integer",
        "bool": "boolean",
        "str": "string",
    }[kind]
    prop: dict[str, object] = {"type": json_type, "description": _DESCRIPTIONS.get(name, name)}
    if name in _ENUMS:
        prop["enum"] = _ENUMS[name]
    return prop


def _object_schema(spec: ChannelSpec) -> dict[str, object]:
    obj: dict[str, object] = {
        "type": "object",
        "properties": {c.name: _property(c.name, c.kind) for c in spec.columns},
        "required": [c.name for c in spec.columns if c.required],
    }
    if spec.position:
        obj["anyOf"] = [{"required": ["s_m"]}, {"required": ["x_m", "y_m"]}]
    return obj


def json_schema(channel: str) -> dict[str, object]:
    """The JSON Schema of one native channel's messages (log time = the row's t_ns)."""
    spec = CHANNELS[channel]
    head: dict[str, object] = {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": schema_name(channel),
        "description": (
            f"erl-audit native {channel} sample; the MCAP log time is its t_ns "
            "(int64 ns). Null numbers are unknown."
        ),
    }
    if channel == "spat":
        movement = _object_schema(spec)
        return {
            **head,
            "type": "object",
            "properties": {
                "movements": {
                    "type": "array",
                    "description": "one entry per signal group in this broadcast",
                    "items": movement,
                }
            },
            "required": ["movements"],
        }
    return {**head, **_object_schema(spec)}


def json_schema_bytes(channel: str) -> bytes:
    return orjson.dumps(json_schema(channel), option=orjson.OPT_SORT_KEYS)


# ---------------------------------------------------------------------- columns <-> JSON


def column_to_list(kind: str, values: npt.NDArray[Any]) -> list[Any]:
    """A column as JSON-ready Python values: NaN and NO_TIME become None (null)."""
    if kind == "time":
        arr = np.asarray(values, dtype=np.int64)
        unknown = arr == NO_TIME
        if unknown.any():
            obj = arr.astype(object)
            obj[unknown] = None
            return list(obj.tolist())
        return list(arr.tolist())
    if kind == "float":
        arr_f = np.asarray(values, dtype=np.float64)
        bad = ~np.isfinite(arr_f)
        if bad.any():
            obj = arr_f.astype(object)
            obj[bad] = None
            return list(obj.tolist())
        return list(arr_f.tolist())
    if kind == "int":
        return list(np.asarray(values, dtype=np.int64).tolist())
    if kind == "bool":
        return list(np.asarray(values, dtype=bool).tolist())
    return [str(v) for v in np.asarray(values).tolist()]


def list_to_column(kind: str, values: list[Any]) -> npt.NDArray[Any]:
    """JSON values back into a typed column (None -> NaN / NO_TIME); raises on bad types
    (TypeError for a value that is an array or object: a column holds one value a row)."""
    arr = _list_to_column(kind, values)
    if arr.ndim != 1 or len(arr) != len(values):
        raise TypeError("a column holds a value that is an array or an object")
    return arr


def _list_to_column(kind: str, values: list[Any]) -> npt.NDArray[Any]:
    if kind == "float":
        return np.array(values, dtype=np.float64)
    if kind == "time":
        try:
            return np.array(values, dtype=np.int64)
        except TypeError:
            return np.array([NO_TIME if v is None else v for v in values], dtype=np.int64)
    if kind == "int":
        return np.array(values, dtype=np.int64)
    if kind == "bool":
        arr = np.array(values)
        if arr.dtype == np.bool_:
            return arr
        if any(not isinstance(v, bool | int | None) for v in values):
            raise TypeError("a boolean column holds a value that is not a boolean")
        return np.array([bool(v) for v in values], dtype=bool)
    arr = np.array(values)
    if arr.dtype.kind != "U":
        if any(not isinstance(v, str) for v in values):
            raise TypeError("a text column holds a value that is not text")
        arr = np.array(values, dtype=np.str_)
    return arr


# ---------------------------------------------------------------------- metadata


class StopBarRecord(TypedDict):
    s_m: float
    signal_group: int | None
    intersection_id: int | None
    name: str


class RouteRecord(TypedDict, total=False):
    stop_bars: list[StopBarRecord]
    centerline_xy_m: list[list[float]]


class PlanRecord(TypedDict):
    green_start_ns: int | None
    green_end_ns: int | None
    planned_arrival_ns: int | None


class MetadataRecord(TypedDict, total=False):
    """The native metadata (``metadata.json``; the MCAP record holds the same keys)."""

    format: str
    format_version: int
    log_id: str
    vehicle_id: str
    scenario: str
    variant: str
    route: RouteRecord
    plan: PlanRecord
    geo_origin: list[float]
    extra: dict[str, Any]


_TEXT_KEYS = ("format", "log_id", "vehicle_id", "scenario", "variant")


def metadata_record(meta: LogMeta) -> MetadataRecord:
    rec: MetadataRecord = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "log_id": meta.log_id,
        "vehicle_id": meta.vehicle_id,
        "scenario": meta.scenario,
        "variant": meta.variant,
    }
    if meta.route is not None:
        route: RouteRecord = {
            "stop_bars": [
                {
                    "s_m": float(b.s_m),
                    "signal_group": None if b.signal_group is None else int(b.signal_group),
                    "intersection_id": None
                    if b.intersection_id is None
                    else int(b.intersection_id),
                    "name": b.name,
                }
                for b in meta.route.stop_bars
            ]
        }
        if meta.route.centerline_xy_m:
            route["centerline_xy_m"] = [[float(x), float(y)] for x, y in meta.route.centerline_xy_m]
        rec["route"] = route
    if meta.plan is not None:
        rec["plan"] = {
            "green_start_ns": meta.plan.green_start_ns,
            "green_end_ns": meta.plan.green_end_ns,
            "planned_arrival_ns": meta.plan.planned_arrival_ns,
        }
    if meta.geo_origin is not None:
        rec["geo_origin"] = [float(v) for v in meta.geo_origin]
    if meta.extra:
        try:
            orjson.dumps(dict(meta.extra))
        except TypeError:
            raise InputError(
                f"Log {meta.log_id!r} has metadata extras that are not plain JSON values "
                "(numbers, text, lists, mappings); the native formats cannot store them."
            ) from None
        rec["extra"] = dict(meta.extra)
    return rec


def record_to_strings(rec: MetadataRecord) -> dict[str, str]:
    """The MCAP form: text keys as they are, the others as JSON text."""
    out: dict[str, str] = {}
    for key, value in rec.items():
        if key in _TEXT_KEYS and isinstance(value, str):
            out[key] = value
        else:
            out[key] = orjson.dumps(value, option=orjson.OPT_SORT_KEYS).decode()
    return out


def strings_to_record(raw: Mapping[str, str], where: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in raw.items():
        if key in _TEXT_KEYS:
            out[key] = value
            continue
        try:
            out[key] = orjson.loads(value)
        except orjson.JSONDecodeError:
            raise InputError(f"{where}: metadata key {key!r} is not valid JSON.") from None
    return out


#: The largest metadata file read (a log's metadata is a few kilobytes).
MAX_METADATA_BYTES = 16 << 20
#: How deep metadata may nest (objects in lists in objects ...); deeper is refused.
MAX_METADATA_DEPTH = 32


def _what(value: object) -> str:
    """A value's JSON kind, for an error that must not echo the file's content."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, int | float):
        return "a number"
    if isinstance(value, str):
        return "text"
    return "an array" if isinstance(value, list | tuple) else "an object"


def check_depth(value: object, where: str, limit: int = MAX_METADATA_DEPTH) -> None:
    """Refuse (one sentence) metadata nested deeper than ``limit``; walked without
    recursion, so no depth can overflow the stack here."""
    stack: list[tuple[object, int]] = [(value, 0)]
    while stack:
        v, depth = stack.pop()
        if isinstance(v, Mapping):
            kids: Iterable[object] = v.values()
        elif isinstance(v, list | tuple):
            kids = v
        else:
            continue
        if depth >= limit:
            raise InputError(f"{where}: the metadata nests deeper than {limit} levels.")
        stack.extend((k, depth + 1) for k in kids)


def hash_files(files: Iterable[Path], root: Path) -> str:
    """sha256 over ``relpath\0size\0bytes`` of each file, in relative-path order, read in
    1 MiB blocks (a large file is never held whole): a folder log's input hash."""
    digest = hashlib.sha256()
    named = sorted({f.relative_to(root).as_posix(): f for f in files}.items())
    for name, f in named:
        with f.open("rb") as fh:
            size = os.fstat(fh.fileno()).st_size
            digest.update(f"{name}\0{size}\0".encode())
            while block := fh.read(1 << 20):
                digest.update(block)
    return digest.hexdigest()


def is_regular(path: Path) -> bool:
    """A regular file (after symlinks): never a FIFO, socket or device, which could block
    or never end when read."""
    try:
        return stat.S_ISREG(path.stat().st_mode)
    except OSError:
        return False


def _opt_int(value: object, what: str, where: str) -> int | None:
    """An integer (an id, or a time in ns) within ±MAX_PLAUSIBLE_NS, or None."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int):
        raise InputError(f"{where}: {what} must be an integer or null, not {_what(value)}.")
    if abs(value) > MAX_PLAUSIBLE_NS:
        raise InputError(f"{where}: {what} is out of range (beyond ±2^62).")
    return value


def _num(value: object, what: str, where: str) -> float:
    """A finite number within ±MAX_MAGNITUDE (metres, degrees)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(f"{where}: {what} must be a number, not {_what(value)}.")
    if not abs(value) <= MAX_MAGNITUDE:
        raise InputError(f"{where}: {what} must be a finite number within ±{MAX_MAGNITUDE:g}.")
    return float(value)


def meta_fields(rec: Mapping[str, Any], where: str) -> dict[str, Any]:
    """LogMeta keyword arguments from a metadata record (validated, one-sentence errors)."""
    if not isinstance(rec, Mapping):
        raise InputError(f"{where}: the metadata must be a JSON object.")
    check_depth(rec, where)
    version = rec.get("format_version", FORMAT_VERSION)
    if isinstance(version, int) and version > FORMAT_VERSION:
        raise InputError(
            f"{where}: native format version {version} is newer than this erl-audit "
            f"reads ({FORMAT_VERSION}); upgrade erl-audit."
        )
    out: dict[str, Any] = {}
    for key in ("log_id", "vehicle_id", "scenario", "variant"):
        if key in rec:
            if not isinstance(rec[key], str):
                raise InputError(f"{where}: metadata {key!r} must be text, not {_what(rec[key])}.")
            out[key] = rec[key]
    route = rec.get("route")
    if route is not None:
        if not isinstance(route, Mapping):
            raise InputError(f"{where}: metadata 'route' must be an object.")
        bars = []
        raw_bars = route.get("stop_bars", [])
        if not isinstance(raw_bars, list):
            raise InputError(f"{where}: route stop_bars must be a list, not {_what(raw_bars)}.")
        for i, bar in enumerate(raw_bars):
            if not isinstance(bar, Mapping):
                raise InputError(f"{where}: route stop bar {i} must be an object.")
            name = bar.get("name", "")
            bars.append(
                StopBar(
                    s_m=_num(bar.get("s_m"), f"route stop bar {i} s_m", where),
                    signal_group=_opt_int(
                        bar.get("signal_group"), f"stop bar {i} signal_group", where
                    ),
                    intersection_id=_opt_int(
                        bar.get("intersection_id"), f"stop bar {i} intersection_id", where
                    ),
                    name=name if isinstance(name, str) else str(name),
                )
            )
        line = route.get("centerline_xy_m", [])
        try:
            centerline = tuple((float(p[0]), float(p[1])) for p in line)
        except (TypeError, ValueError, IndexError, KeyError, OverflowError):
            centerline = ((math.nan, math.nan),)
        if not all(abs(x) <= MAX_MAGNITUDE and abs(y) <= MAX_MAGNITUDE for x, y in centerline):
            raise InputError(
                f"{where}: route centerline_xy_m must be a list of [x, y] pairs of finite metres."
            )
        out["route"] = Route(stop_bars=tuple(bars), centerline_xy_m=centerline)
    plan = rec.get("plan")
    if plan is not None:
        if not isinstance(plan, Mapping):
            raise InputError(f"{where}: metadata 'plan' must be an object.")
        out["plan"] = Plan(
            **{
                k: _opt_int(plan.get(k), f"plan {k}", where)
                for k in ("green_start_ns", "green_end_ns", "planned_arrival_ns")
            }
        )
    origin = rec.get("geo_origin")
    if origin is not None:
        if not isinstance(origin, list) or len(origin) != 3:
            raise InputError(f"{where}: metadata geo_origin must be [lat_deg, lon_deg, alt_m].")
        out["geo_origin"] = tuple(_num(v, "geo_origin", where) for v in origin)
    extra = rec.get("extra")
    if extra is not None:
        if not isinstance(extra, Mapping):
            raise InputError(f"{where}: metadata 'extra' must be an object.")
        out["extra"] = dict(extra)
    return out


def checked_route(route: object) -> Route:
    """A route option must already be a Route (route files are read by the route reader)."""
    if not isinstance(route, Route):
        raise InputError(
            f"The route option must be a loaded Route, not {type(route).__name__} {route!r}; "
            "read the route file first."
        )
    return route


_P = ParamSpec("_P")
_R = TypeVar("_R")


@contextmanager
def gc_paused() -> Iterator[None]:
    """No garbage-collector pass while decoded messages are alive (they hold no cycles and
    are freed by reference counting when the batch is done); restores the previous state."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def without_gc(fn: Callable[_P, _R]) -> Callable[_P, _R]:
    """``fn`` run inside :func:`gc_paused` (for batch decoders of JSON messages)."""

    @wraps(fn)
    def run(*args: _P.args, **kwargs: _P.kwargs) -> _R:
        with gc_paused():
            return fn(*args, **kwargs)

    return run


def loads_batch(payloads: list[bytes]) -> list[Any]:
    """Every payload parsed as one JSON value, one orjson call each (as fast as one call
    over the joined batch, which took payloads that are not JSON alone but join into
    valid elements, e.g. ``{"a":"`` and ``"}``).

    Raises ValueError (orjson's error is one) when a payload is not exactly one value."""
    return list(map(orjson.loads, payloads))


def get_path(obj: Any, *path: str) -> Any:
    """``obj[p0][p1]…`` through nested mappings, or None where the path breaks."""
    for p in path:
        if type(obj) is not dict and not isinstance(obj, Mapping):  # a dict: no ABC check
            return None
        obj = obj.get(p)
    return obj


def build_log(
    columns: Mapping[str, Any],
    meta: LogMeta,
    quality: tuple[Any, ...],
    where: str,
    salvaged: bool,
) -> Any:
    """The DriveLog of a read file; a damaged file whose salvage is unusable says so."""
    from erl_audit.model import DriveLog

    try:
        return DriveLog(columns, meta, quality=quality)
    except InputError as err:
        if salvaged:
            raise InputError(
                f"{where} is damaged and what could be recovered is not usable: {err}"
            ) from None
        raise


def iso8601_to_ns(values: npt.ArrayLike, where: str, column: str = "time") -> npt.NDArray[np.int64]:
    """ISO 8601 text cells -> int64 ns since the Unix epoch (the one parser of every CSV
    reader). Text that is not ISO 8601, an empty cell, or a time int64 nanoseconds cannot
    hold (before 1677 or after 2262) is one sentence, never a traceback."""
    import pandas as pd

    text = np.char.strip(np.asarray(values, dtype=np.str_))
    try:
        stamps = pd.to_datetime(pd.Series(text, dtype="string"), format="ISO8601", utc=True)
    except (ValueError, TypeError, OverflowError):
        raise InputError(f"{where}: column {column!r} is not ISO 8601 text.") from None
    if stamps.isna().any():
        raise InputError(f"{where}: column {column!r} has empty or unreadable values.")
    try:
        ns = stamps.astype("datetime64[ns, UTC]").to_numpy(dtype="datetime64[ns]")
    except (ValueError, OverflowError):  # OutOfBoundsDatetime
        raise InputError(
            f"{where}: a time in column {column!r} lies outside 1677-2262, which int64 "
            "nanoseconds cannot hold."
        ) from None
    return ns.view(np.int64)
