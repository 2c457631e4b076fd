"""The benchmark harness: every measured path of DESIGN §10, side by side, in one run.

Each measured path runs in a fresh subprocess (``run.py --child OP FILE``), so that its
peak memory is its own: the child reports wall time of the operation (imports excluded),
peak heap (``RssAnon`` from ``/proc/self/status``, sampled every 10 ms), peak RSS
(``VmHWM``, which includes the pages of a memory-mapped file) and the bytes it read from
storage (``read_bytes`` of ``/proc/self/io``; only meaningful cold, so the ``cold`` runs
first evict the file from the page cache with ``posix_fadvise(DONTNEED)``). Timings are
medians of ``--repeat`` warm runs.

Paths: ``raw`` (``mcap.stream_reader.StreamReader(f).records`` iterated, nothing decoded),
``read`` (``readers.open_log``), ``monitor`` (``erl_audit.timeline.compute`` alone, after
reading), ``audit`` (the CLI's work without reports: read, monitor, metrics, findings,
``audit.json``, ``timeline.parquet``), ``html`` / ``rrd`` (the report writers alone, after
an untimed audit), and for the ROS 2 file ``mcap_ros2`` (the three CDR topics decoded by
mcap_ros2, fields copied into lists), ``erl_decode`` (the same topics through erl-audit's
engine and ROS 2 decoders) and ``naive`` (a careful naive script: mcap_ros2 + json decoding
every message into per-topic columns).

audit.json identity: every child that audits hashes its ``audit.json`` with
``manifest.generated_at`` removed; all hashes of one file must agree (determinism), and
with ``--ref REF`` the audit is also run with ``erl_audit/{monitor,timeline,metrics,
findings,output}.py`` taken from git ``REF`` (the speed-up-only files), and must agree
with that too.

    .venv/bin/python benchmarks/run.py                # full run, writes benchmarks/RESULTS.md
    .venv/bin/python benchmarks/run.py --small        # tiny logs (the CI smoke test)
    .venv/bin/python benchmarks/run.py --ref HEAD~1   # plus the identity check against a ref
    .venv/bin/python benchmarks/run.py --profile audit --file native   # cProfile one path
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import io
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

#: The core files run.py may change for speed only; ``--ref`` takes them from git.
SPEED_FILES = ("monitor.py", "timeline.py", "metrics.py", "findings.py", "output.py")
RESULTS = HERE / "RESULTS.md"
BEGIN = "<!-- benchmarks/run.py: begin (generated; other sections are kept) -->"
END = "<!-- benchmarks/run.py: end -->"


# ====================================================================== child side


def _proc_kv(path: str) -> dict[str, str]:
    out: dict[str, str] = {}
    with open(path, encoding="ascii") as fh:
        for line in fh:
            k, _, v = line.partition(":")
            out[k.strip()] = v.strip()
    return out


def _kb(v: str) -> int:
    return int(v.split()[0]) * 1024


class _HeapSampler:
    """Peak ``RssAnon`` (heap and other anonymous memory) sampled every ``dt`` seconds."""

    def __init__(self, dt: float = 0.01) -> None:
        self.dt = dt
        self.peak = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _sample(self) -> None:
        self.peak = max(self.peak, _kb(_proc_kv("/proc/self/status")["RssAnon"]))

    def _run(self) -> None:
        while not self._stop.wait(self.dt):
            self._sample()

    def __enter__(self) -> _HeapSampler:
        self._sample()
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()
        self._sample()


def audit_json_hash(path: Path) -> str:
    """sha256 of ``audit.json`` without ``manifest.generated_at`` (canonical JSON)."""
    doc = json.loads(path.read_text(encoding="utf-8"))
    doc.get("manifest", {}).pop("generated_at", None)
    canon = json.dumps(doc, sort_keys=True, ensure_ascii=False, separators=(",", ":"))
    return hashlib.sha256(canon.encode()).hexdigest()


def sidecars(path: Path) -> dict[str, Path]:
    """The mapping and route files written beside a generated foreign log, if any."""
    out = {}
    for key, suffix in (("mapping", ".mapping.toml"), ("route", ".route.geojson")):
        f = path.with_name(path.stem + suffix)
        if f.is_file():
            out[key] = f
    return out


def _open(path: Path) -> Any:
    import readers

    return readers.open_log(path, **sidecars(path))


def _op_raw(path: Path, out: Path, info: dict[str, Any]) -> Callable[[], None]:
    from mcap.stream_reader import StreamReader

    def run() -> None:
        n = 0
        with path.open("rb") as fh:
            for _ in StreamReader(fh).records:
                n += 1
        info["records"] = n

    return run


def _op_read(path: Path, out: Path, info: dict[str, Any]) -> Callable[[], None]:
    def run() -> None:
        log = _open(path)
        info["rows"] = log.message_count
        info["undecoded_topics"] = dict(log.meta.extra.get("undecoded_topics", {}))

    return run


def _op_monitor(path: Path, out: Path, info: dict[str, Any]) -> Callable[[], None]:
    from erl_audit.config import AuditConfig
    from erl_audit.timeline import compute

    log = _open(path)

    def run() -> None:
        c = compute(log, AuditConfig())
        info["ticks"] = len(c.timeline)

    return run


def _op_audit(path: Path, out: Path, info: dict[str, Any]) -> Callable[[], None]:
    from erl_audit.engine import audit
    from erl_audit.output import write_core_outputs

    def run() -> None:
        t0 = time.perf_counter()
        log = _open(path)
        t1 = time.perf_counter()
        result = audit(log)
        t2 = time.perf_counter()
        folder = write_core_outputs(result, out)
        t3 = time.perf_counter()
        info.update(
            read_s=t1 - t0,
            audit_s=t2 - t1,
            outputs_s=t3 - t2,
            ticks=len(result.timeline),
            approaches=len(result.approaches),
            findings=len(result.findings),
            verdict=result.verdict,
            rows=log.message_count,
            undecoded_topics=dict(log.meta.extra.get("undecoded_topics", {})),
            audit_json_hash=audit_json_hash(folder / "audit.json"),
            audit_json_bytes=(folder / "audit.json").stat().st_size,
            parquet_bytes=(folder / "timeline.parquet").stat().st_size,
        )

    return run


def _audited(path: Path, out: Path, info: dict[str, Any]) -> Any:
    from erl_audit.engine import audit
    from erl_audit.output import write_core_outputs

    result = audit(_open(path))
    folder = write_core_outputs(result, out)
    info["audit_json_hash"] = audit_json_hash(folder / "audit.json")
    return result, folder


def _op_html(path: Path, out: Path, info: dict[str, Any]) -> Callable[[], None]:
    from reports.html import write_report

    result, folder = _audited(path, out, info)

    def run() -> None:
        p = write_report(result, folder / "report.html")
        info["bytes"] = p.stat().st_size

    return run


def _op_rrd(path: Path, out: Path, info: dict[str, Any]) -> Callable[[], None]:
    from reports.rerun_log import write_rrd

    result, folder = _audited(path, out, info)

    def run() -> None:
        p = write_rrd(result, folder / "audit.rrd")
        info["bytes"] = p.stat().st_size

    return run


def _cdr_topics() -> tuple[str, ...]:
    from generate import CDR_TOPICS

    return CDR_TOPICS


def _op_mcap_ros2(path: Path, out: Path, info: dict[str, Any]) -> Callable[[], None]:
    """mcap_ros2 decoding of the CDR topics, the fields the audit needs copied into lists."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    topics = _cdr_topics()

    def run() -> None:
        cols: dict[str, list[Any]] = {}
        with path.open("rb") as fh:
            reader = make_reader(fh, decoder_factories=[DecoderFactory()])
            for _, ch, msg, m in reader.iter_decoded_messages(topics=list(topics)):
                topic = ch.topic
                if topic == topics[0]:
                    row = (m.pose.pose.position.x, m.pose.pose.position.y, m.twist.twist.linear.x)
                elif topic == topics[1]:
                    row = (m.latitude, m.longitude, float(m.status.status))
                else:
                    row = (m.pose.pose.position.x, m.pose.pose.position.y, 0.0)
                cols.setdefault(topic, []).append((msg.log_time, *row))
        info["messages"] = sum(len(v) for v in cols.values())

    return run


