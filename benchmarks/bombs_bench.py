"""Peak RSS and time of reading hostile MCAP files (issue 13, item 4), before and after.

Files (built in a temporary folder, kilobytes to a few MB on disk; tests/hostile_inputs.py):

- ``zstd_2g``: a good native MCAP with one extra chunk of 2 GiB of zeros in one zstd frame
  (content size in its header), declaring its 2 GiB honestly;
- ``lz4_1000``: the same with an lz4 chunk declaring 1,000 bytes that inflates to 1 GiB;
- ``good``: the good file alone (the cost of the interpreter, imports and a real read);
- ``drive_1h`` (``--drive``): the native 1-hour drive of benchmarks/generate.py (the cost of
  the bounded decompression on an honest file);
- ``blob_2g_mixed`` (``--blob``): generate.py's ``heavy_mixed.mcap``, the drive plus 2 GB of
  1 MiB blobs sharing its chunks, so that every chunk is read and inflated.

Each file is read by ``readers.open_log`` in a fresh interpreter per code version: the tree
at ``--before`` (a git ref, extracted with ``git archive`` into a temporary folder) and this
working tree. Reported: wall time of the read, peak RSS (``ru_maxrss``) and what the reader
said. The section between the markers of RESULTS.md is replaced; the rest is kept.

Usage: ``PYTHONPATH=. python benchmarks/bombs_bench.py [--before REF] [--drive] [--blob]
[--no-write]``
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tarfile
import tempfile
from io import BytesIO
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(REPO))
RESULTS = HERE / "RESULTS.md"
BEGIN = "<!-- benchmarks/bombs_bench.py: begin (generated; other sections are kept) -->"
END = "<!-- benchmarks/bombs_bench.py: end -->"
MIB = 1 << 20
T0 = 1_700_000_000_000_000_000

_CHILD = """
import json, sys, time
from pathlib import Path
import readers
t = time.perf_counter()
try:
    log = readers.open_log(Path(sys.argv[1]))
    lost = [q.detail for q in log.quality if q.kind == "corruption"]
    said = ("read; " + lost[0].split(":", 1)[1].split("(", 1)[0].strip()) if lost else "read"
except Exception as err:
    said = f"{type(err).__name__}: {err}"
dt = time.perf_counter() - t
print(json.dumps({"s": dt, "said": said}))
"""


def build(tmp: Path, drive: bool, blob: bool = False) -> dict[str, Path]:
    from readers.native_mcap import write_mcap
    from tests.hostile_inputs import chunk_record, lz4_zeros, splice_bomb, zstd_zeros
    from tests.readers.conftest import make_log

    good = write_mcap(make_log(), tmp / "good.mcap", chunk_size=16 * 1024)
    files = {"good": good}
    zstd = chunk_record("zstd", zstd_zeros(2048 * MIB, content_size=True), 2048 * MIB, T0, T0)
    files["zstd_2g"] = splice_bomb(good, tmp / "zstd_2g.mcap", zstd)
    lz4 = chunk_record("lz4", lz4_zeros(1024 * MIB), 1000, T0, T0)
    files["lz4_1000"] = splice_bomb(good, tmp / "lz4_1000.mcap", lz4)
    if blob:  # cached in benchmarks/data by generate.py (about 4 GB the first time)
        import generate

        ds = generate.ensure()
        files["drive_1h"] = ds.native
        files["blob_2g_mixed"] = ds.heavy_mixed
    elif drive:
        import generate

        files["drive_1h"] = generate.write_native(generate.drive_log(3600.0), tmp / "d.mcap")
    return files


def extract(ref: str, dest: Path) -> Path:
    data = subprocess.run(["git", "archive", ref], cwd=REPO, capture_output=True, check=True).stdout
    with tarfile.open(fileobj=BytesIO(data)) as tar:
        tar.extractall(dest, filter="data")
    return dest


def measure(tree: Path, path: Path) -> dict[str, object]:
    """Read ``path`` with the code of ``tree`` in a fresh interpreter (cwd ``tree``, so that
    its packages are the ones imported); its time, peak RSS (VmHWM) and what it said."""
    from tests.hostile_inputs import _REPORT

    proc = subprocess.run(
        [sys.executable, "-c", _CHILD + _REPORT, str(path)],
        capture_output=True,
        text=True,
        cwd=tree,
        env={"PYTHONPATH": str(tree), "PATH": "/usr/bin:/bin"},
        check=False,
        timeout=900,
    )
    if proc.returncode != 0:  # killed (out of memory) or a crash in the child
        return {"s": float("nan"), "rss_mb": float("nan"), "said": f"exit {proc.returncode}"}
    *_, result, peak = proc.stdout.strip().splitlines()
    out: dict[str, object] = json.loads(result)
    out["rss_mb"] = int(peak.split()[1]) / 1024
    return out


def markdown(rows: list[tuple[str, int, str, dict[str, object]]], ref: str) -> str:
    lines = [
        BEGIN,
        "## Hostile inputs: decompression bombs (benchmarks/bombs_bench.py)",
        "",
        f"`readers.open_log` in a fresh interpreter per file and code version (before: `{ref}`,"
        " after: this tree); peak RSS is the child's VmHWM (imports included: the `good` row is"
        " the floor; mapped file pages count, so a file read whole shows its size). Before, the"
        " zstd bomb is inflated to 2 GiB and its zeros walked as records; the lz4 one inflated"
        " whole, then size-checked. Machine: 2 cores, shared (times ±30 %).",
        "",
        "| file | on disk | code | read [s] | peak RSS [MB] | what the reader said |",
        "|---|---|---|---|---|---|",
    ]
    for name, size, code, m in rows:
        said = str(m["said"]).replace("|", "/")[:110]
        lines.append(
            f"| {name} | {size / 1024:,.0f} KB | {code} | {float(m['s']):.2f} "  # type: ignore[arg-type]
            f"| {float(m['rss_mb']):,.0f} | {said} |"  # type: ignore[arg-type]
        )
    lines += ["", END]
    return "\n".join(lines) + "\n"


def write_results(text: str, path: Path = RESULTS) -> None:
    from whole import replace_section

    replace_section(text, BEGIN, END, path)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--before", default="ec91c49", help="git ref of the code before")
    ap.add_argument("--drive", action="store_true", help="also the 1-hour native drive")
    ap.add_argument(
        "--blob", action="store_true", help="also heavy_mixed.mcap, the 2 GB blob log (cached)"
    )
    ap.add_argument("--no-write", action="store_true", help="print only, keep RESULTS.md")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(HERE))
    with tempfile.TemporaryDirectory() as tmp_s:
        tmp = Path(tmp_s)
        files = build(tmp, args.drive, args.blob)
        before = extract(args.before, tmp / "before")
        rows = []
        for name, path in files.items():
            for code, tree in (("before", before), ("after", REPO)):
                m = measure(tree, path)
                rows.append((name, path.stat().st_size, code, m))
                print(name, code, m, flush=True)
    text = markdown(rows, args.before)
    print(text)
    if not args.no_write:
        write_results(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
