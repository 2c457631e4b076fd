"""Foreign CSV logs: other column names, units and time formats, read through a mapping.

A foreign log is a folder of CSV files (and, for SPaT, an ODE JSON-lines or
``SPAT,<delay_ms>,<json>`` file), or a single CSV file holding several channels. The
mapping (:mod:`readers.mapping`) says, per channel, which ``file`` (relative to the
folder; for a single file it may be left out), which ``time_column`` and
``time_format`` (``epoch_s``, ``epoch_ms``, ``epoch_us``, ``epoch_ns`` or ``iso8601``;
default: guessed, ISO 8601 for text, else by magnitude), which source column feeds each
data-model column (``fields``; columns already named as in the data model are taken as
they are) and their ``units`` (km/h, mph, deg, deg/s, ms, ...). Epoch times written as
plain decimals are read exactly to the nanosecond. Positions may be lat_deg/lon_deg
(WGS84: made local ENU, or along-track with a route) or x_m/y_m or s_m.

A folder is read as a foreign log when it holds a ``mapping.toml`` (used when no other
mapping is given), or when a mapping that names files is given.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from erl_audit.errors import InputError
from erl_audit.model import CHANNELS, DriveLog, LogMeta, QualityIssue, Route
from readers import _native, ode_spat, routes
from readers import mapping as mp
from readers.frame import finish_channels
from readers.plugin import Columns

__all__ = [
    "MAPPING_FILE",
    "inside",
    "is_foreign_csv_log",
    "own_files",
    "parse_times",
    "read_foreign_csv",
]

MAPPING_FILE = "mapping.toml"
_DECIMAL = re.compile(r"^[+-]?\d+(\.\d*)?$")
_DIGITS = {"epoch_s": 9, "epoch_ms": 6, "epoch_us": 3, "epoch_ns": 0}
_TIME_NAMES = ("t_ns", "t_s", "time", "timestamp", "stamp", "t")


def is_foreign_csv_log(path: Path) -> bool:
    """A folder with a ``mapping.toml`` next to its data files."""
    return path.is_dir() and _native.is_regular(path / MAPPING_FILE)


def inside(folder: Path, name: str, channel: str, where: str) -> Path:
    """``folder / name`` when it lies inside ``folder`` (after ``..`` and symlinks); a
    mapping names files of its log's folder only, never ``../secret.csv`` or ``/etc/...``."""
    target = folder / name
    try:
        ok = target.resolve().is_relative_to(folder.resolve())
    except (OSError, RuntimeError, ValueError):
        ok = False
    if not ok or Path(name).is_absolute():
        raise InputError(
            f"{where}: the mapping names file {mp.shown(name)} for {channel}, which is not "
            "inside the log's folder; a mapping may name files of that folder only."
        )
    return target


def own_files(folder: Path, lmap: mp.LogMapping | None = None) -> list[Path]:
    """The files of a foreign CSV folder log: its ``mapping.toml`` (when ``lmap`` is not
    given, the mapping read from it) and the regular files that mapping names inside the
    folder; nothing else in the folder is read or hashed."""
    out: list[Path] = []
    own = folder / MAPPING_FILE
    if lmap is None:
        if not _native.is_regular(own):
            return out
        out.append(own)
        lmap = mp.load_mapping(own)
    for name, cm in lmap.channels.items():
        if cm.file is not None:
            f = inside(folder, cm.file, name, f"CSV log {str(folder)!r}")
            if _native.is_regular(f):
                out.append(f)
    return out


def _head(path: Path, n: int) -> bytes:
    with path.open("rb") as fh:
        return fh.read(n)


def _guess_format(text: npt.NDArray[np.str_]) -> str:
    if not len(text):
        return "epoch_ns"
    if not all(_DECIMAL.match(s) for s in text[: min(len(text), 50)].tolist()):
        try:
            float(text[0])
        except ValueError:
            return "iso8601"
    try:
        first = abs(float(text[0]))
    except ValueError:
        return "iso8601"
    if first > 1e17:
        return "epoch_ns"
    if first > 1e14:
        return "epoch_us"
    if first > 1e11:
        return "epoch_ms"
    return "epoch_s"


