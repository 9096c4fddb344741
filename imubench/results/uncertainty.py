"""Uncertainty of pooled QAD means: the subject-level (cluster) bootstrap and rank groups.

Errors are tied to the person wearing the sensors (a mounting, a gait, a body), so the trials of one subject are
not independent draws. The default resampling is therefore two-stage: draw the subjects with replacement and,
within each drawn subject, its trials with replacement; each replicate's statistic is the pooled mean (trial
means weighted by their valid-sample counts, the board's figure). ``resampling="trial"`` resamples trials as if
they were independent, and is labelled so wherever it is shown.

An interval over fewer than :data:`FEW_SUBJECTS` subjects is printed but marked ``few subjects``: no interval
computed from two people can say how a third will do. With fewer than two subjects there is no subject-level
interval at all, only the note ``interval needs >= 2 subjects``.

Values are degrees; arrays are ``(N,)`` over trials or ``(R, N)`` over rows (estimators) and trials, the trials in
the same order for every row.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imubench.errors import InputError

#: Bootstrap replicates by default; 10 000 keeps the 2.5 % and 97.5 % percentiles stable to about 0.01°.
N_BOOT = 10_000
#: Below this many subjects an interval is marked "few subjects".
FEW_SUBJECTS = 5
FEW_SUBJECTS_NOTE = "few subjects"
NEEDS_TWO_NOTE = "interval needs >= 2 subjects"
Resampling = Literal["subject", "trial"]
RESAMPLINGS: tuple[str, ...] = ("subject", "trial")


@dataclass(frozen=True)
class Interval:
    """A point estimate with its 95 % percentile bootstrap interval (``low``/``high`` None when none exists)."""

    estimate: float
    low: float | None
    high: float | None
    resampling: str
    n_subjects: int
    n_trials: int
    n_boot: int
    note: str = ""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready record: ``{estimate, ci95: [lo, hi] | None, resampling, n_subjects, n_trials, n_boot, note}``."""
        record = asdict(self)
        low, high = record.pop("low"), record.pop("high")
        record["ci95"] = None if low is None else [low, high]
        return record

    def describe(self) -> str:
        """One line, e.g. ``[8.12, 9.20] (subject bootstrap, 2 subjects: few subjects)``."""
        what = f"{self.resampling} bootstrap, {self.n_subjects} subjects" if self.resampling == "subject" else \
            f"trial bootstrap, {self.n_trials} trials"  # fmt: skip
        if self.low is None:
            return f"no interval ({what}: {self.note})"
        return f"[{self.low:.2f}, {self.high:.2f}] ({what}{': ' + self.note if self.note else ''})"


def check_options(resampling: str, n_boot: int) -> None:
    """Refuse a resampling other than :data:`RESAMPLINGS` or a replicate count that is not a positive integer."""
    if resampling not in RESAMPLINGS:
        raise InputError(f"resampling must be one of {', '.join(RESAMPLINGS)}, got {resampling!r}")
    if isinstance(n_boot, bool) or not isinstance(n_boot, int) or n_boot < 1:
        raise InputError(f"n_boot must be a positive number of bootstrap resamples, got {n_boot!r}")


def interval_note(resampling: str, n_subjects: int) -> str:
    """What to say beside an interval over ``n_subjects``: :data:`NEEDS_TWO_NOTE` (there is none),
    :data:`FEW_SUBJECTS_NOTE` (fewer than :data:`FEW_SUBJECTS`) or nothing; trial resampling gets no note."""
    if resampling != "subject":
        return ""
    return NEEDS_TWO_NOTE if n_subjects < 2 else FEW_SUBJECTS_NOTE if n_subjects < FEW_SUBJECTS else ""


def _check(resampling: str, n_boot: int, n_trials: int, n_subjects_given: int) -> None:
    check_options(resampling, n_boot)
    if n_trials == 0:
        raise InputError("no trials to resample")
    if n_subjects_given != n_trials:
        raise InputError(f"one subject per trial expected: {n_trials} trials but {n_subjects_given} subjects given")


