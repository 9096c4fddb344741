"""numba kernels of the inference-only streaming step (:mod:`imubench.training.layers`' numpy counterparts).

One sample of a learned estimator is a few thousand multiply-adds, so eager torch (and even plain numpy) spends
most of a step in per-call dispatch; these kernels do each layer in one compiled call on preallocated float64
buffers. Every kernel is the float64 twin of the torch operation it replaces (same formulas, same guards, same
sign conventions), so a numpy step equals the torch module's step to rounding (~1e-15). Arrays are C-contiguous
float64; rows ``(N, F)`` are independent samples (one for a network over all segments, ``S`` for per-segment
weights); quaternions ``(w, x, y, z)``. The ``*_sequence`` kernels run a step kernel at every sample of a whole
trial ``(T, ...)`` in one compiled call (the whole-trial ``estimate``): the same arithmetic per sample as stepping.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from imubench.rotations_numba import qmul

_EPS = 1e-12  # rotations_torch's default eps (normalize, safe norms)
_TRIAD_EPS = 1e-9  # rotations_torch.from_acc_mag's eps
_SMALL_ANGLE2 = 1e-12  # rotations_torch._SMALL_ANGLE ** 2


# exp by Cody–Waite range reduction, ``exp(x) = 2^k · exp(r)`` with ``|r| ≤ ln2/2``, and the Taylor series of
# ``exp(r)`` to degree 13 (truncation under 1e-17 relative; measured within 1 ulp of libm). Written out so the
# loops over the gates vectorise: libm's scalar ``exp``/``tanh`` took about 60 % of an LSTM step. Pure IEEE
# arithmetic in a fixed order (numba does not contract to FMA without fastmath), so every machine gets the same bits.
_LOG2E = 1.4426950408889634
_LN2_HI = 6.93147180369123816490e-01  # the high bits of ln 2 (its low bits zero: k · _LN2_HI is exact)
_LN2_LO = 1.90821492927058770002e-10  # ln 2 − _LN2_HI
_EXP_BOUND = 708.0  # |x| beyond it is clamped: exp stays finite and normal (sigmoid, tanh saturate anyway)
_C2, _C3, _C4, _C5, _C6, _C7 = 1 / 2, 1 / 6, 1 / 24, 1 / 120, 1 / 720, 1 / 5040
_C8, _C9, _C10, _C11, _C12, _C13 = 1 / 40320, 1 / 362880, 1 / 3628800, 1 / 39916800, 1 / 479001600, 1 / 6227020800


@njit(cache=True, inline="always")
def _exp_reduced(v, bits, j):  # pragma: no cover - compiled
    """``exp(r)`` of ``v = k ln2 + r`` (``v`` clamped to ±_EXP_BOUND; NaN stays NaN); ``bits[j]`` gets ``2^k`` as the
    int64 pattern of a float64 (the caller multiplies, in a second loop: both loops vectorise)."""
    v = _EXP_BOUND if v > _EXP_BOUND else v
    v = -_EXP_BOUND if v < -_EXP_BOUND else v
    k = np.floor(v * _LOG2E + 0.5)
    r = (v - k * _LN2_HI) - k * _LN2_LO
    r2 = r * r
    r4 = r2 * r2
    # Estrin's scheme: a short dependency chain (Horner's 13 steps in a row left the vector units waiting)
    lo = ((1.0 + r) + r2 * (_C2 + _C3 * r)) + r4 * ((_C4 + _C5 * r) + r2 * (_C6 + _C7 * r))
    hi = ((_C8 + _C9 * r) + r2 * (_C10 + _C11 * r)) + r4 * (_C12 + _C13 * r)
    bits[j] = np.int64(np.int32(k) + np.int32(1023)) << 52
    return lo + (r4 * r4) * hi


@njit(cache=True)
def sigmoid_into(x, out, bits):  # pragma: no cover - compiled
    """``out = 1 / (1 + exp(−x))`` elementwise (``out`` may be ``x``); ``bits`` int64 scratch of ``x``'s length."""
    n = x.shape[0]
    for j in range(n):
        out[j] = _exp_reduced(-x[j], bits, j)
    scale = bits.view(np.float64)
    for j in range(n):
        out[j] = 1.0 / (1.0 + out[j] * scale[j])


