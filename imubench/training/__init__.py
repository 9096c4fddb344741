"""The training pipeline any torch estimator uses (``imubench train`` from the command line).

- :class:`TrainConfig`: the recipe (the paper's defaults; every ablation is a field).
- :func:`train`: train a registered :class:`TorchEstimator` on a dataset's train split, select on val.
- :class:`TorchEstimator`: base of learned estimators (shipped or given weights, ``step`` = ``estimate``).
- :mod:`~imubench.training.layers`: the paper's layer pattern (hidden layers + batch norm + ReLU + dropout).
"""

from imubench.training.config import LOSSES, OUTPUTS, TrainConfig
from imubench.training.estimator import TorchEstimator, positive_sizes, segment_set
from imubench.training.loop import TrainOutcome, evaluate_split, train
from imubench.training.weights import load_weights, read_provenance, save_weights

__all__ = [
    "LOSSES", "OUTPUTS", "TorchEstimator", "TrainConfig", "TrainOutcome", "evaluate_split", "load_weights",
    "positive_sizes", "read_provenance", "save_weights", "segment_set", "train",
]  # fmt: skip
