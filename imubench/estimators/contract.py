"""The estimator contract: the :class:`TrialSpec` an estimator is reset with, the :class:`Estimator` protocol,
the optional :class:`BaseEstimator` base, :func:`get_params` and :func:`run_trial` (the whole trial through
``estimate`` when it exists, else step by step).

An estimator is any object with::

    reset(spec: TrialSpec) -> None
    step(acc, gyr, mag, dt) -> (S, 4)          # (S, 3) arrays in the segment frames, dt seconds
    estimate(acc, gyr, mag, dt) -> (T, S, 4)   # optional: (T, S, 3) arrays, dt float or (T,) array

Units: acc specific force in g (+1 g up at rest), gyr rad/s, mag normalised (|B_earth| = 1).
Outputs are unit quaternions ``(w, x, y, z)`` rotating segment to the NWU world. ``step`` may use only
the samples seen so far; ``estimate`` must equal stepping (``check_estimator`` proves it).
Parameters are plain constructor keywords (scikit-learn style), so ``make_estimator("madgwick-marg",
beta=0.1)`` builds one.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from imubench.errors import InputError, ParameterError


@dataclass(frozen=True)
class TrialSpec:
    """What an estimator is told before a trial: segment names, sampling rate (Hz), dataset name."""

    segments: tuple[str, ...]
    fs: float
    dataset: str = ""
    use_magnetometer: bool = True

    @property
    def n_segments(self) -> int:
        return len(self.segments)


@runtime_checkable
class Estimator(Protocol):
    """Structural type of an estimator (``estimate`` is optional and not part of the protocol)."""

    def reset(self, spec: TrialSpec) -> None: ...

    def step(self, acc: NDArray[Any], gyr: NDArray[Any], mag: NDArray[Any], dt: float) -> NDArray[Any]: ...


class BaseEstimator:
    """Convenience base: scikit-learn style ``get_params``/``set_params`` and a stored ``spec``.

    Subclasses store every constructor argument under the same attribute name.
    """

    spec: TrialSpec | None = None

    @classmethod
    def _param_names(cls) -> list[str]:
        return [p.name for p in constructor_parameters(cls) if p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]

    def get_params(self) -> dict[str, Any]:
        """Constructor parameters and their current values."""
        return {name: getattr(self, name) for name in self._param_names()}

    def set_params(self, **params: Any) -> BaseEstimator:
        valid = set(self._param_names())
        for key, value in params.items():
            if key not in valid:
                raise ParameterError(f"{type(self).__name__} has no parameter {key!r}; parameters: {sorted(valid)}")
            setattr(self, key, value)
        return self

    def reset(self, spec: TrialSpec) -> None:
        self.spec = spec

    def step(self, acc: NDArray[Any], gyr: NDArray[Any], mag: NDArray[Any], dt: float) -> NDArray[Any]:
        raise NotImplementedError

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({args})"


def constructor_parameters(factory: Any) -> list[inspect.Parameter]:
    """The parameters ``factory`` takes (a class's ``__init__``, or a function), ``self`` left out: the one
    signature introspection behind ``get_params``, the registry's defaults and checks, and the recipe."""
    target = factory.__init__ if inspect.isclass(factory) else factory
    return [p for p in inspect.signature(target).parameters.values() if p.name != "self"]


def get_params(estimator: object) -> dict[str, Any]:
    """Parameters of any estimator: ``get_params()`` when it has one, else its constructor arguments."""
    if hasattr(estimator, "get_params"):
        return dict(estimator.get_params())
    return {
        p.name: getattr(estimator, p.name)
        for p in constructor_parameters(type(estimator))
        if hasattr(estimator, p.name)
    }


def run_trial(
    estimator: Any,
    acc: NDArray[Any],
    gyr: NDArray[Any],
    mag: NDArray[Any],
    dt: NDArray[Any] | float,
    spec: TrialSpec,
    stream: bool = False,
) -> NDArray[np.float64]:
    """Run an estimator over one trial ``(T, S, 3)`` arrays; the whole-trial fast path unless ``stream``.

    Returns ``(T, S, 4)`` float64 quaternions. ``dt`` is a float or ``(T,)`` seconds since the previous sample.
    """
    t = acc.shape[0]
    dt_arr = np.broadcast_to(np.asarray(dt, dtype=np.float64), (t,))
    estimator.reset(spec)
    if not stream and hasattr(estimator, "estimate"):
        out = np.asarray(estimator.estimate(acc, gyr, mag, dt), dtype=np.float64)
    else:
        out = np.empty((t, spec.n_segments, 4))
        for k in range(t):
            q = np.asarray(estimator.step(acc[k], gyr[k], mag[k], float(dt_arr[k])))
            if q.shape != out.shape[1:]:
                raise InputError(
                    f"estimator {type(estimator).__name__}.step returned shape {q.shape} at sample {k}, "
                    f"expected {out.shape[1:]}"
                )
            out[k] = q
    expected = (t, spec.n_segments, 4)
    if out.shape != expected:
        raise InputError(f"estimator {type(estimator).__name__} returned shape {out.shape}, expected {expected}")
    return out
