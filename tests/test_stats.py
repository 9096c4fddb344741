"""Descriptive statistics and split tables on constructed data with known moments."""

import numpy as np
import pytest

from imubench.data.stats import descriptive_table, split_table
from imubench.data.trial import Trial


class _FakeDataset:
    def __init__(self, trials):
        self._t = {t.id: t for t in trials}
        self.splits = {"train": [trials[0].id, trials[1].id], "test": [trials[2].id]}
        self.trial_ids = list(self._t)

    def trial(self, tid):
        return self._t[tid]

    def split(self, name):
        return self.splits[name]


def _trial(i, subject, rng, n):
    q = np.zeros((n, 2, 4))
    q[..., 0] = 1
    return Trial(
        id=f"t{i}",
        subject=subject,
        sequence="task",
        repetition="rep1",
        fs=60.0,
        segments=("a", "b"),
        acc=rng.normal(0.5, 2.0, (n, 2, 3)),
        gyr=rng.exponential(1.0, (n, 2, 3)),
        mag=rng.uniform(-1, 1, (n, 2, 3)),
        quat=q,
    )


def test_descriptive_table_matches_known_distributions():
    rng = np.random.default_rng(0)
    ds = _FakeDataset([_trial(i, s, rng, 20000) for i, s in enumerate(["s0", "s1", "s1"])])
    df = descriptive_table(ds)
    assert list(df.columns) == ["mean", "std", "min", "max", "kurtosis", "skewness"]
    assert df.loc["Acc", "mean"] == pytest.approx(0.5, abs=0.02)
    assert df.loc["Acc", "std"] == pytest.approx(2.0, rel=0.01)
    assert df.loc["Acc", "kurtosis"] == pytest.approx(0.0, abs=0.05)
    assert df.loc["Gyr", "skewness"] == pytest.approx(2.0, abs=0.1)  # exponential: skew 2, excess kurtosis 6
    assert df.loc["Gyr", "kurtosis"] == pytest.approx(6.0, abs=0.6)
    assert df.loc["Mag", "kurtosis"] == pytest.approx(-1.2, abs=0.05)  # uniform
    allv = np.concatenate([ds.trial(t).acc.ravel() for t in ds.trial_ids])
    assert df.loc["Acc", "min"] == allv.min() and df.loc["Acc", "max"] == allv.max()


def test_split_table_counts_subjects_trials_samples():
    rng = np.random.default_rng(1)
    ds = _FakeDataset([_trial(0, "s0", rng, 10), _trial(1, "s1", rng, 20), _trial(2, "s1", rng, 5)])
    df = split_table(ds)
    assert df.loc["train"].tolist() == [2, 2, 30]
    assert df.loc["test"].tolist() == [1, 1, 5]
