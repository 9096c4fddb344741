"""Quaternion extended Kalman filter (IMU and MARG), as in ahrs's EKF but in NWU, in numba.

State: the quaternion ``q`` (4) and its covariance ``P`` (4×4, starts at I as in ahrs). Prediction with the
gyro, ``q ← (I + ½ dt Ω(ω)) q``, ``P ← F P Fᵀ + σ_g² W Wᵀ`` with ``W = ½ dt Ξ(q)``. Correction with the unit
specific force against ``[0, 0, 1]`` (NWU, up) and, for MARG, the unit field against a fixed reference
``r = [cos δ, 0, −sin δ]`` whose dip ``δ`` is taken from the first sample (ahrs uses a WMM dip instead;
taking it from the data keeps the filter site independent). Noise variances ``gyr_var, acc_var, mag_var``
default to ahrs's 0.3², 0.5², 0.8². The innovation covariance is solved with a small Cholesky.

Small pure functions so a batched torch twin can mirror it. Quaternions ``(w, x, y, z)``, segment -> world, NWU.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from baselines.filters._quat import qnormalize, rotate, usable, vec_norm
from baselines.filters.base import KernelFilter, as_batch, check_positive, initial_orientation
from imubench.estimators import register_estimator


@njit(cache=True, inline="always")
def _predict(q, p, gx, gy, gz, dt, gyr_var, f, wm, tmp):  # pragma: no cover
    """Propagate ``q`` (4,) and ``p`` (4,4) in place with the body rate (rad/s) over ``dt`` s."""
    h = 0.5 * dt
    # F = I + ½ dt Ω(ω), the right-multiplication matrix of (0, ω).
    f[0, 0], f[0, 1], f[0, 2], f[0, 3] = 1.0, -h * gx, -h * gy, -h * gz
    f[1, 0], f[1, 1], f[1, 2], f[1, 3] = h * gx, 1.0, h * gz, -h * gy
    f[2, 0], f[2, 1], f[2, 2], f[2, 3] = h * gy, -h * gz, 1.0, h * gx
    f[3, 0], f[3, 1], f[3, 2], f[3, 3] = h * gz, h * gy, -h * gx, 1.0
    w, x, y, z = q[0], q[1], q[2], q[3]
    # W = ½ dt ∂(q ⊗ (0, ω))/∂ω maps gyro noise into quaternion noise.
    wm[0, 0], wm[0, 1], wm[0, 2] = -h * x, -h * y, -h * z
    wm[1, 0], wm[1, 1], wm[1, 2] = h * w, -h * z, h * y
    wm[2, 0], wm[2, 1], wm[2, 2] = h * z, h * w, -h * x
    wm[3, 0], wm[3, 1], wm[3, 2] = -h * y, h * x, h * w
    q[0] = w - h * (gx * x + gy * y + gz * z)
    q[1] = x + h * (gx * w + gz * y - gy * z)
    q[2] = y + h * (gy * w - gz * x + gx * z)
    q[3] = z + h * (gz * w + gy * x - gx * y)
    # P ← F P Fᵀ + σ² W Wᵀ
    for i in range(4):
        for j in range(4):
            s = 0.0
            for k in range(4):
                s += f[i, k] * p[k, j]
            tmp[i, j] = s
    for i in range(4):
        for j in range(4):
            s = 0.0
            for k in range(4):
                s += tmp[i, k] * f[j, k]
            ww = 0.0
            for k in range(3):
                ww += wm[i, k] * wm[j, k]
            p[i, j] = s + gyr_var * ww


@njit(cache=True, inline="always")
def _direction_rows(q, vx, vz, row, hm, zv, mx, my, mz):  # pragma: no cover
    """Predicted ``R(q)ᵀ [vx, 0, vz]`` and its Jacobian into rows ``row..row+2`` of ``hm``; residual in ``zv``."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    px = vx * (1.0 - 2.0 * (y * y + z * z)) + 2.0 * vz * (x * z - w * y)
    py = 2.0 * vx * (x * y - w * z) + 2.0 * vz * (w * x + y * z)
    pz = 2.0 * vx * (w * y + x * z) + vz * (1.0 - 2.0 * (x * x + y * y))
    hm[row, 0], hm[row, 1] = -2.0 * vz * y, 2.0 * vz * z
    hm[row, 2], hm[row, 3] = -4.0 * vx * y - 2.0 * vz * w, -4.0 * vx * z + 2.0 * vz * x
    hm[row + 1, 0], hm[row + 1, 1] = -2.0 * vx * z + 2.0 * vz * x, 2.0 * vx * y + 2.0 * vz * w
    hm[row + 1, 2], hm[row + 1, 3] = 2.0 * vx * x + 2.0 * vz * z, -2.0 * vx * w + 2.0 * vz * y
    hm[row + 2, 0], hm[row + 2, 1] = 2.0 * vx * y, 2.0 * vx * z - 4.0 * vz * x
    hm[row + 2, 2], hm[row + 2, 3] = 2.0 * vx * w - 4.0 * vz * y, 2.0 * vx * x
    zv[row] = mx - px
    zv[row + 1] = my - py
    zv[row + 2] = mz - pz


