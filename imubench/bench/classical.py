"""Speed benchmark: the classical baselines against ahrs and VQF, same data, same machine, one run.

Every row is one filter, one implementation and one mode:
- ``stream``: one ``step`` call per sample for all segments (the env's loop), µs per sample per segment;
  for the full-body segment counts (9 and 17) also ms per sample, the paper's inference-time figure;
- ``batch``: one whole-trial call (``estimate``; VQF ``updateBatch`` per segment);
- ahrs filters are pure Python and slow, so they are timed on a short signal of one sensor (their cost per
  sample and sensor does not depend on the count, since they do not batch).
Times are the best of ``repeats`` runs after a warm-up (numba compilation excluded).
The signal: random smooth body rates (seeded), gravity and a dipping field rotated into the sensor frame.
"""

from __future__ import annotations

import importlib.util
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pandas as pd

from imubench import rotations as rot
from imubench.errors import InputError
from imubench.paper import AHRS_PEERS, BENCH_FILTERS, BENCH_REGISTERED_PEERS, VQF_PAIRS

#: The baselines timed, and the ahrs / VQF peer each one is compared with (declared in imubench.paper).
BASELINES = BENCH_FILTERS
COLUMNS = ["filter", "impl", "mode", "segments", "samples", "us_per_sample_segment", "ms_per_sample"]


