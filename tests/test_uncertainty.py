"""The subject-level (cluster) bootstrap and rank groups, on constructed cases with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from imubench.errors import InputError
from imubench.results.uncertainty import (
    FEW_SUBJECTS_NOTE,
    NEEDS_TWO_NOTE,
    difference_interval,
    mean_interval,
    rank_groups,
    replicate_counts,
    replicate_means,
    resample,
)


def test_two_subjects_interval_spans_the_two_per_subject_differences() -> None:
    # Within each subject every trial has the same difference, so only the subject draw matters:
    # replicates are d1 (both draws subject 1), the mean, or d2, and the 95 % interval is [d1, d2].
    subjects = ["s1"] * 6 + ["s2"] * 6
    a = np.array([10.0] * 6 + [12.0] * 6)
    b = np.array([11.21] * 6 + [13.06] * 6)  # differences -1.21 and -1.06
    iv = difference_interval(a, b, np.ones(12), subjects, n_boot=2000)
    assert iv.low == pytest.approx(-1.21) and iv.high == pytest.approx(-1.06)
    assert iv.estimate == pytest.approx((-1.21 - 1.06) / 2)
    assert iv.n_subjects == 2 and iv.note == FEW_SUBJECTS_NOTE
    # The trial bootstrap of the same data claims far more certainty.
    trial = difference_interval(a, b, np.ones(12), subjects, n_boot=2000, resampling="trial")
    assert trial.high - trial.low < iv.high - iv.low and trial.note == ""


def test_many_identical_subjects_shrink_to_the_trial_level_interval() -> None:
    rng = np.random.default_rng(3)
    one_subject = rng.normal(5.0, 2.0, size=8)
    values = np.tile(one_subject, 60)  # 60 subjects, each the same 8 trials
    subjects = [f"s{i}" for i in range(60) for _ in range(8)]
    weights = np.ones(values.size)
    by_subject = mean_interval(values, weights, subjects, n_boot=4000)
    by_trial = mean_interval(values, weights, subjects, n_boot=4000, resampling="trial")
    width_s, width_t = by_subject.high - by_subject.low, by_trial.high - by_trial.low
    assert width_s == pytest.approx(width_t, rel=0.1)
    assert by_subject.note == ""  # 60 subjects: not few


def test_a_subject_effect_widens_the_interval_beyond_the_trial_level_one() -> None:
    rng = np.random.default_rng(4)
    offsets = rng.normal(0.0, 3.0, size=8)  # a per-subject offset, as measured on MTw
    values = np.concatenate([o + rng.normal(8.0, 0.5, size=10) for o in offsets])
    subjects = [f"s{i}" for i in range(8) for _ in range(10)]
    s = mean_interval(values, np.ones(80), subjects)
    t = mean_interval(values, np.ones(80), subjects, resampling="trial")
    assert (s.high - s.low) > 2 * (t.high - t.low)
    assert s.low < s.estimate < s.high


def test_pooled_mean_weights_trials_by_valid_samples_and_drops_nan_trials() -> None:
    iv = mean_interval([10.0, 20.0, np.nan], [3, 1, 5], ["a", "b", "b"], n_boot=200)
    assert iv.estimate == pytest.approx((10 * 3 + 20) / 4)


def test_one_subject_gets_a_note_not_a_number() -> None:
    iv = mean_interval([1.0, 2.0, 3.0], [1, 1, 1], ["only"] * 3)
    assert iv.low is None and iv.high is None and iv.note == NEEDS_TWO_NOTE
    assert iv.to_dict()["ci95"] is None and NEEDS_TWO_NOTE in iv.describe()
    alone = rank_groups([[1.0, 2.0], [3.0, 4.0]], [1, 1], ["x", "x"])
    assert alone.groups == [None, None] and all(m.low is None and m.note == NEEDS_TWO_NOTE for m in alone.means)
    # Trials can still be resampled, labelled as such.
    assert mean_interval([1.0, 2.0, 3.0], [1, 1, 1], ["only"] * 3, resampling="trial").low is not None


def test_subject_resampling_draws_whole_subjects_with_their_own_trials() -> None:
    subjects = ["a"] * 3 + ["b"] * 1 + ["c"] * 2
    owner = np.array(subjects)
    idx, used = resample(subjects, n_boot=500, seed=1)
    blocks, masks = idx.reshape(500, 3, 3), used.reshape(500, 3, 3)  # 3 subject draws, padded to 3 trials
    for block, mask in zip(blocks.reshape(-1, 3), masks.reshape(-1, 3), strict=True):
        drawn = owner[block[mask]]
        assert len(set(drawn)) == 1  # one drawn subject's trials only
        assert mask.sum() == subjects.count(drawn[0])  # as many as that subject has
    assert len({tuple(b) for b in owner[blocks[:, 0, 0]]}) == 3  # every subject gets drawn
    assert resample(subjects, 10, seed=2)[0].tolist() == resample(subjects, 10, seed=2)[0].tolist()


def test_replicate_counts_give_the_means_of_the_drawn_trials() -> None:
    """The count form of a replicate's pooled mean (two dot products) equals gathering every draw, NaN trials
    carrying no weight, and each replicate's counts add up to its number of drawn trials."""
    rng = np.random.default_rng(3)
    subjects = [f"s{i}" for i in range(6) for _ in range(1 + i % 3)]
    values, weights = rng.normal(10, 3, len(subjects)), rng.integers(50, 500, len(subjects)).astype(float)
    values[4] = np.nan
    idx, used = resample(subjects, n_boot=300, seed=4)
    counts = replicate_counts(idx, used, len(subjects))
    assert np.array_equal(counts.sum(axis=1), used.sum(axis=1))
    w = np.where(np.isfinite(values), weights, 0.0)
    v = np.where(w > 0, values, 0.0)
    drawn = np.where(used, w[idx], 0.0)
    gathered = (v[idx] * drawn).sum(axis=1) / drawn.sum(axis=1)
    assert np.allclose(replicate_means(values, weights, counts), gathered, rtol=1e-13, atol=0)


