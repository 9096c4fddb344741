"""Orientation error metrics (float64 numpy reference; torch losses must agree with these).

All functions take quaternions ``(..., 4)`` in ``(w, x, y, z)`` order rotating segment to world (NWU world).
Inputs are normalised first. Angles are in radians unless ``degrees=True``. NaN in either input gives NaN
in the output for that element (summaries skip and count those).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from imubench import rotations as rot
from imubench.rotations_numba import qmul

Array = NDArray[np.float64]


def _as_quat(q: ArrayLike) -> Array:
    q = np.asarray(q, dtype=np.float64)
    if q.shape[-1:] != (4,):
        raise ValueError(f"expected quaternions with last axis 4 (w, x, y, z), got shape {q.shape}")
    return q


def _unit(q: ArrayLike) -> Array:
    q = _as_quat(q)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return q / n


# One kernel evaluates the numpy formulas of :func:`qad` and :func:`heading_inclination` per sample (inputs
# normalised once for both), with numpy's operation order (norms summed w, x, y, z in turn; no fused multiply-add),
# so its outputs are bit-identical to the array expressions; the arctangents stay in numpy (its vectorised atan2).


@njit(cache=True, inline="always", error_model="numpy")
def unit4(w: float, x: float, y: float, z: float) -> tuple[float, float, float, float]:
    """A quaternion's components divided by its norm (numba, inlined; NaN for a zero or NaN quaternion)."""
    n = math.sqrt(w * w + x * x + y * y + z * z)  # NaN for NaN input, 0/0 = NaN for a zero quaternion
    return w / n, x / n, y / n, z / n


@njit(cache=True, inline="always", error_model="numpy")
def qad_terms(pw: float, px: float, py: float, pz: float,
              qw: float, qx: float, qy: float, qz: float) -> tuple[float, float]:  # fmt: skip
    """``(|p − q̃|, |p + q̃|)`` of unit quaternions ``p``, ``q`` (w, x, y, z), ``q̃ = ±q`` sign-aligned to ``p``:
    their QAD is ``4·atan2`` of the pair, exact near 0 and π. The one QAD core of the scorer and the env."""
    s = -1.0 if pw * qw + px * qx + py * qy + pz * qz < 0 else 1.0
    dw, dx, dy, dz = pw - qw * s, px - qx * s, py - qy * s, pz - qz * s
    sw, sx, sy, sz = pw + qw * s, px + qx * s, py + qy * s, pz + qz * s
    return math.sqrt(dw * dw + dx * dx + dy * dy + dz * dz), math.sqrt(sw * sw + sx * sx + sy * sy + sz * sz)


@njit(cache=True, error_model="numpy")
def _error_terms(a, b, want_qad, want_split, out):  # pragma: no cover - compiled
    """The atan2 arguments of the errors of ``(N, 4)`` ``a`` against ``b``, both normalised, into ``out`` ``(7, N)``.

    ``want_qad``: rows 0-1 ``|â − b̂|, |â + b̂|`` with ``b̂`` sign-aligned to ``â`` (:func:`qad`). ``want_split``:
    rows 2-6 ``√(x² + y² + z²), |z|, |w|, √(x² + y²), √(w² + z²)`` of ``|e|`` elementwise, ``e = â ⊗ b̂*``
    (:func:`heading_inclination`).
    """
    for i in range(a.shape[0]):
        pw, px, py, pz = unit4(a[i, 0], a[i, 1], a[i, 2], a[i, 3])
        qw, qx, qy, qz = unit4(b[i, 0], b[i, 1], b[i, 2], b[i, 3])
        if want_qad:
            out[0, i], out[1, i] = qad_terms(pw, px, py, pz, qw, qx, qy, qz)
        if want_split:
            w, x, y, z = qmul(pw, px, py, pz, qw, -qx, -qy, -qz)  # â ⊗ b̂*
            w, x, y, z = abs(w), abs(x), abs(y), abs(z)
            out[2, i] = math.sqrt(x * x + y * y + z * z)
            out[3, i] = z
            out[4, i] = w
            out[5, i] = math.sqrt(x * x + y * y)
            out[6, i] = math.sqrt(w * w + z * z)


