"""The project's own exceptions, all rooted in :class:`ErlAuditError`.

The CLI catches ``ErlAuditError`` in exactly one place and prints ``error: <message>``
with exit code 2. Anything else is a bug and keeps its traceback (exit code 3).
Messages are whole sentences that say what is wrong and, where there is one, the remedy.
"""

from __future__ import annotations


class ErlAuditError(Exception):
    """Base of every error erl-audit raises on purpose (bad input, bad config, bad usage)."""


class InputError(ErlAuditError):
    """A log, route or mapping file cannot be used as it is."""


class ConfigError(ErlAuditError):
    """A configuration value is missing, of the wrong type or out of range."""

    def __init__(self, key: str, problem: str) -> None:
        self.key = key
        self.problem = problem
        super().__init__(f"Configuration key {key!r} {problem}.")


class MissingChannelError(InputError):
    """A channel the audit cannot do without is absent."""

    def __init__(self, log_id: str, needed: str) -> None:
        self.log_id = log_id
        self.needed = needed
        super().__init__(
            f"Log {log_id!r} has {needed}; erl-audit needs it to compute trust "
            "(map one with --mapping if the log names it differently)."
        )


class ChannelSchemaError(InputError):
    """A channel's columns do not match the data model."""

    def __init__(self, channel: str, problem: str) -> None:
        self.channel = channel
        self.problem = problem
        super().__init__(f"Channel {channel!r} {problem}.")


class UsageError(ErlAuditError):
    """The command line asks for something that cannot be done."""
