"""Adapters for published peer estimators, registered only when their package is installed.

``vqf-9d`` and ``vqf-6d`` wrap VQF (Laidig & Seel 2023, PyPI ``vqf``, a core dependency): one C++ VQF per
segment, ``update`` per sample in ``step`` and ``updateBatch`` in ``estimate`` (the same C++ code, so both
agree exactly). VQF needs a fixed sampling time, taken from ``spec.fs``; a varying ``dt`` is ignored.
Conversions at this boundary: acc g -> m/s² (VQF's rest detection thresholds are in m/s²), VQF's 9D earth
frame ENU -> NWU (``q_NWU = R_z(−90°) ⊗ q_ENU``); 6D output is z-up with a free heading, left as is.
Quaternions ``(w, x, y, z)``, segment -> world.
"""

from __future__ import annotations

import importlib.metadata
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


def _ring_installed() -> bool:
    """``imt-ring`` is installed (its import name ``ring`` is shared by an unrelated cache package)."""
    try:
        importlib.metadata.distribution("imt-ring")
    except importlib.metadata.PackageNotFoundError:
        return False
    return True


HAVE_RING = _ring_installed()
#: The message when RING is asked for without its package.
RING_MISSING = (
    "the RING peer needs the imt-ring package (and JAX): pip install -e '.[ring]'; docs/peers.md lists "
    "the versions it runs with"
)
#: RING's published training range of sampling rates (Hz).
RING_FS_RANGE = (40.0, 200.0)


def ring_groups(parents: tuple[int, ...], chains: str = "pairs") -> tuple[tuple[int, ...], np.ndarray]:
    """RING's parent array ``lam`` and the ``(B, N)`` segment indices of the ``B`` graphs fed in one batch.

    ``"pairs"``: every parent→child joint is its own two-body chain ``lam = (-1, 0)`` (parent first), the
    regime RING was trained on (chains of 1-4 bodies); ``"tree"``: the dataset's whole tree as one graph.
    A set without joints is one single-body graph."""
    n = len(parents)
    if chains == "tree" or n == 1:
        return tuple(int(p) for p in parents), np.arange(n)[None]
    if chains != "pairs":
        raise ValueError(f"chains must be 'pairs' or 'tree', got {chains!r}")
    return (-1, 0), np.array([(p, c) for c, p in enumerate(parents) if p >= 0], dtype=np.int64)


def _without_heading(q: np.ndarray) -> np.ndarray:
    """``q`` (…,4) segment -> world with its rotation about world z removed (``q = R_z(ψ) ⊗ q_incl``)."""
    twist = np.zeros_like(q)
    twist[..., 0], twist[..., 3] = q[..., 0], q[..., 3]
    return rot.multiply(rot.conjugate(rot.normalize(twist)), q)