def _op_erl_decode(path: Path, out: Path, info: dict[str, Any]) -> Callable[[], None]:
    """The same CDR topics through erl-audit's engine and its ROS 2 decoders only."""
    from readers import _mcap_io, ros2

    def run() -> None:
        content = _mcap_io.read_mcap_content(path, [ros2.ros2_factory])
        info["messages"] = sum(len(c["t_ns"]) for c in content.columns.values())

    return run


def _op_naive(path: Path, out: Path, info: dict[str, Any]) -> Callable[[], None]:
    """A careful naive script: decode every message (mcap_ros2 + json) into columns."""
    import pandas as pd
    from mcap.decoder import DecoderFactory as _Base
    from mcap.reader import make_reader
    from mcap.records import Schema
    from mcap_ros2.decoder import DecoderFactory

    class JsonFactory(_Base):
        def decoder_for(
            self, message_encoding: str, schema: Schema | None
        ) -> Callable[[bytes], Any] | None:
            return json.loads if message_encoding == "json" else None

    def flat(m: Any, prefix: str, row: dict[str, Any]) -> None:
        for name in m.__slots__:
            v = getattr(m, name)
            if hasattr(v, "__slots__"):
                flat(v, f"{prefix}{name}.", row)
            elif not isinstance(v, list | tuple):
                row[prefix + name] = v

    def run() -> None:
        rows: dict[str, list[dict[str, Any]]] = {}
        with path.open("rb") as fh:
            reader = make_reader(fh, decoder_factories=[DecoderFactory(), JsonFactory()])
            for _, ch, msg, m in reader.iter_decoded_messages():
                if isinstance(m, dict):
                    row = {"t_ns": msg.log_time, **m}
                else:
                    row = {"t_ns": msg.log_time}
                    flat(m, "", row)
                rows.setdefault(ch.topic, []).append(row)
        frames = {k: pd.DataFrame(v) for k, v in rows.items()}
        info["messages"] = sum(len(f) for f in frames.values())

    return run


