"""Mahony's explicit complementary filter (IMU and MARG) with integral gyro-bias feedback, in numba.

Maths (Mahony et al. 2008; Mahony's C code and ahrs agree): the error ``e = a × v + m × w`` between the
measured unit directions (``a``, ``m``, segment frame) and the predicted ones (``v = R(q)ᵀ [0, 0, 1]``,
``w = R(q)ᵀ [|h_xy|, 0, h_z]`` with ``h = R(q) m``); the integral term ``b += k_I e dt`` and the corrected
rate ``ω + b + k_P e`` drive a first-order integration ``q ← normalise(q + ½ q ⊗ (0, ω') dt)``.
Unlike ahrs's Mahony (ENU), the reference field has its horizontal part on x, so the output is NWU.

``ahrs_compat=True`` reproduces the Mahony of ahrs 0.3.0/0.3.1, the releases on PyPI when the paper's
pipeline (hipose, which pins no ahrs version) was written: its update adds ``k_I e`` of the current sample
instead of the accumulated integral (ahrs issue #36; fixed by PR #66 in March 2022, released in 0.4.0), so it
is a proportional filter with gain ``k_P + k_I`` and no bias state. The paper's "Mahony (w/o mag)" row is that
filter (``mahony-imu-ahrs03``); ``mahony-imu`` is Mahony's filter as published, with the integral.

The update is a pure scalar function so a batched torch twin can mirror it. Quaternions ``(w, x, y, z)``,
segment -> world, NWU world.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from baselines.filters._quat import gyro_derivative, qnormalize, rotate, rotate_inv, store, usable, vec_norm
from baselines.filters.base import KernelFilter, as_batch, check_positive
from imubench.estimators import register_estimator


@njit(cache=True, inline="always")
def mahony_error(
    w: float,
    x: float,
    y: float,
    z: float,
    ax: float,
    ay: float,
    az: float,
    mx: float,
    my: float,
    mz: float,
    use_mag: bool,
) -> tuple[float, float, float]:
    """Mahony's error vector (rad-like, segment frame) for unit ``a`` and, when ``use_mag``, unit ``m``."""
    vx, vy, vz = rotate_inv(w, x, y, z, 0.0, 0.0, 1.0)
    ex = ay * vz - az * vy
    ey = az * vx - ax * vz
    ez = ax * vy - ay * vx
    if use_mag:
        hx, hy, hz = rotate(w, x, y, z, mx, my, mz)
        wx, wy, wz = rotate_inv(w, x, y, z, math.sqrt(hx * hx + hy * hy), 0.0, hz)
        ex += my * wz - mz * wy
        ey += mz * wx - mx * wz
        ez += mx * wy - my * wx
    return ex, ey, ez


@njit(cache=True)
def mahony_kernel(q, bias, acc, gyr, mag, dt, kp, ki, use_mag, out):  # pragma: no cover
    """Run ``T`` steps for ``N`` filters in place: ``q`` (N,4), ``bias`` (N,3) integral term (rad/s),
    ``acc, gyr, mag`` (T,N,3), ``dt`` (T,) s; writes ``out`` (T,N,4)."""
    n_t, n_f = acc.shape[0], acc.shape[1]
    for t in range(n_t):
        h = dt[t]
        for n in range(n_f):
            w, x, y, z = q[n, 0], q[n, 1], q[n, 2], q[n, 3]
            gx, gy, gz = gyr[t, n, 0], gyr[t, n, 1], gyr[t, n, 2]
            if not (math.isfinite(gx) and math.isfinite(gy) and math.isfinite(gz)):
                gx = gy = gz = 0.0
            ax, ay, az = acc[t, n, 0], acc[t, n, 1], acc[t, n, 2]
            an = vec_norm(ax, ay, az)
            if usable(an):
                mx, my, mz = mag[t, n, 0], mag[t, n, 1], mag[t, n, 2]
                mn = vec_norm(mx, my, mz)
                m_ok = use_mag and usable(mn)
                if not m_ok:
                    mn = 1.0
                ex, ey, ez = mahony_error(w, x, y, z, ax / an, ay / an, az / an, mx / mn, my / mn, mz / mn, m_ok)
                if ki > 0.0:
                    bias[n, 0] += ki * ex * h
                    bias[n, 1] += ki * ey * h
                    bias[n, 2] += ki * ez * h
                else:
                    bias[n, 0] = 0.0
                    bias[n, 1] = 0.0
                    bias[n, 2] = 0.0
                gx += bias[n, 0] + kp * ex
                gy += bias[n, 1] + kp * ey
                gz += bias[n, 2] + kp * ez
            dw, dx, dy, dz = gyro_derivative(w, x, y, z, gx, gy, gz)
            w, x, y, z = qnormalize(w + dw * h, x + dx * h, y + dy * h, z + dz * h)
            store(q, out, t, n, w, x, y, z)


