"""The committed sample logs are exactly what `erl-audit simulate` writes today."""

from __future__ import annotations

import hashlib
from pathlib import Path

from erl_audit.app.cli import main

SAMPLES = Path(__file__).resolve().parents[1] / "sample_logs"


def _digest(p: Path) -> str:
    if p.is_file():
        return hashlib.sha256(p.read_bytes()).hexdigest()
    h = hashlib.sha256()
    for f in sorted(p.iterdir()):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def test_regenerating_reproduces_the_committed_files(tmp_path: Path) -> None:
    assert main(["simulate", "-o", str(tmp_path)]) == 0
    fresh = sorted(p.name for p in tmp_path.iterdir())
    committed = sorted(p.name for p in SAMPLES.iterdir() if p.name != "README.md")
    assert fresh == committed
    assert len(fresh) == 40  # S0-S9 x eco_only/erl_gated x MCAP/CSV
    for name in fresh:
        assert _digest(tmp_path / name) == _digest(SAMPLES / name), name
