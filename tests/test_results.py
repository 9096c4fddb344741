"""Scoring, predictions files and result files: the numbers are right and bad input is named.

Also holds the tiny dataset and toy estimator the harness/leaderboard/submit tests share.
"""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest

from imubench import metrics
from imubench import rotations as rot
from imubench.data import Dataset, DatasetMeta, DatasetWriter, Trial
from imubench.estimators import BaseEstimator
from imubench.results import (
    SCHEMA_VERSION,
    Predictions,
    PredictionsError,
    Result,
    ResultSchemaError,
    read_predictions,
    score_predictions,
    split_sha256,
    write_predictions,
)

SEGMENTS = ("pelvis", "t8", "head")
Z = np.array([0.0, 0.0, 1.0])


def make_toy_dataset(path: Path, n_test: int = 4, n_train: int = 2, t: int = 150, seed: int = 0,
                     name: str = "toy") -> Dataset:  # fmt: skip
    """Trials of different lengths (t + 10 i samples) with consistent acc/gyr/mag and a motion mask."""
    rng = np.random.default_rng(seed)
    s = len(SEGMENTS)
    trials = []
    for i in range(n_test + n_train):
        tt = t + 10 * i
        w = rng.normal(scale=0.8, size=(1, s, 3)) + 0.1 * rng.normal(size=(tt, s, 3))
        q = np.empty((tt, s, 4))
        q[0] = rot.normalize(rng.normal(size=(s, 4)))
        dq = rot.from_rotvec(w / 60.0)
        for k in range(1, tt):
            q[k] = rot.normalize(rot.multiply(q[k - 1], dq[k]))
        acc = rot.rotate_inverse(q, Z) + 0.02 * rng.normal(size=(tt, s, 3))
        mag = rot.rotate_inverse(q, np.array([0.6, 0.0, -0.8]))
        trials.append(Trial(
            id=f"subject{i:02d}_walk_1", subject=f"subject{i:02d}", sequence="walk", repetition="1", fs=60.0,
            segments=SEGMENTS, acc=acc.astype(np.float32), gyr=np.broadcast_to(w, (tt, s, 3)).astype(np.float32),
            mag=mag.astype(np.float32), quat=q.astype(np.float32), mask=rng.random(tt) > 0.2,
        ))  # fmt: skip
    ids = [tr.id for tr in trials]
    meta = DatasetMeta(name=name, version="1", fs=60.0, segments=SEGMENTS,
                       splits={"test": ids[:n_test], "train": ids[n_test:]},
                       provenance={"seed": seed, "scale": 1.0})  # fmt: skip
    with DatasetWriter(path, meta) as wr:
        for tr in trials:
            wr.add(tr)
    return Dataset(path)


class ToyTilt(BaseEstimator):
    """Tilt from the accelerometer turned by a fixed yaw (degrees): memoryless, with an exact fast path.

    ``fail_lengths`` (class attribute, not a parameter) makes trials of those lengths raise, to simulate
    a crash without changing the estimator's identity.
    """

    fail_lengths: set[int] = set()
    version = "1"

    def __init__(self, yaw_deg: float = 0.0) -> None:
        self.yaw_deg = yaw_deg

    def _q(self, acc: np.ndarray) -> np.ndarray:
        qz = rot.from_axis_angle(Z, np.radians(self.yaw_deg))
        return rot.multiply(qz, rot.from_acc(acc))

    def step(self, acc, gyr, mag, dt):  # type: ignore[no-untyped-def]
        return self._q(acc)

    def estimate(self, acc, gyr, mag, dt):  # type: ignore[no-untyped-def]
        if acc.shape[0] in type(self).fail_lengths:
            raise RuntimeError(f"simulated crash on a trial of {acc.shape[0]} samples")
        return self._q(acc)


def offset_predictions(ds: Dataset, split: str, yaw_deg: float) -> dict[str, np.ndarray]:
    """The reference turned about world z by ``yaw_deg``: QAD and heading error exactly ``|yaw_deg|``."""
    qz = rot.from_axis_angle(Z, np.radians(yaw_deg))
    return {tid: rot.multiply(qz, ds.trial(tid).quat.astype(np.float64)) for tid in ds.split(split)}


def entry_from_predictions(ds: Dataset, preds: dict[str, np.ndarray], name: str, out: Path) -> Result:
    """A result of ``preds`` (trial -> (T, S, 4) w, x, y, z quaternions) under the estimator name ``name``: a
    ToyTilt run's record with the scores of ``preds`` (for comparisons and boards with known differences)."""
    from imubench.harness import evaluate

    base = evaluate(ToyTilt(), ds, progress=False, out_dir=out / name).to_dict()
    scored = score_predictions(preds, ds, "test")
    base.update(per_trial=scored["per_trial"], per_segment=scored["per_segment"])
    base["summary"].update(scored["summary"])
    base["estimator"]["name"] = name
    return Result.from_dict(base)


