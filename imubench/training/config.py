"""The training recipe: every switch of the pipeline in one frozen, JSON-serialisable record.

``TrainConfig()``'s defaults are the Deep Inertial Pose recipe, kept exactly as ``recipe("paper")``; the suite's
default, ``recipe("cpu")``, departs from it where our splits and 2-core machines need it (see :data:`RECIPES`).
The paper's recipe is (Experimental Protocol, Hyperparameters / Augmentation / Loss):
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

from imubench.errors import InputError, ProblemsError, UnknownNameError

LOSSES = ("qad", "qdist", "mse", "relqad")
OUTPUTS = ("quat", "6d", "euler")


#: Recipe fields added after weights were first shipped. Each one's default is the behaviour before it existed, and
#: ``to_dict`` leaves it out at that default (see :meth:`TrainConfig.to_dict`).
ADDED_FIELDS = ("carry_state", "heading_augment")


@dataclass(frozen=True)
class TrainConfig:
    """One training recipe (see the module docstring for where each default comes from).

    ``window=None`` trains on full trajectories; an integer cuts every trial into consecutive windows of that
    many samples (each window starts from a fresh recurrent state and a TRIAD orientation). ``carry_state`` (with a
    window) instead runs each batch of whole trials window by window, one optimizer step per window, and carries
    the recurrent state from a window to the next with its gradient cut (truncated back-propagation through time):
    as many steps as windows, but the network learns to carry what it knows across a whole trial. ``warmup_epochs``
    is the linear warmup before the cosine decay (the paper does not give its length). The ``noise_*``,
    ``*_dropout`` and ``rotation_offset_deg`` values are the augmentation strengths reached in the last epoch.
    ``heading_augment`` (not the paper's) turns each training trial, every epoch, by one random rotation about the
    world vertical (uniform over the full circle, from the first epoch): the subject faces another way relative to
    the magnetic field, so a network cannot learn the headings of the training trials instead of reading them.
    """

    epochs: int = 25
    batch_size: int = 64
    window: int | None = None
    carry_state: bool = False
    loss: str = "qad"
    output: str = "quat"
    use_magnetometer: bool = True
    augment: bool = True
    heading_augment: bool = False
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
        if not isinstance(self.heading_augment, bool):
            problems.append(f"heading_augment must be true or false, got {self.heading_augment!r}")
        if not isinstance(self.carry_state, bool):
            problems.append(f"carry_state must be true or false, got {self.carry_state!r}")
        elif self.carry_state and self.window is None:
            problems.append("carry_state needs a window (the length of each truncated back-propagation step); "
                            "full trajectories carry their state already")  # fmt: skip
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
        """Every field, except a field added later (:data:`ADDED_FIELDS`) while it holds its default: so the records,
        checkpoints and run-folder keys of earlier runs stay equal to what the same recipe gives now."""
        d = dataclasses.asdict(self)
        defaults = {f.name: f.default for f in dataclasses.fields(self)}
        return {k: v for k, v in d.items() if k not in ADDED_FIELDS or v != defaults[k]}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TrainConfig:
        """A config from a dict; unknown keys are an error naming them (a typo must not be ignored)."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ProblemsError(
                [f"unknown recipe key {k!r}; known keys: {sorted(known)}" for k in unknown], "training recipe"
            )
        return cls(**d)

    def replace(self, **changes: Any) -> TrainConfig:
        return dataclasses.replace(self, **changes)

    def differences(self, base: TrainConfig) -> dict[str, Any]:
        """The fields whose value differs from ``base``'s, as ``{name: value}``."""
        names = [f.name for f in dataclasses.fields(self)]
        return {k: getattr(self, k) for k in names if getattr(self, k) != getattr(base, k)}

    def key(self) -> str:
        """Short stable hash of the recipe (names run directories)."""
        blob = json.dumps(self.to_dict(), sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:10]


#: Named recipes. ``paper`` is the study's, exactly. ``cpu`` (the default of ``imubench train`` and of the shipped
#: weights) departs in two measured ways (docs/learned.md has the evidence): batch 8 instead of 64, because 64
#: whole trajectories give only 3 (Ergowear) or 2 (MTw) optimizer steps per epoch on our 184/117-trial train
#: splits (50-75 in all), and the networks stop long before they converge; and 20 epochs, which with the
#: smaller batch fit the issue's 30-minute bound per model on 2 cores. Everything else is the paper's.
RECIPES: dict[str, TrainConfig] = {
    "paper": TrainConfig(),
    "cpu": TrainConfig(batch_size=8, epochs=20),
}
DEFAULT_RECIPE = "cpu"


def recipe(name: str = DEFAULT_RECIPE, **overrides: Any) -> TrainConfig:
    """The named recipe (``paper`` or ``cpu``), with ``overrides`` of any of its fields."""
    if name not in RECIPES:
        raise UnknownNameError.of("training recipe", name, RECIPES, hint=f"Known recipes: {', '.join(RECIPES)}.")
    return RECIPES[name].replace(**overrides) if overrides else RECIPES[name]


def nearest_recipe(config: TrainConfig) -> str:
    """The name of the named recipe ``config`` differs from in the fewest fields (``paper`` on a tie)."""
    return min(RECIPES, key=lambda name: (len(config.differences(RECIPES[name])), name != "paper"))


def parse_assignment(item: str) -> tuple[str, Any]:
    """``field=value`` (``imubench train --set``) as ``(field, value)``, the value read by :func:`parse_field`; an
    item without ``=`` or without a field name is an error naming it."""
    key, sep, value = item.partition("=")
    if not sep or not key:
        raise InputError(f"--set expects field=value, got {item!r}")
    return key, parse_field(key, value)


def parse_field(name: str, text: str) -> Any:
    """The value of recipe field ``name`` read from ``text`` by the field's type (``"none"`` for an empty window);
    a field that does not exist or text that does not parse is an error naming what was expected."""
    fields = {f.name: f for f in dataclasses.fields(TrainConfig)}
    if name not in fields:
        raise UnknownNameError.of("recipe field", name, fields)
    default = fields[name].default
    try:
        if name == "window":
            return None if text.lower() in ("none", "full") else int(text)
        if isinstance(default, bool):
            lowered = text.lower()
            if lowered not in ("true", "false", "1", "0", "yes", "no", "on", "off"):
                raise ValueError
            return lowered in ("true", "1", "yes", "on")
        if isinstance(default, int):
            return int(text)
        if isinstance(default, float):
            return float(text)
        return text
    except ValueError:
        kind = "true or false" if isinstance(default, bool) else type(default).__name__
        raise ProblemsError([f"recipe field {name!r} expects {kind}, got {text!r}"], "training recipe") from None
