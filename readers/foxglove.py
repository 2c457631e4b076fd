"""foxglove schemas in MCAP, protobuf or JSON: ``foxglove.LocationFix`` and ``foxglove.PoseInFrame``.

- ``LocationFix`` -> gnss (or truth, for a topic named like a reference): lat_deg,
  lon_deg, alt_m, valid (finite coordinates: the schema has no fix status), h_acc_m =
  sqrt of the mean of the east and north variances (NaN when the covariance type is
  UNKNOWN), stamp_ns from ``timestamp``.
- ``PoseInFrame`` -> lidar (or truth): x_m, y_m, yaw_rad, valid; stamp_ns.

Protobuf messages are parsed with the message classes built from the file's own
FileDescriptorSet (``mcap_protobuf``'s decoder; the upb backend), one call per message;
the columns are then built with numpy. JSON messages are parsed in one ``orjson`` call
per batch.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from readers import plugin
from readers._native import get_path, loads_batch, without_gc
from readers.plugin import I64, ChannelDecoder, Columns, McapChannel
from readers.ros2 import is_truth_topic

__all__ = ["foxglove_factory", "location_fix_columns", "pose_columns"]

LOCATION_FIX = "foxglove.LocationFix"
POSE_IN_FRAME = "foxglove.PoseInFrame"


def _f(v: Any) -> float:
    return float(v) if isinstance(v, int | float) and not isinstance(v, bool) else float("nan")


def _stamp(ts: Any) -> int:
    if isinstance(ts, Mapping):
        sec = ts.get("sec", 0)
        nsec = ts.get("nsec", ts.get("nanosec", 0))
        if isinstance(sec, int) and isinstance(nsec, int) and not isinstance(sec, bool):
            return sec * 1_000_000_000 + nsec
    return 0


def location_fix_columns(
    t_ns: I64,
    stamp: list[int],
    lat: list[float],
    lon: list[float],
    alt: list[float],
    var_e: list[float],
    var_n: list[float],
    cov_type: list[int],
) -> Columns:
    la = np.array(lat, dtype=np.float64)
    lo = np.array(lon, dtype=np.float64)
    ve = np.array(var_e, dtype=np.float64)
    vn = np.array(var_n, dtype=np.float64)
    ct = np.array(cov_type, dtype=np.int64)
    h = np.sqrt(np.maximum(0.5 * (ve + vn), 0.0))
    return {
        "t_ns": t_ns,
        "stamp_ns": np.array(stamp, dtype=np.int64),
        "lat_deg": la,
        "lon_deg": lo,
        "alt_m": np.array(alt, dtype=np.float64),
        "valid": np.isfinite(la) & np.isfinite(lo) & (np.abs(la) <= 90) & (np.abs(lo) <= 180),
        "h_acc_m": np.where(ct == 0, np.nan, h),
    }


def pose_columns(
    t_ns: I64, stamp: list[int], x: list[float], y: list[float], quat: list[tuple[float, ...]]
) -> Columns:
    xa = np.array(x, dtype=np.float64)
    ya = np.array(y, dtype=np.float64)
    q = np.array(quat, dtype=np.float64).reshape(-1, 4)
    qx, qy, qz, qw = q.T
    yaw = np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    return {
        "t_ns": t_ns,
        "stamp_ns": np.array(stamp, dtype=np.int64),
        "x_m": xa,
        "y_m": ya,
        "yaw_rad": yaw,
        "valid": np.isfinite(xa) & np.isfinite(ya),
    }


# ---------------------------------------------------------------------- JSON


def _json_rows(payloads: list[bytes]) -> list[Mapping[str, Any]]:
    rows = loads_batch(payloads)
    if not all(isinstance(r, dict) for r in rows):
        raise TypeError("a foxglove JSON message is not an object")
    return rows


def _floats(values: list[Any]) -> list[float]:
    """``_f`` of every value; the values themselves when all are floats (JSON numbers with
    a fraction or exponent, the usual case: no call per value)."""
    if all(type(v) is float for v in values):
        return values
    return [_f(v) for v in values]


def _cov(rows: list[Mapping[str, Any]], i: int) -> list[float]:
    """Element ``i`` of each row's 3 x 3 position covariance (NaN without one)."""
    covs = [r.get("position_covariance") for r in rows]
    return _floats([c[i] if isinstance(c, list) and len(c) == 9 else None for c in covs])


def _cov_type(r: Mapping[str, Any]) -> int:
    v = r.get("position_covariance_type", 0)
    if isinstance(v, str):
        return {"UNKNOWN": 0, "APPROXIMATED": 1, "DIAGONAL_KNOWN": 2, "KNOWN": 3}.get(v, 0)
    return int(v) if isinstance(v, int) and not isinstance(v, bool) else 0


