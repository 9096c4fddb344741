"""Evaluate: probe, run (cached) and score every (estimator, dataset) pair (:func:`run_pairs`), build each
:class:`~imubench.results.Result` and write the result and predictions files; :func:`evaluate` for one.
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

from imubench._version import __version__
from imubench.errors import ImubenchError, InputError
from imubench.estimators.recipe import EstimatorSpec, resolve_estimator
from imubench.harness.backends import RunOptions, allow_worker_caches, default_jobs
from imubench.harness.jobs import (
    EvaluationError,
    JobFailure,
    JobOutput,
    JobStats,
    JobStore,
    drop_cached,
    job_record,
    run_jobs,
)
from imubench.harness.probe import probe_or_failure
from imubench.paths import results_dir, safe_name
from imubench.results import (
    Result,
    dataset_record,
    expected_shapes,
    jsonable,
    predictions_sha256,
    split_record,
    stored_sha256,
    write_predictions,
)
from imubench.scoring import PredictionsError, score_predictions, scorer_sha256


def output_stem(spec: EstimatorSpec, dataset: Any, split: str) -> str:
    """File stem ``<estimator>__<version>__p<params8>__<dataset>-<sha12>__<split>`` of result and predictions files.

    Every part is a safe file-name component (:func:`imubench.paths.safe_name`), so no name can write outside
    the results folder; ``params8`` is the start of the estimator's key (name, version and parameters), so
    evaluating other parameters never overwrites an earlier result.
    """
    return (
        f"{safe_name(spec.name)}__{safe_name(spec.version)}__p{spec.key[:8]}__{safe_name(dataset.name)}-"
        f"{dataset.sha256[:12]}__{safe_name(split)}"
    )


def result_paths(spec: EstimatorSpec, dataset: Any, split: str, out_dir: Path) -> tuple[Path, Path]:
    """The predictions file and the result file of one (estimator, dataset, split) in ``out_dir``."""
    stem = output_stem(spec, dataset, split)
    return out_dir / f"{stem}.predictions.h5", out_dir / f"{stem}.json"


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
    pred_sha = predictions_sha256(arrays)
    paths = result_paths(spec, dataset, split, out_dir) if out_dir is not None else None
    # Every job read back intact from this pair's predictions file, which says it holds exactly these arrays.
    unchanged = (paths is not None and all(outputs[tid].stored for tid in arrays)
                 and stored_sha256(paths[0]) == pred_sha)  # fmt: skip
    if unchanged:
        kept = _kept_result(spec, dataset, split, pred_sha, *paths)
        if kept is not None:
            return kept
    scores = score_predictions(arrays, dataset, split)  # the same function submit uses
    compute = sum(o.compute_s for o in outputs.values())
    n_seg_samples = sum(a.shape[0] * a.shape[1] for a in arrays.values())
    n_frames = sum(a.shape[0] for a in arrays.values())
    lat = probe["latency"]
    quartiles = {k: lat[k] for k in ("latency_ms_q25", "latency_ms_q75") if k in lat}
    summary = {"latency_ms_median": lat["latency_ms_median"], "latency_ms_std": lat["latency_ms_std"], **quartiles,
               "throughput_samples_per_s": n_seg_samples / compute if compute > 0 else None,
               "throughput_frames_per_s": n_frames / compute if compute > 0 else None}  # fmt: skip
    result = Result.from_scores(
        scores, dataset, split, estimator=spec.record(), summary=summary, wall_s=wall_s,
        seeds={"dataset": getattr(dataset, "seed", None), "estimator": spec.params.get("seed")},
        provenance={"trained_on": list(spec.trained_on), "tuned_on": list(spec.tuned_on),
                    "weights_sha256": spec.weights_sha256,
                    "stream_check": {**probe["stream"], "prefix": _prefix_summary(outputs)},
                    "predictions_sha256": pred_sha, "scored_by": "imubench.scoring.score_predictions",
                    "scorer_sha256": scorer_sha256(),
                    "training": _training_provenance(spec, dataset)},
        timing={**lat, "jobs_compute_s": compute, "n_jobs": len(outputs),
                "n_cached": sum(o.cached for o in outputs.values())},
    )  # fmt: skip
    if paths is not None:
        pred_path, res_path = paths
        if not unchanged:  # a rerun whose jobs all came intact from this very file leaves it (compressing costs s)
            records = {tid: job_record(outputs[tid], spec.code_sha256) for tid in arrays}
            write_predictions(pred_path, arrays, dataset=dataset, split=split, estimator=spec.record(),
                              job_records=records)  # fmt: skip
        result.files = {"predictions": str(pred_path), "result": str(res_path), "dataset": str(dataset.path)}
        result.save(res_path)
    return result


def _kept_result(spec: EstimatorSpec, dataset: Any, split: str, pred_sha: str, pred_path: Path,
                 res_path: Path) -> Result | None:  # fmt: skip
    """The stored result of these very predictions (``pred_path`` holds them unchanged), scored by this very code
    for this estimator, dataset and split (a rerun then neither scores nor writes again: that was most of a
    cached rerun's time), else None."""
    if not res_path.exists():
        return None
    try:
        old = Result.load(res_path)
    except ImubenchError:
        return None
    prov = old.provenance

    def same(a: Any, b: Any) -> bool:
        return json.dumps(jsonable(a), sort_keys=True) == json.dumps(jsonable(b), sort_keys=True)

    scored_alike = prov.get("predictions_sha256") == pred_sha and prov.get("scorer_sha256") == scorer_sha256()
    if not scored_alike or old.suite_version != __version__ or not same(old.dataset, dataset_record(dataset)):
        return None
    if not same(old.estimator, spec.record()) or not same(old.split, split_record(dataset, split)):
        return None
    old.files = {"predictions": str(pred_path), "result": str(res_path), "dataset": str(dataset.path)}
    return old


def _score_task(
    spec: EstimatorSpec,
    dataset: Any,
    split: str,
    outputs: dict[str, JobOutput],
    probe: dict[str, Any],
    out_dir: Path | None,
    wall_s: float,
) -> Result | str:
    """:func:`_build_result` in whatever process this runs; a predictions problem comes back as its message."""
    allow_worker_caches()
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
    t0 = time.perf_counter()
    phases = {} if phases is None else phases
    jobs, backend = options.jobs, options.backend
    n_probe = default_jobs(jobs) if backend == "local" and not strict else 1
    probes, failures = _probe_pairs(specs_and_datasets, split, n_probe, stream_check, cache, strict, progress)
    phases["stream check + latency"] = time.perf_counter() - t0
    stats = JobStats()
    local = dataclasses.replace(options, jobs=default_jobs(jobs)) if backend == "local" else options
    n_score = default_jobs(jobs) if backend == "local" else 1
    phases["jobs"] = phases["scoring + files"] = 0.0
    results: list[Result] = []
    # One dataset file at a time: its jobs' predictions are held until scored, then let go, so memory stays
    # bounded by the largest dataset (a run over ten fresh-subject files once held 10 GB of predictions).
    by_dataset: dict[str, list[tuple[EstimatorSpec, Any]]] = {}
    for spec, ds in specs_and_datasets:
        by_dataset.setdefault(ds.sha256, []).append((spec, ds))
    for pairs in by_dataset.values():
        t1 = time.perf_counter()
        calls = [(spec, ds, tid) for spec, ds in pairs if (spec.key, ds.sha256) in probes for tid in ds.split(split)]
        stores = _job_stores(pairs, split, out_dir) if cache else None
        done = run_jobs(calls, options=local, progress=progress, cache=cache, stats=stats, causality=stream_check,
                        stores=stores)  # fmt: skip
        phases["jobs"] += time.perf_counter() - t1
        t2 = time.perf_counter()
        scored = _score_pairs(pairs, split, probes, done, out_dir, n_score, t0, failures)
        for spec, ds, result in scored:
            if cache:  # the pair's predictions file now keeps its jobs: one copy in the data home
                drop_cached(spec, ds, ds.split(split))
            results.append(result)
        del done
        phases["scoring + files"] += time.perf_counter() - t2
    if strict and failures:
        raise EvaluationError(failures)
    return results, failures, stats


def _probe_pairs(pairs: list[tuple[EstimatorSpec, Any]], split: str, n_probe: int, stream_check: bool,
                 cache: bool, strict: bool, progress: bool,
                 ) -> tuple[dict[tuple[str, str], dict[str, Any]], list[JobFailure]]:  # fmt: skip
    """Phase 1: stream check and latency per estimator and dataset (numba kernels compile here on first use),
    keyed by (estimator key, dataset sha256); a pair whose probe failed is a failure instead. Each probe steps a
    whole trial, so with several workers they run in parallel, one per worker (each on its own core)."""
    from tqdm.auto import tqdm

    probes: dict[tuple[str, str], dict[str, Any]] = {}
    failures: list[JobFailure] = []
    bar = tqdm(total=len(pairs), desc="stream check + latency", unit="estimator", leave=False,
               disable=not progress or len(pairs) < 2, file=sys.stderr)  # fmt: skip
    if n_probe > 1 and len(pairs) > 1:
        from joblib import Parallel, delayed

        outcomes = Parallel(n_jobs=n_probe, return_as="generator")(
            delayed(probe_or_failure)(spec, ds, split, stream_check, cache) for spec, ds in pairs
        )
    else:
        outcomes = (probe_or_failure(spec, ds, split, stream_check, cache, strict) for spec, ds in pairs)
    for (spec, ds), outcome in zip(pairs, outcomes, strict=True):
        bar.update(1)
        if isinstance(outcome, JobFailure):
            failures.append(outcome)
        else:
            probes[(spec.key, ds.sha256)] = outcome
    bar.close()
    return probes, failures


def _results_folder(dataset: Any, out_dir: Path | None) -> Path:
    return Path(out_dir) if out_dir is not None else results_dir() / safe_name(dataset.name)


def _job_stores(pairs: list[tuple[EstimatorSpec, Any]], split: str, out_dir: Path | None,
                ) -> dict[tuple[str, str], JobStore]:  # fmt: skip
    """Each pair's results predictions file, where its finished jobs are kept (with the split's trial shapes)."""
    shapes: dict[str, dict[str, tuple[int, int, int]]] = {}  # read once per dataset file, not once per estimator
    stores: dict[tuple[str, str], JobStore] = {}
    for spec, ds in pairs:
        if ds.sha256 not in shapes:
            shapes[ds.sha256] = expected_shapes(ds, split)
        pred_path = result_paths(spec, ds, split, _results_folder(ds, out_dir))[0]
        stores[(spec.key, ds.sha256)] = (pred_path, shapes[ds.sha256])
    return stores


def _score_pairs(pairs: list[tuple[EstimatorSpec, Any]], split: str, probes: dict[tuple[str, str], dict[str, Any]],
                 done: dict[tuple[str, str, str], JobOutput], out_dir: Path | None, n_workers: int, t0: float,
                 failures: list[JobFailure]) -> list[tuple[EstimatorSpec, Any, Result]]:  # fmt: skip
    """Phase 3: one result per probed pair whose jobs all succeeded (failed jobs and scoring problems are
    appended to ``failures``), with its estimator and dataset. Scoring (QAD, heading/inclination, position error
    through the kinematic model) and writing the files take seconds per result, so they are spread over the
    workers too."""
    tasks = []
    for spec, ds in pairs:
        if (spec.key, ds.sha256) not in probes:
            continue
        outs = {tid: done[(spec.key, ds.sha256, tid)] for tid in ds.split(split)}
        bad = [JobFailure(spec.name, ds.name, tid, o.error or "", o.traceback) for tid, o in outs.items() if o.error]
        if bad:
            failures += bad
            continue
        folder = _results_folder(ds, out_dir)
        tasks.append((spec, ds, split, outs, probes[(spec.key, ds.sha256)], folder, time.perf_counter() - t0))
    if n_workers > 1 and len(tasks) > 1:
        from joblib import Parallel, delayed

        built = Parallel(n_jobs=n_workers)(delayed(_score_task)(*t) for t in tasks)
    else:
        built = [_score_task(*t) for t in tasks]
    results = []
    for (spec, ds, *_), out in zip(tasks, built, strict=True):
        if isinstance(out, str):
            failures.append(JobFailure(spec.name, ds.name, "(scoring)", out))
        else:
            results.append((spec, ds, out))
    return results


def check_job_timeout(seconds: float | None) -> float | None:
    """``seconds`` as a per-job time limit (None: none), or an InputError for anything but a positive number."""
    if seconds is not None and (isinstance(seconds, bool) or not isinstance(seconds, int | float)
                                or not 0 < seconds < 1e7):  # fmt: skip
        raise InputError(f"job_timeout must be a positive number of seconds, got {seconds!r}")
    return None if seconds is None else float(seconds)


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
    job_timeout: float | None = None,
) -> Result:
    """Run one estimator over ``split`` of ``dataset`` and score it; writes result + predictions files.

    ``estimator_or_name``: a registered name (with ``params``) or an estimator instance. ``dataset``: a
    Dataset, a catalog name (generated on first use, at ``scale``) or a path. Files go to ``out_dir``
    (default ``results_dir()/<dataset>``); ``Result.files`` names them. Quaternions are w, x, y, z,
    segment -> NWU world; errors in degrees; latency in ms per full-body sample. Raises
    :class:`StreamMismatchError` when ``estimate`` differs from stepping, :class:`EvaluationError` when a
    job fails; ``job_timeout`` (seconds per trial, None: none) turns a hanging estimator into such a failure.
    """
    from imubench.data.catalog import open_dataset

    # The estimator first: a misspelt name is one line at once, not after a dataset was generated.
    spec = resolve_estimator(estimator_or_name, params)
    ds = open_dataset(dataset, scale=scale, progress=progress, split=split, jobs=jobs)
    ds.split(split)  # unknown split: clear KeyError before any work
    results, _, _ = run_pairs(
        [(spec, ds)],
        split,
        options=RunOptions(backend, jobs, scheduler, job_timeout=check_job_timeout(job_timeout)),
        stream_check=stream_check,
        progress=progress,
        cache=cache,
        out_dir=Path(out_dir) if out_dir is not None else None,
        strict=True,
    )
    return results[0]
