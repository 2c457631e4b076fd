"""Which log of one side is which of the other: by input fingerprint, else by source path,
else by log id (the source file name breaking ties between equal log ids); the rest are
present on one side only."""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable, Sequence
from pathlib import Path

from erl_audit.app.diff.sides import LogAudit


def _pair_group(
    olds: list[LogAudit], news: list[LogAudit], strict: bool
) -> list[tuple[LogAudit, LogAudit]]:
    """Pairs among logs sharing one key: one each, else by equal source file name, else (not
    strict) in path order."""
    if len(olds) == 1 and len(news) == 1:
        return [(olds[0], news[0])]
    pairs: list[tuple[LogAudit, LogAudit]] = []
    left_o, left_n = list(olds), list(news)
    for o in olds:
        name = Path(o.source_path).name
        same_o = [x for x in left_o if Path(x.source_path).name == name]
        same_n = [x for x in left_n if Path(x.source_path).name == name]
        if name and len(same_o) == 1 and len(same_n) == 1:
            pairs.append((o, same_n[0]))
            left_o.remove(o)
            left_n.remove(same_n[0])
    if not strict:

        def order(e: LogAudit) -> tuple[str, str]:
            return (e.source_path, e.key)

        pairs.extend(zip(sorted(left_o, key=order), sorted(left_n, key=order), strict=False))
    return pairs


MATCH_KEYS: tuple[tuple[str, Callable[[LogAudit], str], bool], ...] = (
    ("fingerprint", lambda e: e.fingerprint, False),
    ("path", lambda e: e.source_path, False),
    ("log_id", lambda e: e.log_id, True),
)


def match_logs(
    old: Sequence[LogAudit], new: Sequence[LogAudit]
) -> tuple[list[tuple[LogAudit, LogAudit, str]], list[LogAudit], list[LogAudit]]:
    """(pairs with the key that matched them, logs only in old, logs only in new)."""
    rest_o, rest_n = list(old), list(new)
    pairs: list[tuple[LogAudit, LogAudit, str]] = []
    for basis, key, strict in MATCH_KEYS:
        go: dict[str, list[LogAudit]] = defaultdict(list)
        gn: dict[str, list[LogAudit]] = defaultdict(list)
        for e in rest_o:
            if key(e):
                go[key(e)].append(e)
        for e in rest_n:
            if key(e):
                gn[key(e)].append(e)
        for k in sorted(set(go) & set(gn)):
            for o, n in _pair_group(go[k], gn[k], strict):
                pairs.append((o, n, basis))
                rest_o.remove(o)
                rest_n.remove(n)
    return pairs, rest_o, rest_n
