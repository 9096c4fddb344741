"""Run estimators over dataset splits and write result and predictions files.

The unit of work is one (estimator, trial) job: it builds the estimator in the worker, runs the whole
trial (the ``estimate`` fast path when it exists) and returns ``(T, S, 4)`` float32 quaternions
(w, x, y, z, segment -> NWU world). Jobs run in-process (``jobs=1``), in local processes through joblib
(``jobs=N``), or on an existing Dask cluster (``backend="dask", scheduler=ADDRESS``). Workers receive the
Dataset (it pickles as its path) and the estimator's factory and parameters, never open files.

Before the jobs, the main process checks on a prefix of the first trial that ``estimate`` equals stepping
(refusing to report otherwise) and measures the per-sample full-body streaming latency. With ``cache=True``
(the default of :func:`imubench.suite.run_baselines`) each finished job is stored under ``cache_dir()/jobs`` keyed by
dataset SHA-256, estimator name/version/parameters and trial id, so an interrupted run resumes without
recomputing; stored jobs are reused only for an identical key.
"""

from __future__ import annotations

import contextlib
import copy
import gc
import hashlib
import inspect
import json
import os
import sys
import time
import traceback
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from imubench import causality as causality_mod
from imubench._version import __version__
from imubench.errors import ImubenchError, InputError, ParameterError
from imubench.estimators import TrialSpec, estimator_info, get_params, make_estimator, run_trial
from imubench.io import atomic_path, atomic_write_json
from imubench.paths import cache_dir, results_dir, safe_name
from imubench.results import Result, dataset_record, predictions_sha256, split_record, write_predictions
from imubench.scoring import PREDICTIONS_DTYPE, PredictionsError, quaternion_problems, score_predictions
from imubench.sysinfo import environment

#: Samples of the probe trial stepped and compared with ``estimate`` (None: the whole trial).
STREAM_CHECK_SAMPLES: int | None = None
STREAM_CHECK_ATOL = 1e-6
LATENCY_WARMUP = 20
LATENCY_STEPS = 200


class StreamMismatchError(ImubenchError, RuntimeError):
    """An estimator's ``estimate`` fast path differs from stepping it sample by sample."""


class EvaluationError(ImubenchError, RuntimeError):
    """One or more jobs of an evaluation failed; ``failures`` lists them."""

    def __init__(self, failures: list[JobFailure]):
        self.failures = failures
        lines = "\n".join(f"  - {f.describe()}" for f in failures[:20])
        more = f"\n  ... and {len(failures) - 20} more" if len(failures) > 20 else ""
        super().__init__(f"{len(failures)} job(s) failed:\n{lines}{more}")


# ----------------------------------------------------------------------------------------------------
# Estimator recipes (what a worker builds)
# ----------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class EstimatorSpec:
    """A picklable recipe for an estimator: registry metadata plus a factory and parameters, or an instance."""

    name: str
    version: str
    family: str
    params: dict[str, Any]
    trained_on: tuple[str, ...] = ()
    tuned_on: tuple[str, ...] = ()
    reference: str = ""
    target: str = ""
    weights_sha256: str | None = None
    factory: Any = None
    instance: Any = None

    def build(self) -> Any:
        """A fresh estimator (a copy of the instance, or ``factory(**params)``)."""
        if self.instance is not None:
            return copy.deepcopy(self.instance)
        return self.factory(**self.params)

    def record(self) -> dict[str, Any]:
        """The ``estimator`` block of a result file."""
        return {"name": self.name, "version": self.version, "family": self.family, "params": self.params,
                "trained_on": list(self.trained_on), "tuned_on": list(self.tuned_on),
                "reference": self.reference, "target": self.target}  # fmt: skip

    @property
    def key(self) -> str:
        """Cache key of the estimator: name, version, parameters (JSON, sorted) and its weights' hash, if any.

        The weights hash keeps cached jobs of a learned estimator from outliving retrained weights.
        """
        parts: list[Any] = [self.name, self.version, self.params]
        if self.weights_sha256:
            parts.append(self.weights_sha256)
        blob = json.dumps(parts, sort_keys=True, default=repr)
        return hashlib.sha256(blob.encode()).hexdigest()


