"""Time and size of the HTML report for a 1-hour log (36,000 ticks at 0.1 s).

The AuditResult is synthetic (the S3-like fixture of ``tests/reports/conftest.py`` stretched
to an hour, with periodic SPaT faults, GNSS gaps and speed changes): the report is written
from the result alone, so its cost does not depend on how the result was computed.

    .venv/bin/python benchmarks/html_bench.py [--seconds 3600] [--repeat 3] [--out DIR]
"""

from __future__ import annotations

import argparse
import re
import statistics
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from reports.html import render_report, write_report  # noqa: E402
from tests.reports.conftest import make_s3_result  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--seconds", type=float, default=3600.0, help="log duration (default 3600)")
    ap.add_argument("--repeat", type=int, default=3, help="render repetitions (default 3)")
    ap.add_argument(
        "--out", type=Path, default=REPO / "benchmarks" / "data", help="where to write the report"
    )
    args = ap.parse_args(argv)

    t0 = time.perf_counter()
    result = make_s3_result(duration_s=args.seconds)
    build_s = time.perf_counter() - t0
    times = []
    page = ""
    for _ in range(max(1, args.repeat)):
        t1 = time.perf_counter()
        page = render_report(result)
        times.append(time.perf_counter() - t1)
    out = write_report(result, args.out / "html_bench_report.html")
    size = len(page.encode())
    svgs = re.findall(r"<svg\b.*?</svg>", page, flags=re.S)
    ids = [m.group(1) if (m := re.search(r'id="([^"]+)"', s)) else "?" for s in svgs]
    print(f"ticks                 {len(result.timeline):>10,}")
    print(f"findings              {len(result.findings):>10,}")
    print(f"build AuditResult     {build_s:>10.3f} s (synthetic, not part of the report)")
    print(
        f"render_report median  {statistics.median(times):>10.3f} s  (min {min(times):.3f}, n={len(times)})"
    )
    print(f"report size           {size / 1024:>10.1f} KiB  -> {out}")
    for fid, s in zip(ids, svgs, strict=True):
        pts = max((d.count("L") for d in re.findall(r' d="([^"]*)"', s)), default=0)
        print(f"  {fid:<20} {len(s.encode()) / 1024:>8.1f} KiB  longest path {pts:>5} points")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
