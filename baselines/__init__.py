"""Baseline estimators of the Deep Inertial Pose study, registered like any user's estimator.

Importing this package (which the ``imubench.estimators`` entry point does) registers them: the classical
numba filters in :mod:`baselines.filters`, the filter-hybrid baselines in :mod:`baselines.cff` and, when the
optional ``vqf`` package is installed, the VQF peer adapters in :mod:`baselines.peers`.
"""

from baselines import cff, filters, peers

__all__ = ["cff", "filters", "peers"]