def test_rank_groups_on_constructed_rows() -> None:
    rng = np.random.default_rng(5)
    subjects = [f"s{i}" for i in range(12) for _ in range(5)]
    base = np.repeat(rng.normal(0.0, 1.0, size=12), 5) + rng.normal(0.0, 0.3, size=60)
    shifts = [10.0,   # best
              10.02,  # indistinguishable from the best
              14.0,   # clearly worse: opens group 2
              14.01,  # with it
              20.0]  # group 3  # fmt: skip
    # Each row has its own per-trial noise: a difference that is the same on every trial would be real.
    rows = np.stack([base + shift + rng.normal(0.0, 0.5, size=60) for shift in shifts])
    order = [3, 0, 4, 1, 2]  # rows need not be given sorted
    result = rank_groups(rows[order], np.ones(60), subjects)
    assert result.groups == [2, 1, 3, 1, 2]
    assert result.differences[1] is None  # the best of group 1
    diff = result.differences[3]
    assert diff is not None and diff.low <= 0 <= diff.high
    # Each row's own interval comes from the same replicates: exactly mean_interval's with the same seed.
    for row, iv in zip(rows[order], result.means, strict=True):
        assert iv == mean_interval(row, np.ones(60), subjects)


def test_bad_input_is_named() -> None:
    with pytest.raises(InputError, match="resampling must be one of"):
        mean_interval([1.0], [1], ["a"], resampling="trials")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="one subject per trial"):
        mean_interval([1.0, 2.0], [1, 1], ["a"])
    with pytest.raises(InputError, match="n_boot"):
        mean_interval([1.0, 2.0], [1, 1], ["a", "b"], n_boot=0)
    with pytest.raises(InputError, match="different trials"):
        difference_interval([1.0, 2.0], [1.0], [1, 1], ["a", "b"])
