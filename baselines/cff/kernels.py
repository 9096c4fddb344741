"""numba kernels of the hybrids' extra features and slow offset path (float64 twins of :mod:`baselines.cff.networks`).

The inference-only streaming step of a detached hybrid (:class:`baselines.cff.networks.DetachedStepper`) runs these
beside :mod:`imubench.training.kernels`: the parent-relative orientation feature (6D of ``q_parent* ⊗ q_segment``)
and the running mean of the slow path's per-sample offset proposals. The feedback hybrids' whole loop (filter step,
network, bounded residual, the corrected orientation as the next state) is one kernel per network kind
(:class:`baselines.cff.networks.FeedbackStepper`). Each ``*_sequence`` kernel runs the step's
arithmetic at every sample of a whole trial, so a whole-trial estimate equals stepping exactly. Arrays are
C-contiguous float64; quaternions ``(w, x, y, z)``, segment→NWU world.
"""

from __future__ import annotations

import math

from numba import njit

from baselines.filters.madgwick import madgwick_update
from imubench.rotations_numba import qmul
from imubench.training import kernels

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


# The two helpers below are compiled once and called, not inlined: both feedback loops share them, and one
# inlined copy of the Madgwick update in each loop made those two kernels 35 % of the suite's first compile.
@njit(cache=True)
def _filter_then_features(q, acc, gyr, mag, dt, beta, use_mag, q_f, feat):  # pragma: no cover - compiled
    """One Madgwick MARG step of every segment's state ``q`` ``(S, 4)`` into ``q_f`` (the kernel of
    :mod:`baselines.filters.madgwick`, no band, no compat), then the network's features ``(S, 15)``."""
    for s in range(q.shape[0]):
        q_f[s, 0], q_f[s, 1], q_f[s, 2], q_f[s, 3] = madgwick_update(
            q[s, 0], q[s, 1], q[s, 2], q[s, 3], acc[s, 0], acc[s, 1], acc[s, 2], gyr[s, 0], gyr[s, 1], gyr[s, 2],
            mag[s, 0], mag[s, 1], mag[s, 2], dt, beta, use_mag, False, 0.0, math.inf)  # fmt: skip
    kernels.cff_features(acc, gyr, mag, q_f, feat)


@njit(cache=True)
def _corrections(q_f, r, max_angle, offset, q, o, out):  # pragma: no cover - compiled
    """The new state ``q = q_f ⊗ exp(max_angle · tanh(r[:, :3] / max_angle))`` per segment (``max_angle`` rad;
    ``<= 0``: unbounded), and the estimate ``out``: ``q ⊗ exp(offset + r[:, 3:])`` with an output path (``r``
    ``(S, 6)``, ``offset`` ``(S, 3)``), else ``q`` itself (``offset`` empty). ``r`` is overwritten, ``o`` scratch."""
    for s in range(r.shape[0]):
        for k in range(3):
            if max_angle > 0.0:
                r[s, k] = max_angle * math.tanh(r[s, k] / max_angle)
            o[s, k] = r[s, k]
    kernels.correct(q_f, o, q)
    if offset.shape[0] == 0:
        for s in range(q.shape[0]):  # a loop, not ``out[:] = q``: its broadcast check compiles string formatting
            for k in range(4):
                out[s, k] = q[s, k]
        return
    for s in range(r.shape[0]):
        for k in range(3):
            o[s, k] = r[s, 3 + k] + offset[s, k]
    kernels.correct(q, o, out)


@njit(cache=True)
def feedback_lstm(acc, gyr, mag, dt, beta, use_mag, max_angle, offset, q, dense_wt, dense_b, wt, b, h, c, gates,
                  scale, shift, head_wt, head_b, q_f, feat, feat_row, z, y, r, r_row, o,
                  out):  # fmt: skip  # pragma: no cover
    """LSTM-MG-feedback over ``T`` samples (``acc, gyr, mag`` ``(T, S, 3)``, ``dt`` ``(T,)`` s) from the state ``q``
    ``(S, 4)``, ``h``, ``c`` ``(1, H)`` (updated in place) into ``out`` ``(T, S, 4)``: the filter steps from the
    last state, the dense layer, the LSTM cell (+ batch norm, ReLU) and the head give each segment's outputs ``r``
    ``(S, 3 or 6)``, and :func:`_corrections` makes the next state and the estimate. Scratch: ``q_f`` ``(S, 4)``,
    ``feat`` ``(S, 15)`` and ``feat_row``, the same memory as ``(1, S * 15)``, ``z``, ``y`` ``(1, H)``, ``gates``
    (``lstm_scratch(H)``), ``o`` ``(S, 3)``, and ``r_row`` is ``r`` as one row (views made by the caller: a
    reshape here would compile numba's shape-error formatting into the loop)."""
    for t in range(acc.shape[0]):
        _filter_then_features(q, acc[t], gyr[t], mag[t], dt[t], beta, use_mag, q_f, feat)
        kernels.linear(dense_wt, dense_b, feat_row, z, True)
        kernels.lstm_layer(wt, b, z, h, c, gates, scale, shift, y)
        kernels.linear(head_wt, head_b, y, r_row, False)
        _corrections(q_f, r, max_angle, offset, q, o, out[t])


@njit(cache=True)
def feedback_tgcn(acc, gyr, mag, dt, beta, use_mag, max_angle, offset, q, a, wt1, b1, wt2, b2, w_ih_t, b_ih,
                  w_hh_t, b_hh, h, gi, gh, scale, shift, head_wt, head_b, q_f, feat, mixed1, g1, mixed2, g2, y, r,
                  o, out):  # fmt: skip  # pragma: no cover - compiled
    """TGCN-MG-feedback as :func:`feedback_lstm`: two graph convolutions, a GRU cell per segment (shared
    weights, state ``h`` ``(S, H)``), batch norm, ReLU and a per-segment head give the outputs."""
    for t in range(acc.shape[0]):
        _filter_then_features(q, acc[t], gyr[t], mag[t], dt[t], beta, use_mag, q_f, feat)
        kernels.graph_conv(a, wt1, b1, feat, mixed1, g1)
        kernels.graph_conv(a, wt2, b2, g1, mixed2, g2)
        kernels.gru_layer(w_ih_t, b_ih, w_hh_t, b_hh, g2, h, gi, gh, scale, shift, y)
        kernels.linear(head_wt, head_b, y, r, False)
        _corrections(q_f, r, max_angle, offset, q, o, out[t])