@njit(cache=True, inline="always")
def _correct(q, p, m, hm, zv, r_diag, s, ph, x):  # pragma: no cover
    """Kalman update of ``q``, ``p`` with ``m`` measurement rows (``hm`` Jacobian, ``zv`` residual)."""
    # PH = P Hᵀ (4×m); S = H P Hᵀ + R (m×m).
    for i in range(4):
        for a in range(m):
            acc_ = 0.0
            for k in range(4):
                acc_ += p[i, k] * hm[a, k]
            ph[i, a] = acc_
    for a in range(m):
        for b in range(m):
            acc_ = 0.0
            for k in range(4):
                acc_ += hm[a, k] * ph[k, b]
            s[a, b] = acc_ + (r_diag[a] if a == b else 0.0)
    # Cholesky S = L Lᵀ in place (lower triangle).
    for j in range(m):
        d = s[j, j]
        for k in range(j):
            d -= s[j, k] * s[j, k]
        d = math.sqrt(d)
        s[j, j] = d
        for i in range(j + 1, m):
            v = s[i, j]
            for k in range(j):
                v -= s[i, k] * s[j, k]
            s[i, j] = v / d
    # X = S⁻¹ PHᵀ (m×4), so the gain is K = Xᵀ.
    for c in range(4):
        for i in range(m):
            v = ph[c, i]
            for k in range(i):
                v -= s[i, k] * x[k, c]
            x[i, c] = v / s[i, i]
        for i in range(m - 1, -1, -1):
            v = x[i, c]
            for k in range(i + 1, m):
                v -= s[k, i] * x[k, c]
            x[i, c] = v / s[i, i]
    for i in range(4):
        dq = 0.0
        for a in range(m):
            dq += x[a, i] * zv[a]
        q[i] += dq
    # P ← P − K (P Hᵀ)ᵀ = P − Xᵀ PHᵀᵀ
    for i in range(4):
        for j in range(4):
            v = 0.0
            for a in range(m):
                v += x[a, i] * ph[j, a]
            s_ij = p[i, j] - v
            p[i, j] = s_ij
    # Keep P symmetric against round-off.
    for i in range(4):
        for j in range(i + 1, 4):
            v = 0.5 * (p[i, j] + p[j, i])
            p[i, j] = v
            p[j, i] = v


@njit(cache=True)
def ekf_kernel(q, cov, mref, acc, gyr, mag, dt, gyr_var, acc_var, mag_var, use_mag, out):  # pragma: no cover
    """Run ``T`` steps for ``N`` filters in place: ``q`` (N,4), ``cov`` (N,4,4), ``mref`` (N,3) unit
    reference field, ``acc, gyr, mag`` (T,N,3), ``dt`` (T,) s; writes ``out`` (T,N,4)."""
    n_t, n_f = acc.shape[0], acc.shape[1]
    f = np.empty((4, 4))
    wm = np.empty((4, 3))
    tmp = np.empty((4, 4))
    hm = np.empty((6, 4))
    zv = np.empty(6)
    r_diag = np.empty(6)
    s = np.empty((6, 6))
    ph = np.empty((4, 6))
    xs = np.empty((6, 4))
    for t in range(n_t):
        h = dt[t]
        for n in range(n_f):
            qn = q[n]
            pn = cov[n]
            gx, gy, gz = gyr[t, n, 0], gyr[t, n, 1], gyr[t, n, 2]
            if not (math.isfinite(gx) and math.isfinite(gy) and math.isfinite(gz)):
                gx = gy = gz = 0.0
            _predict(qn, pn, gx, gy, gz, h, gyr_var, f, wm, tmp)
            w, x, y, z = qnormalize(qn[0], qn[1], qn[2], qn[3])
            qn[0], qn[1], qn[2], qn[3] = w, x, y, z
            ax, ay, az = acc[t, n, 0], acc[t, n, 1], acc[t, n, 2]
            an = vec_norm(ax, ay, az)
            if usable(an):
                _direction_rows(qn, 0.0, 1.0, 0, hm, zv, ax / an, ay / an, az / an)
                r_diag[0] = r_diag[1] = r_diag[2] = acc_var
                m = 3
                mx, my, mz = mag[t, n, 0], mag[t, n, 1], mag[t, n, 2]
                mn = vec_norm(mx, my, mz)
                if use_mag and usable(mn):
                    _direction_rows(qn, mref[n, 0], mref[n, 2], 3, hm, zv, mx / mn, my / mn, mz / mn)
                    r_diag[3] = r_diag[4] = r_diag[5] = mag_var
                    m = 6
                _correct(qn, pn, m, hm, zv, r_diag, s, ph, xs)
                w, x, y, z = qnormalize(qn[0], qn[1], qn[2], qn[3])
                qn[0], qn[1], qn[2], qn[3] = w, x, y, z
            out[t, n, 0] = qn[0]
            out[t, n, 1] = qn[1]
            out[t, n, 2] = qn[2]
            out[t, n, 3] = qn[3]