@njit(cache=True)
def tanh_into(x, out, bits):  # pragma: no cover - compiled
    """``out = tanh(x)`` elementwise as ``±(1 − e)/(1 + e)``, ``e = exp(−2|x|)`` (absolute error ~1e-16; ``out`` must
    not be ``x``); ``bits`` int64 scratch of ``x``'s length."""
    n = x.shape[0]
    for j in range(n):
        out[j] = _exp_reduced(-2.0 * abs(x[j]), bits, j)
    scale = bits.view(np.float64)
    for j in range(n):
        e = out[j] * scale[j]
        t = (1.0 - e) / (1.0 + e)
        out[j] = -t if x[j] < 0.0 else t


@njit(cache=True, inline="always")
def _relu(x: float) -> float:
    return 0.0 if x < 0.0 else x  # NaN passes through, as torch.relu


@njit(cache=True, inline="always")
def _accumulate(wt, first, v, out):  # pragma: no cover
    """``out[o] += Σ_i wt[first + i, o] · v[i]``, ``i`` ascending: each output adds its terms in input order (the
    order of a dot product), while the inner loop runs over outputs, contiguous in ``wt`` and vectorisable. Four
    inputs per pass over ``out`` (the same additions in the same order: one load and store of ``out[o]`` per four
    terms instead of per term)."""
    n_out = out.shape[0]
    n = v.shape[0]
    i = 0
    while i + 4 <= n:
        v0, v1, v2, v3 = v[i], v[i + 1], v[i + 2], v[i + 3]
        w0, w1, w2, w3 = wt[first + i], wt[first + i + 1], wt[first + i + 2], wt[first + i + 3]
        for o in range(n_out):
            out[o] = (((out[o] + w0[o] * v0) + w1[o] * v1) + w2[o] * v2) + w3[o] * v3
        i += 4
    while i < n:
        vi = v[i]
        w = wt[first + i]
        for o in range(n_out):
            out[o] += w[o] * vi
        i += 1


@njit(cache=True)
def linear(wt, b, x, out, relu):  # pragma: no cover - compiled
    """``out = x @ wt + b`` (then ReLU when ``relu``): ``wt`` ``(I, O)`` (the torch weight transposed), ``b``
    ``(O,)``, ``x`` ``(N, I)``."""
    n_out = wt.shape[1]
    for r in range(x.shape[0]):
        row = out[r]
        for o in range(n_out):
            row[o] = b[o]
        _accumulate(wt, 0, x[r], row)
        if relu:
            for o in range(n_out):
                row[o] = _relu(row[o])


@njit(cache=True)
def graph_conv(a, wt, b, x, mixed, out):  # pragma: no cover
    """``out = relu((a @ x) @ wt + b)``: ``a`` ``(S, S)``, ``x`` ``(S, I)``, scratch ``mixed`` ``(S, I)``."""
    s, n_in = x.shape
    for i in range(s):
        row = mixed[i]
        for f in range(n_in):
            row[f] = 0.0
        for j in range(s):  # each mixed[i, f] adds its terms in j order; the inner loop over f vectorises
            a_ij = a[i, j]
            for f in range(n_in):
                row[f] += a_ij * x[j, f]
    linear(wt, b, mixed, out, True)


def lstm_scratch(hidden: int) -> np.ndarray:
    """The scratch ``gates`` buffer of :func:`lstm_layer` for ``hidden`` units."""
    return empty(10 * hidden)


def gru_scratch(hidden: int) -> np.ndarray:
    """The scratch ``gi`` buffer of :func:`gru_layer` for ``hidden`` units (``gh`` is ``empty(3 * hidden)``)."""
    return empty(6 * hidden)