def resolve_estimator(estimator_or_name: Any, params: dict[str, Any] | None = None) -> EstimatorSpec:
    """An :class:`EstimatorSpec` from a registered name (plus ``params``) or an estimator instance."""
    params = dict(params or {})
    if isinstance(estimator_or_name, EstimatorSpec):
        if params:
            raise InputError("params cannot be combined with an EstimatorSpec")
        return estimator_or_name
    if isinstance(estimator_or_name, str):
        info = estimator_info(estimator_or_name)
        est = make_estimator(estimator_or_name, **params)  # validates the parameter names now, in the caller
        full = {**info.default_params(), **params}
        with contextlib.suppress(Exception):  # an estimator without readable params still runs
            full = {**full, **get_params(est)}
        factory = info.load()
        rec = info.as_dict()
        return EstimatorSpec(
            name=info.name, version=info.version, family=info.family, params=full, trained_on=info.trained_on,
            tuned_on=tuple(getattr(est, "tuned_on", ()) or ()), reference=info.reference, target=rec["target"],
            weights_sha256=getattr(est, "weights_sha256", None),
            factory=factory if _accepts(factory, full) else None, instance=None if _accepts(factory, full) else est,
        )  # fmt: skip
    if params:
        raise InputError("params can only be given with a registered estimator name, not with an instance")
    est = estimator_or_name
    if not (hasattr(est, "reset") and hasattr(est, "step")):
        raise ParameterError(f"expected a registered estimator name or an object with reset() and step(), got {est!r}")
    name = getattr(est, "registry_name", None) or type(est).__name__
    version, family, trained, ref = str(getattr(est, "version", "0")), "user", (), ""
    try:
        info = estimator_info(name)
        version, family, trained, ref = info.version, info.family, info.trained_on, info.reference
    except KeyError:
        pass
    try:
        p = get_params(est)
    except Exception:  # noqa: BLE001
        p = {}
    return EstimatorSpec(
        name=name, version=version, family=family, params=p, trained_on=tuple(trained),
        tuned_on=tuple(getattr(est, "tuned_on", ()) or ()), reference=ref,
        target=f"{type(est).__module__}:{type(est).__qualname__}",
        weights_sha256=getattr(est, "weights_sha256", None), instance=est,
    )  # fmt: skip


def _accepts(factory: Any, params: dict[str, Any]) -> bool:
    try:
        sig = inspect.signature(factory.__init__ if inspect.isclass(factory) else factory)
    except (TypeError, ValueError):
        return False
    names = {p for p in sig.parameters if p != "self"}
    return all(k in names for k in params) or any(p.kind == p.VAR_KEYWORD for p in sig.parameters.values())


# ----------------------------------------------------------------------------------------------------
# Jobs
# ----------------------------------------------------------------------------------------------------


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


def _trial_spec(dataset: Any, trial: Any) -> TrialSpec:
    # A dataset view may withhold the magnetometer (the robustness study's mag-off level): say so to estimators.
    return TrialSpec(segments=tuple(dataset.segments), fs=float(trial.fs), dataset=dataset.name,
                     use_magnetometer=bool(getattr(dataset, "use_magnetometer", True)))


def _inputs(trial: Any) -> tuple[NDArray[np.float64], ...]:
    # Copies (np.array): the estimator may write into its inputs, the trial may be shared (read-only).
    return (np.array(trial.acc, np.float64), np.array(trial.gyr, np.float64),
            np.array(trial.mag, np.float64), trial.dt())  # fmt: skip


_WATCHING: list[int] = []

#: How much a local worker process may grow before loky replaces it. loky's own bound (300 MB over the worker's
#: size after its first task) takes this harness's bounded per-process caches (shared trials and reference
#: keypoints, at most 768 MB together) and the lazy torch import of the learned baselines (~200 MB) for a memory
#: leak: the replacement worker starts cold and loses them, and the user sees loky's "worker stopped" warning.
WORKER_GROWTH_BYTES = 2 * 2**30


