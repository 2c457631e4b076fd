"""Whole processes on the native 1-hour log: the raw StreamReader pass, the audit with core
outputs, and the audit with every output (report.html and audit.rrd too), alternating.

Issue 16's native targets: core ≤ 1.0× the raw pass, HTML + rrd ≤ 1 s more than core.
``python benchmarks/native_whole.py [--rounds N] [--log PATH] [--before REF]``; prints a
Markdown table (wall, CPU and peak RSS of each process, from ``os.wait4`` like ``whole.py``;
the CPU includes the forked .rrd writer) and the load average. With ``--before``, the two
audits of git ``REF`` run in the same rounds.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
from pathlib import Path

from whole import RAW, REPO, _load, entry_point, timed_cpu, tree_at

HERE = Path(__file__).resolve().parent


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--log", type=Path, default=HERE / "data" / "drive_1h.mcap")
    ap.add_argument("--before", help="also the audits of the tree at this git ref")
    args = ap.parse_args(argv)
    runs: dict[str, list[tuple[float, float, float]]] = {"raw": [], "core": [], "all": []}
    load0 = _load()
    with tempfile.TemporaryDirectory() as tmp_s:
        tmp = Path(tmp_s)
        trees = {"": REPO}
        if args.before:
            trees[" before"] = tree_at(args.before, tmp)
            runs |= {"core before": [], "all before": []}
        for _ in range(args.rounds):
            for name in runs:
                out = tmp / name.replace(" ", "_")
                if name == "raw":
                    cmd, tree = [sys.executable, "-c", RAW, str(args.log)], REPO
                else:
                    kind, _, which = name.partition(" ")
                    tree = trees[f" {which}" if which else ""]
                    flags = ["--no-html", "--no-rrd"] if kind == "core" else []
                    cmd = [sys.executable, "-c", entry_point(tree), "audit", str(args.log)]
                    cmd += ["-o", str(out), *flags, "--jobs", "1", "--force"]
                    cmd += ["--fail-on", "never", "-q"]
                env = {**os.environ, "PYTHONPATH": str(tree)}
                # a neutral working directory: ``python -c`` puts it first on sys.path
                runs[name].append(timed_cpu(cmd, env, tmp))
    load1 = _load()
    med = {k: statistics.median(w for w, _, _ in v) for k, v in runs.items()}
    print(f"load average: {load0} (start), {load1} (end); {args.rounds} alternating rounds")
    print(
        "| process | wall per round [s] | CPU per round [s] | median wall [s] | / raw | peak RSS [MB] |"
    )
    print("|---|---|---|---|---|---|")
    for k, v in runs.items():
        walls = ", ".join(f"{w:.2f}" for w, _, _ in v)
        cpus = ", ".join(f"{c:.2f}" for _, _, c in v)
        rss = max(r for _, r, _ in v)
        print(f"| {k} | {walls} | {cpus} | {med[k]:.2f} | {med[k] / med['raw']:.2f}× | {rss:.0f} |")
    for which in ("", " before"):
        if f"all{which}" in med:
            add = med[f"all{which}"] - med[f"core{which}"]
            print(f"HTML + rrd add{which}: {add:+.2f} s (median all − median core)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