@njit(cache=True)
def lstm_layer(wt, b, x, h, c, gates, scale, shift, y):  # pragma: no cover
    """One LSTM step (PyTorch's gate order i, f, g, o) then batch norm (affine) and ReLU.

    ``wt`` ``(I+H, 4H)`` is ``[W_ih | W_hh]`` transposed, ``b`` ``(4H,)`` is ``b_ih + b_hh``; ``x`` ``(N, I)``; the
    state ``h``, ``c`` ``(N, H)`` is updated in place; ``gates`` ``(10H,)`` scratch (:func:`lstm_scratch`: the
    gates, tanh of g and of c, the exponents); ``y`` ``(N, H)`` the output.
    """
    n_in = x.shape[1]
    hd = h.shape[1]
    if gates.shape[0] < 10 * hd:  # numba does not check bounds: a short buffer would be written past its end
        raise ValueError("lstm_layer: the gates scratch must hold 10 * hidden values (lstm_scratch)")
    g4 = gates[: 4 * hd]
    tg, tc = gates[4 * hd : 5 * hd], gates[5 * hd : 6 * hd]
    bits = gates[6 * hd : 10 * hd].view(np.int64)
    for r in range(x.shape[0]):
        for g in range(4 * hd):
            g4[g] = b[g]
        _accumulate(wt, 0, x[r], g4)
        _accumulate(wt, n_in, h[r], g4)
        sigmoid_into(g4[: 2 * hd], g4[: 2 * hd], bits[: 2 * hd])  # i, f
        sigmoid_into(g4[3 * hd :], g4[3 * hd :], bits[3 * hd :])  # o
        tanh_into(g4[2 * hd : 3 * hd], tg, bits[2 * hd : 3 * hd])  # g
        for j in range(hd):
            c[r, j] = g4[hd + j] * c[r, j] + g4[j] * tg[j]
        tanh_into(c[r], tc, bits[:hd])
        for j in range(hd):
            hj = g4[3 * hd + j] * tc[j]
            h[r, j] = hj
            y[r, j] = _relu(scale[j] * hj + shift[j])


@njit(cache=True)
def gru_layer(w_ih_t, b_ih, w_hh_t, b_hh, x, h, gi, gh, scale, shift, y):  # pragma: no cover
    """One GRU step (PyTorch's gate order r, z, n) then batch norm (affine) and ReLU.

    ``n = tanh(W_in x + b_in + r (W_hn h + b_hn))``, ``h' = (1 − z) n + z h``; ``w_ih_t`` ``(I, 3H)`` and ``w_hh_t``
    ``(H, 3H)`` the torch weights transposed; ``h`` ``(N, H)`` updated in place; ``gi`` ``(6H,)`` scratch
    (:func:`gru_scratch`: the input gates, the exponents), ``gh`` ``(3H,)`` scratch; ``y`` ``(N, H)``.
    """
    hd = h.shape[1]
    if gi.shape[0] < 6 * hd or gh.shape[0] < 3 * hd:  # as in lstm_layer: no write past a buffer's end
        raise ValueError("gru_layer: the scratch gi must hold 6 * hidden values (gru_scratch), gh 3 * hidden")
    g3 = gi[: 3 * hd]
    bits = gi[3 * hd : 6 * hd].view(np.int64)
    for r in range(x.shape[0]):
        for g in range(3 * hd):
            g3[g] = b_ih[g]
            gh[g] = b_hh[g]
        _accumulate(w_ih_t, 0, x[r], g3)
        _accumulate(w_hh_t, 0, h[r], gh)
        for g in range(2 * hd):
            g3[g] = g3[g] + gh[g]
        sigmoid_into(g3[: 2 * hd], g3[: 2 * hd], bits[: 2 * hd])  # r, z
        for j in range(hd):
            gh[j] = g3[2 * hd + j] + g3[j] * gh[2 * hd + j]  # n's argument (gh's r part is spent)
        tanh_into(gh[:hd], g3[2 * hd :], bits[2 * hd :])  # n
        for j in range(hd):
            zg = g3[hd + j]
            hj = (1.0 - zg) * g3[2 * hd + j] + zg * h[r, j]
            h[r, j] = hj
            y[r, j] = _relu(scale[j] * hj + shift[j])


@njit(cache=True)
def graph_conv_sequence(a, wt, b, x, mixed, out):  # pragma: no cover
    """:func:`graph_conv` at every time step: ``x`` ``(T, S, I)``, ``out`` ``(T, S, O)``, scratch ``mixed``
    ``(S, I)``."""
    for t in range(x.shape[0]):
        graph_conv(a, wt, b, x[t], mixed, out[t])