def mahony(
    acc: np.ndarray,
    gyr: np.ndarray,
    mag: np.ndarray | None,
    dt: float | np.ndarray,
    q0: np.ndarray,
    *,
    kp: float,
    ki: float,
    use_mag: bool = True,
) -> np.ndarray:
    """Functional Mahony over a flattened batch: ``acc, gyr, mag`` (T,N,3), ``q0`` (N,4) -> (T,N,4).

    Bias integral starts at zero; gyr rad/s, dt s; quaternions ``(w, x, y, z)`` segment -> NWU world.
    """
    acc, gyr, mag, dtv, q = as_batch(acc, gyr, mag, dt, q0)
    out = np.empty((*acc.shape[:2], 4))
    mahony_kernel(q, np.zeros((acc.shape[1], 3)), acc, gyr, mag, dtv, float(kp), float(ki), bool(use_mag), out)
    return out


def effective_gains(kp: float, ki: float, ahrs_compat: bool) -> tuple[float, float]:
    """The (proportional, integral) gains the kernel runs: ahrs 0.3's non-accumulated ``k_I e`` term adds
    to the proportional gain and leaves no integral (see the module docstring)."""
    return (kp + ki, 0.0) if ahrs_compat else (kp, ki)


class _Mahony(KernelFilter):
    def __init__(self, kp: float, ki: float, broad_compat: bool, ahrs_compat: bool = False) -> None:
        self.kp = kp
        self.ki = ki
        self.broad_compat = broad_compat
        self.ahrs_compat = ahrs_compat
        check_positive("kp", kp)
        check_positive("ki", ki)
        if not isinstance(ahrs_compat, bool):
            raise ValueError(f"parameter 'ahrs_compat' must be True or False, got {ahrs_compat!r}")
        if ahrs_compat and broad_compat:
            raise ValueError("parameters 'ahrs_compat' and 'broad_compat' reproduce different implementations; "
                             "set at most one of them")  # fmt: skip

    def _alloc(self, n: int) -> None:
        self._bias = np.zeros((n, 3))

    def _run(self, acc, gyr, mag, dt, out) -> None:  # type: ignore[no-untyped-def]
        kp, ki = effective_gains(float(self.kp), float(self.ki), self.ahrs_compat)
        mahony_kernel(self._q, self._bias, acc, gyr, mag, dt, kp, ki, self._use_mag, out)


@register_estimator(
    "mahony-imu",
    version="1.0",
    family="classical",
    reference="Mahony et al. 2008, explicit complementary filter, IMU (ahrs defaults)",
)
class MahonyIMU(_Mahony):
    """Mahony IMU filter (gyro + acc) with integral bias feedback; ``kp`` 1/s, ``ki`` 1/s².

    ``ahrs_compat=True``: ahrs 0.3's Mahony, whose ``k_I`` term is not integrated (module docstring).
    """

    uses_mag = False

    def __init__(self, kp: float = 1.0, ki: float = 0.3, broad_compat: bool = False, ahrs_compat: bool = False) -> None:
        super().__init__(kp, ki, broad_compat, ahrs_compat)


@register_estimator("mahony-imu-ahrs03", version="1.0", family="classical",
                    reference="the paper's Mahony (w/o mag): ahrs 0.3.x Mahony IMU at its defaults, whose integral "
                              "term is not accumulated (ahrs issue #36)")  # fmt: skip
class MahonyIMUAhrs03(MahonyIMU):
    """The paper's "Mahony (w/o mag)": :class:`MahonyIMU` with ``ahrs_compat=True`` (gain ``kp + ki``, no bias)."""

    def __init__(self, kp: float = 1.0, ki: float = 0.3, broad_compat: bool = False, ahrs_compat: bool = True) -> None:
        super().__init__(kp, ki, broad_compat, ahrs_compat)


@register_estimator(
    "mahony-marg",
    version="1.0",
    family="classical",
    reference="Mahony et al. 2008, explicit complementary filter, MARG (ahrs defaults)",
)
class MahonyMARG(_Mahony):
    """Mahony MARG filter (gyro + acc + mag), NWU output; ``kp`` 1/s, ``ki`` 1/s².

    ``broad_compat=True`` starts from BROAD's initial state (the maths of BROAD's Mahony C code equal ours);
    ``ahrs_compat=True``: ahrs 0.3's Mahony, whose ``k_I`` term is not integrated (module docstring).
    """

    uses_mag = True

    def __init__(self, kp: float = 1.0, ki: float = 0.3, broad_compat: bool = False, ahrs_compat: bool = False) -> None:
        super().__init__(kp, ki, broad_compat, ahrs_compat)
