"""Pre-processing shared by the simulator and the real-data (CIP) importer.

These are the steps of the paper's pipeline (Deep Inertial Pose, "Calibration" and "Pre-Processing"):
interpolation of missing samples, resampling to a uniform rate, static bias/scale calibration,
static N-pose sensor-to-segment (s2s) calibration from gravity, and removal of the calibration seconds.

Conventions: arrays are ``(T, S, C)`` (time, sensor/segment, channel); quaternions are ``(w, x, y, z)``
and rotate the sensor (or segment) frame into the NWU world frame. A sensor-to-segment quaternion ``s2s``
maps sensor-frame vectors into the segment frame, ``v_seg = s2s ⊗ v_sensor ⊗ s2s*``, so that
``q_segment = q_sensor ⊗ s2s*``. Everything is plain numpy and knows nothing about where the data came from.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imubench import rotations as rot
from imubench.errors import InputError, ParameterError

Array = NDArray[np.float64]

__all__ = [
    "StaticCalibration",
    "apply_affine_calibration",
    "apply_calibration",
    "apply_s2s",
    "calibration_window",
    "interpolate_missing",
    "npose",
    "resample_quats",
    "resample_vectors",
    "static_calibration",
    "static_s2s",
    "trim_calibration",
    "uniform_times",
]


# --------------------------------------------------------------------------------------------------
# missing samples


def _runs(missing: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """Half-open ``[start, stop)`` index runs where ``missing`` is True."""
    d = np.diff(np.concatenate([[0], missing.astype(np.int8), [0]]))
    starts = np.flatnonzero(d == 1)
    stops = np.flatnonzero(d == -1)
    return list(zip(starts.tolist(), stops.tolist(), strict=True))


def _fill_columns(x: Array, valid: NDArray[np.bool_], max_gap: int, max_edge: int, context: int) -> Array:
    """Fill ``x`` ``(T, K)`` in place where ``valid`` ``(T,)`` is False; returns the still-missing mask."""
    T = x.shape[0]
    still = ~valid.copy()
    idx_valid = np.flatnonzero(valid)
    if idx_valid.size == 0:
        return still
    for start, stop in _runs(~valid):
        n = stop - start
        if start == 0:
            # Leading gap: linear extrapolation from the first valid samples, only if short enough.
            if stop == T or n > max_edge:
                continue
            src = idx_valid[:context]
            deg = min(1, src.size - 1)
        elif stop == T:
            continue  # trailing gap: left missing; callers truncate at the last valid sample
        else:
            if n > max_gap:
                continue
            # Order-2 polynomial through the valid neighbours on both sides of the gap.
            pos = np.searchsorted(idx_valid, start)
            src = np.concatenate([idx_valid[max(0, pos - context) : pos], idx_valid[pos : pos + context]])
            deg = min(2, src.size - 1)
        tgt = np.arange(start, stop)
        # Centre and scale the abscissa so the Vandermonde system stays well conditioned.
        c, s = float(src.mean()), max(float(np.ptp(src)), 1.0)
        V = np.vander((src - c) / s, deg + 1)
        coef, *_ = np.linalg.lstsq(V, x[src], rcond=None)
        x[tgt] = np.vander((tgt - c) / s, deg + 1) @ coef
        still[tgt] = False
    return still


def interpolate_missing(
    x: ArrayLike,
    valid: ArrayLike,
    max_gap: int = 30,
    max_edge: int = 10,
    context: int = 3,
) -> tuple[Array, NDArray[np.bool_]]:
    """Fill missing samples of a uniformly sampled signal, as the CIP parser does.

    ``x`` is ``(T, ...)`` (e.g. ``(T, S, 3)``, any unit); ``valid`` marks good samples and is either
    ``(T,)`` (whole rows, e.g. dropped packets) or a boolean array with the leading shape of ``x``
    (e.g. ``(T, S)`` or ``(T, S, 3)``). Interior gaps of at most ``max_gap`` samples get an order-2
    polynomial fitted to the ``context`` valid samples on each side (exact for quadratics); a gap at the
    start of at most ``max_edge`` samples is extrapolated linearly from the first valid samples. Longer
    gaps and a gap at the end stay missing (NaN). Returns ``(filled float64 copy, still_missing mask)``
    with the mask shaped like ``valid``.
    """
    arr = np.array(x, dtype=np.float64)
    ok = np.asarray(valid)
    if ok.dtype != np.bool_:
        raise ParameterError(f"valid must be a boolean mask, got dtype {ok.dtype}")
    if arr.ndim == 0 or ok.ndim == 0 or ok.shape != arr.shape[: ok.ndim]:
        raise InputError(f"valid must have the leading shape of x: x has shape {arr.shape}, valid has shape {ok.shape}")
    if max_gap < 0 or max_edge < 0 or context < 1:
        raise InputError(f"need max_gap >= 0, max_edge >= 0, context >= 1; got {max_gap}, {max_edge}, {context}")
    T = arr.shape[0]
    mask_shape = ok.shape
    if ok.ndim == 1:
        # Whole rows missing (dropped packets): one gap structure for every column.
        cols = arr.reshape(T, -1)
        cols[~ok] = np.nan
        miss = _fill_columns(cols, ok, max_gap, max_edge, context)
        cols[miss] = np.nan
        return cols.reshape(arr.shape), miss
    # Columns share a mask when `valid` is coarser than x; expand to one mask per column group.
    cols = arr.reshape(T, -1)
    n_mask_cols = int(np.prod(mask_shape[1:], dtype=np.int64)) if ok.ndim > 1 else 1
    per = cols.shape[1] // n_mask_cols
    masks = ok.reshape(T, n_mask_cols)
    still = np.zeros((T, n_mask_cols), dtype=bool)
    # Group mask columns with identical patterns so each gap structure is solved once.
    uniq, inverse = np.unique(masks.T, axis=0, return_inverse=True)
    inverse = np.asarray(inverse).reshape(-1)
    for g in range(uniq.shape[0]):
        mcols = np.flatnonzero(inverse == g)
        xcols = (mcols[:, None] * per + np.arange(per)[None, :]).reshape(-1)
        block = cols[:, xcols]
        block[~uniq[g]] = np.nan
        miss = _fill_columns(block, uniq[g], max_gap, max_edge, context)
        block[miss] = np.nan
        cols[:, xcols] = block
        still[:, mcols] = miss[:, None]
    return cols.reshape(arr.shape), still.reshape(mask_shape)


# --------------------------------------------------------------------------------------------------
# resampling


def uniform_times(t_start: float, t_end: float, fs: float) -> Array:
    """Uniform time stamps (s) ``t_start + k/fs`` for all ``k`` with ``t_start + k/fs <= t_end``; ``(N,)``."""
    if not (np.isfinite(fs) and fs > 0):
        raise InputError(f"fs must be a positive finite rate in Hz, got {fs!r}")
    if not (np.isfinite(t_start) and np.isfinite(t_end)) or t_end < t_start:
        raise InputError(f"need finite t_start <= t_end, got t_start={t_start!r}, t_end={t_end!r}")
    # The small tolerance keeps an end point that lands exactly on the grid despite rounding.
    n = int(np.floor((t_end - t_start) * fs + 1e-9)) + 1
    return t_start + np.arange(n) / fs


def _check_times(t_src: Array, n: int, t_out: Array) -> None:
    if t_src.ndim != 1 or t_src.size != n:
        raise InputError(f"t_src must be (T,) matching the data's first axis {n}, got shape {t_src.shape}")
    if n < 2:
        raise InputError("resampling needs at least 2 source samples")
    if not np.all(np.diff(t_src) > 0):
        raise InputError("t_src must be strictly increasing (drop duplicate time stamps first)")
    if t_out.ndim != 1:
        raise InputError(f"t_out must be 1-D, got shape {t_out.shape}")
    if t_out.size and (t_out[0] < t_src[0] - 1e-9 or t_out[-1] > t_src[-1] + 1e-9):
        raise InputError(
            f"t_out [{t_out[0]:.6f}, {t_out[-1]:.6f}] s must lie inside t_src [{t_src[0]:.6f}, {t_src[-1]:.6f}] s"
        )


def resample_vectors(t_src: ArrayLike, x: ArrayLike, t_out: ArrayLike) -> Array:
    """Cubic (C1 Hermite) resampling of ``x`` ``(T, ...)`` from ``t_src`` ``(T,)`` to ``t_out`` ``(N,)`` (s).

    Slopes are the three-point non-uniform derivatives, so quadratics are reproduced exactly and
    irregular source stamps (jitter) are handled. ``t_out`` must lie inside ``[t_src[0], t_src[-1]]``.
    Returns ``(N, ...)`` float64 in the units of ``x``.
    """
    t = np.asarray(t_src, dtype=np.float64)
    y = np.asarray(x, dtype=np.float64)
    to = np.asarray(t_out, dtype=np.float64)
    _check_times(t, y.shape[0], to)
    flat = y.reshape(y.shape[0], -1)
    h = np.diff(t)
    d = np.diff(flat, axis=0) / h[:, None]
    m = np.empty_like(flat)
    if t.size == 2:
        m[:] = d[0]
    else:
        h0, h1 = h[:-1, None], h[1:, None]
        # Derivative of the parabola through three neighbouring samples.
        m[1:-1] = (h1 * d[:-1] + h0 * d[1:]) / (h0 + h1)
        m[0] = d[0] - h[0] / (h[0] + h[1]) * (d[1] - d[0]) if t.size > 2 else d[0]
        m[-1] = d[-1] + h[-1] / (h[-1] + h[-2]) * (d[-1] - d[-2])
    k = np.clip(np.searchsorted(t, to, side="right") - 1, 0, t.size - 2)
    hk = h[k][:, None]
    s = ((to - t[k]) / h[k])[:, None]
    s2, s3 = s * s, s * s * s
    out = (
        (2 * s3 - 3 * s2 + 1) * flat[k]
        + (s3 - 2 * s2 + s) * hk * m[k]
        + (-2 * s3 + 3 * s2) * flat[k + 1]
        + (s3 - s2) * hk * m[k + 1]
    )
    return out.reshape((to.size, *y.shape[1:]))


def resample_quats(t_src: ArrayLike, q: ArrayLike, t_out: ArrayLike) -> Array:
    """Resample unit quaternions ``q`` ``(T, ..., 4)`` (w, x, y, z) to ``t_out`` ``(N,)`` by piecewise slerp.

    Consecutive samples are sign-aligned first so interpolation follows the shorter arc.
    Returns ``(N, ..., 4)`` unit quaternions.
    """
    t = np.asarray(t_src, dtype=np.float64)
    qq = rot.normalize(q)
    to = np.asarray(t_out, dtype=np.float64)
    _check_times(t, qq.shape[0], to)
    k = np.clip(np.searchsorted(t, to, side="right") - 1, 0, t.size - 2)
    s = (to - t[k]) / (t[k + 1] - t[k])
    s = s.reshape((-1,) + (1,) * (qq.ndim - 2))
    return rot.slerp(qq[k], qq[k + 1], np.broadcast_to(s, qq[k].shape[:-1]))


# --------------------------------------------------------------------------------------------------
# static calibration


@dataclass(frozen=True)
class StaticCalibration:
    """Per-sensor constants estimated from a static window.

    ``acc_norm`` ``(S,)``: mean accelerometer magnitude (raw units; it is 1 g at rest, so dividing gives g);
    ``gyr_bias`` ``(S, 3)``: mean gyroscope reading (rad/s; the body is still, so it is the bias);
    ``mag_norm`` ``(S,)``: mean magnetometer magnitude (raw units; dividing by it gives |B| about 1).
    """

    acc_norm: Array
    gyr_bias: Array
    mag_norm: Array


def calibration_window(n_samples: int, fs: float, seconds: float = 5.0) -> slice:
    """The slice of the first ``seconds`` (s) of a trial at ``fs`` (Hz): the static N-pose window."""
    n = int(round(seconds * fs))
    if n < 1 or n > n_samples:
        raise InputError(f"calibration window of {seconds} s at {fs} Hz ({n} samples) does not fit {n_samples} samples")
    return slice(0, n)


def _window(x: Array, window: slice | ArrayLike) -> Array:
    if isinstance(window, slice):
        w = x[window]
    else:
        m = np.asarray(window)
        if m.dtype != np.bool_ or m.shape != x.shape[:1]:
            raise InputError(f"window must be a slice or a (T,) boolean mask of length {x.shape[0]}")
        w = x[m]
    if w.shape[0] == 0:
        raise InputError("the calibration window selects no samples")
    return w


def _check_tsc(name: str, x: Array) -> None:
    if x.ndim != 3 or x.shape[-1] != 3:
        raise InputError(f"{name} must be (T, S, 3), got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise InputError(f"{name} contains non-finite values; interpolate missing samples first")


def static_calibration(acc: ArrayLike, gyr: ArrayLike, mag: ArrayLike, window: slice | ArrayLike) -> StaticCalibration:
    """Estimate accelerometer/magnetometer magnitudes and gyroscope bias from a static window.

    ``acc, gyr, mag`` are ``(T, S, 3)`` sensor-frame readings (any consistent units; gyr in rad/s);
    ``window`` is a slice or a ``(T,)`` boolean mask of samples where the body is still.
    """
    a, g, m = (np.asarray(v, dtype=np.float64) for v in (acc, gyr, mag))
    for name, v in (("acc", a), ("gyr", g), ("mag", m)):
        _check_tsc(name, v)
    if not (a.shape == g.shape == m.shape):
        raise InputError(f"acc, gyr, mag shapes differ: {a.shape}, {g.shape}, {m.shape}")
    aw, gw, mw = _window(a, window), _window(g, window), _window(m, window)
    acc_norm = np.linalg.norm(aw, axis=-1).mean(axis=0)
    mag_norm = np.linalg.norm(mw, axis=-1).mean(axis=0)
    if np.any(acc_norm <= 0) or np.any(mag_norm <= 0):
        raise InputError("accelerometer or magnetometer magnitude is zero in the calibration window")
    return StaticCalibration(acc_norm=acc_norm, gyr_bias=gw.mean(axis=0), mag_norm=mag_norm)


def apply_calibration(
    acc: ArrayLike, gyr: ArrayLike, mag: ArrayLike, calib: StaticCalibration
) -> tuple[Array, Array, Array]:
    """Apply a :class:`StaticCalibration` to ``(T, S, 3)`` readings.

    Returns ``(acc / acc_norm, gyr - gyr_bias, mag / mag_norm)``: acc in g, gyr in rad/s, mag normalised.
    """
    a, g, m = (np.asarray(v, dtype=np.float64) for v in (acc, gyr, mag))
    S = calib.gyr_bias.shape[0]
    for name, v in (("acc", a), ("gyr", g), ("mag", m)):
        if v.ndim != 3 or v.shape[1:] != (S, 3):
            raise InputError(f"{name} must be (T, {S}, 3) to match the calibration, got shape {v.shape}")
    return a / calib.acc_norm[:, None], g - calib.gyr_bias, m / calib.mag_norm[:, None]


def apply_affine_calibration(x: ArrayLike, gain: ArrayLike, offset: ArrayLike) -> Array:
    """Undo an affine sensor model ``x_meas = gain @ x_true + offset`` (offline bias/scale calibration).

    ``x`` is ``(T, S, 3)``, ``gain`` ``(S, 3, 3)`` (scale factors on the diagonal, misalignment/soft iron off it),
    ``offset`` ``(S, 3)`` (bias / hard iron), in the units of ``x``. Returns ``gain⁻¹ (x − offset)``.
    """
    v = np.asarray(x, dtype=np.float64)
    g = np.asarray(gain, dtype=np.float64)
    b = np.asarray(offset, dtype=np.float64)
    if v.ndim != 3 or v.shape[-1] != 3 or g.shape != (v.shape[1], 3, 3) or b.shape != (v.shape[1], 3):
        raise InputError(f"need x (T, S, 3), gain (S, 3, 3), offset (S, 3); got {v.shape}, {g.shape}, {b.shape}")
    return np.einsum("sij,tsj->tsi", np.linalg.inv(g), v - b)


# --------------------------------------------------------------------------------------------------
# sensor-to-segment


def npose(segments: Sequence[str]) -> Array:
    """Global segment orientations ``(S, 4)`` in the N-pose, relative to the T-pose (identity).

    The arms hang down: right-arm segments (upper arm, forearm, hand) are rotated +π/2 about x,
    left-arm segments -π/2 about x; trunk, head, shoulders and legs stay identity (heading north).
    """
    q = rot.identity((len(segments),))
    ex = np.array([1.0, 0.0, 0.0])
    for i, name in enumerate(segments):
        n = name.lower()
        if not any(w in n for w in ("upper_arm", "forearm", "hand")):
            continue
        if n.startswith("right") or n.startswith("r_"):
            q[i] = rot.from_axis_angle(ex, np.pi / 2)
        elif n.startswith("left") or n.startswith("l_"):
            q[i] = rot.from_axis_angle(ex, -np.pi / 2)
    return q


def static_s2s(acc_window_mean: ArrayLike, manual: ArrayLike | None = None, pose: ArrayLike | None = None) -> Array:
    """Sensor-to-segment quaternions ``(S, 4)`` from gravity in a static pose (the paper's "static" method).

    ``acc_window_mean`` ``(S, 3)``: mean sensor-frame specific force in the static window (any unit).
    ``manual`` ``(S, 4)``: the nominal sensor-to-segment rotation of the placement (default identity); it is
    kept and only corrected in pitch/roll so that gravity lines up. ``pose`` ``(S, 4)``: the known global
    segment orientations during the window, T-pose relative (e.g. :func:`npose`; default identity).
    The heading of the placement cannot be seen by gravity, so a yaw error of ``manual`` stays.
    Returns ``s2s`` with ``v_seg = s2s ⊗ v_sensor ⊗ s2s*``.
    """
    a = np.asarray(acc_window_mean, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 3:
        raise InputError(f"acc_window_mean must be (S, 3), got shape {a.shape}")
    S = a.shape[0]
    M = rot.identity((S,)) if manual is None else rot.normalize(manual)
    P = rot.identity((S,)) if pose is None else rot.normalize(pose)
    for name, v in (("manual", M), ("pose", P)):
        if v.shape != (S, 4):
            raise InputError(f"{name} must be (S, 4) = ({S}, 4), got shape {v.shape}")
    # Gravity in the manually aligned frame, then the zero-yaw tilt that brings it to world up;
    # finally express the result in the T-pose segment frame: s2s = pose* ⊗ tilt ⊗ manual.
    tilt = rot.from_acc(rot.rotate(M, a))
    return rot.normalize(rot.multiply(rot.conjugate(P), rot.multiply(tilt, M)))


def apply_s2s(vectors: ArrayLike, s2s: ArrayLike) -> Array:
    """Rotate sensor-frame vectors ``(T, S, 3)`` into the segment frame with ``s2s`` ``(S, 4)``."""
    v = np.asarray(vectors, dtype=np.float64)
    q = np.asarray(s2s, dtype=np.float64)
    if v.ndim != 3 or v.shape[-1] != 3 or q.shape != (v.shape[1], 4):
        raise InputError(f"need vectors (T, S, 3) and s2s (S, 4); got {v.shape} and {q.shape}")
    return rot.rotate(q[None], v)


def trim_calibration(n_samples: int, fs: float, seconds: float = 5.0) -> slice:
    """Slice dropping the first ``seconds`` (s) of N-pose from a trial of ``n_samples`` at ``fs`` Hz."""
    n = int(round(seconds * fs))
    if n < 0:
        raise InputError(f"seconds must be >= 0, got {seconds}")
    if n >= n_samples:
        raise InputError(
            f"trial of {n_samples} samples at {fs} Hz is not longer than the {seconds} s calibration window"
        )
    return slice(n, n_samples)
