"""imubench: a benchmark suite for full-body inertial (MARG) orientation estimation.

Conventions: quaternions ``(w, x, y, z)`` rotating segment to world, NWU world frame, arrays
``(T, S, C)``, acc in g (specific force), gyr in rad/s, mag normalised. See the README.

Public API::

    imubench.load_dataset(name, scale=None) -> Dataset
    imubench.register_estimator / make_estimator / list_estimators / check_estimator
    imubench.evaluate(estimator_or_name, dataset, split="test", params=None, jobs=1) -> Result
"""

from __future__ import annotations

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
    """Run the conformance suite on ``estimator`` (see :func:`imubench.checks.check_estimator`)."""
    from imubench.checks import check_estimator as _check

    return _check(estimator, dataset=dataset, **kwargs)


def evaluate(estimator: Any, dataset: Any, split: str = "test", params: dict[str, Any] | None = None,
             jobs: int = 1, **kwargs: Any) -> Any:
    """Evaluate an estimator (instance or registered name) on a dataset split; see :func:`imubench.harness.evaluate`."""
    from imubench.harness import evaluate as _evaluate

    return _evaluate(estimator, dataset, split=split, params=params, jobs=jobs, **kwargs)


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
