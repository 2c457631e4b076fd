"""Whole-process timings (start-up and imports included) on the foreign 1-hour log.

``benchmarks/run.py --whole`` runs, alternating in one session on the same machine:

- ``raw``: a bare ``python -c`` that iterates ``mcap.stream_reader.StreamReader`` records
  (nothing decoded): the floor of any MCAP tool;
- ``audit``: the ``erl-audit`` console script (the ``[project.scripts]`` entry of
  pyproject.toml, run as ``python -c``), ``audit LOG --mapping M --route R --no-html
  --no-rrd --jobs 1 --force``: core outputs only;
- ``naive``: the harness's naive script (``run.py --child naive``: mcap_ros2 + json
  decoding of every message into pandas frames per topic);
- with ``--before REF``: ``audit`` of the whole tree at git ``REF`` (extracted with
  ``git archive``), whose ``audit.json`` must equal the current one.

Each process is timed from spawn to exit (``os.wait4``: wall time and its peak RSS). The
load average is recorded at the start and the end: the 2 cores are shared.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
RESULTS = HERE / "RESULTS.md"
BEGIN = "<!-- benchmarks/run.py --whole: begin (generated; other sections are kept) -->"
END = "<!-- benchmarks/run.py --whole: end -->"

RAW = (
    "import sys\n"
    "from mcap.stream_reader import StreamReader\n"
    "n = 0\n"
    "with open(sys.argv[1], 'rb') as fh:\n"
    "    for _ in StreamReader(fh).records:\n"
    "        n += 1\n"
    "print(n)\n"
)


def entry_point(repo: Path) -> str:
    """``python -c`` code that runs the erl-audit console script of ``repo``'s pyproject."""
    meta = tomllib.loads((repo / "pyproject.toml").read_text(encoding="utf-8"))
    target = meta["project"]["scripts"]["erl-audit"]
    module, func = target.split(":")
    return f"import sys; from {module} import {func}; sys.exit({func}())"


@dataclass
class Runs:
    name: str
    wall_s: list[float] = field(default_factory=list)
    rss_mb: list[float] = field(default_factory=list)

    @property
    def median(self) -> float:
        return statistics.median(self.wall_s) if self.wall_s else float("nan")


def timed4(cmd: list[str], env: dict[str, str], cwd: Path) -> tuple[float, float]:
    """(wall seconds, peak RSS MB) of one whole process, via os.wait4."""
    wall, rss, _ = timed_cpu(cmd, env, cwd)
    return wall, rss


def timed_cpu(cmd: list[str], env: dict[str, str], cwd: Path) -> tuple[float, float, float]:
    """(wall seconds, peak RSS MB, CPU seconds) of one whole process, via os.wait4: the CPU
    is user + sys of the process and of the children it waited for (a forked .rrd writer)."""
    with tempfile.TemporaryFile() as errf:
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, env=env, cwd=cwd, stdout=subprocess.DEVNULL, stderr=errf)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        if proc.returncode not in (0, 1):
            errf.seek(0)
            tail = errf.read().decode(errors="replace").strip()[-400:]
            raise RuntimeError(f"{' '.join(cmd[:4])} failed ({proc.returncode}): {tail}")
    return wall, usage.ru_maxrss / 1024.0, usage.ru_utime + usage.ru_stime


def tree_at(ref: str, tmp: Path) -> Path:
    """The source tree of git ``ref`` extracted under ``tmp`` (or ``ref`` itself when it
    names an extracted tree): what ``--before`` runs."""
    if Path(ref).is_dir():
        return Path(ref).resolve()
    tree = tmp / "before"
    tree.mkdir()
    archive = subprocess.run(["git", "archive", ref], cwd=REPO, capture_output=True, check=True)
    subprocess.run(["tar", "-x", "-C", str(tree)], input=archive.stdout, check=True)
    return tree


def _load() -> str:
    with open("/proc/loadavg", encoding="ascii") as fh:
        return " ".join(fh.read().split()[:3])


def main(args: argparse.Namespace) -> int:
    import generate
    from run import audit_json_hash

    # generate (or reuse) the logs in a child process: generating here would grow this
    # process to GBs, and Linux children inherit their parent's peak RSS (ru_maxrss) at
    # fork, which made every timed child report this process's peak
    gen = [sys.executable, str(HERE / "generate.py"), "--data", str(args.data), "--no-heavy"]
    subprocess.run([*gen, *(["--small"] if args.small else [])], check=True)
    ds = generate.ensure(args.data, small=args.small, heavy=False, foreign=True)
    log = ds.foreign
    assert log is not None
    mapping, route = ds.foreign_options()
    py = sys.executable
    with tempfile.TemporaryDirectory(prefix="erl-whole-") as tmp_s:
        tmp = Path(tmp_s)
        envs: dict[str, dict[str, str]] = {}
        trees: dict[str, Path] = {"audit": REPO}
        if args.before:
            trees["audit_before"] = tree_at(args.before, tmp)
        for name, tree in trees.items():
            env = dict(os.environ)
            env["PYTHONPATH"] = str(tree)
            envs[name] = env

        def audit_cmd(name: str) -> list[str]:
            out = tmp / f"out-{name}"
            return [
                py,
                "-c",
                entry_point(trees[name]),
                "audit",
                str(log),
                "--mapping",
                str(mapping),
                "--route",
                str(route),
                "--no-html",
                "--no-rrd",
                "--jobs",
                "1",
                "--force",
                "--fail-on",
                "never",
                "-o",
                str(out),
            ]

        # run from a neutral folder: ``python -c`` puts the working directory first on
        # sys.path, ahead of PYTHONPATH, so running from the repo would shadow "before"
        cwd = tmp
        cmds: dict[str, tuple[list[str], dict[str, str], Path]] = {
            "raw": ([py, "-c", RAW, str(log)], dict(os.environ), cwd),
            "audit": (audit_cmd("audit"), envs["audit"], cwd),
            "naive": (
                [py, str(HERE / "run.py"), "--child", "naive", str(log), "--out", str(tmp)],
                envs["audit"],
                cwd,
            ),
        }
        if "audit_before" in trees:
            cmds["audit_before"] = (audit_cmd("audit_before"), envs["audit_before"], cwd)
        runs = {k: Runs(k) for k in cmds}
        load0 = _load()
        print(f"foreign log {log.name} ({log.stat().st_size / 1e6:.1f} MB), load {load0}")
        order = ["raw", "audit"]
        for r in range(args.rounds):
            plan = list(order)
            if r < args.naive_rounds:
                plan.append("naive")
            if "audit_before" in cmds and r == 0:
                plan.append("audit_before")
            for k in plan if r % 2 == 0 else plan[::-1]:
                cmd, env, cwd = cmds[k]
                wall, rss = timed4(cmd, env, cwd)
                runs[k].wall_s.append(wall)
                runs[k].rss_mb.append(rss)
                print(f"  round {r} {k:13s} {wall:7.2f} s  peak RSS {rss:6.0f} MB  load {_load()}")
        load1 = _load()
        hashes: dict[str, str] = {}
        for name in trees:
            found = sorted((tmp / f"out-{name}").rglob("audit.json"))
            if found:
                hashes[name] = audit_json_hash(found[0])
        text = markdown(runs, load0, load1, hashes, args, log)
    print(text)
    if not args.small:
        write_section(text)
        print(f"wrote {RESULTS}")
    identical = len(set(hashes.values())) <= 1
    return 0 if identical else 1


