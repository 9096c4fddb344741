"""The robustness study: every registered estimator on a test split under graded, seeded perturbations.

For each dataset and :class:`~imubench.studies.perturb.Level` (clean first), every estimator runs on every
trial of the split as the perturbed env shows it (:class:`~imubench.studies.perturb.PerturbedDataset`).
The jobs go through the harness (:func:`imubench.harness` local processes or a Dask cluster); the clean
level is the plain dataset, so its jobs share the harness's job cache with ``evaluate``/``run-baselines``.
Perturbed predictions are not cached per job (they would take about 57 MB per estimator and level for
both default datasets); instead each finished (estimator, dataset, level) cell is stored as a small JSON
under ``cache_dir()/studies/robustness``, so an interrupted study resumes cell by cell.

Scores: the QAD of every sample and segment (:func:`imubench.metrics.qad`, degrees) pooled over the split
with :class:`imubench.metrics.PooledStats`, the same functions the result scorer pools with, so the clean
column equals ``evaluate``'s ``qad_mean_deg``. Nothing is trained: learned estimators run as shipped.
Before its jobs each estimator passes the harness's stream check (``estimate`` equals stepping) on clean data.
"""

from __future__ import annotations

import hashlib
import json
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from imubench._version import __version__
from imubench.errors import InputError, UnknownNameError
from imubench.io import atomic_write_json
from imubench.leaderboard.markdown import number_cell
from imubench.paths import cache_dir, plain_name
from imubench.results.identity import jsonable
from imubench.studies.perturb import GRADED_KINDS, KINDS, Level, PerturbedDataset, default_levels

#: Families a default study leaves out: user-registered estimators (name them to include them).
EXCLUDED_FAMILIES = ("user",)
#: Estimators per batch of clean jobs (the harness holds a batch's predictions in memory: float32, about
#: 35 MB per estimator on synth-ergowear's test split at scale 1).
CLEAN_BATCH = 8


def select_estimators(names: Sequence[str] | None = None) -> list[str]:
    """Estimator names for a study: by default every registered estimator whose family is not ``user``
    (classical filters, peers and learned networks, whichever are registered); ``names`` may mix
    estimator names and family names (a family expands to its members)."""
    from imubench.estimators import FAMILIES, estimator_info, list_estimators

    infos = list_estimators()
    if not names:
        return sorted(i.name for i in infos if i.family not in EXCLUDED_FAMILIES)
    out: list[str] = []
    for n in names:
        if n in FAMILIES and n not in {i.name for i in infos}:
            members = sorted(i.name for i in infos if i.family == n)
            if not members:
                raise UnknownNameError(
                    f"no registered estimator has family {n!r} (name estimators, or register one of that family first)"
                )
            out += members
        else:
            out.append(estimator_info(n).name)  # unknown names: the registry's error with "did you mean"
    return list(dict.fromkeys(out))


@dataclass
class Cell:
    """One (estimator, dataset, level) result: pooled QAD (degrees) over the split, or the error."""

    estimator: str
    version: str
    family: str
    dataset: str
    level: str
    kind: str
    strength: float
    qad_mean_deg: float | None
    qad_std_deg: float | None
    n_trials: int
    compute_s: float
    per_trial_qad_mean_deg: dict[str, float] = field(default_factory=dict)
    error: str | None = None
    cached: bool = False


def _trials_sha(ids: Sequence[str]) -> str:
    return hashlib.sha256(json.dumps(list(ids)).encode()).hexdigest()


def _cell_path(spec: Any, ds: Any, level: Level, ids: Sequence[str], seed: int) -> Path:
    seeded = "" if level.is_clean else f"__seed{seed}"
    return (
        cache_dir()
        / "studies"
        / "robustness"
        / f"v{__version__}"
        / ds.sha256[:16]
        / f"{plain_name(level.id)}-{level.key[:12]}"
        / (
            f"{plain_name(spec.name)}__{plain_name(spec.version)}__{spec.job_key[:16]}__{_trials_sha(ids)[:12]}"
            f"{seeded}.json"
        )
    )