@without_gc
def decode_location_fix_json(payloads: list[bytes], t_ns: I64) -> Columns:
    rows = _json_rows(payloads)
    return location_fix_columns(
        t_ns,
        [_stamp(r.get("timestamp")) for r in rows],
        _floats([r.get("latitude") for r in rows]),
        _floats([r.get("longitude") for r in rows]),
        _floats([r.get("altitude") for r in rows]),
        _cov(rows, 0),
        _cov(rows, 4),
        [_cov_type(r) for r in rows],
    )


_get = get_path


@without_gc
def decode_pose_json(payloads: list[bytes], t_ns: I64) -> Columns:
    rows = _json_rows(payloads)
    pos = [_get(r, "pose", "position") for r in rows]
    ori = [_get(r, "pose", "orientation") for r in rows]
    return pose_columns(
        t_ns,
        [_stamp(r.get("timestamp")) for r in rows],
        [_f(_get(p, "x")) for p in pos],
        [_f(_get(p, "y")) for p in pos],
        [
            (
                _f(_get(o, "x")) if o is not None else 0.0,
                _f(_get(o, "y")) if o is not None else 0.0,
                _f(_get(o, "z")) if o is not None else 0.0,
                _f(_get(o, "w")) if o is not None else 1.0,
            )
            for o in ori
        ],
    )


# ---------------------------------------------------------------------- protobuf


def _pb_stamp(ts: Any) -> int:
    return int(ts.seconds) * 1_000_000_000 + int(ts.nanos)


def _location_fix_pb(parse: Callable[[bytes], Any], payloads: list[bytes], t_ns: I64) -> Columns:
    msgs = [parse(p) for p in payloads]
    covs = [m.position_covariance for m in msgs]
    return location_fix_columns(
        t_ns,
        [_pb_stamp(m.timestamp) for m in msgs],
        [m.latitude for m in msgs],
        [m.longitude for m in msgs],
        [m.altitude for m in msgs],
        [c[0] if len(c) == 9 else float("nan") for c in covs],
        [c[4] if len(c) == 9 else float("nan") for c in covs],
        [int(m.position_covariance_type) for m in msgs],
    )


def _pose_pb(parse: Callable[[bytes], Any], payloads: list[bytes], t_ns: I64) -> Columns:
    msgs = [parse(p) for p in payloads]
    poses = [m.pose for m in msgs]
    return pose_columns(
        t_ns,
        [_pb_stamp(m.timestamp) for m in msgs],
        [p.position.x for p in poses],
        [p.position.y for p in poses],
        [
            (p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w)
            if p.HasField("orientation")
            else (0.0, 0.0, 0.0, 1.0)
            for p in poses
        ],
    )


def _protobuf_parser(channel: McapChannel) -> Callable[[bytes], Any] | None:
    from mcap_protobuf.decoder import DecoderFactory

    try:
        return DecoderFactory().decoder_for("protobuf", channel.schema)  # type: ignore[arg-type]
    except Exception:
        return None


def _wrap_pb(
    parse: Callable[[bytes], Any],
    fn: Callable[[Callable[[bytes], Any], list[bytes], I64], Columns],
) -> Callable[[list[bytes], I64], Columns]:
    from google.protobuf.message import DecodeError  # type: ignore[import-untyped]

    def decode(payloads: list[bytes], t_ns: I64) -> Columns:
        try:
            return fn(parse, payloads, t_ns)
        except DecodeError as err:
            raise ValueError(f"a protobuf message does not parse ({err})") from None

    return decode


def foxglove_factory(channel: McapChannel) -> ChannelDecoder | None:
    """Decoders for foxglove LocationFix / PoseInFrame channels (protobuf or JSON)."""
    schema = channel.schema
    if schema is None or schema.name not in (LOCATION_FIX, POSE_IN_FRAME):
        return None
    fix = schema.name == LOCATION_FIX
    role = "truth" if is_truth_topic(channel.topic) else ("gnss" if fix else "lidar")
    if channel.message_encoding == "json":
        dec = decode_location_fix_json if fix else decode_pose_json
        return ChannelDecoder(role, dec, f"foxglove json {schema.name}")
    if channel.message_encoding == "protobuf" and schema.encoding == "protobuf":
        parse = _protobuf_parser(channel)
        if parse is None:
            return None
        return ChannelDecoder(
            role,
            _wrap_pb(parse, _location_fix_pb if fix else _pose_pb),
            f"foxglove protobuf {schema.name}",
        )
    return None


plugin.register_decoder_factory(foxglove_factory)
