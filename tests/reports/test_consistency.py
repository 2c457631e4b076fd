"""Every number a person reads in report.html and index.html agrees with the artifacts.

Over every sample log and a set of hand-made logs (a lead, no SPaT, 2-D, no truth, several
bars) audited through the CLI, each report's verdict box, narrative, metric and event tables
and findings table is parsed and every number checked against audit.json within its displayed
precision (shown with d decimals, it must equal the audit.json value rounded to d decimals,
half even or half away from zero); the fleet index's numbers are checked against
logs.parquet. Numbers in free sentences must be one of the values audit.json holds for that
finding or approach (or a time, share, difference of them); table cells are checked against
the one field they show.
"""

from __future__ import annotations

import dataclasses
import html
import json
import math
import re
import shutil
from collections.abc import Iterable, Iterator, Mapping
from datetime import UTC, datetime
from decimal import ROUND_HALF_EVEN, ROUND_HALF_UP, Decimal
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from erl_audit.model import DriveLog, LogMeta, Route, StopBar
from erl_audit.simulate import simulate

pytestmark = pytest.mark.slow

SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"
NS = 1_000_000_000
#: a number as shown: optional sign (hyphen or minus, not the en dash of a range), digits
NUM = re.compile(r"(?<![\w.·/])([-+−]?)(\d+(?:\.\d+)?)(?![\w.]*\d)(?!\w)")
UTC_FULL = re.compile(r"(\d{4}-\d\d-\d\d) (\d\d:\d\d:\d\d(?:\.\d+)?) UTC")
UTC_SHORT = re.compile(r"(?<![\d-])(\d\d:\d\d:\d\d\.\d+) UTC")
#: names and formulas whose digits are not quantities
NOT_NUMBERS = re.compile(
    r"Theorem \d|Lemma \d(?:'s)?|Table I|assumption \w+|ln\(1/τ[^)]*\)|σ_r·ln\(1/τ\)"
    r"|\bS\d\b|\bF\d+\b|[gτσ]_\w+|1-D|2-D|m/s²|m/s|kJ|r̄|[Aa]pproach \d+|signal group \d+"
)


class Counter:
    def __init__(self) -> None:
        self.n = 0
        self.bad: list[str] = []

    def check(self, ok: bool, what: str) -> None:
        self.n += 1
        if not ok:
            self.bad.append(what)


def decimals(shown: str) -> int:
    return len(shown.split(".")[1]) if "." in shown else 0


def agrees(shown: str, value: float | None) -> bool:
    """``shown`` (a decimal string, maybe signed) is ``value`` rounded to its decimals."""
    if value is None or not math.isfinite(value):
        return False
    s = shown.replace("−", "-").lstrip("+")
    q = Decimal(1).scaleb(-decimals(s))
    want = Decimal(s)
    v = Decimal(repr(float(value)))
    return any(v.quantize(q, rounding=r) == want for r in (ROUND_HALF_EVEN, ROUND_HALF_UP))


def leaves(obj: object) -> Iterator[tuple[str, float]]:
    """Every numeric leaf of a JSON value, with its key."""
    stack: list[tuple[str, object]] = [("", obj)]
    while stack:
        key, o = stack.pop()
        if isinstance(o, Mapping):
            stack.extend((str(k), v) for k, v in o.items())
        elif isinstance(o, list | tuple):
            stack.extend((key, v) for v in o)
        elif isinstance(o, bool) or o is None:
            continue
        elif isinstance(o, int | float):
            yield key, float(o)


def pool_of(objs: Iterable[object], start_ns: int) -> list[float]:
    """The values a sentence may show: the numeric leaves of ``objs`` (times as s from the
    log start), their magnitudes, shares as percentages."""
    out: list[float] = []
    for o in objs:
        for key, v in leaves(o):
            if key.endswith("_ns") or (key == "" and v > 1e17):
                v = (v - start_ns) / NS
            out.extend((v, abs(v)))
            if abs(v) <= 1.0:
                out.append(100 * abs(v))
    return out


def in_pool(shown: str, pool: Iterable[float]) -> bool:
    return any(agrees(shown, v) for v in pool)


def must(m: re.Match[str] | None) -> re.Match[str]:
    assert m is not None
    return m


def text_of(fragment: str) -> str:
    return html.unescape(re.sub(r"<[^>]+>", "", fragment))


def section(page: str, name: str) -> str:
    m = re.search(rf'<section id="{name}">(.*?)</section>', page, re.S)
    assert m is not None, name
    return m.group(1)


