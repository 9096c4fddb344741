"""The ``imubench train`` command line that reproduces a training run, recorded in every weights' provenance.

Every option that changes the result is written out, defaults included, so a record still reproduces its
weights after a default changes: the recipe it derives from, the recipe fields that have an option of their own
(epochs, batch, window, loss, output, seed, magnetometer, augmentation), every other field that differs from the
named recipe (``--set``), the dataset release (scale, data seed), every hyperparameter of the network (``-p``)
the micro-batch (batch norm sees chunks) and the extra training seeds. Only where the files go (``--out``) is left out.
"""

from __future__ import annotations

import json
import shlex
from typing import Any

from imubench.training.config import RECIPES, TrainConfig

#: Recipe fields with an option of their own in ``imubench train`` (field → option).
OPTION_FIELDS = {"epochs": "--epochs", "batch_size": "--batch", "window": "--window", "loss": "--loss",
                 "output": "--output", "seed": "--seed"}  # fmt: skip
#: Boolean recipe fields whose option switches them off.
SWITCH_FIELDS = {"use_magnetometer": "--no-magnetometer", "augment": "--no-augment"}


def training_command(model: str, dataset: str, config: TrainConfig, recipe_name: str, *,
                     scale: float | str | None = None, data_seed: int | None = None,
                     hyperparameters: dict[str, Any] | None = None, micro_batch: int | None = None,
                     extra_train_seeds: tuple[int, ...] = ()) -> str:  # fmt: skip
    """The shell command that trains ``model`` on ``dataset`` with ``config`` (derived from ``recipe_name``)."""
    words = ["imubench", "train", model, "--dataset", dataset, "--recipe", recipe_name]
    for field, option in OPTION_FIELDS.items():
        value = getattr(config, field)
        words += [option, "full" if field == "window" and value is None else str(value)]
    words += [option for field, option in SWITCH_FIELDS.items() if not getattr(config, field)]
    covered = set(OPTION_FIELDS) | set(SWITCH_FIELDS)
    for field, value in config.differences(RECIPES[recipe_name]).items():
        if field not in covered:
            words += ["--set", f"{field}={'none' if value is None else value}"]
    if scale is not None:
        words += ["--scale", str(scale)]
    if data_seed is not None:
        words += ["--data-seed", str(data_seed)]
    for key, value in sorted((hyperparameters or {}).items()):
        words += ["-p", f"{key}={json.dumps(list(value) if isinstance(value, tuple) else value)}"]
    if micro_batch is not None:
        words += ["--micro-batch", str(micro_batch)]
    for k in extra_train_seeds:
        words += ["--extra-train-seed", str(k)]
    return shlex.join(words)