OPS: dict[str, Callable[[Path, Path, dict[str, Any]], Callable[[], None]]] = {
    "raw": _op_raw,
    "read": _op_read,
    "monitor": _op_monitor,
    "audit": _op_audit,
    "html": _op_html,
    "rrd": _op_rrd,
    "mcap_ros2": _op_mcap_ros2,
    "erl_decode": _op_erl_decode,
    "naive": _op_naive,
}


def _evict(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fdatasync(fd)
        os.posix_fadvise(fd, 0, 0, os.POSIX_FADV_DONTNEED)
    finally:
        os.close(fd)


def child(op: str, path: Path, out: Path, cold: bool, profile: Path | None) -> dict[str, Any]:
    info: dict[str, Any] = {"op": op, "file": str(path), "cold": cold}
    run = OPS[op](path, out, info)
    if cold:
        _evict(path)
    io0 = _proc_kv("/proc/self/io")
    with _HeapSampler() as heap:
        t = time.perf_counter()
        if profile is not None:
            import cProfile

            prof = cProfile.Profile()
            prof.runcall(run)
            prof.dump_stats(str(profile))
        else:
            run()
        info["seconds"] = time.perf_counter() - t
    io1 = _proc_kv("/proc/self/io")
    status = _proc_kv("/proc/self/status")
    info["heap_peak_bytes"] = heap.peak
    info["rss_peak_bytes"] = _kb(status["VmHWM"])
    info["read_bytes"] = int(io1["read_bytes"]) - int(io0["read_bytes"])
    return info


# ====================================================================== parent side


@dataclass
class Measure:
    op: str
    file: str
    runs: list[dict[str, Any]] = field(default_factory=list)
    error: str = ""

    @property
    def ok(self) -> bool:
        return bool(self.runs) and not self.error

    @property
    def seconds(self) -> float:
        return statistics.median(r["seconds"] for r in self.runs) if self.runs else float("nan")

    @property
    def heap_mb(self) -> float:
        return max(r["heap_peak_bytes"] for r in self.runs) / 2**20 if self.runs else float("nan")

    @property
    def rss_mb(self) -> float:
        return max(r["rss_peak_bytes"] for r in self.runs) / 2**20 if self.runs else float("nan")

    def get(self, key: str, default: Any = None) -> Any:
        return self.runs[-1].get(key, default) if self.runs else default


def _run_child(
    op: str,
    path: Path,
    out: Path,
    *,
    cold: bool = False,
    env_path: Path | None = None,
    profile: Path | None = None,
) -> dict[str, Any]:
    cmd = [
        sys.executable,
        str(Path(__file__).resolve()),
        "--child",
        op,
        str(path),
        "--out",
        str(out),
    ]
    if cold:
        cmd.append("--cold")
    if profile is not None:
        cmd += ["--profile-out", str(profile)]
    env = dict(os.environ)
    if env_path is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(env_path), str(REPO)])
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, check=False, cwd=REPO)
    if proc.returncode != 0:
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-3:]
        raise RuntimeError(f"{op} on {path.name} failed: {' | '.join(tail)}")
    line = proc.stdout.strip().splitlines()[-1]
    result: dict[str, Any] = json.loads(line)
    return result


