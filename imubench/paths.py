"""Where imubench keeps generated datasets, caches and results.

Everything lives under one data home: ``$IMUBENCH_HOME`` when set, else the platform's user data
directory (``platformdirs.user_data_dir("imubench")``). Nothing generated is written into the repository.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import platformdirs

from imubench.errors import StorageError

ENV_VAR = "IMUBENCH_HOME"


def data_home() -> Path:
    """The root directory for datasets, results and caches (created on demand)."""
    root = os.environ.get(ENV_VAR)
    path = Path(root).expanduser() if root else Path(platformdirs.user_data_dir("imubench", appauthor=False))
    return _mkdir(path, f"the data home (${ENV_VAR})")


def _mkdir(path: Path, what: str) -> Path:
    try:
        path.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise StorageError(f"{what} {path} is a file, expected a folder") from None
    except OSError as err:
        raise StorageError(f"cannot create {what} {path}: {err.strerror or err}") from err
    if not path.is_dir():
        raise StorageError(f"{what} {path} is not a folder")
    return path


def _sub(name: str) -> Path:
    return _mkdir(data_home() / name, "folder")


def datasets_dir() -> Path:
    """Directory holding canonical dataset files (``<home>/datasets``)."""
    return _sub("datasets")


def results_dir() -> Path:
    """Directory holding result and predictions files (``<home>/results``)."""
    return _sub("results")


def cache_dir() -> Path:
    """Directory for resumable job outputs and other caches (``<home>/cache``)."""
    return _sub("cache")


#: Characters a name keeps when it becomes part of a file name; anything else becomes ``_``.
_UNSAFE = re.compile(r"[^A-Za-z0-9._+-]")
#: Longest part of a file name made from a user's name (file systems allow 255 bytes for the whole name).
MAX_NAME_PART = 64


def safe_name(part: object) -> str:
    """``part`` as one safe file-name component: no separator, no ``..``, no leading dot, at most
    :data:`MAX_NAME_PART` characters. A name that had to change gets a short hash of the original, so two
    different names never map to the same file (``"1/../x"`` -> ``"1_.._x-3f2a9c1b"``)."""
    import hashlib

    text = str(part)
    out = _UNSAFE.sub("_", text).lstrip(".") or "_"
    if out != text or len(out) > MAX_NAME_PART:
        digest = hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest()[:8]
        out = f"{out[:MAX_NAME_PART - 9]}-{digest}"
    return out