def _allow_worker_caches() -> None:
    """In a loky worker: raise loky's memory-leak bound to :data:`WORKER_GROWTH_BYTES` (a no-op elsewhere, and if
    a joblib version moves that private setting, the worst case is loky's restarts, which lose nothing else)."""
    executor = sys.modules.get("joblib.externals.loky.process_executor")
    if executor is not None and getattr(executor, "_MAX_MEMORY_LEAK_SIZE", WORKER_GROWTH_BYTES) < WORKER_GROWTH_BYTES:
        executor._MAX_MEMORY_LEAK_SIZE = WORKER_GROWTH_BYTES


def exit_with_parent(parent_pid: int) -> None:
    """In a worker process: exit as soon as ``parent_pid`` is gone, so killing ``imubench`` (even with -9) never
    leaves workers computing for minutes. One daemon thread per process polls the parent id twice a second."""
    import threading

    if _WATCHING or os.getpid() == parent_pid:
        return
    _WATCHING.append(parent_pid)

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="imubench-parent-watch", daemon=True).start()


def run_job(spec: EstimatorSpec, dataset: Any, trial_id: str, causality: bool = True,
            parent_pid: int | None = None) -> JobOutput:  # fmt: skip
    """Run one estimator over one trial (in whatever process this is called); never raises.

    With ``causality`` and an ``estimate`` fast path, the whole-trial prefix check of
    :mod:`imubench.causality` runs at a seeded cut point of this trial; a look-ahead fails the job.
    ``parent_pid`` (local worker processes): the worker exits when that process dies.
    """
    if parent_pid is not None:
        exit_with_parent(parent_pid)
    _allow_worker_caches()
    try:
        trial = getattr(dataset, "shared_trial", dataset.trial)(trial_id)  # every estimator reads the same trials
        est = spec.build()
        acc, gyr, mag, dt = _inputs(trial)
        ts = _trial_spec(dataset, trial)
        t0 = time.perf_counter()
        q = run_trial(est, acc, gyr, mag, dt, ts)
        compute = time.perf_counter() - t0
        problems = quaternion_problems(trial_id, q, (trial.n_samples, trial.n_segments, 4))
        if problems:
            raise InputError("estimator returned " + "; ".join(problems))
        prefix: dict[str, Any] = {"checked": False}
        if causality and callable(getattr(est, "estimate", None)):
            t1 = time.perf_counter()
            cuts = causality_mod.cut_points(trial.n_samples, f"{spec.key}:{trial_id}")
            prefix = causality_mod.prefix_check(
                lambda k: run_trial(spec.build(), acc[:k], gyr[:k], mag[:k], dt[:k], ts), q, cuts,
                f"estimator {spec.name!r} on trial {trial_id!r}")  # fmt: skip
            prefix.update(checked=True, extra_s=time.perf_counter() - t1)
        return JobOutput(spec.key, dataset.sha256, trial_id, q.astype(PREDICTIONS_DTYPE), compute, prefix=prefix)
    except Exception as err:  # noqa: BLE001 - a failing job is reported, the others go on
        return JobOutput(spec.key, dataset.sha256, trial_id, None, 0.0, f"{type(err).__name__}: {err}",
                         traceback.format_exc())


def _job_cache_path(spec: EstimatorSpec, dataset: Any, trial_id: str) -> Path:
    folder = f"{safe_name(spec.name)}__{safe_name(spec.version)}__{spec.key[:16]}"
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
        np.savez(fh, q=out.q, compute_s=np.float64(out.compute_s), sha256=np.array(_q_sha256(out.q, out.compute_s)),
                 prefix=np.array(json.dumps(out.prefix)))


def resolve_jobs(jobs: Any, note: Any = None) -> int:
    """The worker count to use: ``jobs`` must be an integer >= 1 (else :class:`InputError`); above the CPU count it
    is capped to it, with a note (``note(text)``, default a warning), since oversubscribed workers only slow down."""
    if isinstance(jobs, bool) or not isinstance(jobs, int | np.integer) or jobs < 1:
        raise InputError(f"jobs must be an integer >= 1 (worker processes), got {jobs!r}")
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    if jobs > cores:
        msg = f"note: --jobs {jobs} capped to {cores}, the CPU cores available (more only slows every worker down)"
        (note or (lambda m: warnings.warn(m, stacklevel=3)))(msg)
        return cores
    return int(jobs)


