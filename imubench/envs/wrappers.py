"""Perturbation wrappers for robustness studies: gymnasium observation wrappers over :class:`TrialEnv`.

Each records its constructor arguments (``RecordConstructorArgs``), so ``env.spec`` tells how the env
was built. Randomness is reproducible: a seeded ``env.reset(seed=s)`` reseeds every wrapper from ``s``
(mixed with the wrapper's own ``seed`` and its class name, so stacked wrappers draw independently);
without a seeded reset a wrapper with ``seed=`` gives the same sequence of episodes every run.
A perturbation plan (spans, offsets, biases) is drawn once per episode at ``reset``; the reference
orientations are never touched, so the score still measures against the truth.
Units are those of the observations: acc g, gyr rad/s, mag normalised (|B_earth| = 1), time s.
"""

from __future__ import annotations

import dataclasses
import zlib
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from imubench.errors import InputError, ParameterError, UnknownNameError

Obs = dict[str, NDArray[Any]]
CHANNELS = ("acc", "gyr", "mag")


class _Perturbation(gym.ObservationWrapper[Obs, Any, Obs], gym.utils.RecordConstructorArgs):
    """Base: a per-episode plan drawn at reset from the wrapper's RNG, applied sample by sample."""

    def __init__(self, env: gym.Env[Obs, Any], seed: int | None = None, *, _seeded: bool = True, **kwargs: Any):
        # Record exactly the subclass's constructor arguments, so ``env.spec`` can rebuild the wrapper.
        gym.utils.RecordConstructorArgs.__init__(self, **({"seed": seed} if _seeded else {}), **kwargs)
        gym.ObservationWrapper.__init__(self, env)
        if not isinstance(env.observation_space, gym.spaces.Dict) or not set(CHANNELS) <= set(env.observation_space):
            raise ParameterError(f"{type(self).__name__} needs an env with Dict observations {CHANNELS} (a TrialEnv)")
        self._own_seed = seed
        # Salt by class and stack depth, so stacked wrappers (even two of one class) draw independently.
        depth, inner = 0, env
        while isinstance(inner, gym.Wrapper):
            depth, inner = depth + 1, inner.env
        self._salt = zlib.crc32(f"{type(self).__name__}/{depth}".encode())
        self.rng = np.random.default_rng(None if seed is None else [seed, self._salt])
        self._k = 0
        self._t = 1

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Obs, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        if seed is not None:
            entropy = [seed, self._salt] + ([] if self._own_seed is None else [self._own_seed])
            self.rng = np.random.default_rng(entropy)
        self._t = int(info.get("n_samples", 1))
        s = self.observation_space["acc"].shape[0]
        self.plan(self._t, s, float(info.get("fs", 1.0)), info)
        self._k = 0
        return self.observation(obs), self.patch_info(info)

    def observation(self, observation: Obs) -> Obs:
        k = min(self._k, self._t - 1)  # the final (repeated) observation reuses the last sample's plan
        self._k += 1
        out = dict(observation)
        self.apply(out, k)
        return out

    # Subclasses ---------------------------------------------------------------------------------------
    def plan(self, n_samples: int, n_segments: int, fs: float, info: dict[str, Any]) -> None:
        """Draw this episode's perturbation (called at every reset)."""

    def apply(self, obs: Obs, k: int) -> None:
        """Replace entries of ``obs`` (a shallow copy) by perturbed new arrays for sample ``k``."""
        raise NotImplementedError

    def patch_info(self, info: dict[str, Any]) -> dict[str, Any]:
        return info


def _draw_spans(rng: np.random.Generator, n_samples: int, fs: float, rate_hz: float,
                duration_s: tuple[float, float]) -> list[tuple[int, int]]:  # fmt: skip
    """Poisson events at ``rate_hz`` over the episode, each lasting U(duration_s) seconds: sample spans."""
    n = rng.poisson(rate_hz * n_samples / fs)
    starts = rng.integers(0, n_samples, size=n)
    lengths = np.maximum(1, np.round(rng.uniform(*duration_s, size=n) * fs)).astype(int)
    return [(int(a), int(min(n_samples, a + b))) for a, b in zip(starts, lengths, strict=True)]


def _check_range(name: str, value: tuple[float, float], low: float = 0.0) -> tuple[float, float]:
    lo, hi = (float(v) for v in value)
    if not low <= lo <= hi:
        raise InputError(f"{name} must be a (min, max) pair with {low} <= min <= max, got {value!r}")
    return lo, hi


