"""Trial-agnostic grid tuning: grid parsing, the refusal to tune on test, and picking the best point."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import baselines  # noqa: F401
from imubench import rotations as rot
from imubench.data.dataset import Dataset
from imubench.data.format import DatasetMeta, DatasetWriter
from imubench.data.trial import Trial
from imubench.studies.tune import TEST_LABEL, format_result, parse_grid, tune

FS = 50.0


def _trial(tid: str, seed: int) -> Trial:
    """Rotating sensor with a constant gyro bias and clean acc/mag: more correction gain is better."""
    rng = np.random.default_rng(seed)
    n = 400
    w = 0.5 * np.sin(np.arange(n)[:, None] / FS * rng.uniform(0.5, 2, 3))[:, None, :]
    q = np.empty((n, 1, 4))
    q[0] = rot.normalize(rng.normal(size=(1, 4)))
    for k in range(1, n):
        q[k] = rot.multiply(q[k - 1], rot.from_rotvec(w[k] / FS))
    field = np.array([0.5, 0.0, -np.sqrt(0.75)])
    return Trial(
        id=tid, subject="s", sequence="x", repetition=str(seed), fs=FS, segments=("imu",),
        acc=rot.rotate_inverse(q, [0, 0, 1.0]), gyr=w + 0.05, mag=rot.rotate_inverse(q, field), quat=q,
        mask=np.arange(n) > 50,
    )  # fmt: skip


def _dataset(path: Path, splits: dict[str, list[str]]) -> Dataset:
    ids = sorted({t for v in splits.values() for t in v})
    meta = DatasetMeta(name="tiny", version="1", fs=FS, segments=("imu",), splits=splits)
    with DatasetWriter(path, meta) as w:
        for i, tid in enumerate(ids):
            w.add(_trial(tid, i))
    return Dataset(path)


def test_parse_grid() -> None:
    assert parse_grid("beta=0.01:0.03:3") == {"beta": [0.01, 0.02, 0.03]}
    assert parse_grid(["kp=1,2", "ki=0:0:1"]) == {"kp": [1.0, 2.0], "ki": [0.0]}
    for bad in ("beta", "beta=1:2", "beta=1:2:0", "beta=a:b:3", "=1,2", "beta=", "beta=0:1:2.5"):
        with pytest.raises(ValueError, match="grid"):
            parse_grid(bad)
    with pytest.raises(ValueError, match="twice"):
        parse_grid(["beta=1", "beta=2"])


def test_tune_picks_the_lowest_mean_error(tmp_path: Path) -> None:
    ds = _dataset(tmp_path / "d.h5", {"train": ["a", "b"], "val": ["c", "d"], "test": ["e"]})
    res = tune("madgwick-marg", ds, "val", {"beta": [0.0, 0.05, 0.3]})
    assert len(res.table) == 3 and res.label == "" and not res.tuned_on_test
    assert res.best_score == pytest.approx(res.table["mean_total_rmse_deg"].min())
    # beta = 0 is gyro integration with a biased gyro: clearly worse than any correction.
    worst = res.table.set_index("beta").loc[0.0, "mean_total_rmse_deg"]
    assert res.best_params["beta"] > 0 and worst > res.best_score + 1.0
    # The table's mean equals the mean of the per-trial values it was built from.
    sub = res.per_trial[res.per_trial["beta"] == res.best_params["beta"]]
    assert len(sub) == 2 and sub["total_rmse_deg"].mean() == pytest.approx(res.best_score)
    text = format_result(res)
    assert "best" in text and "over 2 trials" in text and "2.0000" not in text  # the count, not a float column


def test_tune_refuses_test_when_other_splits_exist(tmp_path: Path) -> None:
    ds = _dataset(tmp_path / "d.h5", {"val": ["a"], "test": ["b"]})
    with pytest.raises(ValueError, match="refusing to tune on 'test'"):
        tune("madgwick-marg", ds, "test", {"beta": [0.1]})
    with pytest.raises(ValueError, match="no split"):
        tune("madgwick-marg", ds, "train", {"beta": [0.1]})
    with pytest.raises(ValueError, match="no parameter"):
        tune("madgwick-marg", ds, "val", {"gain": [0.1]})


def test_tune_on_test_only_dataset_is_labelled(tmp_path: Path) -> None:
    ds = _dataset(tmp_path / "d.h5", {"test": ["a", "b"]})
    res = tune("mahony-marg", ds, "test", {"kp": [0.5, 1.0], "ki": [0.0]}, jobs=2)
    assert res.tuned_on_test and res.label == TEST_LABEL
    assert len(res.table) == 2 and "NOTE" in format_result(res)
