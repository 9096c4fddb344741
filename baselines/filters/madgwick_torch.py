"""A differentiable, batched torch twin of Madgwick's filter (:mod:`baselines.filters.madgwick`).

The same update as the numba kernel (IMU, MARG, the magnetic-rejection band and BROAD's ``compat`` field),
written element-wise on tensors so that it runs over any leading shape (batch, segment) on whatever device
its inputs live on, in float32 or float64, and so that autograd reaches the inputs, the gain ``beta`` (a
tensor broadcasting against the filters) and the state. In float64 it equals the numba filter to round-off
(``tests/test_madgwick_torch.py`` checks 1e-9 rad).

The numba kernel's branches (unusable gyro, acc or mag sample; out-of-band field; a round-off-level gradient;
a zero quaternion) become ``torch.where`` masks. Every quantity that a masked-off branch would divide by or
take the square root of is replaced by a harmless value *before* the operation, so that the unselected branch
is finite and its gradient is exactly zero instead of NaN.

Shapes: quaternions ``(..., 4)``, vectors ``(..., 3)``, ``dt`` seconds broadcasting against ``(...)``.
Sequences put time third from the end: ``acc, gyr, mag`` ``(..., T, S, 3)`` (e.g. ``(B, T, S, 3)``), ``q0``
``(..., S, 4)``. Units: acc any unit (normalised inside), gyr rad/s, mag normalised (``|B| ≈ 1``; the band
compares its raw norm), ``beta`` rad/s. Quaternions ``(w, x, y, z)``, segment -> world, NWU world.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor

__all__ = ["madgwick_sequence", "madgwick_step"]

#: The numba kernel skips a correction whose gradient norm is at or below this (no direction at round-off).
_GRAD_FLOOR = 1e-12

#: ``hook(t, q)`` gets the filter's state after step ``t`` ``(..., S, 4)`` and returns the state to continue from.
StateHook = Callable[[int, Tensor], Tensor]


def _masked_unit(v: Tensor, usable_extra: Tensor | None = None) -> tuple[Tensor, Tensor, Tensor]:
    """``(v / |v|, |v|, ok)`` for vectors ``(..., 3)``; where ``ok`` is false the unit vector is a dummy.

    ``ok`` mirrors the kernel's ``usable``: every component finite and ``0 < |v| < inf``. Unusable entries are
    swapped for ``(1, 0, 0)`` before the norm so that neither value nor gradient is NaN there.
    """
    finite = torch.isfinite(v).all(-1)
    clean = torch.where(finite[..., None], v, torch.zeros_like(v))
    x, y, z = clean.unbind(-1)
    n2 = x * x + y * y + z * z
    ok = finite & (n2 > 0) & torch.isfinite(n2)
    if usable_extra is not None:
        ok = ok & usable_extra
    safe = torch.where(ok[..., None], clean, torch.tensor([1.0, 0.0, 0.0], dtype=v.dtype, device=v.device))
    sx, sy, sz = safe.unbind(-1)
    n = torch.sqrt(sx * sx + sy * sy + sz * sz)
    return safe / n[..., None], torch.sqrt(torch.where(ok, n2, torch.ones_like(n2))), ok


def _gravity_gradient(w: Tensor, x: Tensor, y: Tensor, z: Tensor, a: Tensor) -> Tensor:
    """``Jᵀ f`` ``(..., 4)`` for ``f = R(q)ᵀ [0, 0, 1] − a`` (``a`` unit ``(..., 3)``), as the numba kernel."""
    ax, ay, az = a.unbind(-1)
    f1 = 2.0 * (x * z - w * y) - ax
    f2 = 2.0 * (w * x + y * z) - ay
    f3 = 1.0 - 2.0 * (x * x + y * y) - az
    return torch.stack(
        [
            -2.0 * y * f1 + 2.0 * x * f2,
            2.0 * z * f1 + 2.0 * w * f2 - 4.0 * x * f3,
            -2.0 * w * f1 + 2.0 * z * f2 - 4.0 * y * f3,
            2.0 * x * f1 + 2.0 * y * f2,
        ],
        dim=-1,
    )


def _field_gradient(w: Tensor, x: Tensor, y: Tensor, z: Tensor, m: Tensor, compat: bool) -> Tensor:
    """``Jᵀ f`` ``(..., 4)`` for ``f = R(q)ᵀ [bx, 0, bz] − m`` (``m`` unit), ``b`` from ``h = R(q) m``."""
    mx, my, mz = m.unbind(-1)
    hx = (1.0 - 2.0 * (y * y + z * z)) * mx + 2.0 * (x * y - w * z) * my + 2.0 * (x * z + w * y) * mz
    hy = 2.0 * (x * y + w * z) * mx + (1.0 - 2.0 * (x * x + z * z)) * my + 2.0 * (y * z - w * x) * mz
    hz = 2.0 * (x * z - w * y) * mx + 2.0 * (y * z + w * x) * my + (1.0 - 2.0 * (x * x + y * y)) * mz
    h2 = hx * hx + hy * hy
    # A vertical field has bx = 0; the square root's gradient there is infinite, so it is masked to zero.
    pos = h2 > 0
    bx = torch.where(pos, torch.sqrt(torch.where(pos, h2, torch.ones_like(h2))), torch.zeros_like(h2))
    bz = hz
    if compat:
        bx = bx * 0.5
        bz = bz * 0.5
    f4 = bx * (1.0 - 2.0 * (y * y + z * z)) + 2.0 * bz * (x * z - w * y) - mx
    f5 = 2.0 * bx * (x * y - w * z) + 2.0 * bz * (w * x + y * z) - my
    f6 = 2.0 * bx * (w * y + x * z) + bz * (1.0 - 2.0 * (x * x + y * y)) - mz
    return torch.stack(
        [
            -2.0 * bz * y * f4 + (-2.0 * bx * z + 2.0 * bz * x) * f5 + 2.0 * bx * y * f6,
            2.0 * bz * z * f4 + (2.0 * bx * y + 2.0 * bz * w) * f5 + (2.0 * bx * z - 4.0 * bz * x) * f6,
            (-4.0 * bx * y - 2.0 * bz * w) * f4
            + (2.0 * bx * x + 2.0 * bz * z) * f5
            + (2.0 * bx * w - 4.0 * bz * y) * f6,
            (-4.0 * bx * z + 2.0 * bz * x) * f4 + (-2.0 * bx * w + 2.0 * bz * y) * f5 + 2.0 * bx * x * f6,
        ],
        dim=-1,
    )


def _normalize(q: Tensor) -> Tensor:
    """``q / |q|`` ``(..., 4)``; a zero quaternion becomes the identity, as the kernel's ``qnormalize``."""
    n2 = (q * q).sum(-1, keepdim=True)
    ok = n2 > 0
    unit = q / torch.sqrt(torch.where(ok, n2, torch.ones_like(n2)))
    ident = torch.zeros_like(q)
    ident[..., 0] = 1.0
    return torch.where(ok, unit, ident)


