"""Fleet throughput: ``erl-audit audit`` over 40 simulated MCAP logs with 1 and 2 workers.

The logs are S0–S9 in both variants with two noise seeds each, written with the native MCAP
writer into a temporary folder. Each run starts from an empty output folder (so nothing is
skipped) and is timed end to end, in-process through ``erl_audit.app.cli.main``: worker start-up,
reading, auditing, writing every output, the fleet tables and the index page (best of
three, after a warm-up run that starts the forkserver once). Then the
τ_safe sweep over the sample fleet (default seeds) is run once and its table printed.

Usage: ``.venv/bin/python benchmarks/fleet_bench.py [--write]``; ``--write`` replaces the
"Fleet" section of ``benchmarks/RESULTS.md`` with the figures.

``--whole [--rounds N]`` times whole ``erl-audit audit -j 1`` and ``-j 2`` processes instead
(default outputs, a fresh output folder each, the two alternating N times; with
``--start-methods fork,forkserver`` each method in turn) through ``benchmarks/fleet_trace.py``,
which timestamps the driver's phases and each job, and prints per run: wall, the CPU of the
driver and of each worker, the load average, the serial critical path (from the start to the
first job, and from the last job to the exit: what a second worker cannot shorten) and an
idle-machine estimate (the driver's CPU outside the pool + the workers' start-up + the
workers' CPU / N), whose ratio -j1 / -j2 is the scaling a quiet 2-core machine would show.
``--before REF`` adds the code of a git ref (``before`` rows). Outputs of -j 1 and -j 2 are
compared (audit.json, report.html without their generation time; the Parquet files byte for
byte). The children may write bytecode (``.pyc`` files compiled once, as after ``pip
install``).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from erl_audit.app import cli
from erl_audit.simulate import SCENARIOS, VARIANTS, default_seed, simulate
from readers.native_mcap import write_mcap

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
RESULTS = HERE / "RESULTS.md"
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


@dataclass
class Traced:
    """One whole-process fleet run, from ``benchmarks/fleet_trace.py``'s events."""

    jobs: int
    method: str
    wall_s: float
    load: str
    driver_cpu_s: float
    worker_cpu_s: list[float]
    serial_s: float  # spawn -> first job start, plus last job end -> exit (wall)
    serial_cpu_s: float  # the driver's CPU before the first job and after the last
    preload_s: float  # the executor's creation (the driver's preload when it forks)
    startup_s: float  # executor created -> first job start (worker start-up)

    @property
    def idle_estimate_s(self) -> float:
        """Wall time on an idle machine: the serial path (its CPU, as nothing else runs then,
        plus the workers' start-up), then the workers' CPU shared evenly among them (under
        load one worker can get more of the logs than the other; on an idle machine the
        longest-first order ends them within a log of each other)."""
        return self.serial_cpu_s + self.startup_s + sum(self.worker_cpu_s) / self.jobs


def _load() -> str:
    with open("/proc/loadavg", encoding="ascii") as fh:
        return " ".join(fh.read().split()[:3])


def traced_run(
    src: Path, out: Path, jobs: int, method: str, trace: Path, tree: Path | None = None
) -> Traced:
    """``erl-audit audit SRC -o OUT -j JOBS --force`` as a whole process, with its events;
    ``method`` ``before`` runs the code of ``tree`` (an extracted git ref) instead."""
    from whole import timed4

    trace.unlink(missing_ok=True)
    env = dict(os.environ, ERL_FLEET_TRACE=str(trace))
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    if tree is not None:
        env["PYTHONPATH"] = str(tree)
    elif method:
        env["ERL_FLEET_START"] = method
    cmd = [sys.executable, str(HERE / "fleet_trace.py"), "audit", str(src), "-o", str(out)]
    cmd += ["--jobs", str(jobs), "--force", "-q"]
    load = _load()
    t_spawn = time.time()
    wall, _ = timed4(cmd, env, HERE.parent)
    ev = [json.loads(line) for line in trace.read_text(encoding="utf-8").splitlines()]
    driver = ev[0]["pid"]
    at = {e["what"]: e for e in ev if e["pid"] == driver}
    jobs0 = [e for e in ev if e["what"] == "job0"]
    jobs1 = [e for e in ev if e["what"] == "job1"]
    first = min(e["t"] for e in jobs0)
    last = max(e["t"] for e in jobs1)
    workers = {e["pid"] for e in jobs1}
    worker_cpu = [max(e["cpu"] for e in jobs1 if e["pid"] == p) for p in sorted(workers)]
    # driver CPU outside the pool: up to the executor's creation, and after the fleet run
    serial_cpu = at["executor1"]["cpu"] + (at["end"]["cpu"] - at["fleet1"]["cpu"])
    return Traced(
        jobs=jobs,
        method=method or "default",
        wall_s=wall,
        load=load,
        driver_cpu_s=at["end"]["cpu"],
        worker_cpu_s=worker_cpu,
        serial_s=(first - t_spawn) + (t_spawn + wall - last),
        serial_cpu_s=serial_cpu,
        preload_s=at["executor1"]["t"] - at["executor0"]["t"],
        startup_s=first - at["executor1"]["t"],
    )


def same_outputs(a: Path, b: Path) -> list[str]:
    """The outputs of fleet runs ``a`` and ``b`` that differ (beyond the generation time)."""
    stamp = re.compile(rb"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\+00:00")
    differ = []
    for f in sorted(a.glob("*/*")):
        if f.name in ("audit.rrd", "job.json"):  # rrd: rerun's chunk ids; job: the hashes
            continue
        g = b / f.relative_to(a)
        x, y = f.read_bytes(), g.read_bytes() if g.is_file() else b""
        if f.suffix in (".json", ".html"):
            x, y = stamp.sub(b"", x), stamp.sub(b"", y)
        if x != y:
            differ.append(str(f.relative_to(a)))
    return differ


