"""Graded perturbation levels and the perturbed view of a dataset.

A :class:`Level` names one perturbation wrapper of :mod:`imubench.envs.wrappers` with its arguments
(plain data, so it pickles to any worker and hashes into cache keys). :class:`PerturbedDataset` is a
read-only view of a dataset whose ``trial(id)`` holds the readings the wrapped
:class:`~imubench.envs.TrialEnv` emits, sample by sample, for that trial's episode, with the reference
orientations untouched. The harness runs estimators on it like on any dataset, so the estimator sees
exactly what the env would show it.

Seeding: trial ``tid``'s episode is reset with :func:`episode_seed` ``(seed, tid)``, so every estimator
sees the same perturbed readings, and every level of one kind draws the same events (common random
numbers: a stronger level moves the same disturbances further, so curves over strength are smooth).
Units are the observations': acc g, gyr rad/s, mag normalised (|B_earth| = 1).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import zlib
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

import numpy as np

from imubench.data.trial import Trial

#: Wrapper classes a level may name (those of imubench.envs.wrappers that perturb readings).
WRAPPERS = ("MagneticDisturbance", "SensorDropout", "GyroBias", "ExtraNoise", "NoMagnetometer")
CHANNELS = ("acc", "gyr", "mag")
#: Perturbation kinds in table order, with the column header of their mean QAD increase.
KINDS = {"magnetic": "magnetic", "dropout": "dropout", "gyro-bias": "gyro bias", "mag-off": "mag off"}
#: Kinds whose levels are graded strengths: the overall mean increase is taken over their levels. Mag-off
#: is reported on its own: without a magnetometer the absolute heading is unobservable, so every estimator's
#: world-frame QAD jumps to tens of degrees and would swamp the ranking.
GRADED_KINDS = ("magnetic", "dropout", "gyro-bias")


@dataclass(frozen=True)
class Level:
    """One graded perturbation: ``kind`` (its family, e.g. ``"magnetic"``), ``strength`` (the x value of the
    degradation curve, in ``unit``), the wrapper class name and its keyword arguments (JSON-able). The clean
    level has ``wrapper=None``. ``use_magnetometer`` is what the estimator is told (False for mag-off)."""

    kind: str
    strength: float
    unit: str
    wrapper: str | None = None
    kwargs: tuple[tuple[str, Any], ...] = ()
    use_magnetometer: bool = True

    def __post_init__(self) -> None:
        if self.wrapper is not None and self.wrapper not in WRAPPERS:
            raise ValueError(f"level wrapper must be one of {WRAPPERS} or None, got {self.wrapper!r}")

    @property
    def id(self) -> str:
        """Short label, e.g. ``magnetic-1`` or ``clean``."""
        if self.wrapper is None:
            return "clean"
        if self.kind == "mag-off":
            return "mag-off"
        return f"{self.kind}-{self.strength:g}"

    @property
    def is_clean(self) -> bool:
        return self.wrapper is None

    @property
    def key(self) -> str:
        """Stable identity of the perturbation (wrapper, arguments, magnetometer flag): a SHA-256 hex digest."""
        blob = json.dumps([self.wrapper, [list(kv) for kv in self.kwargs], self.use_magnetometer], sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()

    def wrap(self, env: Any) -> Any:
        """``env`` wrapped in this level's perturbation (unchanged for the clean level)."""
        if self.wrapper is None:
            return env
        from imubench.envs import wrappers

        return getattr(wrappers, self.wrapper)(env, **dict(self.kwargs))

    def describe(self) -> dict[str, Any]:
        return {"id": self.id, "kind": self.kind, "strength": self.strength, "unit": self.unit,
                "wrapper": self.wrapper, "kwargs": {k: v for k, v in self.kwargs},
                "use_magnetometer": self.use_magnetometer}  # fmt: skip


CLEAN = Level("clean", 0.0, "")


def magnetic(magnitude: float, rate_hz: float = 0.05, duration_s: tuple[float, float] = (1.0, 5.0)) -> Level:
    """Magnetic disturbances of fixed ``magnitude`` (|B_earth|), Poisson at ``rate_hz`` per segment."""
    kw = (("duration_s", [float(v) for v in duration_s]), ("magnitude", [float(magnitude)] * 2),
          ("rate_hz", float(rate_hz)))  # fmt: skip
    return Level("magnetic", float(magnitude), "|B_earth|", "MagneticDisturbance", kw)


def dropout(rate_hz: float, duration_s: tuple[float, float] = (0.5, 3.0)) -> Level:
    """Sensor dropout (all channels of a segment zero) at ``rate_hz`` events per segment, U(duration_s) s each."""
    kw = (("duration_s", [float(v) for v in duration_s]), ("rate_hz", float(rate_hz)))
    return Level("dropout", float(rate_hz), "events/s/segment", "SensorDropout", kw)


def gyro_bias(std_deg_s: float) -> Level:
    """A constant gyroscope bias per segment and axis, drawn per trial from N(0, ``std_deg_s`` °/s)."""
    return Level("gyro-bias", float(std_deg_s), "°/s", "GyroBias", (("std", float(np.radians(std_deg_s))),))


MAG_OFF = Level("mag-off", 1.0, "", "NoMagnetometer", (), use_magnetometer=False)


