"""``erl-audit sweep``: read each log once and audit it at every point of a parameter grid;
the grid, the aggregation and the tables are the core's (:mod:`erl_audit.sweep`)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from erl_audit.app.exit_codes import (
    EXIT_INCOMPLETE,
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_OK,
)
from erl_audit.app.outdir import locked_run, prepare_out_dir, write_atomic
from erl_audit.app.pipeline import find_logs, load_config, open_log
from erl_audit.app.terminal import cell, progress_wanted, say
from erl_audit.numbers import count_words


def sweep_one(task: Any) -> Any:
    """Read one log once and audit it at every grid point (the unit of work of a sweep;
    ``task`` is an :class:`erl_audit.sweep.SweepTask`)."""
    from erl_audit.sweep import sweep_result

    log = open_log(Path(task.path), task.mapping, task.route)
    return sweep_result(log, task.path, load_config(task.config_path), task.points)


def cmd_sweep(ns: argparse.Namespace) -> int:
    import os

    from erl_audit import sweep
    from erl_audit.app import executors, fleet
    from erl_audit.summary import write_parquet

    base = load_config(ns.config)
    points = sweep.parse_grid(ns.grid, base)
    out = prepare_out_dir(ns.out)
    paths = [Path(os.path.abspath(p)) for p in find_logs(ns.paths)]
    tasks = [sweep.SweepTask(p, tuple(points), ns.config, ns.mapping, ns.route) for p in paths]
    engine = ns.engine if ns.engine == "dask" else "serial" if len(tasks) == 1 else "local"
    with locked_run(out):
        executor = executors.make_executor(engine, ns.jobs, ns.scheduler)
        stats = fleet.FleetStats()
        try:
            results = fleet.run_fleet(
                tasks,
                sweep_one,
                executor,
                lambda t, fail: sweep.SweepLogResult(
                    str(t.path), t.path.name, "", error=fail.message
                ),
                desc="sweeping",
                progress=progress_wanted(ns),
                stats=stats,
            )
        except fleet.FleetInterrupted:
            say("interrupted: the sweep wrote nothing; run it again.", err=True)
            return EXIT_INTERRUPTED
        finally:
            executor.close()
        summary = sweep.aggregate(results, points)
        write_parquet(sweep.sweep_table(summary, points), out / "sweep.parquet")
        write_parquet(sweep.sweep_detail_table(results, points), out / "sweep_approaches.parquet")
        from reports.fleet_html import write_sweep

        write_atomic(
            out / "sweep.html", lambda p: write_sweep(summary, points, results, p, base=base)
        )
    if not ns.quiet:
        keys = list(points[0])
        head = "  ".join(f"{k:>10}" for k in keys)
        say(f"{head}  required  before_bar  missed  late  spurious  prevented  ΔE [kJ]")
        for s in summary:
            vals = "  ".join(f"{s[k]!s:>10}" for k in keys)
            say(
                f"{vals}  {s['required']:>8}  {s['before_bar']:>10}  {s['missed']:>6}  {s['late']:>4}  "
                f"{s['spurious']:>8}  {s['hazards_prevented']:>9}  {s['energy_delta_kj']:>7.1f}"
            )
    failed = [r for r in results if r.error]
    for r in failed:
        say(f"ERROR {cell(r.path)}: {cell(r.error)}", err=True)
    for tb in stats.tracebacks:
        say(tb, err=True)
    if not ns.quiet:
        say(
            f"{count_words(len(results) - len(failed), 'log')} swept over {count_words(len(points), 'point')}, "
            f"{len(failed)} failed; {out / 'sweep.html'}",
            err=True,
        )
    if stats.internal:
        return EXIT_INTERNAL
    return EXIT_INCOMPLETE if failed else EXIT_OK
