"""The suite: every baseline on each dataset, scored, written to the leaderboard and rendered.

This sits above both the harness (which runs and scores estimators) and the leaderboard (which stores and
renders entries), so neither imports the other: data -> env -> estimator -> harness/results -> leaderboard
-> suite.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from imubench import leaderboard
from imubench.data.catalog import open_dataset
from imubench.errors import ImubenchError
from imubench.estimators import list_estimators
from imubench.harness import JobFailure, resolve_estimator, run_pairs
from imubench.paper import DATASET_FOR
from imubench.results import Result

#: The datasets ``run-baselines`` covers by default: the simulated twins of the paper's two datasets.
DEFAULT_DATASETS = tuple(DATASET_FOR.values())


@dataclass
class RunReport:
    """Outcome of :func:`run_baselines`: results, failures, job counts and the files written."""

    results: list[Result]
    failures: list[JobFailure]
    n_jobs: int
    n_computed: int
    n_cached: int
    wall_s: float
    entries: list[Path] = field(default_factory=list)
    leaderboard_md: Path | None = None
    table: str = ""

    @property
    def ok(self) -> bool:
        return not self.failures

    def format(self) -> str:
        """The printed report: the leaderboard table, job counts, and every failure."""
        lines = [self.table, "",
                 f"{len(self.results)} result(s); jobs: {self.n_jobs} total, {self.n_computed} computed, "
                 f"{self.n_cached} reused from cache; {self.wall_s:.1f} s"]  # fmt: skip
        if self.leaderboard_md:
            lines.append(f"rendered {self.leaderboard_md}")
        if self.failures:
            lines.append(f"{len(self.failures)} FAILURE(S):")
            lines += [f"  - {f.describe()}" for f in self.failures]
        return "\n".join(lines)


def baseline_names(families: Sequence[str] = ("classical",)) -> list[str]:
    """Registered estimators of ``families`` (sorted): the baseline suite."""
    return [i.name for i in list_estimators() if i.family in families]


def run_baselines(
    datasets: Sequence[Any] | None = None,
    scale: Any = None,
    estimators: Sequence[str] | None = None,
    jobs: int = 1,
    progress: bool = True,
    backend: str = "local",
    scheduler: Any = None,
    split: str = "test",
    leaderboard_dir: str | os.PathLike[str] | None = None,
    cache: bool = True,
) -> RunReport:
    """Every baseline (family ``classical``) on ``split`` of each dataset; entries written, table rendered.

    ``datasets``: names (generated on first use at ``scale``) or Dataset objects; default both synthetic
    datasets. Jobs are cached (see module docs), so an interrupted run resumes. Failures are collected in
    the report (``report.ok`` is False), never raised, so the other jobs go on.
    """
    t0 = time.perf_counter()
    dsets = [open_dataset(d, scale=scale) for d in (datasets or DEFAULT_DATASETS)]
    names = list(estimators) if estimators is not None else baseline_names()
    if not names:
        raise ImubenchError("no baseline estimators are registered (is the 'baselines' package installed?)")
    specs = [resolve_estimator(n) for n in names]
    pairs = [(s, d) for d in dsets for s in specs]
    results, failures, stats = run_pairs(pairs, split, jobs, backend, scheduler, True, progress, cache, None,
                                    strict=False)  # fmt: skip
    lb_dir = leaderboard.leaderboard_dir(leaderboard_dir)
    entries = [leaderboard.write_entry(r, kind="baseline", overwrite=True, directory=lb_dir) for r in results]
    md = leaderboard.write_markdown(directory=lb_dir)
    table = leaderboard.format_table(leaderboard.load_rows(directory=lb_dir,
                                                           datasets=sorted({d.name for d in dsets})))  # fmt: skip
    return RunReport(results, failures, stats.n_jobs, stats.n_computed, stats.n_cached,
                     time.perf_counter() - t0, entries, md, table)  # fmt: skip
