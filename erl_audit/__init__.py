"""erl-audit: recompute the Integrity-Gated Eco-CACC trust score from drive logs, after the fact.

Public API: :func:`audit`, :class:`AuditConfig`, :class:`DriveLog`, :class:`AuditResult`.
Names with a leading underscore are private and may change without notice.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from erl_audit.config import AuditConfig
    from erl_audit.errors import ErlAuditError
    from erl_audit.model import DriveLog, LogMeta, Plan, QualityIssue, Route, StopBar, Table
    from erl_audit.result import AuditResult, Finding

if TYPE_CHECKING:
    from erl_audit.engine import audit

__version__ = "0.1.0"

#: The public names, imported on first use (``erl-audit --version`` needs none of numpy).
_LAZY = {
    "AuditConfig": "erl_audit.config",
    "ErlAuditError": "erl_audit.errors",
    "DriveLog": "erl_audit.model",
    "LogMeta": "erl_audit.model",
    "Plan": "erl_audit.model",
    "QualityIssue": "erl_audit.model",
    "Route": "erl_audit.model",
    "StopBar": "erl_audit.model",
    "Table": "erl_audit.model",
    "AuditResult": "erl_audit.result",
    "Finding": "erl_audit.result",
    "audit": "erl_audit.engine",
}

if not TYPE_CHECKING:  # mypy sees the imports above, so a mistyped name is still an error

    def __getattr__(name: str) -> Any:
        module = _LAZY.get(name)
        if module is None:
            raise AttributeError(f"module 'erl_audit' has no attribute {name!r}")
        value = getattr(importlib.import_module(module), name)
        globals()[name] = value
        return value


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