def measure(
    op: str, path: Path, out: Path, repeat: int, say: Callable[[str], None], **kw: Any
) -> Measure:
    m = Measure(op, path.name)
    for i in range(repeat):
        try:
            m.runs.append(_run_child(op, path, out / f"{op}-{path.stem}-{i}", **kw))
        except RuntimeError as err:
            m.error = str(err)
            break
    if m.ok:
        say(f"  {op:10s} {path.name:24s} {m.seconds:7.2f} s  heap {m.heap_mb:7.1f} MB")
    else:
        say(f"  {op:10s} {path.name:24s} FAILED: {m.error}")
    return m


@contextlib.contextmanager
def ref_overlay(ref: str) -> Iterator[Path]:
    """A folder holding a copy of ``erl_audit`` with SPEED_FILES taken from git ``ref``."""
    with tempfile.TemporaryDirectory(prefix="erl-ref-") as tmp:
        pkg = Path(tmp) / "erl_audit"
        shutil.copytree(REPO / "erl_audit", pkg, ignore=shutil.ignore_patterns("__pycache__"))
        for name in SPEED_FILES:
            blob = subprocess.run(
                ["git", "show", f"{ref}:erl_audit/{name}"],
                cwd=REPO,
                capture_output=True,
                check=True,
            ).stdout
            (pkg / name).write_bytes(blob)
        yield Path(tmp)


def machine() -> dict[str, str]:
    import mcap
    import numpy

    cpu = "?"
    with open("/proc/cpuinfo", encoding="utf-8") as fh:
        for line in fh:
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    mem = _kb(_proc_kv("/proc/meminfo")["MemTotal"]) / 2**30
    try:
        from importlib.metadata import version

        rerun_v = version("rerun-sdk")
        mcap_v = version("mcap")
        ros2_v = version("mcap-ros2-support")
    except Exception:
        rerun_v = mcap_v = ros2_v = "?"
    del mcap
    return {
        "nproc": str(os.cpu_count()),
        "cpu": cpu,
        "ram": f"{mem:.1f} GiB",
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "mcap": mcap_v,
        "mcap-ros2-support": ros2_v,
        "rerun-sdk": rerun_v,
    }


def _load() -> str:
    with open("/proc/loadavg", encoding="ascii") as fh:
        return " ".join(fh.read().split()[:3])


def needed_chunk_bytes(path: Path, heavy_topic: str) -> tuple[int, int, int]:
    """(bytes of chunks holding any channel but ``heavy_topic``, their count, all chunks)."""
    from mcap.reader import make_reader

    with path.open("rb") as fh:
        s = make_reader(fh).get_summary()
    assert s is not None
    heavy = {cid for cid, ch in s.channels.items() if ch.topic == heavy_topic}
    need = [ci for ci in s.chunk_indexes if set(ci.message_index_offsets) - heavy]
    return sum(ci.chunk_length for ci in need), len(need), len(s.chunk_indexes)


PAGE = 4096


