"""Subjects and trial plans of the simulated datasets, mirroring the paper's split table.

Trial counts per split are exact at every scale (Ergowear 184/24/51, MTw Awinda 117/20/41; training
splits only hold task/circuit/sequence/random trials). At scale 1.0 the durations are set so that the
samples per split after pre-processing (60 Hz, N-pose removed) equal the paper's table
(Ergowear 773.6k/101.9k/236.4k, MTw 480.1k/73.2k/188.5k); ``scale`` multiplies every duration.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

from imubench.data.splits import SPLITS_V1, TRAIN_SEQUENCES

#: Samples per split at 60 Hz in the paper's Table "Data Splits".
PAPER_SAMPLES: dict[str, dict[str, int]] = {
    "ergowear": {"train": 773_600, "val": 101_900, "test": 236_400},
    "mtwawinda": {"train": 480_100, "val": 73_200, "test": 188_500},
}
#: Trials per split in the paper's table.
PAPER_TRIALS: dict[str, dict[str, int]] = {
    "ergowear": {"train": 184, "val": 24, "test": 51},
    "mtwawinda": {"train": 117, "val": 20, "test": 41},
}
#: Relative duration of each trial type (calibration and validation trials are short).
TYPE_WEIGHT = {"task": 1.0, "circuit": 1.0, "sequence": 1.1, "random": 0.9, "calibration": 0.5, "validation": 0.35}
#: Shortest simulated movement after the N-pose (s), whatever the scale.
MIN_DURATION = 2.0
OUTPUT_FS = 60.0

HEIGHT_MEAN_CM = 171.0
HEIGHT_STD_CM = 8.6


@dataclass(frozen=True)
class TrialPlan:
    """One trial to simulate: who, what, which split, and its movement length at scale 1 (s, after the N-pose)."""

    subject: str
    sequence: str
    repetition: str
    split: str
    duration: float

    @property
    def id(self) -> str:
        return f"{self.subject}_{self.sequence}_{self.repetition}"


def _reps(n: int) -> list[str]:
    return [f"rep{i + 1}" for i in range(n)]


def _composition(family: str) -> list[tuple[str, str, str, str]]:
    """(subject, sequence, repetition, split) of every trial; counts match :data:`PAPER_TRIALS`."""
    out: list[tuple[str, str, str, str]] = []
    sp = SPLITS_V1[family]
    main = TRAIN_SEQUENCES
    if family == "ergowear":
        for j, s in enumerate(sp["train"]):
            for seq in main:
                out += [(s, seq, r, "train") for r in _reps(3)]
            if j < 4:  # 15 × 12 + 4 = 184
                out.append((s, main[j], "rep4", "train"))
        for s in sp["val"]:  # 4 × 6 = 24
            out += [(s, seq, "rep1", "val") for seq in ("calibration", *main)]
            out.append((s, "validation", "t01", "val"))
        for j, s in enumerate(sp["test"]):  # 26 + 25 = 51
            for seq in main:
                out += [(s, seq, r, "test") for r in _reps(3)]
            out += [(s, "calibration", r, "test") for r in _reps(2)]
            out += [(s, "validation", f"t{k + 1:02d}", "test") for k in range(12 - j)]
    else:
        for j, s in enumerate(sp["train"]):
            for seq in main:
                out += [(s, seq, r, "train") for r in _reps(4)]
            if j < 5:  # 7 × 16 + 5 = 117
                out.append((s, main[j % 4], "rep5", "train"))
        for s in sp["val"]:  # 20
            for seq in ("calibration", *main):
                out += [(s, seq, r, "val") for r in _reps(4)]
        for j, s in enumerate(sp["test"]):  # 21 + 20 = 41
            for seq in ("calibration", *main):
                out += [(s, seq, r, "test") for r in _reps(4)]
            if j == 0:
                out.append((s, "calibration", "rep5", "test"))
    return out


def trial_plans(family: str, seed: int) -> list[TrialPlan]:
    """Every trial of ``family`` ("ergowear"/"mtwawinda") with durations that reproduce the paper's samples."""
    if family not in PAPER_SAMPLES:
        raise KeyError(f"unknown dataset family {family!r}; expected one of {sorted(PAPER_SAMPLES)}")
    comp = _composition(family)
    rng = np.random.default_rng([seed, zlib.crc32(family.encode()), 7])
    weights = np.array([TYPE_WEIGHT[c[1]] for c in comp]) * np.exp(0.2 * rng.standard_normal(len(comp)))
    dur = np.zeros(len(comp))
    for split, target in PAPER_SAMPLES[family].items():
        sel = np.array([c[3] == split for c in comp])
        dur[sel] = target / OUTPUT_FS * weights[sel] / weights[sel].sum()
    return [TrialPlan(s, q, r, sp, float(d)) for (s, q, r, sp), d in zip(comp, dur, strict=True)]


def subject_height(family: str, subject: str, seed: int) -> float:
    """Body height (m) of a subject, drawn from the paper's 171 ± 8.6 cm."""
    rng = np.random.default_rng([seed, zlib.crc32(family.encode()), zlib.crc32(subject.encode()), 1])
    return float(np.clip(rng.normal(HEIGHT_MEAN_CM, HEIGHT_STD_CM), 150.0, 195.0) / 100.0)
