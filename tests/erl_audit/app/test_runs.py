"""Runs that collide, are interrupted or find their previous outputs damaged (issue 13,
items 1, 2, 3 and 9): small simulated logs in tmp_path, the CLI in-process or as a child
process (for the lock, Ctrl-C and kill -9, which need a second process)."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pandas as pd
import pytest

from erl_audit.app import cli, executors, fleet, outdir
from erl_audit.app.exit_codes import (
    EXIT_FINDINGS,
    EXIT_INCOMPLETE,
    EXIT_INPUT,
    EXIT_INTERRUPTED,
    EXIT_OK,
)
from erl_audit.app.pipeline import AuditOptions, process_log
from erl_audit.simulate import simulate
from readers.native_mcap import write_mcap

pytestmark = pytest.mark.slow  # integration: the CLI (runs, interrupts, viewer) end to end

ROOT = Path(__file__).resolve().parents[3]
CLI = "import sys; from erl_audit.app.cli import main; sys.exit(main())"
SCENARIOS = ("S0", "S1", "S2", "S4", "S5", "S6", "S7", "S8", "S9", "S3")


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(ROOT)}


def _cli_process(*args: str, new_session: bool = False) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-c", CLI, *args],
        env=_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=new_session,
    )


@pytest.fixture(scope="module")
def ten_logs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Ten logs with distinct log ids (S0..S9 eco_only); only S3 has a critical finding."""
    d = tmp_path_factory.mktemp("ten")
    for s in SCENARIOS:
        write_mcap(simulate(s, "erl_gated" if s != "S3" else "eco_only"), d / f"{s}.mcap")
    return d


@pytest.fixture
def two_logs(ten_logs: Path, tmp_path: Path) -> Path:
    d = tmp_path / "src"
    d.mkdir()
    for name in ("S0.mcap", "S5.mcap"):
        (d / name).write_bytes((ten_logs / name).read_bytes())
    return d


