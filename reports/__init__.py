"""Everything that turns an audit into something a person reads. The input is always an
:class:`~erl_audit.result.AuditResult` as it loads back from its artifacts
(:mod:`erl_audit.artifacts`: ``audit.json``, ``timeline.parquet``, ``evidence.parquet``),
never a drive log.

- :mod:`reports.html`: the self-contained HTML audit and incident report
  (``render_report(result) -> str``, ``write_report(result, path) -> Path``), its narrative
  and tables laid out by :mod:`reports.narrative` and :mod:`reports.format` and its figures
  in :mod:`reports.figures`. Every sentence and every shown number of every page and of the
  Rerun text events comes from the core's one wording engine, :mod:`erl_audit.wording`;
- :mod:`reports.fleet_html`: the fleet index and sweep pages;
- :mod:`reports.page`: the page frame all of them share (one stylesheet, one script, one
  CSP; jinja templates in ``templates/``);
- :mod:`reports.svg`: the tiny dependency-free SVG plotting (it escapes by construction);
- :mod:`reports.rerun_log`: the Rerun recording (the only module that imports rerun);
- :mod:`reports.viewer`: the Rerun viewer process behind ``erl-audit view``.

This package imports nothing at import time (import the submodule you need), so that
``import reports`` stays cheap.
"""

from __future__ import annotations
