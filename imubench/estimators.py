"""The estimator contract and the estimator registry.

An estimator is any object with::

    reset(spec: TrialSpec) -> None
    step(acc, gyr, mag, dt) -> (S, 4)          # (S, 3) arrays in the segment frames, dt seconds
    estimate(acc, gyr, mag, dt) -> (T, S, 4)   # optional: (T, S, 3) arrays, dt float or (T,) array

Units: acc specific force in g (+1 g up at rest), gyr rad/s, mag normalised (|B_earth| = 1).
Outputs are unit quaternions ``(w, x, y, z)`` rotating segment to the NWU world. ``step`` may use only
the samples seen so far; ``estimate`` must equal stepping (``check_estimator`` proves it).
Parameters are plain constructor keywords (scikit-learn style), so ``make_estimator("madgwick-marg",
beta=0.1)`` builds one. Built-in baselines and third-party packages register through the
``imubench.estimators`` entry-point group; entry points are loaded the first time the registry is listed
or asked for a name it does not know (or explicitly with :func:`load_plugins`), never at import.
"""

from __future__ import annotations

import contextlib
import importlib
import inspect
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from typing import Any, Protocol, TypeVar, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from imubench.errors import ImubenchError, InputError, ParameterError, UnknownNameError

ENTRY_POINT_GROUP = "imubench.estimators"
# The approaches of the Deep Inertial Pose study, plus peers (other libraries) and users.
FAMILIES = ("classical", "peer", "model-free", "hybrid-complementary", "hybrid-cff", "user")
LEARNED_FAMILIES = ("model-free", "hybrid-complementary", "hybrid-cff")
#: Families whose estimators ``imubench run-baselines`` runs unless a registration says otherwise
#: (``register_estimator(..., baseline=...)``; e.g. a slow optional peer opts out, a learned model opts in).
BASELINE_FAMILIES = ("classical", "peer")


@dataclass(frozen=True)
class TrialSpec:
    """What an estimator is told before a trial: segment names, sampling rate (Hz), dataset name."""

    segments: tuple[str, ...]
    fs: float
    dataset: str = ""
    use_magnetometer: bool = True

    @property
    def n_segments(self) -> int:
        return len(self.segments)


@runtime_checkable
class Estimator(Protocol):
    """Structural type of an estimator (``estimate`` is optional and not part of the protocol)."""

    def reset(self, spec: TrialSpec) -> None: ...

    def step(self, acc: NDArray[Any], gyr: NDArray[Any], mag: NDArray[Any], dt: float) -> NDArray[Any]: ...


class BaseEstimator:
    """Convenience base: scikit-learn style ``get_params``/``set_params`` and a stored ``spec``.

    Subclasses store every constructor argument under the same attribute name.
    """

    spec: TrialSpec | None = None

    @classmethod
    def _param_names(cls) -> list[str]:
        sig = inspect.signature(cls.__init__)
        return [
            p.name
            for p in sig.parameters.values()
            if p.name != "self" and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
        ]

    def get_params(self) -> dict[str, Any]:
        """Constructor parameters and their current values."""
        return {name: getattr(self, name) for name in self._param_names()}

    def set_params(self, **params: Any) -> BaseEstimator:
        valid = set(self._param_names())
        for key, value in params.items():
            if key not in valid:
                raise ParameterError(f"{type(self).__name__} has no parameter {key!r}; parameters: {sorted(valid)}")
            setattr(self, key, value)
        return self

    def reset(self, spec: TrialSpec) -> None:
        self.spec = spec

    def step(self, acc: NDArray[Any], gyr: NDArray[Any], mag: NDArray[Any], dt: float) -> NDArray[Any]:
        raise NotImplementedError

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({args})"


def get_params(estimator: object) -> dict[str, Any]:
    """Parameters of any estimator: ``get_params()`` when it has one, else its constructor arguments."""
    if hasattr(estimator, "get_params"):
        return dict(estimator.get_params())
    sig = inspect.signature(type(estimator).__init__)
    return {
        p.name: getattr(estimator, p.name)
        for p in sig.parameters.values()
        if p.name != "self" and hasattr(estimator, p.name)
    }