def bench_signal(n: int, segments: int, fs: float, seed: int = 0) -> dict[str, np.ndarray]:
    """Synthetic MARG data ``(n, segments, 3)``: acc g, gyr rad/s, mag normalised; truth quaternions (NWU)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / fs
    freq = rng.uniform(0.05, 0.8, size=(4, segments, 3))
    phase = rng.uniform(0, 2 * np.pi, size=(4, segments, 3))
    gyr = np.sin(2 * np.pi * freq[None] * t[:, None, None, None] + phase[None]).sum(axis=1) * 0.7
    q = np.empty((n, segments, 4))
    q[0] = rot.normalize(rng.normal(size=(segments, 4)))
    step = rot.from_rotvec(gyr / fs)
    for k in range(1, n):
        q[k] = rot.multiply(q[k - 1], step[k])
    field = np.array([np.cos(np.radians(60)), 0.0, -np.sin(np.radians(60))])
    acc = rot.rotate_inverse(q, np.array([0.0, 0.0, 1.0])) + rng.normal(0, 0.005, (n, segments, 3))
    mag = rot.rotate_inverse(q, field) + rng.normal(0, 0.01, (n, segments, 3))
    return {"acc": acc, "gyr": gyr, "mag": mag, "quat": q}


def _best(fn: Callable[[], Any], repeats: int) -> float:
    best = np.inf
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return float(best)


def _names(s: int, names: tuple[str, ...] | None) -> tuple[str, ...]:
    return names if names is not None and len(names) == s else tuple(f"s{i}" for i in range(s))


def _time_stream(
    est: Any, sig: dict[str, np.ndarray], fs: float, repeats: int, names: tuple[str, ...] | None = None
) -> float:
    from imubench.estimators import TrialSpec

    s = sig["acc"].shape[1]
    spec = TrialSpec(_names(s, names), fs, "bench")
    acc, gyr, mag = sig["acc"], sig["gyr"], sig["mag"]
    dt = 1.0 / fs

    def run() -> None:
        est.reset(spec)
        step = est.step
        for k in range(acc.shape[0]):
            step(acc[k], gyr[k], mag[k], dt)

    est.reset(spec)
    est.step(acc[0], gyr[0], mag[0], dt)  # warm-up (compilation)
    return _best(run, repeats)


def _time_batch(
    est: Any, sig: dict[str, np.ndarray], fs: float, repeats: int, names: tuple[str, ...] | None = None
) -> float:
    from imubench.estimators import TrialSpec

    s = sig["acc"].shape[1]
    spec = TrialSpec(_names(s, names), fs, "bench")

    def run() -> None:
        est.reset(spec)
        est.estimate(sig["acc"], sig["gyr"], sig["mag"], 1.0 / fs)

    est.reset(spec)
    est.estimate(sig["acc"][:2], sig["gyr"][:2], sig["mag"][:2], 1.0 / fs)  # warm-up
    return _best(run, repeats)


def _row(name: str, impl: str, mode: str, segments: int, samples: int, seconds: float) -> dict[str, Any]:
    return {
        "filter": name, "impl": impl, "mode": mode, "segments": segments, "samples": samples,
        "us_per_sample_segment": seconds / (samples * segments) * 1e6, "ms_per_sample": seconds / samples * 1e3,
    }  # fmt: skip


def _ahrs_rows(sig: dict[str, np.ndarray], fs: float, repeats: int) -> list[dict[str, Any]]:
    import ahrs.filters as af

    acc = sig["acc"][:, 0] * 9.80665
    gyr = np.ascontiguousarray(sig["gyr"][:, 0])
    mag = sig["mag"][:, 0] * 50.0
    n = acc.shape[0]
    runs = {
        "madgwick-marg": lambda: af.Madgwick(gyr=gyr, acc=acc, mag=mag, frequency=fs),
        "mahony-marg": lambda: af.Mahony(gyr=gyr, acc=acc, mag=mag, frequency=fs),
        # ahrs's EKF expects the gravity vector, hence -acc (see reference/peer-speed.md).
        "ekf-marg": lambda: af.EKF(gyr=gyr, acc=-acc, mag=mag, frequency=fs, magnetic_ref=60.0),
    }
    return [_row(name, "ahrs", "batch", 1, n, _best(fn, repeats)) for name, fn in runs.items()]


def _vqf_rows(sig: dict[str, np.ndarray], fs: float, repeats: int, stream_samples: int) -> list[dict[str, Any]]:
    from vqf import VQF

    n, s = sig["acc"].shape[:2]
    acc = np.ascontiguousarray(sig["acc"].transpose(1, 0, 2) * 9.80665)
    gyr = np.ascontiguousarray(sig["gyr"].transpose(1, 0, 2))
    mag = np.ascontiguousarray(sig["mag"].transpose(1, 0, 2))
    rows = []
    for label, use_mag in (("vqf-9d", True), ("vqf-6d", False)):

        def batch(use_mag: bool = use_mag) -> None:
            for i in range(s):
                f = VQF(1.0 / fs)
                f.updateBatch(gyr[i], acc[i], mag[i]) if use_mag else f.updateBatch(gyr[i], acc[i])

        rows.append(_row(label, "vqf", "batch", s, n, _best(batch, repeats)))
    m = min(stream_samples, n)

    def stream() -> None:
        filters = [VQF(1.0 / fs) for _ in range(s)]
        for k in range(m):
            for i, f in enumerate(filters):
                f.update(gyr[i, k], acc[i, k], mag[i, k])
                f.getQuat9D()

    rows.append(_row("vqf-9d", "vqf", "stream", s, m, _best(stream, repeats)))
    return rows


def run_bench(
    segments: int = 17, seconds: float = 60.0, fs: float = 100.0, repeats: int = 3,
    full_body: Sequence[int] = (9, 17), ahrs_samples: int = 500, peers: bool = True,
    filters: Sequence[str] = BASELINES, seed: int = 0, peer_samples: int = 2000,
) -> pd.DataFrame:  # fmt: skip
    """Time every baseline (stream and batch) and the installed peers on one synthetic signal.

    ``segments`` for the per-segment figures, ``seconds`` × ``fs`` samples, ``full_body`` segment counts
    for the ms-per-sample streaming figure, ``ahrs_samples`` for the slow pure-Python ahrs filters,
    ``peer_samples`` for registered peers such as RIANN (:data:`imubench.paper.BENCH_REGISTERED_PEERS`).
    Returns one row per (filter, impl, mode, segments) with ``COLUMNS``.
    """
    from imubench.estimators import load_plugins, make_estimator

    load_plugins()  # the baselines register through the imubench.estimators entry point

    if segments < 1 or seconds <= 0 or fs <= 0 or repeats < 1:
        raise InputError("segments, seconds, fs and repeats must be positive")
    n = max(2, int(round(seconds * fs)))
    counts = sorted({segments, *full_body})
    sig_all = bench_signal(n, max(counts), fs, seed)
    rows: list[dict[str, Any]] = []
    for name in filters:
        for s in counts:
            sig = {k: np.ascontiguousarray(v[:, :s]) for k, v in sig_all.items()}
            rows.append(_row(name, "imubench", "stream", s, n, _time_stream(make_estimator(name), sig, fs, repeats)))
            if s == segments:
                rows.append(_row(name, "imubench", "batch", s, n, _time_batch(make_estimator(name), sig, fs, repeats)))
    sig_s = {k: np.ascontiguousarray(v[:, :segments]) for k, v in sig_all.items()}
    if peers and importlib.util.find_spec("ahrs") is not None:
        short = {k: v[: max(2, min(ahrs_samples, n)), :1] for k, v in sig_all.items()}
        rows.extend(_ahrs_rows(short, fs, repeats))
    if peers and importlib.util.find_spec("vqf") is not None:
        rows.extend(_vqf_rows(sig_s, fs, repeats, stream_samples=n))
    if peers:
        rows.extend(_registered_peer_rows(sig_s, fs, repeats, peer_samples))
    return pd.DataFrame(rows, columns=COLUMNS)


def _registered_peer_rows(sig: dict[str, np.ndarray], fs: float, repeats: int, samples: int) -> list[dict[str, Any]]:
    """Registered peers (e.g. RIANN's ONNX GRU): batch ``estimate`` on ``samples`` samples, streaming ``step``
    on a tenth of them (they are far slower than the numba filters, so the signal is short). The segments
    carry the names of the known segment set of that size, if any (RING needs a kinematic tree)."""
    from imubench.data import segments as segsets
    from imubench.estimators import list_estimators, make_estimator

    known = {i.name for i in list_estimators()}
    rows = []
    s = sig["acc"].shape[1]
    sets = [v for v in vars(segsets).values() if isinstance(v, segsets.SegmentSet) and v.n == s]
    names = sets[0].segments if sets else None
    for name in BENCH_REGISTERED_PEERS:
        if name not in known:
            continue
        m = max(2, min(samples, sig["acc"].shape[0]))
        short = {k: np.ascontiguousarray(v[:m]) for k, v in sig.items()}
        rows.append(_row(name, "peer", "batch", s, m, _time_batch(make_estimator(name), short, fs, repeats, names)))
        k = max(2, m // 10)
        tiny = {key: np.ascontiguousarray(v[:k]) for key, v in sig.items()}
        rows.append(_row(name, "peer", "stream", s, k, _time_stream(make_estimator(name), tiny, fs, 1, names)))
    return rows


def _us(df: pd.DataFrame, name: str, impl: str, mode: str, segments: int | None = None) -> float:
    sel = (df["filter"] == name) & (df["impl"] == impl) & (df["mode"] == mode)
    if segments is not None:
        sel &= df["segments"] == segments
    if not sel.any():
        return float("nan")
    return float(df.loc[sel, "us_per_sample_segment"].iloc[0])


def ratios(df: pd.DataFrame, segments: int = 17) -> pd.DataFrame:
    """Speed-ups (peer time / ours, per sample·segment; > 1 means ours is faster) of the named pairs."""
    rows = []

    def add(ours: str, mode: str, peer: str, peer_impl: str, peer_mode: str, label: str) -> None:
        mine = _us(df, ours, "imubench", mode, segments)
        rows.append({"ours": f"{ours} ({mode})", "peer": label, "speedup": _us(df, peer, peer_impl, peer_mode) / mine})

    for ours, peer in AHRS_PEERS.items():
        for mode in ("batch", "stream"):
            add(ours, mode, ours, "ahrs", "batch", f"ahrs {peer}")
    for pair in VQF_PAIRS:
        add(*pair)
    out = pd.DataFrame(rows, columns=["ours", "peer", "speedup"])
    return out[np.isfinite(out["speedup"])].reset_index(drop=True)


def format_bench(df: pd.DataFrame, segments: int = 17) -> str:
    """The timing table, the speed-up ratios and the full-body streaming ms per sample, as markdown."""
    full = df[(df["impl"] == "imubench") & (df["mode"] == "stream")].pivot_table(
        index="filter", columns="segments", values="ms_per_sample"
    )
    full.columns = [f"stream ms/sample, {c} seg" for c in full.columns]
    parts = [
        "timings (us per sample per segment; best of repeats)",
        df.to_markdown(index=False, floatfmt=".4g"),
        "",
        "speed-ups (peer time / imubench time, per sample and segment)",
        ratios(df, segments).to_markdown(index=False, floatfmt=".1f"),
        "",
        "full-body streaming time per sample (one step for all segments)",
        full.to_markdown(floatfmt=".4f"),
    ]
    return "\n".join(parts)
