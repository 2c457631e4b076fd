"""The MCAP reader of :func:`readers.open_log`: one pass through :mod:`readers._mcap_io` with
every registered decoder factory (native JSON, ROS 2 CDR, foxglove, ODE SPaT) behind the
mapping, then :func:`readers.frame.finish_channels` into the local frame, then the
DriveLog with its metadata, channel map, decoders and salvage report."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from erl_audit.model import DriveLog, LogMeta, Route
from readers import _mcap_hash, _mcap_io, _native, routes

__all__ = ["read_mcap_log"]

from readers._mcap_format import ChunkLimit
from readers.frame import finish_channels
from readers.mapping import LogMapping, checked_mapping, mapping_factories

F64 = npt.NDArray[np.float64]


def read_mcap_log(
    path: str | os.PathLike[str],
    *,
    route: Route | str | os.PathLike[str] | None = None,
    mapping: LogMapping | str | os.PathLike[str] | None = None,
    chunk_limit: ChunkLimit = _mcap_io.CHUNK_LIMIT,
) -> DriveLog:
    """Read any MCAP log erl-audit decodes (native, ROS 2, foxglove, ODE SPaT), salvaging damage.

    ``route`` (a Route, or a route file) replaces a recorded route and, with a centerline,
    makes the log 1-D along it; ``mapping`` (a LogMapping or a TOML file) overrides how
    topics become channels; ``chunk_limit`` caps what a chunk may declare (relative to the
    file's size; a chunk over it is damaged). Raises InputError (one sentence) when nothing
    usable is in it.
    """
    import readers

    readers._load_plugins()
    p = Path(path)
    lmap = checked_mapping(mapping)
    rt: Route | None = None
    if route is not None:
        rt = route if isinstance(route, Route) else routes.load_route(route)
    content = _mcap_io.read_mcap_content(
        p, mapping_factories(lmap), aux=True, chunk_limit=chunk_limit
    )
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
        extra["input_hash"] = _mcap_hash.FINGERPRINT_NOTE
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
