"""Plumbing shared by the numba filters: input checks, the TRIAD start and the step/estimate wrappers.

Every filter keeps its state in arrays over ``N`` independent filters (segments, or segments × trials
flattened) and runs one numba kernel over ``(T, N, 3)`` inputs. ``step`` calls the same kernel with
``T = 1`` on preallocated buffers, so streaming and whole-trial estimates are the same computation
(numerically identical) and the per-step Python overhead is a few microseconds.

Conventions: acc specific force (any unit, normalised inside; g in imubench), gyr rad/s, mag normalised
(``|B| ≈ 1``), dt seconds; quaternions ``(w, x, y, z)``, segment -> world, NWU world.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from imubench import rotations as rot
from imubench.estimators import BaseEstimator, TrialSpec

Array = NDArray[np.float64]


def check_positive(name: str, value: float, *, allow_zero: bool = True) -> float:
    """``value`` as a float, or ``ValueError`` naming the parameter when it is negative or not finite."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"parameter {name!r} must be a number, got {value!r}") from None
    if not math.isfinite(v) or v < 0.0 or (v == 0.0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"parameter {name!r} must be finite and {bound}, got {value!r}")
    return v


def check_band(band: Any) -> tuple[float, float]:
    """A ``(low, high)`` band on the normalised field norm with ``0 <= low < high``."""
    try:
        lo, hi = (float(b) for b in band)
    except (TypeError, ValueError):
        raise ValueError(f"parameter 'band' must be a pair (low, high), got {band!r}") from None
    if not (math.isfinite(lo) and lo >= 0.0 and hi > lo):
        raise ValueError(f"parameter 'band' must satisfy 0 <= low < high (normalised field norm), got {band!r}")
    return lo, hi


def _vectors(name: str, x: Any, ndim: int) -> Array:
    arr = np.ascontiguousarray(x, dtype=np.float64)
    if arr.ndim != ndim or arr.shape[-1] != 3:
        want = "(T, N, 3)" if ndim == 3 else "(N, 3)"
        raise ValueError(f"{name} must have shape {want}, got {arr.shape}")
    return arr


