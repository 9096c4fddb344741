"""Whole-trial causality: an estimator's output at sample ``j`` may depend only on samples ``0..j``.

A look-ahead can start anywhere in a trial, so checking a short prefix proves nothing. The check here is
prefix consistency at a seeded cut point ``k`` drawn uniformly over the whole trial: running the estimator
on ``x[:k]`` must give exactly the first ``k`` outputs of running it on ``x``. An output that used a sample
after ``k − 1`` cannot be reproduced without it, so any look-ahead that reaches across the cut is caught;
over the trials of a split the cuts cover every part of a trial. The harness runs it on every evaluated
trial (one extra run of the estimator over a prefix: on average half a trial), ``check_estimator`` at
several cuts per recording. Stepping (``step`` one sample at a time) is causal by construction, so only
the whole-trial ``estimate`` fast path needs the check. Quaternions are ``(w, x, y, z)``, compared up to sign.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from imubench.errors import ImubenchError
from imubench.rotations import difference_up_to_sign

#: Largest allowed component difference between the prefix run and the whole-trial run. Float32 networks
#: (torch, ONNX) recurring over a whole trial differ by about 1e-6 between input lengths (RIANN: 1.1e-6 on an
#: MTw trial); 1e-5 per component is under 0.003° of rotation, below the board's 0.01° resolution, so a
#: look-ahead that fits under it cannot move a score.
PREFIX_ATOL = 1e-5


class LookAheadError(ImubenchError):
    """An estimator's output at some sample changed when the samples after it were removed."""


def quat_diff(a: NDArray[Any], b: NDArray[Any]) -> NDArray[np.float64]:
    """Per-quaternion max-abs component difference up to sign (q and -q are one rotation); ``(T, S)``."""
    return difference_up_to_sign(np.asarray(a, np.float64), np.asarray(b, np.float64))


def cut_points(n_samples: int, key: str, n_cuts: int = 1) -> list[int]:
    """``n_cuts`` cut points in ``[1, n_samples - 1]``, one drawn uniformly in each of ``n_cuts`` equal strata
    (so several cuts always reach the end of a trial), from a seed derived from ``key`` (e.g. estimator key and
    trial id): reproducible, and not known to an estimator in advance."""
    if n_samples < 2:
        return []
    seed = int.from_bytes(hashlib.sha256(key.encode()).digest()[:8], "little")
    rng = np.random.default_rng(seed)
    n = max(1, min(n_cuts, n_samples - 1))
    edges = np.linspace(1, n_samples, n + 1)
    cuts = {
        int(min(n_samples - 1, max(1, np.floor(rng.uniform(lo, hi)))))
        for lo, hi in zip(edges[:-1], edges[1:], strict=True)
    }
    return sorted(cuts)


def prefix_check(run: Callable[[int], NDArray[Any]], full: NDArray[Any], cuts: list[int], where: str,
                 atol: float = PREFIX_ATOL) -> dict[str, Any]:  # fmt: skip
    """Compare ``run(k)`` (the estimator's output on the first ``k`` samples, ``(k, S, 4)``) with ``full[:k]`` for
    each cut; raise :class:`LookAheadError` naming the first differing sample, else return the figures."""
    worst = 0.0
    for k in cuts:
        d = quat_diff(run(k), full[:k])
        m = float(d.max()) if d.size else 0.0
        if not m <= atol:
            j, s = (int(v) for v in np.argwhere(~(d <= atol))[0][:2])
            raise LookAheadError(
                f"{where}: the output at sample {j} (segment {s}) changed by {m:.3g} (> {atol:g}) when the trial was "
                f"cut after sample {k - 1}: it uses samples after the one it estimates. An estimator may only "
                "use the samples up to the one it estimates (estimate() must equal stepping)."
            )
        worst = max(worst, m)
    return {"cuts": cuts, "max_abs_diff": worst, "atol": atol}
