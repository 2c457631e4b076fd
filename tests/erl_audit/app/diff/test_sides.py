"""Reading one side of the diff (:mod:`erl_audit.app.diff.sides`): an audit's output folder,
a sweep point, and bad inputs refused in one sentence."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import pytest

from erl_audit.app import cli
from tests.conftest import SAMPLES, TAU_SAFE_NEW
from tests.erl_audit.app.diff.conftest import Audited, RunDiff


@pytest.mark.slow
def test_sweep_points_diff_like_the_audits(
    audited: Audited, run_diff: RunDiff, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A sweep over τ_safe 0.45, 0.5, diffed point against point, finds what the diff of the
    two audits finds for the same logs."""
    logs = [SAMPLES / "S1_eco_only.mcap", SAMPLES / "S4_erl_gated.mcap"]
    sw = tmp_path / "sweep"
    code = cli.main(
        ["sweep", *map(str, logs), "--set", f"tau_safe=0.45,{TAU_SAFE_NEW}", "-o", str(sw)]
    )
    assert code == 0
    capsys.readouterr()
    code, _, by_sweep = run_diff(
        f"{sw}@tau_safe=0.45", f"{sw}@tau_safe={TAU_SAFE_NEW}", tmp_path / "d1"
    )
    _, _, by_audit = run_diff(audited.old_dir, audited.new_dir, tmp_path / "d2")
    keys = {p.stem for p in logs}  # the MCAP logs' folders are their log ids
    want = {lg["name"]: lg for lg in by_audit["logs"] if lg["name"] in keys}
    got = {lg["old"]["log_id"]: lg for lg in by_sweep["logs"]}
    assert sorted(got) == sorted(want) and by_sweep["summary"]["matched_by"]["fingerprint"] == 2
    for k, lg in got.items():
        w = want[k]
        assert lg["status"] == w["status"] and lg["verdict"] == w["verdict"]
        assert Counter((r["rule"], r["approach"]) for r in lg["regressions"]) == Counter(
            (r["rule"], r["approach"]) for r in w["regressions"]
        )
        assert [c["text"] for c in lg["approaches"][0]["changes"]] == [
            c["text"] for c in w["approaches"][0]["changes"]
        ]
        assert [c["text"] for c in lg["approaches"][0]["findings"]] == [
            c["text"] for c in w["approaches"][0]["findings"]
        ]
    assert by_sweep["common_manifest"][0]["text"] == f"config.tau_safe 0.45 → {TAU_SAFE_NEW}"
    assert code == 1
    # a sweep folder needs a point; a point that does not exist is a usage error
    assert cli.main(["diff", str(sw), f"{sw}@0", "-o", str(tmp_path / "d3")]) == 2
    assert cli.main(["diff", f"{sw}@0", f"{sw}@7", "-o", str(tmp_path / "d3")]) == 2
    err = capsys.readouterr().err
    assert "pick one of its grid points" in err and "has no point 7" in err


def test_bad_inputs_are_one_sentence_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "d"
    assert cli.main(["diff", str(tmp_path / "nope"), str(tmp_path), "-o", str(out)]) == 2
    assert "No such output folder" in capsys.readouterr().err
    assert cli.main(["diff", str(tmp_path), str(tmp_path), "-o", str(out)]) == 2
    assert "not an erl-audit output folder" in capsys.readouterr().err
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "audit.json").write_text("{not json", encoding="utf-8")
    assert cli.main(["diff", str(bad), str(bad), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "is not valid JSON" in err and "Traceback" not in err
    (bad / "audit.json").write_text('{"log_id": "x"}', encoding="utf-8")
    assert cli.main(["diff", str(bad), str(bad), "-o", str(out)]) == 2
    assert "not an erl-audit audit.json" in capsys.readouterr().err
