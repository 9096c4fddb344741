"""Speed of the learned baselines: one full-body streaming step (``step``), median ± std in ms.

The paper's inference time is "the time to load and process the inputs and perform a forward pass for a
single sample" on an i9-10940X; the comparable figure here is one call of ``step`` for all segments of a
dataset, with the shipped weights, timed one call at a time after a warm-up (so it includes the estimator's
own input handling, as a streaming application would see it).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd

from imubench.paper import BENCH_LEARNED, DATASET_FOR, PAPER_NN


def _step_times(est: Any, sig: dict[str, np.ndarray], dt: float, warmup: int) -> np.ndarray:
    times = np.empty(sig["acc"].shape[0] - warmup)
    for k in range(sig["acc"].shape[0]):
        t0 = time.perf_counter()
        est.step(sig["acc"][k], sig["gyr"][k], sig["mag"][k], dt)
        if k >= warmup:
            times[k - warmup] = time.perf_counter() - t0
    return times


def learned_step_latency(names: Sequence[str] = BENCH_LEARNED, steps: int = 600, warmup: int = 50,
                         fs: float = 60.0) -> pd.DataFrame:  # fmt: skip
    """Per (estimator, dataset): median and std of one streaming step (ms) with its shipped weights.

    Estimators that are not registered or have no weights for a dataset are listed with ``status``.
    """
    from imubench.bench.classical import bench_signal
    from imubench.data.segments import SEGMENT_SETS
    from imubench.errors import ImubenchError
    from imubench.estimators import TrialSpec, estimator_info, make_estimator

    rows = []
    for family, dataset in DATASET_FOR.items():
        segments = SEGMENT_SETS[family].segments
        sig = bench_signal(steps + warmup, len(segments), fs)
        for name in names:
            paper = PAPER_NN[family].get(name)
            row: dict[str, Any] = {"estimator": name, "dataset": dataset, "segments": len(segments),
                                   "median_ms": None, "std_ms": None,
                                   "paper_ms": None if paper is None else paper.time_ms, "status": ""}  # fmt: skip
            try:
                estimator_info(name)
                est = make_estimator(name)
                est.reset(TrialSpec(segments, fs, dataset))
            except (KeyError, ImubenchError) as err:
                row["status"] = "not registered" if isinstance(err, KeyError) else str(err).splitlines()[0]
                rows.append(row)
                continue
            t = _step_times(est, sig, 1.0 / fs, warmup) * 1e3
            row.update(median_ms=float(np.median(t)), std_ms=float(np.std(t)))
            rows.append(row)
    return pd.DataFrame(rows)


def format_learned(df: pd.DataFrame) -> str:
    """Markdown table of :func:`learned_step_latency` beside the paper's times."""
    lines = ["### Learned baselines: one full-body streaming step (ms, median ± std)", "",
             "| estimator | dataset | segments | ours | paper (i9-10940X) |", "|---|---|---|---|---|"]  # fmt: skip
    for _, r in df.iterrows():
        ours = r["status"] or f"{r['median_ms']:.3f} ± {r['std_ms']:.3f}"
        paper = "—" if r["paper_ms"] is None or pd.isna(r["paper_ms"]) else f"{r['paper_ms']:.2f}"
        lines.append(f"| {r['estimator']} | {r['dataset']} | {r['segments']} | {ours} | {paper} |")
    return "\n".join(lines)