def _load_cell(path: Path) -> Cell | None:
    try:
        d = json.loads(path.read_text())
        return Cell(**{**d, "cached": True})
    except (OSError, json.JSONDecodeError, TypeError):
        return None  # missing or damaged: recompute


def scored_job(spec: Any, dataset: Any, trial_id: str,
               parent_pid: int | None = None) -> tuple[str, str, str, Any, float, str | None]:  # fmt: skip
    """One harness job (:func:`imubench.harness.run_job`) scored where it ran: ``(estimator key, dataset
    sha256, trial, QAD (T, S) in degrees or None, compute seconds, error or None)``. Only the errors travel
    back, and the scoring runs in parallel with the other jobs instead of in the main process. The harness's
    whole-trial causality check ran on the clean jobs of the same estimator; it is not repeated per level
    (it would double the study's cost)."""
    from imubench import harness, metrics

    out = harness.run_job(spec, dataset, trial_id, causality=False, parent_pid=parent_pid)
    if out.error is not None:
        return out.key, out.dataset_sha256, trial_id, None, 0.0, out.error
    ref = np.asarray(dataset.trial(trial_id).quat, np.float64)  # a perturbed view keeps the references
    err = metrics.qad(np.asarray(out.q, np.float64), ref, degrees=True)
    return out.key, out.dataset_sha256, trial_id, err, out.compute_s, None


class _CellScore:
    """Pools one cell's per-trial QAD arrays as they arrive (any order), with :class:`metrics.PooledStats`."""

    def __init__(self, spec: Any, ds: Any, level: Level, ids: Sequence[str]):
        from imubench import metrics

        self.spec, self.ds, self.level, self.ids = spec, ds, level, list(ids)
        self.errors: dict[str, Any] = {}
        self.failed: list[tuple[str, str]] = []
        self.compute_s = 0.0
        self._pooled = metrics.PooledStats

    def add(self, trial: str, err: Any, compute_s: float, error: str | None) -> None:
        if error is not None:
            self.failed.append((trial, error))
        else:
            self.errors[trial] = err
            self.compute_s += compute_s

    @property
    def complete(self) -> bool:
        return len(self.errors) + len(self.failed) == len(self.ids)

    def cell(self) -> Cell:
        spec, n = self.spec, len(self.ids)
        base = {"estimator": spec.name, "version": spec.version, "family": spec.family, "dataset": self.ds.name,
                "level": self.level.id, "kind": self.level.kind, "strength": self.level.strength, "n_trials": n,
                "compute_s": float(self.compute_s)}  # fmt: skip
        if self.failed:
            tid, msg = self.failed[0]
            return Cell(**base, qad_mean_deg=None, qad_std_deg=None,
                        error=f"{len(self.failed)} of {n} trial(s) failed, e.g. {tid}: {msg}")  # fmt: skip
        pooled = self._pooled(n_segments=len(self.ds.segments))
        for tid in self.ids:  # split order, so the pooled figures do not depend on arrival order
            pooled.add(self.errors[tid])
        per_trial = {tid: float(np.nanmean(self.errors[tid])) for tid in self.ids}
        return Cell(**base, qad_mean_deg=float(pooled.mean), qad_std_deg=float(pooled.std),
                    per_trial_qad_mean_deg=per_trial)  # fmt: skip