def cells(row: str) -> list[str]:
    return [c for c in re.findall(r"<t[dh][^>]*>(.*?)</t[dh]>", row, re.S)]


def utc_ns(date: str, clock: str) -> int:
    whole, _, frac = clock.partition(".")
    d = datetime.strptime(f"{date} {whole}", "%Y-%m-%d %H:%M:%S").replace(tzinfo=UTC)
    return int(d.timestamp()) * NS + (int(frac.ljust(9, "0")) if frac else 0)


def check_sentence(
    c: Counter, sentence: str, pool: list[float], ns_pool: list[int], where: str, start_ns: int
) -> None:
    """Every number and UTC time in ``sentence`` is in ``pool`` / ``ns_pool``."""
    date0 = datetime.fromtimestamp(start_ns // NS, UTC).strftime("%Y-%m-%d")
    for m in UTC_FULL.finditer(sentence):
        t = utc_ns(m.group(1), m.group(2))
        prec = 10 ** (9 - decimals(m.group(2)))
        c.check(any(abs(t - x) < prec for x in ns_pool), f"{where}: UTC {m.group(0)}")
    for m in UTC_SHORT.finditer(sentence):
        t = utc_ns(date0, m.group(1))
        c.check(any(abs(t - x) < 1_000_000 for x in ns_pool), f"{where}: UTC {m.group(0)}")
    rest = NOT_NUMBERS.sub(" ", UTC_SHORT.sub(" ", UTC_FULL.sub(" ", sentence)))
    for m in NUM.finditer(rest):
        shown = m.group(1).replace("−", "-") + m.group(2)
        ok = in_pool(shown, pool) or in_pool(m.group(2), pool)
        c.check(ok, f"{where}: {shown!r} in {sentence!r}")


# --- the logs --------------------------------------------------------------------------


def _with(
    log: DriveLog, *, drop: tuple[str, ...] = (), add: Mapping[str, Any] | None = None, **meta: Any
) -> DriveLog:
    ch = {k: v for k, v in log.channels.items() if k not in drop}
    ch.update(add or {})
    return DriveLog(ch, dataclasses.replace(log.meta, **meta), log.quality)


def hand_made() -> dict[str, DriveLog]:
    s3 = simulate("S3", "eco_only")
    s0 = simulate("S0", "eco_only")
    s5 = simulate("S5", "eco_only")
    t = np.asarray(s0.channels["odometry"]["t_ns"])[::5]
    n = len(t)
    lead = {
        "t_ns": t,
        "gap_m": np.linspace(40.0, 3.0, n),
        "lead_speed_mps": np.full(n, 6.0),
        "lead_accel_mps2": np.zeros(n),
    }
    bar1 = s3.meta.route.stop_bars[0] if s3.meta.route is not None else StopBar(150.0, 1)
    tp = np.asarray(s0.channels["odometry"]["t_ns"])
    x = np.linspace(0.0, 200.0, len(tp))
    planar = DriveLog(
        {
            "odometry": {"t_ns": tp, "speed_mps": np.full(len(tp), 200.0 / 30.0)},
            "belief": {"t_ns": tp, "x_m": x + 0.5, "y_m": 0.5 * x},
            "gnss": {"t_ns": tp[::5], "x_m": x[::5] + 1.0, "y_m": 0.5 * x[::5]},
            "lidar": {"t_ns": tp[::5], "x_m": x[::5], "y_m": 0.5 * x[::5] + 0.3},
        },
        LogMeta(log_id="H_planar", vehicle_id="hand-2"),
    )
    return {
        "H_lead": _with(s0, add={"lead": lead}, log_id="H_lead", vehicle_id="hand-1"),
        "H_no_spat": _with(s3, drop=("spat",), log_id="H_no_spat", vehicle_id="hand-1"),
        "H_no_truth": _with(s5, drop=("truth",), log_id="H_no_truth", vehicle_id="hand-1"),
        "H_planar": planar,
        "H_two_bars": _with(
            s3,
            log_id="H_two_bars",
            vehicle_id="hand-2",
            route=Route((bar1, StopBar(230.0, bar1.signal_group, 2, "second bar"))),
        ),
    }


@pytest.fixture(scope="module")
def audited(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """Two fleet output folders: the sample logs and the hand-made logs."""
    from erl_audit.app import cli
    from erl_audit.app.exit_codes import EXIT_FINDINGS, EXIT_OK
    from readers.native_mcap import write_mcap

    root = tmp_path_factory.mktemp("consistency")
    logs = root / "hand_made"
    logs.mkdir()
    for name, log in hand_made().items():
        write_mcap(log, logs / f"{name}.mcap")
    outs = []
    for sample in ("S3_eco_only", "S6_eco_only"):  # two sample logs with a Rerun recording
        shutil.copy(SAMPLES / f"{sample}.mcap", logs / f"{sample}.mcap")
    for src, name, rrd in ((SAMPLES, "samples", ["--no-rrd"]), (logs, "hand", [])):
        out = root / name
        code = cli.main(["audit", str(src), "-o", str(out), *rrd, "--jobs", "2"])
        assert code in (EXIT_OK, EXIT_FINDINGS), code
        outs.append(out)
    return outs


# --- the report ------------------------------------------------------------------------


METRICS: dict[str, str] = {
    "clearance to the stop bar": "clearance_m",
    "rest / end position s": "rest_s_m",
    "traction energy": "energy_traction_kj",
    "battery energy": "energy_battery_kj",
    "minimum lead gap": "min_gap_m",
}


def check_report(c: Counter, folder: Path, start_ns: int) -> None:
    page = (folder / "report.html").read_text(encoding="utf-8")
    a = json.loads((folder / "audit.json").read_text(encoding="utf-8"))
    cfg = a["manifest"]["config"]
    findings = a["findings"]
    approaches = {ap["index"]: ap for ap in a["approaches"]}
    where = folder.name
    cfg_pool = pool_of([cfg], start_ns)
    check_figures(c, page, a, start_ns, where)

    # verdict box
    summ = section(page, "summary")
    m = re.search(r'<div class="word">(\w+)</div>', summ)
    c.check(m is not None and m.group(1) == a["verdict"], f"{where}: verdict")
    for sev, n in re.findall(r'<span class="sev (\w+)">\w+</span> (\d+)</span>', summ):
        c.check(int(n) == sum(f["severity"] == sev for f in findings), f"{where}: {sev} count")
    by_sentence = {f["sentence"]: f for f in findings}
    for li in re.findall(r"<li>(.*?)</li>", summ, re.S):
        sentence = text_of(re.sub(r'<span class="sev \w+">\w+</span>\s*', "", li))
        f = by_sentence.get(sentence)
        c.check(f is not None, f"{where}: headline {sentence!r} is a finding's sentence")
        if f is not None:
            check_finding_sentence(c, f, approaches, cfg, start_ns, where)

    # the misleading-tick counts of the findings add up to the integrity counts
    for cls, n in a["integrity_ticks"].items():
        if cls != "evaluated":
            ticks = sum(
                f["evidence"].get("ticks", 0)
                for f in findings
                if f["kind"] == "bound_violation" and f["evidence"].get("class") == cls
            )
            c.check(ticks == n, f"{where}: {cls} ticks {ticks} vs {n}")

    # the findings table, row by row against audit.json's findings in order
    rows = re.findall(r'<tr id="finding-\d+">(.*?)</tr>', section(page, "findings"), re.S)
    c.check(len(rows) == len(findings), f"{where}: findings rows")
    for row, f in zip(rows, findings, strict=False):
        td = cells(row)
        c.check(text_of(td[1]).replace("\u200b", "") == f["kind"], f"{where}: kind")
        c.check(text_of(td[2]) == f["severity"], f"{where}: severity")
        ap = text_of(td[3])
        c.check(ap == ("log" if f["approach"] < 0 else str(f["approach"] + 1)), f"{where}: ap")
        for shown, key in ((text_of(td[4]), "t_start_ns"), (text_of(td[5]), "t_end_ns")):
            c.check(agrees(shown, (f[key] - start_ns) / NS), f"{where}: {f['kind']} {key}")
        what = td[6]
        ev = re.search(r'<span class="ev">(.*?)</span>', what, re.S)
        sentence = text_of(what[: ev.start()] if ev else what)
        c.check(sentence == f["sentence"], f"{where}: sentence of {f['kind']}")
        check_finding_sentence(c, f, approaches, cfg, start_ns, where)
        if ev:
            check_evidence(c, text_of(ev.group(1)), f, where)

    # the narratives, one per approach, in order
    narrs = re.findall(
        r'<div class="narr" id="approach-(\d+)">(.*?)(?=<div class="narr"|$)',
        section(page, "approaches"),
        re.S,
    )
    c.check(len(narrs) == len(approaches), f"{where}: narratives")
    for num, body in narrs:
        ap = approaches[int(num) - 1]
        rec, cf = ap["recorded"], ap["counterfactual"]
        own = [
            ap,
            *([f["evidence"], f["attribution"]] for f in findings if f["approach"] == ap["index"]),
        ]
        ns_pool = [int(v) for k, v in leaves(own) if k.endswith("_ns") or v > 1e17]
        if ap["revocation_ns"] is not None:  # the gated vehicle brakes at revocation + t_r
            ns_pool.append(ap["revocation_ns"] + round(cfg["t_r_s"] * NS))
        pool = [*pool_of([own, ns_pool], start_ns), *cfg_pool, *derived(ap, cfg)]
        head = text_of(must(re.search(r"<h3>(.*?)(?:<span|</h3>)", body, re.S)).group(1))
        c.check(head.startswith(f"Approach {ap['index'] + 1} "), f"{where}: heading {head!r}")
        check_sentence(c, head, pool, ns_pool, f"{where} heading", start_ns)
        para = text_of(must(re.search(r"<p>(.*?)</p>", body, re.S)).group(1))
        check_sentence(c, para, pool, ns_pool, f"{where} narrative {num}", start_ns)
        tables = re.findall(r"<tbody>(.*?)</tbody>", body, re.S)
        for row in re.findall(r"<tr>(.*?)</tr>", tables[0], re.S):
            label, r_s, g_s = (text_of(x) for x in cells(row))
            column = next((v for k, v in METRICS.items() if label.startswith(k)), None)
            for shown, side in ((r_s, rec), (g_s, cf)):
                value = NUM.search(shown.replace("−", "-"))
                if value is None:
                    if label == "came to rest" and side is not None:
                        c.check(shown == ("yes" if side["stopped"] else "no"), f"{where}: rest")
                    elif label == "ran the red" and side is not None:
                        c.check(shown == ("YES" if side["ran_red"] else "no"), f"{where}: red")
                    continue
                c.check(column is not None and side is not None, f"{where}: metric {label!r}")
                if column is not None and side is not None:
                    v = side[column]
                    c.check(
                        agrees(value.group(1) + value.group(2), v),
                        f"{where}: {label} {shown!r} vs {v}",
                    )
        for row in re.findall(r"<tr>(.*?)</tr>", tables[1], re.S):
            label, s, utc = (text_of(x) for x in cells(row))
            check_sentence(c, f"{s} {utc}", pool, ns_pool, f"{where} event {label!r}", start_ns)
            want: str | None = {"approach start": "t_start_ns", "approach end": "t_end_ns"}.get(
                label
            )
            if label.startswith("Table I trigger"):
                want = "trigger_ns"
            if want is not None:
                got = NUM.search(s)
                c.check(
                    got is not None and agrees(got.group(2), (ap[want] - start_ns) / NS),
                    f"{where}: {label} {s}",
                )


def derived(ap: Mapping[str, Any], cfg: Mapping[str, Any]) -> list[float]:
    """Quantities the narrative computes from two audit.json values."""
    out: list[float] = []
    rec, cf = ap["recorded"], ap["counterfactual"]
    if cf is not None:
        for k in ("energy_traction_kj", "energy_battery_kj"):
            d = cf[k] - rec[k]
            out += [d, abs(d)]
            if rec[k]:
                out += [100 * d / rec[k], abs(100 * d / rec[k])]
    return out


def check_finding_sentence(
    c: Counter,
    f: Mapping[str, Any],
    approaches: Mapping[int, Any],
    cfg: Mapping[str, Any],
    start_ns: int,
    where: str,
) -> None:
    objs: list[object] = [
        f["evidence"],
        f["attribution"],
        f["intervals_ns"],
        {"t_start_ns": f["t_start_ns"], "t_end_ns": f["t_end_ns"]},
        cfg,
    ]
    ap = approaches.get(f["approach"])
    if ap is not None:
        objs.append(ap)
    ev = f["evidence"]
    if isinstance(ev.get("max_error_m"), float) and isinstance(ev.get("alert_limit_m"), float):
        objs.append([ev["max_error_m"] - ev["alert_limit_m"]])  # "… m past the alert limit"
    ns_pool = [int(v) for k, v in leaves(objs) if k.endswith("_ns") or v > 1e17]
    check_sentence(
        c, f["sentence"], pool_of(objs, start_ns), ns_pool, f"{where} {f['kind']}", start_ns
    )


def check_evidence(c: Counter, ev: str, f: Mapping[str, Any], where: str) -> None:
    """``key = value`` pairs of the evidence line against the finding's evidence."""
    evidence = f["evidence"]
    for key, shown in re.findall(r"(\w+) = ([-+−]?\d+(?:\.\d+)?)(?=;|$)", ev):
        if key in evidence and isinstance(evidence[key], int | float):
            c.check(agrees(shown, evidence[key]), f"{where}: evidence {key} {shown}")
    words = {True: "yes", False: "no", None: "n/a"}
    for key, shown in re.findall(r"(\w+) = (yes|no|n/a)(?=;|$)", ev):
        value = evidence.get(key, "absent")
        c.check(
            (value is None or isinstance(value, bool)) and words[value] == shown,
            f"{where}: evidence {key} {shown} vs {value!r}",
        )


# --- the fleet index -------------------------------------------------------------------


INDEX_COLUMNS: dict[str, str] = {
    "confirmed_revocation": "n_confirmed_revocation",
    "missed_revocation": "n_missed_revocation",
    "inadmissible_authority": "n_inadmissible_authority",
    "point_of_no_return": "n_point_of_no_return",
    "bound_violation": "n_bound_violation",
    "recorded_hazard": "n_recorded_hazard",
    "data_quality": "n_data_quality",
    "configuration": "n_configuration",
}


def check_index(c: Counter, out: Path) -> None:
    page = (out / "index.html").read_text(encoding="utf-8")
    logs = pd.read_parquet(out / "logs.parquet")
    per_log = logs.groupby("log_key", sort=False)
    heads = re.search(r'<table id="logs".*?<thead><tr>(.*?)</tr>', page, re.S)
    assert heads is not None
    titles = [
        (m.group(1) or "") + "|" + text_of(m.group(2))
        for m in re.finditer(r'<th[^>]*?(?:title="([^"]*)")?[^>]*>(.*?)</th>', heads.group(1))
    ]
    body = page[heads.end() :].split("</tbody>")[0]
    rows = re.findall(r"<tr data-verdict[^>]*>(.*?)</tr>", body, re.S)
    c.check(len(rows) == per_log.ngroups, f"{out.name}: index rows")
    for row in rows:
        key = re.search(r'href="([^"/]+)/report.html"', row)
        assert key is not None
        g = per_log.get_group(key.group(1))
        first = g.iloc[0]
        td = cells(row)
        opens = re.findall(r"<td([^>]*)>", row)
        for tip in re.findall(r'title="([^"]*)"', row):
            check_tooltip(c, html.unescape(tip), g, str(key.group(1)))
        for title, cell, attrs in zip(titles, td, opens, strict=True):
            name = title.split("|")[0]
            v = html.unescape(cell)
            shown = text_of(cell).split(" ")[0]
            data_v = re.search(r'data-v="([-\d.e]+)"', attrs)
            if data_v is not None and name not in INDEX_COLUMNS:  # the sort key, full precision
                column = {"|min τ": "min_tau", "|trigger [s]": "trigger_s"}.get(
                    "|" + title.split("|")[1]
                )
                if column is not None:
                    sort_keys = [float(x) for x in g[column].dropna()]
                    c.check(
                        any(
                            math.isclose(float(data_v.group(1)), x, rel_tol=1e-5) for x in sort_keys
                        ),
                        f"{key}: data-v of {title}",
                    )
            if name in INDEX_COLUMNS:
                c.check(int(shown) == int(first[INDEX_COLUMNS[name]]), f"{key}: {name}")
            elif title.endswith("|min τ"):
                c.check(agrees(shown, float(g["min_tau"].min())), f"{key}: min τ {shown}")
            elif title.endswith("|trigger [s]") and shown not in ("", "—", "–"):
                c.check(agrees(shown, float(g["trigger_s"].dropna().iloc[0])), f"{key}: trig")
            elif title.endswith("|recorded clearance [m]") and shown not in ("", "—", "–"):
                vals = g["recorded_clearance_m"].dropna()
                c.check(any(agrees(shown, float(x)) for x in vals), f"{key}: rec clr {shown}")
            elif title.endswith("|gated clearance [m]") and shown not in ("", "—", "–"):
                vals = g["gated_clearance_m"].dropna()
                c.check(any(agrees(shown, float(x)) for x in vals), f"{key}: gated {shown}")
            elif title.endswith("|recorded hazard"):
                red = bool(g["recorded_ran_red"].fillna(False).astype(bool).any())
                words = text_of(cell)
                c.check(("ran red" in words) == red, f"{key}: ran red {words!r}")
                gap = re.search(r"gap (\d+\.\d) m", words)
                hazard = bool(g["recorded_hazard"].fillna(False).astype(bool).any())
                c.check((gap is not None) == (hazard and not red), f"{key}: gap {words!r}")
                if gap is not None:
                    low = float(g["recorded_min_gap_m"].min())
                    c.check(agrees(gap.group(1), low), f"{key}: gap {words!r} vs {low}")
            elif title.endswith("|start (UTC)"):
                when = must(re.match(r"(\S+) (\S+)", text_of(cell)))
                t = utc_ns(when.group(1), when.group(2))
                c.check(t == int(first["start_ns"]) // NS * NS, f"{key}: start {when.group(0)}")
            elif title.endswith("|verdict"):
                c.check(shown == first["verdict"], f"{key}: verdict")
            del v
    # the header's verdict counts
    head = re.search(r"Verdicts:(.*?)</p>", page, re.S)
    assert head is not None
    verdicts = per_log["verdict"].first()
    for word, n in re.findall(r"&nbsp;(\w+)&nbsp;</span> (\d+)", head.group(1)):
        c.check(int(n) == int((verdicts == word).sum()), f"{out.name}: {word} count")
    # the pooled rates, the "all vehicles" row
    rates = re.search(r'<table id="rates">.*?<tbody>(.*?)</tbody>', page, re.S)
    assert rates is not None
    allrow = cells(re.findall(r"<tr>(.*?)</tr>", rates.group(1), re.S)[0])
    aps = logs[logs["approach"].notna()]
    nums = [text_of(x) for x in allrow[1:]]
    c.check(int(nums[0]) == per_log.ngroups, "logs")
    c.check(int(nums[2]) == len(aps), "approaches")
    for shown, col in zip(
        nums[3:8], ("revocation_required", "missed", "late", "confirmed", "spurious"), strict=True
    ):
        n, pct = re.match(r"(\d+) \((\d+) %\)", shown).groups()  # type: ignore[union-attr]
        k = int(aps[col].fillna(False).astype(bool).sum())
        c.check(int(n) == k, f"rates {col}")
        c.check(agrees(pct, 100 * k / max(len(aps), 1)), f"rates {col} %")
    hz, prev = (int(x) for x in nums[8].split(" / "))
    c.check(hz == int(aps["recorded_hazard"].fillna(False).astype(bool).sum()), "hazards")
    c.check(prev == int(aps["hazard_prevented"].fillna(False).astype(bool).sum()), "prevented")


TOOLTIP = re.compile(
    r"recorded: clearance (?P<rec>\S+) m(?P<red>, ran red)?(?:, min gap (?P<gap>\S+) m)?; "
    r"ERL-gated \((?P<src>counterfactual|= recorded)\): clearance (?P<gated>\S+) m"
)


def check_tooltip(c: Counter, tip: str, g: pd.DataFrame, key: str) -> None:
    """An index row's outcome tooltip against the log's rows of logs.parquet: the recorded
    clearance, red crossing and minimum gap, and the gated clearance with whose it is."""
    m = TOOLTIP.fullmatch(tip)
    c.check(m is not None, f"{key}: tooltip {tip!r}")
    if m is None:
        return
    rows = [r for _, r in g.iterrows()]
    hit = [
        r
        for r in rows
        if agrees(m.group("rec"), r["recorded_clearance_m"])
        and agrees(m.group("gated"), r["gated_clearance_m"])
    ]
    c.check(bool(hit), f"{key}: tooltip clearances {tip!r}")
    for r in hit[:1]:
        c.check(bool(m.group("red")) == bool(r["recorded_ran_red"]), f"{key}: tooltip red")
        gap = r["recorded_min_gap_m"]
        has_gap = gap is not None and math.isfinite(gap)
        c.check((m.group("gap") is not None) == has_gap, f"{key}: tooltip gap {tip!r}")
        if m.group("gap") is not None:
            c.check(agrees(m.group("gap"), float(gap)), f"{key}: tooltip gap {tip!r}")
        src = "counterfactual" if m.group("src") == "counterfactual" else "recorded"
        c.check(src == r["gated_from"], f"{key}: tooltip gated_from {tip!r}")


# --- the figures -----------------------------------------------------------------------


SVG = re.compile(r'<svg\b[^>]*\bid="([\w-]+)"[^>]*>(.*?)</svg>', re.S)
TICK = re.compile(
    r'<text x="([-\d.]+)" y="([-\d.]+)" text-anchor="(middle|end)" class="tick">([^<]*)</text>'
)
HLINE = re.compile(r'<path d="M([-\d.]+) ([-\d.]+)H([-\d.]+)"')
LABEL = re.compile(r'class="lbl">([^<]*)</text>')
SHOWN = re.compile(r"[-−]?\d+(?:\.\d+)?")


def shown_value(text: str) -> float:
    return float(text.replace("−", "-"))


def check_ticks(c: Counter, body: str, where: str) -> dict[str, tuple[float, float]]:
    """Every numeric tick label of an SVG: the labels of one axis share their decimals, and
    the label values are where the ticks are (position linear in the shown value, to the
    0.1 px the SVG writes). Returns each axis' fit (pixel = a + b·value): "x" and "y"."""
    axes: dict[tuple[str, str], list[tuple[float, str]]] = {}
    for x, y, anchor, label in TICK.findall(body):
        # x ticks share their y, y ticks their x (and sit 4.5 px below their tick mark)
        axis = ("x", y) if anchor == "middle" else ("y", x)
        pos = float(x) if anchor == "middle" else float(y) - 4.5
        axes.setdefault(axis, []).append((pos, html.unescape(label)))
    fits: dict[str, tuple[float, float]] = {}
    for (name, _), ticks in axes.items():
        nums = [(p, lab) for p, lab in ticks if SHOWN.fullmatch(lab)]
        if len(nums) < 2:
            continue
        c.check(len({decimals(lab) for _, lab in nums}) == 1, f"{where}: {name} tick decimals")
        c.check(len({lab for _, lab in nums}) == len(nums), f"{where}: {name} ticks repeat")
        (p0, l0), (p1, l1) = nums[0], nums[-1]
        v0, v1 = shown_value(l0), shown_value(l1)
        if v0 == v1:
            continue
        b = (p1 - p0) / (v1 - v0)
        a = p0 - b * v0
        for p, lab in nums:
            c.check(abs(a + b * shown_value(lab) - p) <= 0.2, f"{where}: tick {lab!r} at {p}")
        fits[name] = (a, b)
    return fits


def check_hline(
    c: Counter, body: str, fits: Mapping[str, tuple[float, float]], value: float, what: str
) -> None:
    """A horizontal line across the plot at ``value`` (by the y axis' ticks, to 0.2 px)."""
    if "y" not in fits:
        return
    a, b = fits["y"]
    want = a + b * value
    ys = [float(y) for _, y, _ in HLINE.findall(body)]
    c.check(any(abs(y - want) <= 0.2 for y in ys), f"{what}: line at {value} (y {want:.1f})")


def check_figures(c: Counter, page: str, a: Mapping[str, Any], start_ns: int, where: str) -> None:
    """The figures' tick labels, and their labelled lines and counts against audit.json: τ_safe,
    the alert limit σ_r·ln(1/τ_safe), g_min, the stop bars, the revocations, the minimum gap,
    the integrity-diagram counts."""
    cfg = a["manifest"]["config"]
    al = cfg["sigma_r_m"] * math.log(1.0 / cfg["tau_safe"])
    bars = [ap["stop_bar"]["s_m"] for ap in a["approaches"] if ap["stop_bar"] is not None]
    revs = [(ap["revocation_ns"] - start_ns) / NS for ap in a["approaches"] if ap["revocation_ns"]]
    gaps = [ap["recorded"]["min_gap_m"] for ap in a["approaches"]]
    ticks = a["integrity_ticks"]
    check_error_caption(c, page, ticks, where)
    for fig, body in SVG.findall(page):
        what = f"{where} {fig}"
        fits = check_ticks(c, body, what)
        for label in (html.unescape(x) for x in LABEL.findall(body)):
            if m := re.fullmatch(r"τ_safe = (\S+)", label):
                c.check(shown_value(m.group(1)) == cfg["tau_safe"], f"{what}: {label!r}")
                check_hline(c, body, fits, cfg["tau_safe"], what)
            elif m := re.fullmatch(r"(?:AL = )?σ_r·ln\(1/τ_safe\) = (\S+) m", label):
                c.check(agrees(m.group(1), al), f"{what}: {label!r} vs {al}")
                check_hline(c, body, fits, al, what)
            elif m := re.fullmatch(r"g_min = (\S+) m", label):
                c.check(shown_value(m.group(1)) == cfg["g_min_m"], f"{what}: {label!r}")
                check_hline(c, body, fits, cfg["g_min_m"], what)
            elif m := re.fullmatch(r"stop bar (\S+) m(?: \(.*\))?", label):
                c.check(any(agrees(m.group(1), s) for s in bars), f"{what}: {label!r}")
                check_hline(c, body, fits, shown_value(m.group(1)), what)
            elif m := re.fullmatch(r"revocation (\S+) s", label):
                c.check(any(agrees(m.group(1), r) for r in revs), f"{what}: {label!r}")
            elif m := re.fullmatch(r"minimum (\S+) m", label):
                c.check(any(agrees(m.group(1), g) for g in gaps if g), f"{what}: {label!r}")
            elif m := re.fullmatch(r"(misleading|hazardously misleading): (\d+)", label):
                n = ticks[m.group(1).replace(" ", "_")]
                c.check(int(m.group(2)) == n, f"{what}: {label!r} vs audit.json {n}")


def check_error_caption(c: Counter, page: str, ticks: Mapping[str, int], where: str) -> None:
    """The error figure's caption counts each band's ticks as audit.json does."""
    cap = re.search(r'id="fig-error".*?<figcaption>(.*?)</figcaption>', page, re.S)
    if cap is None:
        return
    shown = dict(re.findall(r"(orange|red|brown): .*?, (\d+) ticks?", text_of(cap.group(1))))
    for colour, cls in (
        ("orange", "misleading"),
        ("red", "hazardously_misleading"),
        ("brown", "misleading_while_unavailable"),
    ):
        c.check(int(shown.get(colour, -1)) == ticks[cls], f"{where}: error caption {cls}")


def check_rerun(c: Counter, folder: Path, start_ns: int) -> None:
    """The Rerun text events: one per finding at its onset, with its kind, severity,
    approach number (from 1) and sentence."""
    from rerun.chunk import RrdReader

    times: list[int] = []
    texts: list[str] = []
    for chunk in RrdReader(folder / "audit.rrd").stream():
        if chunk.entity_path.lstrip("/") != "audit/findings" or chunk.is_static:
            continue
        rb = chunk.to_record_batch()
        times += rb.column("time").cast("int64").to_pylist()
        texts += [row[0] for row in rb.column("TextLog:text").to_pylist()]
    a = json.loads((folder / "audit.json").read_text(encoding="utf-8"))
    findings = sorted(a["findings"], key=lambda f: f["t_start_ns"])
    c.check(len(texts) == len(findings), f"{folder.name}: Rerun events")
    events = sorted(zip(times, texts, strict=True))
    for (t, text), f in zip(events, findings, strict=False):
        c.check(t == f["t_start_ns"], f"{folder.name}: Rerun time of {f['kind']}")
        m = must(re.match(r"(\w+) \((\w+), (whole log|approach (\d+))\): (.*)", text, re.S))
        c.check(m.group(1) == f["kind"], f"{folder.name}: Rerun kind")
        c.check(m.group(2) == f["severity"], f"{folder.name}: Rerun severity")
        number = -1 if m.group(4) is None else int(m.group(4)) - 1
        c.check(number == f["approach"], f"{folder.name}: Rerun approach of {f['kind']}")
        c.check(m.group(5) == f["sentence"], f"{folder.name}: Rerun sentence of {f['kind']}")


def test_every_number_agrees_with_the_artifacts(audited: list[Path]) -> None:
    c = Counter()
    rerun_logs = 0
    for out in audited:
        logs = pd.read_parquet(out / "logs.parquet")
        starts = logs.groupby("log_key")["start_ns"].first()
        for key, start_ns in starts.items():
            check_report(c, out / str(key), int(start_ns))
            if (out / str(key) / "audit.rrd").exists():
                rerun_logs += 1
                check_rerun(c, out / str(key), int(start_ns))
        check_index(c, out)
        for fig, body in SVG.findall((out / "index.html").read_text(encoding="utf-8")):
            check_ticks(c, body, f"{out.name} index {fig}")
    print(f"consistency: {c.n} numbers and words checked, {len(c.bad)} disagree")
    assert not c.bad, "\n".join(c.bad[:60])
    assert rerun_logs == 7, rerun_logs
    assert c.n > 8500, c.n
