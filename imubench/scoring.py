"""The one scorer: the constants that say what a valid estimate is, and the accumulator of QAD statistics.

The env (per step), ``evaluate`` (the harness) and ``submit`` all score through this module, so a score
never depends on the path that produced it. Quaternions are ``(w, x, y, z)`` rotating segment -> NWU
world; estimates are scored at their float32 storage precision (cast first), so the same estimates give
bit-identical scores from memory, from the harness's file or from a hand-written float64 file.

Metric rules: ``summary.qad_mean_deg/qad_std_deg/qad_rmse_deg`` are pooled over every valid sample and
segment of the split (the paper's figure). ``rmse_*`` are per trial, RMS over the trial's motion mask
(all samples when it has none, BROAD's definition); ``summary.rmse_total_deg/heading_rmse_deg/
inclination_rmse_deg`` are their mean over trials. Reference samples that are NaN are skipped.

Heading-aligned QAD (:func:`fit_yaw`, :func:`yaw_aligned_errors`): per trial, one rotation about the world
vertical (NWU z) is applied to every estimate of every segment, ``q_z(ψ) ⊗ q_est``, with ψ fitted to the
reference in closed form (least squares on ``sin²(QAD/2)``), then QAD as above. It removes the one error a
6D (no magnetometer) estimator cannot avoid, an arbitrary constant heading, and nothing else. ``summary.
qad_aligned_mean_deg/qad_aligned_std_deg/qad_aligned_rmse_deg`` are pooled like the headline, ``per_trial[].
qad_aligned_mean_deg`` and ``aligned_yaw_deg`` (ψ, degrees) per trial. Never above the unaligned QAD.

Position rules (segment sets with a kinematic model, :mod:`imubench.body.kinematics`): both poses go through the
same model with its default lengths and the root (pelvis) at the origin; ``summary.pos_*_cm`` are pooled over
every valid sample and non-root keypoint of the split (the root is 0 by construction), ``per_trial[].pos_mean_cm``
over the trial's samples and keypoints, ``per_keypoint`` over the split's samples, all in centimetres.
"""

from __future__ import annotations

import functools
import hashlib
import math
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from imubench import metrics
from imubench import rotations as rot
from imubench.body import kinematics
from imubench.errors import ProblemsError
from imubench.memo import BytesBoundedCache
from imubench.rotations_numba import qmul

#: Storage precision of estimates: they are cast to it before scoring.
PREDICTIONS_DTYPE = np.float32
#: Quaternions shorter than this carry no orientation and are refused (env action, harness job, submission).
ZERO_NORM = 1e-6


class PredictionsError(ProblemsError):
    """Predictions cannot be scored; ``problems`` lists every problem found (not just the first)."""

    def __init__(self, problems: list[str], source: str = "predictions"):
        super().__init__(problems, source)

    def format(self) -> str:
        lines = "\n".join(f"  - {p}" for p in self.problems)
        return f"{self.source}: {len(self.problems)} problem(s):\n{lines}"


def first_bad_sample(mask: NDArray[np.bool_]) -> str:
    """``"sample K, segment S"``: where the first ``True`` of a ``(T, S, ...)`` mask is (time first), for messages
    that name the first bad estimate (the scorer, the conformance checks)."""
    k, s = np.argwhere(mask)[0][:2]
    return f"sample {k}, segment {s}"


@njit(cache=True)
def _quaternion_flags(a, out):  # pragma: no cover - compiled
    """Per row of ``(N, 4)`` float32 quaternions ``a``: ``out`` 1 where a component is NaN/inf, 2 where the norm
    (in float64) is below :data:`ZERO_NORM`, else 0."""
    for i in range(a.shape[0]):
        w, x, y, z = np.float64(a[i, 0]), np.float64(a[i, 1]), np.float64(a[i, 2]), np.float64(a[i, 3])
        if not (np.isfinite(w) and np.isfinite(x) and np.isfinite(y) and np.isfinite(z)):
            out[i] = 1
        elif math.sqrt(w * w + x * x + y * y + z * z) < ZERO_NORM:
            out[i] = 2
        else:
            out[i] = 0