def default_jobs(jobs: int | None) -> int:
    """``jobs`` (checked and capped by :func:`resolve_jobs`) or, when None, the cores available to this process
    (results do not depend on it)."""
    from imubench.sysinfo import available_cores

    return available_cores() if jobs is None else resolve_jobs(jobs)


def _has_estimate(spec: EstimatorSpec) -> bool:
    est = spec.instance if spec.instance is not None else spec.factory
    return callable(getattr(est, "estimate", None))


@dataclass(frozen=True)
class RunOptions:
    """Where :func:`run_calls` runs its calls: ``backend`` ``"local"`` (this process when ``jobs`` is 1, else
    ``jobs`` worker processes; None: the available cores) or ``"dask"`` (``scheduler``: an address or a
    ``distributed.Client`` of a running cluster)."""

    backend: str = "local"
    jobs: int | None = 1
    scheduler: Any = None


def run_calls(fn: Callable[..., Any], calls: list[tuple[Any, ...]], *, options: RunOptions) -> Iterator[Any]:
    """``fn(*call)`` for every call, as they finish, on the backend ``options`` names; the harness, the
    robustness study and the ablations all dispatch through here. Locally ``fn`` takes a ``parent_pid`` keyword,
    as :func:`run_job` does (a worker exits when its parent dies). An unknown backend raises :class:`InputError`
    at once, before any call runs."""
    if options.backend == "local":
        jobs = default_jobs(None) if options.jobs is None else max(1, int(options.jobs))
        return _iter_local(calls, jobs, fn)
    if options.backend == "dask":
        return _iter_dask(calls, options.scheduler, fn)
    raise InputError(f"backend must be 'local' or 'dask', got {options.backend!r}")


def _iter_local(calls: list[tuple[Any, ...]], jobs: int, fn: Callable[..., Any]) -> Iterator[Any]:
    """``fn(*call)`` for every call, in this process (``jobs=1``) or in ``jobs`` local processes, as they finish.
    ``fn`` takes a ``parent_pid`` keyword, as :func:`run_job` does (a worker exits when its parent dies)."""
    if jobs == 1 or len(calls) <= 1:
        for c in calls:
            yield fn(*c)
        return
    from joblib import Parallel, delayed

    par = Parallel(n_jobs=jobs, return_as="generator_unordered")
    yield from par(delayed(fn)(*c, parent_pid=os.getpid()) for c in calls)


def _iter_dask(calls: list[tuple[Any, ...]], scheduler: Any, fn: Callable[..., Any]) -> Iterator[Any]:
    """``fn(*call)`` for every call on a Dask cluster (an address or a ``Client``), as they finish."""
    try:
        from distributed import Client, as_completed
    except ImportError as err:
        raise ImportError("backend='dask' needs the optional extra: pip install 'imubench[dask]'") from err
    if scheduler is None:
        raise InputError("backend='dask' needs scheduler=ADDRESS (e.g. 'tcp://host:8786') of a running cluster")
    own = not isinstance(scheduler, Client)
    client = Client(scheduler) if own else scheduler
    try:
        futures = [client.submit(fn, *c, pure=False) for c in calls]
        for fut in as_completed(futures):
            yield fut.result()
            fut.release()
    finally:
        if own:
            client.close()


@dataclass
class JobStats:
    """How many jobs a run asked for, found in the job cache and computed."""

    n_jobs: int = 0
    n_cached: int = 0
    n_computed: int = 0


