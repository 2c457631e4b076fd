"""Parameter sweeps: re-run monitor and gate over a grid of configurations (DESIGN §9).

Each log is read once; :func:`sweep_log` then audits it at every grid point
(``audit(log, base.with_values(**point))``) and keeps, per point and approach, what the gate
decides against the recorded control: revocations required, missed, late, confirmed and
spurious; recorded hazards (a red-light crossing, a gap below g_min) the counterfactual
avoids; and the traction energy of the counterfactual minus the recorded one on the
approaches the gate revokes. :func:`aggregate` pools those rows per grid point.

Logs are independent, so the CLI runs :func:`sweep_log` over logs in parallel through
:func:`erl_audit.app.fleet.run_fleet`; the job that reads a log lives in the CLI (the core never
imports readers).
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

from erl_audit.config import AuditConfig
from erl_audit.errors import UsageError

if TYPE_CHECKING:
    import pyarrow as pa

    from erl_audit.model import DriveLog

#: relative tolerance for including the end of a range A:B:STEP
RANGE_TOL = 1e-9
#: more grid points than this is almost certainly a typo in a --set range
MAX_POINTS = 10_000

Point = dict[str, Any]


def _number(key: str, text: str, kind: type) -> float | int:
    try:
        v = float(text) if kind is float else int(text)
    except ValueError:
        raise UsageError(
            f"--set {key}: {text!r} is not a {'number' if kind is float else 'whole number'}."
        ) from None
    if isinstance(v, float) and not math.isfinite(v):
        raise UsageError(f"--set {key}: {text!r} is not a finite number.")
    return v


def frange(start: float, stop: float, step: float) -> tuple[float, ...]:
    """``start, start+step, …`` up to ``stop`` inclusive (within :data:`RANGE_TOL` of a step),
    each value rounded to 12 significant digits so that 0.30 + 3·0.05 is 0.45 exactly."""
    if step == 0 or (stop - start) / step < -RANGE_TOL:
        raise ValueError("empty range")
    n = math.floor((stop - start) / step + RANGE_TOL) + 1
    return tuple(float(f"{start + k * step:.12g}") for k in range(n))


def parse_set(spec: str, base: AuditConfig | None = None) -> tuple[str, tuple[Any, ...]]:
    """One ``--set``: ``KEY=A:B:STEP`` (inclusive range), ``KEY=v1,v2,…`` or ``KEY=v``.

    Values are checked against the configuration (type and allowed range)."""
    cfg = base or AuditConfig()
    key, sep, rhs = spec.partition("=")
    key = key.strip()
    names = {f.name: f for f in fields(cfg)}
    if not sep or not rhs.strip():
        raise UsageError(f"--set {spec!r}: write KEY=A:B:STEP, KEY=v1,v2 or KEY=v.")
    if key not in names:
        raise UsageError(
            f"--set {spec!r}: {key!r} is not a configuration key (see `erl-audit config`)."
        )
    current = getattr(cfg, key)
    kind: type = type(current)
    rhs = rhs.strip()
    values: tuple[Any, ...]
    if ":" in rhs:
        if kind is str:
            raise UsageError(f"--set {key}: a text setting takes a list (v1,v2), not a range.")
        parts = rhs.split(":")
        if len(parts) != 3:
            raise UsageError(f"--set {spec!r}: a range is A:B:STEP (three numbers).")
        a, b, step = (_number(key, p.strip(), float) for p in parts)
        if step <= 0 or b < a:
            raise UsageError(f"--set {spec!r}: a range needs A ≤ B and STEP > 0.")
        n = math.floor((b - a) / step + RANGE_TOL) + 1
        if n > MAX_POINTS:
            raise UsageError(f"--set {spec!r} has {n} values; at most {MAX_POINTS} are allowed.")
        values = frange(a, b, step)
        if kind is int:
            if any(v != round(v) for v in values):
                raise UsageError(f"--set {key}: {key!r} takes whole numbers.")
            values = tuple(round(v) for v in values)
    else:
        items = [p.strip() for p in rhs.split(",") if p.strip()]
        values = tuple(p if kind is str else _number(key, p, kind) for p in items)
    if kind is float:
        values = tuple(float(v) for v in values)
    # validate every value through the config itself (it names the key and the range)
    for v in values:
        cfg.with_values(**{key: v})
    return key, tuple(dict.fromkeys(values))


def grid_points(params: Sequence[tuple[str, Sequence[Any]]]) -> list[Point]:
    """The cartesian product of all parameter ranges, the first parameter varying slowest."""
    keys = [k for k, _ in params]
    if len(set(keys)) != len(keys):
        dup = next(k for k in keys if keys.count(k) > 1)
        raise UsageError(f"--set {dup} is given more than once.")
    combos = list(itertools.product(*(vals for _, vals in params)))
    if len(combos) > MAX_POINTS:
        raise UsageError(f"The grid has {len(combos)} points; at most {MAX_POINTS} are allowed.")
    return [dict(zip(keys, c, strict=True)) for c in combos]


def parse_grid(specs: Sequence[str], base: AuditConfig | None = None) -> list[Point]:
    if not specs:
        raise UsageError(
            "Give at least one --set KEY=A:B:STEP (e.g. --set tau_safe=0.30:0.60:0.05)."
        )
    return grid_points([parse_set(s, base) for s in specs])


# --------------------------------------------------------------------------- per log

#: per-approach values kept at each grid point (from :func:`erl_audit.summary.approach_rows`)
APPROACH_KEYS: tuple[str, ...] = (
    "approach",
    "outcome",
    "revocation_required",
    "revocation_before_bar",
    "missed",
    "late",
    "confirmed",
    "spurious",
    "trigger_s",
    "revocation_s",
    "recorded_revocation_s",
    "time_to_alert_s",
    "min_tau",
    "recorded_hazard",
    "hazard_prevented",
    "recorded_energy_kj",
    "cf_energy_kj",
    "energy_delta_kj",
    "gated_clearance_m",
    "time_below_tau_safe_s",
    "recorded_clearance_m",
    "gated_from",
    "gated_energy_kj",
)
#: per-finding values kept in a row's ``findings_json`` (what ``erl-audit diff`` compares)
FINDING_KEYS: tuple[str, ...] = (
    "kind",
    "severity",
    "approach",
    "t_start_ns",
    "t_end_ns",
    "t_start_s",
    "t_end_s",
    "sentence",
)


@dataclass(frozen=True)
class SweepTask:
    """One log of a sweep, as sent to a worker."""

    path: Path
    points: tuple[Point, ...]
    config_path: Path | None = None
    mapping: Path | None = None
    route: Path | None = None


@dataclass(frozen=True)
class SweepLogResult:
    """A log's rows over the grid (small and picklable), or the error that stopped it."""

    path: str
    log_id: str
    vehicle_id: str
    rows: tuple[Mapping[str, Any], ...] = ()
    error: str = ""


