"""Audit the simulated scenarios and compare with the paper's Table I (``reference/table1.md``).

For every scenario and variant: the Table I trigger (first revocation while ŝ is before the
bar), the clearance and the traction energy — from the ERL-gated counterfactual for
``eco_only`` logs and from the recorded drive for ``erl_gated`` logs — next to the targets,
with the tolerances trigger ±0.5 s, clearance ±5 m, energy ±10 %, N/A pattern exact.

    .venv/bin/python benchmarks/table1_check.py            # the default seeds
    .venv/bin/python benchmarks/table1_check.py --seeds 50  # seed sensitivity of S0–S2
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass

import numpy as np

from erl_audit.config import AuditConfig
from erl_audit.engine import audit
from erl_audit.result import AuditResult
from erl_audit.simulate import PAPER_TABLE_I, SCENARIOS, VARIANTS, simulate

NS = 1_000_000_000

TARGETS = PAPER_TABLE_I


@dataclass(frozen=True)
class Row:
    scenario: str
    variant: str
    trigger_s: float | None
    revocation_s: float | None
    clearance_m: float | None
    energy_kj: float
    verdict: str
    kinds: str


def row_of(result: AuditResult, scenario: str, variant: str) -> Row:
    ap = result.approaches[0]
    metrics = ap.counterfactual if variant == "eco_only" else ap.recorded
    if metrics is None:  # never revoked: the counterfactual is the recorded drive
        metrics = ap.recorded

    def sec(t: int | None) -> float | None:
        return None if t is None else (t - result.start_ns) / NS

    kinds = sorted({f"{f.kind}:{f.severity}" for f in result.findings if f.severity != "info"})
    return Row(
        scenario,
        variant,
        sec(ap.trigger_ns),
        sec(ap.revocation_ns),
        metrics.clearance_m,
        metrics.energy_traction_kj,
        result.verdict,
        ", ".join(kinds),
    )


def check(row: Row) -> str:
    target = TARGETS.get(row.scenario)
    if target is None:
        return "-"
    t_trig, clear, energy = target
    ok_t = (
        row.trigger_s is None
        if t_trig is None
        else row.trigger_s is not None and abs(row.trigger_s - t_trig) <= 0.5
    )
    ok_c = row.clearance_m is not None and abs(row.clearance_m - clear) <= 5.0
    ok_e = abs(row.energy_kj - energy) <= 0.10 * energy
    bad = [n for n, ok in (("trigger", ok_t), ("clearance", ok_c), ("energy", ok_e)) if not ok]
    return "ok" if not bad else "FAIL " + "+".join(bad)


def fmt(x: float | None, spec: str) -> str:
    return "N/A" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, spec)


def table(config: AuditConfig) -> int:
    head = (
        f"{'ID':<3} {'variant':<9} {'trig':>5} {'(tgt)':>5} {'revoc':>5} "
        f"{'clear':>6} {'(tgt)':>6} {'E kJ':>5} {'(tgt)':>5}  {'check':<16} verdict / findings"
    )
    print(head)
    print("-" * len(head))
    failures = 0
    for sid in SCENARIOS:
        for variant in VARIANTS:
            row = row_of(audit(simulate(sid, variant, config=config), config), sid, variant)
            tgt = TARGETS.get(sid)
            verdict = check(row)
            failures += verdict.startswith("FAIL")
            print(
                f"{sid:<3} {variant:<9} {fmt(row.trigger_s, '5.1f')} "
                f"{fmt(tgt[0] if tgt else None, '5.1f') if tgt else '':>5} "
                f"{fmt(row.revocation_s, '5.1f')} {fmt(row.clearance_m, '6.1f')} "
                f"{format(tgt[1], '6.1f') if tgt else '':>6} {row.energy_kj:5.1f} "
                f"{format(tgt[2], '5.1f') if tgt else '':>5}  {verdict:<16} "
                f"{row.verdict} {row.kinds}"
            )
    print(f"\n{failures} row(s) outside the Table I tolerances.")
    return failures


def seeds(n: int, config: AuditConfig) -> None:
    """Spread of the N/A rows over seeds 0..n-1 (eco-only logs, counterfactual metrics)."""
    for sid in ("S0", "S1", "S2"):
        rows = [
            row_of(audit(simulate(sid, "eco_only", seed=k, config=config), config), sid, "eco_only")
            for k in range(n)
        ]
        rev = np.array([np.nan if r.revocation_s is None else r.revocation_s for r in rows])
        clear = np.array([np.nan if r.clearance_m is None else r.clearance_m for r in rows])
        pre = sum(r.trigger_s is not None for r in rows)
        ok = sum(check(r) == "ok" for r in rows)
        q = np.nanpercentile(clear, [5, 50, 95])
        print(
            f"{sid}: revocation {np.nanmean(rev):.2f} ± {np.nanstd(rev):.2f} s, "
            f"pre-bar trigger in {pre}/{n}, clearance p5/p50/p95 "
            f"{q[0]:.1f}/{q[1]:.1f}/{q[2]:.1f} m, within Table I tolerances {ok}/{n}"
        )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--seeds", type=int, default=0, help="also run seeds 0..N-1 of S0–S2")
    args = parser.parse_args(argv)
    config = AuditConfig()
    failures = table(config)
    if args.seeds > 0:
        print()
        seeds(int(args.seeds), config)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
