"""Everything that turns a file into an erl_audit :class:`~erl_audit.model.DriveLog`.

:func:`open_log` picks a reader from the path through :data:`READERS`, a mapping from a key
(a file suffix such as ``".mcap"``, or a name such as ``"csv-dir"``) to a reader callable
``(Path) -> DriveLog``; each key has a detector ``(Path) -> bool`` (for a suffix key, by
default: a file with that suffix). Detectors are asked newest registration first, so a
later, more specific reader (a foreign CSV layout, say) is preferred to a generic one.
:func:`find_logs` lists every log below a folder for the fleet runner.

Extending: a module in this package registers itself at import, with
:func:`register_reader` (a new kind of file or folder) or
``readers.plugin.register_decoder_factory`` (a new MCAP message encoding: ROS 2,
foxglove, ODE SPaT; the one MCAP reader then decodes it). :func:`open_log` and
:func:`find_logs` import every public module of the package once, on first use.

Names with a leading underscore are private to the package.
"""

from __future__ import annotations

import importlib
import os
import pkgutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

from erl_audit.errors import InputError
from erl_audit.model import DriveLog
from readers import _native, foreign_csv, mapping, mcap_reader, native_csv, native_mcap, routes

__all__ = [
    "READERS",
    "Detector",
    "Reader",
    "describe",
    "find_logs",
    "folder_sha256",
    "log_files",
    "native_mcap",
    "open_log",
    "register_reader",
]

#: ``reader(path, **options) -> DriveLog``; options are those given to :func:`open_log`.
Reader = Callable[..., DriveLog]
Detector = Callable[[Path], bool]

#: Reader callables by key; later entries are tried first. Tests may patch it.
READERS: dict[str, Reader] = {}
_DETECTORS: dict[str, Detector] = {}
_plugins_loaded = False


def _suffix_detector(suffix: str) -> Detector:
    low = suffix.lower()

    def detect(path: Path) -> bool:
        return path.suffix.lower() == low and path.is_file()

    return detect


def register_reader(key: str, fn: Reader, detect: Detector | None = None) -> None:
    """Register ``fn`` under ``key``; re-registering a key replaces it and makes it newest.

    A key that starts with a dot is a file suffix and needs no ``detect``; any other key
    must come with one.
    """
    if detect is None:
        if not key.startswith("."):
            raise ValueError(f"reader key {key!r} is not a file suffix, so it needs detect=")
        detect = _suffix_detector(key)
    READERS.pop(key, None)
    READERS[key] = fn
    _DETECTORS[key] = detect


def _load_plugins() -> None:
    global _plugins_loaded
    if _plugins_loaded:
        return
    _plugins_loaded = True
    for info in pkgutil.iter_modules(__path__):
        if not info.name.startswith("_"):
            importlib.import_module(f"{__name__}.{info.name}")


def _pick(path: Path) -> str | None:
    for key in reversed(list(READERS)):
        detect = _DETECTORS.get(key)
        if detect is None:  # patched into READERS directly
            if not key.startswith("."):
                continue
            detect = _suffix_detector(key)
        if detect(path):
            return key
    return None


def reader_for(path: str | os.PathLike[str]) -> str | None:
    """The registry key that would read ``path``, or None."""
    _load_plugins()
    return _pick(Path(path))