@njit(cache=True)
def lstm_sequence(wt, b, x, h, c, gates, scale, shift, y):  # pragma: no cover
    """:func:`lstm_layer` over a sequence ``x`` ``(T, N, I)`` into ``y`` ``(T, N, H)``; ``h``, ``c`` carried."""
    for t in range(x.shape[0]):
        lstm_layer(wt, b, x[t], h, c, gates, scale, shift, y[t])


@njit(cache=True)
def gru_sequence(w_ih_t, b_ih, w_hh_t, b_hh, x, h, gi, gh, scale, shift, y):  # pragma: no cover
    """:func:`gru_layer` over a sequence ``x`` ``(T, N, I)`` into ``y`` ``(T, N, H)``; ``h`` carried."""
    for t in range(x.shape[0]):
        gru_layer(w_ih_t, b_ih, w_hh_t, b_hh, x[t], h, gi, gh, scale, shift, y[t])


@njit(cache=True)
def normalize_rows(raw, out):  # pragma: no cover
    """``out = raw / max(|raw|, 1e-12)`` per row (``rotations_torch.normalize``): ``raw``, ``out`` ``(S, 4)``."""
    for s in range(raw.shape[0]):
        n2 = 0.0
        for k in range(4):
            n2 += raw[s, k] * raw[s, k]
        inv = 1.0 / math.sqrt(max(n2, _EPS * _EPS))
        for k in range(4):
            out[s, k] = raw[s, k] * inv


@njit(cache=True)
def marg_features(acc, gyr, mag, out):  # pragma: no cover
    """``out`` ``(S, 9)``: each segment's acc, gyr and mag side by side."""
    for s in range(acc.shape[0]):
        for k in range(3):
            out[s, k] = acc[s, k]
            out[s, 3 + k] = gyr[s, k]
            out[s, 6 + k] = mag[s, k]


@njit(cache=True)
def cff_features(acc, gyr, mag, q, out):  # pragma: no cover
    """``out`` ``(S, 15)``: acc, gyr, mag and ``rotations_torch.to_6d(q)`` (its matrix's first two columns)."""
    for s in range(acc.shape[0]):
        for k in range(3):
            out[s, k] = acc[s, k]
            out[s, 3 + k] = gyr[s, k]
            out[s, 6 + k] = mag[s, k]
        n2 = q[s, 0] * q[s, 0] + q[s, 1] * q[s, 1] + q[s, 2] * q[s, 2] + q[s, 3] * q[s, 3]
        inv = 1.0 / math.sqrt(max(n2, _EPS * _EPS))
        w, x, y, z = q[s, 0] * inv, q[s, 1] * inv, q[s, 2] * inv, q[s, 3] * inv
        out[s, 9] = 1 - 2 * (y * y + z * z)
        out[s, 10] = 2 * (x * y + w * z)
        out[s, 11] = 2 * (x * z - w * y)
        out[s, 12] = 2 * (x * y - w * z)
        out[s, 13] = 1 - 2 * (x * x + z * z)
        out[s, 14] = 2 * (y * z + w * x)


@njit(cache=True, inline="always")
def _rotvec(rx, ry, rz):  # pragma: no cover
    """``rotations_torch.from_rotvec`` of one rotation vector (its Taylor branch below 1e-6 rad included)."""
    a2 = rx * rx + ry * ry + rz * rz
    if a2 < _SMALL_ANGLE2:
        c = 1.0 - a2 / 8.0 + a2 * a2 / 384.0
        k = 0.5 - a2 / 48.0
    else:
        angle = math.sqrt(a2)
        c = math.cos(0.5 * angle)
        k = math.sin(0.5 * angle) / angle
    return c, k * rx, k * ry, k * rz


@njit(cache=True)
def correct(q, r, out):  # pragma: no cover
    """``out = q ⊗ from_rotvec(r)`` per segment: ``q`` ``(S, 4)``, ``r`` ``(S, 3)`` rad."""
    for s in range(q.shape[0]):
        pw, px, py, pz = _rotvec(r[s, 0], r[s, 1], r[s, 2])
        out[s, 0], out[s, 1], out[s, 2], out[s, 3] = qmul(q[s, 0], q[s, 1], q[s, 2], q[s, 3], pw, px, py, pz)


