"""Everything that turns an :class:`~erl_audit.result.AuditResult` into something a person reads.

- :mod:`reports.html`: the self-contained HTML audit and incident report
  (``render_report(result) -> str``, ``write_report(result, path) -> Path``);
- :mod:`reports.svg`: the tiny dependency-free SVG plotting it uses;
- :mod:`reports.rerun_log`: the Rerun recording (the only module that imports rerun).

This package imports nothing at import time (import the submodule you need), so that
``import reports`` stays cheap.
"""

from __future__ import annotations