def parse_times(values: npt.ArrayLike, fmt: str | None, where: str) -> npt.NDArray[np.int64]:
    """Time cells (text) -> int64 ns; ``fmt`` as in the mapping (None: guessed)."""
    text = np.char.strip(np.asarray(values, dtype=np.str_))
    if fmt is None:
        fmt = _guess_format(text)
    if fmt == "iso8601":
        return _native.iso8601_to_ns(text, where, "the time column")
    digits = _DIGITS.get(fmt)
    if digits is None:
        raise InputError(f"{where}: unknown time format {fmt!r}.")
    if len(text) and all(_DECIMAL.match(s) for s in text.tolist()):
        whole, _, frac = np.char.partition(text, ".").T
        neg = np.char.startswith(whole, "-")
        body = np.char.lstrip(np.char.lstrip(whole, "+"), "-")
        too_long = (np.char.str_len(body) > 19 - digits).any()
        if too_long or (body.astype(np.float64) * 10.0**digits > 9.2e18).any():
            raise InputError(f"{where}: a time value is too large for int64 nanoseconds.")
        whole_i = body.astype(np.int64)
        if digits:
            frac_p = np.char.ljust(frac, digits, "0")
            frac_i = np.array([s[:digits] or "0" for s in frac_p.tolist()], dtype=np.int64)
        else:
            frac_i = np.zeros(len(text), dtype=np.int64)
        ns: npt.NDArray[np.int64] = whole_i * (10**digits) + frac_i
        return np.where(neg, -ns, ns).astype(np.int64)
    try:
        num = text.astype(np.float64)
    except ValueError:
        raise InputError(
            f"{where}: the time column holds values that are not numbers ({fmt})."
        ) from None
    scaled = num * (10.0**digits)
    if not np.isfinite(scaled).all() or (np.abs(scaled) > 9.2e18).any():
        raise InputError(f"{where}: the time column has empty, non-finite or too large values.")
    return np.round(scaled).astype(np.int64)


def _read_table(path: Path, where: str) -> Any:
    import pandas as pd

    try:
        return pd.read_csv(path, dtype=str, keep_default_na=False, skipinitialspace=True)
    except pd.errors.EmptyDataError:
        raise InputError(f"{where} is empty.") from None
    except (pd.errors.ParserError, UnicodeDecodeError, ValueError, OSError) as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise InputError(f"{where} cannot be read as CSV ({first}).") from None


def _column(kind: str, text: npt.NDArray[np.str_], name: str, where: str) -> npt.NDArray[Any]:
    low = np.char.lower(np.char.strip(text))
    if kind == "bool":
        return np.isin(low, ("1", "true", "yes", "t", "y"))
    if kind == "str":
        return low
    vals = np.full(len(text), np.nan)
    ok = low != ""
    try:
        vals[ok] = low[ok].astype(np.float64)
    except ValueError:
        raise InputError(f"{where}: column for {name} holds values that are not numbers.") from None
    if kind == "int":
        good = np.isfinite(vals) & (np.abs(vals) < 2**62)
        return np.where(good, vals, -1).astype(np.int64)
    if kind == "time":
        good = np.isfinite(vals) & (np.abs(vals) < 9.2e18)
        from erl_audit.model import NO_TIME

        return np.where(good, np.round(np.where(good, vals, 0)), NO_TIME).astype(np.int64)
    return vals


def _channel_from_table(frame: Any, name: str, cm: mp.ChannelMapping | None, where: str) -> Columns:
    spec = CHANNELS[name]
    header = [str(c) for c in frame.columns]
    fields = dict(cm.fields) if cm is not None else {}
    time_col = cm.time_column if cm is not None and cm.time_column else None
    if time_col is None:
        time_col = next((c for c in _TIME_NAMES if c in header), None)
    if time_col is None or time_col not in header:
        raise InputError(
            f"{where} has no time column {time_col or ''!r}; name it with time_column in the "
            f"mapping (columns: {mp.field_names(header)})."
        )
    fmt = cm.time_format if cm is not None else None
    if fmt is None and time_col == "t_ns":
        fmt = "epoch_ns"
    elif fmt is None and time_col == "t_s":
        fmt = "epoch_s"
    raw_t = frame[time_col].to_numpy(dtype=str)
    keep = np.char.strip(raw_t.astype(np.str_)) != ""
    cols: Columns = {"t_ns": parse_times(raw_t[keep], fmt, where)}
    wanted: dict[str, str] = {}
    extra_cols = ("alt_m",)
    for col in [c.name for c in spec.columns] + [x for x in extra_cols if CHANNELS[name].position]:
        src = fields.get(col, col if col in header else None)
        if src is None:
            continue
        if src not in header:
            raise InputError(
                f"{where}: the mapping gives channel {name!r} column {col} from {src!r}, which "
                f"is not a column there (its columns: {', '.join(header[:30])})."
            )
        wanted[col] = src
    unknown = set(fields) - set(wanted)
    if unknown:
        raise InputError(
            f"{where}: the mapping names column(s) {', '.join(sorted(unknown))} that channel "
            f"{name!r} does not have."
        )
    for col, src in wanted.items():
        cs = spec.column(col)
        kind = cs.kind if cs is not None else "float"
        cols[col] = _column(kind, frame[src].to_numpy(dtype=str)[keep], col, where)
    if cm is not None and cm.units:
        cols = mp.convert_units(cols, cm.units, where)
    return cols