@pytest.fixture(scope="module")
def toy(tmp_path_factory: pytest.TempPathFactory) -> Dataset:
    return make_toy_dataset(tmp_path_factory.mktemp("toy") / "toy.h5")


def test_constant_yaw_offset_scores_exactly(toy: Dataset) -> None:
    scores = score_predictions(offset_predictions(toy, "test", 10.0), toy, "test")
    s = scores["summary"]
    # float32 storage of the predictions costs ~1e-3 degrees at most
    assert s["qad_mean_deg"] == pytest.approx(10.0, abs=2e-2)
    assert s["qad_std_deg"] < 2e-2
    assert s["heading_rmse_deg"] == pytest.approx(10.0, abs=2e-2)
    assert s["inclination_rmse_deg"] < 2e-2
    assert s["n_trials"] == 4 and s["n_samples"] == 150 + 160 + 170 + 180
    assert [r["segment"] for r in scores["per_segment"]] == list(SEGMENTS)
    assert all(r["qad_median_deg"] == pytest.approx(10.0, abs=2e-2) for r in scores["per_segment"])


def test_summary_is_pooled_over_samples_not_mean_of_trials(toy: Dataset) -> None:
    preds = offset_predictions(toy, "test", 0.0)
    ids = toy.split("test")
    preds[ids[0]] = offset_predictions(toy, "test", 40.0)[ids[0]]  # the shortest trial is far off
    scores = score_predictions(preds, toy, "test")
    lengths = np.array([toy.trial(t).n_samples for t in ids])
    pooled = 40.0 * lengths[0] / lengths.sum()
    mean_of_trials = np.mean([r["qad_mean_deg"] for r in scores["per_trial"]])
    assert scores["summary"]["qad_mean_deg"] == pytest.approx(pooled, abs=0.05)
    assert abs(mean_of_trials - pooled) > 0.5  # the two rules really differ here


def test_rmse_uses_the_motion_mask(toy: Dataset) -> None:
    tid = toy.split("test")[0]
    tr = toy.trial(tid)
    q = tr.quat.astype(np.float64).copy()
    off = ~tr.mask
    q[off] = rot.multiply(rot.from_axis_angle(Z, np.radians(90.0)), q[off])  # error only outside motion
    preds = offset_predictions(toy, "test", 0.0) | {tid: q}
    row = score_predictions(preds, toy, "test")["per_trial"][0]
    assert row["trial"] == tid
    assert row["rmse_total_deg"] < 0.05
    assert row["qad_mean_deg"] == pytest.approx(90.0 * off.mean(), abs=0.1)


def test_every_problem_is_listed_at_once(toy: Dataset) -> None:
    ids = toy.split("test")
    preds = offset_predictions(toy, "test", 0.0)
    del preds[ids[0]]
    preds["not_a_trial"] = np.ones((5, 3, 4))
    preds[ids[1]] = preds[ids[1]][:-1]
    preds[ids[2]] = preds[ids[2]].copy()
    preds[ids[2]][3, 1, 2] = np.nan
    preds[ids[3]] = preds[ids[3]].copy()
    preds[ids[3]][7, 0] = 0.0
    with pytest.raises(PredictionsError) as info:
        score_predictions(preds, toy, "test")
    text = "\n".join(info.value.problems)
    assert len(info.value.problems) == 5, text
    assert "missing trial" in text and ids[0] in text
    assert "extra trial" in text and "not_a_trial" in text
    assert f"{ids[1]!r}: shape" in text
    assert "NaN/inf" in text and "sample 3, segment 1" in text
    assert "zero-norm" in text and "sample 7, segment 0" in text


def test_dataset_identity_is_checked(toy: Dataset) -> None:
    preds = Predictions(offset_predictions(toy, "test", 0.0), dataset={"name": "toy", "sha256": "0" * 64},
                        split={"name": "test"})  # fmt: skip
    with pytest.raises(PredictionsError, match="dataset hash mismatch"):
        score_predictions(preds, toy)


def test_predictions_round_trip_and_hand_written_float64_scores_identically(toy: Dataset, tmp_path: Path) -> None:
    preds = offset_predictions(toy, "test", 3.0)
    path = write_predictions(tmp_path / "p.h5", preds, dataset=toy, split="test", estimator={"name": "x"})
    back = read_predictions(path)
    assert back.dataset["sha256"] == toy.sha256 and back.split["trials_sha256"] == split_sha256(toy.split("test"))
    assert sorted(back.arrays) == toy.split("test")
    hand = tmp_path / "hand.h5"
    with h5py.File(hand, "w") as f:  # written by hand, float64, no helper
        f.attrs["imubench_predictions"] = 1
        f.attrs["dataset"] = json.dumps({"name": "toy", "sha256": toy.sha256})
        f.attrs["split"] = json.dumps({"name": "test"})
        for tid, q in preds.items():
            f.create_dataset(f"trials/{tid}", data=q)
    assert score_predictions(read_predictions(hand), toy) == score_predictions(back, toy)


