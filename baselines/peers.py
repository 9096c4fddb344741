"""Adapters for published peer filters, registered only when their optional package is installed.

``vqf-9d`` and ``vqf-6d`` wrap VQF (Laidig & Seel 2023, PyPI ``vqf``, extra ``peers``): one C++ VQF per
segment, ``update`` per sample in ``step`` and ``updateBatch`` in ``estimate`` (the same C++ code, so both
agree exactly). VQF needs a fixed sampling time, taken from ``spec.fs``; a varying ``dt`` is ignored.
Conversions at this boundary: acc g -> m/s² (VQF's rest detection thresholds are in m/s²), VQF's 9D earth
frame ENU -> NWU (``q_NWU = R_z(−90°) ⊗ q_ENU``); 6D output is z-up with a free heading, left as is.
Quaternions ``(w, x, y, z)``, segment -> world.
"""

from __future__ import annotations

import importlib.util
from typing import Any

import numpy as np

from imubench import rotations as rot
from imubench.estimators import BaseEstimator, TrialSpec, register_estimator

#: Standard gravity used to turn the canonical acc (g) back into m/s² for VQF.
G0 = 9.80665
#: ENU -> NWU: a −90° turn about the shared up axis.
ENU_TO_NWU = rot.from_axis_angle(np.array([0.0, 0.0, 1.0]), -np.pi / 2)

HAVE_VQF = importlib.util.find_spec("vqf") is not None


class _VQF(BaseEstimator):
    """VQF for every segment; ``tau_acc``, ``tau_mag`` in seconds (VQF defaults 3 and 9)."""

    nine_d: bool = True

    def __init__(self, tau_acc: float = 3.0, tau_mag: float = 9.0) -> None:
        self.tau_acc = tau_acc
        self.tau_mag = tau_mag
        for name, v in (("tau_acc", tau_acc), ("tau_mag", tau_mag)):
            if not float(v) > 0:
                raise ValueError(f"parameter {name!r} must be > 0 seconds, got {v!r}")

    def reset(self, spec: TrialSpec) -> None:
        """One fresh VQF per segment at ``1/spec.fs``."""
        from vqf import VQF

        super().reset(spec)
        if not spec.fs > 0:
            raise ValueError(f"VQF needs a positive sampling rate, got spec.fs={spec.fs!r}")
        ts = 1.0 / float(spec.fs)
        self._use_mag = self.nine_d and spec.use_magnetometer
        self._filters = [
            VQF(ts, tauAcc=float(self.tau_acc), tauMag=float(self.tau_mag)) for _ in spec.segments
        ]

    def _out(self, q: np.ndarray) -> np.ndarray:
        return rot.multiply(ENU_TO_NWU, q) if self._use_mag else q

    def step(self, acc: Any, gyr: Any, mag: Any, dt: float) -> np.ndarray:
        """``acc`` (S,3) g, ``gyr`` (S,3) rad/s, ``mag`` (S,3) normalised -> (S,4) segment -> NWU."""
        if not hasattr(self, "_filters"):
            raise RuntimeError("call reset(spec) before step()")
        acc = np.asarray(acc, dtype=np.float64) * G0
        gyr = np.asarray(gyr, dtype=np.float64)
        out = np.empty((len(self._filters), 4))
        mag_ok = self._use_mag and mag is not None
        for s, f in enumerate(self._filters):
            m = np.ascontiguousarray(mag[s], dtype=np.float64) if mag_ok else None
            if m is not None and np.all(np.isfinite(m)):
                f.update(np.ascontiguousarray(gyr[s]), np.ascontiguousarray(acc[s]), m)
            else:
                f.update(np.ascontiguousarray(gyr[s]), np.ascontiguousarray(acc[s]))
            out[s] = f.getQuat9D() if self._use_mag else f.getQuat6D()
        return self._out(out)

    def estimate(self, acc: Any, gyr: Any, mag: Any, dt: Any) -> np.ndarray:
        """Whole trial with ``updateBatch``: (T,S,3) arrays -> (T,S,4) segment -> NWU."""
        if not hasattr(self, "_filters"):
            raise RuntimeError("call reset(spec) before estimate()")
        acc = np.asarray(acc, dtype=np.float64) * G0
        gyr = np.asarray(gyr, dtype=np.float64)
        out = np.empty((acc.shape[0], len(self._filters), 4))
        key = "quat9D" if self._use_mag else "quat6D"
        for s, f in enumerate(self._filters):
            a = np.ascontiguousarray(acc[:, s])
            g = np.ascontiguousarray(gyr[:, s])
            m = None if not self._use_mag or mag is None else np.ascontiguousarray(mag[:, s], dtype=np.float64)
            if m is not None and not np.all(np.isfinite(m)):
                # Missing mag samples: step() switches to 6D updates there, so do the same sample by sample.
                for k in range(a.shape[0]):
                    if np.all(np.isfinite(m[k])):
                        f.update(g[k], a[k], m[k])
                    else:
                        f.update(g[k], a[k])
                    out[k, s] = f.getQuat9D()
                continue
            res = f.updateBatch(g, a, m) if m is not None else f.updateBatch(g, a)
            out[:, s] = res[key]
        return self._out(out)


class VQF9D(_VQF):
    """VQF 9D (gyro + acc + mag, magnetic disturbance rejection), NWU output."""

    nine_d = True


class VQF6D(_VQF):
    """VQF 6D (gyro + acc); heading is free (starts at zero), z up."""

    nine_d = False


if HAVE_VQF:
    register_estimator("vqf-9d", VQF9D, version="2", family="peer",
                       reference="Laidig & Seel 2023, VQF (PyPI vqf), 9D")  # fmt: skip
    register_estimator("vqf-6d", VQF6D, version="2", family="peer",
                       reference="Laidig & Seel 2023, VQF (PyPI vqf), 6D")  # fmt: skip
