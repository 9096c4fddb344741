"""A correct quaternion complementary filter (tilt and heading corrected separately), in numba.

Each step integrates the gyro exactly (``q ⊗ exp(½ ω dt)``), then rotates the estimate a fraction
``α = 1 − exp(−dt/tau)`` of the way towards (1) the tilt that puts the measured specific force on world up
and (2), with a magnetometer, the heading that puts the horizontal field on north. The two corrections are
rotations about world axes (horizontal for tilt, ``z`` for heading), so the field never disturbs the
inclination. Unlike ahrs's Complementary (Euler angles blended linearly, valid only near level), this
works at any attitude, and ``tau`` (seconds) makes it rate independent.
Quaternions ``(w, x, y, z)``, segment -> world, NWU world.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from baselines.filters._quat import exp_step, qmul, qnormalize, rotate, store, usable, vec_norm
from baselines.filters.base import KernelFilter, as_batch, check_positive
from imubench.estimators import register_estimator


@njit(cache=True, inline="always")
def complementary_update(
    w: float,
    x: float,
    y: float,
    z: float,
    ax: float,
    ay: float,
    az: float,
    gx: float,
    gy: float,
    gz: float,
    mx: float,
    my: float,
    mz: float,
    dt: float,
    tau: float,
    use_mag: bool,
) -> tuple[float, float, float, float]:
    """One step: acc any unit, gyr rad/s, mag any unit, dt and tau in s -> the new unit quaternion."""
    if not (math.isfinite(gx) and math.isfinite(gy) and math.isfinite(gz)):
        gx = gy = gz = 0.0
    w, x, y, z = exp_step(w, x, y, z, gx, gy, gz, dt)
    alpha = 1.0 - math.exp(-dt / tau)
    an = vec_norm(ax, ay, az)
    if usable(an):
        # Tilt: rotate about the horizontal axis a_w × z by a fraction of the angle between them.
        uw_x, uw_y, uw_z = rotate(w, x, y, z, ax / an, ay / an, az / an)
        sx, sy = uw_y, -uw_x
        s = math.sqrt(sx * sx + sy * sy)
        if s > 1e-12:
            half = 0.5 * alpha * math.atan2(s, uw_z)
            k = math.sin(half) / s
            rw, rx, ry, rz = qmul(math.cos(half), k * sx, k * sy, 0.0, w, x, y, z)
            w, x, y, z = qnormalize(rw, rx, ry, rz)
    mn = vec_norm(mx, my, mz)
    if use_mag and usable(mn):
        # Heading: rotate about world z so the horizontal field moves towards north (+x).
        hx, hy, _ = rotate(w, x, y, z, mx / mn, my / mn, mz / mn)
        if hx * hx + hy * hy > 1e-12:
            half = -0.5 * alpha * math.atan2(hy, hx)
            rw, rx, ry, rz = qmul(math.cos(half), 0.0, 0.0, math.sin(half), w, x, y, z)
            w, x, y, z = qnormalize(rw, rx, ry, rz)
    return w, x, y, z


@njit(cache=True)
def complementary_kernel(q, acc, gyr, mag, dt, tau, use_mag, out):  # pragma: no cover
    """Run ``T`` steps for ``N`` filters in place (``q`` (N,4), inputs (T,N,3), ``dt`` (T,) s)."""
    n_t, n_f = acc.shape[0], acc.shape[1]
    for t in range(n_t):
        h = dt[t]
        for n in range(n_f):
            w, x, y, z = complementary_update(
                q[n, 0],
                q[n, 1],
                q[n, 2],
                q[n, 3],
                acc[t, n, 0],
                acc[t, n, 1],
                acc[t, n, 2],
                gyr[t, n, 0],
                gyr[t, n, 1],
                gyr[t, n, 2],
                mag[t, n, 0],
                mag[t, n, 1],
                mag[t, n, 2],
                h,
                tau,
                use_mag,
            )
            store(q, out, t, n, w, x, y, z)


def complementary(
    acc: np.ndarray,
    gyr: np.ndarray,
    mag: np.ndarray | None,
    dt: float | np.ndarray,
    q0: np.ndarray,
    *,
    tau: float = 1.0,
    use_mag: bool = True,
) -> np.ndarray:
    """Functional complementary filter: ``acc, gyr, mag`` (T,N,3), ``q0`` (N,4), ``tau`` s -> (T,N,4)."""
    acc, gyr, mag, dtv, q = as_batch(acc, gyr, mag, dt, q0)
    out = np.empty((*acc.shape[:2], 4))
    complementary_kernel(q, acc, gyr, mag, dtv, float(tau), bool(use_mag), out)
    return out


@register_estimator(
    "complementary",
    version="1.0",
    family="classical",
    reference="Quaternion complementary filter, decoupled tilt/heading correction",
)
class Complementary(KernelFilter):
    """Complementary filter with time constant ``tau`` (s, > 0); uses the magnetometer when allowed."""

    uses_mag = True

    def __init__(self, tau: float = 1.0) -> None:
        self.tau = tau
        check_positive("tau", tau, allow_zero=False)

    def _run(self, acc, gyr, mag, dt, out) -> None:  # type: ignore[no-untyped-def]
        complementary_kernel(self._q, acc, gyr, mag, dt, float(self.tau), self._use_mag, out)