def resample(subjects: Sequence[str], n_boot: int = N_BOOT, seed: int = 0, resampling: Resampling = "subject"
             ) -> tuple[NDArray[np.intp], NDArray[np.bool_]]:  # fmt: skip
    """Trial indices of ``n_boot`` replicates: ``(idx, used)``, both ``(n_boot, M)``; ``used`` masks the padding.

    ``subject``: ``G`` subjects drawn with replacement, each contributing as many of its own trials (drawn with
    replacement) as it has; ``trial``: ``N`` trials drawn with replacement. Seeded, so an interval is reproducible;
    every row compared with the same ``seed`` sees the same replicates (paired differences).
    """
    _check(resampling, n_boot, len(subjects), len(subjects))
    rng = np.random.default_rng(seed)
    n = len(subjects)
    if resampling == "trial":
        idx = rng.integers(0, n, size=(n_boot, n))
        return idx, np.ones(idx.shape, dtype=bool)
    _, inverse = np.unique(np.asarray(subjects, dtype=str), return_inverse=True)
    members = [np.flatnonzero(inverse == g) for g in range(int(inverse.max()) + 1)]
    sizes = np.array([len(m) for m in members])
    table = np.zeros((len(members), sizes.max()), dtype=np.intp)
    for g, m in enumerate(members):
        table[g, : len(m)] = m
    drawn = rng.integers(0, len(members), size=(n_boot, len(members)))
    counts = sizes[drawn][..., None]  # (n_boot, G, 1)
    position = np.minimum((rng.random((n_boot, len(members), sizes.max())) * counts).astype(np.intp), counts - 1)
    used = np.arange(sizes.max()) < counts
    return table[drawn[..., None], position].reshape(n_boot, -1), used.reshape(n_boot, -1)