@njit(cache=True, inline="always")
def _from_acc(ax, ay, az):  # pragma: no cover
    """``rotations_torch.from_acc``: ``Ry(pitch) ⊗ Rx(roll)``, pitch from an eps-safe horizontal norm."""
    roll = math.atan2(ay, az)
    pitch = math.atan2(-ax, math.sqrt(ay * ay + az * az + _EPS * _EPS))
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    return qmul(cp, 0.0, sp, 0.0, cr, sr, 0.0, 0.0)


@njit(cache=True, inline="always")
def _triad(ax, ay, az, mx, my, mz):  # pragma: no cover
    """``rotations_torch.from_acc_mag`` (``w >= 0``; tilt only where the field gives no heading)."""
    an = math.sqrt(ax * ax + ay * ay + az * az + _TRIAD_EPS * _TRIAD_EPS)
    ux, uy, uz = ax / an, ay / an, az / an
    wx, wy, wz = uy * mz - uz * my, uz * mx - ux * mz, ux * my - uy * mx
    nw = math.sqrt(wx * wx + wy * wy + wz * wz)
    if not nw > _TRIAD_EPS:
        return _from_acc(ax, ay, az)
    wx, wy, wz = wx / nw, wy / nw, wz / nw
    nx, ny, nz = wy * uz - wz * uy, wz * ux - wx * uz, wx * uy - wy * ux
    # Rows of the matrix: north, west, up; Shepperd's method with the first largest pivot (torch.argmax).
    m00, m01, m02 = nx, ny, nz
    m10, m11, m12 = wx, wy, wz
    m20, m21, m22 = ux, uy, uz
    trace = m00 + m11 + m22
    best, choice = trace, 0
    if m00 > best:
        best, choice = m00, 1
    if m11 > best:
        best, choice = m11, 2
    if m22 > best:
        choice = 3
    if choice == 0:
        qw, qx, qy, qz = 1 + trace, m21 - m12, m02 - m20, m10 - m01
    elif choice == 1:
        qw, qx, qy, qz = m21 - m12, 1 + m00 - m11 - m22, m01 + m10, m02 + m20
    elif choice == 2:
        qw, qx, qy, qz = m02 - m20, m01 + m10, 1 - m00 + m11 - m22, m12 + m21
    else:
        qw, qx, qy, qz = m10 - m01, m02 + m20, m12 + m21, 1 - m00 - m11 + m22
    inv = 1.0 / math.sqrt(max(qw * qw + qx * qx + qy * qy + qz * qz, _EPS * _EPS))
    if qw * inv < 0:
        inv = -inv
    return qw * inv, qx * inv, qy * inv, qz * inv


@njit(cache=True)
def triad(acc, mag, out):  # pragma: no cover
    """``out`` ``(S, 4)`` = ``rotations_torch.from_acc_mag(acc, mag)`` for ``(S, 3)`` readings."""
    for s in range(acc.shape[0]):
        out[s, 0], out[s, 1], out[s, 2], out[s, 3] = _triad(acc[s, 0], acc[s, 1], acc[s, 2],
                                                            mag[s, 0], mag[s, 1], mag[s, 2])  # fmt: skip


@njit(cache=True, inline="always")
def _blend(gw, gx, gy, gz, cw, cx, cy, cz, a):  # pragma: no cover
    """``normalize(g + a (±c − g))`` with ``c`` flipped onto ``g``'s hemisphere (``rotations_torch.normalize``)."""
    if gw * cw + gx * cx + gy * cy + gz * cz < 0:
        cw, cx, cy, cz = -cw, -cx, -cy, -cz
    uw, ux, uy, uz = gw + a * (cw - gw), gx + a * (cx - gx), gy + a * (cy - gy), gz + a * (cz - gz)
    norm = math.sqrt(max(uw * uw + ux * ux + uy * uy + uz * uz, _EPS * _EPS))
    return uw / norm, ux / norm, uy / norm, uz / norm


@njit(cache=True, inline="always")
def _gyro_step(k, qw, qx, qy, qz):  # pragma: no cover
    """``k @ q``: one gyro step of the blend, ``k`` the ``(4, 4)`` right-multiplication matrix of the step."""
    return (k[0, 0] * qw + k[0, 1] * qx + k[0, 2] * qy + k[0, 3] * qz,
            k[1, 0] * qw + k[1, 1] * qx + k[1, 2] * qy + k[1, 3] * qz,
            k[2, 0] * qw + k[2, 1] * qx + k[2, 2] * qy + k[2, 3] * qz,
            k[3, 0] * qw + k[3, 1] * qx + k[3, 2] * qy + k[3, 3] * qz)  # fmt: skip