def test_read_predictions_names_layout_problems(tmp_path: Path) -> None:
    bad = tmp_path / "bad.h5"
    with h5py.File(bad, "w") as f:
        f.attrs["dataset"] = "{not json"
        f.create_group("trials/x")
    with pytest.raises(PredictionsError) as info:
        read_predictions(bad)
    text = str(info.value)
    assert "imubench_predictions" in text and "not valid JSON" in text and "found a group" in text
    assert "'split'" in text
    with pytest.raises(PredictionsError, match="not a readable HDF5"):
        (tmp_path / "x.h5").write_text("hello")
        read_predictions(tmp_path / "x.h5")


def _result(toy: Dataset) -> Result:
    from imubench.harness import evaluate

    return evaluate(ToyTilt(yaw_deg=5.0), toy, progress=False, out_dir=toy.path.parent / "res")


def test_result_json_round_trip_and_required_keys(toy: Dataset) -> None:
    r = _result(toy)
    d = json.loads(Path(r.files["result"]).read_text())
    for key in (
        "schema_version",
        "suite_version",
        "date",
        "wall_s",
        "dataset",
        "split",
        "estimator",
        "summary",
        "per_trial",
        "per_segment",
        "environment",
        "seeds",
        "provenance",
    ):
        assert key in d
    assert set(d["dataset"]) >= {"name", "version", "sha256", "scale"}
    assert set(d["summary"]) >= {
        "qad_mean_deg",
        "qad_std_deg",
        "qad_rmse_deg",
        "heading_rmse_deg",
        "inclination_rmse_deg",
        "latency_ms_median",
        "latency_ms_std",
    }
    assert set(d["environment"]) >= {"python", "numpy", "torch", "cpu", "gpu", "git_commit", "git_dirty"}
    assert d["split"]["trials_sha256"] == split_sha256(toy.split("test"))
    back = Result.load(r.files["result"])
    assert back.to_dict() == r.to_dict()


def test_result_validation_lists_every_problem(toy: Dataset, tmp_path: Path) -> None:
    d = _result(toy).to_dict()
    del d["dataset"]["sha256"]
    d["summary"]["qad_mean_deg"] = "small"
    d["per_trial"][0].pop("trial")
    with pytest.raises(ResultSchemaError) as info:
        Result.from_dict(d)
    text = str(info.value)
    assert "result.dataset.sha256: missing" in text
    assert "result.summary.qad_mean_deg: expected" in text
    assert "result.per_trial[0].trial: missing" in text
    d2 = _result(toy).to_dict() | {"schema_version": SCHEMA_VERSION + 1}
    with pytest.raises(ResultSchemaError, match="newer imubench"):
        Result.from_dict(d2)
    (tmp_path / "r.json").write_text("{")
    with pytest.raises(ResultSchemaError, match="not valid JSON"):
        Result.load(tmp_path / "r.json")


def test_nan_metrics_are_written_as_null(toy: Dataset) -> None:
    r = _result(toy)
    r.summary["latency_ms_std"] = float("nan")
    assert r.to_dict()["summary"]["latency_ms_std"] is None
    json.dumps(r.to_dict(), allow_nan=False)


def test_per_trial_segment_means_match_metrics(toy: Dataset) -> None:
    preds = offset_predictions(toy, "test", 0.0)
    ids = toy.split("test")
    preds[ids[1]] = rot.normalize(preds[ids[1]] + 0.05)
    row = score_predictions(preds, toy, "test")["per_trial"][1]
    ref = toy.trial(ids[1]).quat
    expected = metrics.qad(preds[ids[1]].astype(np.float32), ref, degrees=True).mean(axis=0)
    np.testing.assert_allclose(row["per_segment_qad_mean_deg"], expected, rtol=1e-9)
    assert row["per_segment_n"] == [ref.shape[0]] * len(SEGMENTS)


def test_per_segment_heading_and_inclination(toy: Dataset) -> None:
    """A heading offset on every segment and an extra tilt on one show up in the right per-segment columns."""
    tilt = rot.from_axis_angle(np.array([1.0, 0.0, 0.0]), np.radians(6.0))
    preds = offset_predictions(toy, "test", 10.0)
    for tid in preds:
        preds[tid][:, 1] = rot.multiply(tilt, toy.trial(tid).quat[:, 1].astype(np.float64))
    rows = score_predictions(preds, toy, "test")["per_segment"]
    assert rows[0]["heading_rmse_deg"] == pytest.approx(10.0, abs=2e-2)
    assert rows[0]["inclination_rmse_deg"] < 2e-2
    assert rows[1]["inclination_rmse_deg"] == pytest.approx(6.0, abs=2e-2)
    assert rows[1]["heading_rmse_deg"] < 2e-2
