"""Scalar quaternion arithmetic for numba kernels: the compiled twin of :mod:`imubench.rotations`' product.

Components are plain floats and results tuples, so kernels keep quaternions in registers. Convention: ``(w, x,
y, z)``, scalar first; ``a ⊗ b`` applies ``b`` first. The simulator, the learned step kernels and the classical
filters all multiply through this one function, so a product is the same floating-point expression everywhere.
"""

from __future__ import annotations

from numba import njit


@njit(cache=True, inline="always")
def qmul(aw: float, ax: float, ay: float, az: float, bw: float, bx: float, by: float,
         bz: float) -> tuple[float, float, float, float]:  # fmt: skip
    """Hamilton product ``a ⊗ b`` (the terms in the order of :func:`imubench.rotations.multiply`)."""
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


__all__ = ["qmul"]