def _wait_for(cond: object, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if callable(cond) and cond():
            return
        time.sleep(0.02)
    raise AssertionError("timed out")


def _log_folders(out: Path) -> list[str]:
    return sorted(p.name for p in out.iterdir() if p.is_dir() and not p.name.startswith("."))


def _statuses(out: Path) -> dict[str, str]:
    df = pd.read_parquet(out / "logs.parquet")
    return dict(zip(df.log_key, df.status, strict=True))


# --------------------------------------------------------------------------- item 1: lock


@pytest.fixture
def held_lock(tmp_path: Path) -> Iterator[Path]:
    """Another process holds an exclusive flock on OUT/.erl-audit.lock."""
    out = tmp_path / "out"
    out.mkdir()
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import fcntl, os, sys, time\n"
            "fd = os.open(sys.argv[1], os.O_RDWR | os.O_CREAT)\n"
            "fcntl.flock(fd, fcntl.LOCK_EX)\n"
            "print('locked', flush=True)\n"
            "time.sleep(120)\n",
            str(out / ".erl-audit.lock"),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout is not None and holder.stdout.readline() == "locked\n"
        yield out
    finally:
        holder.kill()
        holder.communicate()


def test_second_run_on_a_locked_folder_is_refused(
    held_lock: Path, two_logs: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = held_lock
    code = cli.main(["audit", str(two_logs), "-o", str(out), "--no-rrd", "--no-html"])
    err = capsys.readouterr().err
    assert code == EXIT_INPUT
    assert err.startswith("error: Another erl-audit run is writing to the output folder")
    assert err.count("\n") == 1 and "Traceback" not in err
    assert sorted(p.name for p in out.iterdir()) == [".erl-audit.lock"]  # nothing touched


def test_concurrent_runs_one_refused_the_other_complete(
    ten_logs: Path, two_logs: Path, tmp_path: Path
) -> None:
    """The reproduction: two runs on one output folder. The second is refused while the
    first (ten logs, so that it is still running) holds the lock; the first finishes with
    every indexed folder present."""
    out = tmp_path / "out"
    first = _cli_process("audit", str(ten_logs), "-o", str(out), "--no-rrd", "--jobs", "1")
    _wait_for(lambda: out.is_dir() and any(out.glob(".staging-*")))
    second = subprocess.run(
        [sys.executable, "-c", CLI, "audit", str(two_logs), "-o", str(out), "--no-rrd"],
        env=_env(),
        capture_output=True,
        text=True,
        timeout=120,
    )
    _, err1 = first.communicate(timeout=300)
    assert second.returncode == EXIT_INPUT, second.stderr
    assert "Another erl-audit run is writing" in second.stderr
    assert first.returncode == EXIT_FINDINGS, err1  # S3 eco_only: critical
    assert _log_folders(out) == sorted(simulate_key(f"{s}.mcap") for s in SCENARIOS)
    page = (out / "index.html").read_text(encoding="utf-8")
    for key in _log_folders(out):
        assert f'href="{key}/report.html"' in page and (out / key / "report.html").is_file()
    assert not list(out.glob(".staging*"))


def test_stale_staging_of_a_killed_run_is_removed(two_logs: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    for stale in (".staging-dead", ".staging"):
        (out / stale / "000000" / "x").mkdir(parents=True)
    assert cli.main(["audit", str(two_logs), "-o", str(out), "--no-rrd", "--no-html"]) == EXIT_OK
    assert sorted(p.name for p in out.iterdir() if p.name.startswith(".")) == [".erl-audit.lock"]


def test_runs_get_their_own_staging_folder(tmp_path: Path) -> None:
    out = outdir.prepare_out_dir(tmp_path / "out")
    with outdir.locked_run(out) as first:
        assert first.parent == out and first.name.startswith(".staging-")
    with outdir.locked_run(out) as second:
        assert second != first and second.is_dir()
    assert not first.exists() and not second.exists()


def test_atomic_target_keeps_the_old_file_on_failure(tmp_path: Path) -> None:
    f = tmp_path / "index.html"
    f.write_text("old", encoding="utf-8")

    def half_then_fail(p: Path) -> None:
        p.write_text("new but cut", encoding="utf-8")
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        outdir.write_atomic(f, half_then_fail)
    assert f.read_text(encoding="utf-8") == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["index.html"]  # no temporary left
    outdir.write_text_atomic(f, "new")
    assert f.read_text(encoding="utf-8") == "new"
    assert [p.name for p in tmp_path.iterdir()] == ["index.html"]


def test_replace_folder_swaps_whole_folders(tmp_path: Path) -> None:
    new, target, trash = tmp_path / "new", tmp_path / "target", tmp_path / "trash"
    for d in (new, target, trash):
        d.mkdir()
    (target / "old_only.txt").write_text("1", encoding="utf-8")
    (new / "audit.json").write_text("{}", encoding="utf-8")
    outdir.replace_folder(new, target, trash)
    assert sorted(p.name for p in target.iterdir()) == ["audit.json"]
    assert not new.exists() and list(trash.iterdir()) == []


# --------------------------------------------------------------------------- item 2: Ctrl-C


def test_ctrl_c_keeps_finished_logs_and_the_next_run_resumes(
    ten_logs: Path, tmp_path: Path
) -> None:
    """Ctrl-C (SIGINT to the whole process group, as a terminal sends it) once two logs of
    ten are finished: exit 130, the finished ones committed and indexed, nothing hidden
    left; the next run skips them and audits the rest."""
    out = tmp_path / "out"
    args = ("audit", str(ten_logs), "-o", str(out), "--no-rrd", "--no-html", "--jobs", "1")
    proc = _cli_process(*args, new_session=True)
    _wait_for(lambda: len(list(out.glob(".staging-*/*/*/job.json"))) >= 2, timeout=180)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == EXIT_INTERRUPTED, err
    kept = _log_folders(out)
    assert 2 <= len(kept) < 10
    assert f"interrupted: {len(kept)} of 10 logs finished and are kept in" in err
    assert "Traceback" not in err
    assert sorted(_statuses(out)) == kept
    page = (out / "index.html").read_text(encoding="utf-8")
    assert all(f'href="{k}/audit.json"' in page for k in kept)
    assert not list(out.glob(".staging*"))

    code = cli.main(list(args))
    assert code == EXIT_FINDINGS  # S3 eco_only: a critical finding
    st = _statuses(out)
    assert len(st) == 10
    assert sorted(k for k, s in st.items() if s == "skipped") == kept
    assert sorted(k for k, s in st.items() if s == "audited") == sorted(set(st) - set(kept))


def test_ctrl_c_in_process_commits_what_finished(
    ten_logs: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The driver's side, deterministic: the third log is interrupted (serial executor)."""
    calls: list[str] = []

    def interrupt_third(task: fleet.FleetTask, opts: AuditOptions) -> object:
        calls.append(task.path.name)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return process_log(task, opts)

    monkeypatch.setattr(cli, "process_log", interrupt_third)
    monkeypatch.setattr(executors, "make_executor", lambda *a, **k: executors.SerialExecutor())
    out = tmp_path / "out"
    code = cli.main(["audit", str(ten_logs), "-o", str(out), "--no-rrd", "--no-html"])
    assert code == EXIT_INTERRUPTED
    done = [simulate_key(n) for n in calls[:2]]
    assert _log_folders(out) == sorted(done)
    assert sorted(_statuses(out)) == sorted(done)


def simulate_key(file_name: str) -> str:
    s = file_name.removesuffix(".mcap")
    return f"{s}_{'eco_only' if s == 'S3' else 'erl_gated'}"


_POOL_SCRIPT = """
import sys, time
from erl_audit.app.executors import LocalExecutor
ex = LocalExecutor(2)
futures = [ex.submit(time.sleep, 300) for _ in range(2)]
while not all(f.running() for f in futures):
    time.sleep(0.05)
print(" ".join(str(p) for p in ex._pool._processes), flush=True)
time.sleep(300)
"""


def _gone(pid: int) -> bool:
    try:
        status = Path(f"/proc/{pid}/status").read_text(encoding="utf-8")
    except FileNotFoundError:
        return True
    return "\nState:\tZ" in status


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_workers_exit_when_the_driver_is_killed() -> None:
    driver = subprocess.Popen(
        [sys.executable, "-c", _POOL_SCRIPT], env=_env(), stdout=subprocess.PIPE, text=True
    )
    assert driver.stdout is not None
    pids = [int(p) for p in driver.stdout.readline().split()]
    assert len(pids) == 2 and not any(_gone(p) for p in pids)
    driver.kill()  # kill -9: no cleanup of any kind runs in the driver
    driver.wait()
    driver.stdout.close()  # (not communicate: a surviving worker would hold the pipe open)
    _wait_for(lambda: all(_gone(p) for p in pids), timeout=10)


# --------------------------------------------------------------------------- item 3: skip


def test_skip_verifies_the_outputs_it_skips(two_logs: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    args = ["audit", str(two_logs), "-o", str(out), "--no-rrd"]
    assert cli.main(args) == EXIT_OK
    job = json.loads((out / "S0_erl_gated" / fleet.JOB_FILE).read_text(encoding="utf-8"))
    for name in ("audit.json", "timeline.parquet", "report.html"):
        data = (out / "S0_erl_gated" / name).read_bytes()
        assert job["outputs"][name] == {
            "bytes": len(data),
            "sha256": hashlib.sha256(data).hexdigest(),
        }
    assert cli.main(args) == EXIT_OK
    assert _statuses(out) == {"S0_erl_gated": "skipped", "S5_erl_gated": "skipped"}

    # a 0-byte timeline.parquet, a truncated report.html: both logs audited again
    (out / "S0_erl_gated" / "timeline.parquet").write_bytes(b"")
    html = out / "S5_erl_gated" / "report.html"
    size = html.stat().st_size
    with html.open("r+b") as fh:
        fh.truncate(size // 2)
    assert cli.main(args) == EXIT_OK
    assert _statuses(out) == {"S0_erl_gated": "audited", "S5_erl_gated": "audited"}
    assert (out / "S0_erl_gated" / "timeline.parquet").stat().st_size > 0
    assert html.stat().st_size == size

    # same size, one byte changed: the hash catches it
    aud = out / "S0_erl_gated" / "audit.json"
    text = aud.read_text(encoding="utf-8")
    aud.write_text(text.replace('"erl-audit"', '"erl-audix"', 1), encoding="utf-8")
    assert aud.stat().st_size == len(text.encode())
    assert cli.main(args) == EXIT_OK
    assert _statuses(out)["S0_erl_gated"] == "audited"


# --------------------------------------------------------------------------- item 9: exits


def test_unreadable_log_in_a_fleet_exits_4(two_logs: Path, ten_logs: Path, tmp_path: Path) -> None:
    base = ["audit", str(two_logs), "--no-rrd", "--no-html"]
    (two_logs / "empty.mcap").write_bytes(b"")
    # S0 and S5 erl_gated pass: the unreadable log alone makes the run incomplete
    assert cli.main([*base, "-o", str(tmp_path / "a")]) == EXIT_INCOMPLETE
    (two_logs / "empty.mcap").unlink()
    assert cli.main([*base, "-o", str(tmp_path / "b")]) == EXIT_OK
    (two_logs / "S3.mcap").write_bytes((ten_logs / "S3.mcap").read_bytes())
    assert cli.main([*base, "-o", str(tmp_path / "c")]) == EXIT_FINDINGS  # S3: critical
    (two_logs / "empty.mcap").write_bytes(b"")
    assert cli.main([*base, "-o", str(tmp_path / "d")]) == EXIT_INCOMPLETE  # 4 over 1


@pytest.mark.parametrize("where", ["file", "under_file"])
def test_out_on_a_file_exits_2(
    where: str, two_logs: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = tmp_path / "taken.txt"
    f.write_text("x", encoding="utf-8")
    target = f if where == "file" else f / "out"
    code = cli.main(["audit", str(two_logs), "-o", str(target), "--no-rrd"])
    err = capsys.readouterr().err
    assert code == EXIT_INPUT
    assert err.startswith("error: ") and err.count("\n") == 1 and "Traceback" not in err
    assert str(target) in err
    assert f.read_text(encoding="utf-8") == "x"


@pytest.mark.skipif(os.geteuid() == 0, reason="root can write a read-only folder")
def test_out_in_a_read_only_folder_exits_2(two_logs: Path, tmp_path: Path) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        assert cli.main(["audit", str(two_logs), "-o", str(ro / "out")]) == EXIT_INPUT
        assert cli.main(["audit", str(two_logs), "-o", str(ro)]) == EXIT_INPUT
    finally:
        ro.chmod(0o755)


_EXIT_SCRIPT = """
import atexit, gc
atexit.register(lambda: print("frozen at exit:", gc.get_freeze_count() > 0))
from erl_audit.app.cli import main
main([])
main([])
"""


def test_the_cli_skips_the_final_collection_at_exit() -> None:
    """Its exit handler freezes the heap (so the interpreter's last collection does not
    walk pandas', pyarrow's and rerun's objects); without that handler nothing does."""
    done = subprocess.run(
        [sys.executable, "-c", _EXIT_SCRIPT], env=_env(), capture_output=True, text=True
    )
    assert done.stdout.strip().splitlines()[-1] == "frozen at exit: True"
    script = (
        _EXIT_SCRIPT
        + "import erl_audit.app.cli as c\natexit.unregister(c._skip_final_collection)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", script], env=_env(), capture_output=True, text=True
    )
    assert done.stdout.strip().splitlines()[-1] == "frozen at exit: False"
