"""Tests of :mod:`imubench.scoring`'s fast paths against straightforward numpy: the order statistics, the checks of
estimates and a whole split's result, all bit for bit.

Quaternions are ``(w, x, y, z)`` rotating segment -> NWU world; errors in degrees, positions in centimetres.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from imubench import metrics as M
from imubench import scoring
from imubench.body import kinematics as K
from imubench.data.segments import MTWAWINDA

RNG = np.random.default_rng(11)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_quantiles_equal_numpy_median_and_percentile(dtype: type) -> None:
    for n in [*range(1, 40), 101, 1000, 4097, 100_003]:
        for ties in (False, True):
            v = (RNG.gamma(2.0, 3.0, n) * 10 ** RNG.uniform(-3, 3)).astype(dtype)
            if ties:
                v = np.round(v).astype(dtype)
            for q in (95, 50, [5, 25, 50, 75, 95], [0, 100, 99.5]):
                median, values = scoring._quantiles(v.copy(), q)
                want_median, want = np.median(v), np.percentile(v, q)
                assert median == want_median and type(median) is type(want_median)
                np.testing.assert_array_equal(values, want)
                assert np.asarray(values).dtype == want.dtype  # numpy's weak typing of a scalar q kept


def array_quaternion_problems(tid: str, arr: Any, shape: tuple[int, ...]) -> list[str]:
    """The checks as numpy array expressions (what the compiled flags evaluate per quaternion)."""
    a = np.asarray(arr)
    if a.dtype.kind not in "fiu" or a.shape != shape:
        return scoring.quaternion_problems(tid, arr, shape)  # dtype and shape messages: no kernel involved
    a = a.astype(np.float32).astype(np.float64)
    bad = ~np.isfinite(a).all(axis=-1)
    problems = []
    if bad.any():
        first = scoring.first_bad_sample(bad)
        problems.append(f"trial {tid!r}: {int(bad.sum())} quaternion(s) with NaN/inf (first at {first})")
    zero = ~bad & (np.linalg.norm(np.where(bad[..., None], 1.0, a), axis=-1) < scoring.ZERO_NORM)
    if zero.any():
        first = scoring.first_bad_sample(zero)
        problems.append(f"trial {tid!r}: {int(zero.sum())} zero-norm quaternion(s) (first at {first})")
    return problems


def test_quaternion_problems_equal_the_array_checks() -> None:
    q = RNG.normal(size=(50, 3, 4))
    assert scoring.quaternion_problems("t", q, q.shape) == [] == array_quaternion_problems("t", q, q.shape)
    q[4, 1, 2] = np.nan
    q[6, 0, 0] = np.inf
    q[8, 2, 3] = 1e39  # finite in float64, inf at float32 precision
    q[10, 1] = 0.0
    q[12, 0] = [1e-7, 0.0, 0.0, 0.0]
    for i, k in enumerate(range(14, 44)):  # norms straddling the threshold at float32 precision
        q[k, 2] = [scoring.ZERO_NORM * (1 + (i - 15) * 1e-7), 0.0, 0.0, 0.0]
    ints = RNG.integers(-1, 2, size=q.shape)
    with np.errstate(over="ignore"):  # the float32 cast of 1e39
        for arr in (q, -q, q[:, :, ::-1], ints, ints * 0):
            assert scoring.quaternion_problems("t", arr, q.shape) == array_quaternion_problems("t", arr, q.shape)
    with np.errstate(over="ignore"):
        assert len(scoring.quaternion_problems("t", q, q.shape)) == 2
    assert "shape" in scoring.quaternion_problems("t", q[:, :2], q.shape)[0]


def random_unit(shape: tuple[int, ...]) -> np.ndarray:
    q = RNG.normal(size=(*shape, 4))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def array_result(trials: list[Any], estimates: list[np.ndarray]) -> dict[str, Any]:
    """The quantile-bearing numbers of a split's result, straight from the pooled ``(N, S)`` arrays."""
    sk = K.MTWAWINDA_SKELETON
    kps = K.scored_keypoints(sk)
    errs, perrs, per_trial = [], [], []
    for tr, q in zip(trials, estimates, strict=True):
        q = q.astype(np.float32).astype(np.float64)
        err = M.qad(q, tr.quat, degrees=True)
        perr = K.keypoint_errors(q, tr.quat, sk)[:, kps]
        v, pv = err[np.isfinite(err)], perr[np.isfinite(perr)]
        per_trial.append({"qad_median_deg": float(np.median(v)), "qad_p95_deg": float(np.percentile(v, 95)),
                          "pos_mean_cm": float(pv.mean())})  # fmt: skip
        errs.append(err)
        perrs.append(perr.astype(np.float32))
    allerr, allperr = np.concatenate(errs), np.concatenate(perrs)
    finite, pfinite = allerr[np.isfinite(allerr)], allperr[np.isfinite(allperr)]
    per_segment = []
    for s in range(allerr.shape[1]):
        v = allerr[:, s][np.isfinite(allerr[:, s])]
        p05, p25, p50, p75, p95 = np.percentile(v, [5, 25, 50, 75, 95])
        per_segment.append({"n": v.size, "qad_mean_deg": float(v.mean()), "qad_std_deg": float(v.std()),
                            "qad_median_deg": float(p50), "qad_p05_deg": float(p05), "qad_q25_deg": float(p25),
                            "qad_q75_deg": float(p75), "qad_p95_deg": float(p95), "qad_max_deg": float(v.max()),
                            "qad_rmse_deg": float(np.sqrt(np.mean(v * v)))})  # fmt: skip
    per_keypoint = []
    for j in range(allperr.shape[1]):
        v = allperr[:, j][np.isfinite(allperr[:, j])].astype(np.float64)
        per_keypoint.append({"n": v.size, "pos_mean_cm": float(v.mean()), "pos_median_cm": float(np.median(v)),
                             "pos_p95_cm": float(np.percentile(v, 95))})  # fmt: skip
    summary = {"qad_median_deg": float(np.median(finite)), "qad_p95_deg": float(np.percentile(finite, 95)),
               "pos_median_cm": float(np.median(pfinite)), "pos_p95_cm": float(np.percentile(pfinite, 95))}  # fmt: skip
    return {"summary": summary, "per_trial": per_trial, "per_segment": per_segment, "per_keypoint": per_keypoint}


def test_split_result_equals_the_pooled_array_computation() -> None:
    segs = MTWAWINDA.segments
    trials, estimates = [], []
    for i, t in enumerate((240, 1, 97, 513)):
        ref = random_unit((t, len(segs)))
        ref[RNG.uniform(size=(t, len(segs))) < 0.05] = np.nan  # missing reference samples
        mask = None if i == 0 else RNG.uniform(size=t) < 0.8
        trials.append(SimpleNamespace(id=f"s{i:02d}_a", subject=f"s{i:02d}", sequence="a", quat=ref, mask=mask))
        estimates.append(ref + 0.2 * RNG.normal(size=ref.shape))
    scorer = scoring.SplitScorer(segs)
    for tr, q in zip(trials, estimates, strict=True):
        scorer.add(tr, q)
    got = scorer.result()
    want = array_result(trials, estimates)
    for key, value in want["summary"].items():
        assert got["summary"][key] == value, key
    for rows in ("per_trial", "per_segment", "per_keypoint"):
        for got_row, want_row in zip(got[rows], want[rows], strict=True):
            assert {k: got_row[k] for k in want_row} == want_row, rows
    assert scorer.result() == got  # the result reorders only its own copies
