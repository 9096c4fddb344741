"""The unit of work: one (estimator, trial) job (:func:`run_job`, in whatever process), the job cache under
``cache_dir()/jobs``, and :func:`run_jobs`, which runs many through :func:`~imubench.harness.backends.run_calls`,
reusing and filling that cache.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import signal
import sys
import threading
import time
import traceback
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from imubench._version import __version__
from imubench.errors import ImubenchError, InputError
from imubench.estimators import TrialSpec, run_trial
from imubench.estimators import causality as causality_mod
from imubench.estimators.recipe import EstimatorSpec
from imubench.harness.backends import RunOptions, allow_worker_caches, exit_with_parent, run_calls
from imubench.io import atomic_path
from imubench.paths import cache_dir, safe_name
from imubench.scoring import PREDICTIONS_DTYPE, quaternion_problems


@dataclass
class JobFailure:
    """One (estimator, dataset, trial) job that failed, with the error text."""

    estimator: str
    dataset: str
    trial: str
    error: str
    traceback: str = ""

    def describe(self) -> str:
        return f"{self.estimator} on {self.dataset} trial {self.trial}: {self.error}"


#: Exceptions (by class name: joblib's loky backend) that mean a worker process died and took the pool with it.
WORKER_DEATHS = ("TerminatedWorkerError", "BrokenProcessPool")


class EvaluationError(ImubenchError, RuntimeError):
    """One or more jobs of an evaluation failed; ``failures`` lists them."""

    def __init__(self, failures: list[JobFailure]):
        self.failures = failures
        lines = "\n".join(f"  - {f.describe()}" for f in failures[:20])
        more = f"\n  ... and {len(failures) - 20} more" if len(failures) > 20 else ""
        super().__init__(f"{len(failures)} job(s) failed:\n{lines}{more}")


@dataclass
class JobOutput:
    """What a job returns: ``q`` (T, S, 4) float32 or an error, and the compute time in seconds."""

    key: str
    dataset_sha256: str
    trial: str
    q: NDArray[np.float32] | None
    compute_s: float
    error: str | None = None
    traceback: str = ""
    cached: bool = False
    prefix: dict[str, Any] = field(default_factory=lambda: {"checked": False})
    #: Read back, checksum verified, from its pair's results predictions file (see ``run_jobs`` ``stores``).
    stored: bool = False


def trial_spec(dataset: Any, trial: Any) -> TrialSpec:
    # A dataset view may withhold the magnetometer (the robustness study's mag-off level): say so to estimators.
    return TrialSpec(
        segments=tuple(dataset.segments),
        fs=float(trial.fs),
        dataset=dataset.name,
        use_magnetometer=bool(getattr(dataset, "use_magnetometer", True)),
    )


def trial_inputs(trial: Any) -> tuple[NDArray[np.float64], ...]:
    # Copies (np.array): the estimator may write into its inputs, the trial may be shared (read-only).
    return (np.array(trial.acc, np.float64), np.array(trial.gyr, np.float64),
            np.array(trial.mag, np.float64), trial.dt())  # fmt: skip


class JobTimeout(Exception):
    """A job ran past its time limit (raised inside the estimator by the alarm, caught as the job's failure)."""


@contextlib.contextmanager
def time_limit(seconds: float | None) -> Iterator[None]:
    """Raise :class:`JobTimeout` in this thread after ``seconds`` (None: no limit). Needs the main thread of its
    process (every local worker and a one-process run); elsewhere (Dask's worker threads) it sets no limit."""
    if seconds is None or threading.current_thread() is not threading.main_thread():
        yield
        return

    def expire(signum: int, frame: Any) -> None:
        raise JobTimeout(f"the job ran past its time limit of {seconds:g} s (job_timeout); the estimator hangs or "
                         "is far slower than expected")  # fmt: skip

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def run_job(spec: EstimatorSpec, dataset: Any, trial_id: str, causality: bool = True,
            timeout: float | None = None, parent_pid: int | None = None) -> JobOutput:  # fmt: skip
    """Run one estimator over one trial (in whatever process this is called); never raises.

    With ``causality`` and an ``estimate`` fast path, the whole-trial prefix check of
    :mod:`imubench.estimators.causality` runs at a seeded cut point of this trial; a look-ahead fails the job.
    ``timeout`` (seconds) bounds the job (:func:`time_limit`). ``parent_pid`` (local worker processes): the
    worker exits when that process dies.
    """
    if parent_pid is not None:
        exit_with_parent(parent_pid)
    allow_worker_caches()
    with time_limit(timeout):
        return _run_job(spec, dataset, trial_id, causality)


def _run_job(spec: EstimatorSpec, dataset: Any, trial_id: str, causality: bool) -> JobOutput:
    try:
        trial = getattr(dataset, "shared_trial", dataset.trial)(trial_id)  # every estimator reads the same trials
        est = spec.build()
        acc, gyr, mag, dt = trial_inputs(trial)
        ts = trial_spec(dataset, trial)
        # The estimator gets its own copies: the trial is shared with every other estimator and with the prefix
        # check, so one that writes into its inputs must not change what the others read.
        own = (acc.copy(), gyr.copy(), mag.copy(), np.array(dt, copy=True))
        t0 = time.perf_counter()
        q = run_trial(est, *own, ts)
        compute = time.perf_counter() - t0
        problems = quaternion_problems(trial_id, q, (trial.n_samples, trial.n_segments, 4))
        if problems:
            raise InputError("estimator returned " + "; ".join(problems))
        prefix: dict[str, Any] = {"checked": False}
        if causality and callable(getattr(est, "estimate", None)):
            t1 = time.perf_counter()
            cuts = causality_mod.cut_points(trial.n_samples, f"{spec.key}:{trial_id}")
            prefix = causality_mod.prefix_check(
                lambda k: run_trial(spec.build(), acc[:k].copy(), gyr[:k].copy(), mag[:k].copy(), dt[:k].copy(), ts),
                q, cuts,
                f"estimator {spec.name!r} on trial {trial_id!r}")  # fmt: skip
            prefix.update(checked=True, extra_s=time.perf_counter() - t1)
        return JobOutput(spec.key, dataset.sha256, trial_id, q.astype(PREDICTIONS_DTYPE), compute, prefix=prefix)
    except Exception as err:  # noqa: BLE001 - a failing job is reported, the others go on
        return JobOutput(
            spec.key, dataset.sha256, trial_id, None, 0.0, f"{type(err).__name__}: {err}", traceback.format_exc()
        )


def job_cache_path(spec: EstimatorSpec, dataset: Any, trial_id: str) -> Path:
    folder = f"{safe_name(spec.name)}__{safe_name(spec.version)}__{spec.job_key[:16]}"
    return cache_dir() / "jobs" / f"v{__version__}" / dataset.sha256[:16] / folder / f"{safe_name(trial_id)}.npz"


def _q_sha256(q: NDArray[Any], compute_s: float) -> str:
    h = hashlib.sha256(f"{q.dtype.str}:{q.shape}:{compute_s!r}".encode())
    h.update(np.ascontiguousarray(q).tobytes())
    return h.hexdigest()


def _load_cached(path: Path, spec: EstimatorSpec, dataset: Any, trial_id: str) -> JobOutput | None:
    """The stored job, or None when it is absent; a damaged entry (truncated, not a zip, altered values: its
    checksum fails) is reported with a warning, removed, and recomputed."""
    if not path.exists():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            q, compute_s, stored = z["q"], float(z["compute_s"]), str(z["sha256"])
            prefix = json.loads(str(z["prefix"]))
        if q.dtype != PREDICTIONS_DTYPE or q.ndim != 3 or q.shape[-1] != 4 or _q_sha256(q, compute_s) != stored:
            raise ValueError("checksum mismatch")
        if not isinstance(prefix, dict):
            raise ValueError("prefix record is not an object")
        return JobOutput(spec.key, dataset.sha256, trial_id, q, compute_s, cached=True, prefix=prefix)
    except Exception as err:  # noqa: BLE001 - any damage (BadZipFile, EOFError, KeyError, ...) means recompute
        warnings.warn(f"imubench: damaged job cache entry {path} ({type(err).__name__}: {err}); recomputing it",
                      stacklevel=2)  # fmt: skip
        with contextlib.suppress(OSError):
            path.unlink()
        return None


def _save_cached(path: Path, out: JobOutput) -> None:
    assert out.q is not None
    with atomic_path(path, suffix=".npz") as tmp, open(tmp, "wb") as fh:
        np.savez(
            fh,
            q=out.q,
            compute_s=np.float64(out.compute_s),
            sha256=np.array(_q_sha256(out.q, out.compute_s)),
            prefix=np.array(json.dumps(out.prefix)),
        )


def job_record(out: JobOutput, code_sha256: str | None) -> dict[str, Any]:
    """What a results predictions file keeps of a job beside its array, so the file can serve it again
    (:func:`run_jobs` ``stores``): compute time, checksum, causality-check record and the hash of the code that
    computed it (``EstimatorSpec.code_sha256``; left out when unknown)."""
    assert out.q is not None
    record = {"compute_s": out.compute_s, "job_sha256": _q_sha256(out.q, out.compute_s), "prefix": out.prefix}
    return {**record, "code_sha256": code_sha256} if code_sha256 else record


#: Where a pair's finished jobs are kept: its results predictions file and the trials' shapes ``(T, S, 4)``.
JobStore = tuple[Path, dict[str, tuple[int, int, int]]]


def _load_stored(store: JobStore, spec: EstimatorSpec, dataset: Any) -> dict[str, JobOutput]:
    """The jobs that the predictions file of ``store`` holds with intact records (arrays of the expected shape),
    computed by the code ``spec`` runs (a record of other code, or of unknown code, is silently not served)."""
    from imubench.results import read_job_records

    path, shapes = store
    try:
        records = read_job_records(path, shapes)
    except OSError as err:
        warnings.warn(f"imubench: damaged predictions file {path} ({err}); recomputing its jobs", stacklevel=2)
        return {}
    found = {}
    for tid, (q, rec) in records.items():
        if rec.get("code_sha256") != spec.code_sha256:
            continue
        if _q_sha256(q, rec["compute_s"]) != rec["job_sha256"] or not isinstance(rec["prefix"], dict):
            warnings.warn(f"imubench: damaged job record of trial {tid} in {path}; recomputing it", stacklevel=2)
            continue
        found[tid] = JobOutput(spec.key, dataset.sha256, tid, q, rec["compute_s"], cached=True, prefix=rec["prefix"],
                               stored=True)  # fmt: skip
    return found


def drop_cached(spec: EstimatorSpec, dataset: Any, trial_ids: list[str]) -> None:
    """Remove the job-cache entries of ``trial_ids`` once a results predictions file keeps them (one copy)."""
    for tid in trial_ids:
        job_cache_path(spec, dataset, tid).unlink(missing_ok=True)


def _has_estimate(spec: EstimatorSpec) -> bool:
    est = spec.instance if spec.instance is not None else spec.factory
    return callable(getattr(est, "estimate", None))


@dataclass
class JobStats:
    """How many jobs a run asked for, found in the job cache and computed."""

    n_jobs: int = 0
    n_cached: int = 0
    n_computed: int = 0


def run_jobs(
    calls: list[tuple[EstimatorSpec, Any, str]],
    *,
    options: RunOptions,
    progress: bool,
    cache: bool,
    stats: JobStats,
    causality: bool = True,
    stores: dict[tuple[str, str], JobStore] | None = None,
) -> dict[tuple[str, str, str], JobOutput]:
    """Run ``calls`` (spec, dataset, trial) through :func:`run_calls`, reusing and filling the job cache; keyed by
    (spec, sha, trial); ``stats`` counts them.

    ``stores``: (spec key, dataset sha256) -> the results predictions file that keeps that pair's finished jobs
    (see :func:`job_record`); with ``cache``, a job found in neither the cache nor its store is computed. A
    cached job is reused only when it passed every check asked for now (a job stored without the causality
    check is recomputed when the check is on)."""
    from tqdm.auto import tqdm

    done: dict[tuple[str, str, str], JobOutput] = {}
    todo = []
    stored: dict[tuple[str, str], dict[str, JobOutput]] = {}
    for spec, ds, tid in calls:
        out = _load_cached(job_cache_path(spec, ds, tid), spec, ds, tid) if cache else None
        pair = (spec.key, ds.sha256)
        if out is None and cache and stores and pair in stores:
            if pair not in stored:  # read each store once, for all of its pair's trials
                stored[pair] = _load_stored(stores[pair], spec, ds) if stores[pair][0].exists() else {}
            out = stored[pair].get(tid)
        if out is not None and causality and not out.prefix.get("checked") and _has_estimate(spec):
            out = None
        if out is not None:
            done[(spec.key, ds.sha256, tid)] = out
        else:
            todo.append((spec, ds, tid, causality, options.job_timeout))
    stats.n_jobs += len(calls)
    stats.n_cached += len(calls) - len(todo)
    by_key = {(s.key, d.sha256, t): (s, d) for s, d, t, *_ in todo}
    it = run_calls(run_job, todo, options=options)
    with tqdm(total=len(calls), initial=len(calls) - len(todo), disable=not progress, file=sys.stderr,
              desc="jobs (estimator x trial)", unit="job", leave=False) as bar:  # fmt: skip
        try:
            for out in it:
                key = (out.key, out.dataset_sha256, out.trial)
                spec, ds = by_key[key]
                if out.error is None and cache:
                    _save_cached(job_cache_path(spec, ds, out.trial), out)
                stats.n_computed += 1
                done[key] = out
                bar.update(1)
        except Exception as err:
            if type(err).__name__ not in WORKER_DEATHS:
                raise
            # A worker that died (os._exit, a crash, the out-of-memory killer) takes the pool with it: name the
            # jobs that did not finish, as failures of the evaluation; the finished ones are cached for a rerun.
            lost = [JobFailure(s.name, d.name, t, f"a worker process died ({type(err).__name__}) before this job "
                               "finished; finished jobs are cached, so a rerun resumes")
                    for (k, sha, t), (s, d) in by_key.items() if (k, sha, t) not in done]  # fmt: skip
            raise EvaluationError(lost) from err
    return done