def as_dt(dt: Any, t: int) -> Array:
    """Time steps as a ``(T,)`` float64 array of finite, positive seconds."""
    arr = np.asarray(dt, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(t, float(arr))
    if arr.shape != (t,):
        raise ValueError(f"dt must be a float or an array of shape ({t},) seconds, got shape {arr.shape}")
    if not np.all(np.isfinite(arr) & (arr > 0)):
        raise ValueError("dt must be finite and > 0 seconds everywhere")
    return np.ascontiguousarray(arr)


def as_batch(acc: Any, gyr: Any, mag: Any, dt: Any, q0: Any) -> tuple[Array, Array, Array, Array, Array]:
    """Validated float64 ``acc, gyr, mag`` (T,N,3), ``dt`` (T,) and a copy of ``q0`` (N,4).

    ``mag=None`` becomes NaN, which every kernel treats as "no magnetometer sample".
    """
    acc = _vectors("acc", acc, 3)
    gyr = _vectors("gyr", gyr, 3)
    mag = np.full_like(acc, np.nan) if mag is None else _vectors("mag", mag, 3)
    if gyr.shape != acc.shape or mag.shape != acc.shape:
        raise ValueError(f"acc, gyr and mag must have the same shape, got {acc.shape}, {gyr.shape}, {mag.shape}")
    q = np.array(q0, dtype=np.float64)
    if q.shape != (acc.shape[1], 4):
        raise ValueError(f"q0 must have shape ({acc.shape[1]}, 4), got {q.shape}")
    return acc, gyr, mag, as_dt(dt, acc.shape[0]), rot.normalize(q)


def initial_orientation(acc0: Any, mag0: Any | None, use_mag: bool) -> Array:
    """Start orientation ``(N, 4)`` from one sample: TRIAD/e-compass (NWU) with a usable mag, else tilt only.

    A segment whose acc is missing or zero starts at identity.
    """
    acc0 = np.asarray(acc0, dtype=np.float64)
    q = rot.identity((acc0.shape[0],))
    ok_a = np.all(np.isfinite(acc0), axis=-1) & (np.linalg.norm(acc0, axis=-1) > 0)
    ok_m = np.zeros_like(ok_a)
    if use_mag and mag0 is not None:
        mag0 = np.asarray(mag0, dtype=np.float64)
        with np.errstate(invalid="ignore"):
            west = np.linalg.norm(np.cross(acc0, mag0), axis=-1)
            ok_m = ok_a & np.all(np.isfinite(mag0), axis=-1) & (west > 1e-9 * np.linalg.norm(acc0, axis=-1))
        if ok_m.any():
            q[ok_m] = rot.from_acc_mag(acc0[ok_m], mag0[ok_m])
    tilt = ok_a & ~ok_m
    if tilt.any():
        q[tilt] = rot.from_acc(acc0[tilt])
    return q


def broad_initial_orientation(acc0: Any, mag0: Any) -> Array:
    """The start state BROAD's example code gives its filters (``quatFromAccMag``), reproduced exactly.

    It builds the matrix whose columns are ``x = −m_h`` (the horizontal field reversed), ``y = up × x`` and
    ``up`` (all in the sensor frame) and uses its quaternion as the state, which is not the sensor->NWU
    orientation (it is the inverse of a south-east-up one); the filters then converge away from it during
    the rest phase. Only for ``broad_compat=True``, where the published numbers depend on it. ``(N, 4)``.
    """
    acc0 = np.asarray(acc0, dtype=np.float64)
    mag0 = np.asarray(mag0, dtype=np.float64)
    if not (np.all(np.isfinite(acc0)) and np.all(np.isfinite(mag0))):
        raise ValueError("broad_compat start needs finite acc and mag in the first sample")
    up = acc0 / np.linalg.norm(acc0, axis=-1, keepdims=True)
    x = np.cross(np.cross(up, -mag0), up)
    x = x / np.linalg.norm(x, axis=-1, keepdims=True)
    y = np.cross(up, x)
    return rot.from_matrix(np.stack([x, y, up], axis=-1))


class KernelFilter(BaseEstimator):
    """Base of the numba filters: subclasses define ``_alloc``, ``_run`` and their parameters.

    ``uses_mag`` says whether the update reads the magnetometer (it still needs
    ``spec.use_magnetometer``). The state is initialised from the first sample seen, by TRIAD whenever the
    magnetometer may be used (``spec.use_magnetometer``), IMU-only filters included: they use the field
    for their start only, so their heading starts right and then drifts with the gyro bias, as in the paper's
    protocol. With ``use_magnetometer=False`` the start is tilt only (zero heading).
    """

    uses_mag: ClassVar[bool] = False

    def reset(self, spec: TrialSpec) -> None:
        """Prepare for a new trial of ``spec.n_segments`` segments (state set at the first sample)."""
        super().reset(spec)
        n = len(spec.segments)
        if n < 1:
            raise ValueError("spec.segments must name at least one segment")
        self._n = n
        self._use_mag = bool(self.uses_mag and spec.use_magnetometer)
        self._init_mag = bool(spec.use_magnetometer)
        self._ready = False
        self._q = rot.identity((n,))
        self._alloc(n)
        # Streaming buffers: step() copies its inputs here and runs the kernel with T = 1.
        self._b_acc = np.empty((1, n, 3))
        self._b_gyr = np.empty((1, n, 3))
        self._b_mag = np.full((1, n, 3), np.nan)
        self._b_dt = np.empty(1)
        self._b_out = np.empty((1, n, 4))

    # -- hooks ---------------------------------------------------------------------------------------
    def _alloc(self, n: int) -> None:
        """Allocate algorithm-specific state for ``n`` filters."""

    def _start(self, acc0: Array, mag0: Array) -> None:
        """Set the state from the first sample (``(N, 3)`` each): TRIAD, or BROAD's start when asked."""
        if getattr(self, "broad_compat", False) and self._use_mag:
            self._q[:] = broad_initial_orientation(acc0, mag0)
        else:
            self._q[:] = initial_orientation(acc0, mag0, self._init_mag)

    def _run(self, acc: Array, gyr: Array, mag: Array, dt: Array, out: Array) -> None:
        raise NotImplementedError

    # -- contract ------------------------------------------------------------------------------------
    def _need_reset(self) -> None:
        if getattr(self, "_ready", None) is None:
            raise RuntimeError(f"{type(self).__name__}: call reset(spec) before step() or estimate()")

    def step(self, acc: Any, gyr: Any, mag: Any, dt: float) -> Array:
        """One sample for all segments: ``acc, gyr, mag`` (S,3), ``dt`` s -> ``(S, 4)`` quaternions (NWU)."""
        self._need_reset()
        shape = (self._n, 3)
        if np.shape(acc) != shape or np.shape(gyr) != shape or (mag is not None and np.shape(mag) != shape):
            raise ValueError(
                f"step expects acc, gyr, mag of shape {shape}, got {np.shape(acc)}, {np.shape(gyr)}, "
                f"{None if mag is None else np.shape(mag)}"
            )
        if not dt > 0 or not math.isfinite(dt):
            raise ValueError(f"dt must be finite and > 0 seconds, got {dt!r}")
        self._b_acc[0] = acc
        self._b_gyr[0] = gyr
        if mag is None:
            self._b_mag.fill(np.nan)
        else:
            self._b_mag[0] = mag
        if not self._ready:
            self._start(self._b_acc[0], self._b_mag[0])
            self._ready = True
        self._b_dt[0] = dt
        self._run(self._b_acc, self._b_gyr, self._b_mag, self._b_dt, self._b_out)
        return self._b_out[0].copy()

    def estimate(self, acc: Any, gyr: Any, mag: Any, dt: Any) -> Array:
        """Whole trial: ``acc, gyr, mag`` (T,S,3), ``dt`` float or (T,) s -> ``(T, S, 4)`` (NWU).

        Continues from the current state, so it equals calling ``step`` ``T`` times.
        """
        self._need_reset()
        acc, gyr, mag, dtv, _ = as_batch(acc, gyr, mag, dt, self._q)
        if acc.shape[1] != self._n:
            raise ValueError(f"estimate expects {self._n} segments (from reset), got arrays of shape {acc.shape}")
        out = np.empty((acc.shape[0], self._n, 4))
        if acc.shape[0] == 0:
            return out
        if not self._ready:
            self._start(acc[0], mag[0])
            self._ready = True
        self._run(acc, gyr, mag, dtv, out)
        return out