def run_trial(estimator: Any, acc: NDArray[Any], gyr: NDArray[Any], mag: NDArray[Any],
              dt: NDArray[Any] | float, spec: TrialSpec, stream: bool = False) -> NDArray[np.float64]:
    """Run an estimator over one trial ``(T, S, 3)`` arrays; the whole-trial fast path unless ``stream``.

    Returns ``(T, S, 4)`` float64 quaternions. ``dt`` is a float or ``(T,)`` seconds since the previous sample.
    """
    t = acc.shape[0]
    dt_arr = np.broadcast_to(np.asarray(dt, dtype=np.float64), (t,))
    estimator.reset(spec)
    if not stream and hasattr(estimator, "estimate"):
        out = np.asarray(estimator.estimate(acc, gyr, mag, dt), dtype=np.float64)
    else:
        out = np.empty((t, spec.n_segments, 4))
        for k in range(t):
            q = np.asarray(estimator.step(acc[k], gyr[k], mag[k], float(dt_arr[k])))
            if q.shape != out.shape[1:]:
                raise InputError(
                    f"estimator {type(estimator).__name__}.step returned shape {q.shape} at sample {k}, "
                    f"expected {out.shape[1:]}"
                )
            out[k] = q
    expected = (t, spec.n_segments, 4)
    if out.shape != expected:
        raise InputError(f"estimator {type(estimator).__name__} returned shape {out.shape}, expected {expected}")
    return out


# ----------------------------------------------------------------------------------------------------
# Registry
# ----------------------------------------------------------------------------------------------------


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
        factory = self.load()
        sig = inspect.signature(factory.__init__ if inspect.isclass(factory) else factory)
        out = {
            p.name: p.default
            for p in sig.parameters.values()
            if p.name != "self" and p.default is not inspect.Parameter.empty
        }
        out.update(self.params)
        return out

    def as_dict(self) -> dict[str, Any]:
        target = self.target if isinstance(self.target, str) else f"{self.target.__module__}:{self.target.__qualname__}"
        return {
            "name": self.name,
            "version": self.version,
            "family": self.family,
            "reference": self.reference,
            "description": self.description,
            "trained_on": list(self.trained_on),
            "target": target,
        }


_REGISTRY: dict[str, EstimatorInfo] = {}
_PLUGINS_LOADED = False
T = TypeVar("T")


def _same_target(a: str | Callable[..., Any], b: str | Callable[..., Any]) -> bool:
    def key(t: str | Callable[..., Any]) -> str:
        return t if isinstance(t, str) else f"{t.__module__}:{t.__qualname__}"

    return key(a) == key(b)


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
        if old is not None and not overwrite:
            if _same_target(old.target, obj) and old.params == info.params and old.version == info.version:
                return obj
            raise InputError(
                f"estimator {name!r} is already registered (target {old.as_dict()['target']}, version "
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
    """Registry entry for ``name``; unknown names get close-match suggestions."""
    if name not in _REGISTRY:
        load_plugins()
    if name not in _REGISTRY:
        raise UnknownNameError.of("estimator", name, _REGISTRY, hint="Run `imubench estimators` to list them.")
    return _REGISTRY[name]


def make_estimator(name: str, **params: Any) -> Any:
    """Build the registered estimator ``name`` with constructor keyword ``params``.

    Unknown parameter names raise ``TypeError`` listing the accepted ones.
    """
    info = estimator_info(name)
    factory = info.load()
    merged = {**info.params, **params}
    sig = inspect.signature(factory.__init__ if inspect.isclass(factory) else factory)
    accepts_kwargs = any(p.kind == p.VAR_KEYWORD for p in sig.parameters.values())
    known = [p for p in sig.parameters if p != "self"]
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
    # Tag the instance so results can name it without guessing.
    with contextlib.suppress(AttributeError):
        est.registry_name = name
    return est


def list_estimators(family: str | None = None) -> list[EstimatorInfo]:
    """Registered estimators sorted by name, optionally of one family (entry points loaded first)."""
    load_plugins()
    rows = sorted(_REGISTRY.values(), key=lambda i: i.name)
    return [r for r in rows if family is None or r.family == family]
