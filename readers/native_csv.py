"""erl-audit's native CSV format: a folder with one ``<channel>.csv`` per channel.

Each file has a header row, the ``t_ns`` column first, then the channel's columns in the
data model's order; SPaT is one row per movement. Floats are written in Python's shortest
repr (they read back exactly), unknown numbers and times as empty cells, booleans as
``true``/``false``. ``metadata.json`` holds the same record as the native MCAP metadata
(log id, vehicle, scenario, variant, route, plan).

The reader also takes a ``t_s`` column (decimal seconds, read exactly to the nanosecond
when written as plain decimals) or an ISO 8601 ``time`` column (naive times are UTC)
instead of ``t_ns``. Columns that are not in the data model are ignored and listed in
``meta.extra["ignored_columns"]``. ``source_sha256`` is the sha256 over the names and bytes
of the files read, in name order.
"""

from __future__ import annotations

import csv
import os
import re
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import orjson

from erl_audit.errors import InputError
from erl_audit.model import (
    CHANNELS,
    NO_TIME,
    ChannelSpec,
    DriveLog,
    LogMeta,
    QualityIssue,
    Route,
)
from erl_audit.numbers import count_words
from readers import _native, routes
from readers._native import meta_fields, metadata_record
from readers.frame import finish_channels, resolve_route

__all__ = ["METADATA_FILE", "is_csv_log", "own_files", "read_csv", "read_header", "write_csv"]

METADATA_FILE = "metadata.json"
TIME_COLUMNS = ("t_ns", "t_s", "time")
_DECIMAL = re.compile(r"^[+-]?\d+(\.\d*)?$")


def is_csv_log(path: Path) -> bool:
    """A folder holding ``metadata.json`` or at least one ``<channel>.csv``."""
    return path.is_dir() and bool(own_files(path))


def own_files(folder: Path) -> list[Path]:
    """The files of a native CSV log: ``metadata.json`` and the ``<channel>.csv`` files, the
    regular ones only (a FIFO or device of that name is never opened); nothing else in the
    folder is read or hashed."""
    names = (METADATA_FILE, *(f"{name}.csv" for name in CHANNELS))
    return [folder / n for n in names if _native.is_regular(folder / n)]


# ---------------------------------------------------------------------- writing


def _cells(kind: str, values: npt.NDArray[Any]) -> list[str]:
    if kind == "float":
        arr = np.asarray(values, dtype=np.float64)
        cells = list(map(repr, arr.tolist()))
        for i in np.flatnonzero(~np.isfinite(arr)).tolist():
            cells[i] = ""
        return cells
    if kind == "time":
        arr_t = np.asarray(values, dtype=np.int64)
        cells = list(map(str, arr_t.tolist()))
        for i in np.flatnonzero(arr_t == NO_TIME).tolist():
            cells[i] = ""
        return cells
    if kind == "int":
        return list(map(str, np.asarray(values, dtype=np.int64).tolist()))
    if kind == "bool":
        return np.where(np.asarray(values, dtype=bool), "true", "false").tolist()  # type: ignore[no-any-return]
    return [str(v) for v in np.asarray(values).tolist()]


def write_csv(log: DriveLog, folder: str | os.PathLike[str]) -> Path:
    """Write ``log`` as a native CSV folder; returns the folder.

    Existing ``<channel>.csv`` files of channels the log does not have are removed, so the
    folder always describes exactly this log.
    """
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    for name, spec in CHANNELS.items():
        target = out / f"{name}.csv"
        if name not in log.channels:
            target.unlink(missing_ok=True)
            continue
        table = log[name]
        names = ["t_ns", *(c.name for c in spec.columns if c.name in table)]
        cols = [_cells("time" if n == "t_ns" else _kind(spec, n), table[n]) for n in names]
        with target.open("w", encoding="utf-8", newline="") as fh:
            writer = csv.writer(fh, lineterminator="\n")
            writer.writerow(names)
            writer.writerows(zip(*cols, strict=True))
    text = orjson.dumps(
        metadata_record(log.meta), option=orjson.OPT_SORT_KEYS | orjson.OPT_INDENT_2
    )
    (out / METADATA_FILE).write_bytes(text + b"\n")
    return out