def _errors(q_est: ArrayLike, q_ref: ArrayLike, degrees: bool, want_qad: bool, want_split: bool) -> list[Array]:
    """``[qad]``, ``[total, heading, inclination]`` or all four (see :func:`orientation_errors`)."""
    a, b = np.broadcast_arrays(_as_quat(q_est), _as_quat(q_ref))
    shape = a.shape[:-1]
    terms = np.empty((7, int(np.prod(shape, dtype=np.int64))))
    _error_terms(np.ascontiguousarray(a.reshape(-1, 4)), np.ascontiguousarray(b.reshape(-1, 4)), want_qad, want_split,
                 terms)  # fmt: skip
    d, s, xyz, z, w, xy, wz = (t.reshape(shape) for t in terms)
    angles = [4.0 * np.arctan2(d, s)] if want_qad else []
    if want_split:
        angles += [2.0 * np.arctan2(xyz, w), 2.0 * np.arctan2(z, w), 2.0 * np.arctan2(xy, wz)]
    return [np.degrees(x) for x in angles] if degrees else angles


def qad(q_est: ArrayLike, q_ref: ArrayLike, degrees: bool = False) -> Array:
    """Quaternion angle distance ``2·arccos|⟨q_est, q_ref⟩|`` elementwise over leading dimensions.

    Range ``[0, π]`` (``[0, 180]`` in degrees); invariant to ``q → −q``. Computed as
    ``4·atan2(|a − b|, |a + b|)`` with ``b`` sign-aligned to ``a``, which is exact near 0 and π where
    the arccos form loses precision.
    """
    return _errors(q_est, q_ref, degrees, True, False)[0]


def error_quaternion(q_est: ArrayLike, q_ref: ArrayLike) -> Array:
    """World-frame error ``e = q_est ⊗ q_ref⁻¹`` (BROAD's definition), inputs normalised."""
    return rot.multiply(_unit(q_est), rot.conjugate(_unit(q_ref)))


def heading_inclination(q_est: ArrayLike, q_ref: ArrayLike, degrees: bool = False) -> tuple[Array, Array, Array]:
    """BROAD's split of the error into ``(total, heading, inclination)`` for a z-up world.

    With ``e = q_est ⊗ q_ref⁻¹``: total ``2·arccos|e_w|``, heading ``2·atan|e_z / e_w|``,
    inclination ``2·arccos√(e_w² + e_z²)``. Evaluated in atan2 form for precision. A rotation of the
    world frame about z (ENU vs NWU) leaves all three unchanged.
    """
    total, head, incl = _errors(q_est, q_ref, degrees, False, True)
    return total, head, incl


def orientation_errors(q_est: ArrayLike, q_ref: ArrayLike, degrees: bool = False) -> tuple[Array, Array, Array, Array]:
    """``(qad, total, heading, inclination)``: :func:`qad` and :func:`heading_inclination` of the same inputs in
    one pass (each quaternion normalised once); the same values as the two calls."""
    err, total, head, incl = _errors(q_est, q_ref, degrees, True, True)
    return err, total, head, incl


def relative_to_root(q: ArrayLike, root: int = 0) -> Array:
    """Express every segment relative to the root segment: ``q_root⁻¹ ⊗ q_s``; ``q`` is ``(..., S, 4)``."""
    q = _unit(q)
    return rot.multiply(rot.conjugate(q[..., root, :][..., None, :]), q)


def rel_qad(q_est: ArrayLike, q_ref: ArrayLike, root: int = 0, degrees: bool = False) -> Array:
    """RelQAD: QAD after expressing both poses ``(..., S, 4)`` relative to segment ``root``."""
    return qad(relative_to_root(q_est, root), relative_to_root(q_ref, root), degrees=degrees)


def rms(x: ArrayLike, mask: ArrayLike | None = None, axis: int | tuple[int, ...] | None = None) -> Array:
    """Root mean square skipping NaN; ``mask`` (broadcastable boolean) selects the samples used."""
    x = np.asarray(x, dtype=np.float64)
    x2 = x * x
    keep = ~np.isnan(x2)
    if mask is not None:
        keep &= np.broadcast_to(np.asarray(mask, dtype=bool), x.shape)
    # np.nanmean's sum and count, without its copies (an empty group gives 0/0 = NaN)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.sqrt(np.where(keep, x2, 0.0).sum(axis=axis) / keep.sum(axis=axis))


class quiet_nan:
    """Silence numpy's 'mean of empty slice' warning: an all-NaN group is reported as NaN on purpose."""

    def __enter__(self) -> None:
        import warnings

        self._ctx = warnings.catch_warnings()
        self._ctx.__enter__()
        warnings.simplefilter("ignore", RuntimeWarning)

    def __exit__(self, *exc: object) -> None:
        self._ctx.__exit__(*exc)


