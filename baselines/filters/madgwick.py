"""Madgwick's gradient-descent orientation filter (IMU and MARG), one numba core for every variant.

Maths (Madgwick 2010, internal report): ``q̇ = ½ q ⊗ (0, ω) − β ∇f / |∇f|`` with ``f`` the residual between
the predicted and the measured directions of gravity (``[0, 0, 1]`` in NWU, specific force up) and of the
magnetic field (reference ``b = [|h_xy|, 0, h_z]``, ``h = R(q) m``, i.e. north is the horizontal field).
Integration is first order, ``q ← normalise(q + q̇ dt)``, as in the C and ahrs implementations.

Variants, all in the same kernel:
- ``use_mag=False``: the IMU update (gravity only).
- ``band=(lo, hi)``: a MARG update only while ``lo <= |m| <= hi`` (``m`` normalised so the undisturbed field
  has norm 1), the IMU update otherwise (magnetic disturbance rejection).
- ``compat=True``: BROAD's published C code (Madgwick's own), whose reference field misses a factor 2
  (``_2bx = |h_xy|`` instead of ``2|h_xy|``; dlaidig/broad issue #1). It only exists to reproduce BROAD's
  published numbers; the default is the correct filter.

The update is written as a pure scalar function so that a batched, differentiable torch twin can mirror it
line by line. Quaternions are ``(w, x, y, z)``, segment -> world, NWU world.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
from numba import njit

from baselines.filters._quat import gyro_derivative, qnormalize, rotate, store, usable, vec_norm
from baselines.filters.base import KernelFilter, as_batch, check_band, check_positive
from imubench.estimators import register_estimator


@njit(cache=True, inline="always")
def gravity_gradient(
    w: float, x: float, y: float, z: float, ax: float, ay: float, az: float
) -> tuple[float, float, float, float]:
    """``Jᵀ f`` for the gravity residual ``f = R(q)ᵀ [0, 0, 1] − a`` (``a`` unit, segment frame)."""
    f1 = 2.0 * (x * z - w * y) - ax
    f2 = 2.0 * (w * x + y * z) - ay
    f3 = 1.0 - 2.0 * (x * x + y * y) - az
    return (
        -2.0 * y * f1 + 2.0 * x * f2,
        2.0 * z * f1 + 2.0 * w * f2 - 4.0 * x * f3,
        -2.0 * w * f1 + 2.0 * z * f2 - 4.0 * y * f3,
        2.0 * x * f1 + 2.0 * y * f2,
    )


@njit(cache=True, inline="always")
def field_gradient(
    w: float, x: float, y: float, z: float, mx: float, my: float, mz: float, compat: bool
) -> tuple[float, float, float, float]:
    """``Jᵀ f`` for the field residual ``f = R(q)ᵀ [bx, 0, bz] − m`` (``m`` unit, segment frame).

    ``compat`` halves ``bx, bz`` as BROAD's C code does (its missing factor 2).
    """
    hx, hy, hz = rotate(w, x, y, z, mx, my, mz)
    bx = math.sqrt(hx * hx + hy * hy)
    bz = hz
    if compat:
        bx *= 0.5
        bz *= 0.5
    f4 = bx * (1.0 - 2.0 * (y * y + z * z)) + 2.0 * bz * (x * z - w * y) - mx
    f5 = 2.0 * bx * (x * y - w * z) + 2.0 * bz * (w * x + y * z) - my
    f6 = 2.0 * bx * (w * y + x * z) + bz * (1.0 - 2.0 * (x * x + y * y)) - mz
    return (
        -2.0 * bz * y * f4 + (-2.0 * bx * z + 2.0 * bz * x) * f5 + 2.0 * bx * y * f6,
        2.0 * bz * z * f4 + (2.0 * bx * y + 2.0 * bz * w) * f5 + (2.0 * bx * z - 4.0 * bz * x) * f6,
        (-4.0 * bx * y - 2.0 * bz * w) * f4 + (2.0 * bx * x + 2.0 * bz * z) * f5 + (2.0 * bx * w - 4.0 * bz * y) * f6,
        (-4.0 * bx * z + 2.0 * bz * x) * f4 + (-2.0 * bx * w + 2.0 * bz * y) * f5 + 2.0 * bx * x * f6,
    )


@njit(cache=True, inline="always")
def madgwick_update(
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
    beta: float,
    use_mag: bool,
    compat: bool,
    band_lo: float,
    band_hi: float,
) -> tuple[float, float, float, float]:
    """One Madgwick step: acc any unit, gyr rad/s, mag normalised, dt s -> the new unit quaternion.

    A non-finite or zero acc skips the correction (gyro only); a missing, zero or out-of-band mag
    falls back to the IMU update.
    """
    if not (math.isfinite(gx) and math.isfinite(gy) and math.isfinite(gz)):
        gx = gy = gz = 0.0
    dw, dx, dy, dz = gyro_derivative(w, x, y, z, gx, gy, gz)
    an = vec_norm(ax, ay, az)
    if usable(an):
        s0, s1, s2, s3 = gravity_gradient(w, x, y, z, ax / an, ay / an, az / an)
        mn = vec_norm(mx, my, mz)
        if use_mag and usable(mn) and band_lo <= mn <= band_hi:
            t0, t1, t2, t3 = field_gradient(w, x, y, z, mx / mn, my / mn, mz / mn, compat)
            s0 += t0
            s1 += t1
            s2 += t2
            s3 += t3
        sn = math.sqrt(s0 * s0 + s1 * s1 + s2 * s2 + s3 * s3)
        # A gradient at round-off level has no direction; normalising it would kick a converged
        # estimate by beta·dt in a random direction, so it is skipped.
        if sn > 1e-12:
            k = beta / sn
            dw -= k * s0
            dx -= k * s1
            dy -= k * s2
            dz -= k * s3
    return qnormalize(w + dw * dt, x + dx * dt, y + dy * dt, z + dz * dt)


@njit(cache=True)
def madgwick_kernel(q, acc, gyr, mag, dt, beta, use_mag, compat, band_lo, band_hi, out):  # pragma: no cover
    """Run ``T`` steps for ``N`` independent filters in place.

    ``q`` (N,4) state (updated), ``acc, gyr, mag`` (T,N,3), ``dt`` (T,) s, ``out`` (T,N,4) written.
    """
    n_t, n_f = acc.shape[0], acc.shape[1]
    for t in range(n_t):
        h = dt[t]
        for n in range(n_f):
            w, x, y, z = madgwick_update(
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
                beta,
                use_mag,
                compat,
                band_lo,
                band_hi,
            )
            store(q, out, t, n, w, x, y, z)


def madgwick(
    acc: np.ndarray,
    gyr: np.ndarray,
    mag: np.ndarray | None,
    dt: float | np.ndarray,
    q0: np.ndarray,
    *,
    beta: float,
    use_mag: bool = True,
    compat: bool = False,
    band: tuple[float, float] | None = None,
) -> np.ndarray:
    """Functional Madgwick over a flattened batch: ``acc, gyr, mag`` (T,N,3), ``q0`` (N,4) -> (T,N,4).

    ``acc`` any unit (normalised inside), ``gyr`` rad/s, ``mag`` normalised (``|B| ≈ 1``; needed for
    ``band``), ``dt`` seconds (float or (T,)). Quaternions ``(w, x, y, z)``, segment -> world, NWU.
    """
    acc, gyr, mag, dtv, q = as_batch(acc, gyr, mag, dt, q0)
    lo, hi = (0.0, math.inf) if band is None else (float(band[0]), float(band[1]))
    out = np.empty((*acc.shape[:2], 4))
    madgwick_kernel(q, acc, gyr, mag, dtv, float(beta), bool(use_mag), bool(compat), lo, hi, out)
    return out


class MadgwickBase(KernelFilter):
    """Shared estimator wrapper; subclasses fix whether the magnetometer is used and the defaults."""

    _band_default: ClassVar[tuple[float, float] | None] = None

    def __init__(self, beta: float, band: tuple[float, float] | None, broad_compat: bool) -> None:
        self.beta = beta
        self.band = band
        self.broad_compat = broad_compat
        check_positive("beta", beta)
        if band is not None:
            check_band(band)

    def _run(self, acc, gyr, mag, dt, out) -> None:  # type: ignore[no-untyped-def]
        lo, hi = (0.0, math.inf) if self.band is None else check_band(self.band)
        madgwick_kernel(self._q, acc, gyr, mag, dt, float(self.beta), self._use_mag,
                        bool(self.broad_compat), lo, hi, out)  # fmt: skip


@register_estimator(
    "madgwick-imu",
    version="1.0",
    family="classical",
    reference="Madgwick 2010, gradient descent, IMU update (ahrs default beta 0.033)",
)
class MadgwickIMU(MadgwickBase):
    """Madgwick IMU filter (gyro + acc); heading is only integrated. ``beta`` in rad/s."""

    uses_mag = False

    def __init__(self, beta: float = 0.033, broad_compat: bool = False) -> None:
        super().__init__(beta, None, broad_compat)


@register_estimator(
    "madgwick-marg",
    version="1.0",
    family="classical",
    reference="Madgwick 2010, gradient descent, MARG update (ahrs default beta 0.041)",
)
class MadgwickMARG(MadgwickBase):
    """Madgwick MARG filter (gyro + acc + mag); ``beta`` rad/s.

    ``broad_compat=True`` reproduces BROAD's published C code: the reference field without its factor 2
    and BROAD's initial state (see ``broad_initial_orientation``). Use it only to reproduce BROAD's numbers.
    """

    uses_mag = True

    def __init__(self, beta: float = 0.041, broad_compat: bool = False) -> None:
        super().__init__(beta, None, broad_compat)


@register_estimator(
    "madgwick-marg-reject",
    version="1.0",
    family="classical",
    reference="Madgwick 2010 MARG with magnetic rejection on the field norm (paper)",
)
class MadgwickMARGReject(MadgwickBase):
    """Madgwick MARG that falls back to the IMU update while ``|m|`` (normalised) is outside ``band``."""

    uses_mag = True

    def __init__(self, beta: float = 0.041, band: tuple[float, float] = (0.90, 1.10),
                 broad_compat: bool = False) -> None:  # fmt: skip
        super().__init__(beta, band, broad_compat)
