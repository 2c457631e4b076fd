"""Everything erl-audit prints goes through :func:`say`, which escapes control characters.

File names, log ids, scenario and topic names come from logs: printed raw, an ANSI
sequence in one could clear the screen, move the cursor or recolour a line (a fake PASS
over a FAIL). :func:`term_safe` shows every C0/C1 control character (ESC, CR, BEL, …),
DEL and the Unicode bidirectional overrides as a visible escape (``\\x1b``, ``\\u202e``);
line breaks and tabs of multi-line text the tool composes itself are kept.
"""

from __future__ import annotations

import re
import sys
from typing import Any, TextIO

#: C0 controls but tab and newline, DEL, C1 controls, bidi embeddings/overrides/isolates,
#: the directional marks and the line/paragraph separators
_UNSAFE = re.compile("[\x00-\x08\x0b-\x1f\x7f-\x9f\u061c\u200e\u200f\u2028-\u202e\u2066-\u2069]")
_UNSAFE_ONE_LINE = re.compile(f"[\t\n]|{_UNSAFE.pattern}")


def _escape(m: re.Match[str]) -> str:
    c = ord(m.group())
    return f"\\x{c:02x}" if c < 0x100 else f"\\u{c:04x}"


def term_safe(text: str, *, one_line: bool = False) -> str:
    """``text`` with every control character shown as an escape; ``one_line`` escapes tabs
    and line breaks too (for a single value, e.g. a file name, inside a line)."""
    return (_UNSAFE_ONE_LINE if one_line else _UNSAFE).sub(_escape, text)


def cell(value: str) -> str:
    """One value (a file name, a log id, an error sentence) for a line: every control
    character escaped, line breaks and tabs included."""
    return term_safe(value, one_line=True)


def say(text: str, *, err: bool = False, file: TextIO | None = None) -> None:
    """Print ``text`` (a line or lines) safely to stdout, or stderr with ``err``."""
    stream = file if file is not None else sys.stderr if err else sys.stdout
    print(term_safe(text), file=stream, flush=err)


def progress_wanted(ns: Any) -> bool:
    """Progress bars only on a terminal (stderr), and never with ``--quiet``."""
    return not getattr(ns, "quiet", False) and sys.stderr.isatty()
