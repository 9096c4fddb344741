"""The estimator contract and the estimator registry.

Modules: :mod:`~imubench.estimators.contract` (what an estimator is), :mod:`~imubench.estimators.registry`
(names to estimators), :mod:`~imubench.estimators.recipe` (what a worker builds),
:mod:`~imubench.estimators.checks` (the conformance suite) and :mod:`~imubench.estimators.causality` (the
whole-trial look-ahead check). The contract's and the registry's names are importable from here.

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

from imubench.estimators.contract import (
    BaseEstimator,
    Estimator,
    TrialSpec,
    constructor_parameters,
    get_params,
    run_trial,
)
from imubench.estimators.registry import (
    BASELINE_FAMILIES,
    ENTRY_POINT_GROUP,
    FAMILIES,
    LEARNED_FAMILIES,
    EstimatorInfo,
    estimator_info,
    list_estimators,
    load_plugins,
    make_estimator,
    register_estimator,
    unregister_estimator,
)

__all__ = [
    "BASELINE_FAMILIES",
    "BaseEstimator",
    "ENTRY_POINT_GROUP",
    "Estimator",
    "EstimatorInfo",
    "FAMILIES",
    "LEARNED_FAMILIES",
    "TrialSpec",
    "constructor_parameters",
    "estimator_info",
    "get_params",
    "list_estimators",
    "load_plugins",
    "make_estimator",
    "register_estimator",
    "run_trial",
    "unregister_estimator",
]