@dataclass
class RobustnessStudy:
    """The cells of a study plus what it ran on; tables via :meth:`format`, JSON via :meth:`to_dict`."""

    cells: list[Cell]
    levels: list[Level]
    datasets: list[dict[str, Any]]
    estimators: list[str]
    seed: int
    split: str
    n_trials: dict[str, int]
    wall_s: float = 0.0
    n_jobs: int = 0
    n_jobs_computed: int = 0
    n_cells_cached: int = 0
    failures: list[str] = field(default_factory=list)

    def cell(self, dataset: str, estimator: str, level: str) -> Cell | None:
        for c in self.cells:
            if (c.dataset, c.estimator, c.level) == (dataset, estimator, level):
                return c
        return None

    def dataset_names(self) -> list[str]:
        return [d["name"] for d in self.datasets]

    def summary(self, dataset: str) -> list[dict[str, Any]]:
        """Per estimator (degrees): ``clean_qad_deg``; per kind the mean QAD increase over its levels
        (``<kind>_increase_deg``); over every level of the graded kinds the mean increase
        (``mean_increase_deg``) and the mean QAD itself (``graded_qad_deg``, what a user gets when things go
        wrong). Sorted by ``graded_qad_deg`` (failures last): a large clean error leaves little room to
        grow, so the increase alone would rank a poor estimator first."""
        rows = []
        for name in self.estimators:
            clean = self.cell(dataset, name, "clean")
            if clean is None:
                continue
            row: dict[str, Any] = {"estimator": name, "family": clean.family, "clean_qad_deg": clean.qad_mean_deg}
            graded: list[float | None] = []
            for kind in KINDS:
                ds_ = [self._delta(dataset, name, lv.id, clean) for lv in self.levels if lv.kind == kind]
                graded += ds_ if kind in GRADED_KINDS else []
                row[f"{kind}_increase_deg"] = _mean(ds_)
            row["mean_increase_deg"] = _mean(graded)
            row["graded_qad_deg"] = (None if row["mean_increase_deg"] is None or clean.qad_mean_deg is None
                                     else clean.qad_mean_deg + row["mean_increase_deg"])  # fmt: skip
            rows.append(row)
        return sorted(rows, key=rank_key)

    def _delta(self, dataset: str, name: str, level: str, clean: Cell) -> float | None:
        c = self.cell(dataset, name, level)
        if c is None or c.qad_mean_deg is None or clean.qad_mean_deg is None:
            return None
        return c.qad_mean_deg - clean.qad_mean_deg

    def unaffected(self, dataset: str, kind: str) -> list[str]:
        """Estimators whose score did not change at any level of ``kind`` (e.g. IMU-only filters under
        magnetic disturbances): immune by construction, so left out of :meth:`most_robust`."""
        out = []
        for name in self.estimators:
            clean = self.cell(dataset, name, "clean")
            deltas = [self._delta(dataset, name, lv.id, clean) if clean else None
                      for lv in self.levels if lv.kind == kind]  # fmt: skip
            if deltas and all(d is not None and abs(d) < 1e-9 for d in deltas):
                out.append(name)
        return out

    def most_robust(self, dataset: str) -> dict[str, dict[str, tuple[str, float]]]:
        """Per kind (and ``overall``, over the graded kinds): ``best`` = the lowest mean QAD over the kind's
        levels, ``least_hurt`` = the smallest mean increase among the estimators the kind affects. Each is
        ``(estimator, degrees)``."""
        out: dict[str, dict[str, tuple[str, float]]] = {}
        rows = self.summary(dataset)
        for kind in [*KINDS, "overall"]:
            key = "mean_increase_deg" if kind == "overall" else f"{kind}_increase_deg"
            skip = set() if kind == "overall" else set(self.unaffected(dataset, kind))
            ok = [r for r in rows if r.get(key) is not None and r["clean_qad_deg"] is not None]
            if not ok:
                continue
            best = min(ok, key=lambda r: (r["clean_qad_deg"] + r[key], r["estimator"]))
            out[kind] = {"best": (best["estimator"], float(best["clean_qad_deg"] + best[key]))}
            hurt = [r for r in ok if r["estimator"] not in skip]
            if hurt:
                least = min(hurt, key=lambda r: (r[key], r["estimator"]))
                out[kind]["least_hurt"] = (least["estimator"], float(least[key]))
        return out

    def format_table(self, dataset: str) -> str:
        """Markdown: pooled QAD mean (°) per estimator and level, then the mean increase."""
        from tabulate import tabulate

        heads = ["estimator"] + [_level_header(lv) for lv in self.levels] + ["graded mean", "mean Δ graded"]
        summ = {r["estimator"]: r for r in self.summary(dataset)}
        body = []
        for name in [r["estimator"] for r in self.summary(dataset)]:
            line = [name]
            for lv in self.levels:
                c = self.cell(dataset, name, lv.id)
                line.append("—" if c is None else "fail" if c.qad_mean_deg is None else f"{c.qad_mean_deg:.2f}")
            line += [
                number_cell(summ[name]["graded_qad_deg"]),
                number_cell(summ[name]["mean_increase_deg"], signed=True),
            ]
            body.append(line)
        return tabulate(body, headers=heads, tablefmt="github", disable_numparse=True)

    def format_summary(self, dataset: str) -> str:
        """Markdown: per estimator the clean QAD and the mean QAD increase per perturbation kind (°)."""
        from tabulate import tabulate

        heads = ["estimator", "family", "clean QAD (°)", *(f"Δ {v} (°)" for v in KINDS.values()),
                 "mean Δ graded (°)", "graded mean QAD (°)"]  # fmt: skip
        body = [
            [
                r["estimator"],
                r["family"],
                number_cell(r["clean_qad_deg"]),
                *(number_cell(r[f"{k}_increase_deg"], signed=True) for k in KINDS),
                number_cell(r["mean_increase_deg"], signed=True),
                number_cell(r["graded_qad_deg"]),
            ]
            for r in self.summary(dataset)
        ]
        return tabulate(body, headers=heads, tablefmt="github", disable_numparse=True)

    def format(self) -> str:
        """Everything printed by ``imubench study robustness``: per dataset the level table and the summary."""
        parts = []
        for d in self.datasets:
            name = d["name"]
            mr = self.most_robust(name)
            best = "; ".join(f"{KINDS.get(k, k)}: {v['best'][0]} ({v['best'][1]:.2f}°)" for k, v in mr.items())
            least = "; ".join(f"{KINDS.get(k, k)}: {v['least_hurt'][0]} ({v['least_hurt'][1]:+.2f}°)"
                              for k, v in mr.items() if "least_hurt" in v)  # fmt: skip
            immune = "; ".join(f"{KINDS[k]}: {', '.join(u)}" for k in KINDS if (u := self.unaffected(name, k)))
            parts.append(f"## {name} `{d['sha256'][:12]}` — {self.split} split, {self.n_trials[name]} trials, "
                         f"seed {self.seed}\n\nQAD mean (°) at each level:\n\n{self.format_table(name)}\n\n"
                         f"Mean QAD increase over each kind's levels:\n\n{self.format_summary(name)}\n\n"
                         f"Lowest mean QAD under each kind (overall = over the graded kinds "
                         f"{', '.join(GRADED_KINDS)}): {best}\n\nSmallest mean increase (among the estimators "
                         f"a kind affects): {least}"
                         + (f"\n\nUnaffected (same score at every level): {immune}" if immune else ""))  # fmt: skip
        parts.append(f"{len(self.cells)} cells ({self.n_cells_cached} from the study cache); "
                     f"{self.n_jobs_computed} of {self.n_jobs} jobs computed; {self.wall_s:.1f} s")  # fmt: skip
        if self.failures:
            parts.append(f"{len(self.failures)} FAILURE(S):\n" + "\n".join(f"  - {f}" for f in self.failures))
        return "\n\n".join(parts)

    def to_dict(self) -> dict[str, Any]:
        return {"study": "robustness", "suite_version": __version__, "seed": self.seed, "split": self.split,
                "n_trials": self.n_trials, "datasets": self.datasets, "estimators": self.estimators,
                "levels": [lv.describe() for lv in self.levels], "wall_s": self.wall_s, "n_jobs": self.n_jobs,
                "n_jobs_computed": self.n_jobs_computed, "n_cells_cached": self.n_cells_cached,
                "failures": self.failures,
                "summary": {d: self.summary(d) for d in self.dataset_names()},
                "cells": [asdict(c) for c in self.cells]}  # fmt: skip

    def save(self, out_dir: str | Path) -> list[Path]:
        """Write ``robustness.json``, ``robustness.md`` and one degradation plot per dataset into ``out_dir``."""
        from imubench.io import atomic_write_text
        from imubench.studies.plots import save_degradation

        out = Path(out_dir)
        paths = [
            atomic_write_json(out / "robustness.json", jsonable(self.to_dict())),
            atomic_write_text(out / "robustness.md", "# Robustness study\n\n" + self.format() + "\n"),
        ]
        paths += [
            save_degradation(self, name, out / f"robustness-{plain_name(name)}.png") for name in self.dataset_names()
        ]
        return paths