def _segment_indices(env: gym.Env[Obs, Any], segments: Sequence[str] | None) -> list[int] | None:
    if segments is None:
        return None
    names = list(env.unwrapped.dataset.segments) if hasattr(env.unwrapped, "dataset") else []
    out = []
    for seg in segments:
        if seg not in names:
            raise UnknownNameError(f"unknown segment {seg!r}; this env's segments are {names}")
        out.append(names.index(seg))
    return out


class MagneticDisturbance(_Perturbation):
    """Add magnetic disturbances to ``mag``: Poisson events (``rate_hz`` per segment), each a constant
    sensor-frame offset of random direction and magnitude ``U(magnitude)`` (units of |B_earth|) for
    ``U(duration_s)`` seconds, with raised-cosine edges of ``ramp_s`` (a magnet carried near the sensor).
    ``segments`` limits it to named segments. No effect when the magnetometer is off.
    """

    def __init__(self, env: gym.Env[Obs, Any], rate_hz: float = 0.05, magnitude: tuple[float, float] = (0.3, 1.5),
                 duration_s: tuple[float, float] = (1.0, 5.0), ramp_s: float = 0.5,
                 segments: Sequence[str] | None = None, seed: int | None = None):  # fmt: skip
        if rate_hz < 0 or ramp_s < 0:
            raise InputError(f"rate_hz and ramp_s must be >= 0, got rate_hz={rate_hz}, ramp_s={ramp_s}")
        super().__init__(env, seed=seed, rate_hz=rate_hz, magnitude=magnitude, duration_s=duration_s,
                         ramp_s=ramp_s, segments=segments)  # fmt: skip
        self.rate_hz, self.ramp_s = float(rate_hz), float(ramp_s)
        self.magnitude = _check_range("magnitude", magnitude)
        self.duration_s = _check_range("duration_s", duration_s)
        self.segments = _segment_indices(env, segments)
        self.offset: NDArray[np.float32] = np.zeros((1, 1, 3), np.float32)

    def plan(self, n_samples: int, n_segments: int, fs: float, info: dict[str, Any]) -> None:
        self.offset = np.zeros((n_samples, n_segments, 3), np.float32)
        self._active = bool(info.get("use_magnetometer", True))
        ramp = max(1, round(self.ramp_s * fs))
        for s in self.segments if self.segments is not None else range(n_segments):
            for a, b in _draw_spans(self.rng, n_samples, fs, self.rate_hz, self.duration_s):
                d = self.rng.normal(size=3)
                vec = d / np.linalg.norm(d) * self.rng.uniform(*self.magnitude)
                i = np.arange(b - a)
                # Raised-cosine in and out, so the field changes smoothly as a magnet approaches.
                env_in = 0.5 - 0.5 * np.cos(np.pi * np.minimum(1.0, (i + 1) / ramp))
                env_out = 0.5 - 0.5 * np.cos(np.pi * np.minimum(1.0, (b - a - i) / ramp))
                self.offset[a:b, s] += (np.minimum(env_in, env_out)[:, None] * vec).astype(np.float32)

    def apply(self, obs: Obs, k: int) -> None:
        if self._active:
            obs["mag"] = obs["mag"] + self.offset[k]


class SensorDropout(_Perturbation):
    """Zero a segment's readings (``channels``, default acc, gyr and mag) for spans of time, as the
    paper's sensor-dropout augmentation does: Poisson events at ``rate_hz`` per segment lasting
    ``U(duration_s)`` s, and/or explicit ``spans=[(segment, start_s, stop_s), ...]``.
    """

    def __init__(self, env: gym.Env[Obs, Any], rate_hz: float = 0.02, duration_s: tuple[float, float] = (0.5, 3.0),
                 spans: Sequence[tuple[str, float, float]] = (), channels: Sequence[str] = CHANNELS,
                 segments: Sequence[str] | None = None, seed: int | None = None):  # fmt: skip
        if rate_hz < 0:
            raise InputError(f"rate_hz must be >= 0, got {rate_hz}")
        bad = [c for c in channels if c not in CHANNELS]
        if bad or not channels:
            raise InputError(f"channels must be a non-empty subset of {CHANNELS}, got {tuple(channels)}")
        super().__init__(env, seed=seed, rate_hz=rate_hz, duration_s=duration_s, spans=spans, channels=channels,
                         segments=segments)  # fmt: skip
        self.rate_hz = float(rate_hz)
        self.duration_s = _check_range("duration_s", duration_s)
        self.channels = tuple(channels)
        self.segments = _segment_indices(env, segments)
        self.spans = [(_segment_indices(env, [seg])[0], float(a), float(b)) for seg, a, b in spans]  # type: ignore[index]
        if any(b <= a for _, a, b in self.spans):
            raise InputError(f"each span must be (segment, start_s, stop_s) with stop_s > start_s, got {spans!r}")
        self.dropped: NDArray[np.bool_] = np.zeros((1, 1), bool)

    def plan(self, n_samples: int, n_segments: int, fs: float, info: dict[str, Any]) -> None:
        self.dropped = np.zeros((n_samples, n_segments), bool)
        for s in self.segments if self.segments is not None else range(n_segments):
            for a, b in _draw_spans(self.rng, n_samples, fs, self.rate_hz, self.duration_s):
                self.dropped[a:b, s] = True
        for s, a, b in self.spans:
            self.dropped[int(round(a * fs)) : int(round(b * fs)), s] = True

    def apply(self, obs: Obs, k: int) -> None:
        row = self.dropped[k]
        if row.any():
            for c in self.channels:
                obs[c] = np.where(row[:, None], np.float32(0.0), obs[c])


