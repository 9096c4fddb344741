"""Scalar quaternion arithmetic for numba kernels: compiled twins of :mod:`imubench.rotations`' product and rotation.

Components are plain floats and results tuples, so kernels keep quaternions in registers. Convention: ``(w, x,
y, z)``, scalar first; ``a ⊗ b`` applies ``b`` first. The simulator, the scorer, the kinematic model, the learned
step kernels and the classical filters multiply and rotate through these functions, so a product or a rotation is
the same floating-point expression (numpy's own operation order) everywhere.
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


@njit(cache=True, inline="always")
def cross(a0: float, a1: float, a2: float, b0: float, b1: float, b2: float) -> tuple[float, float, float]:
    """``a × b`` of 3-vectors, as ``numpy.cross`` computes it (``a1 b2 − a2 b1``, ...)."""
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@njit(cache=True, inline="always")
def qrotate(w: float, x: float, y: float, z: float, v0: float, v1: float,
            v2: float) -> tuple[float, float, float]:  # fmt: skip
    """``q ⊗ v ⊗ q*`` of a unit quaternion and a 3-vector, as :func:`imubench.rotations.rotate` (Rodrigues form
    ``v + w t + u × t``, ``t = 2 u × v``, in its operation order)."""
    c0, c1, c2 = cross(x, y, z, v0, v1, v2)
    t0, t1, t2 = 2.0 * c0, 2.0 * c1, 2.0 * c2
    e0, e1, e2 = cross(x, y, z, t0, t1, t2)
    return v0 + w * t0 + e0, v1 + w * t1 + e1, v2 + w * t2 + e2


@njit(cache=True, inline="always")
def qmul_tuple(p, q):  # pragma: no cover - compiled
    """Hamilton product ``p ⊗ q`` of two 4-tuples ``(w, x, y, z)`` (:func:`qmul` on packed arguments)."""
    return qmul(p[0], p[1], p[2], p[3], q[0], q[1], q[2], q[3])


@njit(cache=True, inline="always")
def qrotate_tuple(q, v0, v1, v2):  # pragma: no cover - compiled
    """``q ⊗ v ⊗ q*`` of a 4-tuple ``(w, x, y, z)`` and a 3-vector (:func:`qrotate` on a packed quaternion)."""
    return qrotate(q[0], q[1], q[2], q[3], v0, v1, v2)


__all__ = ["cross", "qmul", "qmul_tuple", "qrotate", "qrotate_tuple"]
