"""Where imubench keeps generated datasets, caches and results.

Everything lives under one data home: ``$IMUBENCH_HOME`` when set, else the platform's user data
directory (``platformdirs.user_data_dir("imubench")``). Nothing generated is written into the repository.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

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


@dataclass(frozen=True)
class Area:
    """One top-level folder of the data home: what it holds and whether deleting it loses anything."""

    name: str
    holds: str
    recomputable: bool  # True: every file in it is rebuilt on demand by the command that made it


#: The data home's folders, in the order data flows (data → runs → results → board).
AREAS: dict[str, Area] = {a.name: a for a in (
    Area("datasets", "generated and imported datasets (imported real data needs its download to rebuild)", False),
    Area("cache", "jobs of a run not yet scored (per trial, for resuming), robustness cells, fingerprints, site data",
         True),
    Area("training", "training runs: checkpoints, weights, logs (imubench train)", False),
    Area("studies", "ablation cells with their trained weights, study tables and plots", False),
    Area("results", "result and predictions files (evaluate, run-baselines); a predictions file also keeps its jobs, "
         "so a rerun reuses them", False),
    Area("leaderboard", "the local leaderboard (rows of this machine)", False),
)}  # fmt: skip


#: Where the local leaderboard lives instead of ``<data home>/leaderboard`` when set.
LEADERBOARD_ENV = "IMUBENCH_LEADERBOARD"


def area_path(name: str, root: Path) -> Path:
    """Where the area ``name`` of the data home ``root`` is: ``root / name``, except the local leaderboard when
    ``$IMUBENCH_LEADERBOARD`` moves it (so ``imubench home`` sizes and clears the board that is really used)."""
    if name == "leaderboard" and os.environ.get(LEADERBOARD_ENV):
        return Path(os.environ[LEADERBOARD_ENV]).expanduser()
    return root / name


def area(name: str) -> Area:
    """The :data:`AREAS` entry ``name``; :class:`~imubench.errors.UnknownNameError` (with close names) otherwise."""
    from imubench.errors import UnknownNameError

    if name not in AREAS:
        raise UnknownNameError.of("data-home area", name, AREAS, hint=f"Areas: {', '.join(AREAS)}.")
    return AREAS[name]


def _files(folder: Path) -> list[Path]:
    return [f for f in folder.rglob("*") if f.is_file()] if folder.is_dir() else []


def area_usage(home: Path | None = None) -> list[dict[str, Any]]:
    """One row per :data:`AREAS` folder (present or not), then one per other folder found in the home (e.g. a
    maintainer script's runs): ``name, files, bytes, recomputable, holds, path``."""
    root = home if home is not None else data_home()
    others = sorted(p.name for p in root.iterdir() if p.is_dir() and p.name not in AREAS
                    and not p.name.startswith(".")) if root.is_dir() else []  # fmt: skip
    rows: list[dict[str, Any]] = []
    for name in [*AREAS, *others]:
        path = area_path(name, root)
        files = _files(path)
        info = AREAS.get(name, Area(name, "not an imubench area (left as it is)", False))
        rows.append({"name": name, "files": len(files), "bytes": sum(f.stat().st_size for f in files),
                     "recomputable": info.recomputable, "holds": info.holds, "path": str(path)})  # fmt: skip
    return rows


def clear_area(name: str, home: Path | None = None) -> int:
    """Delete the data home's folder ``name`` (one of :data:`AREAS`, else :func:`area`'s error) and return the
    bytes freed. The folder is first renamed aside, so a reader never sees it half deleted and a later command
    simply starts it afresh."""
    import shutil

    from imubench.errors import storage_error

    area(name)
    root = home if home is not None else data_home()
    path = area_path(name, root)
    if not path.exists():
        return 0
    freed = sum(f.stat().st_size for f in _files(path))
    doomed = path.parent / f".{name}.deleting-{os.getpid()}"
    try:
        path.rename(doomed)
        shutil.rmtree(doomed)
    except OSError as err:
        raise storage_error(err, f"delete the {name} area", path) from err
    return freed


#: Characters a name keeps when it becomes part of a file name; anything else becomes ``_``.
_UNSAFE = re.compile(r"[^A-Za-z0-9._+-]")
#: Longest part of a file name made from a user's name (file systems allow 255 bytes for the whole name).
MAX_NAME_PART = 64


#: Longest :func:`plain_name`.
MAX_PLAIN_PART = 80


def plain_name(part: object) -> str:
    """``part`` with every character outside ``[A-Za-z0-9._+-]`` replaced by ``_``, cut at :data:`MAX_PLAIN_PART`
    characters, without :func:`safe_name`'s hash: the file names of study cells and of a board's robustness
    records, which are looked up by these names and so must not change (new paths use :func:`safe_name`)."""
    return _UNSAFE.sub("_", str(part))[:MAX_PLAIN_PART]


def safe_name(part: object) -> str:
    """``part`` as one safe file-name component: no separator, no ``..``, no leading dot, at most
    :data:`MAX_NAME_PART` characters. A name that had to change gets a short hash of the original, so two
    different names never map to the same file (``"1/../x"`` -> ``"1_.._x-3f2a9c1b"``)."""
    import hashlib

    text = str(part)
    out = _UNSAFE.sub("_", text).lstrip(".") or "_"
    if out != text or len(out) > MAX_NAME_PART:
        digest = hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest()[:8]
        out = f"{out[: MAX_NAME_PART - 9]}-{digest}"
    return out
