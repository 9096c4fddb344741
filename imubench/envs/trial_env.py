"""TrialEnv: one gymnasium episode per recorded trial of a dataset split.

Each step emits one sample of every segment's readings and takes the estimator's orientation of every
segment for that sample as the action; the reward is minus the mean QAD over segments (rad). The
reference orientations stay inside the env: they are read only to score an action already given.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded
from numpy.typing import NDArray

from imubench import scoring
from imubench.data.catalog import DATASETS, DatasetNotFoundError, open_dataset
from imubench.data.dataset import Dataset
from imubench.envs._score import NON_FINITE, OK, ZERO_NORM, normalize_rows, score_step
from imubench.errors import InputError, UnknownNameError, did_you_mean
from imubench.estimators import TrialSpec
from imubench.estimators.parameters import parse_bool

Obs = dict[str, NDArray[Any]]


class InvalidActionError(InputError):
    """An action is not ``(S, 4)`` finite, non-zero quaternions; the message says what and where."""


class TrialEnv(gym.Env[Obs, NDArray[np.floating[Any]]]):
    """One episode per trial of ``dataset``'s ``split``.

    Observation (a ``Dict``): ``acc`` (g, specific force), ``gyr`` (rad/s), ``mag`` (normalised,
    zeros when ``use_magnetometer=False``), each ``Box(-inf, inf, (S, 3), float32)`` in the segment
    frames, and ``dt`` ``Box(0, inf, (1,), float64)``: seconds since the previous sample (``1/fs`` at
    sample 0). Action: ``Box(-1, 1, (S, 4), float32)``, one ``(w, x, y, z)`` segment->NWU-world
    quaternion per segment for the sample just observed; any non-zero finite norm and either sign is
    accepted (it is normalised), other actions raise :class:`InvalidActionError`.

    Reward: ``-mean_s QAD(action_s, reference_s)`` in rad (segments without reference skipped; 0.0
    if none). ``info["qad_deg"]`` holds the per-segment QAD (degrees) and ``info["scored"]`` which
    segments had a reference at this sample (unscored ones read 0.0 and are left out of the reward). A trial of
    ``T`` samples is ``T`` steps; the last returns ``truncated=True, terminated=False``, repeats the
    last observation and carries ``info["summary"]`` (pooled mean/std/RMSE QAD in degrees).

    Render modes: ``"ansi"`` (one text line) and ``"rgb_array"``: an ``(H, W, 3)`` uint8 picture of the
    skeleton (:mod:`imubench.plots.skeleton`, front and side views) of the last action over the reference
    of that same, already scored sample, bones coloured by their QAD; blank panels before the first
    action. It shows references the estimator has been scored on, so it is for people (gymnasium's
    ``RecordVideo``/``HumanRendering``), never for an estimator; the harness does not render.

    ``dataset`` is a :class:`~imubench.data.Dataset`, a catalog name (``"synth-mtwawinda"``) or a
    path to a canonical file. ``trials`` restricts the episodes: a list of trial ids of the split or a
    count (the first ``n`` ids). ``scale``/``data_seed`` select a synthetic dataset's variant.
    """

    metadata: dict[str, Any] = {"render_modes": ["ansi", "rgb_array"], "render_fps": 60}
    #: Size of an ``rgb_array`` frame (pixels, even for video codecs).
    render_size: tuple[int, int] = (640, 360)

    def __init__(
        self,
        dataset: Dataset | str | os.PathLike[str],
        split: str = "test",
        trials: Sequence[str] | int | None = None,
        use_magnetometer: bool = True,
        scale: float | str | None = None,
        data_seed: int = 0,
        render_mode: str | None = None,
    ):
        self.dataset = _open_dataset(dataset, scale, data_seed)
        self.split = split
        self.trial_ids = _select_trials(self.dataset, split, trials)
        # Read by type, like an estimator's parameters: "no" is false, never truthy text.
        self.use_magnetometer = parse_bool(use_magnetometer, "option 'use_magnetometer' of the environment")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise InputError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.render_mode = render_mode
        self._canvas: Any = None
        from imubench.body.kinematics import KinematicsError, skeleton_for

        modes = list(type(self).metadata["render_modes"])
        try:
            skeleton_for(self.dataset.segments)
        except KinematicsError:
            if render_mode == "rgb_array":
                raise  # refuse a dataset without a kinematic model now, not mid-episode
            modes = [m for m in modes if m != "rgb_array"]  # e.g. BROAD's single IMU: no skeleton to draw
        self.metadata = {**type(self).metadata, "render_fps": float(self.dataset.fs), "render_modes": modes}
        s = len(self.dataset.segments)
        vec = spaces.Box(-np.inf, np.inf, shape=(s, 3), dtype=np.float32)
        self.observation_space = spaces.Dict(
            {"acc": vec, "gyr": vec, "mag": vec, "dt": spaces.Box(0.0, np.inf, shape=(1,), dtype=np.float64)}
        )
        self.action_space = spaces.Box(-1.0, 1.0, shape=(s, 4), dtype=np.float32)
        self._order: NDArray[np.int64] | None = None
        self._pos = 0
        self._loaded: str | None = None
        self._k: int | None = None  # index of the sample whose action is awaited; None before reset
        self._last_reward = float("nan")
        self._last_action: NDArray[np.float64] | None = None  # kept only when rendering rgb_array

    # ------------------------------------------------------------------------------------------------
    @property
    def trial_spec(self) -> TrialSpec:
        """What an estimator is told before an episode (no reference data)."""
        return TrialSpec(
            segments=tuple(self.dataset.segments), fs=float(self._fs if self._loaded else self.dataset.fs),
            dataset=self.dataset.name, use_magnetometer=self.use_magnetometer,
        )  # fmt: skip

    @property
    def n_segments(self) -> int:
        return len(self.dataset.segments)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Obs, dict[str, Any]]:
        """Start the episode of ``options["trial"]`` (an id or an index into ``trial_ids``), else the next
        trial of a shuffled order drawn from ``np_random`` (redrawn on every seeded reset, so each trial
        comes once per pass). Returns sample 0's observation and the trial's identity (no reference).
        """
        super().reset(seed=seed)
        options = dict(options or {})
        choice = options.pop("trial", None)
        if options:
            raise InputError(f"unknown reset option(s) {sorted(options)}; the only option is 'trial'")
        if seed is not None or self._order is None:
            self._order = self.np_random.permutation(len(self.trial_ids))
            self._pos = 0
        if choice is None:
            tid = self.trial_ids[int(self._order[self._pos % len(self.trial_ids)])]
            self._pos += 1
        else:
            tid = self._resolve_trial(choice)
        self._load(tid)
        self._k = 0
        self._last_reward = float("nan")
        self._last_action = None
        return self._obs(0), self._reset_info()

    def step(self, action: NDArray[Any]) -> tuple[Obs, SupportsFloat, bool, bool, dict[str, Any]]:
        """Score ``action`` ``(S, 4)`` for the current sample and move to the next one."""
        k = self._k
        if k is None:
            raise ResetNeeded("call reset() before step()")
        if k >= self._t:
            raise ResetNeeded(f"the episode of trial {self._loaded!r} is over (truncated); call reset()")
        if np.iscomplexobj(action):  # numpy would drop the imaginary part with only a warning
            raise InvalidActionError(f"action must be real quaternions (w, x, y, z), got complex values of shape "
                                     f"{np.shape(action)}")  # fmt: skip
        a = np.ascontiguousarray(action, dtype=np.float64)
        if a.shape != self._qshape:
            raise InvalidActionError(
                f"action must be an array of shape {self._qshape} (one w, x, y, z quaternion per segment), "
                f"got shape {a.shape}"
            )
        err = self._err[k]
        status, seg, mean = score_step(a, self._ref[k], self._valid[k], err)
        if status != OK:
            raise self._action_error(status, seg, a, k)
        self._k = k + 1
        truncated = self._k >= self._t
        self._last_reward = -mean
        if self.render_mode == "rgb_array":
            self._last_action = a
        # NaN would make equal infos compare unequal (gymnasium's checker), so unscored segments read 0.0
        # and ``scored`` says which were scored.
        valid = self._valid[k]
        info: dict[str, Any] = {"sample": k, "qad_deg": np.where(valid, np.degrees(err), 0.0),
                                "scored": valid.copy()}  # fmt: skip
        if truncated:
            info["summary"] = self.summary()
        return self._obs(min(self._k, self._t - 1)), -mean, False, truncated, info

    def summary(self) -> dict[str, Any]:
        """Errors of the samples scored so far, in degrees: pooled mean/std/RMSE over samples and segments,
        RMSE over the motion mask (``rmse_total_deg``) and per-segment means."""
        n = self._k or 0
        err = np.degrees(self._err[:n])
        scored = np.isfinite(err)
        count = np.maximum(scored.sum(axis=0), 1)
        per_segment = np.where(scored.any(axis=0), np.where(scored, err, 0.0).sum(axis=0) / count, np.nan)
        s = scoring.pooled_summary(err, self._mask[:n])  # the same statistics evaluate and submit report
        return {
            "trial": self._loaded, "n_samples": n, "n_nan": s["n_nan"],
            "qad_mean_deg": s["qad_mean_deg"], "qad_std_deg": s["qad_std_deg"], "qad_rmse_deg": s["qad_rmse_deg"],
            "rmse_total_deg": s["rmse_total_deg"],
            "qad_mean_deg_per_segment": dict(zip(self.dataset.segments, per_segment.tolist(), strict=True)),
        }  # fmt: skip

    def render(self) -> str | NDArray[np.uint8] | None:
        """``"ansi"``: one line with the trial, the position and the last reward; ``"rgb_array"``: the
        skeleton picture ``(H, W, 3)`` uint8 of the last action over its (scored) reference sample."""
        if self.render_mode == "rgb_array":
            return self._render_rgb()
        if self.render_mode != "ansi":
            return None
        if self._k is None:
            return "TrialEnv: not reset\n"
        qad = np.degrees(-self._last_reward)
        return f"trial {self._loaded} sample {self._k}/{self._t} mean QAD {qad:.2f} deg\n"

    def _render_rgb(self) -> NDArray[np.uint8]:
        from imubench.body import kinematics as kin
        from imubench.plots.skeleton import SkeletonCanvas, facing

        sk = kin.skeleton_for(self.dataset.segments)
        if self._canvas is None:
            w, h = self.render_size
            self._canvas = SkeletonCanvas(sk, views=("front", "side"), figsize=(w / 80, h / 80), dpi=80,
                                          animated=True)  # fmt: skip
        a = self._last_action
        if self._k is None or a is None:
            empty = np.full((sk.n_keypoints, 3), np.nan)
            where = "not reset" if self._k is None else f"trial {self._loaded}: waiting for the first action"
            self._canvas.draw(empty, empty, np.zeros(len(sk.segments)), where)
        else:
            k = self._k - 1  # the sample the last action was scored on
            ref = np.where(self._valid[k][:, None], self._ref[k], np.nan)
            p_est, p_ref = facing(a, ref, sk)
            title = (f"{self.dataset.name}, trial {self._loaded}, sample {k} (t = {k / self._fs:.2f} s): "
                     f"mean QAD {np.degrees(-self._last_reward):.1f}°")  # fmt: skip
            self._canvas.draw(p_est, p_ref, np.degrees(self._err[k]), title)
        return self._canvas.rgb()

    def close(self) -> None:
        """Drop the loaded trial and the render figure (safe to call twice)."""
        self._loaded = None
        self._k = None
        self._canvas = None

    # ------------------------------------------------------------------------------------------------
    def _resolve_trial(self, choice: Any) -> str:
        if isinstance(choice, int | np.integer):
            if not 0 <= int(choice) < len(self.trial_ids):
                raise IndexError(f"trial index {choice} out of range for {len(self.trial_ids)} trials")
            return self.trial_ids[int(choice)]
        if choice in self.trial_ids:
            return str(choice)
        hint = did_you_mean(choice, self.trial_ids)
        raise UnknownNameError(f"trial {choice!r} is not among this env's {len(self.trial_ids)} trials "
                       f"(dataset {self.dataset.name!r}, split {self.split!r}).{hint}")  # fmt: skip

    def _load(self, tid: str) -> None:
        """Read a trial once and lay out every array a step needs (float32 obs, float64 reference)."""
        if tid == self._loaded:
            return
        trial = self.dataset.trial(tid)
        t, s = trial.n_samples, trial.n_segments
        self._acc = np.ascontiguousarray(trial.acc, dtype=np.float32)
        self._gyr = np.ascontiguousarray(trial.gyr, dtype=np.float32)
        self._mag = (np.ascontiguousarray(trial.mag, dtype=np.float32) if self.use_magnetometer
                     else np.zeros((t, s, 3), dtype=np.float32))  # fmt: skip
        self._dt = np.ascontiguousarray(trial.dt().reshape(t, 1), dtype=np.float64)
        ref = np.asarray(trial.quat, dtype=np.float64)
        self._valid = np.all(np.isfinite(ref), axis=-1)
        ref = np.where(self._valid[..., None], ref, np.array([1.0, 0.0, 0.0, 0.0]))
        self._ref = normalize_rows(np.ascontiguousarray(ref.reshape(t * s, 4))).reshape(t, s, 4)
        self._mask = trial.mask if trial.mask is not None else np.ones(t, dtype=bool)
        self._err = np.full((t, s), np.nan)
        self._t, self._qshape, self._fs = t, (s, 4), float(trial.fs)
        self._info = {
            "trial": trial.id, "subject": trial.subject, "sequence": trial.sequence,
            "repetition": trial.repetition, "segments": tuple(trial.segments), "fs": float(trial.fs),
            "n_samples": t, "dataset": self.dataset.name, "dataset_version": self.dataset.version,
            "dataset_sha256": self.dataset.sha256, "split": self.split,
            "use_magnetometer": self.use_magnetometer,
        }  # fmt: skip
        self._loaded = tid

    def _obs(self, k: int) -> Obs:
        # Fresh copies: a view would let the caller reach later samples through ``.base``.
        return {"acc": self._acc[k].copy(), "gyr": self._gyr[k].copy(), "mag": self._mag[k].copy(),
                "dt": self._dt[k].copy()}  # fmt: skip

    def _reset_info(self) -> dict[str, Any]:
        return {**self._info, "trial_spec": self.trial_spec}

    def _action_error(self, status: int, seg: int, a: NDArray[np.float64], k: int) -> InvalidActionError:
        name = self.dataset.segments[seg]
        where = f"segment {seg} ({name!r}) at sample {k} of trial {self._loaded!r}"
        if status == NON_FINITE:
            return InvalidActionError(f"action has a non-finite (NaN or inf) quaternion {a[seg].tolist()} for {where}; "
                                      "expected finite w, x, y, z")  # fmt: skip
        assert status == ZERO_NORM
        return InvalidActionError(f"action has a zero-norm quaternion {a[seg].tolist()} for {where}; "
                                  "expected a non-zero (ideally unit) w, x, y, z quaternion")  # fmt: skip


def _open_dataset(dataset: Dataset | str | os.PathLike[str], scale: float | str | None, seed: int) -> Dataset:
    """:func:`imubench.data.catalog.open_dataset`, naming the env id when a catalog dataset is absent."""
    try:
        return open_dataset(dataset, scale=scale, seed=seed)
    except DatasetNotFoundError as err:
        raise DatasetNotFoundError(f"env {DATASETS[str(dataset)].env_id}: {err}") from err


def _select_trials(dataset: Dataset, split: str, trials: Sequence[str] | int | None) -> list[str]:
    ids = dataset.split(split)
    if trials is None:
        chosen = ids
    elif isinstance(trials, int | np.integer):
        if trials < 1:
            raise InputError(f"trials must be a positive count or a list of trial ids, got {trials}")
        chosen = ids[: int(trials)]
    else:
        if isinstance(trials, str):
            trials = [trials]
        missing = [t for t in trials if t not in ids]
        if missing:
            raise UnknownNameError(f"trial(s) {missing[:5]} are not in split {split!r} of dataset {dataset.name!r} "
                           f"({len(ids)} trials, e.g. {ids[:3]})")  # fmt: skip
        chosen = list(trials)
    if not chosen:
        raise InputError(f"split {split!r} of dataset {dataset.name!r} has no trials")
    return chosen
