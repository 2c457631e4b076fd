"""The ``erl-audit`` command line: the one place that wires readers, core and reports.

The parser is cheap to import; heavy modules load inside the subcommand that needs them.
The project's own errors (:class:`~erl_audit.errors.ErlAuditError`) become
``error: <sentence>`` and exit code 2 here, in one place; anything else is a bug and exits 3
with its traceback.

Exit codes: 0 clean, 1 findings at or above ``--fail-on`` (or a log failed in a fleet),
2 bad input or usage, 3 internal error.
"""

from __future__ import annotations

import argparse
import sys
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from erl_audit.errors import ErlAuditError, UsageError

EXIT_OK, EXIT_FINDINGS, EXIT_INPUT, EXIT_INTERNAL = 0, 1, 2, 3

_EPILOG_MAIN = """\
examples:
  erl-audit simulate -o sample_logs                 all scenarios S0-S9, both variants, MCAP + CSV
  erl-audit audit sample_logs -o audit_out          audit every log in a folder, print Table I
  erl-audit audit drive.mcap --no-rrd -o out        one log, HTML report and audit.json only
  erl-audit info drive.mcap                         what a log holds and how it will be read
  erl-audit view out/S3_eco_only/audit.rrd          open the trust timeline in Rerun
  erl-audit config > my.toml                        the default configuration, to edit
"""


@dataclass(frozen=True)
class AuditOptions:
    """What ``erl-audit audit`` was asked to do (the Namespace stops at the CLI boundary)."""

    paths: tuple[Path, ...]
    out: Path
    config_path: Path | None = None
    mapping: Path | None = None
    route: Path | None = None
    html: bool = True
    rrd: bool = True
    fail_on: str = "critical"
    jobs: int = 0
    engine: str = "local"
    scheduler: str | None = None
    force: bool = False
    connect: str | None = None
    overrides: tuple[tuple[str, Any], ...] = field(default=())


