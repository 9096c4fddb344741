"""Estimators named by where their code is, in gymnasium's entry-point convention: ``module:attr`` (an importable
module) or ``path/to/file.py:attr`` (a file of the user's), wherever an estimator name is accepted.

:func:`load_spec` imports the module or runs the file and returns the class (or factory) with a :class:`Source`
record: the spec as written, the absolute path of the code and its SHA-256, so a result says which file and class
produced it and a cached job never outlives an edit of the file. :func:`load_source` rebuilds the object from that
record in another process (a ``loky`` or Dask worker), refusing a file that changed since.

Loading a ``.py`` file **runs it**, as ``python file.py`` would (without ``__name__ == "__main__"``): naming a
file is the user's explicit request to run their own code. Data files (datasets, predictions) are never code.
Every failure is one line: a missing file or module, no such attribute (with close names), code that fails to
import (its last line in the file), an object that is not an estimator.
"""

from __future__ import annotations

import importlib
import importlib.util
import re
import sys
import traceback
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from imubench.errors import InputError, MissingFileError, UnknownNameError, did_you_mean
from imubench.io import file_sha256

_ATTR_RE = re.compile(r"^[A-Za-z_]\w*(\.[A-Za-z_]\w*)*$")


_MODULE_RE = _ATTR_RE


#: Prefix of the module names under which user files are loaded (one per file content: ``sys.modules`` keeps them).
USER_MODULE_PREFIX = "imubench_user_"


FORM = "'module:Class' or 'path/to/file.py:Class'"


@dataclass(frozen=True)
class Source:
    """Where an estimator named by a spec comes from: ``kind`` ``"file"`` or ``"module"``, the ``module``
    name it was imported under, the ``attr`` within it, and the code's absolute ``path`` and ``sha256`` (None
    for a module without a file)."""

    spec: str
    kind: str
    module: str
    attr: str
    path: str | None
    sha256: str | None

    def to_dict(self) -> dict[str, Any]:
        """The ``source`` record of a result's ``estimator`` block."""
        return asdict(self)


def is_spec(text: object) -> bool:
    """Whether ``text`` is written as an entry-point spec (``left:attr`` with a non-empty left side)."""
    if not isinstance(text, str) or ":" not in text:
        return False
    left, _, attr = text.rpartition(":")
    return bool(left.strip()) and bool(attr)


def _is_file_form(left: str) -> bool:
    return left.endswith(".py") or "/" in left or "\\" in left


def load_spec(spec: str) -> tuple[Any, Source]:
    """The object ``spec`` names (``module:attr`` or ``path/to/file.py:attr``) and its :class:`Source`.

    Raises a one-line :class:`~imubench.errors.ImubenchError`: :class:`~imubench.errors.MissingFileError` for a
    file that does not exist, :class:`~imubench.errors.UnknownNameError` (with close names) for a missing
    attribute, :class:`~imubench.errors.InputError` for a malformed spec, a missing module or code that fails.
    """
    left, _, attr = spec.rpartition(":")
    if not is_spec(spec) or not _ATTR_RE.match(attr):
        raise InputError(f"estimator {spec!r}: expected {FORM} (a Python name after the last ':')")
    if _is_file_form(left):
        module, path, sha = _load_file(spec, Path(left).expanduser())
        kind = "file"
    else:
        module = _import_module(spec, left)
        kind = "module"
        file = getattr(module, "__file__", None)
        path = str(Path(file).resolve()) if file else None
        sha = file_sha256(Path(file)) if file and Path(file).is_file() else None
    obj = resolve_attr(module, attr, f"{kind} {path or left}", spec)
    return obj, Source(spec, kind, module.__name__, attr, path, sha)


def load_source(record: dict[str, Any]) -> Any:
    """The object a :meth:`Source.to_dict` record names, loaded again (e.g. in a worker process); code whose
    content changed since the record was made is refused (the run would mix two versions of it)."""
    spec = str(record["spec"])
    if record.get("kind") == "file":
        module, path, sha = _load_file(spec, Path(str(record["path"])))
        obj = resolve_attr(module, str(record["attr"]), f"file {path}", spec)
    else:
        obj, src = load_spec(spec)
        path, sha = src.path, src.sha256
    if record.get("sha256") and sha != record["sha256"]:
        raise InputError(f"estimator {spec!r}: {path} changed while it was in use (sha256 "
                         f"{str(record['sha256'])[:12]} -> {str(sha)[:12]}); run it again")  # fmt: skip
    return obj


