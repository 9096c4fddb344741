"""The complementary blend of :class:`baselines.nn.networks.ComplementaryNet` as one autograd function.

``p_0 = q0``; for each step ``t``: ``g_t = M_t p_t`` (gyro integration, ``M_t`` the right-multiplication matrix
of the step's rotation), ``u_t = g_t + α (s_t G_t − g_t)`` (``G_t`` the network's global orientation, sign ``s_t``
chosen on ``g_t``'s hemisphere), ``q_t = u_t / |u_t|``, ``p_{t+1} = q_t``.

Letting autograd record this loop costs a dozen graph nodes per time step (tens of thousands per trajectory),
which made the comp-* networks twice as slow to train as their backbones. The forward here runs the same
operations without recording (keeping ``g_t``, ``s_t`` and ``|u_t|``; on CPU in one compiled numba call, since
even unrecorded, the torch loop's per-step dispatch doubled an epoch at batch 8), and the backward is the loop's
exact adjoint (compiled too on CPU): one sequential pass ``γ_t = ∂L/∂q_t + (1 − α) M_{t+1}ᵀ J_{t+1} γ_{t+1}``
with ``J_t = (I − q_t q_tᵀ) / |u_t|`` (the Jacobian of normalisation), everything else vectorised over time.
Shapes: ``M``
``(B, T, S, 4, 4)``, ``G`` ``(B, T, S, 4)``, ``q0`` ``(B, S, 4)``, ``alpha`` ``(B, T, S, 1)`` (a gate per sample) or
anything that broadcasts to it, such as ``(S, 1)``; quaternions ``(w, x, y, z)``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import Tensor

from imubench.training.kernels import blend_adjoint, blend_trial, blend_trial_train

_EPS = 1e-12  # as imubench.rotations_torch.normalize


def _forward(m: Tensor, g_glob: Tensor, q0: Tensor, alpha: Tensor, keep: bool = False
             ) -> tuple[Tensor, tuple[Tensor, ...]]:  # fmt: skip
    """The blended orientations ``(B, T, S, 4)``; with ``keep``, also the per-step ``g_t``, ``s_t`` and ``|u_t|``
    the backward needs (no graph is recorded by the caller)."""
    q = q0
    out, gyro, signs, norms = [], [], [], []
    alphas = alpha.expand(*g_glob.shape[:-1], 1).unbind(1)
    for step_k, q_glob, alpha_k in zip(m.unbind(1), g_glob.unbind(1), alphas, strict=True):
        q_gyro = (step_k @ q.unsqueeze(-1)).squeeze(-1)
        flip = (q_gyro * q_glob).sum(-1, keepdim=True) < 0
        q_glob = torch.where(flip, -q_glob, q_glob)
        u = q_gyro + alpha_k * (q_glob - q_gyro)
        norm = torch.sqrt(torch.clamp((u * u).sum(-1, keepdim=True), min=_EPS * _EPS))
        q = u / norm
        out.append(q)
        if keep:
            gyro.append(q_gyro)
            signs.append(flip)
            norms.append(norm)
    if not keep:
        return torch.stack(out, dim=1), ()
    return torch.stack(out, dim=1), (torch.stack(gyro, 1), torch.stack(signs, 1), torch.stack(norms, 1))


def _numpy64(x: Tensor) -> np.ndarray:
    return np.ascontiguousarray(x.detach().to(torch.float64).cpu().numpy())


class _Blend(torch.autograd.Function):
    @staticmethod
    def forward(ctx: Any, m: Tensor, g_glob: Tensor, q0: Tensor, alpha: Tensor) -> Tensor:
        if m.device.type == "cpu":
            # The loop in one compiled call (float64; the torch loop's per-step dispatch dominated a small batch).
            m_, g_ = _numpy64(m), _numpy64(g_glob)
            q_, gyro_ = np.empty_like(g_), np.empty_like(g_)
            flip_, norm_ = np.empty(g_.shape[:-1], dtype=np.bool_), np.empty(g_.shape[:-1])
            blend_trial_train(m_, g_, _numpy64(q0), _numpy64(alpha)[..., 0], q_, gyro_, flip_, norm_)
            q, q_gyro = (torch.from_numpy(x).to(g_glob.dtype) for x in (q_, gyro_))
            flip, norm = torch.from_numpy(flip_)[..., None], torch.from_numpy(norm_).to(g_glob.dtype)[..., None]
        else:
            q, (q_gyro, flip, norm) = _forward(m, g_glob, q0, alpha, keep=True)
        ctx.save_for_backward(m, g_glob, q0, alpha, q, q_gyro, flip, norm)
        return q

    @staticmethod
    def backward(ctx: Any, grad_q: Tensor) -> tuple[Tensor | None, ...]:
        m, g_glob, q0, alpha, q, q_gyro, flip, norm = ctx.saved_tensors
        # Below eps the norm is a constant (the clamp's zero gradient), so normalisation's Jacobian is I / eps.
        beta = 1.0 - alpha
        if m.device.type == "cpu":
            gu_, carry_ = np.empty(tuple(q.shape)), np.empty(tuple(q0.shape))
            blend_adjoint(_numpy64(grad_q), _numpy64(m), _numpy64(q), _numpy64(norm)[..., 0], _numpy64(alpha)[..., 0],
                          gu_, carry_)  # fmt: skip
            gu, carry = torch.from_numpy(gu_).to(q.dtype), torch.from_numpy(carry_).to(q.dtype)
        else:
            # Sequential adjoint, one small step at a time (vectorising it over time would materialise several
            # (B, T, S, 4, 4) tensors: memory traffic, not arithmetic, would then dominate).
            clamped = norm <= _EPS
            grad_u = [None] * q.shape[1]
            carry = torch.zeros_like(q0)
            for t in range(q.shape[1] - 1, -1, -1):
                gamma = grad_q[:, t] + carry
                q_t = q[:, t]
                radial = torch.where(clamped[:, t], 0.0, (q_t * gamma).sum(-1, keepdim=True))
                g_u = (gamma - q_t * radial) / norm[:, t]
                grad_u[t] = g_u
                carry = beta[:, t] * (m[:, t].transpose(-1, -2) @ g_u.unsqueeze(-1)).squeeze(-1)
            gu = torch.stack(grad_u, dim=1)
        sign = torch.where(flip, -1.0, 1.0).to(q.dtype)
        grad_m = None
        if ctx.needs_input_grad[0]:
            prev = torch.cat([q0.unsqueeze(1), q[:, :-1]], dim=1)
            grad_m = (beta * gu).unsqueeze(-1) * prev.unsqueeze(-2)
        grad_glob = alpha * sign * gu if ctx.needs_input_grad[1] else None
        grad_alpha = ((sign * g_glob - q_gyro) * gu).sum(-1, keepdim=True)
        return grad_m, grad_glob, carry if ctx.needs_input_grad[2] else None, grad_alpha.to(alpha.dtype)


def complementary_blend(m: Tensor, g_glob: Tensor, q0: Tensor, alpha: Tensor) -> Tensor:
    """Blended orientations ``(B, T, S, 4)`` of the complementary recurrence (module docstring); differentiable
    in every input, with an exact hand-written backward (no per-step graph). ``alpha`` is expanded to
    ``(B, T, S, 1)`` here, so autograd sums its gradient back to the shape it came in."""
    alpha = alpha.expand(*g_glob.shape[:-1], 1)
    if torch.is_grad_enabled() and any(x.requires_grad for x in (m, g_glob, q0, alpha)):
        return _Blend.apply(m, g_glob, q0, alpha)
    if m.device.type == "cpu" and m.dtype == torch.float64:  # inference (estimate): compiled, same arithmetic
        m_, g_, q0_ = (x.detach().contiguous().numpy() for x in (m, g_glob, q0))
        out = np.empty_like(g_)
        blend_trial(m_, g_, q0_, np.ascontiguousarray(alpha.detach().to(m.dtype).numpy()[..., 0]), out)
        return torch.from_numpy(out)
    return _forward(m, g_glob, q0, alpha)[0]