def run_jobs(calls: list[tuple[EstimatorSpec, Any, str]], *, options: RunOptions, progress: bool, cache: bool,
             stats: JobStats, causality: bool = True) -> dict[tuple[str, str, str], JobOutput]:
    """Run ``calls`` (spec, dataset, trial) through :func:`run_calls`, reusing and filling the job cache; keyed by
    (spec, sha, trial); ``stats`` counts them.

    A cached job is reused only when it passed every check asked for now (a job stored without the
    causality check is recomputed when the check is on)."""
    from tqdm.auto import tqdm

    done: dict[tuple[str, str, str], JobOutput] = {}
    todo = []
    for spec, ds, tid in calls:
        out = _load_cached(_job_cache_path(spec, ds, tid), spec, ds, tid) if cache else None
        if out is not None and causality and not out.prefix.get("checked") and _has_estimate(spec):
            out = None
        if out is not None:
            done[(spec.key, ds.sha256, tid)] = out
        else:
            todo.append((spec, ds, tid, causality))
    stats.n_jobs += len(calls)
    stats.n_cached += len(calls) - len(todo)
    by_key = {(s.key, d.sha256, t): (s, d) for s, d, t, _ in todo}
    it = run_calls(run_job, todo, options=options)
    with tqdm(total=len(calls), initial=len(calls) - len(todo), disable=not progress, file=sys.stderr,
              desc="jobs (estimator x trial)", unit="job", leave=False) as bar:  # fmt: skip
        for out in it:
            key = (out.key, out.dataset_sha256, out.trial)
            spec, ds = by_key[key]
            if out.error is None and cache:
                _save_cached(_job_cache_path(spec, ds, out.trial), out)
            stats.n_computed += 1
            done[key] = out
            bar.update(1)
    return done


# ----------------------------------------------------------------------------------------------------
# Stream check and latency (main process)
# ----------------------------------------------------------------------------------------------------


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
    acc, gyr, mag, dt = (x[:k] for x in _inputs(trial))
    ts = _trial_spec(dataset, trial)
    fast = run_trial(est, acc, gyr, mag, dt, ts, stream=False)
    slow = run_trial(spec.build(), acc, gyr, mag, dt, ts, stream=True)
    diff = float(np.max(np.minimum(np.abs(fast - slow).max(-1), np.abs(fast + slow).max(-1))))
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
    est.reset(_trial_spec(dataset, trial))
    acc, gyr, mag, dt = _inputs(trial)
    t = trial.n_samples
    times = np.empty(n_steps)
    was_enabled = gc.isenabled()
    gc.disable()  # as timeit does: a collector pause is not the estimator's latency
    try:
        for i in range(warmup + n_steps):
            k = i % t
            if k == 0 and i:
                est.reset(_trial_spec(dataset, trial))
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
    path = _job_cache_path(spec, dataset, first).with_name(f"_probe__{safe_name(split)}.json")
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


# ----------------------------------------------------------------------------------------------------
# Evaluate
# ----------------------------------------------------------------------------------------------------


def _probe_or_failure(spec: EstimatorSpec, dataset: Any, split: str, stream_check: bool, cache: bool,
                      strict: bool = False) -> dict[str, Any] | JobFailure:  # fmt: skip
    """:func:`probe`, with an estimator's error returned as a :class:`JobFailure` (raised when ``strict``)."""
    _allow_worker_caches()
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


def output_stem(spec: EstimatorSpec, dataset: Any, split: str) -> str:
    """File stem ``<estimator>__<version>__p<params8>__<dataset>-<sha12>__<split>`` of result and predictions files.

    Every part is a safe file-name component (:func:`imubench.paths.safe_name`), so no name can write outside
    the results folder; ``params8`` is the start of the estimator's key (name, version and parameters), so
    evaluating other parameters never overwrites an earlier result.
    """
    return (f"{safe_name(spec.name)}__{safe_name(spec.version)}__p{spec.key[:8]}__{safe_name(dataset.name)}-"
            f"{dataset.sha256[:12]}__{safe_name(split)}")


def _prefix_summary(outputs: dict[str, JobOutput]) -> dict[str, Any]:
    """How the whole-trial causality check went over a split's jobs: trials checked, worst difference, cost."""
    checked = [o.prefix for o in outputs.values() if o.prefix.get("checked")]
    return {"n_trials_checked": len(checked), "n_trials": len(outputs),
            "max_abs_diff": max((p["max_abs_diff"] for p in checked), default=None),
            "extra_compute_s": sum(p.get("extra_s", 0.0) for p in checked)}  # fmt: skip


def _training_provenance(spec: EstimatorSpec, dataset: Any) -> dict[str, Any] | None:
    """How a learned estimator's weights for ``dataset`` were trained (``training_provenance``), else None."""
    record = getattr(spec.build(), "training_provenance", None)
    return record(dataset.name) if callable(record) else None