def read_foreign_csv(
    path: str | os.PathLike[str],
    *,
    route: Route | str | os.PathLike[str] | None = None,
    mapping: mp.LogMapping | str | os.PathLike[str] | None = None,
) -> DriveLog:
    """Read a foreign CSV folder or file through its mapping (see the module docstring)."""
    root = Path(path)
    lmap = mp.checked_mapping(mapping)
    own_mapping = lmap is None and root.is_dir() and _native.is_regular(root / MAPPING_FILE)
    if own_mapping:
        lmap = mp.load_mapping(root / MAPPING_FILE)
    if lmap is None:
        raise InputError(
            f"{str(root)!r} is not a native erl-audit log; reading a foreign CSV needs a "
            "mapping (--mapping FILE; `erl-audit info` writes a template)."
        )
    rt: Route | None = None
    if route is not None:
        rt = route if isinstance(route, Route) else routes.load_route(route)
    folder = root if root.is_dir() else root.parent
    single = None if root.is_dir() else root
    files: dict[str, Path] = {}
    for name, cm in lmap.channels.items():
        if cm.file is not None:
            f = inside(folder, cm.file, name, f"CSV log {str(root)!r}")
            if single is not None and cm.file != single.name and not f.is_file():
                continue
            files[name] = f
        elif single is not None and (cm.fields or cm.time_column):
            files[name] = single
    if single is not None and not files and single.stem in CHANNELS:
        # no mapped channel: columns named as in the data model, one channel per file stem
        files[single.stem] = single
    if not files:
        raise InputError(
            f"The mapping names no file for {str(root)!r}; give [channels.<name>] file = ... ."
        )
    where_log = f"CSV log {str(root)!r}"
    tables: dict[Path, Any] = {}
    channels: dict[str, Columns] = {}
    used: list[Path] = []
    spat_file: Path | None = None
    for name, f in files.items():
        if not f.exists():
            raise InputError(f"{where_log}: the mapped file {f.name!r} ({name}) does not exist.")
        if not _native.is_regular(f):
            raise InputError(
                f"{where_log}: the mapped file {f.name!r} ({name}) is not a regular file."
            )
        if name == "spat" and (
            f.suffix.lower() in (".jsonl", ".json", ".ndjson") or _head(f, 5).upper() == b"SPAT,"
        ):
            spat_file = f
            continue
        if f not in tables:
            tables[f] = _read_table(f, f"CSV file {str(f)!r}")
            used.append(f)
        channels[name] = _channel_from_table(
            tables[f], name, lmap.channels.get(name), f"CSV file {str(f)!r}"
        )
    quality: list[QualityIssue] = []
    extra: dict[str, object] = {}
    if spat_file is not None:
        starts = [int(c["t_ns"].min()) for c in channels.values() if len(c["t_ns"])]
        spat, issues, facts = ode_spat.read_spat_file(spat_file, start_ns=min(starts, default=0))
        channels["spat"] = spat
        quality += issues
        extra["spat_source"] = facts
        used.append(spat_file)
    cols, origin, more, q2 = finish_channels(channels, route=rt, mapping=lmap)
    extra.update(more)
    if lmap.source:
        extra["mapping"] = lmap.source
    meta = LogMeta(
        log_id=lmap.log_id or (root.name if root.is_dir() else root.stem),
        vehicle_id=lmap.vehicle_id,
        source_path=str(root),
        source_sha256=_native.hash_files(
            [*used, root / MAPPING_FILE] if own_mapping else used, folder
        ),
        route=rt,
        channel_map={k: files[k].name for k in cols if k in files},
        geo_origin=origin,
        extra=extra,
    )
    return DriveLog(cols, meta, quality=tuple(quality + q2))
