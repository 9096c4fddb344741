"""Heading-aligned QAD: one yaw about the world vertical (NWU z) per trial, fitted to the reference in closed form,
recovers a known heading offset, leaves ~0 error where heading was the only error, and never exceeds the QAD."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from imubench import evaluate, metrics
from imubench import leaderboard as lb
from imubench import rotations as rot
from imubench.results import format_result
from imubench.scoring import SplitScorer, fit_yaw, score_predictions, yaw_aligned_errors
from tests.test_results import ToyTilt, make_toy_dataset

Z = np.array([0.0, 0.0, 1.0])


def _yaw(deg: float | np.ndarray) -> np.ndarray:
    a = np.radians(deg)
    return np.stack([np.cos(a / 2), 0 * a, 0 * a, np.sin(a / 2)], axis=-1)


def _random_quats(shape: tuple[int, ...], seed: int = 0) -> np.ndarray:
    return rot.normalize(np.random.default_rng(seed).normal(size=(*shape, 4)))


@pytest.mark.parametrize("offset_deg", [0.0, 37.0, -120.0, 179.0])
def test_a_known_heading_offset_is_recovered_and_leaves_no_error(offset_deg: float) -> None:
    """Every segment's estimate is the reference turned by the same yaw in the world frame (a 6D filter's
    arbitrary heading): the fit undoes it exactly and the aligned QAD is ~0 while the QAD is the offset."""
    ref = _random_quats((200, 5))
    est = rot.multiply(_yaw(offset_deg), ref)
    assert np.allclose(metrics.qad(est, ref, degrees=True), abs(offset_deg), atol=1e-6)
    assert math.degrees(fit_yaw(est, ref)) == pytest.approx(-offset_deg, abs=1e-9)
    aligned, yaw = yaw_aligned_errors(est, ref)
    assert math.degrees(yaw) == pytest.approx(-offset_deg, abs=1e-9)
    assert float(np.max(aligned)) < 1e-5


def test_with_tilt_noise_the_offset_is_recovered_and_the_rest_stays() -> None:
    """Small rotations about random axes on top of a 50° heading offset: the offset is found to a fraction of a
    degree, and what remains is the noise (aligned QAD about the noise's size, far below 50°)."""
    rng = np.random.default_rng(1)
    ref = _random_quats((500, 3), seed=2)
    noise = rot.from_rotvec(np.radians(2.0) * rng.normal(size=(500, 3, 3)))
    est = rot.multiply(_yaw(50.0), rot.multiply(ref, noise))
    aligned, yaw = yaw_aligned_errors(est, ref)
    assert math.degrees(yaw) == pytest.approx(-50.0, abs=0.5)
    unaligned_noise = metrics.qad(rot.multiply(ref, noise), ref, degrees=True)
    assert np.mean(aligned) == pytest.approx(np.mean(unaligned_noise), rel=0.05)


def test_the_aligned_qad_never_exceeds_the_qad() -> None:
    """Least squares on sin²(QAD/2) is not least mean QAD: for these yaw errors (one large) the fitted yaw would
    raise the mean QAD (checked first), so no rotation is applied. Random estimates: never above either."""
    ref = _random_quats((6, 1), seed=3)
    est = rot.multiply(_yaw(np.array([0.4, -22.7, 1.8, 18.0, -92.1, 1.0]))[:, None], ref)
    err = metrics.qad(est, ref, degrees=True)
    psi = fit_yaw(est, ref)
    turned = metrics.qad(rot.multiply(_yaw(math.degrees(psi)), est), ref, degrees=True)
    assert turned.mean() > err.mean() + 1.0  # the precondition: the plain fit would make it worse
    aligned, yaw = yaw_aligned_errors(est, ref)
    assert yaw == 0.0 and np.array_equal(aligned, err)
    for seed in range(20):
        ref, est = _random_quats((50, 4), seed), _random_quats((50, 4), seed + 100)
        aligned, _ = yaw_aligned_errors(est, ref)
        assert aligned.mean() <= metrics.qad(est, ref, degrees=True).mean()


def test_reference_samples_without_a_value_are_skipped() -> None:
    ref = _random_quats((100, 2))
    est = rot.multiply(_yaw(25.0), ref)
    ref[::7] = np.nan
    aligned, yaw = yaw_aligned_errors(est, ref)
    assert math.degrees(yaw) == pytest.approx(-25.0, abs=1e-9)
    assert np.isnan(aligned[::7]).all() and np.nanmax(aligned) < 1e-5


def test_the_scorer_reports_it_beside_the_headline(tmp_path: Path) -> None:
    """The same tilt estimator with and without a 40° heading offset: a different headline QAD, the same
    heading-aligned QAD, and per trial the fitted yaw differs by the offset; aligned <= headline everywhere."""
    ds = make_toy_dataset(tmp_path / "toy.h5")
    plain, turned = (score_predictions({tid: ToyTilt(yaw_deg=y).estimate(*_inputs(ds, tid)) for tid in
                                        ds.split("test")}, ds) for y in (0.0, 40.0))  # fmt: skip
    for res in (plain, turned):
        s = res["summary"]
        assert s["qad_aligned_mean_deg"] <= s["qad_mean_deg"]
        assert s["qad_aligned_std_deg"] >= 0 and s["qad_aligned_rmse_deg"] >= s["qad_aligned_mean_deg"]
        for t in res["per_trial"]:
            assert t["qad_aligned_mean_deg"] <= t["qad_mean_deg"] + 1e-12
    assert turned["summary"]["qad_mean_deg"] != pytest.approx(plain["summary"]["qad_mean_deg"], abs=0.1)
    assert turned["summary"]["qad_aligned_mean_deg"] == pytest.approx(plain["summary"]["qad_aligned_mean_deg"],
                                                                      abs=1e-3)  # fmt: skip
    for a, b in zip(plain["per_trial"], turned["per_trial"], strict=True):
        diff = (b["aligned_yaw_deg"] - a["aligned_yaw_deg"] + 180.0) % 360.0 - 180.0
        assert diff == pytest.approx(-40.0, abs=1e-3)


def _inputs(ds, tid):  # type: ignore[no-untyped-def]
    tr = ds.trial(tid)
    return tr.acc, tr.gyr, tr.mag, 1.0 / tr.fs


def test_scorer_fields_are_pooled_over_trials(tmp_path: Path) -> None:
    """The summary's aligned mean is pooled over every sample and segment (the headline's rule), not the mean
    of the per-trial means."""
    ds = make_toy_dataset(tmp_path / "toy.h5")
    scorer = SplitScorer(tuple(ds.segments))
    per = []
    for tid in ds.split("test"):
        tr = ds.trial(tid)
        q = ToyTilt(yaw_deg=10.0).estimate(*_inputs(ds, tid))
        scorer.add(tr, q)
        per.append(yaw_aligned_errors(np.asarray(q, np.float32).astype(np.float64), tr.quat.astype(np.float64))[0])
    pooled = np.concatenate([p.ravel() for p in per])
    assert scorer.result()["summary"]["qad_aligned_mean_deg"] == pytest.approx(float(pooled.mean()), rel=1e-12)


def test_old_entries_without_the_field_still_load_and_new_ones_show_it(tmp_path: Path) -> None:
    """A board entry scored before the field existed loads as a row without it ("—"); a new one carries it."""
    ds = make_toy_dataset(tmp_path / "toy.h5")
    result = evaluate(ToyTilt(yaw_deg=30.0), ds, out_dir=tmp_path / "res", progress=False)
    text = format_result(result)  # what `imubench evaluate` prints
    assert f"heading-aligned QAD {result.summary['qad_aligned_mean_deg']:.2f}" in text
    lat = f"latency median {result.summary['latency_ms_median']:.4f} [IQR {result.timing['latency_ms_q25']:.4f}"
    assert lat in text
    d = tmp_path / "lb"
    path = lb.write_entry(result, directory=d)
    (row,) = lb.load_rows(d, reference=False)
    assert row.qad_aligned_mean_deg == pytest.approx(result.summary["qad_aligned_mean_deg"])
    assert row.qad_aligned_mean_deg < row.qad_mean_deg
    assert f"{row.qad_aligned_mean_deg:.2f}" in lb.render([row], "md")
    old = json.loads(path.read_text())
    for key in ("qad_aligned_mean_deg", "qad_aligned_std_deg", "qad_aligned_rmse_deg"):
        del old["summary"][key]
    path.write_text(json.dumps(old))
    (row,) = lb.load_rows(d, reference=False)
    assert row.qad_aligned_mean_deg is None
    assert "heading-aligned" in lb.render([row], "md")