def resolve_attr(module: Any, attr: str, where: str, spec: str) -> Any:
    """``module.<attr>`` for a dotted ``attr``; a missing part is an :class:`~imubench.errors.UnknownNameError`
    naming ``where`` and suggesting its close public names."""
    obj = module
    for part in attr.split("."):
        if not hasattr(obj, part):
            names = [n for n in vars(obj) if not n.startswith("_")] if hasattr(obj, "__dict__") else []
            raise UnknownNameError(f"estimator {spec!r}: no class or factory {part!r} in {where}."
                                   + did_you_mean(part, names))  # fmt: skip
        obj = getattr(obj, part)
    return obj


def _import_module(spec: str, name: str) -> Any:
    if not _MODULE_RE.match(name):
        raise InputError(f"estimator {spec!r}: {name!r} is neither a module name nor a path ending in .py; "
                         f"expected {FORM}")  # fmt: skip
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as err:
        if err.name and (name == err.name or name.startswith(err.name + ".")):
            local = Path(name.replace(".", "/") + ".py")
            hint = f"; for the file in this folder write ./{local}:{spec.rpartition(':')[2]}" if local.is_file() else ""
            raise InputError(f"estimator {spec!r}: no module named {err.name!r} on the Python path{hint}") from err
        raise InputError(f"estimator {spec!r}: importing {name} failed: {_last_line(err, None)}") from err
    except Exception as err:  # noqa: BLE001 - the user's code failed; say where, in one line
        raise InputError(f"estimator {spec!r}: importing {name} failed: {_last_line(err, None)}") from err


def _load_file(spec: str, path: Path) -> tuple[Any, str, str]:
    """The module of the file at ``path`` (run once per content), its absolute path and SHA-256."""
    if not path.is_file():
        what = "is a folder, not a file" if path.is_dir() else "does not exist"
        raise MissingFileError(f"estimator {spec!r}: {path} {what}; expected {FORM}")
    if path.suffix != ".py":
        raise InputError(f"estimator {spec!r}: {path} is not a Python file (.py); expected {FORM}")
    path = path.resolve()
    sha = file_sha256(path)
    stem = re.sub(r"\W", "_", path.stem)
    name = f"{USER_MODULE_PREFIX}{stem}_{sha[:12]}"
    if name in sys.modules:
        return sys.modules[name], str(path), sha
    loader_spec = importlib.util.spec_from_file_location(name, path)
    if loader_spec is None or loader_spec.loader is None:  # pragma: no cover - a .py file always has a loader
        raise InputError(f"estimator {spec!r}: {path} cannot be loaded as a Python module")
    module = importlib.util.module_from_spec(loader_spec)
    sys.modules[name] = module  # before running it: dataclasses and pickling look the module up
    try:
        loader_spec.loader.exec_module(module)
    except BaseException as err:
        del sys.modules[name]
        if not isinstance(err, Exception):
            raise
        raise InputError(f"estimator {spec!r}: running {path} failed: {_last_line(err, path)}") from err
    return module, str(path), sha


def _last_line(err: BaseException, path: Path | None) -> str:
    """``line N: Type: message`` of the deepest frame in ``path`` (or the deepest frame at all)."""
    frames = traceback.extract_tb(err.__traceback__)
    mine = [f for f in frames if path is None or Path(f.filename) == path]
    if isinstance(err, SyntaxError) and err.lineno:
        where = f"line {err.lineno}: "
    else:
        where = f"line {mine[-1].lineno}: " if mine and path is not None else ""
    text = " ".join(str(err).split())
    return f"{where}{type(err).__name__}: {text}"


def check_estimator_class(spec: str, obj: Any) -> None:
    """Refuse an ``obj`` that cannot make an estimator: not callable, or a class without ``reset``/``step``."""
    if not callable(obj):
        raise InputError(f"estimator {spec!r}: {type(obj).__name__} {spec.rpartition(':')[2]!r} is not a class or "
                         "factory; expected a class with reset(spec) and step(acc, gyr, mag, dt)")  # fmt: skip
    if isinstance(obj, type):
        missing = [m for m in ("reset", "step") if not callable(getattr(obj, m, None))]
        if missing:
            raise InputError(f"estimator {spec!r}: class {obj.__qualname__} is not an estimator: it has no "
                             f"{' or '.join(m + '()' for m in missing)} (an estimator has reset(spec) and "
                             "step(acc, gyr, mag, dt) -> (S, 4); see docs/estimators.md)")  # fmt: skip


def check_instance(spec: str, est: Any) -> None:
    """Refuse what a factory returned when it has no ``reset``/``step`` (the contract)."""
    missing = [m for m in ("reset", "step") if not callable(getattr(est, m, None))]
    if missing:
        raise InputError(f"estimator {spec!r} returned {type(est).__name__}, which is not an estimator: it has no "
                         f"{' or '.join(m + '()' for m in missing)}")  # fmt: skip
