"""An estimator's recipe: a picklable :class:`EstimatorSpec` (registry metadata plus a factory and
parameters, or an instance) that a worker builds, and :func:`resolve_estimator`, which makes one from a
registered name, a ``module:Class`` or ``path/to/file.py:Class`` spec, or an instance.
"""

from __future__ import annotations

import contextlib
import copy
import hashlib
import json
from dataclasses import dataclass
from typing import Any

from imubench.errors import InputError, ParameterError
from imubench.estimators.contract import constructor_parameters, get_params
from imubench.estimators.fingerprint import code_sha256
from imubench.estimators.registry import estimator_info, make_estimator, typed_params
from imubench.estimators.sources import load_source


@dataclass(frozen=True)
class EstimatorSpec:
    """A picklable recipe for an estimator: registry metadata plus a factory and parameters, or an instance."""

    name: str
    version: str
    family: str
    params: dict[str, Any]
    trained_on: tuple[str, ...] = ()
    tuned_on: tuple[str, ...] = ()
    reference: str = ""
    target: str = ""
    weights_sha256: str | None = None
    factory: Any = None
    instance: Any = None
    source: dict[str, Any] | None = None  # the code of a spec's class (imubench.estimators.sources.Source)
    code_sha256: str | None = None  # the code it runs (imubench.estimators.fingerprint.code_sha256)

    def build(self) -> Any:
        """A fresh estimator (a copy of the instance, or ``factory(**params)``)."""
        if self.instance is not None:
            return copy.deepcopy(self.instance)
        return self.factory(**self.params)

    def record(self) -> dict[str, Any]:
        """The ``estimator`` block of a result file."""
        return {"name": self.name, "version": self.version, "family": self.family, "params": self.params,
                "trained_on": list(self.trained_on), "tuned_on": list(self.tuned_on),
                "reference": self.reference, "target": self.target,
                **({"source": dict(self.source)} if self.source else {})}  # fmt: skip

    @property
    def key(self) -> str:
        """Cache key of the estimator: name, version, parameters (JSON, sorted) and its weights' hash, if any.

        The weights hash keeps cached jobs of a learned estimator from outliving retrained weights; the code's
        hash (an estimator named by a spec) keeps them from outliving an edit of the user's file.
        """
        parts: list[Any] = [self.name, self.version, self.params]
        if self.weights_sha256:
            parts.append(self.weights_sha256)
        if self.source and self.source.get("sha256"):
            parts.append({"source_sha256": self.source["sha256"]})
        blob = json.dumps(parts, sort_keys=True, default=repr)
        return hashlib.sha256(blob.encode()).hexdigest()

    @property
    def job_key(self) -> str:
        """Key of this estimator's cached jobs and probes: :attr:`key` and the hash of the code it runs, so a job
        computed by other code (an edit without a version bump) is computed again. File names of results use
        :attr:`key` alone: a rerun after an edit replaces its results instead of leaving them beside new ones."""
        if not self.code_sha256:
            return self.key
        return hashlib.sha256(f"{self.key}:{self.code_sha256}".encode()).hexdigest()

    def __getstate__(self) -> dict[str, Any]:
        # The class of a user's file lives in a module only this process has: a worker loads it again.
        state = dict(self.__dict__)
        if self.source is not None:
            state["factory"] = None
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        if self.source is not None and self.factory is None and self.instance is None:
            object.__setattr__(self, "factory", load_source(self.source))


def resolve_estimator(estimator_or_name: Any, params: dict[str, Any] | None = None) -> EstimatorSpec:
    """An :class:`EstimatorSpec` from a registered name, a ``module:Class`` / ``path/to/file.py:Class`` spec
    (both plus ``params``, read by the constructor's types) or an estimator instance."""
    params = dict(params or {})
    if isinstance(estimator_or_name, EstimatorSpec):
        if params:
            raise InputError("params cannot be combined with an EstimatorSpec")
        return estimator_or_name
    if isinstance(estimator_or_name, str):
        info = estimator_info(estimator_or_name)
        # Typed now, so the recorded parameters and the cache key are the values the estimator runs with.
        params = typed_params(estimator_or_name, params)
        est = make_estimator(estimator_or_name, **params)  # validates the parameter names now, in the caller
        full = {**info.default_params(), **params}
        with contextlib.suppress(Exception):  # an estimator without readable params still runs
            full = {**full, **get_params(est)}
        factory = info.load()
        rec = info.to_dict()
        if info.source is not None and not _accepts(factory, full):  # a worker rebuilds it from its code
            names = {p.name for p in constructor_parameters(factory)}
            full = {k: v for k, v in full.items() if k in names}
        return EstimatorSpec(
            name=info.name, version=info.version, family=info.family, params=full, trained_on=info.trained_on,
            tuned_on=tuple(getattr(est, "tuned_on", ()) or ()), reference=info.reference, target=rec["target"],
            weights_sha256=getattr(est, "weights_sha256", None),
            factory=factory if _accepts(factory, full) else None, instance=None if _accepts(factory, full) else est,
            source=info.source, code_sha256=code_sha256(factory),
        )  # fmt: skip
    if params:
        raise InputError("params can only be given with a registered estimator name, not with an instance")
    est = estimator_or_name
    if not (hasattr(est, "reset") and hasattr(est, "step")):
        raise ParameterError(f"expected a registered estimator name or an object with reset() and step(), got {est!r}")
    name = getattr(est, "registry_name", None) or type(est).__name__
    version, family, trained, ref = str(getattr(est, "version", "0")), "user", (), ""
    try:
        info = estimator_info(name)
        version, family, trained, ref = info.version, info.family, info.trained_on, info.reference
    except KeyError:
        pass
    try:
        p = get_params(est)
    except Exception:  # noqa: BLE001
        p = {}
    return EstimatorSpec(
        name=name, version=version, family=family, params=p, trained_on=tuple(trained),
        tuned_on=tuple(getattr(est, "tuned_on", ()) or ()), reference=ref,
        target=f"{type(est).__module__}:{type(est).__qualname__}",
        weights_sha256=getattr(est, "weights_sha256", None), instance=est, code_sha256=code_sha256(est),
    )  # fmt: skip


def _accepts(factory: Any, params: dict[str, Any]) -> bool:
    try:
        accepted = constructor_parameters(factory)
    except (TypeError, ValueError):
        return False
    names = {p.name for p in accepted}
    return all(k in names for k in params) or any(p.kind == p.VAR_KEYWORD for p in accepted)
