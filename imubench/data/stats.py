"""Descriptive statistics of a dataset (the paper's Table "Descriptive analysis") and its split table.

Statistics pool every value of every channel, segment, sample and trial of a sensor (acc in g, gyr in
rad/s, mag normalised), as the paper does. Kurtosis is the excess (Fisher) kurtosis. Moments are
accumulated trial by trial in float64, so memory stays bounded.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

SENSORS = ("acc", "gyr", "mag")


class _Moments:
    """Streaming power sums for mean, std, skewness and excess kurtosis (shifted for stability)."""

    def __init__(self) -> None:
        self.n = 0
        self.shift: float | None = None
        self.s = np.zeros(4)
        self.lo = np.inf
        self.hi = -np.inf

    def add(self, x: np.ndarray) -> None:
        v = np.asarray(x, dtype=np.float64).ravel()
        if v.size == 0:
            return
        if self.shift is None:
            self.shift = float(v.mean())
        d = v - self.shift
        d2 = d * d
        self.s += [d.sum(), d2.sum(), (d2 * d).sum(), (d2 * d2).sum()]
        self.n += v.size
        self.lo = min(self.lo, float(v.min()))
        self.hi = max(self.hi, float(v.max()))

    def result(self) -> dict[str, float]:
        if self.n == 0:
            raise ValueError("no samples to summarise")
        m1, m2, m3, m4 = self.s / self.n
        var = m2 - m1**2
        mu3 = m3 - 3 * m1 * m2 + 2 * m1**3
        mu4 = m4 - 4 * m1 * m3 + 6 * m1**2 * m2 - 3 * m1**4
        std = float(np.sqrt(max(var, 0.0)))
        return {
            "mean": float(m1 + (self.shift or 0.0)),
            "std": std,
            "min": self.lo,
            "max": self.hi,
            "kurtosis": float(mu4 / var**2 - 3.0) if var > 0 else float("nan"),
            "skewness": float(mu3 / var**1.5) if var > 0 else float("nan"),
        }


def descriptive_table(dataset: Any, split: str | None = None) -> pd.DataFrame:
    """Mean, std, min, max, kurtosis, skewness of acc (g), gyr (rad/s), mag (normalised), pooled.

    ``dataset`` is an :class:`imubench.data.dataset.Dataset` (anything with ``trial_ids``/``split`` and
    ``trial(id)``); ``split`` restricts to one split. Returns a DataFrame indexed by sensor.
    """
    ids = dataset.split(split) if split is not None else list(dataset.trial_ids)
    acc = {s: _Moments() for s in SENSORS}
    for tid in ids:
        tr = dataset.trial(tid)
        for s in SENSORS:
            acc[s].add(getattr(tr, s))
    rows = {s.capitalize(): acc[s].result() for s in SENSORS}
    df = pd.DataFrame.from_dict(rows, orient="index")
    df.index.name = "sensor"
    return df


def split_table(dataset: Any) -> pd.DataFrame:
    """Subjects, trials and samples per split (the paper's Table "Data Splits"), indexed by split."""
    rows = {}
    for name, ids in dataset.splits.items():
        subjects: set[str] = set()
        samples = 0
        for tid in ids:
            tr = dataset.trial(tid)
            subjects.add(tr.subject)
            samples += tr.n_samples
        rows[name] = {"subjects": len(subjects), "trials": len(ids), "samples": samples}
    order = [s for s in ("train", "val", "test") if s in rows] + [s for s in rows if s not in ("train", "val", "test")]
    df = pd.DataFrame.from_dict({k: rows[k] for k in order}, orient="index")
    df.index.name = "split"
    return df
