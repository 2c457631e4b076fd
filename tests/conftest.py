"""Session fixtures shared by the test packages: the sample logs audited through the CLI."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import settings

# CI runs the property and fuzz tests on a fixed, reproducible draw (a red CI run can be
# replayed exactly); developers' runs keep exploring new inputs. Everything found either
# way becomes a named regression test.
settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")

SAMPLES = Path(__file__).resolve().parents[1] / "sample_logs"
#: the second configuration of :func:`sample_audits`
TAU_SAFE_NEW = 0.5


@pytest.fixture(scope="session")
def sample_audits(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """``sample_logs`` audited twice through the CLI (``--no-rrd --no-html``): with the
    default configuration, then with ``tau_safe = 0.5``. Returns the two output folders."""
    from erl_audit.app import cli
    from erl_audit.app.exit_codes import EXIT_FINDINGS

    root = tmp_path_factory.mktemp("sample_audits")
    cfg = root / "tau_safe_0.5.toml"
    cfg.write_text(f"[audit]\ntau_safe = {TAU_SAFE_NEW}\n", encoding="utf-8")
    outs = (root / "default", root / "tau_safe_0.5")
    for out, extra in zip(outs, ([], ["--config", str(cfg)]), strict=True):
        args = ["audit", str(SAMPLES), "-o", str(out), "--no-rrd", "--no-html", "--jobs", "2"]
        code = cli.main([*args, *extra])
        assert code == EXIT_FINDINGS, code  # the eco_only S3, S5, S6 logs FAIL
    return outs