LONG_LOGS, LONG_S = 12, 600.0  # --fleet long: twelve 10-minute drives


def make_long_fleet(folder: Path) -> list[Path]:
    """Twelve 10-minute native drives (``generate.drive_log``, seeds 1-12): a fleet whose
    logs carry more work each than the 30-second sample logs."""
    import generate

    paths = []
    for k in range(1, LONG_LOGS + 1):
        paths.append(
            generate.write_native(
                generate.drive_log(LONG_S, seed=k), folder / f"drive_{k:02d}.mcap"
            )
        )
    return paths


def whole(
    rounds: int, methods: list[str], before: str | None = None, fleet: str = "sample"
) -> list[str]:
    from whole import tree_at

    what = (
        f"the {N_LOGS} sample logs"
        if fleet == "sample"
        else f"{LONG_LOGS} drives of {LONG_S / 60:.0f} min"
    )
    lines = [
        f"Whole `erl-audit audit -j N --force` processes over {what}, default "
        f"outputs, alternating, {rounds} round(s); CPU from getrusage in each process; "
        "serial = spawn → first job + last job → exit (wall); idle estimate = driver CPU "
        "outside the pool + worker start-up + the workers' CPU / N.",
        "",
        "| start | -j | wall [s] | load (1/5/15) | driver CPU | workers' CPU | executor [s] "
        "| start-up [s] | serial wall [s] | serial CPU [s] | idle estimate [s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    runs: list[Traced] = []
    with tempfile.TemporaryDirectory(prefix="erl-fleet-whole-") as tmp:
        root = Path(tmp)
        src = root / "fleet"
        src.mkdir()
        (make_fleet if fleet == "sample" else make_long_fleet)(src)
        tree = None
        if before:
            tree = tree_at(before, root)
            methods = [*methods, "before"]
        for code in (HERE.parent, *([tree] if tree else [])):
            packages = [str(code / p) for p in ("erl_audit", "readers", "reports")]
            subprocess.run([sys.executable, "-m", "compileall", "-q", *packages], check=True)
        for rep in range(rounds):
            for method in methods:
                for jobs in (1, 2):
                    out = root / f"out_{method}_{jobs}"
                    shutil.rmtree(out, ignore_errors=True)
                    trace = root / "trace.jsonl"
                    at = tree if method == "before" else None
                    r = traced_run(src, out, jobs, method, trace, at)
                    runs.append(r)
                    row = (
                        f"| {r.method} | {jobs} | {r.wall_s:.2f} | {r.load} | "
                        f"{r.driver_cpu_s:.2f} | {' + '.join(f'{c:.2f}' for c in r.worker_cpu_s)} "
                        f"| {r.preload_s:.2f} | {r.startup_s:.2f} | {r.serial_s:.2f} | "
                        f"{r.serial_cpu_s:.2f} | {r.idle_estimate_s:.2f} |"
                    )
                    print(row, flush=True)
                    lines.append(row)
            if rep == 0:
                for method in methods:
                    bad = same_outputs(root / f"out_{method}_1", root / f"out_{method}_2")
                    lines.append("")
                    lines.append(
                        f"{method}: outputs of -j 1 and -j 2 "
                        + ("identical" if not bad else f"**differ**: {', '.join(bad[:5])}")
                        + " (audit.json and report.html without their generation time, "
                        "the Parquet files byte for byte; audit.rrd not compared: rerun "
                        "gives every chunk a fresh id)"
                    )
                    lines.append("")
    lines.append("")
    for method in methods:
        mine = [r for r in runs if r.method == (method or "default")]
        one = statistics.median(r.wall_s for r in mine if r.jobs == 1)
        two = statistics.median(r.wall_s for r in mine if r.jobs == 2)
        e1 = statistics.median(r.idle_estimate_s for r in mine if r.jobs == 1)
        e2 = statistics.median(r.idle_estimate_s for r in mine if r.jobs == 2)
        lines.append(
            f"- {method or 'default'}: -j 1 / -j 2 wall (medians) {one / two:.2f}×; "
            f"idle-machine estimate {e1 / e2:.2f}× (target ≥ 1.7×)"
        )
    for line in lines[-len(methods) :]:
        print(line)
    return lines


def sweep_table(src: Path, out: Path) -> pd.DataFrame:
    sink = io.StringIO()
    with contextlib.redirect_stdout(sink), contextlib.redirect_stderr(sink):
        cli.main(["sweep", str(src), "--set", "tau_safe=0.30:0.60:0.05", "-o", str(out)])
    return pd.read_parquet(out / "sweep.parquet")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help="update benchmarks/RESULTS.md")
    ap.add_argument("--whole", action="store_true", help="time whole processes, with traces")
    ap.add_argument("--rounds", type=int, default=2, help="--whole: alternating rounds")
    ap.add_argument(
        "--start-methods",
        default="",
        help="--whole: comma-separated start methods to compare (default: the executor's)",
    )
    ap.add_argument("--before", help="--whole: also the code at this git ref ('before')")
    ap.add_argument(
        "--fleet",
        choices=("sample", "long"),
        default="sample",
        help="--whole: the 40 sample logs, or twelve 10-minute drives",
    )
    ns = ap.parse_args()
    if ns.whole:
        print("\n".join(whole(ns.rounds, ns.start_methods.split(","), ns.before, ns.fleet)))
        return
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
