"""Fleet throughput: ``erl-audit audit`` over 40 simulated MCAP logs with 1 and 2 workers.

The logs are S0–S9 in both variants with two noise seeds each, written with the native MCAP
writer into a temporary folder. Each run starts from an empty output folder (so nothing is
skipped) and is timed end to end, in-process through ``erl_audit.app.cli.main``: worker start-up,
reading, auditing, writing every output, the fleet tables and the index page (best of
three, after a warm-up run that starts the forkserver once). Then the
τ_safe sweep over the sample fleet (default seeds) is run once and its table printed.

Usage: ``.venv/bin/python benchmarks/fleet_bench.py [--write]``; ``--write`` replaces the
"Fleet" section of ``benchmarks/RESULTS.md`` with the figures.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import re
import tempfile
import time
from pathlib import Path

import pandas as pd

from erl_audit.app import cli
from erl_audit.simulate import SCENARIOS, VARIANTS, default_seed, simulate
from readers.native_mcap import write_mcap

RESULTS = Path(__file__).with_name("RESULTS.md")
N_LOGS = 40
REPEATS = 3  # best of


def make_fleet(folder: Path) -> list[Path]:
    paths = []
    for k in range(2):
        for s in SCENARIOS:
            for v in VARIANTS:
                log = simulate(s, v, seed=default_seed(s) + k)
                p = folder / f"{s}_{v}_seed{k}.mcap"
                write_mcap(log, p)
                paths.append(p)
    assert len(paths) == N_LOGS
    return paths


def timed_audit(src: Path, out: Path, jobs: int, extra: list[str]) -> float:
    args = ["audit", str(src), "-o", str(out), "--jobs", str(jobs), "--force", *extra]
    sink = io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(sink), contextlib.redirect_stderr(sink):
        code = cli.main(args)
    dt = time.perf_counter() - t0
    if code not in (0, 1):
        raise SystemExit(f"audit failed with exit code {code}:\n{sink.getvalue()}")
    return dt


def sweep_table(src: Path, out: Path) -> pd.DataFrame:
    sink = io.StringIO()
    with contextlib.redirect_stdout(sink), contextlib.redirect_stderr(sink):
        cli.main(["sweep", str(src), "--set", "tau_safe=0.30:0.60:0.05", "-o", str(out)])
    return pd.read_parquet(out / "sweep.parquet")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help="update benchmarks/RESULTS.md")
    ns = ap.parse_args()
    lines = [
        "## Fleet",
        "",
        f"`benchmarks/fleet_bench.py`: `erl-audit audit` over {N_LOGS} simulated MCAP logs "
        "(S0–S9 × both variants × 2 seeds, ~0.2 MB and 30 s each), local engine, fresh output "
        f"folder per run, wall time end to end (worker start-up included; best of "
        f"{REPEATS}, after one warm-up run that starts the forkserver). Machine: "
        f"{os.cpu_count()} cores.",
        "",
        "| outputs | workers | wall [s] | logs/s | s/log |",
        "|---|---|---|---|---|",
    ]
    with tempfile.TemporaryDirectory(prefix="erl-fleet-bench-") as tmp:
        root = Path(tmp)
        src = root / "fleet"
        src.mkdir()
        make_fleet(src)
        # warm-up: the forkserver (and its preloaded modules) starts once per process
        timed_audit(src, root / "warmup", 2, ["--no-html", "--no-rrd"])
        for label, extra in (
            ("audit.json + timeline.parquet", ["--no-html", "--no-rrd"]),
            ("+ report.html + audit.rrd (default)", []),
        ):
            for jobs in (1, 2):
                dt = min(
                    timed_audit(src, root / f"out_{jobs}_{len(extra)}_{rep}", jobs, extra)
                    for rep in range(REPEATS)
                )
                row = f"| {label} | {jobs} | {dt:.2f} | {N_LOGS / dt:.1f} | {dt / N_LOGS:.3f} |"
                print(row)
                lines.append(row)
        sample = root / "sample"
        sample.mkdir()
        for s in SCENARIOS:
            for v in VARIANTS:
                write_mcap(simulate(s, v), sample / f"{s}_{v}.mcap")
        df = sweep_table(sample, root / "sweep")
    cols = ["tau_safe", "required", "before_bar", "missed", "late", "spurious"]
    cols += ["hazards_recorded", "hazards_prevented", "energy_delta_kj"]
    print(df[cols].to_string(index=False))
    lines += [
        "",
        "τ_safe sweep over the 20 sample logs (S0–S9 × both variants, default seeds), "
        "`erl-audit sweep --set tau_safe=0.30:0.60:0.05`:",
        "",
        "| τ_safe | required | before bar | missed | late | spurious | hazards recorded | prevented | ΔE [kJ] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in df.itertuples():
        lines.append(
            f"| {r.tau_safe:.2f} | {r.required} | {r.before_bar} | {r.missed} | {r.late} | "
            f"{r.spurious} | {r.hazards_recorded} | {r.hazards_prevented} | {r.energy_delta_kj:.1f} |"
        )
    section = "\n".join(lines) + "\n"
    if ns.write:
        write_section(section)
        print(f"updated {RESULTS}")


def write_section(section: str, notes: str = "") -> None:
    """Replace (or append) the "## Fleet" section of RESULTS.md, keeping the other sections
    and any hand-written text that follows the marker line."""
    text = RESULTS.read_text(encoding="utf-8") if RESULTS.exists() else "# Benchmark results\n"
    marker = "<!-- fleet-bench: hand-written notes below are kept -->"
    pattern = re.compile(r"^## Fleet\n.*?(?=^## |\Z)", re.S | re.M)
    old = pattern.search(text)
    kept = ""
    if old is not None and marker in old.group(0):
        kept = old.group(0).split(marker, 1)[1].rstrip("\n") + "\n"
    body = (section + "\n" + marker + (kept or ("\n" + notes if notes else ""))).rstrip(
        "\n"
    ) + "\n\n"
    text = (
        pattern.sub(lambda _: body, text) if old is not None else text.rstrip("\n") + "\n\n" + body
    )
    RESULTS.write_text(text.rstrip("\n") + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
