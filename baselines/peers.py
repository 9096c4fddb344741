"""Adapters for published peer estimators, registered only when their package is installed.

``vqf-9d`` and ``vqf-6d`` wrap VQF (Laidig & Seel 2023, PyPI ``vqf``, a core dependency): one C++ VQF per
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
HAVE_RIANN = importlib.util.find_spec("riann") is not None and importlib.util.find_spec("onnxruntime") is not None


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
        self._filters = [VQF(ts, tauAcc=float(self.tau_acc), tauMag=float(self.tau_mag)) for _ in spec.segments]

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


class RIANN(BaseEstimator):
    """RIANN (Weber, Gühmann & Seel 2021, PyPI ``riann``, extra ``peers``): a pretrained 2-layer GRU run by
    onnxruntime, one hidden state per segment. Inputs acc (converted g -> m/s²), gyr rad/s and the sampling
    time ``1/spec.fs``; output w-first sensor -> earth (z up) quaternions. Heading is unobservable without a
    magnetometer, so it is arbitrary: judge RIANN on inclination (BROAD's split), not on the QAD headline."""

    def __init__(self) -> None:
        pass

    def _session(self) -> Any:
        if getattr(self, "_sess", None) is None:
            import importlib.resources

            import onnxruntime as ort

            opts = ort.SessionOptions()
            opts.intra_op_num_threads = 1  # the harness parallelises over trials; one thread per worker
            opts.inter_op_num_threads = 1
            # The package's own loader resolves its model path wrongly (riann 0.2.0); open the file directly.
            path = str(importlib.resources.files("riann") / "riann.onnx")
            self._sess = ort.InferenceSession(path, sess_options=opts, providers=["CPUExecutionProvider"])
        return self._sess

    def reset(self, spec: TrialSpec) -> None:
        """Fresh hidden states (2 layers × 200) for every segment, sampling time ``1/spec.fs``."""
        super().reset(spec)
        if not spec.fs > 0:
            raise ValueError(f"RIANN needs a positive sampling rate, got spec.fs={spec.fs!r}")
        self._dt = np.float32(1.0 / float(spec.fs))
        self._h = np.zeros((len(spec.segments), 2, 1, 1, 200), dtype=np.float32)

    def _inputs(self, acc: Any, gyr: Any) -> np.ndarray:
        acc = np.asarray(acc, dtype=np.float64) * G0
        gyr = np.asarray(gyr, dtype=np.float64)
        dt = np.full((*acc.shape[:-1], 1), self._dt)
        return np.concatenate([acc, gyr, dt], axis=-1).astype(np.float32)

    def step(self, acc: Any, gyr: Any, mag: Any, dt: float) -> np.ndarray:
        """``acc`` (S,3) g, ``gyr`` (S,3) rad/s -> (S,4) segment -> world (z up, free heading)."""
        if not hasattr(self, "_h"):
            raise RuntimeError("call reset(spec) before step()")
        x = self._inputs(acc, gyr)
        sess = self._session()
        out = np.empty((x.shape[0], 4))
        for s in range(x.shape[0]):
            q, self._h[s] = sess.run(None, {"input": x[None, None, s], "h0": self._h[s]})
            out[s] = q[0, 0]
        return rot.normalize(out)

    def estimate(self, acc: Any, gyr: Any, mag: Any, dt: Any) -> np.ndarray:
        """Whole trial, one sequence per segment (the same GRU): (T,S,3) arrays -> (T,S,4)."""
        if not hasattr(self, "_h"):
            raise RuntimeError("call reset(spec) before estimate()")
        x = self._inputs(acc, gyr)
        sess = self._session()
        out = np.empty((x.shape[0], x.shape[1], 4))
        for s in range(x.shape[1]):
            q, self._h[s] = sess.run(None, {"input": np.ascontiguousarray(x[None, :, s]), "h0": self._h[s]})
            out[:, s] = q[0]
        return rot.normalize(out)


if HAVE_RIANN:
    # Not a default baseline: ~20x slower than the numba filters on CPU, and an optional extra.
    register_estimator(
        "riann",
        RIANN,
        version="0.2",
        family="peer",
        baseline=False,
        reference="Weber, Gühmann & Seel 2021, RIANN (PyPI riann), ONNX GRU; heading arbitrary",
    )