def default_levels() -> list[Level]:
    """The default grid (clean first): magnetic disturbances of 0.5, 1 and 2 |B_earth| (0.05 events/s per
    segment, 1-5 s each), sensor dropout at 0.01, 0.03 and 0.1 events/s per segment (0.5-3 s each: about
    2 %, 5 % and 18 % of the time dropped), gyroscope bias std 1, 2 and 5 °/s, and no magnetometer."""
    return [CLEAN, *(magnetic(m) for m in (0.5, 1.0, 2.0)), *(dropout(r) for r in (0.01, 0.03, 0.1)),
            *(gyro_bias(b) for b in (1.0, 2.0, 5.0)), MAG_OFF]  # fmt: skip


def episode_seed(seed: int, trial_id: str) -> int:
    """The env reset seed of trial ``trial_id``'s episode in a study seeded ``seed`` (a 32-bit int)."""
    return int(np.random.SeedSequence([int(seed), zlib.crc32(trial_id.encode())]).generate_state(1)[0])


def rollout(dataset: Any, split: str, trial_id: str, level: Level, seed: int) -> Trial:
    """The trial as the perturbed env shows it: ``acc, gyr, mag (T, S, 3)`` float32 collected from the
    observations of one episode of ``level.wrap(TrialEnv(dataset, split, trials=[trial_id]))``, the other
    fields (references, mask, time) from the dataset."""
    from imubench.envs.trial_env import TrialEnv

    env = level.wrap(TrialEnv(dataset, split=split, trials=[trial_id]))
    obs, info = env.reset(seed=episode_seed(seed, trial_id), options={"trial": trial_id})
    told = getattr(info.get("trial_spec"), "use_magnetometer", info.get("use_magnetometer", True))
    if bool(told) != level.use_magnetometer:
        raise ValueError(f"level {level.id!r} declares use_magnetometer={level.use_magnetometer}, but its env "
                         f"tells estimators {bool(told)}")  # fmt: skip
    t = int(info["n_samples"])
    s = len(dataset.segments)
    out = {c: np.empty((t, s, 3), np.float32) for c in CHANNELS}
    action = np.tile(np.array([1.0, 0.0, 0.0, 0.0], np.float32), (s, 1))  # scoring is not used here
    for k in range(t):
        for c in CHANNELS:
            out[c][k] = obs[c]
        if k + 1 < t:
            obs, *_ = env.step(action)
    env.close()
    trial = dataset.trial(trial_id)
    return dataclasses.replace(trial, acc=out["acc"], gyr=out["gyr"], mag=out["mag"],
                               extra={**trial.extra, "perturbation": level.describe()})  # fmt: skip


# A few perturbed trials per process: the harness runs every estimator on one trial back to back, so the
# rollout (about 10 µs per sample) is paid once per trial and level, not once per estimator.
_ROLLOUTS: OrderedDict[tuple[str, str, int, str], Trial] = OrderedDict()
_ROLLOUTS_MAX = 4


class PerturbedDataset:
    """A dataset seen through a perturbation ``level`` seeded ``seed``: same name, segments, splits and
    references; ``trial(id)`` returns the perturbed readings (see :func:`rollout`). Its ``sha256`` mixes the
    base hash with the level and seed, so job keys never mix perturbed and clean outputs. Pickles as the
    base dataset (a path) plus the level, so workers rebuild it."""

    def __init__(self, base: Any, level: Level, seed: int = 0, split: str = "test"):
        base.split(split)  # unknown split: clear error now
        # ``seed`` stays the dataset's own (generation) seed, as on a Dataset; the perturbation's is apart.
        self.base, self.level, self.perturbation_seed, self.split_name = base, level, int(seed), split

    name = property(lambda self: self.base.name)
    version = property(lambda self: self.base.version)
    segments = property(lambda self: self.base.segments)
    fs = property(lambda self: self.base.fs)
    splits = property(lambda self: self.base.splits)
    scale = property(lambda self: self.base.scale)
    path = property(lambda self: self.base.path)
    seed = property(lambda self: getattr(self.base, "seed", None))
    release = property(lambda self: getattr(self.base, "release", None))
    hardware = property(lambda self: getattr(self.base, "hardware", None))

    def describe(self) -> dict[str, Any]:
        """The base dataset's identity record plus the perturbation (level and seed)."""
        return {**self.base.describe(), "perturbation": {**self.level.describe(), "seed": self.perturbation_seed}}

    @property
    def use_magnetometer(self) -> bool:
        """What estimators are told on every trial (``TrialSpec.use_magnetometer``)."""
        return self.level.use_magnetometer

    @property
    def sha256(self) -> str:
        blob = f"{self.base.sha256}/{self.level.key}/{self.perturbation_seed}/{self.split_name}"
        return hashlib.sha256(blob.encode()).hexdigest()

    def split(self, name: str) -> list[str]:
        return self.base.split(name)

    def trial(self, trial_id: str) -> Trial:
        """The perturbed trial (readings float32, as the env emits them; references from the dataset)."""
        key = (self.base.sha256, self.level.key, self.perturbation_seed, trial_id)
        hit = _ROLLOUTS.get(key)
        if hit is None:
            hit = rollout(self.base, self.split_name, trial_id, self.level, self.perturbation_seed)
            _ROLLOUTS[key] = hit
            while len(_ROLLOUTS) > _ROLLOUTS_MAX:
                _ROLLOUTS.popitem(last=False)
        else:
            _ROLLOUTS.move_to_end(key)
        return hit

    def __repr__(self) -> str:
        return f"PerturbedDataset({self.name!r}, level={self.level.id!r}, seed={self.perturbation_seed})"

    def __reduce__(self) -> tuple[Any, ...]:
        return (PerturbedDataset, (self.base, self.level, self.perturbation_seed, self.split_name))
