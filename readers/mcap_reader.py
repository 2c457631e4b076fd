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

from erl_audit.model import DriveLog, LogMeta, QualityIssue, Route
from readers import _mcap_hash, _mcap_io, _native, routes

__all__ = ["read_mcap_log"]

from readers._mcap_format import ChunkLimit
from readers.frame import finish_channels, resolve_route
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
    found: list[QualityIssue] = []
    if rt is not None:
        source = f"--route {rt.source}" if isinstance(rt, routes.GeoRoute) else "--route"
    elif fields.get("route") is None:
        rt, source = attached_route(content, p, found)
    else:
        source = ""  # the log's own erl_audit metadata record
    if rt is not None:
        rt, route_notes = resolve_route(rt, content.columns, source)
        extra.update(route_notes)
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
    if isinstance(rt, routes.GeoRoute) and rt.source and source.startswith("--route"):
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
        cols, meta, (*content.quality, *found, *quality), where, "salvage" in extra
    )
    return log


#: Metadata keys that name a route file (any key holding "route").
_ROUTE_KEY = "route"


def attached_route(
    content: _mcap_io.McapContent, path: Path, issues: list[QualityIssue]
) -> tuple[Route | None, str]:
    """A route the MCAP carries (DESIGN §7): a GeoJSON attachment, a metadata record value
    holding GeoJSON, or a metadata value naming a route file beside the log. A named route
    that is not found (or not a route) is a data_quality issue in ``issues``, never a silent
    audit without it. Returns (route, where it came from)."""
    for name, data in content.attachments.items():
        if routes.looks_like_geojson(data):
            where = f"MCAP attachment {name!r}"
            return routes.parse_route(data, where, f"{path}#{name}"), where
    named: list[tuple[str, str]] = []
    for rec, values in content.metadata.items():
        if rec == _native.METADATA_NAME:
            continue
        for key, value in values.items():
            where = f"MCAP metadata {rec!r} key {key!r}"
            if routes.looks_like_geojson(value):
                return routes.parse_route(value, where, f"{path}#{rec}.{key}"), where
            if _ROUTE_KEY in key.lower() or _ROUTE_KEY in rec.lower():
                named.append((where, value.strip()))
    for where, value in named:
        if not value.lower().endswith((".geojson", ".json")):
            continue
        file = Path(value) if Path(value).is_absolute() else path.parent / value
        if file.is_file():
            return routes.load_route(file), f"{where}: {value}"
        issues.append(
            QualityIssue(
                "*",
                "route_missing",
                1,
                f"{where} names the route {value!r}, which is not beside the log ({file}); the "
                "audit runs without a route (give it with --route)",
                severity="major",
            )
        )
    return None, ""


def _has_line(route: object) -> bool:
    return isinstance(route, Route) and len(route.centerline_xy_m) >= 2