def _level_header(lv: Level) -> str:
    if lv.is_clean or lv.kind == "mag-off":
        return lv.id
    return f"{KINDS.get(lv.kind, lv.kind)} {lv.strength:g}"


def rank_key(row: dict[str, Any]) -> tuple[bool, float, str]:
    """Sort key of a summary row: by ``graded_qad_deg``, failures (``None``) last, then by name."""
    return (row["graded_qad_deg"] is None, row["graded_qad_deg"] or 0.0, row["estimator"])


def _mean(values: list[float | None]) -> float | None:
    """Mean of ``values``; None when empty or when any is None (a failed cell)."""
    return None if not values or any(v is None for v in values) else float(np.mean(values))  # type: ignore[arg-type]


def run_robustness(
    estimators: Sequence[str] | None = None,
    datasets: Sequence[Any] | None = None,
    levels: Sequence[Level] | None = None,
    seed: int = 0,
    split: str = "test",
    trials: int | None = None,
    scale: Any = None,
    jobs: int | None = None,
    backend: str = "local",
    scheduler: Any = None,
    progress: bool = True,
    cache: bool = True,
) -> RobustnessStudy:
    """Run the robustness study; returns the cells (nothing is written but the caches; see :meth:`save`).

    ``estimators``: names and/or families (default: every registered one but ``user``); ``datasets``: names
    or Dataset objects (default both synthetic ones, at ``scale``); ``levels``: default
    :func:`~imubench.studies.perturb.default_levels` (the clean level is added first when missing, since
    every increase is measured from it); ``trials``: only the first ``n`` trials of ``split``; ``jobs``: local
    worker processes (default: the available cores). A failing estimator becomes a failed cell and a line in
    ``failures``; the other cells go on.
    """
    from imubench import harness
    from imubench.data.catalog import open_dataset
    from imubench.paper import DEFAULT_DATASETS

    t0 = time.perf_counter()
    if trials is not None and trials < 1:  # before any dataset is opened (or generated)
        raise InputError(f"--trials must be a positive count of trials, got {trials}")
    names = select_estimators(estimators)
    if not names:
        raise RuntimeError("no estimators are registered (is the 'baselines' package installed?)")
    jobs = harness.default_jobs(jobs)
    dsets = [open_dataset(d, scale=scale) for d in (datasets or DEFAULT_DATASETS)]
    lvls = list(levels) if levels else default_levels()
    if not any(lv.is_clean for lv in lvls):
        lvls.insert(0, Level("clean", 0.0, ""))
    if len({lv.id for lv in lvls}) != len(lvls):
        raise InputError(f"levels must have distinct ids, got {[lv.id for lv in lvls]}")
    specs, unbuildable = [], []
    for n in names:
        try:
            specs.append(harness.resolve_estimator(n))
        except Exception as err:  # noqa: BLE001 - e.g. a peer whose optional package is missing
            unbuildable.append(f"{n}: cannot be built: {type(err).__name__}: {err}")
    client, own_client = scheduler, False
    if backend == "dask" and isinstance(scheduler, str):
        from distributed import Client

        client, own_client = Client(scheduler), True
    study = RobustnessStudy([], lvls, [], [s.name for s in specs], int(seed), split, {}, failures=unbuildable)
    stats = harness.JobStats()
    options = harness.RunOptions(backend, jobs, client)
    try:
        for ds in dsets:
            _run_dataset(study, ds, specs, split, trials, options, progress, cache, stats)
    finally:
        if own_client:
            client.close()
    rank = {lv.id: i for i, lv in enumerate(lvls)}
    study.cells.sort(key=lambda c: (study.dataset_names().index(c.dataset), rank[c.level], c.estimator))
    study.n_jobs, study.n_jobs_computed = stats.n_jobs, stats.n_computed
    study.n_cells_cached = sum(c.cached for c in study.cells)
    study.wall_s = time.perf_counter() - t0
    return study


