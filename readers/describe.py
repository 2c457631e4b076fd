"""``erl-audit info LOG``: what a log holds and how erl-audit would read it.

For an MCAP file: every topic with its schema, encoding, message count, rate, time span
and gaps (intervals longer than ``max(0.5 s, 3 x`` the topic's median period), the
channel each topic would feed and by which decoder (or that it is not needed), damage
found (times only are kept: no payload of any topic is held). For a CSV folder or file:
the files with their rows and what each is (a channel, channels recognised from its
header, the metadata or mapping file). Then :func:`plan`, the planning step the audit
uses with the same mapping, route and configuration: the DriveLog (frame, rows per
channel, route and WGS84 origin) and the belief source, or the sentence the audit would
stop with. A folder of several logs lists each. ``template=FILE`` also writes a mapping
file to start from: every channel recognised (never over an existing file, unless
``force``).
"""

from __future__ import annotations

import csv
import datetime as _dt
import os
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from erl_audit.config import AuditConfig
from erl_audit.energy import acceleration_source
from erl_audit.errors import InputError
from erl_audit.model import CHANNELS, DriveLog, Route
from erl_audit.numbers import count_words
from erl_audit.plausibility import boot_clock
from erl_audit.timeline import belief_plan
from readers import _mcap_io, _native
from readers import mapping as mp
from readers.plugin import I64, ChannelDecoder, Columns, McapChannel

__all__ = ["LogPlan", "TopicInfo", "describe", "mcap_topics", "plan"]

NS = 1_000_000_000


@dataclass(frozen=True)
class TopicInfo:
    topic: str
    schema: str
    encoding: str
    count: int
    start_ns: int | None
    end_ns: int | None
    gaps: int
    longest_gap_s: float
    channel: str | None  # the channel it would feed, None: not needed
    decoder: str

    @property
    def rate_hz(self) -> float:
        if self.start_ns is None or self.end_ns is None or self.end_ns <= self.start_ns:
            return 0.0
        return (self.count - 1) / ((self.end_ns - self.start_ns) / NS)


def _times(payloads: list[bytes], t_ns: I64) -> Columns:
    return {"t_ns": t_ns}


def _gaps(t: I64) -> tuple[int, float]:
    if len(t) < 3:
        return 0, 0.0
    d = np.diff(np.sort(t)).astype(np.float64)
    limit = max(0.5 * NS, 3.0 * float(np.median(d)))
    big = d > limit
    return int(big.sum()), float(d.max()) / NS if big.any() else 0.0


def mcap_topics(
    path: Path, lmap: mp.LogMapping | None
) -> tuple[list[TopicInfo], _mcap_io.McapContent]:
    """Per-topic facts of an MCAP file and the inferred channel of each topic."""
    import readers

    readers._load_plugins()
    factories = mp.mapping_factories(lmap)
    roles: dict[int, tuple[str | None, str]] = {}
    chans: dict[int, McapChannel] = {}

    def factory(ch: McapChannel) -> ChannelDecoder | None:
        chans[ch.id] = ch
        try:
            dec = next((d for f in factories if (d := f(ch)) is not None), None)
        except InputError as err:
            roles[ch.id] = (None, f"error: {err}")
        else:
            roles[ch.id] = (None, "not needed") if dec is None else (dec.channel, dec.name)
        return ChannelDecoder(f"_t{ch.id}", _times, "times", payloads=False)

    content = _mcap_io.read_mcap_content(path, [factory], aux=True)
    infos = []
    for cid, ch in sorted(chans.items(), key=lambda kv: kv[1].topic):
        cols = content.columns.get(f"_t{cid}")
        t = np.asarray(cols["t_ns"], dtype=np.int64) if cols is not None else np.zeros(0, np.int64)
        n_gaps, longest = _gaps(t)
        role, dec = roles.get(cid, (None, "not needed"))
        infos.append(
            TopicInfo(
                topic=ch.topic,
                schema=ch.schema.name if ch.schema is not None else "(none)",
                encoding=ch.message_encoding,
                count=len(t),
                start_ns=int(t.min()) if len(t) else None,
                end_ns=int(t.max()) if len(t) else None,
                gaps=n_gaps,
                longest_gap_s=longest,
                channel=role,
                decoder=dec,
            )
        )
    return infos, content


