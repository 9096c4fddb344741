"""What the figures draw from: a result (object or file), its dataset, one trial's estimate, and file names.

Shared by :mod:`imubench.plots.figures` and :mod:`imubench.plots.skeleton`.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from imubench.errors import InputError, UnknownNameError
from imubench.results import Result, read_predictions


def as_result(result: Result | str | os.PathLike[str]) -> Result:
    """``result`` itself, or the :class:`~imubench.results.Result` stored in the file it names."""
    return result if isinstance(result, Result) else Result.load(result)


def _dataset_for(r: Result, dataset: Any) -> Any:
    if dataset is not None:
        return dataset
    from imubench.data import Dataset, load_dataset

    path = r.files.get("dataset")
    if path and Path(path).exists():
        ds = Dataset(path)
    else:
        ds = load_dataset(r.dataset["name"], scale=r.dataset.get("scale"), seed=r.seeds.get("dataset") or 0,
                          generate=False)  # fmt: skip
    if ds.sha256 != r.dataset["sha256"]:
        raise InputError(f"dataset {ds.name} at {ds.path} has sha256 {ds.sha256[:12]}, the result was scored on "
                         f"{r.dataset['sha256'][:12]}")  # fmt: skip
    return ds


def trial_estimate(result: Result | str | os.PathLike[str], trial: str | None = None, dataset: Any = None,
                   predictions: Any = None) -> tuple[Result, Any, np.ndarray]:  # fmt: skip
    """The result, the :class:`~imubench.data.Trial` and its estimate ``(T, S, 4)`` (w, x, y, z, segment→NWU
    world, float64) for ``trial`` (default: the first of the predictions), from the result's predictions file."""
    r = as_result(result)
    if predictions is None:
        path = r.files.get("predictions")
        if not path:
            raise InputError("the result names no predictions file; pass predictions= or re-run evaluate")
        predictions = read_predictions(path)
    arrays = predictions.arrays if hasattr(predictions, "arrays") else predictions
    trial = trial or sorted(arrays)[0]
    if trial not in arrays:
        raise UnknownNameError(f"trial {trial!r} is not in the predictions; available: {sorted(arrays)[:5]} ...")
    tr = _dataset_for(r, dataset).trial(trial)
    return r, tr, np.asarray(arrays[trial], np.float64)


def params_label(r: Result) -> str:
    """The estimator's parameters as a short line for a title (``beta=0.1, ...``; weights paths left out)."""
    params = {k: v for k, v in (r.estimator.get("params") or {}).items() if k != "weights"}
    return ", ".join(f"{k}={v}" for k, v in sorted(params.items()))


def result_stem(r: Result) -> str:
    """File-name stem shared by every picture of one result: estimator, version, a hash of its parameters (two
    results of one estimator with other parameters never overwrite each other's pictures), dataset and its
    hash, split."""
    import hashlib
    import json

    from imubench.paths import safe_name  # every part safe: no name can write outside the plots folder

    blob = json.dumps(r.estimator.get("params") or {}, sort_keys=True, default=repr)
    params = "p-" + hashlib.sha256(blob.encode()).hexdigest()[:8]
    parts = (r.name, r.estimator["version"], params, f"{r.dataset['name']}-{r.dataset['sha256'][:12]}", r.split["name"])
    return "__".join(safe_name(x) for x in parts)


def default_dir(result: Result | str | os.PathLike[str]) -> Path:
    """Where a result's pictures go by default: beside the result file, else ``results_dir()/plots``."""
    from imubench.paths import results_dir

    r = as_result(result)
    res = r.files.get("result") or (str(result) if not isinstance(result, Result) else None)
    return Path(res).parent if res else results_dir() / "plots"