def _build_result(spec: EstimatorSpec, dataset: Any, split: str, outputs: dict[str, JobOutput],
                  probe: dict[str, Any], out_dir: Path | None, wall_s: float) -> Result:  # fmt: skip
    arrays = {tid: outputs[tid].q for tid in dataset.split(split)}
    scores = score_predictions(arrays, dataset, split)  # the same function submit uses
    compute = sum(o.compute_s for o in outputs.values())
    n_seg_samples = sum(a.shape[0] * a.shape[1] for a in arrays.values())
    n_frames = sum(a.shape[0] for a in arrays.values())
    lat = probe["latency"]
    summary = {**scores["summary"], "latency_ms_median": lat["latency_ms_median"],
               "latency_ms_std": lat["latency_ms_std"],
               "throughput_samples_per_s": n_seg_samples / compute if compute > 0 else None,
               "throughput_frames_per_s": n_frames / compute if compute > 0 else None}  # fmt: skip
    pred_sha = predictions_sha256(arrays)
    result = Result(
        dataset=dataset_record(dataset), split=split_record(dataset, split), estimator=spec.record(),
        summary=summary, per_trial=scores["per_trial"], per_segment=scores["per_segment"],
        per_keypoint=scores["per_keypoint"],
        environment=environment(), date=datetime.now(UTC).isoformat(timespec="seconds"), wall_s=wall_s,
        seeds={"dataset": getattr(dataset, "seed", None), "estimator": spec.params.get("seed")},
        provenance={"trained_on": list(spec.trained_on), "tuned_on": list(spec.tuned_on),
                    "weights_sha256": spec.weights_sha256, "stream_check": {**probe["stream"],
                                                                            "prefix": _prefix_summary(outputs)},
                    "predictions_sha256": pred_sha, "scored_by": "imubench.scoring.score_predictions",
                    "training": _training_provenance(spec, dataset)},
        timing={**lat, "jobs_compute_s": compute, "n_jobs": len(outputs),
                "n_cached": sum(o.cached for o in outputs.values())},
    )  # fmt: skip
    if out_dir is not None:
        stem = output_stem(spec, dataset, split)
        pred_path = out_dir / f"{stem}.predictions.h5"
        res_path = out_dir / f"{stem}.json"
        write_predictions(pred_path, arrays, dataset=dataset, split=split, estimator=spec.record())
        result.files = {"predictions": str(pred_path), "result": str(res_path), "dataset": str(dataset.path)}
        result.save(res_path)
    return result


def _score_task(spec: EstimatorSpec, dataset: Any, split: str, outputs: dict[str, JobOutput], probe: dict[str, Any],
                out_dir: Path | None, wall_s: float) -> Result | str:
    """:func:`_build_result` in whatever process this runs; a predictions problem comes back as its message."""
    _allow_worker_caches()
    try:
        return _build_result(spec, dataset, split, outputs, probe, out_dir, wall_s)
    except PredictionsError as err:
        return str(err)


