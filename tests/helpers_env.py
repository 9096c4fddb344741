"""Helpers for the env, wrapper, checks and example tests: tiny canonical datasets and episode drivers."""

from __future__ import annotations

import functools
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from imubench.data import Dataset
from imubench.data.catalog import DATASETS, dataset_path
from imubench.data.segments import ERGOWEAR, MTWAWINDA, SINGLE_IMU
from imubench.data.toy import write_toy_dataset

SEGMENTS = {"cip-ergowear": ERGOWEAR.segments, "cip-mtwawinda": MTWAWINDA.segments, "broad": SINGLE_IMU.segments}


def toy_file(path: Path, n_segments: int = 3, n_samples: int = 60, splits: dict[str, int] | None = None,
             seed: int = 0, name: str = "toy") -> Dataset:  # fmt: skip
    """Write a toy dataset with ``n_segments`` segments and return it opened."""
    segments = tuple(f"seg{i}" for i in range(n_segments))
    write_toy_dataset(path, name=name, segments=segments, splits=splits or {"train": 1, "test": 2},
                      n_samples=n_samples, seed=seed)  # fmt: skip
    return Dataset(path)


def install_imported(name: str, n_samples: int = 60, splits: dict[str, int] | None = None) -> Dataset:
    """Put a toy stand-in for the imported catalog dataset ``name`` where the catalog looks for it."""
    assert DATASETS[name].kind == "imported"
    path = dataset_path(name)
    write_toy_dataset(path, name=name, segments=SEGMENTS[name], splits=splits or {"train": 1, "test": 2},
                      n_samples=n_samples, fs=DATASETS[name].fs)  # fmt: skip
    return Dataset(path)


def synth_available() -> bool:
    from imubench.data import synth

    return hasattr(synth, "generate_dataset") and hasattr(synth, "resolve_scale")


@functools.cache
def synth_small(name: str) -> Dataset:
    """The small-scale synthetic dataset (generated once per session in the session data home)."""
    if not synth_available():
        pytest.skip("the synthetic datasets (imubench.data.synth.generate_dataset) are not available yet")
    from imubench.data import load_dataset

    return load_dataset(name, scale="small")


def reference(dataset: Dataset, trial_id: str) -> np.ndarray:
    """The reference quaternions ``(T, S, 4)`` float64, as the env scores them."""
    return np.asarray(dataset.trial(trial_id).quat, dtype=np.float64)


def drive(env: Any, policy: Callable[[int, dict[str, np.ndarray]], np.ndarray], **reset_kwargs: Any) -> dict[str, Any]:
    """Run one episode; ``policy(k, obs)`` gives the action for sample ``k``. Returns everything seen."""
    obs, info = env.reset(**reset_kwargs)
    seen: dict[str, Any] = {"reset_info": info, "obs": [obs], "rewards": [], "infos": [], "truncated": [],
                            "terminated": []}  # fmt: skip
    k = 0
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(k, obs))
        seen["obs"].append(obs)
        for key, v in (("rewards", reward), ("infos", info), ("truncated", truncated), ("terminated", terminated)):
            seen[key].append(v)
        k += 1
        if terminated or truncated:
            return seen
