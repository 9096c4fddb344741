"""imubench: a benchmark suite for full-body inertial (MARG) orientation estimation.

Conventions: quaternions ``(w, x, y, z)`` rotating segment to world, NWU world frame, arrays
``(T, S, C)``, acc in g (specific force), gyr in rad/s, mag normalised. See the README.

Public API::

    imubench.load_dataset(name, scale=None) -> Dataset
    imubench.register_estimator / make_estimator / list_estimators / check_estimator
    imubench.evaluate(estimator_or_name, dataset, split="test", params=None, jobs=1) -> Result
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
import warnings
from typing import Any

from imubench._version import __version__
from imubench.data import Dataset, Trial, load_dataset
from imubench.estimators import (
    BaseEstimator,
    TrialSpec,
    list_estimators,
    load_plugins,
    make_estimator,
    register_estimator,
)


def check_estimator(estimator: Any, dataset: Any = None, **kwargs: Any) -> Any:
    """Run the conformance suite on ``estimator`` (see :func:`imubench.estimators.checks.check_estimator`)."""
    from imubench.estimators.checks import check_estimator as _check

    return _check(estimator, dataset=dataset, **kwargs)


def evaluate(
    estimator: Any,
    dataset: Any,
    split: str = "test",
    params: dict[str, Any] | None = None,
    jobs: int = 1,
    **kwargs: Any,
) -> Any:
    """Evaluate an estimator (instance or registered name) on a dataset split; see :func:`imubench.harness.evaluate`."""
    from imubench.harness import evaluate as _evaluate

    return _evaluate(estimator, dataset, split=split, params=params, jobs=jobs, **kwargs)


#: Modules the layout of issue 25 moved into the packages of their stage: old import path -> new one. The old
#: paths still import (a stand-in module that forwards every attribute), with a DeprecationWarning.
MOVED_MODULES = {
    "imubench.kinematics": "imubench.body.kinematics",
    "imubench.kinematics_torch": "imubench.body.kinematics_torch",
    "imubench.data.synth.truth": "imubench.body.floor",
    "imubench.checks": "imubench.estimators.checks",
    "imubench.causality": "imubench.estimators.causality",
    "imubench.plots_skeleton": "imubench.plots.skeleton",
    "imubench.bench_learned": "imubench.bench.learned",
    "imubench.envs.toy": "imubench.data.toy",
    "imubench.compare": "imubench.leaderboard.compare",
    "imubench.suite": "imubench.studies.suite",
    "imubench.tune": "imubench.studies.tune",
    "imubench.reproduce": "imubench.studies.reproduce",
    "imubench.reproduce_nn": "imubench.studies.reproduce_nn",
}


class _MovedModules(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Finds only the old paths of :data:`MOVED_MODULES` (it is asked last, after the real files)."""

    def find_spec(self, fullname: str, path: Any = None, target: Any = None) -> Any:
        return importlib.util.spec_from_loader(fullname, self) if fullname in MOVED_MODULES else None

    def create_module(self, spec: Any) -> None:
        return None  # a plain module, filled in below

    def exec_module(self, module: Any) -> None:
        new = MOVED_MODULES[module.__name__]
        warnings.warn(f"{module.__name__} moved to {new}; import it from there", DeprecationWarning, stacklevel=2)
        real = importlib.import_module(new)
        module.__doc__ = real.__doc__
        module.__getattr__ = lambda name: getattr(real, name)  # type: ignore[method-assign]
        module.__dir__ = lambda: dir(real)  # type: ignore[method-assign]


if not any(isinstance(f, _MovedModules) for f in sys.meta_path):
    sys.meta_path.append(_MovedModules())


def _register_envs() -> None:
    try:
        from imubench.envs import registration
    except ImportError:  # the envs package is optional at import time only while it is being built
        return
    registration.register_all()


_register_envs()

__all__ = [
    "BaseEstimator",
    "Dataset",
    "Trial",
    "TrialSpec",
    "__version__",
    "check_estimator",
    "evaluate",
    "list_estimators",
    "load_dataset",
    "load_plugins",
    "make_estimator",
    "register_estimator",
]