def madgwick_step(
    q: Tensor, acc: Tensor, gyr: Tensor, mag: Tensor | None, dt: Tensor | float, beta: Tensor | float,
    *, use_mag: bool = True, compat: bool = False, band: tuple[float, float] | None = None,
) -> Tensor:  # fmt: skip
    """One Madgwick step for a batch of filters: state ``q`` ``(..., 4)`` -> the new unit quaternion ``(..., 4)``.

    ``acc`` (any unit), ``gyr`` (rad/s) and ``mag`` (normalised, or ``None``) are ``(..., 3)`` in the segment
    frame; ``dt`` seconds and ``beta`` rad/s broadcast against ``q[..., 0]`` (tensors or floats; a tensor
    ``beta`` with ``requires_grad`` is learnable). Same branches as the numba kernel: a non-finite gyro reads as
    zero, an unusable acc skips the correction, an unusable or out-of-``band`` mag gives the IMU update, and a
    gradient of norm ``<= 1e-12`` is skipped. ``q`` need not be unit (an injected state is used as given, as the
    kernel does). Quaternions ``(w, x, y, z)``, segment -> world, NWU.
    """
    w, x, y, z = q.unbind(-1)
    g = torch.where(torch.isfinite(gyr).all(-1, keepdim=True), gyr, torch.zeros_like(gyr))
    gx, gy, gz = g.unbind(-1)
    qdot = torch.stack(
        [
            0.5 * (-x * gx - y * gy - z * gz),
            0.5 * (w * gx + y * gz - z * gy),
            0.5 * (w * gy - x * gz + z * gx),
            0.5 * (w * gz + x * gy - y * gx),
        ],
        dim=-1,
    )
    a_unit, _, ok_a = _masked_unit(acc)
    s = _gravity_gradient(w, x, y, z, a_unit)
    if use_mag and mag is not None:
        m_unit, mn, ok_m = _masked_unit(mag)
        if band is not None:
            ok_m = ok_m & (mn >= band[0]) & (mn <= band[1])
        s = torch.where(ok_m[..., None], s + _field_gradient(w, x, y, z, m_unit, compat), s)
    s2 = (s * s).sum(-1, keepdim=True)
    # The kernel compares sqrt(s2) to the floor; the same test on the detached value keeps branch choice equal.
    ok_s = ok_a[..., None] & (torch.sqrt(s2.detach()) > _GRAD_FLOOR)
    sn = torch.sqrt(torch.where(ok_s, s2, torch.ones_like(s2)))
    beta_t = torch.as_tensor(beta, dtype=q.dtype, device=q.device)
    if beta_t.dim():
        beta_t = beta_t[..., None]
    corr = torch.where(ok_s, beta_t * s / sn, torch.zeros_like(s))
    dt_t = torch.as_tensor(dt, dtype=q.dtype, device=q.device)
    if dt_t.dim():
        dt_t = dt_t[..., None]
    return _normalize(q + (qdot - corr) * dt_t)