def reference_field(q0: np.ndarray, mag0: np.ndarray) -> np.ndarray:
    """Unit reference field ``[cos δ, 0, −sin δ]``-style ``(N, 3)`` (NWU) seen from the start orientation.

    Segments without a usable first mag sample get the horizontal north ``[1, 0, 0]``.
    """
    out = np.tile([1.0, 0.0, 0.0], (q0.shape[0], 1))
    for n in range(q0.shape[0]):
        m = mag0[n]
        mn = float(np.linalg.norm(m))
        if not (np.isfinite(mn) and mn > 0):
            continue
        hx, hy, hz = rotate(*q0[n], *(m / mn))
        out[n] = [math.hypot(hx, hy), 0.0, hz]
    return out


def ekf(
    acc: np.ndarray,
    gyr: np.ndarray,
    mag: np.ndarray | None,
    dt: float | np.ndarray,
    q0: np.ndarray,
    *,
    gyr_var: float = 0.3**2,
    acc_var: float = 0.5**2,
    mag_var: float = 0.8**2,
    use_mag: bool = True,
    p0: float = 1.0,
) -> np.ndarray:
    """Functional EKF over a flattened batch: ``acc, gyr, mag`` (T,N,3), ``q0`` (N,4) -> (T,N,4).

    ``P`` starts at ``p0·I``; the reference field comes from ``q0`` and the first mag sample. Units as the filters.
    """
    acc, gyr, mag, dtv, q = as_batch(acc, gyr, mag, dt, q0)
    n = acc.shape[1]
    cov = np.tile(np.eye(4) * float(p0), (n, 1, 1))
    mref = reference_field(q, mag[0]) if acc.shape[0] else np.zeros((n, 3))
    out = np.empty((*acc.shape[:2], 4))
    ekf_kernel(q, cov, mref, acc, gyr, mag, dtv, float(gyr_var), float(acc_var), float(mag_var), bool(use_mag), out)
    return out


class _EKF(KernelFilter):
    def __init__(self, gyr_var: float, acc_var: float, mag_var: float, p0: float) -> None:
        self.gyr_var = gyr_var
        self.acc_var = acc_var
        self.mag_var = mag_var
        self.p0 = p0
        check_positive("gyr_var", gyr_var)
        check_positive("acc_var", acc_var, allow_zero=False)
        check_positive("mag_var", mag_var, allow_zero=False)
        check_positive("p0", p0, allow_zero=False)

    def _alloc(self, n: int) -> None:
        self._cov = np.tile(np.eye(4) * float(self.p0), (n, 1, 1))
        self._mref = np.tile([1.0, 0.0, 0.0], (n, 1))

    def _start(self, acc0: np.ndarray, mag0: np.ndarray) -> None:
        self._q[:] = initial_orientation(acc0, mag0, self._init_mag)
        self._mref[:] = reference_field(self._q, mag0)

    def _run(self, acc, gyr, mag, dt, out) -> None:  # type: ignore[no-untyped-def]
        ekf_kernel(self._q, self._cov, self._mref, acc, gyr, mag, dt, float(self.gyr_var),
                   float(self.acc_var), float(self.mag_var), self._use_mag, out)  # fmt: skip


@register_estimator(
    "ekf-imu", version="1.1", family="classical", reference="Quaternion EKF (ahrs EKF, noises 0.3², 0.5²), IMU, NWU"
)
class EKFIMU(_EKF):
    """Quaternion EKF with gyro prediction and gravity correction; variances (rad/s)² and unitless.

    ``p0`` (initial covariance ``p0·I``) defaults to 1e-3 here, not ahrs's 1: without a magnetometer the
    heading is unobservable, so its prior variance never shrinks, and with ``P₀ = I`` (1 rad² per quaternion
    component) the linearised gravity update then diverges within seconds of motion (measured: 48° mean QAD
    on synth-mtwawinda, against 9° with 1e-3). The TRIAD start is accurate, so a small prior is the honest one.
    """

    uses_mag = False

    def __init__(self, gyr_var: float = 0.3**2, acc_var: float = 0.5**2, mag_var: float = 0.8**2,
                 p0: float = 1e-3) -> None:  # fmt: skip
        super().__init__(gyr_var, acc_var, mag_var, p0)


@register_estimator(
    "ekf-marg",
    version="1.0",
    family="classical",
    reference="Quaternion EKF (ahrs EKF, noises 0.3², 0.5², 0.8²), MARG, NWU",
)
class EKFMARG(_EKF):
    """Quaternion EKF with gravity and magnetic-field correction (dip from the first sample).

    ``p0`` (initial covariance ``p0·I``) keeps ahrs's default 1, the paper's setting.
    """

    uses_mag = True

    def __init__(self, gyr_var: float = 0.3**2, acc_var: float = 0.5**2, mag_var: float = 0.8**2,
                 p0: float = 1.0) -> None:  # fmt: skip
        super().__init__(gyr_var, acc_var, mag_var, p0)