def _kind(spec: ChannelSpec, name: str) -> str:
    col = spec.column(name)
    return "float" if col is None else col.kind


# ---------------------------------------------------------------------- reading


def _first_line(err: Exception) -> str:
    text = str(err).strip().splitlines()
    return text[0].rstrip(".") if text else type(err).__name__


#: The longest header row read (bytes); a longer one is refused, not read whole.
MAX_HEADER_BYTES = 1 << 20
_ARROW_ECHO = (
    (re.compile(r"(got \d+ ?\w*): .*$", re.S), r"\1"),  # "...got 4: <the row>"
    (re.compile(r"invalid value '.*'", re.S), "invalid value"),
)


def read_header(path: Path, where: str) -> list[str]:
    """The header row of a CSV file (field names, stripped), reading at most
    MAX_HEADER_BYTES; InputError (one sentence, no file content) when it is not UTF-8 text,
    too long, or missing."""
    try:
        with path.open("rb") as fh:
            head = fh.read(MAX_HEADER_BYTES + 1)
    except OSError as err:
        raise InputError(f"{where} cannot be read ({err.strerror}).") from None
    end = head.find(b"\n")
    if end < 0 and len(head) > MAX_HEADER_BYTES:
        raise InputError(f"{where} has a header row longer than {MAX_HEADER_BYTES} bytes.")
    line = head if end < 0 else head[:end]
    try:
        text = line.decode("utf-8")
    except UnicodeDecodeError as err:
        raise InputError(
            f"{where} is not UTF-8 text (byte {line[err.start]:#04x} at position {err.start} "
            "of its header row)."
        ) from None
    try:
        row = next(csv.reader([text.removeprefix("\ufeff")]), None)
    except csv.Error as err:  # e.g. "field larger than field limit (131072)"
        raise InputError(f"{where} has a header row that is not valid CSV ({err}).") from None
    if not row:
        raise InputError(f"{where} is empty: it needs a header row and a time column.")
    return [h.strip() for h in row]


def _arrow_reason(err: Exception) -> str:
    """An Arrow error's first line without the file content it quotes (a row, a value)."""
    text = _first_line(err)
    for pattern, repl in _ARROW_ECHO:
        text = pattern.sub(repl, text)
    return text


#: whole seconds beyond which a time cannot be int64 nanoseconds; such rows get the saturated
#: value, which DriveLog validation drops as an implausible timestamp and counts
_MAX_WHOLE_S = 9_000_000_000
_SATURATED_NS = np.iinfo(np.int64).max


def _seconds_to_ns(values: npt.NDArray[Any], where: str) -> npt.NDArray[np.int64]:
    """Decimal seconds (text) to int64 ns, exactly when every value is a plain decimal."""
    text = np.asarray(values, dtype=np.str_)
    text = np.char.strip(text)
    if len(text) and all(_DECIMAL.match(s) for s in text.tolist()):
        whole, _, frac = np.char.partition(text, ".").T
        neg = np.char.startswith(whole, "-")
        digits = np.char.lstrip(np.char.lstrip(np.char.lstrip(whole, "+"), "-"), "0")
        # beyond int64 ns (± 9.2e9 s): saturated, so the model's implausible-time check
        # drops and counts the row instead of int64 arithmetic wrapping it silently
        big = np.char.str_len(digits) > 10
        whole_i = np.where(big, "0", np.where(digits == "", "0", digits)).astype(np.int64)
        big |= whole_i > _MAX_WHOLE_S
        frac9 = np.char.ljust(frac, 9, "0")
        frac_i = np.array([s[:9] for s in frac9.tolist()], dtype=np.int64)
        ns = np.where(big, _SATURATED_NS, whole_i * 1_000_000_000 + frac_i)
        return np.where(neg, -ns, ns).astype(np.int64)
    try:
        sec = text.astype(np.float64)
    except ValueError:
        raise InputError(f"{where}: column 't_s' holds values that are not seconds.") from None
    if not np.isfinite(sec).all():
        raise InputError(f"{where}: column 't_s' has empty or non-finite values.")
    big = np.abs(sec) > _MAX_WHOLE_S
    ns = np.round(np.where(big, 0.0, sec) * 1e9).astype(np.int64)
    ns[big] = np.where(sec[big] < 0, -_SATURATED_NS, _SATURATED_NS)
    return ns


