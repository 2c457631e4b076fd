"""The exit codes of ``erl-audit`` (DESIGN §9), in one place."""

from __future__ import annotations

#: nothing at or above ``--fail-on``
EXIT_OK = 0
#: a finding at or above ``--fail-on``
EXIT_FINDINGS = 1
#: bad input or usage (one sentence on stderr, no traceback)
EXIT_INPUT = 2
#: internal error (a bug; the traceback is printed)
EXIT_INTERNAL = 3
#: the audit is incomplete: a log of the run could not be read (takes precedence over 1)
EXIT_INCOMPLETE = 4
#: interrupted (Ctrl-C): every log finished before is kept; the next run resumes
EXIT_INTERRUPTED = 130
