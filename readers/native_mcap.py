"""erl-audit's native MCAP format: one JSON channel per DriveLog channel.

Each channel has schema encoding ``jsonschema``, schema name ``erl_audit.<Channel>`` (a real
JSON Schema), message encoding ``json`` and a default topic (:data:`DEFAULT_TOPICS`). A
message is one row: a JSON object of the row's columns, its MCAP log time the row's
``t_ns``. SPaT is one message per broadcast, ``{"movements": [{"signal_group": 1, "phase":
"red", "min_end_ns": ..., "max_end_ns": ..., "likely_end_ns": ...}, ...]}``; the reader
explodes it into one spat row per movement. Unknown numbers are ``null`` (NaN, NO_TIME).
Chunks are zstd-compressed with CRCs on (chunks and data section); a metadata record named
``erl_audit`` carries the log id, vehicle, scenario, variant, route and plan.

:func:`read_mcap` is the MCAP reader for every kind of MCAP log: it streams the file once
through :mod:`readers._mcap_io`, whose decoder factories (this module registers the native
JSON one; ROS 2, foxglove and ODE readers add theirs) are asked once per channel. Writing is
deterministic: the same DriveLog gives the same bytes.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from functools import partial
from itertools import chain, pairwise
from pathlib import Path
from typing import Any

import numpy as np
import orjson

from erl_audit.model import CHANNELS, ChannelSpec, DriveLog, LogMeta, Route
from readers import _mcap_hash, _mcap_io, _native, plugin
from readers._native import (
    DEFAULT_TOPICS,
    FORMAT_VERSION,
    METADATA_NAME,
    SCHEMA_CHANNELS,
    column_to_list,
    json_schema_bytes,
    list_to_column,
    loads_batch,
    meta_fields,
    metadata_record,
    record_to_strings,
    schema_name,
    strings_to_record,
    without_gc,
)
from readers.plugin import I64, ChannelDecoder, Columns, DecoderFactory, McapChannel

__all__ = ["DEFAULT_TOPICS", "native_factory", "read_mcap", "schema_name", "write_mcap"]

LIBRARY = f"erl-audit native v{FORMAT_VERSION}"
MESSAGE_ENCODING = "json"
SCHEMA_ENCODING = "jsonschema"


# ---------------------------------------------------------------------- writing


def _row_payloads(spec: ChannelSpec, table: Mapping[str, Any], names: list[str]) -> list[bytes]:
    lists = [column_to_list(_kind(spec, n), table[n]) for n in names]
    dumps = orjson.dumps
    if not names:
        return [b"{}"] * len(table["t_ns"])
    return [dumps(dict(zip(names, row, strict=True))) for row in zip(*lists, strict=True)]


def _kind(spec: ChannelSpec, name: str) -> str:
    col = spec.column(name)
    return "float" if col is None else col.kind


def _spat_payloads(
    spec: ChannelSpec, table: Mapping[str, Any], names: list[str]
) -> tuple[list[bytes], I64]:
    t = np.asarray(table["t_ns"], dtype=np.int64)
    lists = [column_to_list(_kind(spec, n), table[n]) for n in names]
    movements = [dict(zip(names, row, strict=True)) for row in zip(*lists, strict=True)]
    starts = np.flatnonzero(np.r_[True, t[1:] != t[:-1]])
    bounds = np.r_[starts, len(t)].tolist()
    dumps = orjson.dumps
    payloads = [dumps({"movements": movements[a:b]}) for a, b in pairwise(bounds)]
    return payloads, t[starts]


def write_mcap(
    log: DriveLog,
    path: str | os.PathLike[str],
    *,
    topics: Mapping[str, str] | None = None,
    chunk_size: int = 1 << 20,
) -> Path:
    """Write ``log`` as a native MCAP file at ``path`` (replaced atomically); returns the path.

    ``topics`` overrides the default topic of a channel; ``chunk_size`` is the uncompressed
    chunk size in bytes (small chunks lose less on damage, compress a little worse).
    """
    from mcap.writer import CompressionType, Writer

    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    topic_of = {**DEFAULT_TOPICS, **(topics or {})}
    names = [c for c in CHANNELS if c in log.channels]
    payloads: list[list[bytes]] = []
    times: list[I64] = []
    for name in names:
        spec = CHANNELS[name]
        table = log[name]
        cols = [c.name for c in spec.columns if c.name in table]
        if name == "spat":
            p, t = _spat_payloads(spec, {k: v for k, v in table.items()}, cols)
        else:
            p = _row_payloads(spec, {k: v for k, v in table.items()}, cols)
            t = np.asarray(table.t_ns, dtype=np.int64)
        payloads.append(p)
        times.append(t)
    all_t = np.concatenate(times) if times else np.zeros(0, np.int64)
    which = np.repeat(np.arange(len(names)), [len(t) for t in times])
    row = np.concatenate([np.arange(len(t)) for t in times]) if times else np.zeros(0, np.int64)
    order = np.lexsort((which, all_t))  # log-time order; channel order breaks ties
    meta = record_to_strings(metadata_record(log.meta))
    tmp = out.with_name(out.name + ".tmp")
    try:
        with tmp.open("wb") as fh:
            writer = Writer(
                fh,
                chunk_size=chunk_size,
                compression=CompressionType.ZSTD,
                enable_crcs=True,
                enable_data_crcs=True,
            )
            writer.start(profile="", library=LIBRARY)
            writer.add_metadata(METADATA_NAME, meta)
            ids = []
            for name in names:
                sid = writer.register_schema(
                    name=schema_name(name), encoding=SCHEMA_ENCODING, data=json_schema_bytes(name)
                )
                ids.append(
                    writer.register_channel(
                        topic=topic_of[name],
                        message_encoding=MESSAGE_ENCODING,
                        schema_id=sid,
                        metadata={"erl_audit.channel": name},
                    )
                )
            add = writer.add_message
            for w, r, t in zip(
                which[order].tolist(), row[order].tolist(), all_t[order].tolist(), strict=True
            ):
                add(channel_id=ids[w], log_time=t, data=payloads[w][r], publish_time=t, sequence=r)
            writer.finish()  # type: ignore[no-untyped-call]
        os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)
    return out


# ---------------------------------------------------------------------- decoding


def _columns(spec: ChannelSpec, rows: list[Any], out: Columns) -> Columns:
    if not rows:
        return out
    keys: set[str] = set()
    keys.update(*rows)
    for col in spec.columns:
        if col.name not in keys:
            continue
        name = col.name
        try:
            values = [r[name] for r in rows]
        except KeyError:
            values = [r.get(name) for r in rows]
        out[col.name] = list_to_column(col.kind, values)
    return out


@without_gc
def _decode_rows(spec: ChannelSpec, payloads: list[bytes], t_ns: I64) -> Columns:
    rows = loads_batch(payloads)
    if rows and type(rows[0]) is not dict:
        raise TypeError("a native message is not a JSON object")
    return _columns(spec, rows, {"t_ns": t_ns})


@without_gc
def _decode_spat(spec: ChannelSpec, payloads: list[bytes], t_ns: I64) -> Columns:
    rows = loads_batch(payloads)
    movements = [r["movements"] for r in rows]
    counts = np.fromiter(map(len, movements), dtype=np.int64, count=len(movements))
    flat = list(chain.from_iterable(movements))
    if flat and type(flat[0]) is not dict:
        raise TypeError("a SPaT movement is not a JSON object")
    return _columns(spec, flat, {"t_ns": np.repeat(t_ns, counts)})


_DECODERS: dict[str, ChannelDecoder] = {
    name: ChannelDecoder(
        name,
        partial(_decode_spat if name == "spat" else _decode_rows, CHANNELS[name]),
        "erl_audit json",
    )
    for name in CHANNELS
}


def native_factory(channel: McapChannel) -> ChannelDecoder | None:
    """The decoder of a native ``erl_audit.*`` JSON channel, else None."""
    schema = channel.schema
    if schema is None or schema.encoding != SCHEMA_ENCODING:
        return None
    if channel.message_encoding != MESSAGE_ENCODING:
        return None
    name = SCHEMA_CHANNELS.get(schema.name)
    return None if name is None else _DECODERS[name]


plugin.register_decoder_factory(native_factory)


def read_mcap(
    path: str | os.PathLike[str],
    *,
    factories: list[DecoderFactory] | None = None,
    route: Route | None = None,
    mapping: object | None = None,
) -> DriveLog:
    """Read an MCAP log (native or any format a registered factory decodes), salvaging damage.

    A damaged file is read as far as it can be; what was lost is in ``DriveLog.quality``
    (kind ``corruption``) and ``meta.extra["salvage"]``. Raises InputError when nothing in
    the file can be used. ``route`` replaces the recorded route; ``mapping`` is accepted for
    the registry's sake and not needed (native channels are found by their schemas).
    """
    p = Path(path)
    content = _mcap_io.read_mcap_content(p, factories)
    where = f"MCAP file {str(p)!r}"
    fields: dict[str, Any] = {}
    raw = content.metadata.get(METADATA_NAME)
    if raw is not None:
        fields = meta_fields(strings_to_record(raw, where), where)
    extra = dict(fields.pop("extra", {}))
    if route is not None:
        fields["route"] = _native.checked_route(route)
    if content.undecoded:
        extra["undecoded_topics"] = content.undecoded
    if content.fingerprint:
        extra["input_fingerprint"] = content.fingerprint
        extra["input_hash"] = _mcap_hash.FINGERPRINT_NOTE
    if content.quality and any(q.kind == "corruption" for q in content.quality):
        extra["salvage"] = content.salvage
    meta = LogMeta(
        log_id=fields.pop("log_id", "") or p.stem,
        source_path=str(p),
        source_sha256=content.sha256,
        channel_map=content.channel_map,
        extra=extra,
        **fields,
    )
    log: DriveLog = _native.build_log(
        content.columns, meta, tuple(content.quality), where, "salvage" in extra
    )
    return log
