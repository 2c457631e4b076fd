"""ODE SPaT decoding speed: messages per second of ``readers.ode_spat._decode_batch``.

Messages are the real ODE messages of ``shared/data/real/ode_spat/SPATs.csv`` (8 movements,
3.5 kB each) with their time templates filled in, else generated ones of the same shape
(:func:`ode_message`), decoded in batches of 65,536 as the MCAP engine hands them over.
Two settings: a fresh process, and with 3 million small live objects on the heap (as in
an audit that holds decoded channels and its own state), where garbage-collector passes
over the decoded messages cost the most. ``--mcap LOG``: the messages of the log's SPaT
channel (a JSON channel whose topic or schema is named like SPaT, e.g. the foreign log of
``benchmarks/generate.py``) at their log times instead.

    .venv/bin/python benchmarks/ode_spat_bench.py [--messages 36000] [--mcap LOG]

The code measured is the ``readers`` package on ``PYTHONPATH`` (an older commit's tree
there gives its figures: ``git archive 0e743ff | tar -x -C /tmp/base``).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np
import orjson
from generate import ode_spat_layout

REAL = Path("/work/shared/data/real/ode_spat/SPATs.csv")
NS = 1_000_000_000
T0 = 1_767_000_000 * NS


def ode_message(i: int, t_ns: int, groups: int = 8) -> dict[str, Any]:
    """One ODE SPaT message (``generate.ode_spat_layout``) at log time t, ``groups``
    movements cycling through red, green and yellow."""
    moy, ms = divmod((t_ns - 1_767_225_600 * NS) // 1_000_000, 60_000)  # 2026-01-01 UTC
    tenths = (t_ns // (NS // 10)) % 36_000
    movements: list[tuple[int, str, int, int, int | None]] = []
    for g in range(1, groups + 1):
        phase = ("STOP_AND_REMAIN", "PROTECTED_MOVEMENT_ALLOWED", "PROTECTED_CLEARANCE")[
            (i // 300 + g) % 3
        ]
        end = (tenths // 300 + 1) * 300 + g
        movements.append((g, phase, end % 36_000, (end + 20) % 36_000, (end + 5) % 36_000))
    return ode_spat_layout(int(moy), int(ms), movements, i)


def payloads(n: int) -> tuple[list[bytes], np.ndarray]:
    t = T0 + np.arange(n, dtype=np.int64) * (NS // 10)
    if REAL.is_file():
        lines = REAL.read_bytes().splitlines()
        moy = str((T0 - 1_767_225_600 * NS) // (60 * NS) % 527_040).encode()
        real = [
            ln.split(b",", 2)[2]
            .replace(b'"@MINUTE_OF_YEAR@"', moy)
            .replace(b'"@MILLI_OF_MINUTE@"', b"1234")
            for ln in lines
        ]
        return [real[i % len(real)] for i in range(n)], t
    return [orjson.dumps(ode_message(i, int(x))) for i, x in enumerate(t.tolist())], t


def mcap_payloads(path: Path) -> tuple[list[bytes], np.ndarray]:
    """The payloads and log times of the SPaT channel of an MCAP log."""
    from mcap.reader import make_reader

    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        channels = summary.channels if summary is not None else {}
        schemas = summary.schemas if summary is not None else {}
        spat = [
            cid
            for cid, ch in channels.items()
            if ch.message_encoding == "json"
            and "spat" in (ch.topic + getattr(schemas.get(ch.schema_id), "name", "")).lower()
        ]
        pl: list[bytes] = []
        t: list[int] = []
        for _, ch, msg in reader.iter_messages():
            if ch.id in spat:
                pl.append(msg.data)
                t.append(msg.log_time)
    return pl, np.array(t, dtype=np.int64)


def rate(pl: list[bytes], t: np.ndarray, repeat: int = 3) -> tuple[float, float, int]:
    """(messages per second of wall time, of CPU time (the best of ``repeat`` runs each),
    rows per run)."""
    from readers import ode_spat

    best = best_cpu = float("inf")
    rows = 0
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        for i in range(0, len(pl), 65_536):
            rows += len(ode_spat._decode_batch(pl[i : i + 65_536], t[i : i + 65_536])["t_ns"])
        best = min(best, time.perf_counter() - t0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    return len(pl) / best, len(pl) / best_cpu, rows // repeat


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--messages", type=int, default=36_000)
    ap.add_argument("--mcap", type=Path, help="the SPaT channel of this log instead")
    args = ap.parse_args(argv)
    pl, t = mcap_payloads(args.mcap) if args.mcap else payloads(args.messages)
    if not pl:
        ap.error(f"{args.mcap} has no JSON SPaT channel")
    size = sum(map(len, pl)) / len(pl)
    fresh, fresh_cpu, rows = rate(pl, t)
    heap = [(i, float(i)) for i in range(3_000_000)]  # live objects the collector walks
    loaded, loaded_cpu, _ = rate(pl, t)
    del heap
    print(
        f"{len(pl):,} messages ({size:,.0f} B each, {rows:,} rows): "
        f"{fresh:,.0f} msg/s fresh ({fresh_cpu:,.0f} per CPU second), "
        f"{loaded:,.0f} msg/s with 3M live objects ({loaded_cpu:,.0f} per CPU second)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
