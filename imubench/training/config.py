"""The training recipe: every switch of the pipeline in one frozen, JSON-serialisable record.

Defaults are the Deep Inertial Pose recipe (Experimental Protocol, Hyperparameters / Augmentation / Loss):
AdamW, lr 2e-3 decayed to 1e-5 over 25 epochs by cosine annealing after a warmup, batch 64, gradient values
clipped to [-0.2, 0.2], dropout 0.2, weight decay 1e-5, QAD loss, full trajectories (back-propagation through
time), augmentation whose strength grows each epoch, best epoch by validation loss.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass
from typing import Any

from imubench.errors import ProblemsError

LOSSES = ("qad", "qdist", "mse", "relqad")
OUTPUTS = ("quat", "6d", "euler")


@dataclass(frozen=True)
class TrainConfig:
    """One training recipe (see the module docstring for where each default comes from).

    ``window=None`` trains on full trajectories; an integer cuts every trial into consecutive windows of that
    many samples (each window starts from a fresh recurrent state and a TRIAD orientation). ``warmup_epochs``
    is the linear warmup before the cosine decay (the paper does not give its length). The ``noise_*``,
    ``*_dropout`` and ``rotation_offset_deg`` values are the augmentation strengths reached in the last epoch.
    """

    epochs: int = 25
    batch_size: int = 64
    window: int | None = None
    loss: str = "qad"
    output: str = "quat"
    use_magnetometer: bool = True
    augment: bool = True
    seed: int = 0
    lr: float = 2e-3
    lr_min: float = 1e-5
    warmup_epochs: float = 1.0
    weight_decay: float = 1e-5
    clip_value: float = 0.2
    dropout: float = 0.2
    noise_acc: float = 0.02  # g
    noise_gyr: float = 0.02  # rad/s
    noise_mag: float = 0.02  # normalised field
    sensor_dropout: float = 0.05  # probability that one segment's sensor reads zero for a whole trial
    timestep_dropout: float = 0.05  # fraction of samples removed from a trial
    rotation_offset_deg: float = 5.0  # largest random sensor-to-segment rotation offset

    def __post_init__(self) -> None:
        problems = []
        for name in ("epochs", "batch_size"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                problems.append(f"{name} must be a positive integer, got {value!r}")
        if self.window is not None and (not isinstance(self.window, int) or self.window < 1):
            problems.append(f"window must be None (full trajectories) or a positive integer, got {self.window!r}")
        if self.loss not in LOSSES:
            problems.append(f"loss must be one of {LOSSES}, got {self.loss!r}")
        if self.output not in OUTPUTS:
            problems.append(f"output must be one of {OUTPUTS}, got {self.output!r}")
        for name in ("lr", "lr_min", "weight_decay", "clip_value", "warmup_epochs", "noise_acc", "noise_gyr",
                     "noise_mag", "rotation_offset_deg"):  # fmt: skip
            value = getattr(self, name)
            if not isinstance(value, int | float) or not value >= 0:
                problems.append(f"{name} must be a number >= 0, got {value!r}")
        for name in ("dropout", "sensor_dropout", "timestep_dropout"):
            value = getattr(self, name)
            if not isinstance(value, int | float) or not 0 <= value < 1:
                problems.append(f"{name} must be in [0, 1), got {value!r}")
        if isinstance(self.lr, int | float) and isinstance(self.lr_min, int | float) and self.lr_min > self.lr:
            problems.append(f"lr_min ({self.lr_min}) must not exceed lr ({self.lr})")
        if problems:
            raise ProblemsError(problems, "training recipe")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TrainConfig:
        """A config from a dict; unknown keys are an error naming them (a typo must not be ignored)."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ProblemsError([f"unknown recipe key {k!r}; known keys: {sorted(known)}" for k in unknown],
                                "training recipe")
        return cls(**d)

    def replace(self, **changes: Any) -> TrainConfig:
        return dataclasses.replace(self, **changes)

    def key(self) -> str:
        """Short stable hash of the recipe (names run directories)."""
        blob = json.dumps(self.to_dict(), sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:10]
