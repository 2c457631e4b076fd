"""The old and new trust traces of every changed approach, for ``diff.html``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from erl_audit.app.diff.result import Diff
from erl_audit.errors import InputError


def load_tau(folder: str, approach: int, start_ns: int | None) -> tuple[Any, Any] | None:
    """(seconds since the log start, τ) of one approach's ticks from ``timeline.parquet``;
    None when the folder has no timeline."""
    if not folder or start_ns is None:
        return None
    import numpy as np

    from erl_audit.arrow import read_parquet

    try:
        t = read_parquet(Path(folder) / "timeline.parquet", columns=["t_ns", "approach", "tau"])
    except Exception as err:
        raise InputError(f"{folder}/timeline.parquet cannot be read ({err}).") from None
    ap = np.asarray(t.column("approach"))
    sel = ap == approach
    t_s = (np.asarray(t.column("t_ns"))[sel] - start_ns).astype(np.float64) / 1e9
    return t_s, np.asarray(t.column("tau"), dtype=np.float64)[sel]


def overlays(diff: Diff) -> list[Any]:
    """The two trust traces of every changed approach both sides have a timeline of."""
    from reports.diff_html import Overlay

    out: list[Any] = []
    for n, d in enumerate(diff.logs):
        for a in d.approaches:
            if not a.changed or a.present != "both" or a.old is None or a.new is None:
                continue
            old = load_tau(d.old.folder, a.index, d.old.start_ns)
            new = load_tau(d.new.folder, a.index, d.new.start_ns)
            if old is None or new is None:
                continue
            out.append(
                Overlay(
                    elem_id=f"overlay-{n + 1}-{a.index + 1}",
                    log=d.name,
                    approach=a.index,
                    t_old=old[0],
                    tau_old=old[1],
                    t_new=new[0],
                    tau_new=new[1],
                    tau_safe_old=d.old.tau_safe,
                    tau_safe_new=d.new.tau_safe,
                    revocation_old_s=a.old.get("revocation_s"),
                    revocation_new_s=a.new.get("revocation_s"),
                )
            )
    return out
