"""Training losses over padded batches: QAD (default), qdist, MSE and root-relative QAD.

Every loss takes predictions and targets ``(B, T, S, 4)`` (unit ``(w, x, y, z)`` quaternions, segment→world) and
a ``(B, T, S)`` boolean mask of the samples to score, and returns the mean over those samples (radians for
the angle losses). QAD is :func:`imubench.rotations_torch.qad` (the atan2 form; its gradient is finite where
the prediction equals the target, unlike ``2·arccos``).
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor

from imubench import rotations_torch as rt

LossFn = Callable[[Tensor, Tensor, Tensor], Tensor]


def _masked_mean(values: Tensor, mask: Tensor) -> Tensor:
    m = mask.to(values.dtype)
    return (values * m).sum() / m.sum().clamp_min(1.0)


def qad_loss(pred: Tensor, target: Tensor, mask: Tensor) -> Tensor:
    """Mean quaternion angle distance (rad) over ``mask``."""
    return _masked_mean(rt.qad(pred, target), mask)


def qdist_loss(pred: Tensor, target: Tensor, mask: Tensor) -> Tensor:
    """Squared quaternion distance along the shorter arc: ``min(|p − q|², |p + q|²)`` (sign invariant)."""
    p = rt.normalize(pred)
    d = torch.minimum(((p - target) ** 2).sum(-1), ((p + target) ** 2).sum(-1))
    return _masked_mean(d, mask)


def mse_loss(pred: Tensor, target: Tensor, mask: Tensor) -> Tensor:
    """Plain squared error of the quaternion components (not sign invariant: the paper's unstable baseline)."""
    return _masked_mean(((rt.normalize(pred) - target) ** 2).sum(-1), mask)


def relqad_loss(pred: Tensor, target: Tensor, mask: Tensor) -> Tensor:
    """QAD of every segment relative to the root segment (index 0), rad; scored where root and segment exist."""
    both = mask & mask[..., :1]
    return _masked_mean(rt.rel_qad(pred, target), both)


LOSSES: dict[str, LossFn] = {"qad": qad_loss, "qdist": qdist_loss, "mse": mse_loss, "relqad": relqad_loss}


def get_loss(name: str) -> LossFn:
    """The loss called ``name`` (one of ``qad``, ``qdist``, ``mse``, ``relqad``)."""
    from imubench.errors import UnknownNameError

    if name not in LOSSES:
        raise UnknownNameError("loss", name, LOSSES)
    return LOSSES[name]