@njit(cache=True)
def blend_trial(m, g_glob, q0, alpha, out):  # pragma: no cover
    """The complementary blend over whole trials (``baselines.nn.recurrence``, inference): ``m`` ``(B, T, S, 4, 4)``
    right-multiplication matrices of the gyro steps, ``g_glob`` ``(B, T, S, 4)``, ``q0`` ``(B, S, 4)``, ``alpha``
    ``(B, T, S)`` (each sample's gate), ``out`` ``(B, T, S, 4)``; the same update as :func:`complementary`."""
    for b in range(g_glob.shape[0]):
        for s in range(g_glob.shape[2]):
            qw, qx, qy, qz = q0[b, s, 0], q0[b, s, 1], q0[b, s, 2], q0[b, s, 3]
            for t in range(g_glob.shape[1]):
                gw, gx, gy, gz = _gyro_step(m[b, t, s], qw, qx, qy, qz)
                c = g_glob[b, t, s]
                qw, qx, qy, qz = _blend(gw, gx, gy, gz, c[0], c[1], c[2], c[3], alpha[b, t, s])
                out[b, t, s, 0], out[b, t, s, 1], out[b, t, s, 2], out[b, t, s, 3] = qw, qx, qy, qz


@njit(cache=True)
def blend_trial_train(m, g_glob, q0, alpha, out, gyro, flip, norm):  # pragma: no cover
    """:func:`blend_trial` for training: also keeps each step's gyro prediction ``gyro`` ``(B, T, S, 4)``, whether
    the global orientation was flipped ``flip`` ``(B, T, S)`` and the norm before normalising ``norm``
    ``(B, T, S)``, which the hand-written backward (``baselines.nn.recurrence``) needs."""
    for b in range(g_glob.shape[0]):
        for s in range(g_glob.shape[2]):
            qw, qx, qy, qz = q0[b, s, 0], q0[b, s, 1], q0[b, s, 2], q0[b, s, 3]
            for t in range(g_glob.shape[1]):
                gw, gx, gy, gz = _gyro_step(m[b, t, s], qw, qx, qy, qz)
                cw, cx, cy, cz = g_glob[b, t, s, 0], g_glob[b, t, s, 1], g_glob[b, t, s, 2], g_glob[b, t, s, 3]
                flipped = gw * cw + gx * cx + gy * cy + gz * cz < 0
                if flipped:
                    cw, cx, cy, cz = -cw, -cx, -cy, -cz
                a = alpha[b, t, s]
                uw, ux, uy, uz = gw + a * (cw - gw), gx + a * (cx - gx), gy + a * (cy - gy), gz + a * (cz - gz)
                n = math.sqrt(max(uw * uw + ux * ux + uy * uy + uz * uz, _EPS * _EPS))
                qw, qx, qy, qz = uw / n, ux / n, uy / n, uz / n
                out[b, t, s, 0], out[b, t, s, 1], out[b, t, s, 2], out[b, t, s, 3] = qw, qx, qy, qz
                gyro[b, t, s, 0], gyro[b, t, s, 1], gyro[b, t, s, 2], gyro[b, t, s, 3] = gw, gx, gy, gz
                flip[b, t, s] = flipped
                norm[b, t, s] = n


