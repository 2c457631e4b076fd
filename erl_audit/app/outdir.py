"""The output folder of a run: checked before any work, locked for the run, written atomically.

- :func:`prepare_out_dir`: ``-o`` naming an existing file, or a folder that cannot be
  created or written, is a usage error (one sentence, exit 2), before any log is read.
- :func:`locked_run`: an exclusive ``fcntl.flock`` on ``OUT/.erl-audit.lock`` for the
  whole run (a second run on the same folder is refused in one sentence), and a staging
  folder of this run only (``OUT/.staging-XXXX``), removed at the end. Staging folders left
  by a run that was killed are removed when the next run holds the lock.
- :func:`atomic_target`: every file of the output folder is written to a temporary file
  next to it and moved into place with ``os.replace``; a reader of the folder sees the old
  file or the new one, never a part.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from erl_audit.errors import UsageError

#: the lock file a run holds in its output folder
LOCK_FILE = ".erl-audit.lock"

#: prefix of a run's staging folder (fresh outputs before they are moved into place)
STAGING_PREFIX = ".staging-"

#: the staging folder of erl-audit before 0.1.1 (removed like a stale one)
LEGACY_STAGING = ".staging"


def prepare_out_dir(path: Path) -> Path:
    """Create the output folder ``path`` if needed and return it resolved; a usage error
    when it is an existing file, cannot be created, or cannot be written."""
    shown = str(path)
    if path.exists() and not path.is_dir():
        raise UsageError(f"The output path {shown!r} is an existing file; give a folder with -o.")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        reason = err.strerror or type(err).__name__
        raise UsageError(f"Cannot create the output folder {shown!r} ({reason}).") from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise UsageError(f"The output folder {shown!r} is not writable.")
    return path.resolve()


def _remove_stale_staging(out: Path) -> None:
    """Staging folders of runs that ended without cleaning up (killed); only called while
    holding the lock, so none of them belongs to a live run."""
    for sub in out.iterdir():
        if sub.is_dir() and (sub.name.startswith(STAGING_PREFIX) or sub.name == LEGACY_STAGING):
            shutil.rmtree(sub, ignore_errors=True)


@contextmanager
def locked_run(out: Path) -> Iterator[Path]:
    """Hold the exclusive lock of the output folder ``out`` (from :func:`prepare_out_dir`)
    for the ``with`` block, and yield this run's staging folder inside ``out``."""
    import fcntl

    try:
        fd = os.open(out / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as err:
        reason = err.strerror or type(err).__name__
        raise UsageError(f"Cannot lock the output folder {str(out)!r} ({reason}).") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise UsageError(
                f"Another erl-audit run is writing to the output folder {str(out)!r}; "
                "wait for it to finish or give another folder with -o."
            ) from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        _remove_stale_staging(out)
        staging = Path(tempfile.mkdtemp(prefix=STAGING_PREFIX, dir=out))
        try:
            yield staging
        finally:
            shutil.rmtree(staging, ignore_errors=True)
    finally:
        os.close(fd)  # releases the lock


@contextmanager
def atomic_target(path: Path) -> Iterator[Path]:
    """Yield a temporary path next to ``path`` to write to; on success it replaces ``path``
    (``os.replace``: atomic on one file system), on failure it is removed."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_atomic(path: Path, writer: Callable[[Path], object]) -> Path:
    """``writer(tmp)`` writes the file; it then replaces ``path`` atomically."""
    with atomic_target(path) as tmp:
        writer(tmp)
    return path


def write_text_atomic(path: Path, text: str) -> Path:
    return write_atomic(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def replace_folder(new: Path, target: Path, trash_dir: Path) -> None:
    """Move the folder ``new`` to ``target``; an existing ``target`` is first moved aside
    into ``trash_dir`` (same file system) and removed after: ``target`` is the old folder
    or the new one, never a mix of both."""
    if target.exists():
        aside = Path(tempfile.mkdtemp(prefix="old-", dir=trash_dir))
        os.replace(target, aside / target.name)
        os.replace(new, target)
        shutil.rmtree(aside, ignore_errors=True)
    else:
        os.replace(new, target)
