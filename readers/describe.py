"""``erl-audit info LOG``: what a log holds and how erl-audit would read it.

For an MCAP file: every topic with its schema, encoding, message count, rate, time span
and gaps (intervals longer than ``max(0.5 s, 3 x`` the topic's median period), the
channel each topic would feed and by which decoder (or that it is not needed), damage
found, and then the DriveLog it reads as (frame, rows per channel, WGS84 origin). For a
CSV folder or file: the files with their columns and rows, then the DriveLog.
``template=FILE`` also writes a mapping file to start from (the inferred map).
"""

from __future__ import annotations

import datetime as _dt
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from erl_audit.errors import InputError
from erl_audit.model import CHANNELS
from readers import _mcap_io, _native
from readers import mapping as mp
from readers.plugin import I64, ChannelDecoder, Columns, McapChannel

__all__ = ["TopicInfo", "describe", "mcap_topics"]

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
        return ChannelDecoder(f"_t{ch.id}", _times, "times")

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
    return _dt.datetime.fromtimestamp(t / NS, tz=_dt.UTC).isoformat(timespec="milliseconds")


def _log_lines(path: Path, lmap: mp.LogMapping | None) -> list[str]:
    import readers

    try:
        log = readers.open_log(path, mapping=lmap)
    except InputError as err:
        return ["", f"reads as: nothing usable -- {err}"]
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
    if not log.has("belief"):
        how = (
            "1-D dead reckoning of the odometry speed"
            if log.frame == "1d"
            else ("2-D: the odometry pose aligned once (SE(2)) to the external fixes")
        )
        out.append(f"  belief: none recorded; the audit uses {how}")
    for key in ("imu", "undecoded_topics", "salvage"):
        if key in log.meta.extra:
            out.append(f"  {key}: {log.meta.extra[key]}")
    for q in log.quality:
        out.append(f"  quality: {q.channel}: {q.kind} x{q.count}: {q.detail}")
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


def describe(
    path: str | os.PathLike[str],
    *,
    mapping: object | None = None,
    template: str | os.PathLike[str] | None = None,
) -> str:
    """A text description of the log at ``path``; writes a mapping template when asked."""
    p = Path(path)
    if not p.exists():
        raise InputError(f"Log {str(p)!r} does not exist.")
    lmap = mp.checked_mapping(mapping)
    lines: list[str] = []
    inferred: dict[str, str] = {}
    files = False
    if p.is_file() and p.suffix.lower() == ".mcap":
        infos, content = mcap_topics(p, lmap)
        size = p.stat().st_size
        lines.append(
            f"MCAP file {str(p)!r}: {size} bytes, profile {content.profile or '-'!r}, "
            f"library {content.library or '-'!r}"
        )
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
        if any(q.kind == "corruption" for q in content.quality):
            lines.append("")
            lines.append(f"damage: {content.salvage}")
            for q in content.quality:
                if q.kind == "corruption":
                    lines.append(f"  {q.detail}")
    elif p.is_dir() or p.suffix.lower() in (".csv", ".jsonl"):
        files = True
        lines.append(f"CSV log {str(p)!r}:")
        paths = sorted(p.iterdir()) if p.is_dir() else [p]
        for f in paths:
            if f.suffix.lower() not in (".csv", ".jsonl", ".json", ".toml"):
                continue
            if not _native.is_regular(f):  # a FIFO would block: never opened
                lines.append(f"  {f.name:<24} (not a regular file: not read)")
                continue
            head, n = _head_and_rows(f)
            lines.append(f"  {f.name:<24} {n:>8} rows  columns: {head[:120]}")
            if f.suffix.lower() == ".csv" and f.stem in CHANNELS:
                inferred[f.stem] = f.name
    else:
        raise InputError(f"{str(p)!r} is neither an MCAP file nor a CSV log.")
    lines += _log_lines(p, lmap)
    if template is not None:
        t = Path(template)
        text = mp.template(inferred, files=files, header=f"template for {p.name}")
        try:
            t.write_text(text + "\n", encoding="utf-8")
        except OSError as err:
            raise InputError(
                f"The mapping template {str(t)!r} cannot be written ({err.strerror})."
            ) from None
        lines.append("")
        lines.append(f"wrote a mapping template to {str(t)!r}")
    return "\n".join(lines)