def _clean(values: ArrayLike, weights: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    v = np.asarray(values, dtype=np.float64)
    w = np.broadcast_to(np.asarray(weights, dtype=np.float64), v.shape)
    if np.any(w < 0) or not np.all(np.isfinite(w)):
        raise InputError("trial weights (valid-sample counts) must be finite and >= 0")
    w = np.where(np.isfinite(v), w, 0.0)  # a trial without a finite mean carries no weight
    return np.where(w > 0, v, 0.0), w


def replicate_counts(idx: NDArray[np.intp], used: NDArray[np.bool_], n_trials: int) -> NDArray[np.float64]:
    """How often each of ``n_trials`` trials is drawn in each replicate of :func:`resample`: ``(n_boot, N)``."""
    n_boot = idx.shape[0]
    flat = (np.arange(n_boot)[:, None] * n_trials + idx)[used]
    return np.bincount(flat, minlength=n_boot * n_trials).reshape(n_boot, n_trials).astype(np.float64)


def replicate_means(values: ArrayLike, weights: ArrayLike, counts: NDArray[np.float64]) -> NDArray[np.float64]:
    """Pooled mean of ``values`` ``(N,)`` weighted by ``weights`` ``(N,)`` in each replicate: ``(n_boot,)``.

    ``counts`` are the replicates as :func:`replicate_counts` gives them, shared by every row scored on the same
    trials: a replicate's mean is two dot products over the trials, not a gather over every draw (the
    leaderboard's rank groups took seconds per page that way)."""
    v, w = _clean(values, weights)
    return (counts @ (v * w)) / np.maximum(counts @ w, 1e-300)


def _pooled(values: ArrayLike, weights: ArrayLike) -> float:
    v, w = _clean(values, weights)
    return float((v * w).sum() / w.sum()) if w.sum() > 0 else float("nan")


def _interval(estimate: float, boots: NDArray[np.float64], resampling: str, n_subjects: int, n_trials: int,
              n_boot: int) -> Interval:  # fmt: skip
    low, high = (float(x) for x in np.percentile(boots, [2.5, 97.5]))
    note = interval_note(resampling, n_subjects)
    return Interval(estimate, low, high, resampling, n_subjects, n_trials, n_boot, note)


def _no_interval(estimate: float, resampling: str, n_subjects: int, n_trials: int, n_boot: int) -> Interval | None:
    if resampling == "subject" and n_subjects < 2:
        return Interval(estimate, None, None, resampling, n_subjects, n_trials, n_boot, NEEDS_TWO_NOTE)
    return None


def mean_interval(values: ArrayLike, weights: ArrayLike, subjects: Sequence[str], n_boot: int = N_BOOT,
                  seed: int = 0, resampling: Resampling = "subject") -> Interval:  # fmt: skip
    """95 % interval of the pooled mean of per-trial means ``values`` ``(N,)`` (degrees), weighted by ``weights``
    ``(N,)`` (valid samples), trials belonging to ``subjects`` ``(N,)``."""
    v = np.asarray(values, dtype=np.float64)
    _check(resampling, n_boot, v.size, len(subjects))
    estimate, n_subjects = _pooled(v, weights), len(set(subjects))
    none = _no_interval(estimate, resampling, n_subjects, v.size, n_boot)
    if none is not None:
        return none
    counts = replicate_counts(*resample(subjects, n_boot, seed, resampling), v.size)
    return _interval(estimate, replicate_means(v, weights, counts), resampling, n_subjects, v.size, n_boot)


def difference_interval(a: ArrayLike, b: ArrayLike, weights: ArrayLike, subjects: Sequence[str],
                        n_boot: int = N_BOOT, seed: int = 0, resampling: Resampling = "subject"
                        ) -> Interval:  # fmt: skip
    """95 % interval of ``pooled(a) − pooled(b)`` for two estimators scored on the same trials (paired: both
    means come from the same replicates). ``a``, ``b``, ``weights``, ``subjects``: ``(N,)``; degrees."""
    va, vb = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if va.shape != vb.shape:
        raise InputError(f"the two estimators cover different trials ({va.size} vs {vb.size})")
    _check(resampling, n_boot, va.size, len(subjects))
    # Trials either estimator could not score are left out of both, so the two means cover the same samples.
    w = np.where(np.isfinite(va) & np.isfinite(vb), np.asarray(weights, dtype=np.float64), 0.0)
    estimate, n_subjects = _pooled(va, w) - _pooled(vb, w), len(set(subjects))
    none = _no_interval(estimate, resampling, n_subjects, va.size, n_boot)
    if none is not None:
        return none
    counts = replicate_counts(*resample(subjects, n_boot, seed, resampling), va.size)
    boots = replicate_means(va, w, counts) - replicate_means(vb, w, counts)
    return _interval(estimate, boots, resampling, n_subjects, va.size, n_boot)


@dataclass(frozen=True)
class RankGroups:
    """Rank group per row (1 = the best group; None when no interval exists), in the rows' given order, with
    each row's interval of its difference to its group's best (the best row itself: None) and the interval of its
    own pooled mean (the same replicates: equal to :func:`mean_interval` with the same seed)."""

    groups: list[int | None]
    differences: list[Interval | None]
    means: list[Interval]
    note: str = ""


def rank_groups(values: ArrayLike, weights: ArrayLike, subjects: Sequence[str], n_boot: int = N_BOOT,
                seed: int = 0, resampling: Resampling = "subject") -> RankGroups:  # fmt: skip
    """Rank groups of ``R`` rows scored on the same ``N`` trials: ``values``, ``weights`` ``(R, N)``.

    Rows are taken in order of their pooled mean. The best row opens group 1; each next row joins the current
    group while the 95 % interval of its difference to the group's best includes 0, and otherwise opens the next
    group and becomes its best. So rows in one group are not shown apart by these trials and subjects.
    """
    v = np.atleast_2d(np.asarray(values, dtype=np.float64))
    w = np.broadcast_to(np.asarray(weights, dtype=np.float64), v.shape)
    _check(resampling, n_boot, v.shape[1], len(subjects))
    n_subjects, n = len(set(subjects)), v.shape[1]
    means = [_pooled(v[r], w[r]) for r in range(len(v))]
    if resampling == "subject" and n_subjects < 2:
        alone = [Interval(m, None, None, resampling, n_subjects, n, n_boot, NEEDS_TWO_NOTE) for m in means]
        return RankGroups([None] * len(v), [None] * len(v), alone, NEEDS_TWO_NOTE)
    counts = replicate_counts(*resample(subjects, n_boot, seed, resampling), n)
    boots = [replicate_means(v[r], w[r], counts) for r in range(len(v))]
    own = [_interval(means[r], boots[r], resampling, n_subjects, n, n_boot) for r in range(len(v))]
    order = sorted(range(len(v)), key=lambda r: (np.isnan(means[r]), means[r]))
    groups: list[int | None] = [None] * len(v)
    differences: list[Interval | None] = [None] * len(v)
    group, best = 1, order[0]
    groups[best] = group
    for r in order[1:]:
        diff = _interval(means[r] - means[best], boots[r] - boots[best], resampling, n_subjects, n, n_boot)
        assert diff.low is not None
        if diff.low > 0:  # clearly worse than the group's best: a new group, led by this row
            group, best = group + 1, r
            diff = None
        groups[r], differences[r] = group, diff
    return RankGroups(groups, differences, own, interval_note(resampling, n_subjects))
