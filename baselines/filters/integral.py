"""Pure gyroscope integration ("Integral" in the paper; ahrs AngularRate), in numba.

``q ← q ⊗ exp(½ ω dt)``: exact for a rate that is constant over the sample interval. Only the start uses
the accelerometer and magnetometer (TRIAD, NWU), so heading and inclination drift with the gyro bias.
Quaternions ``(w, x, y, z)``, segment -> world, NWU world.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from baselines.filters._quat import exp_step, store
from baselines.filters.base import KernelFilter, as_batch
from imubench.estimators import register_estimator


@njit(cache=True)
def integral_kernel(q, gyr, dt, out):  # pragma: no cover
    """Integrate ``gyr`` (T,N,3) rad/s over ``dt`` (T,) s from ``q`` (N,4) in place; writes ``out`` (T,N,4)."""
    n_t, n_f = gyr.shape[0], gyr.shape[1]
    for t in range(n_t):
        h = dt[t]
        for n in range(n_f):
            gx, gy, gz = gyr[t, n, 0], gyr[t, n, 1], gyr[t, n, 2]
            if not (math.isfinite(gx) and math.isfinite(gy) and math.isfinite(gz)):
                gx = gy = gz = 0.0
            w, x, y, z = exp_step(q[n, 0], q[n, 1], q[n, 2], q[n, 3], gx, gy, gz, h)
            store(q, out, t, n, w, x, y, z)


def integrate(gyr: np.ndarray, dt: float | np.ndarray, q0: np.ndarray) -> np.ndarray:
    """Functional gyro integration: ``gyr`` (T,N,3) rad/s, ``dt`` s, ``q0`` (N,4) -> (T,N,4)."""
    gyr_ = np.asarray(gyr, dtype=np.float64)
    _, gyr_, _, dtv, q = as_batch(gyr_, gyr_, None, dt, q0)
    out = np.empty((*gyr_.shape[:2], 4))
    integral_kernel(q, gyr_, dtv, out)
    return out


@register_estimator(
    "integral",
    version="1.0",
    family="classical",
    reference="Gyroscope strapdown integration (ahrs AngularRate), TRIAD start",
)
class Integral(KernelFilter):
    """Gyro-only orientation: integrates the body rate from a TRIAD (or tilt) start; no parameters."""

    uses_mag = True  # only for the start orientation

    def __init__(self) -> None:
        pass

    def _run(self, acc, gyr, mag, dt, out) -> None:  # type: ignore[no-untyped-def]
        integral_kernel(self._q, gyr, dt, out)
