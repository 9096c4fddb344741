"""Orientation error metrics (float64 numpy reference; torch losses must agree with these).

All functions take quaternions ``(..., 4)`` in ``(w, x, y, z)`` order rotating segment to world (NWU world).
Inputs are normalised first. Angles are in radians unless ``degrees=True``. NaN in either input gives NaN
in the output for that element (summaries skip and count those).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imubench import rotations as rot

Array = NDArray[np.float64]


def _unit(q: ArrayLike) -> Array:
    q = np.asarray(q, dtype=np.float64)
    if q.shape[-1:] != (4,):
        raise ValueError(f"expected quaternions with last axis 4 (w, x, y, z), got shape {q.shape}")
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return q / n


def qad(q_est: ArrayLike, q_ref: ArrayLike, degrees: bool = False) -> Array:
    """Quaternion angle distance ``2·arccos|⟨q_est, q_ref⟩|`` elementwise over leading dimensions.

    Range ``[0, π]`` (``[0, 180]`` in degrees); invariant to ``q → −q``. Computed as
    ``4·atan2(|a − b|, |a + b|)`` with ``b`` sign-aligned to ``a``, which is exact near 0 and π where
    the arccos form loses precision.
    """
    a, b = np.broadcast_arrays(_unit(q_est), _unit(q_ref))
    sign = np.where(np.sum(a * b, axis=-1, keepdims=True) < 0, -1.0, 1.0)
    b = b * sign
    angle = 4.0 * np.arctan2(np.linalg.norm(a - b, axis=-1), np.linalg.norm(a + b, axis=-1))
    return np.degrees(angle) if degrees else angle


def error_quaternion(q_est: ArrayLike, q_ref: ArrayLike) -> Array:
    """World-frame error ``e = q_est ⊗ q_ref⁻¹`` (BROAD's definition), inputs normalised."""
    return rot.multiply(_unit(q_est), rot.conjugate(_unit(q_ref)))


def heading_inclination(
    q_est: ArrayLike, q_ref: ArrayLike, degrees: bool = False
) -> tuple[Array, Array, Array]:
    """BROAD's split of the error into ``(total, heading, inclination)`` for a z-up world.

    With ``e = q_est ⊗ q_ref⁻¹``: total ``2·arccos|e_w|``, heading ``2·atan|e_z / e_w|``,
    inclination ``2·arccos√(e_w² + e_z²)``. Evaluated in atan2 form for precision. A rotation of the
    world frame about z (ENU vs NWU) leaves all three unchanged.
    """
    e = error_quaternion(q_est, q_ref)
    w, x, y, z = np.abs(np.moveaxis(e, -1, 0))
    total = 2.0 * np.arctan2(np.sqrt(x * x + y * y + z * z), w)
    head = 2.0 * np.arctan2(z, w)
    incl = 2.0 * np.arctan2(np.sqrt(x * x + y * y), np.sqrt(w * w + z * z))
    if degrees:
        return np.degrees(total), np.degrees(head), np.degrees(incl)
    return total, head, incl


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
    if mask is not None:
        x = np.where(np.broadcast_to(np.asarray(mask, dtype=bool), x.shape), x, np.nan)
    with np.errstate(invalid="ignore"), _quiet_nan():
        return np.sqrt(np.nanmean(x * x, axis=axis))


class _quiet_nan:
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
    95th percentiles need the samples, so they are kept (float32, a few MB for a whole split).
    """

    n_segments: int
    count: int = 0
    _mean: float = 0.0
    _m2: float = 0.0  # sum of squared deviations from the mean (Chan's parallel update: no cancellation)
    total_sq: float = 0.0
    n_nan: int = 0
    _per_segment: list[list[NDArray[np.float32]]] = field(default_factory=list)

    def __post_init__(self) -> None:
        self._per_segment = [[] for _ in range(self.n_segments)]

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
        for s in range(self.n_segments):
            col = e[:, s]
            self._per_segment[s].append(col[np.isfinite(col)].astype(np.float32))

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
        for name, chunks in zip(names, self._per_segment, strict=True):
            v = np.concatenate(chunks) if chunks else np.empty(0, np.float32)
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
