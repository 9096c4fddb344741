"""Where imubench keeps generated datasets, caches and results.

Everything lives under one data home: ``$IMUBENCH_HOME`` when set, else the platform's user data
directory (``platformdirs.user_data_dir("imubench")``). Nothing generated is written into the repository.
"""

from __future__ import annotations

import os
from pathlib import Path

import platformdirs

ENV_VAR = "IMUBENCH_HOME"


def data_home() -> Path:
    """The root directory for datasets, results and caches (created on demand)."""
    root = os.environ.get(ENV_VAR)
    path = Path(root).expanduser() if root else Path(platformdirs.user_data_dir("imubench", appauthor=False))
    path.mkdir(parents=True, exist_ok=True)
    return path


def _sub(name: str) -> Path:
    path = data_home() / name
    path.mkdir(parents=True, exist_ok=True)
    return path


def datasets_dir() -> Path:
    """Directory holding canonical dataset files (``<home>/datasets``)."""
    return _sub("datasets")


def results_dir() -> Path:
    """Directory holding result and predictions files (``<home>/results``)."""
    return _sub("results")


def cache_dir() -> Path:
    """Directory for resumable job outputs and other caches (``<home>/cache``)."""
    return _sub("cache")