def _iso(t: int | None) -> str:
    if t is None:
        return "-"
    if boot_clock(t):  # no wall time: never a 1970 date
        return f"boot clock +{t / NS:.3f} s"
    return _dt.datetime.fromtimestamp(t / NS, tz=_dt.UTC).isoformat(timespec="milliseconds")


@dataclass(frozen=True)
class LogPlan:
    """How ``erl-audit audit`` will read one log with the same flags (DESIGN §7): the one
    planning step ``info`` prints. ``error`` is the sentence the audit would stop with."""

    log_id: str = ""
    frame: str = ""
    channels: dict[str, str] = field(default_factory=dict)  # channel -> topic or file
    rows: dict[str, int] = field(default_factory=dict)
    belief_source: str = ""
    alignment: dict[str, float | int] = field(default_factory=dict)
    route_source: str = ""
    error: str = ""


def plan(
    path: str | os.PathLike[str],
    *,
    mapping: mp.LogMapping | None = None,
    route: Route | None = None,
    config: AuditConfig | None = None,
) -> tuple[LogPlan, DriveLog | None]:
    """Read the log as the audit does (same reader, mapping, route) and decide its belief
    as the audit does (:func:`erl_audit.timeline.belief_plan`)."""
    import readers

    try:
        log = readers.open_log(path, mapping=mapping, route=route)
    except InputError as err:
        return LogPlan(error=str(err)), None
    base = LogPlan(
        log_id=log.meta.log_id,
        frame=log.frame,
        channels={k: log.meta.channel_map.get(k, "") for k in log.channels},
        rows={k: len(v) for k, v in log.channels.items()},
        route_source=str(log.meta.extra.get("route_source", "")),
    )
    try:
        source, alignment = belief_plan(log, config or AuditConfig())
    except InputError as err:
        return replace(base, error=str(err)), log
    return replace(base, belief_source=source, alignment=dict(alignment)), log


_BELIEF_WORDS = {
    "recorded": "the recorded belief channel",
    "dead_reckoned": "1-D dead reckoning of the odometry speed along the route",
    "aligned_odometry": "2-D: the odometry pose aligned once (SE(2)) to the external fixes",
}


def _log_lines(
    path: Path, lmap: mp.LogMapping | None, route: Route | None, config: AuditConfig | None
) -> list[str]:
    pl, log = plan(path, mapping=lmap, route=route, config=config)
    if log is None:
        return ["", f"reads as: nothing usable -- {pl.error}"]
    out = ["", f"reads as: log {log.meta.log_id!r}, frame {log.frame}, {log.message_count} rows"]
    if log.meta.geo_origin is not None:
        lat, lon, alt = log.meta.geo_origin
        out.append(f"  local ENU origin (WGS84): {lat:.7f}, {lon:.7f}, {alt:.1f} m")
    for name, t in log.channels.items():
        span = (int(t.t_ns[-1]) - int(t.t_ns[0])) / NS
        rate = (len(t) - 1) / span if span > 0 else 0.0
        src = log.meta.channel_map.get(name, "")
        cols = ", ".join(c for c in t.names if c != "t_ns")
        out.append(
            f"  {name:<10} {len(t):>8} rows {rate:8.2f} Hz {span:8.1f} s  <- {src}  [{cols}]"
        )
    if pl.route_source:
        out.append(f"  route: {pl.route_source}")
    if pl.error:
        out.append(f"  the audit stops here: {pl.error}")
    else:
        fit = ""
        if pl.alignment:
            fit = (
                f" (fit over {pl.alignment.get('distance_m', 0):.1f} m, "
                f"{pl.alignment.get('fixes_used', 0)} fixes, RMS {pl.alignment.get('rms_m', 0):.2f} m)"
            )
        out.append(f"  belief: {pl.belief_source}: {_BELIEF_WORDS.get(pl.belief_source, '')}{fit}")
        out.append(f"  energy acceleration: {acceleration_source(log)}")
    for key in ("origin_altitude", "imu", "undecoded_topics", "salvage"):
        if key in log.meta.extra:
            out.append(f"  {key}: {log.meta.extra[key]}")
    for q in log.quality:
        out.append(f"  quality ({q.severity}): {q.channel}: {q.kind} x{q.count}: {q.detail}")
    return out