def quaternion_problems(tid: str, arr: Any, shape: tuple[int, ...]) -> list[str]:
    """Problems of one trial's estimates ``arr`` against the expected ``(T, S, 4)`` ``shape``: dtype, shape,
    NaN/inf and zero-norm (< :data:`ZERO_NORM` at float32 precision) quaternions; empty when valid."""
    a = np.asarray(arr)
    if a.dtype.kind not in "fiu":
        return [f"trial {tid!r}: dtype {a.dtype} is not numeric (expected float quaternions)"]
    if a.shape != shape:
        return [f"trial {tid!r}: shape {a.shape}, expected {shape} (T, S, 4 = w, x, y, z)"]
    problems = []
    flags = np.empty(a.shape[:-1], np.int8)
    _quaternion_flags(np.ascontiguousarray(a, dtype=PREDICTIONS_DTYPE).reshape(-1, 4), flags.reshape(-1))
    bad = flags == 1
    if bad.any():
        problems.append(
            f"trial {tid!r}: {int(bad.sum())} quaternion(s) with NaN/inf (first at {first_bad_sample(bad)})"
        )
    zero = flags == 2
    if zero.any():
        problems.append(f"trial {tid!r}: {int(zero.sum())} zero-norm quaternion(s) (first at {first_bad_sample(zero)})")
    return problems


