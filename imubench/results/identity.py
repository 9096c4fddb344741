"""Identity records of what a result names: the dataset, the split, the predictions' content, JSON values."""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from imubench.scoring import PREDICTIONS_DTYPE

#: The conventions every result and predictions file states.
CONVENTION = {"quaternion": "w,x,y,z", "rotation": "segment->world", "world": "NWU", "angles": "degrees"}


def split_sha256(trial_ids: Iterable[str]) -> str:
    """SHA-256 of the sorted trial list of a split (JSON array), so two splits compare by content."""
    return hashlib.sha256(json.dumps(sorted(trial_ids)).encode()).hexdigest()


def split_record(dataset: Any, split: str) -> dict[str, Any]:
    """``{name, trials_sha256, n_trials}`` of ``split`` in ``dataset``."""
    ids = dataset.split(split)
    return {"name": split, "trials_sha256": split_sha256(ids), "n_trials": len(ids)}


def dataset_record(dataset: Any) -> dict[str, Any]:
    """``{name, version, sha256, scale, seed, release, hardware, release_check}`` of a Dataset (what result and
    predictions files name; the release is the identity, the content hash provenance)."""
    rec = dict(dataset.describe())
    rec["seed"] = getattr(dataset, "seed", None)
    if hasattr(dataset, "release") and hasattr(dataset, "trial_ids"):
        from imubench.data.release import check_release

        # Whether the file matches its release's committed fingerprint: the leaderboard ranks a row with its
        # release only then (imubench.data.release).
        rec["release_check"] = check_release(dataset).record()
    return rec


def predictions_sha256(arrays: Mapping[str, ArrayLike]) -> str:
    """Content hash of predictions at storage precision: trial ids (sorted), shapes and float32 bytes."""
    h = hashlib.sha256()
    for tid in sorted(arrays):
        a = np.ascontiguousarray(arrays[tid], dtype=PREDICTIONS_DTYPE)
        h.update(f"{tid}:{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def jsonable(obj: Any) -> Any:
    """``obj`` with numpy scalars/arrays as Python values and NaN/inf as ``None`` (JSON has no NaN)."""
    if isinstance(obj, Mapping):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, (str, int, float, bool)) or obj is None:
        return obj
    return str(obj)
