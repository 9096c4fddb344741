"""What the simulator knows beyond the stored file: the true keypoint positions of a synthetic trial, and
how far the suite's kinematic model (:mod:`imubench.body.kinematics`) is from them (the floor of any position error).

A synthetic trial stores the true segment origins (``pos``, m, NWU world); those are keypoints ``0..S-1``.
The distal keypoints (head top, fingertips, toes) are the ends of the simulator's own bones, scaled to the
subject's height (drawn again from the seed, exactly as the generator drew it). Nothing is regenerated.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from imubench import rotations as rot
from imubench.body import kinematics as kin
from imubench.data.synth.body import REFERENCE_HEIGHT, SKELETONS
from imubench.data.synth.population import subject_height
from imubench.data.trial import Trial
from imubench.errors import InputError

Array = NDArray[np.float64]


def true_keypoints(trial: Trial, seed: int) -> Array:
    """The simulator's keypoint positions ``(T, K, 3)`` (m, NWU world) of a synthetic trial made with ``seed``,
    in the keypoint order of :func:`imubench.body.kinematics.skeleton_for` ``(trial.segments)``."""
    sk = kin.skeleton_for(trial.segments)
    if trial.pos is None:
        raise InputError(f"trial {trial.id!r} stores no segment positions (pos); only synthetic trials have them")
    model = SKELETONS[sk.name]
    scale = subject_height(sk.name, trial.subject, seed) / REFERENCE_HEIGHT
    pos = np.asarray(trial.pos, np.float64)
    q = np.asarray(trial.quat, np.float64)
    out = np.empty((trial.n_samples, sk.n_keypoints, 3))
    for b in sk.bones:
        if not b.dummy:
            # Keypoint i is the origin of segment i in both sets, so the stored origins place 0..S-1.
            assert b.start == b.segment, "kinematic keypoints 0..S-1 must be the segment origins"
            out[:, b.start] = pos[:, b.segment]
    for b in sk.bones:
        if not b.dummy and b.end >= len(sk.segments):  # a distal end: no stored origin there
            out[:, b.end] = pos[:, b.segment] + rot.rotate(q[:, b.segment], model.bones[b.segment] * scale)
    return out


def model_floor(dataset: Any, split: str = "test", subject_lengths: bool = False) -> dict[str, Any]:
    """Root-relative position error (cm) of the kinematic model against the simulator's true keypoints.

    Both skeletons are placed with the root (pelvis) at the origin; the model is fed the *reference*
    orientations, so what is left is the model's own error (bone directions and lengths). ``subject_lengths``
    scales the default lengths by each subject's height / 1.71 m, which separates length from geometry.
    Returns ``{summary, per_keypoint}`` in :class:`imubench.metrics.PooledStats` form (over non-root keypoints).
    """
    from imubench.metrics import PooledStats

    sk = kin.skeleton_for(dataset.segments)
    seed = int(dataset.seed or 0)
    scored = kin.scored_keypoints(sk)
    pooled = PooledStats(n_segments=len(scored))
    for tid in dataset.split(split):
        trial = dataset.trial(tid)
        scale = subject_height(sk.name, trial.subject, seed) / REFERENCE_HEIGHT if subject_lengths else 1.0
        truth = true_keypoints(trial, seed)
        model = kin.forward_kinematics(trial.quat, sk, scale=scale)
        err = kin.CM * np.linalg.norm(model - (truth - truth[:, sk.root : sk.root + 1]), axis=-1)
        pooled.add(err[:, scored])
    names = [sk.keypoints[k] for k in scored]
    rows = [{"keypoint": r["segment"], "pos_mean_cm": r["qad_mean_deg"], "pos_median_cm": r["qad_median_deg"],
             "pos_p95_cm": r["qad_p95_deg"]} for r in pooled.per_segment(names)]  # fmt: skip
    summary = {"dataset": dataset.name, "split": split, "subject_lengths": subject_lengths,
               "pos_mean_cm": pooled.mean, "pos_std_cm": pooled.std, "pos_rmse_cm": pooled.rmse,
               "n_values": pooled.count}  # fmt: skip
    return {"summary": summary, "per_keypoint": rows}
