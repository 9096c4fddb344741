"""Torch twins of the quaternion algebra and error metrics that training needs.

Same names and semantics as :mod:`imubench.rotations` and :mod:`imubench.metrics` (the float64 numpy
reference; tests check agreement to 1e-9 in float64). Convention: quaternions are scalar first
``(w, x, y, z)``, unit norm, rotating the segment frame into the world frame, ``v_world = q ⊗ v ⊗ q*``;
world frame NWU (x north, y west, z up). Angles are in radians unless ``degrees=True``.

Every function takes tensors whose last axis is 4 (quaternions), 3 (vectors), 6 (6D representation) or
``(3, 3)`` (matrices), broadcasts over any leading shape, works in float32 and float64, never modifies its
inputs in place, and is autograd friendly: singular points (zero angle, zero norm) are guarded with
``torch.where`` on both branches, so gradients stay finite.

Differences from numpy: :func:`normalize` is *safe* (zero-norm input gives zero, never raises; use
:func:`normalize_strict` for the raising reference behaviour; functions that normalise internally, such as
:func:`qad`, therefore give a finite value, not NaN, for an all-zero quaternion; NaN still propagates), and
:func:`qad` / :func:`heading_inclination` put a tiny ``eps`` inside their norms so that their gradient is finite
(zero) at zero error. That shifts a zero error to ``≈ 2·eps`` rad (``2e-12`` by default), far below any reported
precision.
"""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = [
    "canonical",
    "conjugate",
    "error_quaternion",
    "from_6d",
    "from_acc",
    "from_acc_mag",
    "from_euler_xyz",
    "from_matrix",
    "from_rotvec",
    "heading",
    "heading_inclination",
    "identity",
    "matrix_from_6d",
    "matrix_to_6d",
    "multiply",
    "normalize",
    "normalize_strict",
    "qad",
    "rel_qad",
    "relative_to_root",
    "rotate",
    "rotate_inverse",
    "to_6d",
    "to_matrix",
    "to_rotvec",
]

_EPS = 1e-12
#: Below this angle (rad) the exponential/logarithm maps switch to their Taylor series.
_SMALL_ANGLE = 1e-6


def _as_tensor(x: Tensor, last: tuple[int, ...], what: str) -> Tensor:
    if not isinstance(x, Tensor):
        x = torch.as_tensor(x)
    if not x.is_floating_point():
        x = x.to(torch.get_default_dtype())
    if tuple(x.shape[-len(last) :]) != last or x.dim() < len(last):
        raise ValueError(f"expected {what} with trailing shape {last}, got shape {tuple(x.shape)}")
    return x


def _quat(q: Tensor) -> Tensor:
    return _as_tensor(q, (4,), "quaternions (w, x, y, z)")


def _vec(v: Tensor) -> Tensor:
    return _as_tensor(v, (3,), "3-vectors")


def _safe_norm(x: Tensor, eps: float, keepdim: bool = False) -> Tensor:
    """``sqrt(|x|² + eps²)`` over the last axis: smooth everywhere, equal to ``|x|`` up to ``eps²/(2|x|)``."""
    return torch.sqrt((x * x).sum(-1, keepdim=keepdim) + eps * eps)


def identity(
    shape: tuple[int, ...] = (), dtype: torch.dtype | None = None, device: torch.device | str | None = None
) -> Tensor:
    """Identity quaternions ``(*shape, 4)``."""
    q = torch.zeros((*shape, 4), dtype=dtype, device=device)
    return q + torch.tensor([1.0, 0.0, 0.0, 0.0], dtype=q.dtype, device=q.device)


def multiply(p: Tensor, q: Tensor) -> Tensor:
    """Hamilton product ``p ⊗ q`` (apply ``q`` first, then ``p``); shapes ``(..., 4)`` broadcast."""
    p, q = _quat(p), _quat(q)
    pw, px, py, pz = p.unbind(-1)
    qw, qx, qy, qz = q.unbind(-1)
    return torch.stack(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ],
        dim=-1,
    )


def conjugate(q: Tensor) -> Tensor:
    """Conjugate ``q*`` = ``(w, -x, -y, -z)``; the inverse rotation for unit quaternions ``(..., 4)``."""
    q = _quat(q)
    return torch.cat([q[..., :1], -q[..., 1:]], dim=-1)


def normalize(q: Tensor, eps: float = _EPS) -> Tensor:
    """Safe unit quaternions ``q / max(|q|, eps)`` ``(..., 4)``: zero-norm input maps to zero, never raises.

    The gradient is finite everywhere (zero below ``eps``). Use :func:`normalize_strict` to reject zero norms.
    """
    q = _quat(q)
    n2 = (q * q).sum(-1, keepdim=True)
    return q / torch.sqrt(torch.clamp(n2, min=eps * eps))


