"""Fixtures of the ``erl-audit diff`` tests: the sample logs audited at τ_safe 0.45 and 0.50
(``sample_audits``) with their ``audit.json`` files read, and the command run through the
CLI. Every expectation is derived from the two sets of ``audit.json`` files."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import pytest

from erl_audit.app import cli

#: verdicts from best to worst, as the README's regression rule orders them
RANK = {"PASS": 0, "REVIEW": 1, "FAIL": 2}
NS = 1_000_000_000

#: ``run_diff(old, new, out, *extra)``: (exit code, what was printed, diff.json)
RunDiff = Callable[..., tuple[int, str, dict[str, Any]]]


class Audited(NamedTuple):
    """The two output folders of ``sample_audits`` and their audit.json files by folder."""

    old_dir: Path
    new_dir: Path
    old: dict[str, dict[str, Any]]
    new: dict[str, dict[str, Any]]


def read_audits(out: Path) -> dict[str, dict[str, Any]]:
    """folder name -> audit.json of every log folder of a fleet output."""
    return {
        p.name: json.loads((p / "audit.json").read_text(encoding="utf-8"))
        for p in sorted(out.iterdir())
        if (p / "audit.json").is_file()
    }


@pytest.fixture(scope="session")
def audited(sample_audits: tuple[Path, Path]) -> Audited:
    old_dir, new_dir = sample_audits
    return Audited(old_dir, new_dir, read_audits(old_dir), read_audits(new_dir))


@pytest.fixture
def run_diff(capsys: pytest.CaptureFixture[str]) -> RunDiff:
    """``erl-audit diff OLD NEW -o OUT --no-html [extra]`` through the CLI."""

    def run(
        old: Path | str, new: Path | str, out: Path, *extra: str
    ) -> tuple[int, str, dict[str, Any]]:
        code = cli.main(["diff", str(old), str(new), "-o", str(out), "--no-html", *extra])
        printed = capsys.readouterr().out
        doc = json.loads((out / "diff.json").read_text(encoding="utf-8")) if code in (0, 1) else {}
        return code, printed, doc

    return run
