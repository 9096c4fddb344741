"""The code an estimator runs, as one hash: a cached job is reused only by the code that computed it.

An estimator's version is the promise its author makes about behaviour; the hash here is the check. It covers
every file of the package the estimator's class (or factory) comes from, weights and constants included, and
every file of ``imubench`` itself (the kernels, the training pipeline and the kinematics estimators call). An
edit anywhere in either, without a version bump, makes the harness compute the jobs again instead of serving
those of the old code. That matters most to a maintainer who regenerates the reference board after a change.
Byte-code caches (``__pycache__``) are left out. Each package is hashed once per process, at first use: the code
a process runs is the code it imported, whatever is edited on disk afterwards.
"""

from __future__ import annotations

import hashlib
import sys
from functools import lru_cache
from pathlib import Path
from typing import Any

from imubench.io import file_sha256

#: A package folder with more files than this (an installed third-party library) is represented by the estimator's
#: own module file instead: hashing it whole would cost seconds and say little about the estimator.
MAX_TREE_FILES = 5000


def code_sha256(obj: Any) -> str | None:
    """SHA-256 (hex) of the code behind ``obj`` (an estimator class, factory or instance) and of ``imubench``;
    None when neither can be found on disk (code typed into an interactive session)."""
    module = getattr(obj, "__module__", None) or type(obj).__module__
    roots = {root for root in (_code_root(module), _code_root(__name__)) if root is not None}
    if not roots:
        return None
    h = hashlib.sha256()
    for root in sorted(roots):
        h.update(_tree_sha256(root).encode())
    return h.hexdigest()


@lru_cache(maxsize=256)
def _code_root(module_name: str) -> str | None:
    """The folder of the top-level package of ``module_name`` (or the module's file), or None."""
    top = sys.modules.get(module_name.partition(".")[0])
    paths = [str(Path(p).resolve()) for p in getattr(top, "__path__", None) or []]
    if paths and len(_files(paths[0])) <= MAX_TREE_FILES:
        return paths[0]
    file = getattr(sys.modules.get(module_name), "__file__", None)
    return str(Path(file).resolve()) if file else None


@lru_cache(maxsize=64)
def _files(root: str) -> tuple[Path, ...]:
    """The files under ``root`` (a folder, or one file), byte-code caches left out; listed once per process."""
    base = Path(root)
    if base.is_file():
        return (base,)
    return tuple(sorted(p for p in base.rglob("*") if p.is_file() and "__pycache__" not in p.relative_to(base).parts))


@lru_cache(maxsize=64)
def _tree_sha256(root: str) -> str:
    """SHA-256 over the files under ``root`` (a folder, or one file): each one's relative path and content."""
    h = hashlib.sha256()
    base = Path(root)
    for p in _files(root):
        rel = p.name if base.is_file() else p.relative_to(base).as_posix()
        h.update(f"{rel}\0{file_sha256(p)}\n".encode())
    return h.hexdigest()