def _add_input(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("input")
    g.add_argument("--mapping", type=Path, help="TOML mapping of channels to topics/files/fields")
    g.add_argument("--route", type=Path, help="GeoJSON route (lane centerline + stop bars)")


def _add_monitor(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("monitor")
    g.add_argument("--config", type=Path, help="TOML configuration (see `erl-audit config`)")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="erl-audit",
        description="Audit drive logs against the Integrity-Gated Eco-CACC trust monitor (ERL).",
        epilog=_EPILOG_MAIN,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    from erl_audit import __version__

    parser.add_argument("--version", action="version", version=f"erl-audit {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    pa = sub.add_parser(
        "audit",
        help="audit logs (files or folders) and write audit.json, report.html, audit.rrd",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n  erl-audit audit sample_logs -o audit_out\n"
        "  erl-audit audit a.mcap b.mcap --fail-on major -o out\n"
        "  erl-audit audit fleet/ --jobs 2 --engine dask -o out\n",
    )
    pa.add_argument(
        "paths",
        nargs="+",
        type=Path,
        metavar="PATH",
        help="a log file, a CSV log folder, or a folder of logs",
    )
    _add_input(pa)
    _add_monitor(pa)
    go = pa.add_argument_group("output")
    go.add_argument(
        "-o",
        "--out",
        type=Path,
        default=Path("audit_out"),
        help="output folder (default: audit_out)",
    )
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
    gr = pa.add_argument_group("execution")
    gr.add_argument(
        "--jobs", type=int, default=0, help="parallel workers (default: number of cores)"
    )
    gr.add_argument(
        "--engine",
        choices=("local", "dask"),
        default="local",
        help="local processes or a Dask cluster",
    )
    gr.add_argument(
        "--scheduler", metavar="ADDR", help="Dask scheduler address (default: a local cluster)"
    )
    gr.add_argument(
        "--force", action="store_true", help="re-audit logs whose input and config are unchanged"
    )

    pi = sub.add_parser(
        "info",
        help="print what a log holds: topics, schemas, counts, rates, the inferred channel map",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n  erl-audit info drive.mcap\n  erl-audit info drive.mcap --mapping-template map.toml\n",
    )
    pi.add_argument("path", type=Path, metavar="PATH")
    _add_input(pi)
    pi.add_argument(
        "--mapping-template", type=Path, metavar="FILE", help="write a mapping file to start from"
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
    pv.add_argument("path", nargs="+", type=Path, metavar="PATH")
    _add_input(pv)
    _add_monitor(pv)
    pv.add_argument("--web-port", type=int, default=9090)
    pv.add_argument("--grpc-port", type=int, default=9876)
    pv.add_argument(
        "--web", action="store_true", help="serve the web viewer even when a display exists"
    )

    pc = sub.add_parser("config", help="print the default configuration as TOML")
    pc.add_argument("--config", type=Path, help="print this configuration (validated) instead")

    pw = sub.add_parser(
        "sweep",
        help="re-run monitor and gate over a parameter grid (which τ_safe should this fleet use?)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n  erl-audit sweep sample_logs --set tau_safe=0.30:0.60:0.05 -o sweep_out\n",
    )
    pw.add_argument("paths", nargs="+", type=Path, metavar="PATH")
    pw.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=A:B:STEP",
        dest="grid",
        help="a parameter range",
    )
    _add_input(pw)
    _add_monitor(pw)
    pw.add_argument("-o", "--out", type=Path, default=Path("sweep_out"))
    pw.add_argument("--jobs", type=int, default=0)
    return parser


# --------------------------------------------------------------------------- wiring


def load_config(path: Path | None) -> Any:
    from erl_audit.config import AuditConfig

    return AuditConfig() if path is None else AuditConfig.from_toml(path)


def open_log(path: Path, mapping: Path | None = None, route: Path | None = None) -> Any:
    import readers

    kwargs: dict[str, Any] = {}
    if mapping is not None:
        kwargs["mapping"] = mapping
    if route is not None:
        kwargs["route"] = route
    return readers.open_log(path, **kwargs)


def find_logs(paths: Sequence[Path]) -> list[Path]:
    import readers

    out: list[Path] = []
    for p in paths:
        if p.is_dir() and readers.reader_for(p) is None:
            found = readers.find_logs(p)
            if not found:
                raise UsageError(
                    f"Found no drive logs (.mcap files or CSV log folders) under {str(p)!r}."
                )
            out.extend(found)
        elif not p.exists():
            raise UsageError(f"No such file or folder: {str(p)!r}.")
        else:
            out.append(p)
    return out


@dataclass(frozen=True)
class LogSummary:
    """One audited log, as the CLI prints it and the fleet index lists it."""

    path: str
    log_id: str
    scenario: str
    variant: str
    verdict: str
    trigger_s: float | None
    clearance_m: float | None
    energy_kj: float | None
    gated_from: str  # "recorded" or "counterfactual": whose metrics the row shows
    worst: str
    out_dir: str
    error: str = ""


def summarize(result: Any, path: Path, out_dir: Path) -> LogSummary:
    ap = result.approaches[0]
    start = result.start_ns
    # the ERL-gated drive: the recorded one when the vehicle was gated, else the counterfactual
    use_cf = ap.counterfactual is not None and ap.outcome not in ("confirmed", "none")
    d = ap.counterfactual if use_cf else ap.recorded
    return LogSummary(
        path=str(path),
        log_id=result.log.meta.log_id,
        scenario=result.log.meta.scenario,
        variant=result.log.meta.variant,
        verdict=result.verdict,
        trigger_s=None if ap.trigger_ns is None else (ap.trigger_ns - start) / 1e9,
        clearance_m=d.clearance_m,
        energy_kj=d.energy_traction_kj,
        gated_from="counterfactual" if use_cf else "recorded",
        worst=result.worst(),
        out_dir=str(out_dir),
    )


def process_log(path: Path, opts: AuditOptions) -> LogSummary:
    """Read, audit and write every output of one log (the unit of work of a fleet run)."""
    from erl_audit.audit import audit
    from erl_audit.output import write_core_outputs

    config = load_config(opts.config_path)
    log = open_log(path, opts.mapping, opts.route)
    result = audit(log, config)
    folder = write_core_outputs(result, opts.out)
    if opts.html:
        from reports.html import write_report

        write_report(result, folder / "report.html")
    if opts.rrd:
        from reports.rerun_log import write_rrd

        write_rrd(result, folder / "audit.rrd")
    if opts.connect:
        from reports.rerun_log import stream_to

        stream_to(result, opts.connect)
    return summarize(result, path, folder)


def _fmt(v: float | None, spec: str, na: str = "N/A") -> str:
    return na if v is None else format(v, spec)


def table_i(rows: Sequence[LogSummary]) -> str:
    """The summary in the shape of the paper's Table I."""
    head = f"{'log':<24} {'scenario':<9} {'trigger [s]':>11} {'clear. [m]':>10} {'energy [kJ]':>11}  {'from':<14} verdict"
    lines = [head, "-" * len(head)]
    for r in rows:
        if r.error:
            lines.append(
                f"{r.log_id:<24} {'':<9} {'':>11} {'':>10} {'':>11}  {'':<14} ERROR: {r.error}"
            )
            continue
        lines.append(
            f"{r.log_id[:24]:<24} {r.scenario[:9]:<9} {_fmt(r.trigger_s, '.1f'):>11} "
            f"{_fmt(r.clearance_m, '.1f'):>10} {_fmt(r.energy_kj, '.1f'):>11}  {r.gated_from:<14} {r.verdict}"
        )
    lines.append("")
    lines.append(
        "trigger: first τ < τ_safe while the belief is before the stop bar; clearance and energy "
        "of the ERL-gated drive ('recorded' when the vehicle was gated, else the counterfactual)."
    )
    return "\n".join(lines)


def _fails(worst: str, fail_on: str) -> bool:
    from erl_audit.result import SEVERITY_RANK

    return fail_on != "never" and SEVERITY_RANK[worst] >= SEVERITY_RANK[fail_on]


def cmd_audit(ns: argparse.Namespace) -> int:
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
    load_config(opts.config_path)  # a bad config fails once, before any work
    paths = find_logs(opts.paths)
    opts.out.mkdir(parents=True, exist_ok=True)
    from erl_audit.fleet import run_fleet

    rows = run_fleet(paths, opts, process_log)
    print(table_i(rows))
    failed = [r for r in rows if r.error]
    if len(paths) == 1 and failed:
        raise_input(failed[0].error)
    bad = any(_fails(r.worst, opts.fail_on) for r in rows if not r.error)
    return EXIT_FINDINGS if failed or bad else EXIT_OK


def raise_input(message: str) -> None:
    from erl_audit.errors import InputError

    raise InputError(message)


def cmd_simulate(ns: argparse.Namespace) -> int:
    from erl_audit.simulate import SCENARIOS, VARIANTS, simulate
    from readers.native_csv import write_csv
    from readers.native_mcap import write_mcap

    ids = ns.scenario or list(SCENARIOS)
    for s in ids:
        if s not in SCENARIOS:
            raise UsageError(f"Unknown scenario {s!r}; choose from {', '.join(SCENARIOS)}.")
    variants = ns.variant or list(VARIANTS)
    formats = ns.formats or ["mcap", "csv"]
    out: Path = ns.out
    out.mkdir(parents=True, exist_ok=True)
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
    print(f"wrote {n} log(s) to {out}")
    return EXIT_OK


def cmd_info(ns: argparse.Namespace) -> int:
    import readers

    info: Callable[..., str] | None = getattr(readers, "describe", None)
    if info is not None:
        text = info(ns.path, mapping=ns.mapping, template=ns.mapping_template)
        print(text)
        return EXIT_OK
    log = open_log(ns.path, ns.mapping, ns.route)
    print(f"log {log.meta.log_id!r}  frame {log.frame}  {log.message_count} rows")
    for name, t in log.channels.items():
        span = (int(t.t_ns[-1]) - int(t.t_ns[0])) / 1e9
        rate = (len(t) - 1) / span if span > 0 else 0.0
        src = log.meta.channel_map.get(name, "")
        print(f"  {name:<10} {len(t):>8} rows  {rate:7.2f} Hz  {span:8.1f} s  {src}")
    return EXIT_OK


def cmd_view(ns: argparse.Namespace) -> int:
    from reports.rerun_log import run_view

    rrds: list[Path] = []
    for p in ns.path:
        if p.suffix == ".rrd":
            if not p.exists():
                raise UsageError(f"No such file: {str(p)!r}.")
            rrds.append(p)
            continue
        import tempfile

        from erl_audit.audit import audit
        from reports.rerun_log import write_rrd

        result = audit(open_log(p, ns.mapping, ns.route), load_config(ns.config))
        tmp = Path(tempfile.mkdtemp(prefix="erl-audit-view-"))
        rrds.append(write_rrd(result, tmp / "audit.rrd"))
    return run_view(
        rrds, web_port=ns.web_port, grpc_port=ns.grpc_port, open_native=False if ns.web else None
    )


def cmd_config(ns: argparse.Namespace) -> int:
    print(load_config(ns.config).to_toml(), end="")
    return EXIT_OK


def cmd_sweep(ns: argparse.Namespace) -> int:
    from erl_audit.sweep import run_sweep_cli

    code: int = run_sweep_cli(ns)
    return code


COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {
    "audit": cmd_audit,
    "simulate": cmd_simulate,
    "info": cmd_info,
    "view": cmd_view,
    "config": cmd_config,
    "sweep": cmd_sweep,
}


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    ns = parser.parse_args(argv)
    if ns.command is None:
        parser.print_help()
        return EXIT_INPUT
    try:
        return COMMANDS[ns.command](ns)
    except ErlAuditError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_INPUT
    except Exception:
        traceback.print_exc()
        print(
            "error: internal error in erl-audit (a bug: please report it with the traceback above).",
            file=sys.stderr,
        )
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
