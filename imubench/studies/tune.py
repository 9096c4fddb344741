"""Trial-agnostic grid tuning: one parameter set for a whole split (BROAD's TAGP idea).

For every point of a grid, the estimator runs on every trial of a non-test split; the score of a point is
the mean over trials of the per-trial total RMSE (RMS over the trial's motion mask, all segments pooled,
degrees). The point with the lowest score wins. Tuning on ``test`` is refused unless ``test`` is the
dataset's only split (BROAD), and then the result carries a label saying so, as BROAD's TAGP does.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from imubench.errors import InputError

METRICS = ("total_rmse_deg", "heading_rmse_deg", "inclination_rmse_deg")
TEST_LABEL = "tuned on test: the dataset has no other split (BROAD TAGP); not an unbiased test score"


@dataclass
class TuneResult:
    """Every grid point's mean per-trial errors (``table``, best first) and the chosen parameter set."""

    estimator: str
    dataset: str
    split: str
    grid: dict[str, list[float]]
    table: pd.DataFrame
    best_params: dict[str, float]
    best_score: float
    label: str = ""
    per_trial: pd.DataFrame = field(default_factory=pd.DataFrame)

    @property
    def tuned_on_test(self) -> bool:
        return self.split == "test"

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (the CLI's ``--format json``)."""
        return {
            "estimator": self.estimator, "dataset": self.dataset, "split": self.split, "grid": self.grid,
            "best_params": self.best_params, "best_score_deg": self.best_score, "label": self.label,
            "table": self.table.to_dict(orient="records"),
        }  # fmt: skip

    as_dict = to_dict  # deprecated name (one verb for records: to_dict)


def parse_grid(specs: str | Sequence[str]) -> dict[str, list[float]]:
    """Parse ``name=start:stop:n`` (``n`` linearly spaced values, ends included) or ``name=v1,v2,...``.

    ``specs`` is one string or several (e.g. repeated ``--grid`` options); names must not repeat.
    """
    items = [specs] if isinstance(specs, str) else list(specs)
    grid: dict[str, list[float]] = {}
    for spec in items:
        name, sep, values = spec.partition("=")
        name = name.strip()
        if not sep or not name.isidentifier():
            raise InputError(f"grid entry {spec!r} must look like name=start:stop:n or name=v1,v2")
        if name in grid:
            raise InputError(f"grid parameter {name!r} is given twice")
        try:
            if ":" in values:
                parts = values.split(":")
                if len(parts) != 3:
                    raise InputError
                start, stop, n = float(parts[0]), float(parts[1]), int(parts[2])
                if n < 1 or (n == 1 and start != stop):
                    raise InputError
                vals = np.linspace(start, stop, n)
            else:
                vals = np.array([float(v) for v in values.split(",") if v.strip()])
        except ValueError:
            raise InputError(
                f"grid entry {spec!r}: expected name=start:stop:n (n >= 1 integer) or name=v1,v2,..."
            ) from None
        if vals.size == 0 or not np.all(np.isfinite(vals)):
            raise InputError(f"grid entry {spec!r} gives no finite values")
        grid[name] = [round(float(v), 12) for v in vals]
    return grid


def _dataset(dataset: Any, scale: Any = None) -> Any:
    from imubench.data.catalog import open_dataset

    return open_dataset(dataset, scale=scale)


def trial_errors(q_est: Any, q_ref: Any, mask: Any | None) -> dict[str, float]:
    """Per-trial RMSE (deg) of total / heading / inclination over ``mask``, segments pooled; ``(T, S, 4)``."""
    from imubench.metrics import heading_inclination, rms

    parts = heading_inclination(q_est, q_ref, degrees=True)
    m = None if mask is None else np.asarray(mask, dtype=bool)[:, None]
    return {k: float(rms(p, m)) for k, p in zip(METRICS, parts, strict=True)}


def evaluate_split(estimator: str, params: Mapping[str, Any], dataset: Any, split: str,
                   trials: list[Any] | None = None) -> pd.DataFrame:  # fmt: skip
    """Run ``estimator`` with ``params`` on every trial of ``split``; one row per trial (``METRICS`` in deg)."""
    from imubench.estimators import TrialSpec, make_estimator, run_trial

    ds = _dataset(dataset)
    rows = []
    for tr in trials if trials is not None else ds.trials(split):
        est = make_estimator(estimator, **dict(params))
        spec = TrialSpec(tuple(tr.segments), float(tr.fs), ds.name)
        q = run_trial(est, tr.acc, tr.gyr, tr.mag, tr.dt(), spec)
        rows.append({"trial": tr.id, **trial_errors(q, tr.quat, tr.mask)})
    return pd.DataFrame(rows, columns=["trial", *METRICS])


def _point(estimator: str, params: dict[str, float], dataset: Any, split: str,
           trials: list[Any] | None) -> pd.DataFrame:  # fmt: skip
    df = evaluate_split(estimator, params, dataset, split, trials)
    for k, v in params.items():
        df[k] = v
    return df


def tune(estimator: str, dataset: Any, split: str, grid: Mapping[str, Sequence[float]], jobs: int = 1,
         scale: Any = None) -> TuneResult:  # fmt: skip
    """Grid-search one parameter set minimising the mean per-trial total RMSE over ``split``.

    ``dataset`` is a :class:`~imubench.data.dataset.Dataset` or a name. ``grid`` maps constructor keywords
    to values (see :func:`parse_grid`). ``jobs > 1`` evaluates grid points in parallel processes.
    Raises ``ValueError`` for an unknown split, an empty grid, or ``split="test"`` when other splits exist.
    """
    from imubench.estimators import estimator_info

    info = estimator_info(estimator)
    # The grid is checked before the dataset is opened (which may generate it: minutes at full scale).
    if not grid or any(len(v) == 0 for v in grid.values()):
        raise InputError("grid must name at least one parameter with at least one value")
    known = info.default_params()
    unknown = [k for k in grid if k not in known]
    if unknown:
        raise InputError(f"estimator {estimator!r} has no parameter(s) {unknown}; parameters: {sorted(known)}")
    ds = _dataset(dataset, scale)
    splits = dict(ds.splits)
    if split not in splits:
        raise InputError(f"dataset {ds.name!r} has no split {split!r}; splits: {sorted(splits)}")
    label = ""
    if split == "test":
        if set(splits) != {"test"}:
            others = sorted(s for s in splits if s != "test")
            raise InputError(
                f"refusing to tune on 'test' of {ds.name!r}: tune on {others} instead (no tuning on test trials)"
            )
        label = TEST_LABEL
    names = list(grid)
    points = [dict(zip(names, map(float, combo), strict=True)) for combo in itertools.product(*grid.values())]

    if jobs > 1 and len(points) > 1:
        from joblib import Parallel, delayed

        frames = Parallel(n_jobs=jobs)(delayed(_point)(estimator, p, ds, split, None) for p in points)
    else:
        trials = list(ds.trials(split))  # read once, reuse for every grid point
        frames = [_point(estimator, p, ds, split, trials) for p in points]
    per_trial = pd.concat(frames, ignore_index=True)
    table = (
        per_trial.groupby(names, sort=False)[list(METRICS)].mean().reset_index()
        .rename(columns={m: f"mean_{m}" for m in METRICS})
    )  # fmt: skip
    table["n_trials"] = len(splits[split])
    table = table.sort_values("mean_total_rmse_deg", kind="stable").reset_index(drop=True)
    best = table.iloc[0]
    score = float(best["mean_total_rmse_deg"])
    if not math.isfinite(score):
        raise InputError(f"every grid point of {estimator!r} gave a non-finite error on {ds.name}:{split}")
    return TuneResult(
        estimator=estimator, dataset=ds.name, split=split, grid={k: list(map(float, v)) for k, v in grid.items()},
        table=table, best_params={k: float(best[k]) for k in names}, best_score=score, label=label,
        per_trial=per_trial,
    )  # fmt: skip


def format_result(result: TuneResult, top: int | None = 20) -> str:
    """Markdown table of the grid (best ``top`` rows) with the chosen parameters and the label."""
    shown = result.table if top is None else result.table.head(top)
    # The trial count is one number for the whole grid: said once in the heading, not as a float column (the
    # table's floats are printed to 4 places, and a shared row array would print 20 as 20.0000).
    n_trials = int(shown["n_trials"].iloc[0]) if "n_trials" in shown and len(shown) else 0
    lines = [
        f"tune {result.estimator} on {result.dataset}:{result.split} "
        f"({len(result.table)} grid points over {n_trials} trials, mean per-trial RMSE in deg)",
        shown.drop(columns=["n_trials"], errors="ignore").to_markdown(index=False, floatfmt=".4f"),
        f"best: {result.best_params}  mean total RMSE {result.best_score:.4f} deg",
    ]
    if result.label:
        lines.append(f"NOTE: {result.label}")
    return "\n".join(lines)