def _run_dataset(
    study: RobustnessStudy,
    ds: Any,
    specs: list[Any],
    split: str,
    trials: int | None,
    options: Any,
    progress: bool,
    cache: bool,
    stats: Any,
) -> None:
    from tqdm.auto import tqdm

    from imubench import harness, metrics

    ids = ds.split(split)[:trials] if trials else ds.split(split)
    study.datasets.append(ds.describe())
    study.n_trials[ds.name] = len(ids)
    ok = []
    for spec in specs:
        try:
            # the stream check on clean data (cached with the jobs)
            harness.probe(spec, ds, split, stream_check=True, cache=cache)
            ok.append(spec)
        except Exception as err:  # noqa: BLE001 - one estimator's failure must not stop the study
            study.failures.append(f"{spec.name} on {ds.name}: stream check failed: {type(err).__name__}: {err}")
    todo: dict[tuple[str, str], _CellScore] = {}
    for level in study.levels:
        for spec in ok:
            cell = _load_cell(_cell_path(spec, ds, level, ids, study.seed)) if cache else None
            if cell is not None:
                study.cells.append(cell)
            else:
                todo[(spec.key, level.id)] = _CellScore(spec, ds, level, ids)

    def finish(score: _CellScore) -> None:
        cell = score.cell()
        if cell.error is None:
            if cache:
                atomic_write_json(_cell_path(score.spec, ds, score.level, ids, study.seed), jsonable(asdict(cell)))
        else:
            study.failures.append(f"{score.spec.name} on {ds.name} at {score.level.id}: {cell.error}")
        study.cells.append(cell)

    # The clean level is the dataset itself: its jobs go through the harness's job cache (shared with
    # evaluate and run-baselines) and are scored here.
    clean = [sc for (_, lv), sc in todo.items() if lv == "clean"]
    for i in range(0, len(clean), CLEAN_BATCH):  # the harness holds a batch's predictions (~35 MB each) in memory
        batch = clean[i : i + CLEAN_BATCH]
        calls = [(sc.spec, ds, tid) for tid in ids for sc in batch]
        done = harness.run_jobs(calls, options=options, progress=progress, cache=cache, stats=stats)
        for sc in batch:
            for tid in ids:
                out = done[(sc.spec.key, ds.sha256, tid)]
                err = None if out.error else metrics.qad(np.asarray(out.q, np.float64), ds.trial(tid).quat, True)
                sc.add(tid, err, out.compute_s, out.error)
            finish(sc)
        del done
    # Perturbed levels: one stream of scored jobs, trial-major within a level so the estimators of one trial
    # run back to back on a worker and share its rollout; each cell is written as soon as it is complete.
    views = {lv.id: PerturbedDataset(ds, lv, study.seed, split) for lv in study.levels if not lv.is_clean}
    pending = {(sc.spec.key, views[lv].sha256): sc for (_, lv), sc in todo.items() if lv != "clean"}
    calls = [(sc.spec, views[lv.id], tid) for lv in study.levels if not lv.is_clean
             for tid in ids for sc in todo.values() if sc.level.id == lv.id]  # fmt: skip
    stats.n_jobs += len(calls)
    stats.n_computed += len(calls)
    if not calls:
        return
    it = harness.run_calls(scored_job, calls, options=options)
    with tqdm(total=len(calls), disable=not progress, desc=f"perturbed jobs on {ds.name}", unit="job",
              leave=False, file=sys.stderr) as bar:  # fmt: skip
        for key, sha, tid, err, compute_s, error in it:
            sc = pending[(key, sha)]
            sc.add(tid, err, compute_s, error)
            if sc.complete:
                finish(pending.pop((key, sha)))
            bar.update(1)
