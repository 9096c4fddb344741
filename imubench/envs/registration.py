"""Registration of the gymnasium ids, one per catalog dataset (run on ``import imubench``).

``gymnasium.make("imubench:imubench/SynthMTwAwinda-v0", split="test", scale="small")`` imports imubench
first, so the ids exist; kwargs ``split``, ``trials``, ``use_magnetometer`` and, for the synthetic
datasets, ``scale`` are passed to :class:`~imubench.envs.TrialEnv`. The entry point is a string, so
registering imports neither the env nor numba.
"""

from __future__ import annotations

import gymnasium

from imubench.data.catalog import DATASETS

ENTRY_POINT = "imubench.envs.trial_env:TrialEnv"

#: env id -> catalog dataset name.
ENV_IDS: dict[str, str] = {row.env_id: name for name, row in DATASETS.items()}


def register_all() -> list[str]:
    """Register every catalog dataset's env id (idempotent); returns the ids."""
    for env_id, name in ENV_IDS.items():
        if env_id in gymnasium.registry:
            continue
        # No max_episode_steps: a whole trial is one episode and ends truncated at its last sample.
        gymnasium.register(id=env_id, entry_point=ENTRY_POINT, kwargs={"dataset": name, "split": "test"})
    return list(ENV_IDS)
