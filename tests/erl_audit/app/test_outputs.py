"""What a run prints and the fleet files it writes (issue 13, items 6, 7 and 12): hostile
names on the terminal, one log's values against the fleet tables, the CI files, the flags."""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import sys
import tomllib
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

from erl_audit import summary
from erl_audit.app import ci, cli, fleet
from erl_audit.app.exit_codes import EXIT_INCOMPLETE, EXIT_OK
from erl_audit.app.terminal import cell, term_safe
from erl_audit.config import AuditConfig
from erl_audit.engine import audit
from erl_audit.model import DriveLog
from erl_audit.simulate import simulate
from readers.native_mcap import write_mcap

ESC_CLEAR = "\x1b[2J\x1b[H"  # clear the screen, cursor home
FAKE_PASS = "\x1b[32mPASS\x1b[0m"


def _write(log: DriveLog, path: Path, **meta: Any) -> None:
    write_mcap(DriveLog(log.channels, dataclasses.replace(log.meta, **meta), log.quality), path)


# --------------------------------------------------------------------------- item 6


def test_term_safe_escapes_every_control_character() -> None:
    assert term_safe("a\x1b[2Jb\rc\x07d\x7fe\x9bf") == "a\\x1b[2Jb\\x0dc\\x07d\\x7fe\\x9bf"
    assert term_safe("ok\u202eKO") == "ok\\u202eKO"  # a right-to-left override
    assert term_safe("two\nlines\tand tab") == "two\nlines\tand tab"
    assert cell("two\nlines\tand tab") == "two\\x0alines\\x09and tab"
    assert term_safe("τ < τ_safe: ünïcode stays") == "τ < τ_safe: ünïcode stays"


