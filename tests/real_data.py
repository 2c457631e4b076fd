"""Where the real recordings are: ``../shared/data/real`` beside the repository root, or the
folder named by the ``ERL_AUDIT_SHARED`` environment variable (for a git worktree whose
parent holds no ``shared``). Tests that need a recording skip when it is absent."""

from __future__ import annotations

import os
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def real(*parts: str) -> Path:
    """The path of a real recording, e.g. ``real("husky_ros2", "husky_parking_lot.mcap")``."""
    env = os.environ.get("ERL_AUDIT_SHARED")
    bases = [ROOT / ".." / "shared"] + ([Path(env)] if env else [])
    for base in bases:
        p = base.joinpath("data", "real", *parts)
        if p.exists():
            return p
    return bases[0].joinpath("data", "real", *parts)
