"""Tiny self-consistent MARG recordings built in memory from :mod:`imubench.rotations`.

They need no files and no simulator: ``check_estimator`` uses one as its default recording, and the
tests write a few into a canonical dataset file. The motion is a smooth random rotation per segment;
readings are exact up to small white noise, so a reasonable estimator tracks it closely.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from imubench import rotations as rot
from imubench.data.format import DatasetMeta, DatasetWriter
from imubench.data.trial import Trial

#: Earth field in the NWU world frame, normalised, dip 60 degrees (points north and down).
EARTH_FIELD = np.array([np.cos(np.radians(60.0)), 0.0, -np.sin(np.radians(60.0))])


def toy_trial(
    n_samples: int = 600,
    segments: Sequence[str] = ("pelvis", "upper_arm", "forearm"),
    fs: float = 60.0,
    seed: int = 0,
    trial_id: str = "toy00_walk_1",
    subject: str = "toy00",
    sequence: str = "walk",
    noise: float = 1e-3,
) -> Trial:
    """One recording of ``len(segments)`` segments for ``n_samples`` samples at ``fs`` Hz.

    Arrays are ``(T, S, C)``: acc in g (specific force, segment frame), gyr rad/s (mean rate over
    ``(k-1, k]``), mag normalised (|B| = 1), reference ``quat`` ``(w, x, y, z)`` segment->NWU world.
    Deterministic in ``seed``.
    """
    if n_samples < 2:
        raise ValueError(f"a toy trial needs at least 2 samples, got n_samples={n_samples}")
    rng = np.random.default_rng(seed)
    s = len(segments)
    t = np.arange(n_samples) / fs
    # Body rate: a few random sines per axis (0.1-0.8 Hz, about 1 rad/s RMS), as human limbs move.
    freq = rng.uniform(0.1, 0.8, size=(3, s, 3))
    phase = rng.uniform(0.0, 2 * np.pi, size=(3, s, 3))
    amp = rng.uniform(0.3, 0.8, size=(3, s, 3))
    gyr = np.sum(amp[:, None] * np.sin(2 * np.pi * freq[:, None] * t[None, :, None, None] + phase[:, None]), axis=0)
    q = np.empty((n_samples, s, 4))
    q[0] = rot.normalize(rng.normal(size=(s, 4)))
    steps = rot.from_rotvec(gyr / fs)
    for k in range(1, n_samples):
        q[k] = rot.multiply(q[k - 1], steps[k])
    q = rot.normalize(q)
    lin = 0.05 * np.sin(2 * np.pi * 0.5 * t)[:, None, None] * np.ones((1, s, 3))  # small linear acc, in g
    acc = rot.rotate_inverse(q, rot.WORLD_UP + lin)
    mag = rot.rotate_inverse(q, EARTH_FIELD)
    acc += rng.normal(scale=noise, size=acc.shape)
    gyr = gyr + rng.normal(scale=noise, size=gyr.shape)
    mag += rng.normal(scale=noise, size=mag.shape)
    return Trial(
        id=trial_id, subject=subject, sequence=sequence, repetition="1", fs=float(fs),
        segments=tuple(segments), acc=acc.astype(np.float32), gyr=gyr.astype(np.float32),
        mag=mag.astype(np.float32), quat=q.astype(np.float32), mask=np.ones(n_samples, dtype=bool),
    )  # fmt: skip


def write_toy_dataset(
    path: str | os.PathLike[str],
    name: str = "toy",
    segments: Sequence[str] = ("pelvis", "upper_arm", "forearm"),
    splits: dict[str, int] | None = None,
    n_samples: int = 120,
    fs: float = 60.0,
    seed: int = 0,
) -> Path:
    """Write a canonical dataset of toy trials; ``splits`` maps split name -> number of trials.

    Trial ``i`` of the file is ``toy_trial(seed=seed + i)``, id ``subjectNN_walk_1``; one subject per trial.
    Returns the path written (atomically).
    """
    splits = splits or {"train": 2, "test": 2}
    meta_splits: dict[str, list[str]] = {}
    subject_splits: dict[str, list[str]] = {}
    trials = []
    i = 0
    for split, n in splits.items():
        for _ in range(n):
            subject = f"subject{i:02d}"
            tid = f"{subject}_walk_1"
            trials.append(toy_trial(n_samples, segments, fs, seed=seed + i, trial_id=tid, subject=subject))
            meta_splits.setdefault(split, []).append(tid)
            subject_splits.setdefault(split, []).append(subject)
            i += 1
    meta = DatasetMeta(
        name=name, version="test", fs=float(fs), segments=tuple(segments), splits=meta_splits,
        subject_splits=subject_splits, provenance={"generator": "imubench.envs.toy", "seed": seed},
    )  # fmt: skip
    with DatasetWriter(path, meta) as writer:
        for trial in trials:
            writer.add(trial)
    return Path(path)
