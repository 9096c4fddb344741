"""Filter-hybrid baselines (the study's ``hybrid-cff`` family): Madgwick's filter and a correction of its output.

- :mod:`baselines.cff.const`: ``madgwick-marg-const``, ``madgwick-imu-const``, the filter times one constant
  rotation per segment fitted on the training split (the trivial learned baseline a hybrid network must beat).
"""

from baselines.cff import const

__all__ = ["const"]
