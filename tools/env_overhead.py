"""Measure the env's own cost per step (no estimator work): ``python tools/env_overhead.py``.

Drives whole episodes with a fixed precomputed action and reports microseconds per step, the median of
``repeats`` episodes, for the raw :class:`TrialEnv` and for the same env behind ``gymnasium.make``'s
default wrappers (order enforcing, passive checker).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
from gymnasium.wrappers import OrderEnforcing, PassiveEnvChecker

from imubench.data.toy import write_toy_dataset
from imubench.envs.trial_env import TrialEnv


def _episode_us(env: gymnasium.Env, action: np.ndarray) -> float:
    env.reset(seed=0)
    n = 0
    start = time.perf_counter()
    truncated = False
    while not truncated:
        truncated = env.step(action)[3]
        n += 1
    return (time.perf_counter() - start) / n * 1e6


def measure_step_overhead(n_segments: int = 17, n_samples: int = 6000, repeats: int = 5,
                          dataset: str | None = None, scale: str | None = None) -> dict[str, Any]:  # fmt: skip
    """Median µs per ``step`` over ``repeats`` episodes of one trial with ``n_segments`` segments.

    ``dataset`` (a catalog name) measures on that dataset's first test trial instead of a toy trial.
    """
    with tempfile.TemporaryDirectory() as tmp:
        if dataset is None:
            segments = tuple(f"s{i}" for i in range(n_segments))
            path = write_toy_dataset(Path(tmp) / "overhead.h5", segments=segments, splits={"test": 1},
                                     n_samples=n_samples)  # fmt: skip
            raw = TrialEnv(path)
        else:
            raw = TrialEnv(dataset, scale=scale, trials=1)
        # The wrappers gymnasium.make adds by default (around a second instance, so each is measured alone).
        made = OrderEnforcing(PassiveEnvChecker(TrialEnv(raw.dataset, trials=raw.trial_ids)))
        action = np.tile(np.array([1.0, 0.0, 0.0, 0.0], np.float32), (raw.n_segments, 1))
        _episode_us(raw, action)  # warm-up: compiles the scoring kernel, loads the trial
        _episode_us(made, action)
        raw_us = [_episode_us(raw, action) for _ in range(repeats)]
        made_us = [_episode_us(made, action) for _ in range(repeats)]
        return {"n_segments": raw.n_segments, "n_samples": raw._t, "repeats": repeats,
                "raw_us_per_step": float(np.median(raw_us)), "make_us_per_step": float(np.median(made_us))}  # fmt: skip


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--segments", type=int, default=17)
    p.add_argument("--samples", type=int, default=6000)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--dataset", default=None, help="catalog name, e.g. synth-mtwawinda (default: a toy trial)")
    p.add_argument("--scale", default=None)
    a = p.parse_args(argv)
    print(json.dumps(measure_step_overhead(a.segments, a.samples, a.repeats, a.dataset, a.scale), indent=2))


if __name__ == "__main__":
    main()