def sweep_log(log: DriveLog, base: AuditConfig, points: Sequence[Point]) -> list[dict[str, Any]]:
    """Audit ``log`` at every grid point; one row per point and approach."""
    from erl_audit.engine import audit
    from erl_audit.output import input_fingerprint, result_dict
    from erl_audit.summary import approach_rows, finding_rows

    rows: list[dict[str, Any]] = []
    for i, pt in enumerate(points):
        d = result_dict(audit(log, base.with_values(**pt)))
        found = [{k: f[k] for k in FINDING_KEYS} for f in finding_rows(d)]
        facts = {
            "verdict": d["verdict"],
            "input_sha256": input_fingerprint(d) or None,
            "tool_version": d["manifest"].get("tool_version"),
        }
        for ap in approach_rows(d):
            k = ap["approach"]
            # whole-log findings (approach -1) go with approach 0, as the finding counts do
            mine = [f for f in found if f["approach"] == k or (k == 0 and f["approach"] == -1)]
            rows.append(
                {
                    "point": i,
                    **pt,
                    **{key: ap[key] for key in APPROACH_KEYS},
                    **facts,
                    "findings_json": json.dumps(mine, sort_keys=True, ensure_ascii=False),
                }
            )
    return rows


def sweep_result(
    log: DriveLog, path: Path | str, base: AuditConfig, points: Sequence[Point]
) -> SweepLogResult:
    return SweepLogResult(
        path=str(path),
        log_id=log.meta.log_id,
        vehicle_id=log.meta.vehicle_id,
        rows=tuple(sweep_log(log, base, points)),
    )


# --------------------------------------------------------------------------- pooled


