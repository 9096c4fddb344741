"""numba kernels of the hybrids' extra features and slow offset path (float64 twins of :mod:`baselines.cff.networks`).

The inference-only streaming step of a detached hybrid (:class:`baselines.cff.networks.DetachedStepper`) runs these
beside :mod:`imubench.training.kernels`: the parent-relative orientation feature (6D of ``q_parent* ⊗ q_segment``)
and the running mean of the slow path's per-sample offset proposals. Each ``*_sequence`` kernel runs the step's
arithmetic at every sample of a whole trial, so a whole-trial estimate equals stepping exactly. Arrays are
C-contiguous float64; quaternions ``(w, x, y, z)``, segment→NWU world.
"""

from __future__ import annotations

import math

from numba import njit

from imubench.rotations_numba import qmul

_EPS = 1e-12  # rotations_torch's default eps (normalize inside to_matrix)


@njit(cache=True, inline="always")
def _parent_6d_row(q, parents, s, out, col):  # pragma: no cover - compiled
    """6D of ``q[parent]* ⊗ q[s]`` into ``out[s, col:col + 6]``; the identity's 6D for the root (parent < 0)."""
    p = parents[s]
    if p < 0:
        out[s, col], out[s, col + 1], out[s, col + 2] = 1.0, 0.0, 0.0
        out[s, col + 3], out[s, col + 4], out[s, col + 5] = 0.0, 1.0, 0.0
        return
    w, x, y, z = qmul(q[p, 0], -q[p, 1], -q[p, 2], -q[p, 3], q[s, 0], q[s, 1], q[s, 2], q[s, 3])
    n = math.sqrt(max(w * w + x * x + y * y + z * z, _EPS * _EPS))
    w, x, y, z = w / n, x / n, y / n, z / n
    out[s, col] = 1 - 2 * (y * y + z * z)
    out[s, col + 1] = 2 * (x * y + w * z)
    out[s, col + 2] = 2 * (x * z - w * y)
    out[s, col + 3] = 2 * (x * y - w * z)
    out[s, col + 4] = 1 - 2 * (x * x + z * z)
    out[s, col + 5] = 2 * (y * z + w * x)


@njit(cache=True)
def parent_features(q, parents, out, col):  # pragma: no cover - compiled
    """One sample: ``q`` ``(S, 4)``, ``parents`` ``(S,)`` int64 (−1: root) → ``out[:, col:col + 6]`` ``(S, C)``."""
    for s in range(q.shape[0]):
        _parent_6d_row(q, parents, s, out, col)


@njit(cache=True)
def parent_features_sequence(q, parents, out, col):  # pragma: no cover - compiled
    """:func:`parent_features` at every sample: ``q`` ``(T, S, 4)`` → ``out[:, :, col:col + 6]`` ``(T, S, C)``."""
    for t in range(q.shape[0]):
        for s in range(q.shape[1]):
            _parent_6d_row(q[t], parents, s, out[t], col)


@njit(cache=True, inline="always")
def _slow_row(y, offset, dt, tau, num, den, slow):  # pragma: no cover - compiled
    """One sample of the running mean: ``num ← λ num + dt p``, ``den ← λ den + dt`` (``λ = exp(−dt/τ)``),
    ``slow = offset + num / den``; ``p = y[:, 3:6]`` the per-sample proposal (rad)."""
    lam = math.exp(-dt / tau)
    den[0] = lam * den[0] + dt
    for s in range(y.shape[0]):
        for k in range(3):
            num[s, k] = lam * num[s, k] + dt * y[s, 3 + k]
            slow[s, k] = num[s, k] / den[0] + offset[s, k]


@njit(cache=True)
def slow_offset(y, offset, dt, tau, num, den, slow):  # pragma: no cover - compiled
    """One sample: head output ``y`` ``(S, 6)`` (fast residual, proposal), constant ``offset`` ``(S, 3)`` rad,
    ``dt`` s, time constant ``tau`` s (inf: the cumulative mean); state ``num`` ``(S, 3)``, ``den`` ``(1,)``
    updated in place; ``slow`` ``(S, 3)`` written."""
    _slow_row(y, offset, dt, tau, num, den, slow)


@njit(cache=True)
def slow_offset_sequence(y, offset, dt, tau, num, den, slow):  # pragma: no cover - compiled
    """:func:`slow_offset` at every sample: ``y`` ``(T, S, 6)``, ``dt`` ``(T,)`` → ``slow`` ``(T, S, 3)``."""
    for t in range(y.shape[0]):
        _slow_row(y[t], offset, dt[t], tau, num, den, slow[t])
