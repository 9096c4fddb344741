"""Train-time augmentation of the Deep Inertial Pose recipe, applied per trial with an explicit generator.

Four kinds of the paper's, each scaled by a ``strength`` in ``[0, 1]`` that the loop raises every epoch (the paper
increases the augmentation incrementally): sensor noise (gaussian or uniform, chosen per trial, same standard
deviation), sensor dropout (a segment's sensor reads zero for the whole trial), time-step dropout (samples removed; the
next kept sample's ``dt`` spans the gap) and small sensor rotation offsets (a random rotation ``r`` per
segment: readings become ``r* ⊗ v ⊗ r`` and the reference ``q ⊗ r``, so inputs and targets stay consistent).
One of the suite's, off by default (``heading_augment``): the whole trial turned about the world vertical.
"""

from __future__ import annotations

import math
from dataclasses import replace

import torch

from imubench import rotations_torch as rt
from imubench.training.config import TrainConfig
from imubench.training.data import TrialTensors


def strength(epoch: int, epochs: int) -> float:
    """Augmentation strength of ``epoch`` (0-based): rises linearly to 1 in the last epoch."""
    return (epoch + 1) / epochs


def _uniform(shape: tuple[int, ...], gen: torch.Generator) -> torch.Tensor:
    return torch.rand(shape, generator=gen)


def rotation_offset(trial: TrialTensors, max_deg: float, gen: torch.Generator) -> TrialTensors:
    """Rotate each segment's sensor frame by a random rotation of angle ≤ ``max_deg`` (inputs and targets)."""
    s = trial.acc.shape[1]
    axis = torch.randn((s, 3), generator=gen)
    axis = axis / torch.linalg.vector_norm(axis, dim=-1, keepdim=True).clamp_min(1e-12)
    angle = math.radians(max_deg) * _uniform((s, 1), gen)
    r = rt.from_rotvec(axis * angle)  # (S, 4): new sensor frame -> old segment frame
    m = rt.to_matrix(r).to(trial.acc.dtype)  # readings v' = Rᵀ v, as r* ⊗ v ⊗ r but one small matmul

    def rotate(v: torch.Tensor) -> torch.Tensor:
        return torch.einsum("sji,tsj->tsi", m, v)

    finite = torch.isfinite(trial.quat).all(-1, keepdim=True)
    quat = torch.where(finite, rt.multiply(torch.nan_to_num(trial.quat), r.to(trial.quat.dtype)), trial.quat)
    return replace(trial, acc=rotate(trial.acc), gyr=rotate(trial.gyr), mag=rotate(trial.mag), quat=quat)


def heading_turn(trial: TrialTensors, gen: torch.Generator) -> TrialTensors:
    """Turn the subject by one random angle ``ψ`` (uniform in [0, 2π)) about the world vertical, for the whole trial.

    The reference becomes ``y ⊗ q`` (``y``: the turn, w, x, y, z; segment→NWU world) and each magnetometer reading
    ``m`` the same field seen from the turned segment, ``R(y ⊗ q)ᵀ R(q) m``. Accelerometer and gyroscope readings
    (segment frames) do not change: gravity is vertical, and the body's own accelerations turn with it. Exact for
    the field part of the reading; a sensor-fixed offset (hard iron) turns with the field instead of staying put.
    Samples without a reference (NaN) keep their reading.
    """
    psi = 2.0 * math.pi * float(_uniform((1,), gen)[0])
    turn = torch.tensor([math.cos(psi / 2), 0.0, 0.0, math.sin(psi / 2)], dtype=trial.quat.dtype)
    finite = torch.isfinite(trial.quat).all(-1, keepdim=True)
    q = torch.nan_to_num(trial.quat)
    turned = rt.multiply(turn.expand_as(q), q)
    mag = rt.rotate_inverse(turned, rt.rotate(q, trial.mag.to(q.dtype))).to(trial.mag.dtype)
    return replace(trial, quat=torch.where(finite, turned, trial.quat), mag=torch.where(finite, mag, trial.mag))


def sensor_noise(trial: TrialTensors, config: TrainConfig, level: float, gen: torch.Generator) -> TrialTensors:
    """Add zero-mean noise of standard deviation ``level × noise_*`` (gaussian or uniform, per trial)."""
    gaussian = bool(_uniform((1,), gen)[0] < 0.5)

    def noisy(x: torch.Tensor, std: float) -> torch.Tensor:
        if std == 0.0:
            return x
        if gaussian:
            return x + std * torch.randn(x.shape, generator=gen)
        return x + std * math.sqrt(3.0) * (2.0 * _uniform(tuple(x.shape), gen) - 1.0)

    mag_std = level * config.noise_mag if bool(trial.mag.abs().sum() > 0) else 0.0  # a zeroed mag stays zero
    return replace(trial, acc=noisy(trial.acc, level * config.noise_acc),
                   gyr=noisy(trial.gyr, level * config.noise_gyr), mag=noisy(trial.mag, mag_std))  # fmt: skip


def sensor_dropout(trial: TrialTensors, probability: float, gen: torch.Generator) -> TrialTensors:
    """Zero every reading of each segment with ``probability`` (the reference stays: others must carry it)."""
    keep = (_uniform((1, trial.acc.shape[1], 1), gen) >= probability).to(trial.acc.dtype)
    return replace(trial, acc=trial.acc * keep, gyr=trial.gyr * keep, mag=trial.mag * keep)


def timestep_dropout(trial: TrialTensors, fraction: float, gen: torch.Generator) -> TrialTensors:
    """Remove about ``fraction`` of the samples (never the first); kept samples' ``dt`` spans removed ones."""
    t = trial.n_samples
    keep = _uniform((t,), gen) >= fraction
    keep[0] = True
    idx = torch.nonzero(keep)[:, 0]
    time = torch.cumsum(trial.dt.double(), 0)
    kept_time = time[idx]
    dt = torch.diff(kept_time, prepend=kept_time[:1] - trial.dt[:1].double()).to(trial.dt.dtype)
    return replace(trial, acc=trial.acc[idx], gyr=trial.gyr[idx], mag=trial.mag[idx], quat=trial.quat[idx], dt=dt,
                   extra={k: v[idx] for k, v in trial.extra.items()})  # fmt: skip


def augment(trial: TrialTensors, config: TrainConfig, level: float, gen: torch.Generator) -> TrialTensors:
    """The heading turn (when the recipe asks for it, at full strength from the first epoch), then the paper's four
    augmentations at ``level`` (0 = none, 1 = the config's full strengths), in physical order."""
    if config.heading_augment:
        trial = heading_turn(trial, gen)
    if level <= 0.0:
        return trial
    if config.rotation_offset_deg > 0:
        trial = rotation_offset(trial, level * config.rotation_offset_deg, gen)
    trial = sensor_noise(trial, config, level, gen)
    if config.sensor_dropout > 0:
        trial = sensor_dropout(trial, level * config.sensor_dropout, gen)
    if config.timestep_dropout > 0:
        trial = timestep_dropout(trial, level * config.timestep_dropout, gen)
    return trial
