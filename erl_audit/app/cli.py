"""The ``erl-audit`` command line: the one place that wires readers, core and reports.

The parser is cheap to import; heavy modules load inside the subcommand that needs them.
The project's own errors (:class:`~erl_audit.errors.ErlAuditError`) become
``error: <sentence>`` and exit code 2 here, in one place; anything else is a bug and exits 3
with its traceback.

Exit codes (DESIGN §9, :mod:`erl_audit.app.exit_codes`): 0 clean, 1 findings at or above
``--fail-on``, 2 bad input or usage, 3 internal error, 4 a log of the fleet could not be read
(over 1), 130 interrupted. Everything printed goes through :func:`erl_audit.app.terminal.say`
(control characters escaped).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from erl_audit.app import report as report_command
from erl_audit.app.arguments import add_out, add_paths
from erl_audit.app.diff.arguments import add_diff_parser
from erl_audit.numbers import count_words

if TYPE_CHECKING:
    from _typeshed import SupportsWrite

    from erl_audit.summary import LogSummary

from erl_audit.app.exit_codes import (
    EXIT_FINDINGS,
    EXIT_INCOMPLETE,
    EXIT_INPUT,
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_OK,
)
from erl_audit.app.pipeline import (
    AuditOptions,
    find_logs,
    load_config,
    open_log,
    process_log,
    staged_summary,
)
from erl_audit.app.terminal import cell, progress_wanted, say, term_safe
from erl_audit.errors import ErlAuditError, UsageError

_EPILOG_MAIN = """\
examples:
  erl-audit simulate -o sample_logs                 all scenarios S0-S9, both variants, MCAP + CSV
  erl-audit audit sample_logs -o audit_out          audit every log in a folder, print Table I
  erl-audit audit drive.mcap --no-rrd -o out        one log, HTML report and audit.json only
  erl-audit info drive.mcap                         what a log holds and how it will be read
  erl-audit view out/S3_eco_only/audit.rrd          open the trust timeline in Rerun
  erl-audit report out                              rebuild the reports from the audit outputs
  erl-audit config > my.toml                        the default configuration, to edit
