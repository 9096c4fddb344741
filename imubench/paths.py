"""Where imubench keeps generated datasets, caches and results.

Everything lives under one data home: ``$IMUBENCH_HOME`` when set, else the platform's user data
directory (``platformdirs.user_data_dir("imubench")``). Nothing generated is written into the repository.
"""

from __future__ import annotations

import os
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
