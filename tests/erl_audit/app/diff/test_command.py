"""The ``erl-audit diff`` subcommand (:mod:`erl_audit.app.diff.command`): exit codes by
``--fail-on`` and the outputs it writes."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from tests.erl_audit.app.diff.conftest import Audited, RunDiff


@pytest.mark.slow
def test_identical_folders_give_no_change(
    audited: Audited, run_diff: RunDiff, tmp_path: Path
) -> None:
    copy = tmp_path / "copy"
    shutil.copytree(audited.old_dir, copy)
    code, printed, doc = run_diff(audited.old_dir, copy, tmp_path / "d")
    assert code == 0
    assert "no change" in printed.splitlines()
    assert doc["summary"]["same"] == 40 and not doc["summary"]["any_change"]
    assert doc["decision_changed"] == [] and doc["common_manifest"] == []
    code, _, _ = run_diff(audited.old_dir, copy, tmp_path / "d2", "--fail-on", "any")
    assert code == 0


@pytest.mark.slow
def test_a_regression_fails_the_run_and_diff_md_is_written(
    audited: Audited, run_diff: RunDiff, tmp_path: Path
) -> None:
    code, _, doc = run_diff(audited.old_dir, audited.new_dir, tmp_path / "d")
    assert doc["summary"]["regressions"] > 0
    assert code == 1  # --fail-on regression (the default)
    code, _, _ = run_diff(audited.old_dir, audited.new_dir, tmp_path / "d2", "--fail-on", "never")
    assert code == 0
    assert (tmp_path / "d" / "diff.md").read_text(encoding="utf-8").startswith("## erl-audit diff")
