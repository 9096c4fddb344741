"""Scalar quaternion helpers shared by the numba filter kernels.

Every function works on plain scalars (``w, x, y, z`` quaternion components, ``x, y, z`` vector
components) and returns tuples, so the same arithmetic can later be mirrored element-wise on torch
tensors for a batched, differentiable twin. Convention: scalar-first, unit norm, segment -> world
(``v_world = q ⊗ v ⊗ q*``), NWU world frame.
"""

from __future__ import annotations

import math

from numba import njit

from imubench.rotations_numba import qmul  # the one scalar product, re-exported for the filters


@njit(cache=True, inline="always")
def qnormalize(w: float, x: float, y: float, z: float) -> tuple[float, float, float, float]:
    """Unit quaternion ``q / |q|`` (identity for a zero quaternion, never met in a healthy filter)."""
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if n == 0.0:
        return 1.0, 0.0, 0.0, 0.0
    r = 1.0 / n
    return w * r, x * r, y * r, z * r


@njit(cache=True, inline="always")
def rotate(w: float, x: float, y: float, z: float, vx: float, vy: float, vz: float) -> tuple[float, float, float]:
    """``R(q) v``: a segment-frame vector expressed in the world frame (``q`` unit)."""
    return (
        (1.0 - 2.0 * (y * y + z * z)) * vx + 2.0 * (x * y - w * z) * vy + 2.0 * (x * z + w * y) * vz,
        2.0 * (x * y + w * z) * vx + (1.0 - 2.0 * (x * x + z * z)) * vy + 2.0 * (y * z - w * x) * vz,
        2.0 * (x * z - w * y) * vx + 2.0 * (y * z + w * x) * vy + (1.0 - 2.0 * (x * x + y * y)) * vz,
    )


@njit(cache=True, inline="always")
def rotate_inv(w: float, x: float, y: float, z: float, vx: float, vy: float, vz: float) -> tuple[float, float, float]:
    """``R(q)ᵀ v``: a world-frame vector expressed in the segment frame (``q`` unit)."""
    return rotate(w, -x, -y, -z, vx, vy, vz)


@njit(cache=True, inline="always")
def gyro_derivative(
    w: float, x: float, y: float, z: float, gx: float, gy: float, gz: float
) -> tuple[float, float, float, float]:
    """Quaternion rate ``½ q ⊗ (0, ω)`` for a body-frame angular rate ``ω`` (rad/s)."""
    return (
        0.5 * (-x * gx - y * gy - z * gz),
        0.5 * (w * gx + y * gz - z * gy),
        0.5 * (w * gy - x * gz + z * gx),
        0.5 * (w * gz + x * gy - y * gx),
    )


@njit(cache=True, inline="always")
def exp_step(
    w: float, x: float, y: float, z: float, gx: float, gy: float, gz: float, dt: float
) -> tuple[float, float, float, float]:
    """Exact integration of a constant body rate over ``dt``: ``q ⊗ exp(ω dt / 2)``."""
    angle = math.sqrt(gx * gx + gy * gy + gz * gz) * dt
    half = 0.5 * angle
    # sin(θ/2)/|ω| with its series near zero so tiny rates stay exact.
    k = 0.5 * dt if angle < 1e-8 else math.sin(half) * dt / angle
    rw, rx, ry, rz = qmul(w, x, y, z, math.cos(half), k * gx, k * gy, k * gz)
    return qnormalize(rw, rx, ry, rz)


@njit(cache=True, inline="always")
def vec_norm(x: float, y: float, z: float) -> float:
    """Euclidean norm of a 3-vector (NaN propagates)."""
    return math.sqrt(x * x + y * y + z * z)


@njit(cache=True, inline="always")
def usable(n: float) -> bool:
    """True when a measured vector's norm is finite and non-zero, i.e. it can be normalised."""
    return n > 0.0 and n < math.inf


@njit(cache=True, inline="always")
def store(q, out, t, n, w, x, y, z):  # type: ignore[no-untyped-def]  # pragma: no cover
    """Write the new state ``(w, x, y, z)`` of filter ``n`` into ``q[n]`` and the output ``out[t, n]``."""
    q[n, 0] = w
    q[n, 1] = x
    q[n, 2] = y
    q[n, 3] = z
    out[t, n, 0] = w
    out[t, n, 1] = x
    out[t, n, 2] = y
    out[t, n, 3] = z