@dataclass
class PooledStats:
    """Streaming mean/std of QAD (degrees) pooled over every sample and segment, plus per-segment values.

    Add one ``(T, S)`` error array per trial; NaN entries are skipped and counted. Per-segment medians and
    95th percentiles need the samples, so they are kept (float32 with their finite mask, a few MB for a whole
    split) and split by segment only when :meth:`per_segment` asks.
    """

    n_segments: int
    count: int = 0
    _mean: float = 0.0
    _m2: float = 0.0  # sum of squared deviations from the mean (Chan's parallel update: no cancellation)
    total_sq: float = 0.0
    n_nan: int = 0
    _samples: list[tuple[NDArray[np.float32], NDArray[np.bool_]]] = field(default_factory=list)

    def add(self, err_deg: ArrayLike) -> None:
        """Accumulate a ``(T, S)`` array of per-sample, per-segment errors in degrees."""
        e = np.asarray(err_deg, dtype=np.float64)
        if e.ndim != 2 or e.shape[1] != self.n_segments:
            raise ValueError(f"expected errors of shape (T, {self.n_segments}), got {e.shape}")
        valid = np.isfinite(e)
        self.n_nan += int(e.size - valid.sum())
        v = e[valid]
        if v.size:
            n_b = v.size
            mean_b = float(v.mean())
            m2_b = float(((v - mean_b) ** 2).sum())
            n = self.count + n_b
            delta = mean_b - self._mean
            self._mean += delta * n_b / n
            self._m2 += m2_b + delta * delta * self.count * n_b / n
            self.count = n
            self.total_sq += float((v * v).sum())
        self._samples.append((e.astype(np.float32), valid))

    @property
    def mean(self) -> float:
        return self._mean if self.count else float("nan")

    @property
    def std(self) -> float:
        """Population standard deviation (ddof 0), as numpy's ``nanstd`` in the paper's analysis."""
        return float(np.sqrt(self._m2 / self.count)) if self.count else float("nan")

    @property
    def rmse(self) -> float:
        return float(np.sqrt(self.total_sq / self.count)) if self.count else float("nan")

    def per_segment(self, names: list[str] | tuple[str, ...]) -> list[dict[str, Any]]:
        """Per-segment mean, median and 95th percentile (degrees), one dict per segment."""
        rows = []
        for name, s in zip(names, range(self.n_segments), strict=True):
            v = np.concatenate([e[:, s][valid[:, s]] for e, valid in self._samples] or [np.empty(0, np.float32)])
            rows.append(
                {
                    "segment": name,
                    "qad_mean_deg": float(v.mean()) if v.size else float("nan"),
                    "qad_median_deg": float(np.median(v)) if v.size else float("nan"),
                    "qad_p95_deg": float(np.percentile(v, 95)) if v.size else float("nan"),
                }
            )
        return rows


def summarize(
    q_est: ArrayLike,
    q_ref: ArrayLike,
    mask: ArrayLike | None = None,
    segments: list[str] | tuple[str, ...] | None = None,
) -> dict[str, Any]:
    """Summary of one trial's errors, in degrees.

    ``q_est`` and ``q_ref`` are ``(T, S, 4)``; ``mask`` is an optional ``(T,)`` boolean motion mask.
    QAD mean/std/median/p95 are pooled over every valid sample and segment (the paper's figure);
    ``rmse_*`` (total, heading, inclination) are RMS over the masked samples, as BROAD defines them.
    Samples whose reference is NaN are skipped and counted in ``n_nan``.
    """
    q_est = np.asarray(q_est, dtype=np.float64)
    q_ref = np.asarray(q_ref, dtype=np.float64)
    if q_est.shape != q_ref.shape or q_est.ndim != 3:
        raise ValueError(f"expected matching (T, S, 4) arrays, got {q_est.shape} and {q_ref.shape}")
    t, s, _ = q_ref.shape
    names = list(segments) if segments is not None else [f"s{i}" for i in range(s)]
    err = qad(q_est, q_ref, degrees=True)
    total, head, incl = heading_inclination(q_est, q_ref, degrees=True)
    m = np.ones(t, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
    if m.shape != (t,):
        raise ValueError(f"mask must have shape ({t},), got {m.shape}")
    pooled = PooledStats(n_segments=s)
    pooled.add(err)
    valid = err[np.isfinite(err)]
    return {
        "n_samples": t,
        "n_nan": pooled.n_nan,
        "qad_mean_deg": pooled.mean,
        "qad_std_deg": pooled.std,
        "qad_median_deg": float(np.median(valid)) if valid.size else float("nan"),
        "qad_p95_deg": float(np.percentile(valid, 95)) if valid.size else float("nan"),
        "rmse_total_deg": float(rms(total, m[:, None])),
        "rmse_heading_deg": float(rms(head, m[:, None])),
        "rmse_inclination_deg": float(rms(incl, m[:, None])),
        "per_segment": pooled.per_segment(names),
    }
