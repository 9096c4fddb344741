"""The constant-correction baselines madgwick-*-const: fitting, shipped files, picking and refusing corrections."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import baselines  # noqa: F401  (registers the estimators)
from baselines.cff.const import (
    CorrectionsError,
    corrections_path,
    error_rotations,
    fit,
    geodesic_median,
    read_corrections,
)
from imubench import rotations as rot
from imubench.estimators import TrialSpec, estimator_info, make_estimator, run_trial
from imubench.io import atomic_write_json
from imubench.metrics import qad

NAMES = ("madgwick-marg-const", "madgwick-imu-const")


def _mean_angle(c: np.ndarray, e: np.ndarray) -> float:
    return float(np.mean(qad(e, c)))


def test_geodesic_median_recovers_an_offset_despite_outliers() -> None:
    rng = np.random.default_rng(0)
    truth = rot.from_rotvec(np.array([0.1, -0.05, 0.2]))
    noise = rot.from_rotvec(rng.normal(scale=0.05, size=(2000, 3)))
    e = rot.multiply(truth, noise)
    e[:300] = rot.normalize(rng.normal(size=(300, 4)))  # 15 % arbitrary rotations (e.g. a lost filter)
    e[::2] *= -1  # q and -q are one rotation
    c = geodesic_median(e)
    assert float(qad(c, truth, degrees=True)) < 0.5
    # It minimises the mean angle: better than the chordal mean and than nearby rotations.
    _, vecs = np.linalg.eigh(e.T @ e)
    assert _mean_angle(c, e) <= _mean_angle(vecs[:, -1], e) + 1e-12
    for d in rot.from_rotvec(0.01 * np.eye(3)):
        assert _mean_angle(c, e) < _mean_angle(rot.multiply(c, d), e)


def test_error_rotation_sides_undo_the_filter_error() -> None:
    rng = np.random.default_rng(1)
    q_f, q_ref = rot.normalize(rng.normal(size=(2, 50, 4)))
    np.testing.assert_allclose(qad(rot.multiply(q_f, error_rotations(q_f, q_ref, "body")), q_ref), 0, atol=1e-7)
    np.testing.assert_allclose(qad(rot.multiply(error_rotations(q_f, q_ref, "world"), q_f), q_ref), 0, atol=1e-7)


@pytest.fixture(scope="module")
def small_fit(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    import imubench

    ds = imubench.load_dataset("synth-mtwawinda", scale="small")
    doc = fit("madgwick-marg-const", ds, stride=5)
    path = tmp_path_factory.mktemp("corr") / "fitted.json"
    atomic_write_json(path, doc)
    return path, doc


def test_fit_lowers_the_training_error_and_records_provenance(small_fit: tuple[Path, dict]) -> None:
    import imubench

    path, doc = small_fit
    ds = imubench.load_dataset("synth-mtwawinda", scale="small")
    assert doc["fit"]["train_qad_mean_deg_after"] < doc["fit"]["train_qad_mean_deg_before"]
    assert doc["dataset"]["sha256"] == ds.sha256 and doc["dataset"]["name"] == "synth-mtwawinda"
    assert doc["split"]["name"] == "train" and doc["split"]["n_trials"] == len(ds.split("train"))
    assert doc["segments"] == list(ds.segments) and doc["side"] == "body"
    assert doc["filter"] == {"name": "madgwick-marg", "params": {"beta": 0.041}}
    assert {"date", "git_commit", "fit"} <= set(doc)
    # Scored on the full-rate training samples, the correction also helps (the fit used every 5th).
    tid = ds.split("train")[0]
    tr = ds.trial(tid)
    spec = TrialSpec(tr.segments, tr.fs, ds.name)
    args = (tr.acc.astype(float), tr.gyr.astype(float), tr.mag.astype(float), tr.dt(), spec)
    plain = run_trial(make_estimator("madgwick-marg"), *args)
    const = run_trial(make_estimator("madgwick-marg-const", corrections=str(path)), *args)
    np.testing.assert_allclose(const, rot.multiply(plain, np.asarray(doc["corrections"])), atol=1e-12)


def test_check_estimator_passes_with_fitted_corrections(small_fit: tuple[Path, dict]) -> None:
    import imubench
    from imubench.estimators.checks import check_estimator

    est = make_estimator("madgwick-marg-const", corrections=str(small_fit[0]))
    report = check_estimator(est, imubench.load_dataset("synth-mtwawinda", scale="small"), max_samples=200)
    assert report.passed, str(report)


@pytest.mark.parametrize("name", NAMES)
def test_shipped_corrections_exist_for_both_datasets_and_are_picked_by_dataset(name: str) -> None:
    from imubench.data.segments import SEGMENT_SETS

    info = estimator_info(name)
    assert info.family == "hybrid-cff"
    assert set(info.trained_on) == {"synth-mtwawinda:train", "synth-ergowear:train"}
    for ds, n_seg in (("synth-mtwawinda", 17), ("synth-ergowear", 9)):
        doc = read_corrections(corrections_path(name, ds))
        assert doc["estimator"] == name and doc["dataset"]["name"] == ds and len(doc["segments"]) == n_seg
        assert tuple(doc["segments"]) in {s.segments for s in SEGMENT_SETS.values()}
        assert doc["fit"]["train_qad_mean_deg_after"] < doc["fit"]["train_qad_mean_deg_before"]
        est = make_estimator(name)
        est.reset(TrialSpec(tuple(doc["segments"]), 60.0, ds))
        np.testing.assert_allclose(est._c, np.asarray(doc["corrections"]), atol=1e-12)


def test_clear_refusals(small_fit: tuple[Path, dict], tmp_path: Path) -> None:
    path, doc = small_fit
    segs = tuple(doc["segments"])
    est = make_estimator("madgwick-marg-const")
    with pytest.raises(CorrectionsError, match=r"no fitted corrections for dataset 'cip-mtwawinda'.*shipped"):
        est.reset(TrialSpec(segs, 60.0, "cip-mtwawinda"))
    with pytest.raises(CorrectionsError, match="segments"):
        est.reset(TrialSpec(("a", "b", "c"), 60.0, "synth-mtwawinda"))
    other = make_estimator("madgwick-marg-const", corrections=str(path))
    with pytest.raises(CorrectionsError, match="fitted on 'synth-mtwawinda', not 'cip-mtwawinda'"):
        other.reset(TrialSpec(segs, 60.0, "cip-mtwawinda"))
    make_estimator("madgwick-marg-const", corrections=str(path), allow_other_dataset=True).reset(
        TrialSpec(segs, 60.0, "cip-mtwawinda"))  # fmt: skip
    with pytest.raises(CorrectionsError, match="holds corrections of 'madgwick-marg-const', not 'madgwick-imu-const'"):
        make_estimator("madgwick-imu-const", corrections=str(path)).reset(TrialSpec(segs, 60.0, "synth-mtwawinda"))
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({**doc, "corrections": doc["corrections"][:-1]}))
    with pytest.raises(CorrectionsError, match="one finite"):
        make_estimator("madgwick-marg-const", corrections=str(bad)).reset(TrialSpec(segs, 60.0, "synth-mtwawinda"))
    with pytest.raises(CorrectionsError, match="does not exist"):
        read_corrections(tmp_path / "missing.json")
    with pytest.raises(RuntimeError, match="reset"):
        make_estimator("madgwick-imu-const").step(np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((3, 3)), 0.01)
