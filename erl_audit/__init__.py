"""erl-audit: recompute the Integrity-Gated Eco-CACC trust score from drive logs, after the fact.

Public API: :func:`audit`, :class:`AuditConfig`, :class:`DriveLog`, :class:`AuditResult`.
Names with a leading underscore are private and may change without notice.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from erl_audit.config import AuditConfig
    from erl_audit.engine import audit
    from erl_audit.errors import ErlAuditError
    from erl_audit.model import DriveLog, LogMeta, Plan, QualityIssue, Route, StopBar, Table
    from erl_audit.result import AuditResult, Finding

__version__ = "0.1.0"

#: public name -> the module that defines it (loaded on first use, so that ``import
#: erl_audit`` and the CLI's start-up stay free of numpy and pandas)
_LAZY: dict[str, str] = {
    "audit": "erl_audit.engine",
    "AuditConfig": "erl_audit.config",
    "ErlAuditError": "erl_audit.errors",
    "AuditResult": "erl_audit.result",
    "Finding": "erl_audit.result",
    **{
        n: "erl_audit.model"
        for n in ("DriveLog", "LogMeta", "Plan", "QualityIssue", "Route", "StopBar", "Table")
    },
}


def __getattr__(name: str) -> Any:
    """The public names load their module on first use."""
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'erl_audit' has no attribute {name!r}")
    return getattr(importlib.import_module(module), name)


__all__ = [
    "AuditConfig",
    "AuditResult",
    "DriveLog",
    "ErlAuditError",
    "Finding",
    "LogMeta",
    "Plan",
    "QualityIssue",
    "Route",
    "StopBar",
    "Table",
    "__version__",
    "audit",
]
