"""Baseline estimators of the Deep Inertial Pose study, registered like any user's estimator.

Importing this package (which the ``imubench.estimators`` entry point does) registers them.
"""