"""


def _add_input(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("input")
    g.add_argument("--mapping", type=Path, help="TOML mapping of channels to topics/files/fields")
    g.add_argument("--route", type=Path, help="GeoJSON route (lane centerline + stop bars)")


def _add_monitor(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("monitor")
    g.add_argument("--config", type=Path, help="TOML configuration (see `erl-audit config`)")


def _add_execution(p: argparse.ArgumentParser) -> argparse._ArgumentGroup:
    g = p.add_argument_group("execution")
    g.add_argument(
        "-j",
        "--jobs",
        type=int,
        default=0,
        metavar="N",
        help="parallel workers (default 0: one per core)",
    )
    g.add_argument(
        "--engine",
        choices=("local", "dask"),
        default="local",
        help="local processes or a Dask cluster",
    )
    g.add_argument(
        "--scheduler", metavar="ADDR", help="Dask scheduler address (default: a local cluster)"
    )
    return g


class _Parser(argparse.ArgumentParser):
    """argparse, with control characters of its messages (they quote the arguments)
    escaped like every other line erl-audit prints."""

    def _print_message(self, message: str, file: SupportsWrite[str] | None = None) -> None:
        if message:
            (file or sys.stderr).write(term_safe(message))


def _add_quiet(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "-q",
        "--quiet",
        action="store_true",
        help="print errors only: no progress bar (shown on a terminal only anyway), no table",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="erl-audit",
        description="Audit drive logs against the Integrity-Gated Eco-CACC trust monitor (ERL).",
        epilog=_EPILOG_MAIN,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    from erl_audit import __version__

    parser.add_argument("-V", "--version", action="version", version=f"erl-audit {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    pa = sub.add_parser(
        "audit",
        help="audit logs (files or folders) and write audit.json, report.html, audit.rrd",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n  erl-audit audit sample_logs -o audit_out\n"
        "  erl-audit audit a.mcap b.mcap --fail-on major -o out\n"
        "  erl-audit audit fleet/ --jobs 2 --engine dask -o out\n",
    )
    add_paths(pa)
    _add_input(pa)
    _add_monitor(pa)
    go = pa.add_argument_group("output")
    add_out(go, "audit_out", "output folder")
    go.add_argument("--no-html", action="store_true", help="do not write report.html")
    go.add_argument("--no-rrd", action="store_true", help="do not write audit.rrd")
    go.add_argument(
        "--connect",
        metavar="URL",
        help="also stream to a running Rerun viewer (e.g. rerun+http://127.0.0.1:9876/proxy)",
    )
    go.add_argument(
        "--fail-on",
        choices=("major", "critical", "never"),
        default="critical",
        help="exit 1 when a finding reaches this severity (default: critical)",
    )
    gr = _add_execution(pa)
    gr.add_argument(
        "--force", action="store_true", help="re-audit logs whose input and config are unchanged"
    )
    _add_quiet(pa)

    pi = sub.add_parser(
        "info",
        help="print what a log holds: topics, schemas, counts, rates, the inferred channel map",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n  erl-audit info drive.mcap\n  erl-audit info drive.mcap --mapping-template map.toml\n",
    )
    pi.add_argument("path", type=Path, metavar="PATH", help="a log file or a CSV log folder")
    _add_input(pi)
    _add_monitor(pi)
    pi.add_argument(
        "--mapping-template", type=Path, metavar="FILE", help="write a mapping file to start from"
    )
    pi.add_argument(
        "--force", action="store_true", help="overwrite an existing --mapping-template file"
    )

    ps = sub.add_parser(
        "simulate",
        help="write the scenario logs S0-S9 (the paper's Table I scenarios and three more)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n  erl-audit simulate -o sample_logs\n"
        "  erl-audit simulate --scenario S3 --variant eco_only --format csv -o /tmp/logs\n",
    )
    ps.add_argument("--scenario", nargs="+", metavar="ID", help="scenario ids (default: all)")
    ps.add_argument(
        "--variant", nargs="+", choices=("eco_only", "erl_gated"), help="variants (default: both)"
    )
    ps.add_argument(
        "--format",
        nargs="+",
        choices=("mcap", "csv"),
        dest="formats",
        help="formats (default: both)",
    )
    ps.add_argument("--seed", type=int, help="noise seed (default: a fixed seed per scenario)")
    ps.add_argument("-o", "--out", type=Path, required=True, help="output folder")

    pv = sub.add_parser(
        "view",
        help="open a log's or an .rrd's trust timeline in Rerun (native viewer, else web on 127.0.0.1)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n  erl-audit view audit_out/S3_eco_only/audit.rrd\n  erl-audit view sample_logs/S3_eco_only.mcap\n",
    )
    add_paths(
        pv,
        dest="path",
        help="an .rrd file, a folder of them (an audit output), or a log (audited first)",
    )
    _add_input(pv)
    _add_monitor(pv)
    pv.add_argument(
        "--web-port",
        type=int,
        default=9090,
        metavar="PORT",
        help="port of the web viewer page on 127.0.0.1 (default 9090; 0: any free port; "
        "when busy, the next free port is used)",
    )
    pv.add_argument(
        "--grpc-port",
        type=int,
        default=9876,
        metavar="PORT",
        help="port the viewer streams the recording on, 127.0.0.1 (default 9876; 0: any free "
        "port; when busy, the next free port is used)",
    )
    pv.add_argument(
        "--web", action="store_true", help="serve the web viewer even when a display exists"
    )

    pc = sub.add_parser("config", help="print the default configuration as TOML")
    pc.add_argument("--config", type=Path, help="print this configuration (validated) instead")

    pw = sub.add_parser(
        "sweep",
        help="re-run monitor and gate over a parameter grid (which τ_safe should this fleet use?)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n  erl-audit sweep sample_logs --set tau_safe=0.30:0.60:0.05 -o sweep_out\n"
        "  erl-audit sweep sample_logs --set tau_safe=0.4,0.5 --set gate_policy=latch,hysteresis\n",
    )
    add_paths(pw)
    pw.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUES",
        dest="grid",
        help="values of one configuration key (see `erl-audit config`): KEY=A:B:STEP "
        "(A to B inclusive in steps of STEP), KEY=v1,v2,... (a list; also for text keys) or "
        "KEY=v; repeat --set for a grid over several keys (every combination)",
    )
    _add_input(pw)
    _add_monitor(pw)
    add_out(pw, "sweep_out", "output folder: sweep.parquet, sweep_approaches.parquet, sweep.html")
    _add_execution(pw)
    add_diff_parser(sub)
    report_command.add_parser(sub)
    _add_quiet(pw)
    return parser


def _fmt(v: float | None, na: str = "N/A") -> str:
    """A number of the summary table, as the reports show it (the wording engine's formatter,
    one decimal)."""
    from erl_audit.wording import fmt_num

    return na if v is None else fmt_num(v, 1)


def table_i(rows: Sequence[LogSummary]) -> str:
    """The summary in the shape of the paper's Table I, one row per log file: the trigger,
    the ERL-gated clearance and energy (labelled: recorded when the vehicle was gated, else
    the counterfactual), and beside them what the recorded drive did."""
    names = [cell(Path(r.path).name) for r in rows]
    w = max([28, *(len(n) for n in names)])
    head = (
        f"{'log':<{w}} {'scenario':<9} {'trigger [s]':>11} {'gated clear. [m]':>16} "
        f"{'gated E [kJ]':>12}  {'gated from':<14} {'recorded clear. [m]':>19} "
        f"{'ran red':>7} {'min gap [m]':>11}  verdict"
    )
    lines = [head, "-" * len(head)]
    for r, name in zip(rows, names, strict=True):
        if r.error:
            lines.append(f"{name:<{w}} ERROR: {cell(r.error)}")
            continue
        red = "" if r.recorded_ran_red is None else "ran red" if r.recorded_ran_red else "no"
        lines.append(
            f"{name:<{w}} {cell(r.scenario)[:9]:<9} {_fmt(r.trigger_s):>11} "
            f"{_fmt(r.clearance_m):>16} {_fmt(r.energy_kj):>12}  "
            f"{cell(r.gated_from):<14} {_fmt(r.recorded_clearance_m):>19} {red:>7} "
            f"{_fmt(r.recorded_min_gap_m, '-'):>11}  {cell(r.verdict)}"
        )
    lines.append("")
    lines.append(
        "trigger: first τ < τ_safe while the belief is before the stop bar (on a log with no "
        "stop bar, the first τ < τ_safe). gated: the ERL-gated "
        "drive ('recorded' when the vehicle was gated, else the counterfactual); recorded: what "
        "the logged drive did (clearance > 0: halted before the bar)."
    )
    return "\n".join(lines)


def _fleet_root(paths: Sequence[Path]) -> Path | None:
    """The folder log paths are shown relative to (disambiguating equal log ids)."""
    import os

    dirs = [str(p.resolve() if p.is_dir() else p.resolve().parent) for p in paths]
    try:
        return Path(os.path.commonpath(dirs)) if dirs else None
    except ValueError:
        return None


def _ignored_files(inputs: Sequence[Path], logs: Sequence[Path], out: Path) -> list[str]:
    """Files under the input folders that are not logs (nor inside one): listed, not audited."""
    import os

    skip = [p.resolve() for p in logs] + [out]
    found: list[str] = []
    for d in inputs:
        if not d.is_dir():
            continue
        root = d.resolve()
        for dirpath, dirnames, filenames in os.walk(root):
            here = Path(dirpath)
            dirnames[:] = sorted(
                x
                for x in dirnames
                if not x.startswith(".") and not any((here / x) == s for s in skip)
            )
            for f in sorted(filenames):
                q = here / f
                if not f.startswith(".") and q not in skip:
                    found.append(q.relative_to(root).as_posix())
    return found


def cmd_audit(ns: argparse.Namespace) -> int:
    from functools import partial

    from erl_audit import summary
    from erl_audit.app import executors, fleet
    from erl_audit.app.ci import fails, write_ci_files
    from erl_audit.app.outdir import locked_run, prepare_out_dir

    opts = AuditOptions(
        paths=tuple(ns.paths),
        out=ns.out,
        config_path=ns.config,
        mapping=ns.mapping,
        route=ns.route,
        html=not ns.no_html,
        rrd=not ns.no_rrd,
        fail_on=ns.fail_on,
        jobs=ns.jobs,
        engine=ns.engine,
        scheduler=ns.scheduler,
        force=ns.force,
        connect=ns.connect,
    )
    if opts.jobs < 0:
        raise UsageError(f"--jobs must be 0 (one per core) or more, got {opts.jobs}.")
    load_config(opts.config_path)  # a bad config fails once, before any work
    out = prepare_out_dir(opts.out)
    # never audit this run's own output folder
    paths = [p for p in find_logs(opts.paths) if not p.resolve().is_relative_to(out)]
    if not paths:
        raise UsageError(f"Found no drive logs outside the output folder {str(opts.out)!r}.")
    with locked_run(out) as staging:
        tasks = fleet.plan_tasks(paths, out, staging)
        engine = "serial" if opts.engine == "local" and len(tasks) == 1 else opts.engine
        stats = fleet.FleetStats()
        executor = executors.make_executor(
            engine, opts.jobs, opts.scheduler, preload=_report_modules(opts)
        )
        interrupted = False
        try:
            rows = fleet.run_fleet(
                tasks,
                partial(process_log, opts=opts),
                executor,
                lambda t, fail: summary.failed_summary(t.path, fail.message, fail.kind),
                progress=progress_wanted(ns),
                stats=stats,
                cost=fleet.task_cost,
            )
        except fleet.FleetInterrupted as stop:
            # a log is finished when its outputs are complete in staging, even if its
            # summary was still on the way from the worker
            interrupted = True
            staged = [
                r if r is not None else staged_summary(t, opts)
                for t, r in zip(tasks, stop.results, strict=True)
            ]
            rows = [r for r in staged if r is not None]
        finally:
            executor.close()
        rows = fleet.assign_folders(rows, out, _fleet_root(opts.paths), staging)
        rows = fleet.fit_for_tables(rows)
        failed = [r for r in rows if r.error]
        single_input = len(paths) == 1 and bool(failed) and failed[0].error_kind == "input"
        code = (
            EXIT_INTERRUPTED
            if interrupted
            else EXIT_INPUT
            if single_input
            else EXIT_INTERNAL
            if stats.internal
            else EXIT_INCOMPLETE
            if failed
            else EXIT_FINDINGS
            if any(fails(r.worst, opts.fail_on) for r in rows)
            else EXIT_OK
        )
        ignored = _ignored_files(opts.paths, paths, out)
        _write_fleet(rows, out, ignored, executor)
        write_ci_files(rows, out, exit_code=code, fail_on=opts.fail_on, planned=len(tasks))
    if interrupted:
        say(
            f"interrupted: {len(rows)} of {count_words(len(tasks), 'log')} finished and are kept in "
            f"{out} (indexed in {out / 'index.html'}); run the same command again to audit "
            "the others.",
            err=True,
        )
        return code
    if not ns.quiet:
        n_skip = sum(1 for r in rows if r.status == "skipped")
        say(table_i(rows))
        say(
            f"{len(rows) - n_skip - len(failed)} audited, {n_skip} unchanged (skipped), "
            f"{len(failed)} failed; {count_words(len(ignored), 'other file')} ignored; "
            f"fleet index: {out / 'index.html'}",
            err=True,
        )
    for tb in stats.tracebacks:
        say(tb, err=True)
    if single_input:
        raise_input(failed[0].error)
    return code


def _report_modules(opts: AuditOptions) -> tuple[str, ...]:
    """The report modules a fleet worker imports for its first log: imported once for all
    workers (:func:`erl_audit.app.executors.make_executor`), rerun only for files, with
    pandas: rerun's own ``pa.array`` calls import it on a recording's first write."""
    html = ("reports.html:preload",) if opts.html else ()
    rrd = ("pandas", "reports.rerun_log") if opts.rrd and not opts.connect else ()
    return (*html, *rrd)


def _write_fleet(
    rows: Sequence[LogSummary], out: Path, ignored: Sequence[str], executor: Any
) -> None:
    """The fleet files of ``out``, each written atomically: the tables and the index."""
    from erl_audit import summary
    from erl_audit.app.outdir import write_atomic
    from reports.fleet_html import write_index

    summary.write_tables(rows, out)  # each one atomically (tmp file, os.replace)
    write_atomic(
        out / "index.html",
        lambda p: write_index(
            rows, p, ignored=ignored, engine=executor.name, workers=executor.workers
        ),
    )


def raise_input(message: str) -> None:
    from erl_audit.errors import InputError

    raise InputError(message)


def cmd_simulate(ns: argparse.Namespace) -> int:
    from erl_audit.app.outdir import prepare_out_dir
    from erl_audit.simulate import SCENARIOS, VARIANTS, simulate
    from readers.native_csv import write_csv
    from readers.native_mcap import write_mcap

    ids = ns.scenario or list(SCENARIOS)
    for s in ids:
        if s not in SCENARIOS:
            raise UsageError(f"Unknown scenario {s!r}; choose from {', '.join(SCENARIOS)}.")
    variants = ns.variant or list(VARIANTS)
    formats = ns.formats or ["mcap", "csv"]
    out = prepare_out_dir(ns.out)
    n = 0
    for s in ids:
        for v in variants:
            log = simulate(s, v, seed=ns.seed)
            name = log.meta.log_id
            if "mcap" in formats:
                write_mcap(log, out / f"{name}.mcap")
                n += 1
            if "csv" in formats:
                write_csv(log, out / f"{name}_csv")
                n += 1
    say(f"wrote {count_words(n, 'log')} to {out}")
    return EXIT_OK


def cmd_info(ns: argparse.Namespace) -> int:
    import readers

    info: Callable[..., str] | None = getattr(readers, "describe", None)
    if info is not None:
        from readers.mapping import load_mapping
        from readers.routes import load_route

        lmap = None if ns.mapping is None else load_mapping(ns.mapping)
        route = None if ns.route is None else load_route(ns.route)
        text = info(
            ns.path,
            mapping=lmap,
            template=ns.mapping_template,
            route=route,
            config=load_config(ns.config),
            force=ns.force,
        )
        say(text)
        return EXIT_OK
    log = open_log(ns.path, ns.mapping, ns.route)
    say(f"log {log.meta.log_id!r}  frame {log.frame}  {log.message_count} rows")
    for name, t in log.channels.items():
        span = (int(t.t_ns[-1]) - int(t.t_ns[0])) / 1e9
        rate = (len(t) - 1) / span if span > 0 else 0.0
        src = log.meta.channel_map.get(name, "")
        say(f"  {cell(name):<10} {len(t):>8} rows  {rate:7.2f} Hz  {span:8.1f} s  {cell(src)}")
    return EXIT_OK


def cmd_view(ns: argparse.Namespace) -> int:
    """Show .rrd files, or logs audited on the fly into a temporary .rrd (removed when the
    viewer ends, however the command ends short of kill -9)."""
    import shutil
    import tempfile

    import readers
    from reports.viewer import run_view

    tmp: Path | None = None
    try:
        rrds: list[Path] = []
        for p in ns.path:
            if p.suffix == ".rrd" or (p.is_dir() and readers.reader_for(p) is None):
                rrds.append(p)  # checked by the viewer: exists, and holds recordings
                continue
            from erl_audit.artifacts import roundtrip
            from erl_audit.engine import audit
            from reports.rerun_log import write_rrd

            result = roundtrip(audit(open_log(p, ns.mapping, ns.route), load_config(ns.config)))
            if tmp is None:
                tmp = Path(tempfile.mkdtemp(prefix="erl-audit-view-"))
            rrds.append(write_rrd(result, tmp / f"{len(rrds):03d}" / "audit.rrd"))
        return run_view(
            rrds,
            web_port=ns.web_port,
            grpc_port=ns.grpc_port,
            open_native=False if ns.web else None,
            echo=say,
        )
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


def cmd_sweep(ns: argparse.Namespace) -> int:
    from erl_audit.app.sweep import cmd_sweep as run

    return run(ns)


def cmd_diff(ns: argparse.Namespace) -> int:
    from erl_audit.app.diff.command import run_diff

    return run_diff(ns)


def cmd_config(ns: argparse.Namespace) -> int:
    print(load_config(ns.config).to_toml(), end="")
    return EXIT_OK


COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {
    "audit": cmd_audit,
    "simulate": cmd_simulate,
    "info": cmd_info,
    "view": cmd_view,
    "config": cmd_config,
    "sweep": cmd_sweep,
    "diff": cmd_diff,
    "report": report_command.cmd_report,
}


def _skip_final_collection() -> None:
    """At interpreter exit, no garbage-collector walk over every object of the libraries a
    run loaded: the final collection takes 0.3-1.5 s once pandas, pyarrow and rerun are
    imported (0.1 s after this). Nothing relies on it: every output is closed when written
    and objects still referenced are freed as the modules are torn down."""
    import gc

    gc.freeze()


def main(argv: Sequence[str] | None = None) -> int:
    import atexit

    atexit.unregister(_skip_final_collection)  # once, and after the libraries' own handlers
    atexit.register(_skip_final_collection)
    parser = build_parser()
    ns = parser.parse_args(argv)
    if ns.command is None:
        parser.print_help()
        return EXIT_INPUT
    try:
        return COMMANDS[ns.command](ns)
    except ErlAuditError as err:
        say(f"error: {cell(str(err))}", err=True)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print("interrupted.", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception:
        import traceback

        say(traceback.format_exc().rstrip("\n"), err=True)
        print(
            "error: internal error in erl-audit (a bug: please report it with the traceback above).",
            file=sys.stderr,
        )
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