def _head_and_rows(path: Path) -> tuple[str, int]:
    """A file's first line (at most 64 KiB of it, undecodable bytes replaced) and the number
    of lines after it, counted in 1 MiB blocks (a large file is never held whole)."""
    first: bytes | None = None
    newlines = 0
    last = b"\n"
    with path.open("rb") as fh:
        while block := fh.read(1 << 20):
            if first is None:
                first = block.split(b"\n", 1)[0]
            newlines += block.count(b"\n")
            last = block[-1:]
    if first is None:
        return "", 0
    lines = newlines + (last != b"\n")
    return first[: 64 << 10].decode("utf-8", errors="replace").strip(), lines - 1


#: Files of a CSV folder that are not channels.
_SIDE_FILES = {"metadata.json": "metadata", "mapping.toml": "mapping"}


def _csv_lines(p: Path, inferred: dict[str, str | mp.Proposal]) -> list[str]:
    """The files of a CSV log (folder or file): channels by name, channels recognised from
    the header of other CSV files (proposed for the template), side files as what they are."""
    lines = [f"CSV log {str(p)!r}:"]
    paths = sorted(p.iterdir()) if p.is_dir() else [p]
    for f in paths:
        if f.name in _SIDE_FILES:
            lines.append(f"  {f.name:<24} ({_SIDE_FILES[f.name]})")
            continue
        if f.suffix.lower() not in (".csv", ".jsonl"):
            continue
        if not _native.is_regular(f):  # a FIFO would block: never opened
            lines.append(f"  {f.name:<24} (not a regular file: not read)")
            continue
        head, n = _head_and_rows(f)
        if f.suffix.lower() == ".csv" and f.stem in CHANNELS:
            inferred[f.stem] = f.name
            role = f"channel {f.stem}"
        elif f.suffix.lower() == ".csv":
            guessed = mp.guess_csv(f.name, next(csv.reader([head]), []))
            for ch, prop in guessed.items():
                inferred.setdefault(ch, prop)
            role = (
                "recognised: " + ", ".join(sorted(guessed)) if guessed else "no channel recognised"
            )
        else:
            role = "JSON lines (SPaT)"
        lines.append(f"  {f.name:<24} {n:>8} rows  {role}; columns: {head[:120]}")
    return lines


def describe(
    path: str | os.PathLike[str],
    *,
    mapping: object | None = None,
    template: str | os.PathLike[str] | None = None,
    route: Route | None = None,
    config: AuditConfig | None = None,
    force: bool = False,
) -> str:
    """A text description of the log at ``path`` (every log of a folder that is not one
    log itself), read as the audit reads it with the same mapping and route; writes a
    mapping template when asked (never over an existing file unless ``force``)."""
    import readers

    p = Path(path)
    if not p.exists():
        raise InputError(f"Log {str(p)!r} does not exist.")
    lmap = mp.checked_mapping(mapping)
    one = readers.reader_for(p) is not None or (lmap is not None and lmap.has_files())
    if p.is_dir() and not one and template is None:  # a template is for the folder as one log
        logs = readers.find_logs(p)
        if logs:
            parts = [
                f"folder {str(p)!r}: {count_words(len(logs), 'log')}",
                *(describe(q, mapping=lmap, route=route, config=config) for q in logs),
            ]
            return ("\n\n" + "=" * 72 + "\n").join(parts)
    lines: list[str] = []
    inferred: dict[str, str | mp.Proposal] = {}
    files = False
    if p.is_file() and p.suffix.lower() == ".mcap":
        lines += _mcap_lines(p, lmap, inferred)
    elif p.is_dir() or p.suffix.lower() in (".csv", ".jsonl"):
        files = True
        lines += _csv_lines(p, inferred)
    else:
        raise InputError(f"{str(p)!r} is neither an MCAP file nor a CSV log.")
    lines += _log_lines(p, lmap, route, config)
    if template is not None:
        lines += ["", _write_template(Path(template), inferred, files, p, force)]
    return "\n".join(lines)


