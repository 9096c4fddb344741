"""Atomic file writing: a reader never sees a half-written file, and a failed write keeps the old one."""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import signal
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from imubench.errors import ImubenchError, storage_error

#: Every temporary file of an atomic write ends with this (``.gitignore`` ignores it; :func:`clean_stale_tmp`
#: removes the ones an interrupted process left behind).
TMP_SUFFIX = ".tmp"

#: The exit status of a process stopped by SIGTERM (128 + 15, as a shell reports it).
STOPPED_EXIT_CODE = 128 + signal.SIGTERM
_stop_requested = False


def _stop(signum: int, frame: object) -> None:
    global _stop_requested
    _stop_requested = True
    sys.exit(STOPPED_EXIT_CODE)


def install_stop_handler() -> None:
    """Make SIGTERM (a scheduler, ``timeout``, ``kill``) unwind like Ctrl-C, so every atomic write removes its
    partial file and every lock is released. The request is also remembered: Python drops an exception raised
    while a destructor or callback runs, and a run that went on after such a drop must still neither commit a
    file (:func:`atomic_path` refuses) nor exit 0 (:func:`raise_if_stopped` at the end of the command)."""
    signal.signal(signal.SIGTERM, _stop)


def raise_if_stopped() -> None:
    """Raise ``SystemExit(143)`` if a stop was requested since :func:`install_stop_handler`; long loops call it
    between steps so a stop takes effect even when its first exception was dropped."""
    if _stop_requested:
        raise SystemExit(STOPPED_EXIT_CODE)


def file_sha256(path: str | os.PathLike[str]) -> str:
    """SHA-256 (hex) of a file's bytes, read in 1 MiB blocks (a dataset file need not fit in memory)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], suffix: str = "") -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` only if the block succeeds.

    The temporary file lives in the same directory, so the final ``os.replace`` is atomic on POSIX.
    On any exception the temporary file is removed and ``path`` is left untouched.
    """
    target = Path(path)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        # The temporary name is short (a long target name would make it exceed NAME_MAX before the target does).
        fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name[:40]}.", suffix=suffix + TMP_SUFFIX, dir=target.parent)
    except OSError as err:
        raise storage_error(err, "write", target) from err
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        raise_if_stopped()  # a stopped process never commits, even if its stop exception was dropped
        # mkstemp creates 0600 files; give the result the permissions a plain open() would (umask applied).
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, target)
    except BaseException as err:
        with contextlib.suppress(OSError):
            tmp.unlink()
        if isinstance(err, OSError) and not isinstance(err, ImubenchError):
            raise storage_error(err, "write", target) from err
        raise


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (fsync before rename)."""
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    return Path(path)


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write UTF-8 ``text`` to ``path`` atomically."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | os.PathLike[str], obj: Any) -> Path:
    """Write ``obj`` as indented, key-sorted JSON (stable bytes for equal content)."""
    return atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=True, allow_nan=False) + "\n")


@contextlib.contextmanager
def file_lock(path: str | os.PathLike[str]) -> Iterator[None]:
    """Exclusive advisory lock on ``path`` (created if missing), released on exit (POSIX ``flock``)."""
    import fcntl

    lock = Path(path)
    lock.parent.mkdir(parents=True, exist_ok=True)
    with open(lock, "a+") as fh:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh.fileno(), fcntl.LOCK_UN)


def clean_stale_tmp(folder: str | os.PathLike[str], older_than_s: float = 3600.0) -> int:
    """Remove temporary files of interrupted atomic writes under ``folder`` (older than ``older_than_s``, so
    a write in progress in another process is left alone); returns how many were removed."""
    import time

    root = Path(folder)
    if not root.is_dir():
        return 0
    now, n = time.time(), 0
    for p in root.rglob(f".*{TMP_SUFFIX}"):
        with contextlib.suppress(OSError):
            if p.is_file() and now - p.stat().st_mtime > older_than_s:
                p.unlink()
                n += 1
    return n
