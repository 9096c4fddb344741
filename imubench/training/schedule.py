"""Learning-rate schedule: linear warmup, then cosine annealing to a floor (the paper's recipe)."""

from __future__ import annotations

import math


def cosine_warmup_lr(step: float, total_steps: int, warmup_steps: int, lr_max: float, lr_min: float) -> float:
    """Learning rate for optimizer ``step`` (0-based) of ``total_steps``; a fractional ``step`` is a position between
    steps (``carry_state`` training, whose step count per epoch varies, maps its own steps onto the nominal ones).

    Rises linearly from ``lr_max / warmup_steps`` to ``lr_max`` over the first ``warmup_steps`` steps, then
    follows ``lr_min + (lr_max − lr_min)·(1 + cos(π·p))/2`` with ``p`` going from 0 to 1 at the last step, so
    the last step trains at exactly ``lr_min``.
    """
    if step < warmup_steps:
        return lr_max * (step + 1) / warmup_steps
    span = max(total_steps - 1 - warmup_steps, 1)
    p = min((step - warmup_steps) / span, 1.0)
    return lr_min + (lr_max - lr_min) * 0.5 * (1.0 + math.cos(math.pi * p))