def _read_channel(
    path: Path, spec: ChannelSpec, issues: list[QualityIssue]
) -> tuple[dict[str, npt.NDArray[Any]], list[str]]:
    import pyarrow as pa
    import pyarrow.compute as pc
    import pyarrow.csv as pacsv

    where = f"CSV file {str(path)!r}"
    header = read_header(path, where)
    time_col = next((c for c in TIME_COLUMNS if c in header), None)
    if time_col is None:
        raise InputError(
            f"{where} has no time column: give t_ns, t_s (seconds) or time (ISO 8601)."
        )
    arrow_type = {
        "float": pa.float64(),
        "time": pa.int64(),
        "int": pa.int64(),
        "bool": pa.bool_(),
        "str": pa.string(),
    }
    known = {c.name: c for c in spec.columns}
    wanted = [h for h in header if h in known]
    ignored = [h for h in header if h not in known and h not in TIME_COLUMNS]
    types = {h: arrow_type[known[h].kind] for h in wanted}
    types[time_col] = pa.int64() if time_col == "t_ns" else pa.string()
    try:
        table = pacsv.read_csv(
            path,
            read_options=pacsv.ReadOptions(column_names=header, skip_rows=1),
            convert_options=pacsv.ConvertOptions(
                column_types=types,
                include_columns=[time_col, *wanted],
                strings_can_be_null=False,
                null_values=[""],
                true_values=["true", "True", "TRUE", "1"],
                false_values=["false", "False", "FALSE", "0"],
            ),
        )
    except (pa.ArrowInvalid, pa.ArrowTypeError, OSError) as err:
        raise InputError(f"{where} cannot be read ({_arrow_reason(err)}).") from None
    keep = np.ones(table.num_rows, dtype=bool)
    t_arr = table.column(time_col)
    if t_arr.null_count:
        keep &= ~t_arr.is_null().to_numpy(zero_copy_only=False)
    for c in spec.columns:
        if c.name in types and c.kind in ("int", "bool") and table.column(c.name).null_count:
            keep &= ~table.column(c.name).is_null().to_numpy(zero_copy_only=False)
    n_bad = int(len(keep) - keep.sum())
    if n_bad:
        issues.append(
            QualityIssue(
                spec.name,
                "non_finite",
                n_bad,
                f"{count_words(n_bad, 'row')} with empty time or required values dropped",
            )
        )
        table = table.filter(pa.array(keep))
    out: dict[str, npt.NDArray[Any]] = {}
    raw_t = table.column(time_col)
    if time_col == "t_ns":
        out["t_ns"] = raw_t.to_numpy().astype(np.int64)
    elif time_col == "t_s":
        out["t_ns"] = _seconds_to_ns(raw_t.to_numpy(zero_copy_only=False), where)
    else:
        out["t_ns"] = _native.iso8601_to_ns(raw_t.to_numpy(zero_copy_only=False), where)
    for name in wanted:
        col = table.column(name)
        kind = known[name].kind
        if kind == "time":
            out[name] = pc.fill_null(col, NO_TIME).to_numpy().astype(np.int64)
        elif kind == "float":
            out[name] = col.to_numpy().astype(np.float64)
        elif kind in ("int", "bool"):
            out[name] = col.to_numpy()
        else:
            out[name] = np.asarray(col.to_numpy(zero_copy_only=False), dtype=np.str_)
    return out, ignored