class GyroBias(_Perturbation):
    """Add a constant gyroscope bias (rad/s) per segment and axis for the whole episode: drawn from
    ``N(0, std)`` at every reset, or the fixed ``bias`` (``(3,)`` for all segments or ``(S, 3)``)."""

    def __init__(self, env: gym.Env[Obs, Any], std: float = float(np.radians(1.0)),
                 bias: Sequence[float] | Sequence[Sequence[float]] | None = None, seed: int | None = None):  # fmt: skip
        if std < 0:
            raise InputError(f"std must be >= 0 rad/s, got {std}")
        super().__init__(env, seed=seed, std=std, bias=bias)
        self.std = float(std)
        s = env.observation_space["gyr"].shape[0]
        self.fixed = None
        if bias is not None:
            b = np.asarray(bias, dtype=np.float64)
            if b.shape not in ((3,), (s, 3)) or not np.all(np.isfinite(b)):
                raise InputError(f"bias must be finite with shape (3,) or ({s}, 3) rad/s, got shape {b.shape}")
            self.fixed = np.broadcast_to(b, (s, 3)).astype(np.float32)
        self.bias: NDArray[np.float32] = np.zeros((s, 3), np.float32)

    def plan(self, n_samples: int, n_segments: int, fs: float, info: dict[str, Any]) -> None:
        self.bias = (self.fixed.copy() if self.fixed is not None
                     else self.rng.normal(scale=self.std, size=(n_segments, 3)).astype(np.float32))  # fmt: skip

    def apply(self, obs: Obs, k: int) -> None:
        obs["gyr"] = obs["gyr"] + self.bias


class ExtraNoise(_Perturbation):
    """Add white Gaussian noise per sample: ``acc_std`` (g), ``gyr_std`` (rad/s), ``mag_std`` (|B_earth|)."""

    def __init__(self, env: gym.Env[Obs, Any], acc_std: float = 0.01, gyr_std: float = 0.005, mag_std: float = 0.01,
                 seed: int | None = None):  # fmt: skip
        stds = {"acc": acc_std, "gyr": gyr_std, "mag": mag_std}
        if any(not np.isfinite(v) or v < 0 for v in stds.values()):
            raise InputError(f"noise standard deviations must be finite and >= 0, got {stds}")
        super().__init__(env, seed=seed, acc_std=acc_std, gyr_std=gyr_std, mag_std=mag_std)
        self.stds = {c: float(v) for c, v in stds.items() if v > 0}

    def plan(self, n_samples: int, n_segments: int, fs: float, info: dict[str, Any]) -> None:
        self._mag_on = bool(info.get("use_magnetometer", True))

    def apply(self, obs: Obs, k: int) -> None:
        for c, std in self.stds.items():
            if c == "mag" and not self._mag_on:
                continue
            obs[c] = (obs[c] + self.rng.normal(scale=std, size=obs[c].shape)).astype(np.float32)


class NoMagnetometer(_Perturbation):
    """The paper's no-magnetometer ablation: ``mag`` observations are zeros, and the reset info's
    ``use_magnetometer``/``trial_spec`` say so (same as ``make(..., use_magnetometer=False)``)."""

    def __init__(self, env: gym.Env[Obs, Any]):
        super().__init__(env, _seeded=False)

    @property
    def trial_spec(self) -> Any:
        return dataclasses.replace(self.env.get_wrapper_attr("trial_spec"), use_magnetometer=False)

    def apply(self, obs: Obs, k: int) -> None:
        obs["mag"] = np.zeros_like(obs["mag"])

    def patch_info(self, info: dict[str, Any]) -> dict[str, Any]:
        info = dict(info, use_magnetometer=False)
        if "trial_spec" in info:
            info["trial_spec"] = dataclasses.replace(info["trial_spec"], use_magnetometer=False)
        return info
