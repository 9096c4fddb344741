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


#: Rest samples for the static tilt error: gyro norm below this (rad/s) and the reference's segment-origin
#: linear acceleration (second difference of ``pos``) below this (g).
REST_GYR = 0.05
REST_LIN_G = 0.005


def error_floor(dataset: Any, split: str = "test", seconds: float = 10.0) -> pd.DataFrame:
    """How far a dataset's readings are from its reference, per segment (degrees; medians over trials).

    ``gyro_drift_deg``: QAD after integrating the gyroscope for ``seconds`` from the true start orientation
    (``q ← q ⊗ exp(½ ω dt)``); ``tilt_deg``: angle between the accelerometer and the reference's up direction
    in the segment frame, at rest samples (|ω| < :data:`REST_GYR` and the reference segment's linear
    acceleration below :data:`REST_LIN_G`; datasets without positions use |ω| alone);
    ``mag_spread_deg``: RMS angle between the world-frame magnetometer (``q ⊗ m ⊗ q*``) and its trial mean
    direction. On the ``ideal`` variant all three are near float32 precision; on ``noise-free`` they show
    what the pre-processing (static N-pose calibration) costs. Quaternions w, x, y, z, segment → NWU.
    """
    from imubench import rotations as rot
    from imubench.metrics import qad

    up = np.array([0.0, 0.0, 1.0])
    rows: dict[str, list[list[float]]] = {s: [[], [], []] for s in dataset.segments}
    for trial in dataset.trials(split):
        q = np.asarray(trial.quat, np.float64)
        gyr = np.asarray(trial.gyr, np.float64)
        acc = np.asarray(trial.acc, np.float64)
        mag = np.asarray(trial.mag, np.float64)
        dt = trial.dt()
        n = min(trial.n_samples - 1, int(round(seconds * trial.fs)))
        est = q[0].copy()
        for k in range(1, n + 1):
            est = rot.multiply(est, rot.from_rotvec(gyr[k] * dt[k]))
        drift = qad(est, q[n], degrees=True)
        rest = np.linalg.norm(gyr, axis=-1) < REST_GYR
        lin = np.zeros_like(acc)
        if trial.pos is not None and trial.n_samples > 2:
            lin = np.gradient(np.gradient(np.asarray(trial.pos, np.float64), axis=0), axis=0) * trial.fs**2 / 9.80665
            rest &= np.linalg.norm(lin, axis=-1) < REST_LIN_G
        # The specific force the reference implies (gravity plus the segment's small residual acceleration).
        up_seg = rot.rotate_inverse(q, up + lin)
        cos_t = np.sum(up_seg * acc, -1) / (np.linalg.norm(acc, axis=-1) * np.linalg.norm(up_seg, axis=-1))
        tilt = np.degrees(np.arccos(np.clip(cos_t, -1.0, 1.0)))
        m_w = rot.rotate(q, mag)
        m_w /= np.linalg.norm(m_w, axis=-1, keepdims=True)
        mean = m_w.mean(axis=0)
        mean /= np.linalg.norm(mean, axis=-1, keepdims=True)
        spread = np.degrees(np.arccos(np.clip(np.sum(m_w * mean, -1), -1.0, 1.0)))
        for s, seg in enumerate(dataset.segments):
            rows[seg][0].append(float(drift[s]))
            if rest[:, s].any():
                rows[seg][1].append(float(np.median(tilt[rest[:, s], s])))
            rows[seg][2].append(float(np.sqrt(np.mean(spread[:, s] ** 2))))
    out = {seg: {"gyro_drift_deg": np.median(v[0]), "tilt_deg": np.median(v[1]) if v[1] else np.nan,
                 "mag_spread_deg": np.median(v[2])} for seg, v in rows.items()}  # fmt: skip
    return pd.DataFrame.from_dict(out, orient="index").rename_axis("segment")
