"""The suite: every baseline on each dataset, scored, written to the leaderboard and rendered.

This sits above both the harness (which runs and scores estimators) and the leaderboard (which stores and
renders entries), so neither imports the other: data -> env -> estimator -> harness/results -> leaderboard
-> suite.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from imubench import leaderboard
from imubench.data.catalog import DATASETS, open_dataset
from imubench.data.release import FIXED_SECTION, FRESH_SECTION, FRESH_SEEDS, check_section
from imubench.errors import ImubenchError, InputError
from imubench.estimators import list_estimators
from imubench.harness import JobFailure, RunOptions, default_jobs, resolve_estimator, run_pairs
from imubench.harness.evaluation import check_job_timeout
from imubench.paper import DEFAULT_DATASETS
from imubench.results import Result


@dataclass
class RunReport:
    """Outcome of :func:`run_baselines`: results, failures, job counts, the files written, time per phase."""

    results: list[Result]
    failures: list[JobFailure]
    n_jobs: int
    n_computed: int
    n_cached: int
    wall_s: float
    entries: list[Path] = field(default_factory=list)
    leaderboard_md: Path | None = None
    table: str = ""
    phases: dict[str, float] = field(default_factory=dict)
    workers: int = 1

    @property
    def ok(self) -> bool:
        return not self.failures

    def format(self) -> str:
        """The printed report: the leaderboard table, job counts, time per phase, and every failure."""
        lines = [self.table, "",
                 f"{len(self.results)} result(s); jobs: {self.n_jobs} total, {self.n_computed} computed, "
                 f"{self.n_cached} reused from cache; {self.wall_s:.1f} s on {self.workers} worker(s)"]  # fmt: skip
        if self.phases:
            lines.append("time per phase: " + ", ".join(f"{k} {v:.1f} s" for k, v in self.phases.items()))
        if self.leaderboard_md:
            lines.append(f"rendered {self.leaderboard_md}")
        if self.failures:
            lines.append(f"{len(self.failures)} FAILURE(S):")
            lines += [f"  - {f.describe()}" for f in self.failures]
        return "\n".join(lines)


def baseline_names(families: Sequence[str] | None = None) -> list[str]:
    """The baseline suite (sorted): every registered estimator flagged ``baseline`` (by default the families
    in :data:`imubench.estimators.BASELINE_FAMILIES`), or every estimator of ``families``."""
    return [i.name for i in list_estimators() if (i.baseline if families is None else i.family in families)]


def run_baselines(
    datasets: Sequence[Any] | None = None,
    scale: Any = None,
    estimators: Sequence[str] | None = None,
    jobs: int | None = None,
    progress: bool = True,
    backend: str = "local",
    scheduler: Any = None,
    split: str = "test",
    leaderboard_dir: str | os.PathLike[str] | None = None,
    cache: bool = True,
    reference: bool = False,
    job_timeout: float | None = None,
    section: str = FIXED_SECTION,
) -> RunReport:
    """Every baseline (:func:`baseline_names`) on ``split`` of each dataset; entries written, table rendered.

    ``datasets``: names (generated on first use at ``scale``, with progress) or Dataset objects; default both
    synthetic datasets. ``jobs``: worker processes (default: the available cores; the results do not depend
    on it). Entries go to the local board (``leaderboard_dir`` or :func:`imubench.leaderboard.leaderboard_dir`);
    ``reference=True`` is the maintainer's regeneration of the committed reference board (a checkout's
    ``leaderboard/``): it refuses a dataset that does not match its release fingerprint. Jobs are cached
    (see :mod:`imubench.harness`), so an interrupted run resumes. Failures are collected in the report
    (``report.ok`` is False), never raised, so the other jobs go on; ``job_timeout`` (seconds per trial) turns
    a hanging estimator into such a failure. ``report.phases``: wall time per phase (s).

    ``section=FRESH_SECTION`` ("fresh-subjects") runs the same baselines, as trained and tuned on seed 0, on the
    test split of each synthetic dataset's seeds :data:`~imubench.data.release.FRESH_SEEDS` (new simulated people
    and motions; only their test split is generated, on first use): entries of those releases, pooled on the board.
    """
    from imubench.data.release import check_release

    t0 = time.perf_counter()
    phases: dict[str, float] = {}
    n_workers = default_jobs(jobs)
    if reference:
        leaderboard_dir = leaderboard.require_reference_dir("regenerates")
    names = list(estimators) if estimators is not None else baseline_names()
    if not names:
        raise ImubenchError("no baseline estimators are registered (is the 'baselines' package installed?)")
    specs = [resolve_estimator(n) for n in names]
    if check_section(section) == FRESH_SECTION and split != "test":
        raise InputError(f"the {FRESH_SECTION} section holds the test split only, got split {split!r}")
    if section == FRESH_SECTION:
        dsets = fresh_datasets(datasets or DEFAULT_DATASETS, scale, n_workers, progress)
    else:
        dsets = [open_dataset(d, scale=scale, progress=progress, split=split, jobs=n_workers)
                 for d in (datasets or DEFAULT_DATASETS)]  # fmt: skip
    phases["datasets"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    for d in dsets:
        check = check_release(d, progress=progress)
        if progress:
            print(check.describe(), file=sys.stderr)
        if reference and not check.ok:
            raise ImubenchError(f"refusing to write the reference board from {d.path}: {check.describe()}")
    phases["release check"] = time.perf_counter() - t1
    pairs = [(s, d) for d in dsets for s in specs if _runs_on(s, d, progress)]
    results, failures, stats = run_pairs(
        pairs,
        split,
        options=RunOptions(backend, n_workers, scheduler, job_timeout=check_job_timeout(job_timeout)),
        stream_check=True,
        progress=progress,
        cache=cache,
        out_dir=None,
        strict=False,
        phases=phases,
    )
    t2 = time.perf_counter()
    lb_dir = leaderboard.leaderboard_dir(leaderboard_dir)
    # A user's own estimator run beside the baselines is computed alike but is not a baseline: its source says so.
    entries = [leaderboard.write_entry(r, kind="user" if r.estimator.get("family") == "user" else "baseline",
                                       overwrite=True, directory=lb_dir) for r in results]  # fmt: skip
    if reference:  # the regenerated rows replace the ones they supersede (e.g. an older entry layout)
        leaderboard.prune_superseded(entries, directory=lb_dir)
    md = leaderboard.write_markdown(directory=lb_dir)
    shown = sorted({d.name for d in dsets})
    if section == FRESH_SECTION:
        from imubench.leaderboard.fresh import boards_of, fixed_index, fresh_markdown

        fixed = fixed_index(leaderboard.load_rows(directory=lb_dir, datasets=shown))
        table = fresh_markdown(boards_of(lb_dir), shown, fixed) or "(no fresh-subject rows)"
    else:
        table = leaderboard.format_table(leaderboard.load_rows(directory=lb_dir, datasets=shown))
    phases["leaderboard"] = time.perf_counter() - t2
    return RunReport(results, failures, stats.n_jobs, stats.n_computed, stats.n_cached,
                     time.perf_counter() - t0, entries, md, table, phases, n_workers)  # fmt: skip


def _runs_on(spec: Any, dataset: Any, say: bool) -> bool:
    """Whether a baseline runs on ``dataset``: a learned one needs weights for it (``has_weights_for``)."""
    has = getattr(spec.build(), "has_weights_for", None)
    if has is None or has(dataset.name):
        return True
    if say:
        print(
            f"skipping {spec.name} on {dataset.name}: no weights for it (train them with `imubench train "
            f"{spec.name} --dataset {dataset.name}`)",
            file=sys.stderr,
        )
    return False


def fresh_datasets(names: Sequence[Any], scale: Any, jobs: int, progress: bool) -> list[Any]:
    """The test-split files of every fresh-subject seed of each synthetic dataset in ``names`` (generated on first
    use with ``jobs`` workers; a whole file of that seed is used when present)."""
    out = []
    for name in names:
        if not isinstance(name, str) or DATASETS.get(name) is None or DATASETS[name].kind != "synthetic":
            raise InputError(f"the {FRESH_SECTION} section draws new subjects from the simulator: pass synthetic "
                             f"dataset names ({', '.join(n for n, d in DATASETS.items() if d.kind == 'synthetic')}), "
                             f"got {name!r}")  # fmt: skip
        out += [open_dataset(name, scale=scale, seed=seed, progress=progress, split="test", jobs=jobs)
                for seed in FRESH_SEEDS]  # fmt: skip
    return out