def madgwick_sequence(
    acc: Tensor, gyr: Tensor, mag: Tensor | None, dt: Tensor | float, q0: Tensor, beta: Tensor | float,
    *, use_mag: bool = True, compat: bool = False, band: tuple[float, float] | None = None,
    hook: StateHook | None = None,
) -> Tensor:  # fmt: skip
    """The filter over sequences: ``acc, gyr, mag`` ``(..., T, S, 3)``, ``q0`` ``(..., S, 4)`` -> ``(..., T, S, 4)``.

    ``dt`` is seconds: a float, a ``(T,)`` tensor, or ``(..., T)`` per sequence. ``beta`` (rad/s) broadcasts
    against ``(..., S)``. ``hook(t, q)``, when given, is called with the state after step ``t`` and returns the
    state the filter continues from; the output at ``t`` is that returned state (the feedback variants inject a
    corrected orientation this way; gradients flow through it). Without a hook this equals the numba
    :func:`baselines.filters.madgwick.madgwick` on the same inputs. Quaternions ``(w, x, y, z)``, segment ->
    world, NWU.
    """
    if acc.shape[-1] != 3 or acc.dim() < 3:
        raise ValueError(f"acc must have shape (..., T, S, 3), got {tuple(acc.shape)}")
    if gyr.shape != acc.shape or (mag is not None and mag.shape != acc.shape):
        raise ValueError(f"acc, gyr and mag must have the same shape, got {tuple(acc.shape)}, {tuple(gyr.shape)}, "
                         f"{None if mag is None else tuple(mag.shape)}")  # fmt: skip
    want_q = (*acc.shape[:-3], acc.shape[-2], 4)
    if tuple(q0.shape) != want_q:
        raise ValueError(f"q0 must have shape {want_q} for acc of shape {tuple(acc.shape)}, got {tuple(q0.shape)}")
    n_t = acc.shape[-3]
    dt_t = torch.as_tensor(dt, dtype=acc.dtype, device=acc.device)
    if dt_t.dim() and dt_t.shape[-1] != n_t:
        raise ValueError(f"dt must be a float, (T,) or (..., T) seconds with T = {n_t}, got {tuple(dt_t.shape)}")
    q = q0
    out = []
    for t in range(n_t):
        # dt[..., t] broadcasts against (..., S): one step length per sequence, shared by its segments.
        h = dt_t[..., t, None] if dt_t.dim() else dt_t
        m = None if mag is None else mag[..., t, :, :]
        q = madgwick_step(q, acc[..., t, :, :], gyr[..., t, :, :], m, h, beta,
                          use_mag=use_mag, compat=compat, band=band)  # fmt: skip
        if hook is not None:
            q = hook(t, q)
        out.append(q)
    if not out:
        return acc.new_empty((*acc.shape[:-1], 4))
    return torch.stack(out, dim=-3)
