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


#: Steps run before timing starts (numba/torch first calls, caches, branch predictors), at least this many and
#: for at least :data:`LATENCY_WARMUP_S` seconds.
LATENCY_WARMUP = 50
LATENCY_WARMUP_S = 0.01

#: Timed steps: at most this many ...
LATENCY_STEPS = 500
#: ... and at least this many; timing stops after :data:`LATENCY_BUDGET_S` seconds once the minimum is reached,
#: so a slow (e.g. learned) estimator costs about max(LATENCY_MIN_STEPS steps, LATENCY_BUDGET_S) per probe.
LATENCY_MIN_STEPS = 200
LATENCY_BUDGET_S = 0.1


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
                    warmup: int = LATENCY_WARMUP, min_steps: int = LATENCY_MIN_STEPS,
                    budget_s: float = LATENCY_BUDGET_S,
                    warmup_s: float = LATENCY_WARMUP_S) -> dict[str, Any]:  # fmt: skip
    """Per-sample full-body ``step`` latency in ms: median and interquartile range (25th, 75th percentile), which a
    few slow steps (a context switch, a page fault) do not move, beside the std and p95 kept for old readers.

    At least ``warmup`` steps and ``warmup_s`` seconds run untimed first; then up to ``n_steps`` steps are timed
    one by one, stopping once ``min_steps`` are timed and ``budget_s`` seconds have passed (the probe's cost stays
    bounded for slow estimators; the count is recorded as ``latency_n_steps``). The steps are the samples of
    ``trial`` in order; at its end the estimator is ``reset`` (outside the timing) and starts again, so it never
    steps past the end of a trial. Garbage collection is paused while timing.
    """
    if not 1 <= min_steps <= n_steps:
        raise ValueError(f"need 1 <= min_steps <= n_steps, got {min_steps} and {n_steps}")
    est = spec.build()
    ts = trial_spec(dataset, trial)
    est.reset(ts)
    acc, gyr, mag, dt = trial_inputs(trial)
    t = trial.n_samples
    times = np.empty(n_steps)
    clock = time.perf_counter_ns
    i = n_warm = n = 0
    warm = False
    was_enabled = gc.isenabled()
    gc.disable()  # as timeit does: a collector pause is not the estimator's latency
    try:
        start = clock()
        while n < n_steps:
            k = i % t
            if k == 0 and i:
                est.reset(ts)
            a, g, m, d = acc[k], gyr[k], mag[k], float(dt[k])
            t0 = clock()
            est.step(a, g, m, d)
            t1 = clock()
            i += 1
            if not warm:
                n_warm += 1
                if n_warm >= warmup and t1 - start >= warmup_s * 1e9:
                    warm, start = True, t1  # the timed phase's budget starts now
                continue
            times[n] = (t1 - t0) / 1e6
            n += 1
            if n >= min_steps and t1 - start >= budget_s * 1e9:
                break
    finally:
        if was_enabled:
            gc.enable()
    times = times[:n]
    q25, median, q75, p95 = np.percentile(times, [25, 50, 75, 95])
    return {"latency_ms_median": float(median), "latency_ms_q25": float(q25), "latency_ms_q75": float(q75),
            "latency_ms_std": float(np.std(times)), "latency_ms_p95": float(p95), "latency_n_steps": n,
            "latency_warmup_steps": n_warm, "latency_trial": trial.id}  # fmt: skip


def probe(spec: EstimatorSpec, dataset: Any, split: str, *, stream_check: bool, cache: bool) -> dict[str, Any]:
    """Stream check + latency on the first trial of the split; cached with the jobs when ``cache``."""
    first = dataset.split(split)[0]
    path = job_cache_path(spec, dataset, first).with_name(f"_probe__{safe_name(split)}.json")
    if cache and path.exists():
        try:
            stored = json.loads(path.read_text())
            lat, stream = stored["latency"], stored["stream"]
            # a probe cached before the interquartile range was measured is measured again
            ok = isinstance(lat.get("latency_ms_median"), float) and isinstance(lat.get("latency_ms_q25"), float)
            ok = ok and isinstance(stream.get("checked"), bool)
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