def aggregate(results: Sequence[SweepLogResult], points: Sequence[Point]) -> list[dict[str, Any]]:
    """One record per grid point: counts over all approaches of all logs read."""
    ok = [r for r in results if not r.error]
    out = []
    for i, pt in enumerate(points):
        rows = [row for r in ok for row in r.rows if row["point"] == i]
        revoked = [row for row in rows if row["revocation_required"]]
        deltas = [
            float(row["energy_delta_kj"]) for row in revoked if row["energy_delta_kj"] is not None
        ]
        triggers = [float(row["trigger_s"]) for row in rows if row["trigger_s"] is not None]
        out.append(
            {
                "point": i,
                **pt,
                "logs": len(ok),
                "failed": len(results) - len(ok),
                "approaches": len(rows),
                "required": len(revoked),
                "before_bar": sum(1 for row in rows if row["revocation_before_bar"]),
                "missed": sum(1 for row in rows if row["missed"]),
                "late": sum(1 for row in rows if row["late"]),
                "confirmed": sum(1 for row in rows if row["confirmed"]),
                "spurious": sum(1 for row in rows if row["spurious"]),
                "hazards_recorded": sum(1 for row in rows if row["recorded_hazard"]),
                "hazards_prevented": sum(1 for row in rows if row["hazard_prevented"]),
                "energy_delta_kj": sum(deltas),
                "mean_trigger_s": sum(triggers) / len(triggers) if triggers else None,
            }
        )
    return out


def _param_columns(points: Sequence[Point]) -> list[tuple[str, pa.DataType]]:
    import pyarrow as pa

    if not points:
        return []
    cols = []
    for k, v in points[0].items():
        t = (
            pa.string()
            if isinstance(v, str)
            else pa.int64()
            if isinstance(v, int)
            else pa.float64()
        )
        cols.append((k, t))
    return cols


def sweep_table(summary: Sequence[Mapping[str, Any]], points: Sequence[Point]) -> pa.Table:
    """``sweep.parquet``: one row per grid point."""
    import pyarrow as pa

    from erl_audit.summary import table_from_rows

    i32, f = pa.int32(), pa.float64()
    cols = [
        ("point", i32),
        *_param_columns(points),
        ("logs", i32),
        ("failed", i32),
        ("approaches", i32),
        ("required", i32),
        ("before_bar", i32),
        ("missed", i32),
        ("late", i32),
        ("confirmed", i32),
        ("spurious", i32),
        ("hazards_recorded", i32),
        ("hazards_prevented", i32),
        ("energy_delta_kj", f),
        ("mean_trigger_s", f),
    ]
    return table_from_rows("sweep", cols, summary)


def sweep_detail_table(results: Sequence[SweepLogResult], points: Sequence[Point]) -> pa.Table:
    """``sweep_approaches.parquet``: one row per grid point, log and approach."""
    import pyarrow as pa

    from erl_audit.summary import table_from_rows

    s, f, b, i32 = pa.string(), pa.float64(), pa.bool_(), pa.int32()
    types: dict[str, pa.DataType] = {
        "approach": i32,
        "outcome": s,
        "trigger_s": f,
        "revocation_s": f,
        "recorded_revocation_s": f,
        "time_to_alert_s": f,
        "min_tau": f,
        "recorded_energy_kj": f,
        "cf_energy_kj": f,
        "energy_delta_kj": f,
        "gated_clearance_m": f,
        "time_below_tau_safe_s": f,
        "recorded_clearance_m": f,
        "gated_from": s,
        "gated_energy_kj": f,
    }
    cols = [
        ("point", i32),
        *_param_columns(points),
        ("log_id", s),
        ("vehicle_id", s),
        ("source_path", s),
        *((k, types.get(k, b)) for k in APPROACH_KEYS),
        ("verdict", s),
        ("input_sha256", s),
        ("tool_version", s),
        ("findings_json", s),
    ]
    recs = [
        {"log_id": r.log_id, "vehicle_id": r.vehicle_id or None, "source_path": r.path, **row}
        for r in results
        if not r.error
        for row in r.rows
    ]
    return table_from_rows("sweep_approaches", cols, recs)


def best_points(summary: Sequence[Mapping[str, Any]]) -> list[int]:
    """Grid points with the fewest missed + spurious revocations (ties: more hazards
    prevented, then fewer revocations), best first."""
    order = sorted(
        summary,
        key=lambda r: (
            r["missed"] + r["late"] + r["spurious"],
            -r["hazards_prevented"],
            r["required"],
            r["point"],
        ),
    )
    return [int(r["point"]) for r in order]
