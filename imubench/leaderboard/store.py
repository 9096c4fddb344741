"""The boards and their entry files: where the reference and local boards are, an entry's path, its content
hash, atomic locked writes (:func:`write_entry`) and pruning superseded entries.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from imubench.errors import ImubenchError, ProblemsError
from imubench.io import atomic_write_json, clean_stale_tmp, file_lock
from imubench.paths import LEADERBOARD_ENV, data_home, safe_name
from imubench.results import (
    Result,
    jsonable,
)
from imubench.sysinfo import source_root

ENV_VAR = LEADERBOARD_ENV


REFERENCE_ENV_VAR = "IMUBENCH_REFERENCE_LEADERBOARD"


REFERENCE, LOCAL = "reference", "local"


ENTRY_SCHEMA_VERSION = 1


NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._+-]{0,79}$")


class SubmissionError(ProblemsError):
    """A submission was rejected; ``problems`` lists every problem. The leaderboard was not changed."""

    def __init__(self, problems: list[str]):
        super().__init__(problems, source="submission")

    def format(self) -> str:
        if len(self.problems) == 1:  # one problem, one line
            return f"submission rejected (leaderboard unchanged): {self.problems[0]}"
        lines = "\n".join(f"  - {p}" for p in self.problems)
        return f"submission rejected, {len(self.problems)} problem(s) (leaderboard unchanged):\n{lines}"


def leaderboard_dir(directory: str | os.PathLike[str] | None = None) -> Path:
    """The local (writable) leaderboard directory (see the module docstring); created on demand."""
    if directory is not None:
        path = Path(directory)
    elif os.environ.get(ENV_VAR):
        path = Path(os.environ[ENV_VAR]).expanduser()
    else:
        path = data_home() / "leaderboard"
    (path / "entries").mkdir(parents=True, exist_ok=True)
    return path


def reference_dir() -> Path | None:
    """The reference board: ``$IMUBENCH_REFERENCE_LEADERBOARD`` (empty: none), else the checkout's
    committed ``leaderboard/``; None for an installed package without a checkout. Never created."""
    if REFERENCE_ENV_VAR in os.environ:
        value = os.environ[REFERENCE_ENV_VAR].strip()
        return Path(value).expanduser() if value else None
    root = source_root()
    if (root / "pyproject.toml").exists() and (root / "leaderboard").is_dir():
        return root / "leaderboard"
    return None


def require_reference_dir(action: str = "writes") -> Path:
    """:func:`reference_dir`, or an :class:`~imubench.errors.ImubenchError` saying that ``--reference`` (which
    ``action`` the board) needs a checkout's committed board."""
    ref = reference_dir()
    if ref is None:
        raise ImubenchError(
            f"no reference board: --reference {action} a checkout's committed leaderboard/ (or ${REFERENCE_ENV_VAR})"
        )
    return ref


def release_key(dataset: dict[str, Any]) -> tuple[str, bool]:
    """The release a dataset record belongs to and whether it may be ranked with it (its file matched the
    release fingerprint or the release has none); a mismatching file is keyed by its content hash too."""
    from imubench.data.release import MISMATCH, release_of_record

    rel = release_of_record(dataset)
    if (dataset.get("release_check") or {}).get("status") == MISMATCH:
        return f"{rel}:sha-{str(dataset['sha256'])[:12]}", False
    return rel, True


def entry_path(directory: Path, dataset: dict[str, Any], name: str, version: str) -> Path:
    """``entries/<dataset>/<release folder>/<name>__<version>.json`` under ``directory``."""
    from imubench.data.release import release_folder

    group = safe_name(release_folder(release_key(dataset)[0]))
    return directory / "entries" / safe_name(dataset["name"]) / group / f"{safe_name(name)}__{safe_name(version)}.json"


def content_sha256(d: dict[str, Any]) -> str:
    """Identity of an entry's content: dataset hash, split hash, estimator name/version/params, predictions."""
    key = [d["dataset"]["sha256"], d["split"]["trials_sha256"], d["estimator"]["name"], d["estimator"]["version"],
           d["estimator"].get("params", {}), d.get("provenance", {}).get("predictions_sha256")]  # fmt: skip
    return hashlib.sha256(json.dumps(jsonable(key), sort_keys=True).encode()).hexdigest()


def entry_dict(result: Result | dict[str, Any], kind: str, meta: dict[str, Any] | None) -> dict[str, Any]:
    d = result.to_dict() if isinstance(result, Result) else jsonable(dict(result))
    d.pop("files", None)  # local paths mean nothing in a shared leaderboard
    d["entry"] = {"schema_version": ENTRY_SCHEMA_VERSION, "kind": kind, "content_sha256": content_sha256(d),
                  "meta": jsonable(meta or {})}  # fmt: skip
    return d


@contextlib.contextmanager
def board_lock(directory: Path) -> Iterator[None]:
    """The board's write lock; temporary files an interrupted writer left behind are removed under it."""
    with file_lock(directory / "entries" / ".lock"):
        clean_stale_tmp(directory)
        yield


def write_entry(result: Result | dict[str, Any], kind: str = "baseline", meta: dict[str, Any] | None = None,
                overwrite: bool = False, directory: str | os.PathLike[str] | None = None) -> Path:  # fmt: skip
    """Write ``result`` as a leaderboard entry atomically; returns its path.

    An entry with the same path and the same content is left as it is. Different content under the same
    estimator name and version raises :class:`SubmissionError` unless ``overwrite`` (baselines re-run by
    the suite overwrite their own entries).
    """
    lb = leaderboard_dir(directory)
    d = entry_dict(result, kind, meta)
    path = entry_path(lb, d["dataset"], d["estimator"]["name"], d["estimator"]["version"])
    with board_lock(lb):
        write_locked(path, d, overwrite)
    return path


def prune_superseded(written: list[Path], directory: str | os.PathLike[str] | None = None) -> list[Path]:
    """Remove entries of ``directory`` that ``written`` entries supersede: the same release, split, estimator
    and version at another path (e.g. the layout before releases). Returns the removed paths."""
    lb = leaderboard_dir(directory)

    def key(d: dict[str, Any]) -> tuple[str, ...]:
        return (release_key(d["dataset"])[0], d["split"]["trials_sha256"], d["estimator"]["name"],
                str(d["estimator"]["version"]))  # fmt: skip

    keep = {p.resolve() for p in written}
    new = {key(d) for p in written if (d := read_entry(p)) is not None}
    removed = []
    with board_lock(lb):
        for path in sorted((lb / "entries").glob("*/*/*.json")):
            d = read_entry(path)
            if d is not None and path.resolve() not in keep and key(d) in new:
                path.unlink()
                removed.append(path)
                if not any(path.parent.iterdir()):
                    path.parent.rmdir()
    return removed


def write_locked(path: Path, d: dict[str, Any], overwrite: bool) -> None:
    if path.exists():
        old = read_entry(path)
        same = old is not None and old.get("entry", {}).get("content_sha256") == d["entry"]["content_sha256"]
        if same and not overwrite:
            return
        if not same and not overwrite:
            raise SubmissionError([conflict_message(path, d)])
    atomic_write_json(path, d)


def conflict_message(path: Path, d: dict[str, Any]) -> str:
    e = d["estimator"]
    return (
        f"an entry named {e['name']!r} version {e['version']!r} already exists for {d['dataset']['name']} "
        f"(sha256 {d['dataset']['sha256'][:12]}) with other content ({path}); choose another name or version"
    )


def read_entry(path: Path) -> dict[str, Any] | None:
    try:
        d = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError):
        return None
    return d if isinstance(d, dict) else None