def _write_template(
    t: Path, inferred: dict[str, str | mp.Proposal], files: bool, p: Path, force: bool
) -> str:
    if t.exists() and not force:
        raise InputError(
            f"The mapping template {str(t)!r} already exists; give another file name or --force "
            "to overwrite it."
        )
    text = mp.template(inferred, files=files, header=f"template for {p.name}")
    try:
        t.write_text(text + "\n", encoding="utf-8")
    except OSError as err:
        raise InputError(
            f"The mapping template {str(t)!r} cannot be written ({err.strerror})."
        ) from None
    return (
        f"wrote a mapping template to {str(t)!r} ({count_words(len(inferred), 'channel')} proposed)"
    )


def _mcap_lines(
    p: Path, lmap: mp.LogMapping | None, inferred: dict[str, str | mp.Proposal]
) -> list[str]:
    infos, content = mcap_topics(p, lmap)
    size = p.stat().st_size
    lines = [
        f"MCAP file {str(p)!r}: {size} bytes, profile {content.profile or '-'!r}, "
        f"library {content.library or '-'!r}"
    ]
    starts = [i.start_ns for i in infos if i.start_ns is not None]
    ends = [i.end_ns for i in infos if i.end_ns is not None]
    if starts:
        a, b = min(starts), max(ends)
        lines.append(f"time span: {_iso(a)} .. {_iso(b)} ({(b - a) / NS:.1f} s, log time)")
    lines.append("")
    w = max([len(i.topic) for i in infos] + [5])
    ws = max([len(i.schema) for i in infos] + [6])
    lines.append(
        f"{'topic':<{w}}  {'schema':<{ws}}  {'enc':<8} {'count':>8} {'rate Hz':>8} "
        f"{'span s':>8} {'gaps':>5} {'longest s':>9}  channel (decoder)"
    )
    for i in infos:
        span = ((i.end_ns or 0) - (i.start_ns or 0)) / NS
        role = f"{i.channel} ({i.decoder})" if i.channel else f"- ({i.decoder})"
        lines.append(
            f"{i.topic:<{w}}  {i.schema:<{ws}}  {i.encoding:<8} {i.count:>8} "
            f"{i.rate_hz:>8.2f} {span:>8.1f} {i.gaps:>5} {i.longest_gap_s:>9.2f}  {role}"
        )
    lines.append("")
    lines.append("inferred channel map:")
    best: dict[str, TopicInfo] = {}
    for i in infos:
        if i.channel and (i.channel not in best or i.count > best[i.channel].count):
            best[i.channel] = i
    for ch, i in sorted(best.items()):
        lines.append(f"  {ch:<10} <- {i.topic}  ({i.decoder})")
        if not ch.startswith("_"):
            inferred[ch] = i.topic
    if content.attachments:
        lines.append(f"attachments: {', '.join(sorted(content.attachments))}")
    if any(q.kind == "corruption" for q in content.quality):
        lines.append("")
        lines.append(f"damage: {content.salvage}")
        for q in content.quality:
            if q.kind == "corruption":
                lines.append(f"  {q.detail}")
    return lines