def normalize_strict(q: Tensor) -> Tensor:
    """Unit quaternions ``q / |q|`` ``(..., 4)``, as :func:`imubench.rotations.normalize`.

    Raises ``ValueError`` naming the first zero-norm (``<= 1e-12``) or non-finite entry. Synchronises with
    the device to check, so prefer :func:`normalize` inside training loops.
    """
    q = _quat(q)
    n = torch.linalg.vector_norm(q, dim=-1, keepdim=True)
    bad = ~(n[..., 0] > _EPS) | ~torch.isfinite(n[..., 0])
    if bool(bad.any()):
        idx = tuple(int(i) for i in torch.nonzero(bad)[0])
        raise ValueError(f"cannot normalise quaternion at index {idx}: norm is {float(n[idx][0])!r}")
    return q / n


def canonical(q: Tensor) -> Tensor:
    """Sign-canonical form ``(..., 4)``: the one of ``±q`` with ``w >= 0`` (ties: first non-zero entry decides)."""
    q = _quat(q)
    nz = (q.abs() > _EPS).to(torch.int8)
    first = torch.argmax(nz, dim=-1, keepdim=True)  # first maximal entry: the first non-zero component
    lead = torch.gather(q, -1, first)
    return torch.where(lead < 0, -q, q)


def rotate(q: Tensor, v: Tensor) -> Tensor:
    """Rotate vectors from the segment frame into the world frame, ``q ⊗ v ⊗ q*``.

    ``q`` is ``(..., 4)`` unit, ``v`` is ``(..., 3)``; leading axes broadcast; returns ``(..., 3)``.
    """
    q, v = _quat(q), _vec(v)
    w, u = q[..., :1], q[..., 1:]
    u, v = torch.broadcast_tensors(u, v)
    # Rodrigues form of the sandwich product: v + 2w(u×v) + 2u×(u×v).
    t = 2.0 * torch.linalg.cross(u, v, dim=-1)
    return v + w * t + torch.linalg.cross(u, t, dim=-1)


def rotate_inverse(q: Tensor, v: Tensor) -> Tensor:
    """Rotate world-frame vectors ``(..., 3)`` into the segment frame, ``q* ⊗ v ⊗ q``."""
    return rotate(conjugate(q), v)


