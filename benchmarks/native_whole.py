"""Whole processes on the native 1-hour log: the raw StreamReader pass, the audit with core
outputs, and the audit with every output (report.html and audit.rrd too), alternating.

Issue 16's native targets: core ≤ 1.0× the raw pass, HTML + rrd ≤ 1 s more than core.
``python benchmarks/native_whole.py [--rounds N] [--log PATH]``; prints a Markdown table
(wall and peak RSS of each process, from ``os.wait4`` like ``whole.py``) and the load average.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
from pathlib import Path

from whole import RAW, REPO, _load, entry_point, timed4

HERE = Path(__file__).resolve().parent


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--log", type=Path, default=HERE / "data" / "drive_1h.mcap")
    args = ap.parse_args(argv)
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    cli = entry_point(REPO)
    runs: dict[str, list[tuple[float, float]]] = {"raw": [], "core": [], "all": []}
    load0 = _load()
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.rounds):
            for name in runs:
                out = Path(tmp) / name
                if name == "raw":
                    cmd = [sys.executable, "-c", RAW, str(args.log)]
                else:
                    flags = ["--no-html", "--no-rrd"] if name == "core" else []
                    cmd = [sys.executable, "-c", cli, "audit", str(args.log), "-o", str(out)]
                    cmd += [*flags, "--jobs", "1", "--force", "--fail-on", "never", "-q"]
                runs[name].append(timed4(cmd, env, REPO))
    load1 = _load()
    med = {k: statistics.median(w for w, _ in v) for k, v in runs.items()}
    print(f"load average: {load0} (start), {load1} (end); {args.rounds} alternating rounds")
    print("| process | wall per round [s] | median [s] | / raw | peak RSS [MB] |")
    print("|---|---|---|---|---|")
    for k, v in runs.items():
        walls = ", ".join(f"{w:.2f}" for w, _ in v)
        rss = max(r for _, r in v)
        print(f"| {k} | {walls} | {med[k]:.2f} | {med[k] / med['raw']:.2f}× | {rss:.0f} |")
    print(f"HTML + rrd add {med['all'] - med['core']:+.2f} s (median all − median core)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
