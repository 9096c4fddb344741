"""The base of learned estimators: a torch module behind the suite's estimator contract.

A subclass names itself (``name``, the registry name its shipped weights are filed under), says where shipped
weights live (``weights_root / name / <dataset>.pt``) and builds its network in :meth:`build_module`. The
network's contract is one method::

    forward(inputs: dict[str, Tensor], state=None) -> (quat (B, T, S, 4), state)

with ``inputs`` holding ``acc``, ``gyr``, ``mag`` ``(B, T, S, 3)`` (g, rad/s, normalised field, segment frames),
``dt`` ``(B, T)`` seconds, ``valid`` ``(B, T)`` and any extra inputs from :meth:`prepare`; ``state`` carries
the recurrent state between calls, so one call over a whole trial equals calls over its samples one at a time.
Output quaternions are ``(w, x, y, z)``, segment→NWU world. The training pipeline (:func:`imubench.training.train`)
trains the same module; ``estimate`` runs it over a whole trial, ``step`` one sample, both in float64 (through the numpy
stepper below when the module has one).

Streaming fast path (optional): a module may also define ``numpy_stepper() -> stepper | None``, an inference-only
float64 numpy/numba twin of its eval-mode forward (:mod:`imubench.training.layers` has the blocks). The stepper's
``step(inputs) -> (S, 4)`` takes ``acc``, ``gyr``, ``mag`` ``(S, 3)`` (C-contiguous float64; the magnetometer zeroed
when it is not used), ``dt`` (float, s) and the arrays of :meth:`TorchEstimator.prepare_step`, and keeps its own
recurrent state (a fresh stepper is a fresh state); its ``sequence(inputs)`` takes a whole trial (``(T, S, 3)``,
``dt`` ``(T,)``, prepared arrays ``(T, S, C)``) and equals stepping through it. ``step`` and ``estimate`` use it
when the module offers one (None: not supported, e.g. another output representation), else run the torch module;
the stepper equals the torch module to rounding (~1e-15, tested), so either path gives the module's output.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from imubench.data.segments import SEGMENT_SETS, SegmentSet, find_segment_set
from imubench.errors import InputError, ParameterError
from imubench.estimators import BaseEstimator, TrialSpec
from imubench.io import file_sha256
from imubench.training.config import TrainConfig
from imubench.training.weights import load_weights, read_provenance

# Parameters of the estimator that choose the weights, not the network.
_LOADING_PARAMS = ("weights", "allow_other_dataset")

#: Networks loaded in this process, keyed by estimator class, weights file (path, mtime, size) and hyperparameters:
#: the harness builds a fresh estimator for every job, and loading (hash check, unpickling, building the module,
#: extracting the numpy twin's weights) cost ~10 ms each time. The modules are inference-only (eval mode, used under
#: ``inference_mode``), so estimators share them.
_LOADED: dict[tuple[Any, ...], tuple[nn.Module, dict[str, Any]]] = {}
_LOADED_MAX = 64


def positive_sizes(owner: str, **sizes: Any) -> None:
    """Refuse a network size (``hidden=0``, ``layers=-1``, ``graph_hidden=2.5``) that is not an integer >= 1: a
    network with no recurrent layer or no unit would train and ship without a word."""
    for name, value in sizes.items():
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
            raise ParameterError(f"{owner}: parameter {name!r} must be an integer >= 1, got {value!r}")


def segment_set(segments: tuple[str, ...]) -> SegmentSet:
    """The known segment set with exactly these ``segments`` (for its kinematic tree)."""
    found = find_segment_set(segments)
    if found is not None:
        return found
    raise InputError(f"no known segment set has the segments {list(segments)}; known sets: {sorted(SEGMENT_SETS)}")


class TorchEstimator(BaseEstimator):
    """Base class of learned estimators (see the module docstring).

    Constructor parameters of subclasses are their hyperparameters plus ``weights`` (a ``.pt`` path, or None
    for the shipped weights of the dataset the estimator is reset on) and ``allow_other_dataset`` (run weights
    trained on another dataset with the same segments, e.g. simulated → real; refused by default).
    """

    name: ClassVar[str] = ""
    weights_root: ClassVar[Path | None] = None
    weights: str | None = None
    allow_other_dataset: bool = False

    # --- to override -------------------------------------------------------------------------------
    def build_module(self, segments: tuple[str, ...], config: TrainConfig) -> nn.Module:
        """A fresh network for ``segments`` under training recipe ``config`` (output representation, dropout)."""
        raise NotImplementedError

    def prepare(self, acc: NDArray[Any], gyr: NDArray[Any], mag: NDArray[Any],
                dt: NDArray[Any]) -> dict[str, NDArray[Any]]:  # fmt: skip
        """Extra causal inputs ``{name: (T, S, C)}`` computed from a whole trial (none by default)."""
        return {}

    def prepare_step(self, acc: NDArray[Any], gyr: NDArray[Any], mag: NDArray[Any],
                     dt: float) -> dict[str, NDArray[Any]]:  # fmt: skip
        """Streaming twin of :meth:`prepare`: ``{name: (S, C)}`` for one sample (state kept by the subclass)."""
        return {}

    def prepare_training(self, acc: NDArray[Any], gyr: NDArray[Any], mag: NDArray[Any],
                         dt: NDArray[Any]) -> dict[str, NDArray[Any]]:  # fmt: skip
        """The extra inputs of a whole training or validation trial ``{name: (T, S, C)}`` (cut into windows with
        it): :meth:`prepare`'s unless a network needs more to start a window where a whole trial would be."""
        return self.prepare(acc, gyr, mag, dt)

    # --- parameters and weights --------------------------------------------------------------------
    def hyperparameters(self) -> dict[str, Any]:
        """Constructor parameters that shape the network (everything but how weights are chosen)."""
        return {k: v for k, v in self.get_params().items() if k not in _LOADING_PARAMS}

    @property
    def weights_sha256(self) -> str | None:
        """SHA-256 of the ``weights`` file, or of every shipped weights file of this estimator (they are chosen
        per dataset at reset); part of the harness's cache key, so retrained weights are never served stale."""
        files = (
            [Path(self.weights)]
            if self.weights is not None
            else (sorted((self.weights_root / self.name).glob("*.pt")) if self.weights_root is not None else [])
        )
        if not files:
            return None
        h = hashlib.sha256()
        try:
            for f in files:
                h.update(f.name.encode() + bytes.fromhex(file_sha256(f)))
        except OSError:
            return None
        return h.hexdigest()

    def weights_for(self, dataset: str) -> Path:
        """The weights file used on ``dataset``: ``weights`` when given, else the shipped file for it."""
        if self.weights is not None:
            return Path(os.fspath(self.weights)).expanduser()
        path = None if self.weights_root is None else self.weights_root / self.name / f"{dataset}.pt"
        if path is None or not path.is_file():
            shipped = sorted(p.stem for p in (self.weights_root / self.name).glob("*.pt")) if self.weights_root else []
            raise InputError(
                f"{self.name}: no shipped weights for dataset {dataset!r} (shipped: {shipped or 'none'}); train "
                f"them with `imubench train {self.name} --dataset {dataset}` and pass weights=PATH"
            )
        return path

    def has_weights_for(self, dataset: str) -> bool:
        """Whether this estimator can run on ``dataset``: given weights, or shipped weights for it."""
        try:
            self.weights_for(dataset)
        except InputError:
            return False
        return True

    def training_provenance(self, dataset: str) -> dict[str, Any] | None:
        """A short record of how the weights used on ``dataset`` were trained (for result files and the board)."""
        try:
            path = self.weights_for(dataset)
            prov = read_provenance(path)
        except InputError:
            return None
        t = prov.get("training", {})
        return {
            "weights": path.name if self.weights is None else str(path), "weights_sha256": prov.get("weights_sha256"),
            "dataset": prov.get("dataset"), "splits": prov.get("splits"), "trained_on": prov.get("trained_on"),
            "recipe": prov.get("recipe"), "epochs_run": t.get("epochs_run"), "complete": t.get("complete"),
            "optimizer_steps": t.get("optimizer_steps"), "best_epoch": t.get("best_epoch"),
            "best_val_qad_deg": t.get("best_val_qad_deg"), "wall_s": t.get("wall_s"),
            "git_commit": prov.get("environment", {}).get("git_commit"), "command": prov.get("command"),
            "recipe_name": t.get("recipe_name", "paper"), "initial_val_qad_deg": (t.get("initial") or {}).get(
                "val_qad_deg"), "seeds": t.get("seeds"),
            **({"extra_training": t["extra_training"]} if t.get("extra_training") else {}),
        }  # fmt: skip

    def _check_compatible(self, prov: dict[str, Any], spec: TrialSpec, path: Path) -> None:
        trained = prov.get("dataset", {}) if isinstance(prov.get("dataset"), dict) else {}
        segments = tuple(prov.get("segments", ()))
        how = f"train weights for it with `imubench train {self.name} --dataset {spec.dataset or 'DATASET'}`"
        if prov.get("model", {}).get("name") not in (None, self.name):
            raise InputError(f"weights {path} belong to estimator {prov['model']['name']!r}, not {self.name!r}")
        if segments != tuple(spec.segments):
            raise InputError(
                f"{self.name}: weights {path} were trained on segments {list(segments)} of "
                f"{trained.get('name')!r}, but this trial has {list(spec.segments)}; {how}"
            )
        if spec.dataset and trained.get("name") != spec.dataset and not self.allow_other_dataset:
            raise InputError(
                f"{self.name}: weights {path} were trained on {trained.get('name')!r} (release "
                f"{trained.get('release', trained.get('sha256', '?'))}), not {spec.dataset!r}; {how}, or pass "
                "allow_other_dataset=True to run them anyway (e.g. simulated -> real transfer)"
            )
        fs = float(prov.get("fs", spec.fs))
        if abs(fs - spec.fs) > 1e-6 * fs:
            raise InputError(f"{self.name}: weights {path} were trained at {fs} Hz, this trial runs at {spec.fs} Hz")

    def module_from_weights(self, path: str | os.PathLike[str]) -> tuple[nn.Module, dict[str, Any]]:
        """The network stored in ``path`` (float64, eval mode) and its provenance."""
        state, prov = load_weights(path)
        hyper = prov.get("model", {}).get("hyperparameters", {})
        rebuilt = type(self)(**{**self.get_params(), **hyper})
        module = rebuilt.build_module(tuple(prov["segments"]), TrainConfig.from_dict(prov["recipe"]))
        try:
            module.load_state_dict(state)
        except RuntimeError as err:
            first = str(err).splitlines()[0]
            raise InputError(f"weights {path} do not fit {self.name} with {hyper}: {first}") from None
        return module.double().eval(), prov

    # --- the estimator contract --------------------------------------------------------------------
    def reset(self, spec: TrialSpec) -> None:
        super().reset(spec)
        # One sample of a recurrent network is far too little work to split across threads; extra threads only
        # spin-wait (and oversubscribe the harness's worker processes).
        torch.set_num_threads(1)
        path = self.weights_for(spec.dataset)
        stat = path.stat()
        key = (type(self), str(path.resolve()), stat.st_mtime_ns, stat.st_size,
               json.dumps(self.hyperparameters(), sort_keys=True, default=repr))  # fmt: skip
        if getattr(self, "_loaded_key", None) != key:
            loaded = _LOADED.get(key)
            if loaded is None:
                self._check_compatible(read_provenance(path), spec, path)
                loaded = self.module_from_weights(path)
                _LOADED[key] = loaded
                while len(_LOADED) > _LOADED_MAX:
                    _LOADED.pop(next(iter(_LOADED)))
            self._module, self._provenance = loaded
            self._loaded_key = key
        self._check_compatible(self._provenance, spec, path)
        self._use_mag = bool(spec.use_magnetometer and self._provenance["recipe"].get("use_magnetometer", True))
        self._state: Any = None
        # The numpy twin of the module's step (its weights are extracted once per loaded module), or None.
        make = getattr(self._module, "numpy_stepper", None)
        self._stepper: Any = make() if make is not None else None
        self._shape = (len(spec.segments), 3)

    def _inputs(self, acc: Any, gyr: Any, mag: Any, dt: Any, extra: dict[str, Any]) -> dict[str, torch.Tensor]:
        def f64(x: Any) -> torch.Tensor:
            return torch.from_numpy(np.array(x, dtype=np.float64))  # a copy: inputs may be read-only views

        a = f64(acc)
        lead = a.shape[:-2]  # (T,) for a trial, () for one sample
        m = f64(mag) if self._use_mag else torch.zeros_like(a)
        d = torch.broadcast_to(f64(dt), lead)
        out = {"acc": a, "gyr": f64(gyr), "mag": m, "dt": d, "valid": torch.ones(lead, dtype=torch.bool)}
        out.update({k: f64(v) for k, v in extra.items()})
        if not lead:  # one sample: add the time axis
            out = {k: v.unsqueeze(0) for k, v in out.items()}
        return {k: v.unsqueeze(0) for k, v in out.items()}  # batch axis

    def estimate(self, acc: NDArray[Any], gyr: NDArray[Any], mag: NDArray[Any], dt: Any) -> NDArray[np.float64]:
        """Whole trial ``(T, S, 3)`` → ``(T, S, 4)``; equals :meth:`step` over the samples (float64).

        With a numpy stepper, a fresh one runs the trial in its ``sequence`` form (compiled loops over time, the
        step's arithmetic at every sample); otherwise the torch module runs the whole trial at once.
        """
        # A writable copy, not broadcast_to's read-only view: numba compiles every kernel once more for a read-only
        # array, and the streaming path passes writable ones.
        dt_arr = np.array(np.broadcast_to(np.asarray(dt, dtype=np.float64), (np.shape(acc)[0],)))
        mag_in = mag if self._use_mag else np.zeros_like(acc)
        extra = self.prepare(acc, gyr, mag_in, dt_arr)
        make = getattr(self._module, "numpy_stepper", None)
        stepper = make() if make is not None and self._stepper is not None else None
        if stepper is not None:
            return self._numpy_sequence(stepper, acc, gyr, mag_in, dt_arr, extra)
        inputs = self._inputs(acc, gyr, mag, dt_arr, extra)
        with torch.inference_mode():
            quat, _ = self._module(inputs, None)
        return quat[0].numpy()

    def _numpy_sequence(self, stepper: Any, acc: Any, gyr: Any, mag: Any, dt: NDArray[np.float64],
                        extra: dict[str, Any]) -> NDArray[np.float64]:  # fmt: skip
        """:meth:`estimate` through ``stepper.sequence`` (shapes checked here: the kernels do not bounds-check)."""

        def f64(x: Any) -> NDArray[np.float64]:
            return np.ascontiguousarray(x, dtype=np.float64)

        inputs = {"acc": f64(acc), "gyr": f64(gyr), "mag": f64(mag), "dt": f64(dt)}
        t = inputs["acc"].shape[0]
        want = (t, *self._shape)
        for k in ("acc", "gyr", "mag"):
            if inputs[k].shape != want:
                raise ValueError(f"{self.name}: estimate expects acc, gyr, mag of shape {want}, got {k} "
                                 f"{inputs[k].shape}")  # fmt: skip
        if t == 0:
            return np.empty((0, self._shape[0], 4))
        for k, v in extra.items():
            inputs[k] = f64(v)
            if inputs[k].shape[:2] != want[:2]:
                raise ValueError(f"{self.name}: prepared input {k!r} has shape {inputs[k].shape}, expected "
                                 f"{want[:2]} + (C,)")  # fmt: skip
        return stepper.sequence(inputs)

    def step(self, acc: NDArray[Any], gyr: NDArray[Any], mag: NDArray[Any], dt: float) -> NDArray[np.float64]:
        """One sample ``(S, 3)`` → ``(S, 4)``, carrying the network's state (numpy stepper when there is one)."""
        if self._stepper is not None:
            a = np.ascontiguousarray(acc, dtype=np.float64)
            m = np.ascontiguousarray(mag, dtype=np.float64) if self._use_mag else np.zeros_like(a)
            g = np.ascontiguousarray(gyr, dtype=np.float64)
            if a.shape != self._shape or g.shape != self._shape or m.shape != self._shape:
                # The compiled kernels index without bounds checks: refuse any other shape here.
                raise ValueError(f"{self.name}: step expects acc, gyr, mag of shape {self._shape}, got "
                                 f"{a.shape}, {g.shape}, {m.shape}")  # fmt: skip
            inputs = {"acc": a, "gyr": g, "mag": m, "dt": float(dt)}
            for k, v in self.prepare_step(a, g, m, dt).items():
                inputs[k] = np.ascontiguousarray(v, dtype=np.float64)
            return self._stepper.step(inputs)
        return self._torch_step(acc, gyr, mag, dt)

    def _torch_step(self, acc: NDArray[Any], gyr: NDArray[Any], mag: NDArray[Any], dt: float) -> NDArray[np.float64]:
        """:meth:`step` through the torch module (the path of modules without a numpy stepper)."""
        mag_in = mag if self._use_mag else np.zeros_like(acc)
        inputs = self._inputs(acc, gyr, mag, dt, self.prepare_step(acc, gyr, mag_in, dt))
        with torch.inference_mode():
            quat, self._state = self._module(inputs, self._state)
        return quat[0, 0].numpy()
