"""Training data: trials as float32 tensors, padded batches with masks, and windows.

Arrays follow the suite's conventions: ``acc`` (g), ``gyr`` (rad/s), ``mag`` (normalised) are ``(T, S, 3)`` in
the segment frames; ``quat`` ``(T, S, 4)`` references ``(w, x, y, z)`` segment→NWU world, NaN where the reference
is missing; ``dt`` ``(T,)`` seconds since the previous sample.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import torch
from torch import Tensor


@dataclass(frozen=True)
class TrialTensors:
    """One trial in training form: float32 tensors, plus any extra per-trial inputs ``(T, S, C)``."""

    id: str
    acc: Tensor
    gyr: Tensor
    mag: Tensor
    quat: Tensor
    dt: Tensor
    extra: Mapping[str, Tensor] = field(default_factory=dict)

    @property
    def n_samples(self) -> int:
        return int(self.acc.shape[0])

    def slice(self, start: int, stop: int) -> TrialTensors:
        """Samples ``[start, stop)`` as a new trial (a window)."""
        return replace(self, id=f"{self.id}[{start}:{stop}]", acc=self.acc[start:stop], gyr=self.gyr[start:stop],
                       mag=self.mag[start:stop], quat=self.quat[start:stop], dt=self.dt[start:stop],
                       extra={k: v[start:stop] for k, v in self.extra.items()})  # fmt: skip


def trial_tensors(trial: Any, use_magnetometer: bool = True) -> TrialTensors:
    """A :class:`imubench.data.Trial` as float32 tensors; the magnetometer reads zero when it is not used."""

    def f32(x: Any) -> Tensor:
        return torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32))

    mag = f32(trial.mag) if use_magnetometer else torch.zeros(trial.mag.shape, dtype=torch.float32)
    return TrialTensors(id=trial.id, acc=f32(trial.acc), gyr=f32(trial.gyr), mag=mag, quat=f32(trial.quat),
                        dt=f32(trial.dt()))  # fmt: skip


def load_split(dataset: Any, split: str, use_magnetometer: bool = True) -> list[TrialTensors]:
    """Every trial of ``split`` of ``dataset`` as :class:`TrialTensors`, in split order."""
    return [trial_tensors(dataset.trial(tid), use_magnetometer) for tid in dataset.split(split)]


def cut_windows(trials: Sequence[TrialTensors], window: int | None) -> list[TrialTensors]:
    """Consecutive, non-overlapping windows of ``window`` samples (a shorter tail is kept); None keeps trials."""
    if window is None:
        return list(trials)
    return [tr.slice(s, min(s + window, tr.n_samples)) for tr in trials for s in range(0, tr.n_samples, window)]


@dataclass(frozen=True)
class Batch:
    """Padded batch of ``B`` trials.

    ``inputs``: ``acc``, ``gyr``, ``mag`` ``(B, T, S, 3)``, ``dt`` ``(B, T)``, ``valid`` ``(B, T)`` (False on
    padding), and every extra input ``(B, T, S, C)``. ``target`` ``(B, T, S, 4)`` (identity where missing) and
    ``target_valid`` ``(B, T, S)`` (a real sample with a finite reference).
    """

    inputs: dict[str, Tensor]
    target: Tensor
    target_valid: Tensor
    ids: tuple[str, ...]

    @property
    def n_valid(self) -> int:
        return int(self.target_valid.sum())

    @property
    def n_steps(self) -> int:
        return int(self.target.shape[1])

    def window(self, start: int, stop: int) -> Batch:
        """Time steps ``[start, stop)`` of every trial of the batch (views, not copies)."""
        return Batch(inputs={k: v[:, start:stop] for k, v in self.inputs.items()}, target=self.target[:, start:stop],
                     target_valid=self.target_valid[:, start:stop], ids=self.ids)  # fmt: skip


def detach_state(state: Any) -> Any:
    """A recurrent state (tensors in any nesting of dicts, tuples and lists) cut from the graph that made it."""
    if isinstance(state, Tensor):
        return state.detach()
    if isinstance(state, dict):
        return {k: detach_state(v) for k, v in state.items()}
    if isinstance(state, tuple | list):
        return type(state)(detach_state(v) for v in state)
    return state


def collate(trials: Sequence[TrialTensors]) -> Batch:
    """Pad ``trials`` to the longest; padded steps have ``valid=False``, ``dt`` of the last real step."""
    if not trials:
        raise ValueError("cannot collate an empty batch")
    t_max = max(tr.n_samples for tr in trials)

    def pad(x: Tensor, fill: float | Tensor) -> Tensor:
        extra = t_max - x.shape[0]
        if extra == 0:
            return x
        tail = torch.empty((extra, *x.shape[1:]), dtype=x.dtype)
        tail[...] = fill
        return torch.cat([x, tail], dim=0)

    valid = torch.zeros((len(trials), t_max), dtype=torch.bool)
    for i, tr in enumerate(trials):
        valid[i, : tr.n_samples] = True
    inputs = {
        "acc": torch.stack([pad(tr.acc, 0.0) for tr in trials]),
        "gyr": torch.stack([pad(tr.gyr, 0.0) for tr in trials]),
        "mag": torch.stack([pad(tr.mag, 0.0) for tr in trials]),
        "dt": torch.stack([pad(tr.dt, tr.dt[-1]) for tr in trials]),
        "valid": valid,
    }
    for key in trials[0].extra:
        inputs[key] = torch.stack([pad(tr.extra[key], tr.extra[key][-1]) for tr in trials])
    quat = torch.stack([pad(tr.quat, float("nan")) for tr in trials])
    target_valid = torch.isfinite(quat).all(-1) & valid[..., None]
    identity = torch.tensor([1.0, 0.0, 0.0, 0.0], dtype=quat.dtype)
    target = torch.where(target_valid[..., None], quat, identity)
    return Batch(inputs=inputs, target=target, target_valid=target_valid, ids=tuple(tr.id for tr in trials))


def batch_groups(items: Sequence[TrialTensors], batch_size: int,
                 generator: torch.Generator | None = None) -> list[list[TrialTensors]]:  # fmt: skip
    """``items`` in groups of ``batch_size`` (shuffled with ``generator`` when given, else in order)."""
    order = torch.randperm(len(items), generator=generator).tolist() if generator is not None else range(len(items))
    order = list(order)
    return [[items[i] for i in order[k : k + batch_size]] for k in range(0, len(order), batch_size)]


def batches(items: Sequence[TrialTensors], batch_size: int, generator: torch.Generator | None = None) -> list[Batch]:
    """:func:`batch_groups`, each collated into a padded :class:`Batch`."""
    return [collate(group) for group in batch_groups(items, batch_size, generator)]