def _quantiles(v: NDArray[Any], q: float | list[float]) -> tuple[Any, Any]:
    """``(np.median(v), np.percentile(v, q))`` of a finite, non-empty 1-D array the caller owns (reordered here),
    ``q`` a percentile (a Python number) or a list of them: numpy's values, several times faster.

    Each value interpolates the two order statistics either side of its index. They are found by selecting one
    index at a time, from the highest down, on the prefix still holding the smallest values (a single-index
    partition is numpy's vectorised selection; one at several indexes is not), the upper neighbour as the minimum
    of what lies above. numpy then interpolates them itself: ``np.median`` / ``np.quantile`` of those two values
    evaluate what the calls on the whole array do (same index arithmetic, same dtype rules).
    """
    n = v.size
    qs = [q] if np.isscalar(q) else list(q)
    virtual = [(n - 1) * np.true_divide(p, 100) for p in qs]  # numpy's linear method
    below = [min(int(vi), n - 1) for vi in virtual]
    pairs = {}
    end = n  # v[:end] holds the `end` smallest values
    for k in sorted({*below, (n - 1) // 2}, reverse=True):
        v[:end].partition(k)
        pairs[k] = np.array([v[k], v[k + 1 : end + 1].min() if k + 1 < n else v[k]], dtype=v.dtype)
        end = k
    median = np.median(pairs[(n - 1) // 2][: 2 - n % 2])
    # numpy's weak typing: a Python-number q keeps a float32 array's precision, a list of them computes in float64
    weights = [float(vi - k) if np.isscalar(q) else np.float64(vi - k) for vi, k in zip(virtual, below, strict=True)]
    values = [np.quantile(pairs[k], g) for k, g in zip(below, weights, strict=True)]
    return median, values[0] if np.isscalar(q) else values


def pooled_summary(err_deg: ArrayLike, mask: ArrayLike | None = None) -> dict[str, Any]:
    """Pooled QAD statistics of a ``(T, S)`` error array in degrees (NaN = no reference, skipped and counted):
    ``n_nan, qad_mean_deg, qad_std_deg, qad_rmse_deg, qad_median_deg, qad_p95_deg``; ``rmse_total_deg`` over
    the ``(T,)`` motion ``mask`` (all samples when None). The env's episode summary uses it as is."""
    err = np.asarray(err_deg, dtype=np.float64)
    pooled = metrics.PooledStats(n_segments=err.shape[1])
    pooled.add(err)
    v = err[np.isfinite(err)]
    median, p95 = _quantiles(v, 95) if v.size else (float("nan"),) * 2
    m = np.ones(err.shape[0], bool) if mask is None else np.asarray(mask, bool)
    nan = float("nan")
    return {
        "n_nan": pooled.n_nan, "qad_mean_deg": pooled.mean, "qad_std_deg": pooled.std, "qad_rmse_deg": pooled.rmse,
        "qad_median_deg": float(median), "qad_p95_deg": float(p95),
        "rmse_total_deg": float(metrics.rms(err, m[:, None])) if err.shape[0] else nan,
    }  # fmt: skip


class SplitScorer:
    """Accumulates trial after trial into the ``{summary, per_trial, per_segment}`` block of a result.

    Each trial's heading and inclination errors are computed once and feed both the per-trial RMSE and the
    per-segment split.
    """

    def __init__(self, segments: tuple[str, ...]):
        self.segments = tuple(segments)
        s = len(self.segments)
        self.pooled = metrics.PooledStats(n_segments=s)
        self.errors: list[NDArray[np.float64]] = []  # (S, T) per trial (by segment), for the percentiles
        self.per_trial: list[dict[str, Any]] = []
        self.split_sq = np.zeros((3, s))  # Σ heading², Σ inclination², count, over the motion masks
        self.aligned_pooled = metrics.PooledStats(n_segments=s)  # heading-aligned QAD (one yaw per trial)
        self.n_samples = 0
        try:
            self.skeleton: kinematics.Skeleton | None = kinematics.skeleton_for(self.segments)
        except kinematics.KinematicsError:
            self.skeleton = None  # e.g. a single IMU: no pose, so no position error
        if self.skeleton is not None:
            self.keypoints = kinematics.scored_keypoints(self.skeleton)
            self.pos_pooled = metrics.PooledStats(n_segments=len(self.keypoints))
            self.pos_errors: list[NDArray[np.float32]] = []  # (K-1, T) per trial (by keypoint), for the percentiles
        self.joints = joints_of(self.segments)
        if self.joints:
            self.joint_pooled = metrics.PooledStats(n_segments=len(self.joints))
            self.joint_errors: list[NDArray[np.float64]] = []  # (J, T) per trial (by joint)

    def add(self, trial: Any, q: ArrayLike, ref_positions: ArrayLike | None = None) -> dict[str, Any]:
        """Score one trial's ``(T, S, 4)`` estimates against ``trial.quat``; returns its per-trial row.
        ``ref_positions``: the reference's keypoints (:func:`kinematics.forward_kinematics`), if already known."""
        q = np.asarray(q, dtype=PREDICTIONS_DTYPE).astype(np.float64)
        ref = np.asarray(trial.quat, dtype=np.float64)
        t = ref.shape[0]
        err, total, head, incl = metrics.orientation_errors(q, ref, degrees=True)
        mask = np.ones(t, bool) if trial.mask is None else np.asarray(trial.mask, bool)
        self.pooled.add(err)
        self.errors.append(err.T)
        use = np.isfinite(head) & mask[:, None]
        self.split_sq += [np.where(use, head * head, 0.0).sum(0), np.where(use, incl * incl, 0.0).sum(0), use.sum(0)]
        self.n_samples += t
        s = pooled_summary(err)
        aligned, yaw = yaw_aligned_errors(q, ref, err)
        self.aligned_pooled.add(aligned)
        finite = np.isfinite(aligned)
        seg_n = np.isfinite(err).sum(axis=0)
        with np.errstate(invalid="ignore"):
            seg_mean = np.where(np.isfinite(err), err, 0.0).sum(axis=0) / seg_n
        row = {
            "trial": trial.id, "subject": trial.subject, "sequence": trial.sequence,
            "n_samples": t, "n_nan": s["n_nan"],
            "qad_mean_deg": s["qad_mean_deg"], "qad_std_deg": s["qad_std_deg"],
            "qad_median_deg": s["qad_median_deg"], "qad_p95_deg": s["qad_p95_deg"],
            "rmse_total_deg": float(metrics.rms(total, mask[:, None])),
            "rmse_heading_deg": float(metrics.rms(head, mask[:, None])),
            "rmse_inclination_deg": float(metrics.rms(incl, mask[:, None])),
            "per_segment_qad_mean_deg": seg_mean.tolist(), "per_segment_n": seg_n.tolist(),
            "qad_aligned_mean_deg": float(aligned[finite].mean()) if finite.any() else float("nan"),
            "aligned_yaw_deg": math.degrees(yaw),
        }  # fmt: skip
        if self.skeleton is not None:
            perr = kinematics.keypoint_errors(q, ref, self.skeleton, ref_positions=ref_positions)[:, self.keypoints]
            self.pos_pooled.add(perr)
            self.pos_errors.append(perr.astype(np.float32).T)
            v = perr[np.isfinite(perr)]
            row["pos_mean_cm"] = float(v.mean()) if v.size else float("nan")
        if self.joints:
            jerr = joint_errors(q, ref, self.joints)
            self.joint_pooled.add(jerr)
            self.joint_errors.append(jerr.T)
            row["joint_qad_mean_deg"] = pooled_summary(jerr)["qad_mean_deg"]
        self.per_trial.append(row)
        return row

    def _joint_rows(self) -> tuple[dict[str, Any], list[dict[str, Any]]]:
        """Pooled joint-angle summary (degrees) and one row per parent→child joint; empty without a tree."""
        if not self.joints:
            return {}, []
        cols = _by_row(self.joint_errors, len(self.joints), np.float64)  # (J, N)
        rows = []
        for j, (parent, child) in enumerate(self.joints):
            v = cols[j][np.isfinite(cols[j])]
            mean = float(v.mean()) if v.size else float("nan")
            std = float(v.std()) if v.size else float("nan")
            median, p95 = _quantiles(v, 95) if v.size else (float("nan"),) * 2
            rows.append({"parent": self.segments[parent], "child": self.segments[child], "n": int(v.size),
                         "qad_mean_deg": mean, "qad_std_deg": std, "qad_median_deg": float(median),
                         "qad_p95_deg": float(p95)})  # fmt: skip
        p = self.joint_pooled
        return {"joint_qad_mean_deg": p.mean, "joint_qad_std_deg": p.std, "joint_qad_rmse_deg": p.rmse}, rows

    def _position(self) -> tuple[dict[str, Any], list[dict[str, Any]]]:
        """Pooled position summary (cm) and one row per non-root keypoint; empty without a kinematic model."""
        if self.skeleton is None:
            return {}, []
        p = self.pos_pooled
        cols = _by_row(self.pos_errors, len(self.keypoints), np.float32)  # (K-1, N)
        nan = float("nan")
        rows = []
        for j, k in enumerate(self.keypoints):
            v = cols[j][np.isfinite(cols[j])].astype(np.float64)
            mean = float(v.mean()) if v.size else nan  # before _quantiles reorders v
            median, p95 = _quantiles(v, 95) if v.size else (nan, nan)
            rows.append({"keypoint": self.skeleton.keypoints[k], "n": int(v.size), "pos_mean_cm": mean,
                         "pos_median_cm": float(median), "pos_p95_cm": float(p95)})  # fmt: skip
        median, p95 = _quantiles(cols[np.isfinite(cols)], 95) if p.count else (nan, nan)  # float32, as stored
        summary = {"pos_mean_cm": p.mean, "pos_std_cm": p.std, "pos_rmse_cm": p.rmse,
                   "pos_median_cm": float(median), "pos_p95_cm": float(p95)}  # fmt: skip
        return summary, rows

    def _segment_rows(self, cols: NDArray[np.float64]) -> list[dict[str, Any]]:
        """One row per segment from the split's errors by segment ``cols`` ``(S, N)``."""
        rows = []
        for s, name in enumerate(self.segments):
            v = cols[s][np.isfinite(cols[s])]
            if v.size == 0:
                rows.append({"segment": name, "n": 0})
                continue
            mean, std, vmax, rmse = float(v.mean()), float(v.std()), float(v.max()), float(np.sqrt(np.mean(v * v)))
            _, (p05, p25, p50, p75, p95) = _quantiles(v, [5, 25, 50, 75, 95])  # last: reorders v
            rows.append({
                "segment": name, "n": int(v.size), "qad_mean_deg": mean, "qad_std_deg": std,
                "qad_median_deg": float(p50), "qad_p05_deg": float(p05), "qad_q25_deg": float(p25),
                "qad_q75_deg": float(p75), "qad_p95_deg": float(p95), "qad_max_deg": vmax, "qad_rmse_deg": rmse,
            })  # fmt: skip
            if self.split_sq[2, s] > 0:
                rows[-1]["heading_rmse_deg"] = float(np.sqrt(self.split_sq[0, s] / self.split_sq[2, s]))
                rows[-1]["inclination_rmse_deg"] = float(np.sqrt(self.split_sq[1, s] / self.split_sq[2, s]))
        return rows

    def result(self) -> dict[str, Any]:
        """``{summary, per_trial, per_segment, per_keypoint}`` of every trial added (degrees; positions in cm)."""
        cols = _by_row(self.errors, len(self.segments), np.float64)  # (S, N)

        def trial_mean(key: str) -> float:
            vals = np.array([r[key] for r in self.per_trial], dtype=np.float64)
            return float(np.nanmean(vals)) if np.isfinite(vals).any() else float("nan")

        p = self.pooled
        median, p95 = _quantiles(cols[np.isfinite(cols)], 95) if p.count else (float("nan"),) * 2
        summary = {
            "qad_mean_deg": p.mean, "qad_std_deg": p.std, "qad_rmse_deg": p.rmse,
            "qad_median_deg": float(median), "qad_p95_deg": float(p95),
            "rmse_total_deg": trial_mean("rmse_total_deg"),
            "heading_rmse_deg": trial_mean("rmse_heading_deg"),
            "inclination_rmse_deg": trial_mean("rmse_inclination_deg"),
            "n_trials": len(self.per_trial), "n_samples": self.n_samples, "n_values": p.count, "n_nan": p.n_nan,
            "qad_aligned_mean_deg": self.aligned_pooled.mean, "qad_aligned_std_deg": self.aligned_pooled.std,
            "qad_aligned_rmse_deg": self.aligned_pooled.rmse,
        }  # fmt: skip
        pos_summary, per_keypoint = self._position()
        joint_summary, per_joint = self._joint_rows()
        return {"summary": {**summary, **pos_summary, **joint_summary}, "per_trial": self.per_trial,
                "per_segment": self._segment_rows(cols), "per_keypoint": per_keypoint,
                "per_joint": per_joint}  # fmt: skip


@njit(cache=True, error_model="numpy")
def _world_errors(e, r, out):  # pragma: no cover - compiled
    """``d = r̂ ⊗ ê*`` (the error in the world frame) of the rows of ``(N, 4)`` ``e``, ``r`` into ``out`` ``(N, 4)``;
    returns ``(Σ d_w², Σ d_w d_z, Σ d_z²)`` over the finite rows (NaN: no reference, skipped)."""
    aa = ab = bb = 0.0
    for i in range(e.shape[0]):
        ew, ex, ey, ez = metrics.unit4(e[i, 0], e[i, 1], e[i, 2], e[i, 3])
        rw, rx, ry, rz = metrics.unit4(r[i, 0], r[i, 1], r[i, 2], r[i, 3])
        dw, dx, dy, dz = qmul(rw, rx, ry, rz, ew, -ex, -ey, -ez)
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = dw, dx, dy, dz
        if math.isfinite(dw) and math.isfinite(dz):
            aa += dw * dw
            ab += dw * dz
            bb += dz * dz
    return aa, ab, bb


@njit(cache=True, error_model="numpy")
def _turned_qad(d, c, s, out):  # pragma: no cover - compiled
    """QAD (degrees) after turning the estimates by ``q_z = (c, 0, 0, s)``: the angle ``2·atan2(|v|, |w|)`` of each
    ``d ⊗ q_z*`` (``d`` from :func:`_world_errors`, rows of ``(N, 4)``) into ``out`` ``(N,)``, exact near 0 and
    π as :func:`metrics.qad`; returns the sum of the finite values."""
    total = 0.0
    for i in range(d.shape[0]):
        dw, dx, dy, dz = d[i, 0], d[i, 1], d[i, 2], d[i, 3]
        w, x, y, z = c * dw + s * dz, c * dx - s * dy, c * dy + s * dx, c * dz - s * dw
        out[i] = math.degrees(2.0 * math.atan2(math.sqrt(x * x + y * y + z * z), abs(w)))
        if math.isfinite(out[i]):
            total += out[i]
    return total


def _rows4(q: ArrayLike) -> NDArray[np.float64]:
    return np.ascontiguousarray(np.asarray(q, np.float64).reshape(-1, 4))


def fit_yaw(q_est: ArrayLike, q_ref: ArrayLike) -> float:
    """The yaw ψ (radians, in (-π, π]) about the world vertical (NWU z) that best aligns ``q_z(ψ) ⊗ q_est`` with
    ``q_ref``: both ``(..., 4)`` quaternions (w, x, y, z), segment -> world; pairs with a NaN are skipped.

    Closed form. With ``d = q_ref ⊗ q_est*`` (the error in the world frame) and ``q_z(ψ) = (cos ψ/2, 0, 0, sin
    ψ/2)``, ``⟨q_z(ψ) ⊗ q_est, q_ref⟩ = ⟨q_z(ψ), d⟩ = cos(ψ/2) d_w + sin(ψ/2) d_z``. Maximising the sum of its
    squares, i.e. minimising ``Σ sin²(QAD/2)`` (the chordal least squares of quaternion averaging, sign-free), is
    the principal eigenvector of the 2×2 matrix ``Σ [d_w, d_z]ᵀ[d_w, d_z]``: ``ψ = atan2(2 Σ d_w d_z, Σ d_w² −
    Σ d_z²)``. A pure heading offset ψ₀ of every estimate gives exactly ψ = −ψ₀; no data (or no preferred yaw)
    gives 0.
    """
    e = _rows4(q_est)
    aa, ab, bb = _world_errors(e, _rows4(q_ref), np.empty_like(e))
    return float(math.atan2(2.0 * ab, aa - bb))


def yaw_aligned_errors(q_est: ArrayLike, q_ref: ArrayLike,
                       err_deg: ArrayLike | None = None) -> tuple[NDArray[np.float64], float]:  # fmt: skip
    """Heading-aligned QAD ``(T, S)`` in degrees of ``(T, S, 4)`` estimates against the reference, and the yaw ψ
    (radians) applied: one rotation about the world vertical for the whole trial, ``q_z(ψ) ⊗ q_est``, ψ from
    :func:`fit_yaw`. ``err_deg``: the unaligned QAD ``(T, S)``, when already known.

    ψ minimises ``Σ sin²(QAD/2)``, not the mean QAD itself; where it would give a larger mean than no rotation (it
    can, when a few large errors dominate the squares) no rotation is applied, so the aligned mean QAD of a trial
    never exceeds the unaligned one.
    """
    est, ref = _rows4(q_est), _rows4(q_ref)
    shape = np.shape(q_est)[:-1]
    err = metrics.qad(q_est, q_ref, degrees=True) if err_deg is None else np.asarray(err_deg, np.float64)
    d = np.empty_like(est)
    aa, ab, bb = _world_errors(est, ref, d)
    yaw = float(math.atan2(2.0 * ab, aa - bb))
    if yaw == 0.0:
        return err, 0.0
    aligned = np.empty(est.shape[0])
    total = _turned_qad(d, math.cos(yaw / 2), math.sin(yaw / 2), aligned)
    if total > float(np.sum(err, where=np.isfinite(err))):
        return err, 0.0
    return aligned.reshape(shape), yaw


def joints_of(segments: tuple[str, ...]) -> list[tuple[int, int]]:
    """The ``(parent, child)`` segment indices of the kinematic tree of ``segments`` (the dataset's published
    segment adjacency, :func:`imubench.data.segments.find_segment_set`); empty for a set without a tree."""
    from imubench.data.segments import find_segment_set

    found = find_segment_set(segments)
    return [] if found is None else found.adjacency()


@njit(cache=True, error_model="numpy")
def _joint_terms(est, ref, parent, child, out):  # pragma: no cover - compiled
    """The QAD atan2 arguments (:func:`metrics.qad_terms`) of the relative orientations ``q_p* ⊗ q_c`` of
    ``(T, S, 4)`` ``est`` against ``ref`` for each joint ``(parent[j], child[j])`` into ``out`` ``(2, T·J)``.

    The same operations as ``metrics.qad(rot.multiply(rot.conjugate(est[:, parent]), est[:, child]), ...)``
    (the conjugate is an exact negation; products in :func:`qmul`'s order; both sides normalised by
    :func:`metrics.unit4`), so the errors are bit-identical to those array expressions without their copies."""
    n_j = parent.shape[0]
    for t in range(est.shape[0]):
        for j in range(n_j):
            p, c = parent[j], child[j]
            ew, ex, ey, ez = qmul(est[t, p, 0], -est[t, p, 1], -est[t, p, 2], -est[t, p, 3],
                                  est[t, c, 0], est[t, c, 1], est[t, c, 2], est[t, c, 3])  # fmt: skip
            rw, rx, ry, rz = qmul(ref[t, p, 0], -ref[t, p, 1], -ref[t, p, 2], -ref[t, p, 3],
                                  ref[t, c, 0], ref[t, c, 1], ref[t, c, 2], ref[t, c, 3])  # fmt: skip
            pw, px, py, pz = metrics.unit4(ew, ex, ey, ez)
            qw, qx, qy, qz = metrics.unit4(rw, rx, ry, rz)
            i = t * n_j + j
            out[0, i], out[1, i] = metrics.qad_terms(pw, px, py, pz, qw, qx, qy, qz)


def joint_errors(q_est: ArrayLike, q_ref: ArrayLike, joints: list[tuple[int, int]]) -> NDArray[np.float64]:
    """Joint-angle errors ``(T, J)`` in degrees: the QAD between estimated and reference relative orientations
    ``q_parent⁻¹ ⊗ q_child`` (w, x, y, z) of each ``(parent, child)`` joint of ``(T, S, 4)`` estimates and
    reference. A rotation shared by every segment (e.g. one heading offset of the whole body) cancels; an error
    of one segment shows only in its joints."""
    est = np.ascontiguousarray(q_est, dtype=np.float64)
    ref = np.ascontiguousarray(q_ref, dtype=np.float64)
    parent = np.array([p for p, _ in joints], dtype=np.int64)
    child = np.array([c for _, c in joints], dtype=np.int64)
    t = est.shape[0]
    terms = np.empty((2, t * len(joints)))
    _joint_terms(est, ref, parent, child, terms)
    d, s = (x.reshape(t, len(joints)) for x in terms)
    return np.degrees(4.0 * np.arctan2(d, s))


def _by_row(chunks: list[NDArray[Any]], rows: int, dtype: type) -> NDArray[Any]:
    """Per-trial ``(R, T)`` arrays (transposed views) side by side: ``(R, ΣT)`` in C order, each row contiguous."""
    out = np.empty((rows, sum(c.shape[1] for c in chunks)), dtype)
    return np.concatenate(chunks, axis=1, out=out) if chunks else out


#: Reference keypoints already computed, per (file, content hash, trial): a process that scores many estimators
#: on one split (the suite's scoring workers) puts each reference through the kinematic model once.
_REFERENCE_POSITIONS: BytesBoundedCache[NDArray[np.float64]] = BytesBoundedCache(256 * 2**20)


def _reference(dataset: Any, tid: str, skeleton: Any) -> tuple[Any, NDArray[np.float64] | None]:
    """The trial (shared, read-only, for a plain Dataset) and its reference keypoints ``(T, K, 3)`` (m) or None."""
    from imubench.data.dataset import Dataset

    if type(dataset) is not Dataset:  # a view (e.g. a perturbed copy) may not keep the file's reference
        trial = dataset.trial(tid)
        return trial, None if skeleton is None else kinematics.forward_kinematics(trial.quat, skeleton)
    trial = dataset.shared_trial(tid)
    if skeleton is None:
        return trial, None
    key = (str(dataset.path), str(dataset.sha256), tid)
    return trial, _REFERENCE_POSITIONS.get_or_make(key, lambda: kinematics.forward_kinematics(trial.quat, skeleton))


def identity_problems(meta_ds: Mapping[str, Any], meta_sp: Mapping[str, Any], dataset: Any,
                      split: str | None) -> list[str]:  # fmt: skip
    """Problems of a predictions file's declared dataset and split against the ``dataset`` scored on.

    A missing or null dataset hash is a problem: without it the predictions could be scored against any
    dataset of that name.
    """
    problems = []
    if meta_ds.get("name") != dataset.name:
        problems.append(f"predictions are for dataset {meta_ds.get('name')!r}, scored against {dataset.name!r}")
    sha = meta_ds.get("sha256")
    if not isinstance(sha, str) or not sha:
        problems.append(f"the predictions' dataset record has no sha256 (got {sha!r}); expected the content hash "
                        f"of the dataset they were made on, e.g. {dataset.sha256}")  # fmt: skip
    elif sha != dataset.sha256:
        problems.append(f"dataset hash mismatch: predictions were made on sha256 {sha}, "
                        f"the local {dataset.name!r} is {dataset.sha256}")  # fmt: skip
    if split is not None and meta_sp.get("name") not in (None, split):
        problems.append(f"predictions are for split {meta_sp.get('name')!r}, scored on {split!r}")
    return problems


@functools.cache
def scorer_sha256() -> str:
    """A hash of the scorer's code (this module, the metrics, the rotations and the kinematic model): a stored
    result is reused instead of scored again only when this very code scored it."""
    h = hashlib.sha256()
    for module in (sys.modules[__name__], metrics, rot, kinematics):
        h.update(Path(module.__file__ or "").read_bytes())
    return h.hexdigest()


def score_predictions(predictions: Any, dataset: Any, split: str | None = None) -> dict[str, Any]:
    """Score predictions against ``dataset``'s reference on ``split``: ``{summary, per_trial, per_segment,
    per_keypoint}`` (``per_keypoint`` is empty for a segment set without a kinematic model).

    ``predictions`` maps trial id -> ``(T, S, 4)`` quaternions (w, x, y, z, segment -> NWU world), or is a
    :class:`~imubench.results.Predictions` (anything with ``arrays``, ``dataset`` and ``split``) whose
    dataset identity and split are checked too. Every problem (dataset name or hash mismatch or absence,
    missing or extra trials, wrong shapes, NaN/inf or zero-norm quaternions) is collected and raised
    together as :class:`PredictionsError`. Angles are in degrees, positions in centimetres.
    """
    problems: list[str] = []
    if hasattr(predictions, "arrays") and hasattr(predictions, "dataset"):
        arrays: Mapping[str, ArrayLike] = predictions.arrays
        split = split or predictions.split.get("name")
        problems += identity_problems(predictions.dataset, predictions.split, dataset, split)
    else:
        arrays = predictions
    split = split or "test"
    if split not in dataset.splits:
        raise PredictionsError([f"dataset {dataset.name!r} has no split {split!r}; available: "
                                f"{sorted(dataset.splits)}"])  # fmt: skip
    expected = dataset.split(split)
    missing = sorted(set(expected) - set(arrays))
    extra = sorted(set(arrays) - set(expected))
    if missing:
        problems.append(f"{len(missing)} missing trial(s) of split {split!r}: {missing[:10]}"
                        + (" ..." if len(missing) > 10 else ""))  # fmt: skip
    if extra:
        problems.append(f"{len(extra)} extra trial(s) not in split {split!r}: {extra[:10]}"
                        + (" ..." if len(extra) > 10 else ""))  # fmt: skip
    scorer = SplitScorer(tuple(dataset.segments))
    for tid in expected:
        if tid not in arrays:
            continue
        trial, positions = _reference(dataset, tid, scorer.skeleton)
        found = quaternion_problems(tid, arrays[tid], (trial.n_samples, trial.n_segments, 4))
        if found or problems:
            problems.extend(found)
            continue  # keep checking the other trials so every problem is listed
        scorer.add(trial, arrays[tid], positions)
    if problems:
        raise PredictionsError(problems)
    return scorer.result()
