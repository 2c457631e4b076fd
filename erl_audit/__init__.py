"""erl-audit: recompute the Integrity-Gated Eco-CACC trust score from drive logs, after the fact.

Public API: :func:`audit`, :class:`AuditConfig`, :class:`DriveLog`, :class:`AuditResult`.
Names with a leading underscore are private and may change without notice.
"""

from __future__ import annotations

from erl_audit.config import AuditConfig
from erl_audit.errors import ErlAuditError
from erl_audit.model import DriveLog, LogMeta, Plan, QualityIssue, Route, StopBar, Table
from erl_audit.result import AuditResult, Finding

__version__ = "0.1.0"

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
]