def open_log(path: str | os.PathLike[str], **options: Any) -> DriveLog:
    """Read the log at ``path`` (a file or a CSV log folder) with the reader its kind needs.

    ``options`` whose value is not None are passed on to the reader. ``route=`` is a
    :class:`~erl_audit.model.Route` (or a GeoJSON route file, loaded here with
    :func:`readers.routes.load_route`) that replaces the recorded one; with a centerline,
    2-D positions become along-track ``s_m``. ``mapping=`` is a
    :class:`readers.mapping.LogMapping` (or a TOML file, loaded here) saying which topic or
    file feeds which channel; a folder read with a mapping that names files is a foreign
    CSV log.

    Raises InputError, with one sentence, for a missing path, an empty file, a file that is
    not what its name says, or a folder that is not a log.
    """
    p = Path(path)
    if not p.exists():
        raise InputError(f"Log {str(p)!r} does not exist.")
    if p.is_file() and p.stat().st_size == 0:
        raise InputError(f"Log file {str(p)!r} is empty (0 bytes).")
    _load_plugins()
    key = _pick(p)
    if key is None and options.get("mapping") is not None and p.is_dir():
        key = "foreign-csv"
    if key is None:
        if p.is_dir():
            raise InputError(
                f"Folder {str(p)!r} is not a CSV log: it holds no {native_csv.METADATA_FILE} "
                "and no <channel>.csv file (odometry.csv, belief.csv, gnss.csv, ...)."
            )
        known = ", ".join(k for k in READERS if k.startswith(".")) or "none"
        raise InputError(
            f"File {str(p)!r} is not a log erl-audit can read (known file kinds: {known}; "
            "or a CSV log folder)."
        )
    given = {k: v for k, v in options.items() if v is not None}
    if "route" in given and isinstance(given["route"], str | os.PathLike):
        given["route"] = routes.load_route(given["route"])
    if "mapping" in given:
        lmap = mapping.checked_mapping(given["mapping"])
        given["mapping"] = lmap
        if lmap is not None and lmap.has_files() and (p.is_dir() or p.suffix.lower() == ".csv"):
            key = "foreign-csv"
    return READERS[key](p, **given)


def find_logs(folder: str | os.PathLike[str]) -> list[Path]:
    """Every log below ``folder`` (MCAP files, CSV log folders, ...), sorted.

    A folder that is itself a log is not searched further; hidden folders are skipped.
    """
    root = Path(folder)
    if not root.is_dir():
        raise InputError(f"Folder {str(root)!r} does not exist or is not a folder.")
    _load_plugins()
    if _pick(root) is not None:
        return [root]
    found: list[Path] = []
    for dirpath, dirnames, filenames in os.walk(root):
        here = Path(dirpath)
        keep = []
        for d in sorted(dirnames):
            if d.startswith("."):
                continue
            sub = here / d
            if _pick(sub) is not None:
                found.append(sub)
            else:
                keep.append(d)
        dirnames[:] = keep
        found.extend(here / f for f in filenames if _pick(here / f) is not None)
    return sorted(found)


def log_files(path: str | os.PathLike[str]) -> list[Path]:
    """The files a log consists of, the regular ones only: the file itself; for a native CSV
    folder its metadata.json and <channel>.csv files; for a foreign CSV folder its
    mapping.toml and the files it names inside the folder; for any other folder, the
    regular files directly in it. Nothing else is opened (a FIFO never is)."""
    p = Path(path)
    if not p.is_dir():
        return [p] if _native.is_regular(p) else []
    key = reader_for(p)
    if key == "foreign-csv":
        return foreign_csv.own_files(p)
    if key == "csv-dir":
        return native_csv.own_files(p)
    return sorted(f for f in p.iterdir() if _native.is_regular(f))


def folder_sha256(path: str | os.PathLike[str]) -> str:
    """The input hash of a folder log: sha256 over ``name\0size\0bytes`` of each of its
    :func:`log_files`, in name order, streamed; the ``source_sha256`` its reader records."""
    p = Path(path)
    return _native.hash_files(log_files(p), p)


from readers import describe as _describe  # noqa: E402 - before the function shadows it


def describe(path: str | os.PathLike[str], **options: Any) -> str:
    """What a log holds and how it would be read (``erl-audit info``); see readers.describe
    (options: mapping, template, route, config, force)."""
    return _describe.describe(path, **options)


register_reader(".mcap", mcap_reader.read_mcap_log)
register_reader("csv-dir", native_csv.read_csv, detect=native_csv.is_csv_log)
register_reader("foreign-csv", foreign_csv.read_foreign_csv, detect=foreign_csv.is_foreign_csv_log)
register_reader(".csv", foreign_csv.read_foreign_csv)
