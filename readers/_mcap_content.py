"""What a scan of an MCAP file yields (:class:`McapContent`): its channels' columns joined
from the decoded batches, and the data-quality report of its losses and salvage (see
:mod:`readers._mcap_io`, which does the scan)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from erl_audit.errors import InputError
from erl_audit.model import CHANNELS, NO_TIME, QualityIssue
from erl_audit.numbers import count_words
from readers.plugin import Columns

if TYPE_CHECKING:
    from readers._mcap_io import _Scan


@dataclass
class _Loss:
    kind: str  # chunk | truncated | unreadable | record | data_crc | no_footer
    offset: int
    nbytes: int
    reason: str
    t_start: int | None = None
    t_end: int | None = None
    messages: int | None = None  # messages known lost (message index), when known
    severity: str = "major"


@dataclass
class McapContent:
    """What one pass over an MCAP file produced."""

    columns: dict[str, Columns]
    channel_map: dict[str, str]
    metadata: dict[str, dict[str, str]]
    quality: list[QualityIssue]
    undecoded: dict[str, int]
    salvage: dict[str, object]
    sha256: str  # of the whole file; "" when chunks of unneeded topics were not read
    profile: str = ""
    library: str = ""
    decoders: dict[str, str] = field(default_factory=dict)
    fingerprint: str = ""  # "sha256:<hex>" when chunks were not read (module docstring)
    #: Small JSON attachments (name -> bytes), e.g. a GeoJSON route.
    attachments: dict[str, bytes] = field(default_factory=dict)


def _fill(kind: str, n: int) -> npt.NDArray[Any]:
    if kind == "float":
        return np.full(n, np.nan)
    if kind == "time":
        return np.full(n, NO_TIME, dtype=np.int64)
    if kind == "int":
        return np.full(n, -1, dtype=np.int64)
    if kind == "bool":
        return np.zeros(n, dtype=bool)
    return np.full(n, "", dtype=np.str_)


def _concat(channel: str, parts: list[Columns]) -> Columns:
    """Join decoded batches; a column missing from some batches is filled ("not given")."""
    if len(parts) == 1:
        return parts[0]
    spec = CHANNELS.get(channel)  # None: an auxiliary channel ("_imu"), floats only
    names: list[str] = []
    for part in parts:
        names.extend(k for k in part if k not in names)
    out: Columns = {}
    for name in names:
        col = spec.column(name) if spec is not None else None
        kind = (
            "time" if name in ("t_ns", "stamp_ns") else (col.kind if col is not None else "float")
        )
        pieces = [part[name] if name in part else _fill(kind, len(part["t_ns"])) for part in parts]
        out[name] = np.concatenate(pieces)
    return out


def _assemble(
    scan: _Scan, name: str, sha: str, aux: bool = False, fingerprint: str = ""
) -> McapContent:
    recovered_ids = {cid: scan.msg_count.get(cid, 0) for cid in scan.parts}
    n_msgs = _messages_recovered(scan)
    by_channel: dict[str, list[int]] = {}
    for cid, dec in scan.decoders.items():
        if dec.channel.startswith("_") and not aux:
            continue
        if scan.parts[cid]:
            by_channel.setdefault(dec.channel, []).append(cid)
    quality: list[QualityIssue] = []
    columns: dict[str, Columns] = {}
    channel_map: dict[str, str] = {}
    decoders: dict[str, str] = {}
    for channel, cids in by_channel.items():
        cids.sort(key=lambda c: (-recovered_ids[c], c))
        keep = cids[0]
        cols = _concat(channel, scan.parts[keep])
        t = cols["t_ns"]
        if len(t) > 1 and bool(np.any(t[1:] < t[:-1])):
            order = np.argsort(t, kind="stable")  # file order is not log-time order in MCAP
            cols = {k: v[order] for k, v in cols.items()}
        columns[channel] = cols
        channel_map[channel] = scan.channels[keep].topic
        decoders[channel] = scan.decoders[keep].name
        for other in cids[1:]:
            quality.append(
                QualityIssue(
                    channel,
                    "skipped",
                    recovered_ids[other],
                    f"topic {scan.channels[other].topic!r} also feeds channel {channel!r}; "
                    f"kept {channel_map[channel]!r}, ignored {count_words(recovered_ids[other], 'message')}",
                    severity="info",
                )
            )
    for cid, bad in scan.undecodable.items():
        if bad:
            dec = scan.decoders[cid]
            quality.append(
                QualityIssue(
                    dec.channel,
                    "skipped",
                    bad,
                    f"{count_words(bad, 'message')} on {scan.channels[cid].topic!r} could not be decoded and were skipped",
                    severity="major" if not scan.parts[cid] else "minor",
                )
            )
    for cid, (what, k) in scan.redefined.items():
        ch = scan.decoders.get(cid)
        quality.append(
            QualityIssue(
                ch.channel if ch is not None else "*",
                "redefined",
                k,
                f"{what}; the {count_words(k, 'message')} after it were not decoded",
                severity="major",
            )
        )
    counted = dict(scan.skipped)
    for cid, n in scan.unread.items():
        counted[cid] = counted.get(cid, 0) + n
    undecoded = {
        (scan.channels.get(c) or scan.summary_channels[c]).topic: n
        for c, n in sorted(counted.items())
    }
    orphaned = sum(len(t) for _, t in scan.orphans.values())
    salvage = _salvage_summary(scan, n_msgs, orphaned)
    quality.extend(_loss_issues(scan, n_msgs, orphaned))
    if not columns:
        if scan.losses and n_msgs == 0:
            raise InputError(
                f"MCAP file {name!r} is damaged beyond use: no message could be recovered "
                f"({scan.losses[0].reason})."
            )
        topics = (
            ", ".join(
                f"{ch.topic} ({ch.schema.name if ch.schema else 'no schema'})"
                for ch in scan.channels.values()
            )
            or "none"
        )
        raise InputError(
            f"MCAP file {name!r} has no channel erl-audit can decode (channels: {topics}); "
            "give a mapping for its topics."
        )
    return McapContent(
        columns=columns,
        channel_map=channel_map,
        metadata=scan.metadata,
        quality=quality,
        undecoded=undecoded,
        salvage=salvage,
        sha256=sha,
        profile=scan.profile,
        library=scan.library,
        decoders=decoders,
        fingerprint=fingerprint,
        attachments=dict(scan.attachments),
    )


def _messages_recovered(scan: _Scan) -> int:
    """Messages read intact: decoded (or rejected by their decoder) plus counted-only ones."""
    return sum(scan.msg_count.values()) + sum(scan.skipped.values()) + sum(scan.unread.values())


def _salvage_summary(scan: _Scan, recovered: int, orphaned: int) -> dict[str, object]:
    serious = [x for x in scan.losses if x.severity == "major"]
    known = [x.messages for x in serious if x.messages is not None]
    lost: int | None
    if scan.stats_count is not None:
        lost = max(scan.stats_count - recovered, 0)
    elif serious and len(known) == len(serious):
        lost = sum(known)
    else:
        lost = None if serious else 0
    out: dict[str, object] = {
        "messages_recovered": recovered,
        "messages_lost": lost,
        "chunks_read": scan.chunks_ok,
        "chunks_skipped": sum(1 for x in scan.losses if x.kind == "chunk"),
        "bytes_unreadable": sum(x.nbytes for x in scan.losses),
        "truncated": any(x.kind in ("truncated", "no_footer") for x in scan.losses),
        "orphaned_messages": orphaned,
        "summary_present": scan.footer,
    }
    if scan.unneeded:
        out["chunks_not_read"] = scan.chunks_unread
        out["data_crc"] = (
            f"not verified ({count_words(scan.chunks_unread, 'chunk')} of unneeded topics not read)"
        )
    return out


def _loss_issues(scan: _Scan, recovered: int, orphaned: int) -> list[QualityIssue]:
    out: list[QualityIssue] = []
    for loss in scan.losses:
        what = {
            "chunk": "a chunk was skipped",
            "truncated": "the file is truncated",
            "unreadable": "unreadable bytes were skipped",
            "record": "a record was skipped",
            "data_crc": "the data section CRC does not match",
            "no_footer": "the file has no footer",
        }[loss.kind]
        lost = (
            f"{count_words(loss.messages, 'message')} lost"
            if loss.messages is not None
            else "messages lost: unknown"
        )
        if loss.kind in ("data_crc", "record") or (
            loss.kind == "no_footer" and loss.severity == "minor"
        ):
            lost = "no message lost"
        span = ""
        if loss.t_start is not None or loss.t_end is not None:
            a = "?" if loss.t_start is None else str(loss.t_start)
            b = "end of log" if loss.t_end is None else str(loss.t_end)
            span = f", between t_ns {a} and {b}"
        out.append(
            QualityIssue(
                channel="*",
                kind="corruption",
                count=loss.messages
                if loss.messages is not None
                else (1 if loss.severity == "major" else 0),
                detail=(
                    f"{what} at byte {loss.offset}: {loss.reason} ({count_words(loss.nbytes, 'byte')} unreadable, "
                    f"{lost}{span}); {count_words(recovered, 'message')} recovered from the file"
                ),
                t_start_ns=loss.t_start,
                t_end_ns=loss.t_end,
                severity=loss.severity,
            )
        )
    if orphaned:
        out.append(
            QualityIssue(
                "*",
                "corruption",
                orphaned,
                f"{count_words(orphaned, 'message')} belong to channels whose definition was lost and were skipped",
                severity="major",
            )
        )
    return out