@njit(cache=True)
def blend_adjoint(grad_q, m, q, norm, alpha, grad_u, carry):  # pragma: no cover
    """The blend's sequential adjoint (``baselines.nn.recurrence``): for ``t`` from the last sample back,
    ``γ = ∂L/∂q_t + carry``, ``∂L/∂u_t = (γ − q_t ⟨q_t, γ⟩) / |u_t|`` (``⟨·⟩`` dropped where the norm was clamped
    at eps), ``carry = (1 − α_t) M_tᵀ ∂L/∂u_t``. Writes ``grad_u`` ``(B, T, S, 4)`` and the final ``carry``
    ``(B, S, 4)`` (the gradient of the start ``q0``)."""
    for b in range(q.shape[0]):
        for s in range(q.shape[2]):
            c0 = c1 = c2 = c3 = 0.0
            for t in range(q.shape[1] - 1, -1, -1):
                g0, g1, g2, g3 = (
                    grad_q[b, t, s, 0] + c0,
                    grad_q[b, t, s, 1] + c1,
                    grad_q[b, t, s, 2] + c2,
                    grad_q[b, t, s, 3] + c3,
                )
                q0_, q1_, q2_, q3_ = q[b, t, s, 0], q[b, t, s, 1], q[b, t, s, 2], q[b, t, s, 3]
                n = norm[b, t, s]
                radial = 0.0 if n <= _EPS else q0_ * g0 + q1_ * g1 + q2_ * g2 + q3_ * g3
                u0, u1, u2, u3 = (
                    (g0 - q0_ * radial) / n,
                    (g1 - q1_ * radial) / n,
                    (g2 - q2_ * radial) / n,
                    (g3 - q3_ * radial) / n,
                )
                grad_u[b, t, s, 0], grad_u[b, t, s, 1], grad_u[b, t, s, 2], grad_u[b, t, s, 3] = u0, u1, u2, u3
                beta = 1.0 - alpha[b, t, s]
                k = m[b, t, s]
                c0 = beta * (k[0, 0] * u0 + k[1, 0] * u1 + k[2, 0] * u2 + k[3, 0] * u3)
                c1 = beta * (k[0, 1] * u0 + k[1, 1] * u1 + k[2, 1] * u2 + k[3, 1] * u3)
                c2 = beta * (k[0, 2] * u0 + k[1, 2] * u1 + k[2, 2] * u2 + k[3, 2] * u3)
                c3 = beta * (k[0, 3] * u0 + k[1, 3] * u1 + k[2, 3] * u2 + k[3, 3] * u3)
            carry[b, s, 0], carry[b, s, 1], carry[b, s, 2], carry[b, s, 3] = c0, c1, c2, c3


@njit(cache=True)
def complementary(acc, gyr, mag, dt, q_net, alpha, q, out):  # pragma: no cover
    """One step of the complementary blend (``baselines.nn.recurrence._forward``), state ``q`` updated in place.

    ``q_gyro = q ⊗ from_rotvec(gyr·dt)``, ``q_glob = TRIAD(acc, mag) ⊗ q_net`` flipped onto ``q_gyro``'s
    hemisphere, ``q = normalize(q_gyro + α (q_glob − q_gyro))``; ``alpha`` ``(S,)``, ``out`` ``(S, 4)``.
    """
    for s in range(acc.shape[0]):
        pw, px, py, pz = _rotvec(gyr[s, 0] * dt, gyr[s, 1] * dt, gyr[s, 2] * dt)
        gw, gx, gy, gz = qmul(q[s, 0], q[s, 1], q[s, 2], q[s, 3], pw, px, py, pz)
        tw, tx, ty, tz = _triad(acc[s, 0], acc[s, 1], acc[s, 2], mag[s, 0], mag[s, 1], mag[s, 2])
        cw, cx, cy, cz = qmul(tw, tx, ty, tz, q_net[s, 0], q_net[s, 1], q_net[s, 2], q_net[s, 3])
        q[s, 0], q[s, 1], q[s, 2], q[s, 3] = _blend(gw, gx, gy, gz, cw, cx, cy, cz, alpha[s])
        out[s, 0], out[s, 1], out[s, 2], out[s, 3] = q[s, 0], q[s, 1], q[s, 2], q[s, 3]


@njit(cache=True)
def complementary_sequence(acc, gyr, mag, dt, q_net, alpha, q, out):  # pragma: no cover
    """:func:`complementary` at every sample: ``acc``, ``gyr``, ``mag`` ``(T, S, 3)``, ``dt`` ``(T,)`` s,
    ``q_net`` ``(T, S, 4)``, ``alpha`` ``(T, S)`` (each sample's gate), state ``q`` ``(S, 4)`` carried, ``out``
    ``(T, S, 4)``."""
    for t in range(acc.shape[0]):
        complementary(acc[t], gyr[t], mag[t], dt[t], q_net[t], alpha[t], q, out[t])


def empty(*shape: int) -> np.ndarray:
    """A zeroed, C-contiguous float64 buffer (what every kernel expects)."""
    return np.zeros(shape, dtype=np.float64)