def test_hostile_names_are_escaped_on_the_terminal(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A file name and a scenario name carrying ANSI sequences (clear the screen, a green
    PASS over the FAIL): printed as visible escapes, never as control characters."""
    src = tmp_path / "src"
    src.mkdir()
    _write(simulate("S3", "eco_only"), src / f"{ESC_CLEAR}x.mcap", scenario=FAKE_PASS)
    (src / f"bad{ESC_CLEAR}.mcap").write_bytes(b"")
    code = cli.main(["audit", str(src), "-o", str(tmp_path / "out"), "--no-rrd", "--no-html"])
    assert code == EXIT_INCOMPLETE
    cap = capsys.readouterr()
    for text in (cap.out, cap.err):
        assert "\x1b" not in text
    assert "\\x1b[2J\\x1b[Hx.mcap" in cap.out  # the name, visibly escaped
    assert "\\x1b[32mP" in cap.out  # the scenario column, cut at 9 characters
    assert "\\x1b[2J" in cap.out.split("bad", 1)[1]  # the failed log's name and its error


def test_errors_and_usage_messages_are_escaped(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = cli.main(["audit", str(tmp_path / f"missing{ESC_CLEAR}.mcap"), "-o", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 2 and "\x1b" not in err and "missing\\x1b[2J" in err
    with pytest.raises(SystemExit):
        cli.main(["simulate", "--variant", f"x{ESC_CLEAR}", "-o", str(tmp_path)])
    err = capsys.readouterr().err
    assert "invalid choice" in err and "\x1b" not in err and "x\\x1b[2J" in err


# --------------------------------------------------------------------------- item 7


@pytest.fixture(scope="module")
def hostile_fleet(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, int]:
    """A log whose id is `logs.parquet`, one whose stop bar names signal group 2^64 − 1,
    and a good one; audited together."""
    d = tmp_path_factory.mktemp("hostile")
    log = simulate("S1", "erl_gated")
    _write(log, d / "id.mcap", log_id="logs.parquet")
    route = log.meta.route
    assert route is not None
    bars = tuple(dataclasses.replace(b, signal_group=2**64 - 1) for b in route.stop_bars)
    _write(
        log, d / "group.mcap", log_id="big_group", route=dataclasses.replace(route, stop_bars=bars)
    )
    _write(simulate("S0", "erl_gated"), d / "good.mcap")
    out = d / "out"
    return out, cli.main(["audit", str(d), "-o", str(out), "--no-rrd"])


def test_a_log_id_naming_a_fleet_file_gets_another_folder(hostile_fleet: tuple[Path, int]) -> None:
    out, code = hostile_fleet
    assert code == EXIT_INCOMPLETE  # big_group: its values cannot be tabled
    assert (out / "logs.parquet").is_file()  # the table, not a folder
    assert (out / "logs.parquet__id.mcap" / "audit.json").is_file()
    df = pd.read_parquet(out / "logs.parquet").set_index("source_path")
    row = df[df.index.str.endswith("id.mcap")].iloc[0]
    assert row.log_id == "logs.parquet" and row.log_key == "logs.parquet__id.mcap"
    assert row.verdict == audit(simulate("S1", "erl_gated")).verdict  # as when audited alone


def test_an_out_of_range_value_fails_its_log_alone(hostile_fleet: tuple[Path, int]) -> None:
    out, _ = hostile_fleet
    df = pd.read_parquet(out / "logs.parquet").set_index("log_id")
    # the reader refuses the signal group 2^64 - 1 at its boundary: the log fails alone, by
    # its file name (its log id was never read), with the sentence naming the value's field
    assert sorted(df.index) == ["S0_erl_gated", "group.mcap", "logs.parquet"]
    bad = df.loc["group.mcap"]
    assert bad.status == "failed" and bad.verdict == "ERROR"
    assert "signal_group is out of range" in bad.error
    assert not (out / "big_group").exists()
    # the good log's verdict is the one it has alone: the bad log did not touch it
    assert df.loc["S0_erl_gated", "verdict"] == audit(simulate("S0", "erl_gated")).verdict
    page = (out / "index.html").read_text(encoding="utf-8")
    assert "signal_group is out of range" in page and 'href="S0_erl_gated/report.html"' in page


def test_fleet_files_survive_any_single_logs_values(hostile_fleet: tuple[Path, int]) -> None:
    """Values no reader may let through (1e300, −2^63 − 1, 2^64 − 1 in int64 columns)
    given to the fleet writing directly: every file is written, the log is failed."""
    out, _ = hostile_fleet
    good = summary.summarize_audit(
        json.loads((out / "S0_erl_gated" / "audit.json").read_text(encoding="utf-8")),
        path="/x/good.mcap",
        out_dir=out / "S0_erl_gated",
    )
    rows = [dataclasses.replace(good, key="S0_erl_gated")]
    for i, v in enumerate((1e300, -(2**63) - 1, 2**64 - 1, float("nan"))):
        ap = {**good.approaches[0], "signal_group": v}
        rows.append(dataclasses.replace(good, path=f"/x/{i}.mcap", key=f"k{i}", approaches=(ap,)))
    checked = fleet.fit_for_tables(rows)
    assert [r.status for r in checked] == ["audited", *["failed"] * 4]
    assert f"signal_group = {1e300!r}" in checked[1].error
    target = out / "direct"
    target.mkdir()
    summary.write_tables(checked, target)
    ci.write_ci_files(checked, target, exit_code=EXIT_INCOMPLETE, fail_on="critical", planned=5)
    assert len(pd.read_parquet(target / "logs.parquet")) == 5
    assert json.loads((target / "summary.json").read_text(encoding="utf-8"))["logs"]["failed"] == 4


# --------------------------------------------------------------------------- item 12


@pytest.fixture(scope="module")
def ci_fleet(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, int, str]:
    d = tmp_path_factory.mktemp("ci")
    _write(simulate("S3", "eco_only"), d / "S3.mcap")  # FAIL: critical missed revocation
    _write(simulate("S7", "erl_gated"), d / "S7.mcap", log_id="a|b*<i>_x")  # PASS
    (d / "empty.mcap").write_bytes(b"")
    out = d / "out"
    code = cli.main(["audit", str(d), "-o", str(out), "--no-rrd", "-j", "1", "--quiet"])
    return out, code, str(d)


def test_summary_json(ci_fleet: tuple[Path, int, str]) -> None:
    out, code, _ = ci_fleet
    assert code == EXIT_INCOMPLETE
    data = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert data["exit_code"] == 4 and data["exit_meaning"].startswith("incomplete")
    assert data["logs"] == {
        "planned": 3,
        "done": 3,
        "audited": 2,
        "skipped": 0,
        "failed": 1,
        "failing": 1,
    }
    assert data["verdicts"] == {"FAIL": 1, "ERROR": 1, "REVIEW": 0, "PASS": 1}
    assert data["findings"]["missed_revocation"] >= 1
    assert [i["verdict"] for i in data["items"]] == ["FAIL", "ERROR", "PASS"]  # worst first
    assert [i["fails"] for i in data["items"]] == [True, True, False]


def test_summary_md_escapes_log_names(ci_fleet: tuple[Path, int, str]) -> None:
    out, _, _ = ci_fleet
    md = (out / "summary.md").read_text(encoding="utf-8")
    assert md.startswith("## erl-audit\n") and "**exit 4**" in md
    table = [line for line in md.splitlines() if line.startswith("| ")]
    assert len(table) == 1 + 3  # the header and one row per log
    assert all(line.count(" | ") == 6 for line in table)  # a '|' in a name is no column
    assert "a\\|b\\*&lt;i&gt;\\_x" in md and "<i>" not in md


def test_junit_xml(ci_fleet: tuple[Path, int, str]) -> None:
    out, _, src = ci_fleet
    root = ET.parse(out / "junit.xml").getroot()
    suite = root.find("testsuite")
    assert suite is not None
    assert (suite.get("tests"), suite.get("failures"), suite.get("errors")) == ("3", "1", "1")
    cases = {c.get("file", ""): c for c in suite.iter("testcase")}
    assert sorted(cases) == sorted(f"{src}/{n}" for n in ("S3.mcap", "S7.mcap", "empty.mcap"))
    fail = cases[f"{src}/S3.mcap"].find("failure")
    assert fail is not None and "missed_revocation" in (fail.text or "")
    err = cases[f"{src}/empty.mcap"].find("error")
    assert err is not None and "is empty (0 bytes)" in (err.get("message") or "")
    ok = cases[f"{src}/S7.mcap"]
    assert ok.find("failure") is None and ok.find("error") is None


def test_quiet_and_no_progress_off_a_terminal(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    src = tmp_path / "src"
    src.mkdir()
    _write(simulate("S0", "erl_gated"), src / "a.mcap")
    _write(simulate("S1", "erl_gated"), src / "b.mcap")
    base = ["audit", str(src), "--no-rrd", "--no-html", "-j", "1"]
    assert cli.main([*base, "-o", str(tmp_path / "o1")]) == EXIT_OK
    cap = capsys.readouterr()
    assert "a.mcap" in cap.out  # the table
    assert "auditing" not in cap.err  # stderr is no terminal here: no progress bar
    assert cli.main([*base, "-o", str(tmp_path / "o2"), "-q"]) == EXIT_OK
    cap = capsys.readouterr()
    assert (cap.out, cap.err) == ("", "")


def test_version_flags(capsys: pytest.CaptureFixture[str]) -> None:
    from erl_audit import __version__

    for flag in ("-V", "--version"):
        with pytest.raises(SystemExit) as stop:
            cli.main([flag])
        assert stop.value.code == 0
        assert capsys.readouterr().out == f"erl-audit {__version__}\n"


def _all_actions(parser: argparse.ArgumentParser) -> list[tuple[str, argparse.Action]]:
    out: list[tuple[str, argparse.Action]] = []
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            for name, sub in a.choices.items():
                out += [(f"{name} {n}", x) for n, x in _all_actions(sub)]
        else:
            out.append((parser.prog, a))
    return out


def test_every_flag_has_help() -> None:
    actions = _all_actions(cli.build_parser())
    missing = [
        f"{where}: {'/'.join(a.option_strings) or a.dest}"
        for where, a in actions
        if not a.help or a.help == argparse.SUPPRESS
    ]
    assert missing == []
    flags = {o for _, a in actions for o in a.option_strings}
    assert {"-j", "--jobs", "-q", "--quiet", "-V", "--web-port", "--grpc-port"} <= flags
    subs = next(a for a in cli.build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    text = subs.choices["sweep"].format_help()
    assert "KEY=A:B:STEP" in text and "KEY=v1,v2" in text and "sweep.parquet" in text


def test_config_output_is_commented_and_loads_back(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert cli.main(["config"]) == EXIT_OK
    text = capsys.readouterr().out
    lines = text.splitlines()
    keys = list(AuditConfig().to_dict())
    for key in keys:
        i = next(n for n, line in enumerate(lines) if line.startswith(f"{key} = "))
        comment = lines[i - 1]
        assert comment.startswith("# ") and "; unit: " in comment and "; range: " in comment
        assert not comment.startswith(f"# {key};")  # a meaning, not just the name
    # the ranges printed are the validation's: dt_s in [1e-3, 1] s, mass in [1, 1e6] kg
    assert "# tick period of the monitor grid; unit: s; range: [0.001, 1]" in lines
    assert (
        "# gate threshold τ_safe: authority is revoked at τ < τ_safe; unit: none; range: (0, 1)"
        in lines
    )
    assert "# vehicle mass (energy model); unit: kg; range: [1, 1e+06]" in lines
    (tmp_path / "c.toml").write_text(text, encoding="utf-8")
    assert AuditConfig.from_toml(tmp_path / "c.toml") == AuditConfig()
    assert tomllib.loads(text)["audit"]["tau_safe"] == 0.45


def test_cli_start_up_imports_no_heavy_module() -> None:
    """`erl-audit --version` / `--help` stay fast: the parser's import chain loads none of
    numpy, pandas, pyarrow, rerun, dask, nor the diff's own modules (they load inside the
    subcommand that needs them)."""
    heavy = (
        *("numpy", "pandas", "pyarrow", "rerun", "dask", "distributed", "scipy", "jinja2"),
        *("erl_audit.app.diff.command", "erl_audit.app.diff.sides", "erl_audit.app.diff.result"),
    )
    code = (
        "import sys\n"
        "from erl_audit.app.cli import build_parser\n"
        "build_parser().format_help()\n"
        f"print(sorted(m for m in {heavy!r} if m in sys.modules))\n"
    )
    root = Path(__file__).resolve().parents[3]
    env = {**os.environ, "PYTHONPATH": str(root)}
    done = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    )
    assert done.stdout == "[]\n"
