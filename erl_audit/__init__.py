"""erl-audit: recompute the Integrity-Gated Eco-CACC trust score from drive logs, after the fact.

Public API: :func:`audit`, :class:`AuditConfig`, :class:`DriveLog`, :class:`AuditResult`.
Names with a leading underscore are private and may change without notice.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from erl_audit.config import AuditConfig
from erl_audit.errors import ErlAuditError
from erl_audit.model import DriveLog, LogMeta, Plan, QualityIssue, Route, StopBar, Table
from erl_audit.result import AuditResult, Finding

if TYPE_CHECKING:
    from erl_audit.engine import audit

__version__ = "0.1.0"


if not TYPE_CHECKING:  # mypy sees the import above, so a mistyped name is still an error

    def __getattr__(name: str) -> Any:
        """``erl_audit.audit`` loads the monitor on first use: ``import erl_audit`` stays cheap."""
        if name == "audit":
            from erl_audit.engine import audit

            return audit
        raise AttributeError(f"module 'erl_audit' has no attribute {name!r}")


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