def run_pairs(specs_and_datasets: list[tuple[EstimatorSpec, Any]], split: str, *, options: RunOptions,
              stream_check: bool = True, progress: bool = True, cache: bool = False, out_dir: Path | None = None,
              strict: bool = False, phases: dict[str, float] | None = None,
              ) -> tuple[list[Result], list[JobFailure], JobStats]:  # fmt: skip
    """Probe, run (cached) and score every (estimator, dataset) pair on ``split``; the suite and ``evaluate``
    both run through here. Returns results, failures and job counts; raises on a failure when ``strict``.
    ``phases`` (if given) receives the wall time of each phase in seconds."""
    from tqdm.auto import tqdm

    t0 = time.perf_counter()
    phases = {} if phases is None else phases
    failures: list[JobFailure] = []
    probes: dict[tuple[str, str], dict[str, Any]] = {}
    calls = []
    # Stream check and latency per estimator and dataset (numba kernels compile here on first use). Each probe
    # steps a whole trial, so with several workers they run in parallel, one per worker (each on its own core).
    jobs, backend = options.jobs, options.backend
    n_probe = default_jobs(jobs) if backend == "local" and not strict else 1
    bar = tqdm(total=len(specs_and_datasets), desc="stream check + latency", unit="estimator", leave=False,
               disable=not progress or len(specs_and_datasets) < 2, file=sys.stderr)  # fmt: skip
    if n_probe > 1 and len(specs_and_datasets) > 1:
        from joblib import Parallel, delayed

        outcomes = Parallel(n_jobs=n_probe, return_as="generator")(
            delayed(_probe_or_failure)(spec, ds, split, stream_check, cache) for spec, ds in specs_and_datasets)
    else:
        outcomes = (_probe_or_failure(spec, ds, split, stream_check, cache, strict) for spec, ds in specs_and_datasets)
    for (spec, ds), outcome in zip(specs_and_datasets, outcomes, strict=True):
        bar.update(1)
        if isinstance(outcome, JobFailure):
            failures.append(outcome)
            continue
        probes[(spec.key, ds.sha256)] = outcome
        calls += [(spec, ds, tid) for tid in ds.split(split)]
    bar.close()
    phases["stream check + latency"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    stats = JobStats()
    local = RunOptions(backend, default_jobs(jobs), options.scheduler) if backend == "local" else options
    done = run_jobs(calls, options=local, progress=progress, cache=cache, stats=stats, causality=stream_check)
    phases["jobs"] = time.perf_counter() - t1
    t2 = time.perf_counter()
    tasks = []
    for spec, ds in specs_and_datasets:
        if (spec.key, ds.sha256) not in probes:
            continue
        outs = {tid: done[(spec.key, ds.sha256, tid)] for tid in ds.split(split)}
        bad = [JobFailure(spec.name, ds.name, tid, o.error or "", o.traceback) for tid, o in outs.items() if o.error]
        if bad:
            failures += bad
            continue
        folder = Path(out_dir) if out_dir is not None else results_dir() / safe_name(ds.name)
        tasks.append((spec, ds, split, outs, probes[(spec.key, ds.sha256)], folder, time.perf_counter() - t0))
    # Scoring (QAD, heading/inclination, position error through the kinematic model) and writing the files
    # take seconds per result: spread them over the workers too (each result is independent).
    n = default_jobs(jobs) if backend == "local" else 1
    if n > 1 and len(tasks) > 1:
        from joblib import Parallel, delayed

        built = Parallel(n_jobs=n)(delayed(_score_task)(*t) for t in tasks)
    else:
        built = [_score_task(*t) for t in tasks]
    results = []
    for (spec, ds, *_), out in zip(tasks, built, strict=True):
        if isinstance(out, str):
            failures.append(JobFailure(spec.name, ds.name, "(scoring)", out))
        else:
            results.append(out)
    phases["scoring + files"] = time.perf_counter() - t2
    if strict and failures:
        raise EvaluationError(failures)
    return results, failures, stats


def evaluate(
    estimator_or_name: Any,
    dataset: Any,
    split: str = "test",
    params: dict[str, Any] | None = None,
    jobs: int | None = 1,
    backend: str = "local",
    scheduler: Any = None,
    stream_check: bool = True,
    progress: bool = True,
    out_dir: str | os.PathLike[str] | None = None,
    cache: bool = False,
    scale: Any = None,
) -> Result:
    """Run one estimator over ``split`` of ``dataset`` and score it; writes result + predictions files.

    ``estimator_or_name``: a registered name (with ``params``) or an estimator instance. ``dataset``: a
    Dataset, a catalog name (generated on first use, at ``scale``) or a path. Files go to ``out_dir``
    (default ``results_dir()/<dataset>``); ``Result.files`` names them. Quaternions are w, x, y, z,
    segment -> NWU world; errors in degrees; latency in ms per full-body sample. Raises
    :class:`StreamMismatchError` when ``estimate`` differs from stepping, :class:`EvaluationError` when a
    job fails.
    """
    from imubench.data.catalog import open_dataset

    ds = open_dataset(dataset, scale=scale)
    ds.split(split)  # unknown split: clear KeyError before any work
    spec = resolve_estimator(estimator_or_name, params)
    results, _, _ = run_pairs([(spec, ds)], split, options=RunOptions(backend, jobs, scheduler),
                              stream_check=stream_check, progress=progress, cache=cache,
                              out_dir=Path(out_dir) if out_dir is not None else None, strict=True)
    return results[0]