class RINGPeer(BaseEstimator):
    """RING (Bachhuber et al., PyPI ``imt-ring``, extra ``ring``): message-passing recurrent networks over
    the kinematic graph, 6D (acc m/s², gyr rad/s) in, relative orientations out; its shipped parameters are
    loaded by the package itself. ``chains`` picks the graphs (:func:`ring_groups`). World output: the root
    segment's RING inclination with heading 0, the other segments chained from the relative orientations,
    so world QAD carries an arbitrary heading; judge RING on the joint-angle section. Causal: RING's
    zero-phase output low-pass is switched off. ``jit`` compiles the whole forward pass with JAX."""

    def __init__(self, chains: str = "pairs", jit: bool = True) -> None:
        self.chains = chains
        self.jit = jit
        if chains not in ("pairs", "tree"):
            raise ValueError(f"chains must be 'pairs' or 'tree', got {chains!r}")

    @staticmethod
    def _module() -> Any:
        try:
            ring = importlib.import_module("ring")
        except ImportError as exc:
            raise ImportError(RING_MISSING) from exc
        if not callable(getattr(ring, "RING", None)):
            raise ImportError(f"the importable 'ring' module is not imt-ring's; {RING_MISSING}")
        return ring

    def reset(self, spec: TrialSpec) -> None:
        """One RING for the segment set's graphs at ``Ts = 1/spec.fs``; fresh hidden states."""
        from imubench.data.segments import find_segment_set

        super().reset(spec)
        if not spec.fs > 0:
            raise ValueError(f"RING needs a positive sampling rate, got spec.fs={spec.fs!r}")
        found = find_segment_set(spec.segments)
        parents = found.parents if found is not None else tuple([-1] * len(spec.segments))
        if found is None and len(spec.segments) > 1:
            raise ValueError(f"RING needs a kinematic tree; no known segment set matches {spec.segments!r}")
        self._parents = tuple(int(p) for p in parents)
        self._lam, self._idx = ring_groups(self._parents, self.chains)
        # RING picks its 100 Hz parameters at Ts == 0.01 and its 40-200 Hz ones (Ts as a feature) otherwise.
        key = (self._lam, float(spec.fs), self.jit)
        if getattr(self, "_key", None) != key:  # a new trial of the same set reuses the compiled network
            net = self._module().RING(list(self._lam), 1.0 / float(spec.fs), use_lpf=False, jit=bool(self.jit))
            self._net, self._key = net, key
            self._apply: Any = lambda x, state: net.apply(x, state=state)
            if self.jit:
                # RING's own flag compiles only the inner network; compiling its wrappers too makes a
                # streaming step about 6x faster (one compile per input length).
                import jax

                self._apply = jax.jit(self._apply)
                # RING starts from a zero hidden state; passing it explicitly keeps one compiled signature.
                _, probe = net.apply(np.zeros((*self._idx.shape[:1], 1, self._idx.shape[1], 9), np.float32))
                self._init_state = jax.tree_util.tree_map(lambda a: np.zeros(np.shape(a), np.float32), probe)
            else:
                self._init_state = None
        self._state: Any = self._init_state
        self._where = self._sources()

    def _sources(self) -> list[tuple[int, int]]:
        """For each segment, the ``(b, n)`` of the graph node whose output it takes: its relative orientation
        to its parent, or for a root, its own (inverted) orientation."""
        where: dict[int, tuple[int, int]] = {}
        for b, row in enumerate(self._idx):
            for n, seg in enumerate(row):
                lp = self._lam[n]
                if lp >= 0 and int(row[lp]) != self._parents[seg]:
                    raise AssertionError("graph edge is not a tree edge")  # pragma: no cover - by construction
                is_root = self._parents[seg] < 0
                if (lp < 0) == is_root and int(seg) not in where:
                    where[int(seg)] = (b, n)
        return [where[s] for s in range(len(self._parents))]

    def _inputs(self, acc: Any, gyr: Any) -> np.ndarray:
        """(T,S,3) g and rad/s -> RING's (B,T,N,9) acc m/s², gyr rad/s, joint axes 0 (unknown)."""
        acc = np.asarray(acc, dtype=np.float64) * G0
        gyr = np.asarray(gyr, dtype=np.float64)
        x = np.concatenate([acc, gyr, np.zeros_like(acc)], axis=-1)  # (T, S, 9)
        return np.ascontiguousarray(np.moveaxis(x[:, self._idx], 1, 0), dtype=np.float32)

    def _world(self, yhat: Any) -> np.ndarray:
        """RING's (B,T,N,4) outputs -> (T,S,4) segment -> world (w, x, y, z)."""
        y = rot.normalize(np.asarray(yhat, dtype=np.float64))
        out = np.empty((y.shape[1], len(self._parents), 4))
        for s, p in enumerate(self._parents):  # parents come first
            q = y[self._where[s][0], :, self._where[s][1]]
            # RING's root output maps earth to body; its child outputs map body to parent (checked on rest poses).
            out[:, s] = _without_heading(rot.conjugate(q)) if p < 0 else rot.multiply(out[:, p], q)
        return rot.normalize(out)

    def _run(self, acc: Any, gyr: Any) -> np.ndarray:
        if not hasattr(self, "_net"):
            raise RuntimeError("call reset(spec) before step() or estimate()")
        yhat, self._state = self._apply(self._inputs(acc, gyr), self._state)
        return self._world(yhat)

    def step(self, acc: Any, gyr: Any, mag: Any, dt: float) -> np.ndarray:
        """``acc`` (S,3) g, ``gyr`` (S,3) rad/s -> (S,4) segment -> world (z up, heading of the root 0)."""
        return self._run(np.asarray(acc)[None], np.asarray(gyr)[None])[0]

    def estimate(self, acc: Any, gyr: Any, mag: Any, dt: Any) -> np.ndarray:
        """Whole trial, sample by sample through the same compiled step (one pass over the sequence differs
        from stepping by ~1e-5 in float32, over the harness's 1e-6): (T,S,3) arrays -> (T,S,4)."""
        acc, gyr = np.asarray(acc), np.asarray(gyr)
        if not len(acc):
            return np.empty((0, len(getattr(self, "_parents", ())), 4))
        return np.stack([self._run(acc[k : k + 1], gyr[k : k + 1])[0] for k in range(len(acc))])


if HAVE_RING:
    # Not a default baseline: an optional extra with JAX pins, and far slower than the filters on CPU.
    register_estimator(
        "ring",
        RINGPeer,
        version="1.7",
        family="peer",
        baseline=False,
        reference="Bachhuber et al., RING (PyPI imt-ring), recurrent graph network; 6D, root heading 0",
    )