def needed_page_bytes(path: Path, heavy_topic: str) -> int:
    """Bytes of the 4 KiB pages a reader must touch to read every chunk that holds a needed
    channel, plus the records before the first chunk (header, metadata) and the summary
    section: the least any read through the page cache can do."""
    import struct

    import numpy as np
    from mcap.reader import make_reader

    with path.open("rb") as fh:
        s = make_reader(fh).get_summary()
        # the footer record (opcode, length, summary_start, ...) sits before the 8-byte magic
        fh.seek(-8 - 29, 2)
        summary_start = struct.unpack("<Q", fh.read(29)[9:17])[0]
    assert s is not None
    heavy = {cid for cid, ch in s.channels.items() if ch.topic == heavy_topic}
    need = [ci for ci in s.chunk_indexes if set(ci.message_index_offsets) - heavy]
    size = path.stat().st_size
    first = min((ci.chunk_start_offset for ci in s.chunk_indexes), default=size)
    summary_start = summary_start or size
    ranges = [(0, first), (summary_start, size)]
    ranges += [(ci.chunk_start_offset, ci.chunk_start_offset + ci.chunk_length) for ci in need]
    pages = np.unique(
        np.concatenate([np.arange(a // PAGE, (b - 1) // PAGE + 1) for a, b in ranges if b > a])
    )
    return int(len(pages) * PAGE)


def _fmt_s(m: Measure | None) -> str:
    return "n/a" if m is None or not m.ok else f"{m.seconds:.2f} s"


def _ratio(a: Measure | None, b: Measure | None) -> float | None:
    if a is None or b is None or not a.ok or not b.ok or b.seconds <= 0:
        return None
    return a.seconds / b.seconds


def _r(x: float | None, digits: int = 2) -> str:
    return "n/a" if x is None else f"{x:.{digits}f}×"


def run_all(args: argparse.Namespace, say: Callable[[str], None] = print) -> dict[str, Any]:
    import generate

    data: Path = args.data
    ds = generate.ensure(data, small=args.small, heavy=not args.no_heavy, say=say)
    repeat = args.repeat
    load0 = _load()
    res: dict[str, Any] = {"machine": machine(), "load_start": load0, "small": args.small}
    with tempfile.TemporaryDirectory(prefix="erl-bench-") as tmp:
        out = Path(tmp)
        M: dict[str, Measure] = {}

        def go(key: str, op: str, path: Path, n: int = repeat, **kw: Any) -> Measure:
            M[key] = measure(op, path, out, n, say, **kw)
            return M[key]

        say(f"native 1-hour log ({ds.native.stat().st_size / 1e6:.1f} MB), medians of {repeat}")
        go("native_raw", "raw", ds.native)
        go("native_read", "read", ds.native)
        go("native_monitor", "monitor", ds.native)
        go("native_audit", "audit", ds.native)
        go("native_html", "html", ds.native)
        go("native_rrd", "rrd", ds.native)
        say(f"ROS 2 log ({ds.ros2.stat().st_size / 1e6:.1f} MB)")
        go("ros2_raw", "raw", ds.ros2)
        go("ros2_mcap_ros2", "mcap_ros2", ds.ros2)
        go("ros2_erl_decode", "erl_decode", ds.ros2)
        go("ros2_naive", "naive", ds.ros2, n=1 if not args.small else repeat)
        go("ros2_audit", "audit", ds.ros2)
        if not args.no_heavy:
            for name, path in (("own", ds.heavy_own), ("mixed", ds.heavy_mixed)):
                say(f"heavy log, {name} chunks ({path.stat().st_size / 1e9:.2f} GB)")
                go(f"heavy_{name}_raw", "raw", path)
                go(f"heavy_{name}_audit", "audit", path)
                go(f"heavy_{name}_raw_cold", "raw", path, n=1, cold=True)
                go(f"heavy_{name}_audit_cold", "audit", path, n=1, cold=True)
                nb, nc, total = needed_chunk_bytes(path, ds.heavy_topic)
                res[f"heavy_{name}_needed"] = {
                    "bytes": nb,
                    "page_bytes": needed_page_bytes(path, ds.heavy_topic),
                    "chunks": nc,
                    "all_chunks": total,
                    "file_bytes": path.stat().st_size,
                }
        ref_hash: dict[str, str] = {}
        if args.ref:
            say(f"audit.json identity against {args.ref} ({', '.join(SPEED_FILES)} from it)")
            with ref_overlay(args.ref) as overlay:
                for path in (ds.native, ds.ros2):
                    m = measure("audit", path, out / "ref", 1, say, env_path=overlay)
                    if m.ok:
                        ref_hash[path.name] = m.get("audit_json_hash")
    res["load_end"] = _load()
    res["measures"] = M
    res["identity"] = identity(M, ref_hash, args.ref)
    res["data"] = ds
    return res


def identity(M: dict[str, Measure], ref_hash: dict[str, str], ref: str | None) -> dict[str, Any]:
    """audit.json hashes per input file: all equal (determinism), and equal to the ref's."""
    by_file: dict[str, set[str]] = {}
    for m in M.values():
        for r in m.runs:
            h = r.get("audit_json_hash")
            if h:
                by_file.setdefault(m.file, set()).add(h)
    out: dict[str, Any] = {"ref": ref, "files": {}}
    ok = True
    for f, hashes in sorted(by_file.items()):
        entry: dict[str, Any] = {"hashes": sorted(hashes), "deterministic": len(hashes) == 1}
        ok &= entry["deterministic"]
        if f in ref_hash:
            entry["ref_hash"] = ref_hash[f]
            entry["matches_ref"] = hashes == {ref_hash[f]}
            ok &= entry["matches_ref"]
        out["files"][f] = entry
    out["ok"] = ok and bool(by_file) and (ref is None or bool(ref_hash))
    return out


def ratios(res: dict[str, Any]) -> list[tuple[str, str, str, bool | None]]:
    """(what, value, target, met) lines of the run."""
    M: dict[str, Measure] = res["measures"]
    g = M.get
    lines: list[tuple[str, str, str, bool | None]] = []

    def add(what: str, value: float | None, target: float, fmt: str, le: bool = True) -> None:
        met = None if value is None else (value <= target if le else value >= target)
        sym = "≤" if le else "≥"
        lines.append(
            (
                what,
                "n/a" if value is None else fmt.format(value),
                f"{sym} {fmt.format(target)}",
                met,
            )
        )

    def ratio(what: str, num: str, den: str, target: float, le: bool = True) -> None:
        """A ratio of two paths' times against its target (≤, or ≥ when not ``le``)."""
        add(what, _ratio(g(num), g(den)), target, "{:.2f}×" if le else "{:.1f}×", le)

    ratio("native: full audit / raw StreamReader", "native_audit", "native_raw", 1.5)
    for k in ("audit", "html", "rrd"):
        m = g(f"native_{k}")
        what = "full audit" if k == "audit" else f"{k} report"
        add(f"native: {what}, seconds", m.seconds if m and m.ok else None, 3.0, "{:.2f} s")
    decode = "ROS 2: mcap_ros2 decode / erl-audit decode"
    ratio(decode, "ros2_mcap_ros2", "ros2_erl_decode", 10.0, le=False)
    naive = "ROS 2: naive script / erl-audit full audit"
    ratio(naive, "ros2_naive", "ros2_audit", 4.0, le=False)
    ratio("ROS 2: full audit / raw StreamReader", "ros2_audit", "ros2_raw", 1.5)
    for name in ("own", "mixed"):
        if f"heavy_{name}_audit" not in M:
            continue
        raw = f"heavy {name}: full audit / raw StreamReader"
        ratio(raw, f"heavy_{name}_audit", f"heavy_{name}_raw", 1.2)
        h = g(f"heavy_{name}_audit")
        add(
            f"heavy {name}: audit heap (RssAnon peak), MB",
            h.heap_mb if h and h.ok else None,
            300.0,
            "{:.0f}",
        )
        need = res[f"heavy_{name}_needed"]
        cold = g(f"heavy_{name}_audit_cold")
        if name == "own" and cold and cold.ok:
            add(
                "heavy own: bytes read cold / pages of the needed chunks",
                cold.get("read_bytes") / max(need["page_bytes"], 1),
                1.2,
                "{:.2f}×",
            )
        undec = h.get("undecoded_topics", {}) if h and h.ok else {}
        lines.append(
            (
                f"heavy {name}: heavy topic counted, never decoded",
                str(undec),
                "listed as undecoded",
                bool(undec),
            )
        )
    idt = res["identity"]
    lines.append(
        (
            "audit.json identity (determinism" + (f", vs {idt['ref']})" if idt["ref"] else ")"),
            "holds" if idt["ok"] else "BROKEN",
            "holds",
            idt["ok"],
        )
    )
    return lines


def print_ratios(res: dict[str, Any], say: Callable[[str], None] = print) -> None:
    say("\nratios (same run)")
    for what, value, target, met in ratios(res):
        mark = {True: "ok", False: "MISSED", None: "pending"}[met]
        say(f"  {what:55s} {value:>12s}  target {target:10s} {mark}")


def _mb(n: int | None) -> str:
    return "n/a" if n is None else f"{n / 1e6:,.1f} MB"


NOTES = """
Reading the table: the monitor alone (`monitor`, `erl_audit.timeline.compute` on 36,000
ticks of a 1-hour log with 10 Hz sensors) and the report writers (`html`, `rrd`: time of
the writer alone, output size in the notes) are the per-part costs the core and report
issues asked for. `naive` ran once (it takes ~20 s). Heavy logs: the MCAP engine
(`readers/_mcap_io.py`) steps over chunks that hold only unneeded channels, found by the
summary's chunk indexes, and tells the kernel not to read ahead (MADV_RANDOM, WILLNEED
on the chunks it reads); the bytes-read check compares with the 4 KiB pages that cover
the needed chunks, the records before the first chunk and the summary (the least any read
through the page cache can do). When chunks are skipped the input is identified by a
fingerprint (`manifest.extra.input_fingerprint`) instead of a whole-file sha256; otherwise
the sha256 and the data-section CRC run in background threads. `benchmarks/profiles.md`
has the profiles; no core (`erl_audit/*`) change was needed.
"""


def results_markdown(res: dict[str, Any]) -> str:
    M: dict[str, Measure] = res["measures"]
    mach = res["machine"]
    ds = res["data"]
    lines = [
        BEGIN,
        "## Single-log performance (benchmarks/run.py)",
        "",
        f"Generated by `benchmarks/run.py` on {time.strftime('%Y-%m-%d %H:%M')}"
        + (" (--small)" if res["small"] else "")
        + ". Each path ran in a fresh subprocess; times are medians of the warm runs "
        "(operation only, imports excluded); heap is the peak RssAnon, RSS the peak VmHWM "
        "(includes mapped file pages); bytes read are from /proc/self/io after evicting the "
        "file from the page cache (cold run).",
        "",
        f"Machine: {mach['nproc']} cores, {mach['cpu']}, {mach['ram']} RAM; Python "
        f"{mach['python']}, numpy {mach['numpy']}, mcap {mach['mcap']}, mcap-ros2-support "
        f"{mach['mcap-ros2-support']}, rerun-sdk {mach['rerun-sdk']}. Load average (1/5/15 min) "
        f"{res['load_start']} at the start, {res['load_end']} at the end (the 2 cores are "
        "shared with other work).",
        "",
        "### Targets",
        "",
        "| check | measured | target | |",
        "|---|---|---|---|",
    ]
    for what, value, target, met in ratios(res):
        mark = {True: "met", False: "**missed**", None: "pending"}[met]
        lines.append(f"| {what} | {value} | {target} | {mark} |")
    lines += [
        "",
        "### All paths",
        "",
        "| file | path | time | heap peak | RSS peak | read cold | notes |",
        "|---|---|---|---|---|---|---|",
    ]
    for key, m in M.items():
        if key.endswith("_cold"):
            continue
        cold = M.get(key + "_cold")
        notes = []
        if m.get("bytes"):
            notes.append(f"output {_mb(m.get('bytes'))}")
        if m.op == "audit" and m.ok:
            notes.append(
                f"read {m.get('read_s'):.2f} + audit {m.get('audit_s'):.2f} + outputs "
                f"{m.get('outputs_s'):.2f} s; {m.get('ticks'):,} ticks, {m.get('approaches')} "
                f"approaches, {m.get('findings')} findings, {m.get('verdict')}"
            )
        if m.op == "monitor" and m.ok:
            notes.append(f"{m.get('ticks'):,} ticks")
        if m.get("messages"):
            notes.append(f"{m.get('messages'):,} messages")
        if m.get("records"):
            notes.append(f"{m.get('records'):,} records")
        if m.error:
            notes.append(f"failed: {m.error}")
        if cold is not None and cold.ok:
            notes.append(f"cold {cold.seconds:.2f} s")
        lines.append(
            f"| {m.file} | {m.op} | {_fmt_s(m)} | {m.heap_mb:.0f} MB | {m.rss_mb:.0f} MB | "
            f"{_mb(cold.get('read_bytes')) if cold and cold.ok else ''} | {'; '.join(notes)} |"
        )
    for name in ("own", "mixed"):
        need = res.get(f"heavy_{name}_needed")
        if need:
            lines.append("")
            lines.append(
                f"heavy_{name}: {need['chunks']} of {need['all_chunks']} chunks hold channels the "
                f"audit needs, {_mb(need['bytes'])} of {_mb(need['file_bytes'])}."
            )
    lines += ["", NOTES.strip()]
    idt = res["identity"]
    lines += ["", "### audit.json identity", ""]
    for f, e in idt["files"].items():
        ref = f"; matches {idt['ref']}: {e['matches_ref']}" if "matches_ref" in e else ""
        lines.append(f"- {f}: {e['hashes'][0][:16]}… deterministic: {e['deterministic']}{ref}")
    lines += [
        "",
        f"Data: `{Path(ds.native).name}`, `{Path(ds.ros2).name}`, `{Path(ds.heavy_own).name}`, "
        f"`{Path(ds.heavy_mixed).name}` from `benchmarks/generate.py` ({ds.seconds:.0f} s drive).",
        END,
    ]
    return "\n".join(lines) + "\n"


def write_results(text: str, path: Path = RESULTS) -> None:
    """Replace this harness's section of RESULTS.md, keeping everything else."""
    from whole import replace_section

    replace_section(text, BEGIN, END, path)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--small", action="store_true", help="tiny logs (the CI smoke test)")
    ap.add_argument("--data", type=Path, default=HERE / "data", help="generated-log cache")
    ap.add_argument("--repeat", type=int, default=3, help="warm runs per path (median)")
    ap.add_argument("--no-heavy", action="store_true", help="skip the 2 GB heavy-topic logs")
    ap.add_argument("--ref", default=None, help="git ref for the audit.json identity check")
    ap.add_argument("--results", type=Path, default=None, help="write the Markdown here")
    ap.add_argument("--profile", choices=sorted(OPS), help="cProfile one path and print the top")
    ap.add_argument(
        "--file",
        default="native",
        choices=["native", "ros2", "heavy_own", "heavy_mixed", "foreign"],
    )
    ap.add_argument(
        "--whole",
        action="store_true",
        help="whole-process timings on the foreign log (alternating runs), to RESULTS.md",
    )
    ap.add_argument("--rounds", type=int, default=3, help="--whole: alternating rounds")
    ap.add_argument("--naive-rounds", type=int, default=1, help="--whole: naive script runs")
    ap.add_argument(
        "--before",
        default=None,
        help="--whole: also time the audit of this git ref's whole tree (or of a folder holding "
        "one) (A/B), and check "
        "that its audit.json is identical",
    )
    ap.add_argument("--child", nargs=2, metavar=("OP", "FILE"), help=argparse.SUPPRESS)
    ap.add_argument("--out", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--cold", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--profile-out", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        op, file = args.child
        info = child(op, Path(file), args.out, args.cold, args.profile_out)
        print(json.dumps(info, default=str))
        return 0
    if args.profile:
        return profile(args)
    if args.whole:
        import whole

        return whole.main(args)
    res = run_all(args)
    print_ratios(res)
    text = results_markdown(res)
    target = args.results or (None if args.small else RESULTS)
    if target is not None:
        write_results(text, target)
        print(f"\nwrote {target}")
    return 0 if res["identity"]["ok"] else 1


def profile(args: argparse.Namespace, top: int = 25) -> int:
    import pstats

    import generate

    ds = generate.ensure(
        args.data,
        small=args.small,
        heavy=args.file.startswith("heavy"),
        foreign=args.file == "foreign",
    )
    path = Path(getattr(ds, args.file))
    with tempfile.TemporaryDirectory() as tmp:
        prof = Path(tmp) / "prof.out"
        info = _run_child(args.profile, path, Path(tmp), profile=prof)
        buf = io.StringIO()
        st = pstats.Stats(str(prof), stream=buf)
        st.sort_stats("tottime").print_stats(top)
        buf.write("\n--- by cumulative time ---\n")
        st.sort_stats("cumulative").print_stats(top)
    print(f"{args.profile} on {path.name}: {info['seconds']:.2f} s under cProfile")
    print(buf.getvalue())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