def markdown(
    runs: dict[str, Runs],
    load0: str,
    load1: str,
    hashes: dict[str, str],
    args: argparse.Namespace,
    log: Path,
) -> str:
    raw = runs["raw"].median
    lines = [
        BEGIN,
        "## Whole processes on the foreign 1-hour log (benchmarks/run.py --whole)",
        "",
        f"Generated on {time.strftime('%Y-%m-%d %H:%M')}: `{log.name}` "
        f"({log.stat().st_size / 1e6:.0f} MB; ROS 2 CDR NavSatFix / Odometry / "
        "PoseWithCovarianceStamped, foxglove LocationFix JSON, ODE SPaT JSON at 10 Hz, JSON "
        f"side channels through a mapping, a {generate_vertices()}-vertex curvy GeoJSON "
        "route; see benchmarks/generate.py). Each figure is a whole process from spawn to "
        f"exit (imports included), median of the runs, alternating in one session "
        f"({args.rounds} rounds; the naive script {args.naive_rounds}×). Load average "
        f"{load0} at the start, {load1} at the end (2 cores, shared).",
        "",
        "| process | runs | wall (median) | min | peak RSS | / raw StreamReader |",
        "|---|---|---|---|---|---|",
    ]
    label = {
        "raw": "raw StreamReader pass",
        "audit": "erl-audit audit (core outputs)",
        "audit_before": f"erl-audit audit at {args.before} (before)",
        "naive": "naive mcap_ros2 + json + pandas script",
    }
    for k, r in runs.items():
        if not r.wall_s:
            continue
        lines.append(
            f"| {label[k]} | {len(r.wall_s)} | {r.median:.2f} s | {min(r.wall_s):.2f} s | "
            f"{max(r.rss_mb):.0f} MB | {r.median / raw:.2f}× |"
        )
    a, n = runs["audit"].median, runs["naive"].median
    lines += [
        "",
        "| target | measured | |",
        "|---|---|---|",
        f"| audit ≤ 1.5× raw StreamReader | {a / raw:.2f}× | {'met' if a / raw <= 1.5 else '**missed**'} |",
        f"| audit ≥ 5× faster than the naive script | {n / a:.1f}× | {'met' if n / a >= 5 else '**missed**'} |",
        f"| audit peak RSS < 300 MB | {max(runs['audit'].rss_mb):.0f} MB | "
        f"{'met' if max(runs['audit'].rss_mb) < 300 else '**missed**'} |",
    ]
    if "audit_before" in runs and runs["audit_before"].wall_s:
        b = runs["audit_before"].median
        lines.append(f"| speed-up against {args.before} | {b / a:.1f}× | |")
    if hashes:
        same = len(set(hashes.values())) == 1
        lines += [
            "",
            "audit.json (without generated_at): "
            + ", ".join(f"{k} {v[:16]}…" for k, v in hashes.items())
            + (" — identical" if same and len(hashes) > 1 else "")
            + ("" if same else " — **DIFFER**"),
        ]
    lines.append(END)
    return "\n".join(lines) + "\n"


def generate_vertices() -> str:
    import generate

    return f"{generate.FOREIGN_VERTICES:,}"


def replace_section(text: str, begin: str, end: str, path: Path = RESULTS) -> None:
    """Put ``text`` (a generated section that starts with the marker line ``begin`` and
    ends with ``end``) in place of that section of ``path``, or append it the first time;
    everything else in the file is kept. Every harness writes its RESULTS.md section so."""
    old = path.read_text(encoding="utf-8") if path.exists() else "# Benchmark results\n"
    if begin in old and end in old:
        head, rest = old.split(begin, 1)
        _, tail = rest.split(end, 1)
        new = head + text.rstrip("\n") + tail
    else:
        new = old.rstrip("\n") + "\n\n" + text
    path.write_text(new, encoding="utf-8")


def write_section(text: str, path: Path = RESULTS) -> None:
    """Replace this section of RESULTS.md (appended the first time), keeping the rest."""
    replace_section(text, BEGIN, END, path)
