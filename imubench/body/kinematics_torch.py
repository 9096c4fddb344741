"""Torch twin of :mod:`imubench.body.kinematics` for training losses (same skeletons, same results).

Quaternions ``(..., S, 4)`` are ``w, x, y, z`` segment → NWU world; positions are metres; errors are cm.
Autograd friendly (no in-place writes; quaternions are normalised safely), works in float32 and float64
on any device. Tests check agreement with the numpy reference to 1e-9 in float64.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import torch
from numpy.typing import ArrayLike
from torch import Tensor

from imubench import rotations_torch as rt
from imubench.body.kinematics import CM, KinematicsError, Skeleton, skeleton_for


def forward_kinematics(
    quat: Tensor,
    skeleton: Skeleton | str | Sequence[str],
    lengths: Mapping[str, float] | ArrayLike | None = None,
    scale: float = 1.0,
    root_position: Tensor | None = None,
) -> Tensor:
    """Keypoint positions ``(..., K, 3)`` (m) from segment orientations ``(..., S, 4)``; see
    :func:`imubench.body.kinematics.forward_kinematics` (root at the origin or at ``root_position`` ``(..., 3)``)."""
    sk = skeleton_for(skeleton)
    q = quat if isinstance(quat, Tensor) else torch.as_tensor(quat)
    if not q.is_floating_point():
        q = q.to(torch.get_default_dtype())
    if q.dim() < 2 or tuple(q.shape[-2:]) != (len(sk.segments), 4):
        raise KinematicsError(f"quat must be (..., {len(sk.segments)}, 4) for skeleton {sk.name!r} "
                              f"(w, x, y, z per segment), got shape {tuple(q.shape)}")  # fmt: skip
    local = torch.as_tensor(np.asarray(sk.local_bones(lengths, scale)), dtype=q.dtype, device=q.device)
    idx = torch.as_tensor(sk.bone_segments, device=q.device)
    vec = rt.rotate(rt.normalize(q.index_select(-2, idx)), local)  # (..., B, 3)
    lead = q.shape[:-2]
    root = (torch.zeros((*lead, 3), dtype=q.dtype, device=q.device) if root_position is None
            else torch.as_tensor(root_position, dtype=q.dtype, device=q.device).expand(*lead, 3))  # fmt: skip
    pos: list[Tensor | None] = [None] * sk.n_keypoints
    pos[sk.root] = root
    for i, b in enumerate(sk.bones):
        start = pos[b.start]
        assert start is not None  # bones are in walking order (checked when the skeleton is built)
        pos[b.end] = start + vec[..., i, :]
    return torch.stack([p for p in pos if p is not None], dim=-2)


def keypoint_errors(
    q_est: Tensor,
    q_ref: Tensor,
    skeleton: Skeleton | str | Sequence[str],
    lengths: Mapping[str, float] | ArrayLike | None = None,
    scale: float = 1.0,
    eps: float = 1e-12,
) -> Tensor:
    """Root-relative keypoint position error ``(..., K)`` in cm, as :func:`imubench.body.kinematics.keypoint_errors`.

    ``eps`` inside the norm keeps the gradient finite at zero error (a zero error reads ``≈ 100·eps`` cm).
    """
    d = forward_kinematics(q_est, skeleton, lengths, scale) - forward_kinematics(q_ref, skeleton, lengths, scale)
    return CM * torch.sqrt((d * d).sum(-1) + eps * eps)
