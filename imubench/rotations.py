"""Quaternion algebra on arrays of any leading shape (float64 reference implementation).

Convention everywhere in imubench: quaternions are scalar first ``(w, x, y, z)``, unit norm,
and rotate the segment (or sensor) frame into the world frame, ``v_world = q ⊗ v ⊗ q*``.
The world frame is NWU (x north, y west, z up). Every function accepts arrays whose last axis is
4 (quaternions) or 3 (vectors) and broadcasts over the leading axes. Angles are in radians.

Torch twins of the functions that training needs live in :mod:`imubench.rotations_torch`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

#: Gravity direction in the NWU world frame (z up). A resting accelerometer reads +1 g along it.
WORLD_UP = np.array([0.0, 0.0, 1.0])
#: North axis of the NWU world frame.
WORLD_NORTH = np.array([1.0, 0.0, 0.0])

_EPS = 1e-12


def _as_quat(q: ArrayLike) -> Array:
    arr = np.asarray(q, dtype=np.float64)
    if arr.shape[-1:] != (4,):
        raise ValueError(f"expected quaternions with last axis 4 (w, x, y, z), got shape {arr.shape}")
    return arr


def _as_vec(v: ArrayLike) -> Array:
    arr = np.asarray(v, dtype=np.float64)
    if arr.shape[-1:] != (3,):
        raise ValueError(f"expected 3-vectors with last axis 3, got shape {arr.shape}")
    return arr


def identity(shape: tuple[int, ...] = ()) -> Array:
    """Identity quaternions ``(*shape, 4)``."""
    q = np.zeros((*shape, 4))
    q[..., 0] = 1.0
    return q


def multiply(p: ArrayLike, q: ArrayLike) -> Array:
    """Hamilton product ``p ⊗ q`` (apply ``q`` first, then ``p``); shapes ``(..., 4)`` broadcast."""
    p, q = _as_quat(p), _as_quat(q)
    pw, px, py, pz = np.moveaxis(p, -1, 0)
    qw, qx, qy, qz = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ],
        axis=-1,
    )


def conjugate(q: ArrayLike) -> Array:
    """Conjugate ``q*`` = ``(w, -x, -y, -z)``; the inverse rotation for unit quaternions."""
    q = _as_quat(q)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def inverse(q: ArrayLike) -> Array:
    """Multiplicative inverse ``q* / |q|²``; raises ``ValueError`` on zero-norm input."""
    q = _as_quat(q)
    n2 = np.sum(q * q, axis=-1, keepdims=True)
    if np.any(n2 < _EPS**2):
        raise ValueError("cannot invert a zero-norm quaternion")
    return conjugate(q) / n2


def norm(q: ArrayLike) -> Array:
    """Euclidean norm over the last axis, shape ``(...)``."""
    return np.linalg.norm(_as_quat(q), axis=-1)


def normalize(q: ArrayLike) -> Array:
    """Unit quaternions ``q / |q|``; raises ``ValueError`` naming the first zero-norm (or non-finite) entry."""
    q = _as_quat(q)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    bad = ~(n[..., 0] > _EPS) | ~np.isfinite(n[..., 0])
    if np.any(bad):
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(f"cannot normalise quaternion at index {idx}: norm is {float(n[idx][0])!r}")
    return q / n


def canonical(q: ArrayLike) -> Array:
    """Sign-canonical form: the one of ``±q`` whose first component with ``|c| > 1e-12`` is positive.

    For ordinary quaternions that means ``w > 0``; when ``|w| <= 1e-12`` the next component decides.
    """
    q = _as_quat(q)
    # The first non-zero component decides the sign, so w == 0 cases stay deterministic.
    nz = np.abs(q) > _EPS
    first = np.argmax(nz, axis=-1)
    lead = np.take_along_axis(q, first[..., None], axis=-1)
    return np.where(lead < 0, -q, q)


def rotate(q: ArrayLike, v: ArrayLike) -> Array:
    """Rotate vectors from the segment frame into the world frame: ``q ⊗ v ⊗ q*``.

    ``q`` is ``(..., 4)`` unit, ``v`` is ``(..., 3)``; leading axes broadcast.
    """
    q, v = _as_quat(q), _as_vec(v)
    w = q[..., :1]
    u = q[..., 1:]
    # Rodrigues form of the sandwich product: v + 2w(u×v) + 2u×(u×v).
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def rotate_inverse(q: ArrayLike, v: ArrayLike) -> Array:
    """Rotate world-frame vectors into the segment frame: ``q* ⊗ v ⊗ q``."""
    return rotate(conjugate(q), v)


def to_matrix(q: ArrayLike) -> Array:
    """Rotation matrices ``(..., 3, 3)`` with ``v_world = R @ v_segment``; ``q`` is normalised first."""
    w, x, y, z = np.moveaxis(normalize(q), -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def from_matrix(m: ArrayLike) -> Array:
    """Unit quaternions (``w >= 0``) from rotation matrices ``(..., 3, 3)``.

    Uses Shepperd's method: of the four algebraically equal formulas, take the one whose
    pivot component is largest, so no division by a small number happens.
    """
    m = np.asarray(m, dtype=np.float64)
    if m.shape[-2:] != (3, 3):
        raise ValueError(f"expected rotation matrices with trailing shape (3, 3), got {m.shape}")
    m00, m01, m02 = m[..., 0, 0], m[..., 0, 1], m[..., 0, 2]
    m10, m11, m12 = m[..., 1, 0], m[..., 1, 1], m[..., 1, 2]
    m20, m21, m22 = m[..., 2, 0], m[..., 2, 1], m[..., 2, 2]
    # Candidate k has pivot 4·q_k² = 1 + 2·cands[k] - trace.
    cands = np.stack([m00 + m11 + m22, m00, m11, m22], axis=-1)
    trace = cands[..., 0]
    choice = np.argmax(cands, axis=-1)
    candidates = np.stack(
        [
            np.stack([1 + trace, m21 - m12, m02 - m20, m10 - m01], -1),
            np.stack([m21 - m12, 1 + m00 - m11 - m22, m01 + m10, m02 + m20], -1),
            np.stack([m02 - m20, m01 + m10, 1 - m00 + m11 - m22, m12 + m21], -1),
            np.stack([m10 - m01, m02 + m20, m12 + m21, 1 - m00 - m11 + m22], -1),
        ],
        axis=-2,
    )
    q = np.take_along_axis(candidates, choice[..., None, None], axis=-2)[..., 0, :]
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0, -q, q)


def from_rotvec(r: ArrayLike) -> Array:
    """Exponential map: rotation vectors ``(..., 3)`` (axis × angle, rad) to unit quaternions ``(..., 4)``."""
    r = _as_vec(r)
    angle = np.linalg.norm(r, axis=-1, keepdims=True)
    half = 0.5 * angle
    # sin(θ/2)/θ, with its Taylor series near zero so tiny rotations stay exact.
    small = angle < 1e-6
    safe = np.where(small, 1.0, angle)
    k = np.where(small, 0.5 - angle**2 / 48.0, np.sin(half) / safe)
    return np.concatenate([np.cos(half), k * r], axis=-1)


def to_rotvec(q: ArrayLike) -> Array:
    """Logarithm map: unit quaternions to rotation vectors ``(..., 3)`` with angle in ``[0, π]``."""
    q = canonical(normalize(q))
    w = np.clip(q[..., :1], -1.0, 1.0)
    u = q[..., 1:]
    s = np.linalg.norm(u, axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, w)
    small = s < 1e-9
    k = np.where(small, 2.0 / np.where(small, w, 1.0), angle / np.where(small, 1.0, s))
    return k * u


def from_axis_angle(axis: ArrayLike, angle: ArrayLike) -> Array:
    """Quaternions rotating by ``angle`` (rad) about ``axis`` (``(..., 3)``, normalised here)."""
    axis = _as_vec(axis)
    n = np.linalg.norm(axis, axis=-1, keepdims=True)
    if np.any(n < _EPS):
        raise ValueError("rotation axis has zero length")
    angle = np.asarray(angle, dtype=np.float64)[..., None]
    return from_rotvec(axis / n * angle)


def slerp(q0: ArrayLike, q1: ArrayLike, t: ArrayLike) -> Array:
    """Spherical linear interpolation along the shorter arc; ``t`` in ``[0, 1]`` broadcasts over leading axes."""
    q0, q1 = normalize(q0), normalize(q1)
    t = np.asarray(t, dtype=np.float64)[..., None]
    d = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(d < 0, -q1, q1)
    d = np.abs(d)
    theta = np.arccos(np.clip(d, -1.0, 1.0))
    sin_t = np.sin(theta)
    close = sin_t < 1e-9
    safe = np.where(close, 1.0, sin_t)
    a = np.where(close, 1.0 - t, np.sin((1.0 - t) * theta) / safe)
    b = np.where(close, t, np.sin(t * theta) / safe)
    return normalize(a * q0 + b * q1)


def from_two_vectors(u: ArrayLike, v: ArrayLike) -> Array:
    """Shortest-arc quaternion rotating direction ``u`` onto direction ``v`` (``(..., 3)``; norms ignored).

    Antiparallel inputs get a half-turn about an axis orthogonal to ``u``.
    """
    u, v = _as_vec(u), _as_vec(v)
    nu = np.linalg.norm(u, axis=-1, keepdims=True)
    nv = np.linalg.norm(v, axis=-1, keepdims=True)
    if np.any(nu < _EPS) or np.any(nv < _EPS):
        raise ValueError("cannot build a rotation from a zero-length vector")
    u, v = u / nu, v / nv
    u, v = np.broadcast_arrays(u, v)
    d = np.sum(u * v, axis=-1, keepdims=True)
    # Half-way construction q = (1 + u·v, u × v) loses precision as u → −v. For u·v < 0 build the
    # well-conditioned rotation onto −v instead and follow it by a half-turn about an axis ⟂ v.
    flip = d[..., 0] < 0
    target = np.where(flip[..., None], -v, v)
    dt = np.where(flip[..., None], -d, d)
    q = np.concatenate([1.0 + dt, np.cross(u, target)], axis=-1)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(flip):
        # A half-turn about n ⟂ v maps −v to v; n = normalised (u × v) keeps the arc shortest, and any
        # axis ⟂ v serves when u is exactly antiparallel.
        n = np.cross(u, v)
        nn = np.linalg.norm(n, axis=-1, keepdims=True)
        helper = np.eye(3)[np.argmin(np.abs(v), axis=-1)]
        fallback = np.cross(v, helper)
        n = np.where(nn > 1e-12, n / np.where(nn > 1e-12, nn, 1.0), fallback)
        n = n / np.linalg.norm(n, axis=-1, keepdims=True)
        half_turn = np.concatenate([np.zeros_like(d), n], axis=-1)
        q = np.where(flip[..., None], multiply(half_turn, q), q)
    return normalize(q)


def from_acc(acc: ArrayLike) -> Array:
    """Tilt-only orientation (zero heading) from a specific-force reading in the segment frame.

    A resting accelerometer measures +1 g along world up, so the result rotates ``acc`` onto ``+z``.
    The rotation is the one with no yaw component (x axis kept in the vertical plane of world x).
    """
    acc = _as_vec(acc)
    n = np.linalg.norm(acc, axis=-1, keepdims=True)
    if np.any(n < _EPS):
        raise ValueError("cannot derive tilt from a zero accelerometer reading")
    a = acc / n
    # Roll/pitch from gravity, zero yaw: q = Rz(0) · Ry(pitch) · Rx(roll).
    roll = np.arctan2(a[..., 1], a[..., 2])
    pitch = np.arctan2(-a[..., 0], np.sqrt(a[..., 1] ** 2 + a[..., 2] ** 2))
    qx = from_axis_angle(np.array([1.0, 0.0, 0.0]), roll)
    qy = from_axis_angle(np.array([0.0, 1.0, 0.0]), pitch)
    return multiply(qy, qx)


def from_acc_mag(acc: ArrayLike, mag: ArrayLike) -> Array:
    """TRIAD / e-compass orientation in NWU from specific force and magnetic field, both in the segment frame.

    World up is the measured specific force; world west is ``up × mag``; north completes the frame.
    Returns unit quaternions ``(..., 4)`` rotating segment to world.
    """
    acc, mag = _as_vec(acc), _as_vec(mag)
    up = acc / np.maximum(np.linalg.norm(acc, axis=-1, keepdims=True), _EPS)
    west = np.cross(up, mag)
    nw = np.linalg.norm(west, axis=-1, keepdims=True)
    if np.any(np.linalg.norm(acc, axis=-1) < _EPS) or np.any(nw < _EPS):
        raise ValueError("TRIAD needs non-zero, non-parallel accelerometer and magnetometer readings")
    west = west / nw
    up = np.broadcast_to(up, west.shape)
    north = np.cross(west, up)
    # The rows of R (v_world = R @ v_segment) are the world axes expressed in the segment frame.
    return from_matrix(np.stack([north, west, up], axis=-2))


def from_euler_xyz(angles: ArrayLike) -> Array:
    """Quaternions from intrinsic X-Y-Z Euler angles ``(..., 3)`` in rad (``R = Rx·Ry·Rz``)."""
    a = _as_vec(angles)
    ex, ey, ez = np.eye(3)
    return multiply(
        multiply(from_axis_angle(ex, a[..., 0]), from_axis_angle(ey, a[..., 1])), from_axis_angle(ez, a[..., 2])
    )


def difference_up_to_sign(a: Array, b: Array) -> Array:
    """Largest absolute component difference of quaternions ``(..., 4)``, up to sign (``q`` and ``-q`` are one
    rotation): ``min(max|a - b|, max|a + b|)`` over the last axis, shape ``(...)``. Computed in the inputs' dtype
    (no cast), so a float32 comparison stays float32; the conformance checks, the causality check and the
    harness's stream check all compare with it."""
    return np.minimum(np.abs(a - b).max(axis=-1), np.abs(a + b).max(axis=-1))


def heading(q: ArrayLike) -> Array:
    """Heading (yaw about world z, rad in ``(-π, π]``) of the segment's x axis in the world frame."""
    x_world = rotate(q, np.array([1.0, 0.0, 0.0]))
    return np.arctan2(x_world[..., 1], x_world[..., 0])


def angular_velocity(q: ArrayLike, fs: float) -> Array:
    """Mean body-frame angular velocity (rad/s) between consecutive samples of ``q`` ``(T, ..., 4)``.

    Returns ``(T, ..., 3)``: sample ``k`` holds the rate over ``(k-1, k]`` (sample 0 repeats sample 1),
    the convention gyroscopes and filters share.
    """
    q = normalize(q)
    if q.shape[0] < 2:
        raise ValueError(f"angular velocity needs at least 2 samples, got {q.shape[0]}")
    dq = multiply(conjugate(q[:-1]), q[1:])
    w = to_rotvec(dq) * fs
    return np.concatenate([w[:1], w], axis=0)