def read_csv(
    folder: str | os.PathLike[str], *, route: Route | None = None, mapping: object | None = None
) -> DriveLog:
    """Read a native CSV log folder into a DriveLog.

    ``route`` replaces the recorded route; ``mapping`` is accepted and not needed.
    """
    root = Path(folder)
    where = f"CSV log {str(root)!r}"
    if not is_csv_log(root):
        raise InputError(
            f"Folder {str(root)!r} is not a CSV log: it holds no {METADATA_FILE} and no "
            "<channel>.csv file (odometry.csv, belief.csv, gnss.csv, ...)."
        )
    files = own_files(root)
    fields: dict[str, Any] = {}
    meta_path = root / METADATA_FILE
    if meta_path in files:
        if meta_path.stat().st_size > _native.MAX_METADATA_BYTES:
            raise InputError(
                f"{where}: {METADATA_FILE} is larger than {_native.MAX_METADATA_BYTES} bytes."
            )
        try:
            rec = orjson.loads(meta_path.read_bytes())
        except orjson.JSONDecodeError as err:
            raise InputError(
                f"{where}: {METADATA_FILE} is not valid JSON ({_first_line(err)})."
            ) from None
        named = rec.get("route") if isinstance(rec, dict) else None
        if isinstance(named, str):
            rec = {k: v for k, v in rec.items() if k != "route"}
        fields = meta_fields(rec, f"{where}, {METADATA_FILE}")
    else:
        named = None
    issues: list[QualityIssue] = []
    source = ""
    if route is not None:
        source = f"--route {route.source}" if isinstance(route, routes.GeoRoute) else "--route"
    elif isinstance(named, str):
        route, source = _named_route(root, named, issues)
        if route is not None:
            files.append(root / named)
    channels: dict[str, dict[str, npt.NDArray[Any]]] = {}
    channel_map: dict[str, str] = {}
    ignored: dict[str, list[str]] = {}
    for name, spec in CHANNELS.items():
        path = root / f"{name}.csv"
        if path not in files:
            if path.exists() or path.is_symlink():  # a FIFO, device or dangling link
                issues.append(
                    QualityIssue(
                        name,
                        "skipped",
                        0,
                        f"{path.name} is not a regular file (a FIFO, device or broken link) "
                        "and was not read",
                        severity="major",
                    )
                )
            continue
        cols, skipped = _read_channel(path, spec, issues)
        channels[name] = cols
        channel_map[name] = path.name
        if skipped:
            ignored[name] = skipped
    extra = dict(fields.pop("extra", {}))
    if route is not None:
        route, notes = resolve_route(_native.checked_route(route), channels, source)
        extra.update(notes)
        fields["route"] = route
    recorded = fields.get("route")
    finished, origin, more, quality = finish_channels(
        channels,
        route=recorded
        if route is not None or (isinstance(recorded, Route) and len(recorded.centerline_xy_m) > 1)
        else None,
        mapping=None,
        geo_origin=fields.pop("geo_origin", None),
    )
    extra.update(more)
    if ignored:
        extra["ignored_columns"] = ignored
    meta = LogMeta(
        log_id=fields.pop("log_id", "") or root.name,
        source_path=str(root),
        source_sha256=_native.hash_files(files, root),
        channel_map=channel_map,
        geo_origin=origin,
        extra=extra,
        **fields,
    )
    return DriveLog(finished, meta, quality=(*issues, *quality))


def _named_route(root: Path, named: str, issues: list[QualityIssue]) -> tuple[Route | None, str]:
    """``metadata.json`` giving the route as a file path (relative to the folder)."""
    file = Path(named) if Path(named).is_absolute() else root / named
    where = f"{METADATA_FILE} route {named!r}"
    if file.is_file():
        return routes.load_route(file), where
    issues.append(
        QualityIssue(
            "*",
            "route_missing",
            1,
            f"{where} is not in the log folder ({file}); the audit runs without a route (give "
            "it with --route)",
            severity="major",
        )
    )
    return None, ""