def to_matrix(q: Tensor) -> Tensor:
    """Rotation matrices ``(..., 3, 3)`` with ``v_world = R @ v_segment``; ``q`` is (safely) normalised first."""
    w, x, y, z = normalize(q).unbind(-1)
    return torch.stack(
        [
            torch.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            torch.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            torch.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        dim=-2,
    )


def from_matrix(m: Tensor) -> Tensor:
    """Unit quaternions ``(..., 4)`` with ``w >= 0`` from rotation matrices ``(..., 3, 3)`` (Shepperd's method).

    Of the four algebraically equal formulas the one with the largest pivot is used, so no small division occurs.
    """
    m = _as_tensor(m, (3, 3), "rotation matrices")
    m00, m01, m02 = m[..., 0, 0], m[..., 0, 1], m[..., 0, 2]
    m10, m11, m12 = m[..., 1, 0], m[..., 1, 1], m[..., 1, 2]
    m20, m21, m22 = m[..., 2, 0], m[..., 2, 1], m[..., 2, 2]
    trace = m00 + m11 + m22
    # Candidate k is 4·q_k·q; its pivot 4·q_k² = 1 + 2·cands[k] - trace.
    choice = torch.argmax(torch.stack([trace, m00, m11, m22], dim=-1), dim=-1)
    candidates = torch.stack(
        [
            torch.stack([1 + trace, m21 - m12, m02 - m20, m10 - m01], -1),
            torch.stack([m21 - m12, 1 + m00 - m11 - m22, m01 + m10, m02 + m20], -1),
            torch.stack([m02 - m20, m01 + m10, 1 - m00 + m11 - m22, m12 + m21], -1),
            torch.stack([m10 - m01, m02 + m20, m12 + m21, 1 - m00 - m11 + m22], -1),
        ],
        dim=-2,
    )
    index = choice[..., None, None].expand(*choice.shape, 1, 4)
    q = normalize(torch.gather(candidates, -2, index)[..., 0, :])
    return torch.where(q[..., :1] < 0, -q, q)


def from_rotvec(r: Tensor) -> Tensor:
    """Exponential map: rotation vectors ``(..., 3)`` (axis × angle, rad) to unit quaternions ``(..., 4)``."""
    r = _vec(r)
    a2 = (r * r).sum(-1, keepdim=True)
    small = a2 < _SMALL_ANGLE**2
    angle = torch.sqrt(torch.where(small, torch.ones_like(a2), a2))  # never sqrt(0): finite gradients
    # cos(θ/2) and sin(θ/2)/θ, with their Taylor series near zero.
    c = torch.where(small, 1.0 - a2 / 8.0 + a2 * a2 / 384.0, torch.cos(0.5 * angle))
    k = torch.where(small, 0.5 - a2 / 48.0, torch.sin(0.5 * angle) / angle)
    return torch.cat([c, k * r], dim=-1)


def to_rotvec(q: Tensor) -> Tensor:
    """Logarithm map: unit quaternions ``(..., 4)`` to rotation vectors ``(..., 3)`` with angle in ``[0, π]``."""
    q = canonical(normalize(q))
    w = torch.clamp(q[..., :1], -1.0, 1.0)
    u = q[..., 1:]
    s2 = (u * u).sum(-1, keepdim=True)
    small = s2 < 1e-18
    s = torch.sqrt(torch.where(small, torch.ones_like(s2), s2))
    angle = 2.0 * torch.atan2(s, w)
    w_safe = torch.where(small, w, torch.ones_like(w))
    k = torch.where(small, 2.0 / w_safe, angle / s)
    return k * u


def matrix_to_6d(m: Tensor) -> Tensor:
    """6D representation (Zhou et al. 2019) ``(..., 6)`` of rotation matrices ``(..., 3, 3)``.

    It is the first two *columns* of ``R`` (``v_world = R @ v_segment``) concatenated: ``[R[:, 0], R[:, 1]]``,
    i.e. the segment's x and y axes expressed in the world frame.
    """
    m = _as_tensor(m, (3, 3), "rotation matrices")
    return torch.cat([m[..., :, 0], m[..., :, 1]], dim=-1)


def matrix_from_6d(d6: Tensor, eps: float = _EPS) -> Tensor:
    """Rotation matrices ``(..., 3, 3)`` from 6D vectors ``(..., 6)`` by Gram-Schmidt (Zhou et al. 2019).

    ``b1 = a1/|a1|``, ``b2`` = ``a2`` minus its ``b1`` part, normalised, ``b3 = b1 × b2``; the columns of the
    result are ``b1, b2, b3``. Any input with non-parallel halves gives a proper rotation; norms are ``eps``-safe.
    """
    d6 = _as_tensor(d6, (6,), "6D rotation vectors")
    a1, a2 = d6[..., :3], d6[..., 3:]
    b1 = a1 / torch.sqrt(torch.clamp((a1 * a1).sum(-1, keepdim=True), min=eps * eps))
    a2 = a2 - (b1 * a2).sum(-1, keepdim=True) * b1
    b2 = a2 / torch.sqrt(torch.clamp((a2 * a2).sum(-1, keepdim=True), min=eps * eps))
    b3 = torch.linalg.cross(b1, b2, dim=-1)
    return torch.stack([b1, b2, b3], dim=-1)


def to_6d(q: Tensor) -> Tensor:
    """6D representation ``(..., 6)`` of quaternions ``(..., 4)``: the first two columns of :func:`to_matrix`."""
    return matrix_to_6d(to_matrix(q))


def from_6d(d6: Tensor, eps: float = _EPS) -> Tensor:
    """Unit quaternions ``(..., 4)`` (``w >= 0``) from 6D vectors ``(..., 6)`` via :func:`matrix_from_6d`."""
    return from_matrix(matrix_from_6d(d6, eps=eps))


def from_euler_xyz(angles: Tensor) -> Tensor:
    """Quaternions ``(..., 4)`` from intrinsic X-Y-Z Euler angles ``(..., 3)`` in rad (``R = Rx·Ry·Rz``)."""
    a = _vec(angles)
    zero = torch.zeros_like(a[..., :1])
    half = 0.5 * a
    qx = torch.cat([torch.cos(half[..., :1]), torch.sin(half[..., :1]), zero, zero], dim=-1)
    qy = torch.cat([torch.cos(half[..., 1:2]), zero, torch.sin(half[..., 1:2]), zero], dim=-1)
    qz = torch.cat([torch.cos(half[..., 2:]), zero, zero, torch.sin(half[..., 2:])], dim=-1)
    return multiply(multiply(qx, qy), qz)


def from_acc(acc: Tensor, eps: float = _EPS) -> Tensor:
    """Tilt-only orientation ``(..., 4)`` (zero heading) from specific force ``(..., 3)`` in the segment frame.

    Twin of :func:`imubench.rotations.from_acc` (``q = Ry(pitch)·Rx(roll)``); a zero reading gives identity
    instead of raising, so a dropped sensor inside a batch does not stop training.
    """
    a = _vec(acc)
    roll = torch.atan2(a[..., 1], a[..., 2])
    pitch = torch.atan2(-a[..., 0], _safe_norm(a[..., 1:], eps))
    zero = torch.zeros_like(roll)
    return multiply(
        from_euler_xyz(torch.stack([zero, pitch, zero], -1)), from_euler_xyz(torch.stack([roll, zero, zero], -1))
    )


def from_acc_mag(acc: Tensor, mag: Tensor, eps: float = 1e-9) -> Tensor:
    """TRIAD / e-compass orientation ``(..., 4)`` in NWU from specific force and field ``(..., 3)``, segment frame.

    Twin of :func:`imubench.rotations.from_acc_mag`: up is the measured specific force, west ``up × mag``,
    north completes the frame. Where the field is zero or parallel to gravity (no heading information, e.g. a
    zeroed magnetometer) it falls back to :func:`from_acc` instead of raising.
    """
    a, m = torch.broadcast_tensors(_vec(acc), _vec(mag))
    up = a / _safe_norm(a, eps, keepdim=True)
    west = torch.linalg.cross(up, m, dim=-1)
    nw = torch.linalg.vector_norm(west, dim=-1, keepdim=True)
    ok = nw > eps
    west = west / torch.where(ok, nw, torch.ones_like(nw))
    north = torch.linalg.cross(west, up, dim=-1)
    q = from_matrix(torch.stack([north, west, up], dim=-2))
    return torch.where(ok, q, from_acc(a))


def heading(q: Tensor) -> Tensor:
    """Heading (yaw about world z, rad in ``(-π, π]``) of the segment's x axis in the world frame, ``(...)``."""
    q = _quat(q)
    x_world = rotate(q, torch.tensor([1.0, 0.0, 0.0], dtype=q.dtype, device=q.device))
    return torch.atan2(x_world[..., 1], x_world[..., 0])


# --- metrics -------------------------------------------------------------------------------------------------


def qad(q_est: Tensor, q_ref: Tensor, degrees: bool = False, eps: float = _EPS) -> Tensor:
    """Quaternion angle distance ``2·arccos|⟨q_est, q_ref⟩|`` ``(...)``, differentiable (see metrics.qad).

    Range ``[0, π]``; invariant to ``q → −q``. Evaluated as ``4·atan2(|a − b|, |a + b|)`` with ``b``
    sign-aligned to ``a`` (exact near 0 and π; arccos has an infinite gradient at 0). ``eps`` sits inside
    ``|a − b|`` so the gradient is finite (zero) at zero error; zero error then reads ``≈ 2·eps``.
    """
    a, b = normalize(q_est), normalize(q_ref)
    a, b = torch.broadcast_tensors(a, b)
    b = torch.where((a * b).sum(-1, keepdim=True) < 0, -b, b)
    angle = 4.0 * torch.atan2(_safe_norm(a - b, eps), torch.linalg.vector_norm(a + b, dim=-1))
    return torch.rad2deg(angle) if degrees else angle


def error_quaternion(q_est: Tensor, q_ref: Tensor) -> Tensor:
    """World-frame error ``e = q_est ⊗ q_ref⁻¹`` ``(..., 4)`` (BROAD's definition), inputs normalised."""
    return multiply(normalize(q_est), conjugate(normalize(q_ref)))


def heading_inclination(
    q_est: Tensor, q_ref: Tensor, degrees: bool = False, eps: float = _EPS
) -> tuple[Tensor, Tensor, Tensor]:
    """BROAD's split of the error into ``(total, heading, inclination)``, each ``(...)``, z-up world.

    With ``e = q_est ⊗ q_ref⁻¹``: total ``2·arccos|e_w|``, heading ``2·atan|e_z / e_w|``, inclination
    ``2·arccos√(e_w² + e_z²)``, in atan2 form; ``eps`` inside the square roots keeps gradients finite at zero.
    """
    e = error_quaternion(q_est, q_ref)
    w, x, y, z = e.abs().unbind(-1)
    xy2 = x * x + y * y
    total = 2.0 * torch.atan2(torch.sqrt(xy2 + z * z + eps * eps), w)
    head = 2.0 * torch.atan2(z, w)
    incl = 2.0 * torch.atan2(torch.sqrt(xy2 + eps * eps), torch.sqrt(w * w + z * z + eps * eps))
    if degrees:
        return torch.rad2deg(total), torch.rad2deg(head), torch.rad2deg(incl)
    return total, head, incl


def relative_to_root(q: Tensor, root: int = 0) -> Tensor:
    """Every segment relative to the root segment, ``q_root⁻¹ ⊗ q_s``; ``q`` is ``(..., S, 4)``."""
    q = normalize(q)
    return multiply(conjugate(q[..., root, :].unsqueeze(-2)), q)


def rel_qad(q_est: Tensor, q_ref: Tensor, root: int = 0, degrees: bool = False, eps: float = _EPS) -> Tensor:
    """RelQAD ``(..., S)``: QAD after expressing both poses ``(..., S, 4)`` relative to segment ``root``."""
    return qad(relative_to_root(q_est, root), relative_to_root(q_ref, root), degrees=degrees, eps=eps)
