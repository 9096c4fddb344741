"""The main process's checks before the jobs: ``estimate`` equals stepping on the first trial of the split
(:func:`check_stream`) and the per-sample streaming latency (:func:`measure_latency`); :func:`probe` caches
both with the jobs.
"""

from __future__ import annotations

import gc
import json
import time
import traceback
from typing import Any

import numpy as np

from imubench.errors import ImubenchError
from imubench.estimators import run_trial
from imubench.estimators.recipe import EstimatorSpec
from imubench.harness.backends import allow_worker_caches
from imubench.harness.jobs import EvaluationError, JobFailure, job_cache_path, trial_inputs, trial_spec
from imubench.io import atomic_write_json
from imubench.paths import safe_name
from imubench.rotations import difference_up_to_sign

#: Samples of the probe trial stepped and compared with ``estimate`` (None: the whole trial).
STREAM_CHECK_SAMPLES: int | None = None


STREAM_CHECK_ATOL = 1e-6


LATENCY_WARMUP = 20


LATENCY_STEPS = 200


class StreamMismatchError(ImubenchError, RuntimeError):
    """An estimator's ``estimate`` fast path differs from stepping it sample by sample."""


def check_stream(spec: EstimatorSpec, dataset: Any, trial: Any, n: int | None = STREAM_CHECK_SAMPLES,
                 atol: float = STREAM_CHECK_ATOL) -> dict[str, Any]:  # fmt: skip
    """Compare ``estimate`` with stepping on the first ``n`` samples (None: the whole trial); raise
    :class:`StreamMismatchError` if off. (Look-ahead anywhere in every trial is the jobs' prefix check.)

    Quaternions are compared up to sign (q and -q are the same rotation), max abs component difference.
    """
    est = spec.build()
    if not callable(getattr(est, "estimate", None)):
        return {"checked": False, "reason": "no estimate() fast path; stepping is the only path"}
    k = trial.n_samples if n is None else min(n, trial.n_samples)
    acc, gyr, mag, dt = (x[:k] for x in trial_inputs(trial))
    ts = trial_spec(dataset, trial)
    # Each run gets its own copy: an estimate() that scribbles on its inputs must not change what stepping sees.
    fast = run_trial(est, acc.copy(), gyr.copy(), mag.copy(), np.array(dt, copy=True), ts, stream=False)
    slow = run_trial(spec.build(), acc.copy(), gyr.copy(), mag.copy(), np.array(dt, copy=True), ts, stream=True)
    diff = float(np.max(difference_up_to_sign(fast, slow)))
    if not diff <= atol:
        raise StreamMismatchError(
            f"estimator {spec.name!r}: estimate() differs from stepping by {diff:.3g} (> {atol:g}) on the first "
            f"{k} samples of trial {trial.id!r}; the harness refuses to report a fast path that streaming "
            "would not reproduce. Fix estimate() or remove it."
        )
    return {"checked": True, "n_samples": k, "trial": trial.id, "max_abs_diff": diff, "atol": atol}


def measure_latency(spec: EstimatorSpec, dataset: Any, trial: Any, n_steps: int = LATENCY_STEPS,
                    warmup: int = LATENCY_WARMUP) -> dict[str, Any]:  # fmt: skip
    """Per-sample full-body ``step`` latency in ms (median, std, p95) over ``n_steps`` steps after ``warmup``.

    The steps are the first samples of ``trial``; a shorter trial starts again with a fresh ``reset`` (outside
    the timing), so the estimator never steps past the end of a trial. Garbage collection is paused while timing.
    """
    est = spec.build()
    est.reset(trial_spec(dataset, trial))
    acc, gyr, mag, dt = trial_inputs(trial)
    t = trial.n_samples
    times = np.empty(n_steps)
    was_enabled = gc.isenabled()
    gc.disable()  # as timeit does: a collector pause is not the estimator's latency
    try:
        for i in range(warmup + n_steps):
            k = i % t
            if k == 0 and i:
                est.reset(trial_spec(dataset, trial))
            a, g, m, d = acc[k], gyr[k], mag[k], float(dt[k])
            t0 = time.perf_counter_ns()
            est.step(a, g, m, d)
            if i >= warmup:
                times[i - warmup] = (time.perf_counter_ns() - t0) / 1e6
    finally:
        if was_enabled:
            gc.enable()
    return {"latency_ms_median": float(np.median(times)), "latency_ms_std": float(np.std(times)),
            "latency_ms_p95": float(np.percentile(times, 95)), "latency_n_steps": n_steps,
            "latency_warmup_steps": warmup, "latency_trial": trial.id}  # fmt: skip


def probe(spec: EstimatorSpec, dataset: Any, split: str, *, stream_check: bool, cache: bool) -> dict[str, Any]:
    """Stream check + latency on the first trial of the split; cached with the jobs when ``cache``."""
    first = dataset.split(split)[0]
    path = job_cache_path(spec, dataset, first).with_name(f"_probe__{safe_name(split)}.json")
    if cache and path.exists():
        try:
            stored = json.loads(path.read_text())
            lat, stream = stored["latency"], stored["stream"]
            ok = isinstance(lat.get("latency_ms_median"), float) and isinstance(stream.get("checked"), bool)
            if ok and (stream["checked"] or not stream_check):
                return stored
        except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError, AttributeError):
            pass  # damaged: measured again below
    trial = dataset.trial(first)
    stream = check_stream(spec, dataset, trial) if stream_check else {"checked": False, "reason": "disabled"}
    measured = {"stream": stream, "latency": measure_latency(spec, dataset, trial)}
    if cache:
        atomic_write_json(path, measured)
    return measured


def probe_or_failure(spec: EstimatorSpec, dataset: Any, split: str, stream_check: bool, cache: bool,
                      strict: bool = False) -> dict[str, Any] | JobFailure:  # fmt: skip
    """:func:`probe`, with an estimator's error returned as a :class:`JobFailure` (raised when ``strict``)."""
    allow_worker_caches()
    try:
        return probe(spec, dataset, split, stream_check=stream_check, cache=cache)
    except Exception as err:  # noqa: BLE001 - the estimator's own error is a job failure, not a crash
        failure = JobFailure(spec.name, dataset.name, "(stream check / latency)", f"{type(err).__name__}: {err}",
                             traceback.format_exc())  # fmt: skip
        if strict and isinstance(err, ImubenchError):
            raise
        if strict:
            raise EvaluationError([failure]) from err
        return failure
