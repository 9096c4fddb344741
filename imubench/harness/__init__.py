"""Run estimators over dataset splits and write result and predictions files.

Modules: :mod:`~imubench.harness.backends` (where calls run: :func:`run_calls`), :mod:`~imubench.harness.jobs`
(one (estimator, trial) job, the job cache), :mod:`~imubench.harness.probe` (stream check, latency),
:mod:`~imubench.harness.evaluation` (:func:`run_pairs`, :func:`evaluate`). Every public name is importable from
here, as it was when the harness was one module.

The unit of work is one (estimator, trial) job: it builds the estimator in the worker, runs the whole
trial (the ``estimate`` fast path when it exists) and returns ``(T, S, 4)`` float32 quaternions
(w, x, y, z, segment -> NWU world). Jobs run in-process (``jobs=1``), in local processes through joblib
(``jobs=N``), or on an existing Dask cluster (``backend="dask", scheduler=ADDRESS``). Workers receive the
Dataset (it pickles as its path) and the estimator's factory and parameters, never open files.

Before the jobs, the main process checks on a prefix of the first trial that ``estimate`` equals stepping
(refusing to report otherwise) and measures the per-sample full-body streaming latency. With ``cache=True``
(the default of :func:`imubench.studies.suite.run_baselines`) each finished job is stored under
``cache_dir()/jobs`` keyed by
dataset SHA-256, estimator name/version/parameters and trial id, so an interrupted run resumes without
recomputing; stored jobs are reused only for an identical key.
"""

from __future__ import annotations

from imubench.estimators.recipe import EstimatorSpec, resolve_estimator
from imubench.harness.backends import (
    WORKER_GROWTH_BYTES,
    RunOptions,
    allow_worker_caches,
    default_jobs,
    exit_with_parent,
    resolve_jobs,
    run_calls,
)
from imubench.harness.evaluation import (
    evaluate,
    output_stem,
    run_pairs,
)
from imubench.harness.jobs import (
    EvaluationError,
    JobFailure,
    JobOutput,
    JobStats,
    job_cache_path,
    run_job,
    run_jobs,
    trial_inputs,
    trial_spec,
)
from imubench.harness.probe import (
    LATENCY_BUDGET_S,
    LATENCY_MIN_STEPS,
    LATENCY_STEPS,
    LATENCY_WARMUP,
    STREAM_CHECK_ATOL,
    STREAM_CHECK_SAMPLES,
    StreamMismatchError,
    check_stream,
    measure_latency,
    probe,
    probe_or_failure,
)

__all__ = [
    "EstimatorSpec",
    "EvaluationError",
    "JobFailure",
    "JobOutput",
    "JobStats",
    "LATENCY_BUDGET_S",
    "LATENCY_MIN_STEPS",
    "LATENCY_STEPS",
    "LATENCY_WARMUP",
    "RunOptions",
    "STREAM_CHECK_ATOL",
    "STREAM_CHECK_SAMPLES",
    "StreamMismatchError",
    "WORKER_GROWTH_BYTES",
    "allow_worker_caches",
    "check_stream",
    "default_jobs",
    "evaluate",
    "exit_with_parent",
    "job_cache_path",
    "measure_latency",
    "output_stem",
    "probe",
    "probe_or_failure",
    "resolve_estimator",
    "resolve_jobs",
    "run_calls",
    "run_job",
    "run_jobs",
    "run_pairs",
    "trial_inputs",
    "trial_spec",
]
