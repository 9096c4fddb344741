"""The estimator registry: :func:`register_estimator` (decorator or ``"module:attr"`` string), lazy loading,
:func:`make_estimator`, :func:`estimator_info`, :func:`list_estimators`, and third-party registration through
the ``imubench.estimators`` entry-point group (:func:`load_plugins`).

Where a name is accepted, so is gymnasium's entry-point convention (:mod:`imubench.estimators.sources`):
``module:Class`` or ``path/to/file.py:Class``. :func:`estimator_info` resolves such a spec in every process
that asks (a worker included): a class the loaded code registers itself keeps its registered name and metadata;
any other class is registered under its own name (family ``user``). Either way the entry carries the code's
``source`` (spec, path, SHA-256).
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib
import inspect
import os
import sys
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from typing import Any, TypeVar

from imubench.errors import ImubenchError, InputError, ParameterError, UnknownNameError
from imubench.estimators.contract import constructor_parameters
from imubench.estimators.parameters import coerce_parameters
from imubench.estimators.sources import (
    USER_MODULE_PREFIX,
    check_estimator_class,
    check_instance,
    is_spec,
    load_spec,
)

ENTRY_POINT_GROUP = "imubench.estimators"


# The approaches of the Deep Inertial Pose study, plus peers (other libraries) and users.
FAMILIES = ("classical", "peer", "model-free", "hybrid-complementary", "hybrid-cff", "user")


LEARNED_FAMILIES = ("model-free", "hybrid-complementary", "hybrid-cff")


#: Families whose estimators ``imubench run-baselines`` runs unless a registration says otherwise
#: (``register_estimator(..., baseline=...)``; e.g. a slow optional peer opts out, a learned model opts in).
BASELINE_FAMILIES = ("classical", "peer")


@dataclass(frozen=True)
class EstimatorInfo:
    """Registry metadata of one estimator."""

    name: str
    target: str | Callable[..., Any]  # a class/factory, or a lazy "module:attr" string
    version: str = "0"
    family: str = "user"
    reference: str = ""
    description: str = ""
    trained_on: tuple[str, ...] = ()  # "dataset:split" entries the estimator was trained or tuned on
    params: dict[str, Any] = field(default_factory=dict)
    baseline: bool = False  # run by `imubench run-baselines` (and the reference board)
    source: dict[str, Any] | None = None  # where a spec's code is (sources.Source.to_dict()), else None

    def load(self) -> Callable[..., Any]:
        """The factory (class or function); lazy string targets are imported now."""
        if not isinstance(self.target, str):
            return self.target
        module_name, _, attr = self.target.partition(":")
        if not attr:
            raise InputError(f"estimator {self.name!r}: lazy target must be 'module:attr', got {self.target!r}")
        obj: Any = importlib.import_module(module_name)
        for part in attr.split("."):
            obj = getattr(obj, part)
        return obj

    def default_params(self) -> dict[str, Any]:
        """Constructor defaults merged with registered parameter overrides."""
        out = {p.name: p.default for p in constructor_parameters(self.load()) if p.default is not p.empty}
        out.update(self.params)
        return out

    def to_dict(self) -> dict[str, Any]:
        if self.source is not None:
            target = str(self.source["spec"])
        elif isinstance(self.target, str):
            target = self.target
        else:
            target = f"{self.target.__module__}:{self.target.__qualname__}"
        out = {
            "name": self.name,
            "version": self.version,
            "family": self.family,
            "reference": self.reference,
            "description": self.description,
            "trained_on": list(self.trained_on),
            "target": target,
        }
        if self.source is not None:
            out["source"] = dict(self.source)
        return out

    as_dict = to_dict  # deprecated name (one verb for records: to_dict)


_REGISTRY: dict[str, EstimatorInfo] = {}


_PLUGINS_LOADED = False


T = TypeVar("T")


def _same_target(a: str | Callable[..., Any], b: str | Callable[..., Any]) -> bool:
    def key(t: str | Callable[..., Any]) -> str:
        return t if isinstance(t, str) else f"{t.__module__}:{t.__qualname__}"

    return key(a) == key(b)


def _same_user_file(a: Any, b: Any) -> bool:
    """Both targets are one class of one file, loaded twice: by a spec (``file.py:Class``; an edited file loaded
    again replaces its entries) and, say, by a plain import of the same file under another module name."""

    def origin(t: Any) -> tuple[str, str] | None:
        module = getattr(t, "__module__", None)
        if isinstance(t, str) or not isinstance(module, str):
            return None
        path = getattr(sys.modules.get(module), "__file__", None)
        return None if path is None else (os.path.realpath(path), getattr(t, "__qualname__", ""))

    def from_spec(t: Any) -> bool:
        return isinstance(getattr(t, "__module__", None), str) and t.__module__.startswith(USER_MODULE_PREFIX)

    oa = origin(a)
    return oa is not None and oa == origin(b) and (from_spec(a) or from_spec(b))


def register_estimator(
    name: str,
    target: str | Callable[..., Any] | None = None,
    *,
    version: str = "0",
    family: str = "user",
    reference: str = "",
    description: str = "",
    trained_on: tuple[str, ...] | list[str] = (),
    params: dict[str, Any] | None = None,
    overwrite: bool = False,
    baseline: bool | None = None,
) -> Any:
    """Register an estimator under ``name``: as a decorator, or with a class or ``"module:attr"`` string.

    ``params`` overrides constructor defaults (e.g. one class registered twice with different settings).
    ``baseline``: whether ``imubench run-baselines`` runs it (default: its family is in
    :data:`BASELINE_FAMILIES`).
    Re-registering a name with a different target raises ``ValueError`` unless ``overwrite=True``;
    registering the same target again (a module imported twice) is a no-op.
    """
    if family not in FAMILIES:
        raise InputError(f"estimator {name!r}: family must be one of {FAMILIES}, got {family!r}")
    if not name or any(c.isspace() for c in name) or "/" in name:
        raise InputError(f"estimator name must be non-empty without spaces or '/', got {name!r}")

    def _register(obj: T) -> T:
        summary = description
        if not summary and not isinstance(obj, str):
            summary = (inspect.getdoc(obj) or "").split("\n")[0]
        info = EstimatorInfo(
            name=name, target=obj, version=str(version), family=family, reference=reference,
            description=summary, trained_on=tuple(trained_on), params=dict(params or {}),
            baseline=family in BASELINE_FAMILIES if baseline is None else bool(baseline),
        )  # fmt: skip
        old = _REGISTRY.get(name)
        if old is not None and not overwrite and not _same_user_file(old.target, obj):
            if _same_target(old.target, obj) and old.params == info.params and old.version == info.version:
                return obj
            raise InputError(
                f"estimator {name!r} is already registered (target {old.to_dict()['target']}, version "
                f"{old.version}); choose another name or pass overwrite=True"
            )
        _REGISTRY[name] = info
        return obj

    if target is None:
        return _register
    _register(target)
    return target


def unregister_estimator(name: str) -> None:
    """Remove ``name`` from the registry (mainly for tests)."""
    _REGISTRY.pop(name, None)


def load_plugins(force: bool = False) -> list[str]:
    """Import every ``imubench.estimators`` entry point once; returns the entry-point names loaded.

    A plugin that fails to import is reported with a warning and skipped, so one broken package does not
    hide the others.
    """
    global _PLUGINS_LOADED
    if _PLUGINS_LOADED and not force:
        return []
    _PLUGINS_LOADED = True
    loaded = []
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        try:
            obj = ep.load()
            if callable(obj) and not inspect.ismodule(obj) and not inspect.isclass(obj):
                obj()  # an entry point may name a register() function instead of a module
            loaded.append(ep.name)
        except Exception as err:  # noqa: BLE001 - report and continue with the other plugins
            warnings.warn(f"imubench: estimator plugin {ep.name!r} ({ep.value}) failed to load: {err}", stacklevel=2)
    return loaded


def estimator_info(name: str) -> EstimatorInfo:
    """Registry entry for ``name``, or for a ``module:Class`` / ``path/to/file.py:Class`` spec (its code is
    imported or run now; see :func:`spec_info`); unknown names get close-match suggestions."""
    if name not in _REGISTRY:
        load_plugins()
    if name not in _REGISTRY and is_spec(name):
        return spec_info(name)
    if name not in _REGISTRY:
        raise UnknownNameError.of("estimator", name, _REGISTRY,
                                  hint="Run `imubench estimators` to list them, or name your own class as "
                                  "'module:Class' or 'path/to/file.py:Class'.")  # fmt: skip
    return _REGISTRY[name]


def spec_info(spec: str) -> EstimatorInfo:
    """The registry entry of the class (or factory) a ``module:Class`` or ``path/to/file.py:Class`` spec names.

    The code is imported (a file is run, once per content). A class the code registers itself keeps its
    registered name and metadata; another is registered under its ``__qualname__`` (family ``user``, version
    its ``version`` attribute or ``"0"``). The entry's ``source`` records the spec, path and SHA-256.
    """
    obj, src = load_spec(spec)
    check_estimator_class(spec, obj)
    mine = [i for i in _REGISTRY.values() if not isinstance(i.target, str) and i.target is obj]
    if mine:  # registered by the loaded code itself: its name, version and family (the plain one first)
        info = dataclasses.replace(min(mine, key=lambda i: (bool(i.params), i.name)), source=src.to_dict())
        _REGISTRY[info.name] = info
        return info
    name = getattr(obj, "__qualname__", None) or getattr(obj, "__name__", "") or src.attr
    version = getattr(obj, "version", "0")
    old = _REGISTRY.get(name)
    if old is not None and not (old.source and old.source.get("path") == src.path):
        raise InputError(f"estimator {spec!r}: its name {name!r} is already taken by {old.to_dict()['target']}; "
                         f"register yours under another name (imubench.register_estimator('my-name')) in "
                         f"{src.path or src.module}")  # fmt: skip
    info = EstimatorInfo(
        name=name, target=obj, version=str(version) if isinstance(version, str | int | float) else "0",
        family="user", reference=spec, description=(inspect.getdoc(obj) or "").split("\n")[0], source=src.to_dict(),
    )  # fmt: skip
    _REGISTRY[name] = info  # an edited file (same path, new content) replaces its earlier entry
    return info


def typed_params(name: str, params: dict[str, Any]) -> dict[str, Any]:
    """``params`` of the registered estimator ``name`` read by the types its constructor declares
    (:mod:`imubench.estimators.parameters`); unknown names pass through for :func:`make_estimator` to refuse."""
    factory = estimator_info(name).load()
    return coerce_parameters(f"estimator {name!r}", factory, constructor_parameters(factory), params)


def make_estimator(name: str, **params: Any) -> Any:
    """Build the registered estimator ``name`` with constructor keyword ``params``.

    Values are read by the types the constructor declares (``"False"`` is false, ``"3"`` is 3; see
    :mod:`imubench.estimators.parameters`); a value that does not parse, or an unknown parameter name, raises
    :class:`~imubench.errors.ParameterError` naming the accepted ones.
    """
    info = estimator_info(name)
    factory = info.load()
    accepted = constructor_parameters(factory)
    merged = typed_params(name, {**info.params, **params})
    accepts_kwargs = any(p.kind == p.VAR_KEYWORD for p in accepted)
    known = [p.name for p in accepted]
    unknown = [k for k in merged if k not in known]
    if unknown and not accepts_kwargs:
        raise ParameterError(f"estimator {name!r} has no parameter(s) {unknown}; parameters: {known}")
    try:
        est = factory(**merged)
    except (TypeError, ValueError) as err:
        if isinstance(err, ImubenchError):
            raise
        # A constructor that refuses a value is refusing the user's parameter, not failing.
        raise ParameterError(f"estimator {name!r} refused its parameters {params}: {err}") from err
    if info.source is not None:
        check_instance(name, est)
    # Tag the instance so results can name it without guessing.
    with contextlib.suppress(AttributeError):
        est.registry_name = info.name
    return est


def list_estimators(family: str | None = None) -> list[EstimatorInfo]:
    """Registered estimators sorted by name, optionally of one family (entry points loaded first)."""
    load_plugins()
    rows = sorted(_REGISTRY.values(), key=lambda i: i.name)
    return [r for r in rows if family is None or r.family == family]
