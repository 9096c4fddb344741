"""Result files (versioned JSON), predictions files (HDF5) and the one scoring function.

Predictions file (HDF5, format 1)::

    /                 attrs: imubench_predictions=1, dataset (JSON {name, version, sha256, scale, seed}),
                             split (JSON {name, trials_sha256, n_trials}), estimator (JSON), convention (JSON)
    /trials/<id>      (T, S, 4) float array per trial: w, x, y, z, segment -> NWU world

A file written by hand with h5py in this layout is valid; :func:`write_predictions` is a helper for it.
:func:`score_predictions` is used by both ``evaluate`` and ``submit``, so a score never depends on the
path that produced it. Predictions are scored at their float32 storage precision (cast first), so the
same estimates give bit-identical scores whether they come from memory, from the harness's file or from
a hand-written float64 file.

Metric rules: ``summary.qad_mean_deg/qad_std_deg/qad_rmse_deg`` are pooled over every valid sample and
segment of the split (the paper's figure). ``rmse_*`` are per trial, RMS over the trial's motion mask
(all samples when it has none, BROAD's definition); ``summary.rmse_total_deg/heading_rmse_deg/
inclination_rmse_deg`` are their mean over trials. Reference samples that are NaN are skipped.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np
from numpy.typing import ArrayLike, NDArray

from imubench import metrics
from imubench._version import __version__
from imubench.io import atomic_path, atomic_write_json

SCHEMA_VERSION = 1
PREDICTIONS_FORMAT = 1
PREDICTIONS_DTYPE = np.float32
ZERO_NORM = 1e-6  # quaternions shorter than this carry no orientation
CONVENTION = {"quaternion": "w,x,y,z", "rotation": "segment->world", "world": "NWU", "angles": "degrees"}


class ResultSchemaError(ValueError):
    """A result file does not follow the schema; the message lists every problem."""


class PredictionsError(ValueError):
    """Predictions cannot be scored; ``problems`` lists every problem found (not just the first)."""

    def __init__(self, problems: list[str], source: str = "predictions"):
        self.problems = list(problems)
        lines = "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(f"{source}: {len(self.problems)} problem(s):\n{lines}")


# ----------------------------------------------------------------------------------------------------
# Identity helpers
# ----------------------------------------------------------------------------------------------------


def split_sha256(trial_ids: Iterable[str]) -> str:
    """SHA-256 of the sorted trial list of a split (JSON array), so two splits compare by content."""
    return hashlib.sha256(json.dumps(sorted(trial_ids)).encode()).hexdigest()


def split_record(dataset: Any, split: str) -> dict[str, Any]:
    """``{name, trials_sha256, n_trials}`` of ``split`` in ``dataset``."""
    ids = dataset.split(split)
    return {"name": split, "trials_sha256": split_sha256(ids), "n_trials": len(ids)}


def dataset_record(dataset: Any) -> dict[str, Any]:
    """``{name, version, sha256, scale, seed}`` of a Dataset (what result and predictions files name)."""
    rec = dict(dataset.describe())
    rec["seed"] = getattr(dataset, "seed", None)
    if hasattr(dataset, "release") and hasattr(dataset, "trial_ids"):
        from imubench.data.release import check_release

        # Whether the file matches its release's committed fingerprint: the leaderboard ranks a row with its
        # release only then (imubench.data.release).
        rec["release_check"] = check_release(dataset).record()
    return rec


def predictions_sha256(arrays: Mapping[str, ArrayLike]) -> str:
    """Content hash of predictions at storage precision: trial ids (sorted), shapes and float32 bytes."""
    h = hashlib.sha256()
    for tid in sorted(arrays):
        a = np.ascontiguousarray(arrays[tid], dtype=PREDICTIONS_DTYPE)
        h.update(f"{tid}:{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def jsonable(obj: Any) -> Any:
    """``obj`` with numpy scalars/arrays as Python values and NaN/inf as ``None`` (JSON has no NaN)."""
    if isinstance(obj, Mapping):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, (str, int, float, bool)) or obj is None:
        return obj
    return str(obj)


# ----------------------------------------------------------------------------------------------------
# Predictions files
# ----------------------------------------------------------------------------------------------------


@dataclass
class Predictions:
    """Per-trial ``(T, S, 4)`` quaternion estimates (w, x, y, z, segment -> NWU world) and their identity."""

    arrays: dict[str, NDArray[Any]]
    dataset: dict[str, Any] = field(default_factory=dict)
    split: dict[str, Any] = field(default_factory=dict)
    estimator: dict[str, Any] = field(default_factory=dict)
    path: str | None = None

    @property
    def sha256(self) -> str:
        return predictions_sha256(self.arrays)


def write_predictions(
    path: str | os.PathLike[str],
    arrays: Mapping[str, ArrayLike],
    *,
    dataset: Any,
    split: str | Mapping[str, Any],
    estimator: Mapping[str, Any] | None = None,
) -> Path:
    """Write ``arrays`` (trial id -> ``(T, S, 4)``) atomically as a predictions file; returns the path.

    ``dataset`` is a Dataset or its record dict; ``split`` a split name (needs a Dataset) or record dict.
    """
    ds_rec = dataset_record(dataset) if hasattr(dataset, "describe") else dict(dataset)
    sp_rec = split_record(dataset, split) if isinstance(split, str) else dict(split)
    path = Path(path)
    with atomic_path(path, suffix=".h5") as tmp, h5py.File(tmp, "w", track_order=True) as f:
        f.attrs["imubench_predictions"] = PREDICTIONS_FORMAT
        f.attrs["dataset"] = json.dumps(jsonable(ds_rec), sort_keys=True)
        f.attrs["split"] = json.dumps(jsonable(sp_rec), sort_keys=True)
        f.attrs["estimator"] = json.dumps(jsonable(dict(estimator or {})), sort_keys=True)
        f.attrs["convention"] = json.dumps(CONVENTION, sort_keys=True)
        g = f.create_group("trials", track_order=True)
        for tid in sorted(arrays):
            g.create_dataset(tid, data=np.asarray(arrays[tid], dtype=PREDICTIONS_DTYPE))
    return path


def _json_attr(f: h5py.File, key: str, path: Path, problems: list[str]) -> dict[str, Any]:
    if key not in f.attrs:
        problems.append(f"missing root attribute {key!r} (a JSON object)")
        return {}
    try:
        val = json.loads(f.attrs[key])
    except (TypeError, json.JSONDecodeError) as err:
        problems.append(f"root attribute {key!r} is not valid JSON: {err}")
        return {}
    if not isinstance(val, dict):
        problems.append(f"root attribute {key!r} must be a JSON object, got {type(val).__name__}")
        return {}
    return val


def read_predictions(path: str | os.PathLike[str]) -> Predictions:
    """Read a predictions file; raises :class:`PredictionsError` listing every layout problem.

    Array contents (shapes, finiteness) are checked by :func:`score_predictions`, against the reference.
    """
    path = Path(path)
    if not path.exists():
        raise PredictionsError([f"file not found: {path}"], source=str(path))
    try:
        f = h5py.File(path, "r")
    except OSError as err:
        raise PredictionsError([f"not a readable HDF5 file: {err}"], source=str(path)) from err
    problems: list[str] = []
    arrays: dict[str, NDArray[Any]] = {}
    with f:
        if "imubench_predictions" not in f.attrs:
            problems.append("missing root attribute 'imubench_predictions' (format version, expected 1)")
        elif int(f.attrs["imubench_predictions"]) != PREDICTIONS_FORMAT:
            problems.append(f"predictions format {int(f.attrs['imubench_predictions'])} is not supported "
                            f"(expected {PREDICTIONS_FORMAT})")  # fmt: skip
        ds = _json_attr(f, "dataset", path, problems)
        sp = _json_attr(f, "split", path, problems)
        est = _json_attr(f, "estimator", path, problems) if "estimator" in f.attrs else {}
        for key in ("name", "sha256"):
            if ds and key not in ds:
                problems.append(f"root attribute 'dataset' lacks {key!r}")
        if sp and "name" not in sp:
            problems.append("root attribute 'split' lacks 'name'")
        if "trials" not in f or not isinstance(f["trials"], h5py.Group):
            problems.append("missing group '/trials' (one (T, S, 4) dataset per trial)")
        else:
            for tid, obj in f["trials"].items():
                if not isinstance(obj, h5py.Dataset):
                    problems.append(f"trial {tid!r}: '/trials/{tid}' must be an array, found a group")
                    continue
                arrays[tid] = obj[()]
    if problems:
        raise PredictionsError(problems, source=str(path))
    return Predictions(arrays=arrays, dataset=ds, split=sp, estimator=est, path=str(path))


# ----------------------------------------------------------------------------------------------------
# Scoring
# ----------------------------------------------------------------------------------------------------


def _first(mask: NDArray[np.bool_]) -> str:
    k, s = np.argwhere(mask)[0][:2]
    return f"first at sample {k}, segment {s}"


def _check_array(tid: str, arr: Any, shape: tuple[int, ...]) -> list[str]:
    a = np.asarray(arr)
    if a.dtype.kind not in "fiu":
        return [f"trial {tid!r}: dtype {a.dtype} is not numeric (expected float quaternions)"]
    if a.shape != shape:
        return [f"trial {tid!r}: shape {a.shape}, expected {shape} (T, S, 4 = w, x, y, z)"]
    problems = []
    a = a.astype(PREDICTIONS_DTYPE).astype(np.float64)
    bad = ~np.isfinite(a).all(axis=-1)
    if bad.any():
        problems.append(f"trial {tid!r}: {int(bad.sum())} quaternion(s) with NaN/inf ({_first(bad)})")
    norm = np.linalg.norm(np.where(bad[..., None], 1.0, a), axis=-1)
    zero = ~bad & (norm < ZERO_NORM)
    if zero.any():
        problems.append(f"trial {tid!r}: {int(zero.sum())} zero-norm quaternion(s) ({_first(zero)})")
    return problems


def _segment_rows(err: NDArray[np.float64], names: tuple[str, ...],
                  split_sq: NDArray[np.float64] | None = None) -> list[dict[str, Any]]:  # fmt: skip
    """Per-segment QAD statistics; ``split_sq`` ``(3, S)`` holds summed squared heading and inclination errors
    and their counts over the motion masks, from which the per-segment heading/inclination RMSE follow."""
    rows = []
    for s, name in enumerate(names):
        v = err[:, s]
        v = v[np.isfinite(v)]
        if v.size == 0:
            rows.append({"segment": name, "n": 0})
            continue
        p05, p25, p50, p75, p95 = np.percentile(v, [5, 25, 50, 75, 95])
        rows.append({
            "segment": name, "n": int(v.size),
            "qad_mean_deg": float(v.mean()), "qad_std_deg": float(v.std()),
            "qad_median_deg": float(p50), "qad_p05_deg": float(p05), "qad_q25_deg": float(p25),
            "qad_q75_deg": float(p75), "qad_p95_deg": float(p95), "qad_max_deg": float(v.max()),
            "qad_rmse_deg": float(np.sqrt(np.mean(v * v))),
        })  # fmt: skip
        if split_sq is not None and split_sq[2, s] > 0:
            rows[-1]["heading_rmse_deg"] = float(np.sqrt(split_sq[0, s] / split_sq[2, s]))
            rows[-1]["inclination_rmse_deg"] = float(np.sqrt(split_sq[1, s] / split_sq[2, s]))
    return rows


def score_predictions(
    predictions: Predictions | Mapping[str, ArrayLike], dataset: Any, split: str | None = None
) -> dict[str, Any]:
    """Score predictions against ``dataset``'s reference on ``split``: ``{summary, per_trial, per_segment}``.

    ``predictions`` maps trial id -> ``(T, S, 4)`` quaternions (w, x, y, z, segment -> NWU world), or is a
    :class:`Predictions` whose dataset identity and split are checked too. Every problem (dataset name or
    hash mismatch, missing or extra trials, wrong shapes, NaN/inf or zero-norm quaternions) is collected
    and raised together as :class:`PredictionsError`. All errors are in degrees.
    """
    problems: list[str] = []
    if isinstance(predictions, Predictions):
        arrays: Mapping[str, ArrayLike] = predictions.arrays
        meta_ds, meta_sp = predictions.dataset, predictions.split
        if meta_ds.get("name") not in (None, dataset.name):
            problems.append(f"predictions are for dataset {meta_ds.get('name')!r}, scored against {dataset.name!r}")
        if meta_ds.get("sha256") not in (None, dataset.sha256):
            problems.append(f"dataset hash mismatch: predictions were made on sha256 {meta_ds.get('sha256')}, "
                            f"the local {dataset.name!r} is {dataset.sha256}")  # fmt: skip
        split = split or meta_sp.get("name")
        if split is not None and meta_sp.get("name") not in (None, split):
            problems.append(f"predictions are for split {meta_sp.get('name')!r}, scored on {split!r}")
    else:
        arrays = predictions
    split = split or "test"
    try:
        expected = dataset.split(split)
    except KeyError as err:
        raise PredictionsError([str(err.args[0])]) from None
    missing = sorted(set(expected) - set(arrays))
    extra = sorted(set(arrays) - set(expected))
    if missing:
        problems.append(f"{len(missing)} missing trial(s) of split {split!r}: {missing[:10]}"
                        + (" ..." if len(missing) > 10 else ""))  # fmt: skip
    if extra:
        problems.append(f"{len(extra)} extra trial(s) not in split {split!r}: {extra[:10]}"
                        + (" ..." if len(extra) > 10 else ""))  # fmt: skip

    segments = tuple(dataset.segments)
    pooled = metrics.PooledStats(n_segments=len(segments))
    errors: list[NDArray[np.float64]] = []
    per_trial: list[dict[str, Any]] = []
    split_sq = np.zeros((3, len(segments)))  # Σ heading², Σ inclination², count, over motion masks
    n_samples = 0
    for tid in expected:
        if tid not in arrays:
            continue
        trial = dataset.trial(tid)
        shape = (trial.n_samples, trial.n_segments, 4)
        found = _check_array(tid, arrays[tid], shape)
        if found or problems:
            problems.extend(found)
            continue  # keep checking the other trials so every problem is listed
        q = np.asarray(arrays[tid], dtype=PREDICTIONS_DTYPE).astype(np.float64)
        ref = np.asarray(trial.quat, dtype=np.float64)
        err = metrics.qad(q, ref, degrees=True)
        pooled.add(err)
        errors.append(err)
        s = metrics.summarize(q, ref, mask=trial.mask, segments=segments)
        _, head, incl = metrics.heading_inclination(q, ref, degrees=True)
        use = np.isfinite(head) & (True if trial.mask is None else np.asarray(trial.mask, bool)[:, None])
        split_sq += [np.where(use, head * head, 0.0).sum(0), np.where(use, incl * incl, 0.0).sum(0), use.sum(0)]
        n_samples += trial.n_samples
        seg_n = np.isfinite(err).sum(axis=0)
        with np.errstate(invalid="ignore"):
            seg_mean = np.nansum(np.where(np.isfinite(err), err, 0.0), axis=0) / seg_n
        per_trial.append({
            "trial": tid, "subject": trial.subject, "sequence": trial.sequence,
            "n_samples": trial.n_samples, "n_nan": s["n_nan"],
            "qad_mean_deg": s["qad_mean_deg"], "qad_std_deg": s["qad_std_deg"],
            "qad_median_deg": s["qad_median_deg"], "qad_p95_deg": s["qad_p95_deg"],
            "rmse_total_deg": s["rmse_total_deg"], "rmse_heading_deg": s["rmse_heading_deg"],
            "rmse_inclination_deg": s["rmse_inclination_deg"],
            "per_segment_qad_mean_deg": seg_mean.tolist(), "per_segment_n": seg_n.tolist(),
        })  # fmt: skip
    if problems:
        raise PredictionsError(problems)

    allerr = np.concatenate(errors, axis=0)
    finite = allerr[np.isfinite(allerr)]

    def trial_mean(key: str) -> float:
        vals = np.array([r[key] for r in per_trial], dtype=np.float64)
        return float(np.nanmean(vals)) if np.isfinite(vals).any() else float("nan")

    summary = {
        "qad_mean_deg": pooled.mean, "qad_std_deg": pooled.std, "qad_rmse_deg": pooled.rmse,
        "qad_median_deg": float(np.median(finite)) if finite.size else float("nan"),
        "qad_p95_deg": float(np.percentile(finite, 95)) if finite.size else float("nan"),
        "rmse_total_deg": trial_mean("rmse_total_deg"),
        "heading_rmse_deg": trial_mean("rmse_heading_deg"),
        "inclination_rmse_deg": trial_mean("rmse_inclination_deg"),
        "n_trials": len(per_trial), "n_samples": n_samples, "n_values": pooled.count, "n_nan": pooled.n_nan,
    }  # fmt: skip
    return {"summary": summary, "per_trial": per_trial, "per_segment": _segment_rows(allerr, segments, split_sq)}


# ----------------------------------------------------------------------------------------------------
# Result files
# ----------------------------------------------------------------------------------------------------

_NUM = (int, float)
_OPT_NUM = (int, float, type(None))
_SCHEMA: dict[str, Any] = {
    "schema_version": int, "suite_version": str, "date": str, "wall_s": _OPT_NUM,
    "dataset": {"name": str, "version": str, "sha256": str, "scale": _OPT_NUM},
    "split": {"name": str, "trials_sha256": str, "n_trials": int},
    "estimator": {"name": str, "version": str, "family": str, "params": dict, "trained_on": list},
    "summary": {"qad_mean_deg": _OPT_NUM, "qad_std_deg": _OPT_NUM, "qad_rmse_deg": _OPT_NUM,
                "heading_rmse_deg": _OPT_NUM, "inclination_rmse_deg": _OPT_NUM,
                "latency_ms_median": _OPT_NUM, "latency_ms_std": _OPT_NUM},
    "per_trial": [{"trial": str, "qad_mean_deg": _OPT_NUM, "rmse_total_deg": _OPT_NUM,
                   "rmse_heading_deg": _OPT_NUM, "rmse_inclination_deg": _OPT_NUM}],
    "per_segment": [{"segment": str}],
    "environment": {"python": str, "numpy": (str, type(None)), "torch": (str, type(None)),
                    "cpu": (str, type(None)), "gpu": (str, type(None)),
                    "git_commit": (str, type(None)), "git_dirty": (bool, type(None))},
    "seeds": dict, "provenance": dict,
}  # fmt: skip


def _check(value: Any, spec: Any, where: str, problems: list[str]) -> None:
    if isinstance(spec, dict):
        if not isinstance(value, dict):
            problems.append(f"{where}: expected an object, got {type(value).__name__}")
            return
        for key, sub in spec.items():
            if key not in value:
                problems.append(f"{where}.{key}: missing")
            else:
                _check(value[key], sub, f"{where}.{key}", problems)
    elif isinstance(spec, list):
        if not isinstance(value, list):
            problems.append(f"{where}: expected a list, got {type(value).__name__}")
            return
        for i, item in enumerate(value):
            _check(item, spec[0], f"{where}[{i}]", problems)
    else:
        types = spec if isinstance(spec, tuple) else (spec,)
        ok = isinstance(value, types) and not (isinstance(value, bool) and bool not in types)
        if not ok:
            want = " or ".join("null" if t is type(None) else t.__name__ for t in types)
            problems.append(f"{where}: expected {want}, got {type(value).__name__} {value!r:.40}")


def validate_result(d: Any, source: str = "result") -> None:
    """Raise :class:`ResultSchemaError` listing every schema problem of a result dict."""
    problems: list[str] = []
    if isinstance(d, dict) and isinstance(d.get("schema_version"), int) and d["schema_version"] != SCHEMA_VERSION:
        newer = d["schema_version"] > SCHEMA_VERSION
        hint = "written by a newer imubench; upgrade" if newer else "re-run the evaluation with this imubench"
        raise ResultSchemaError(f"{source}: schema_version {d['schema_version']} is not supported "
                                f"(expected {SCHEMA_VERSION}; {hint})")  # fmt: skip
    _check(d, _SCHEMA, "result", problems)
    if problems:
        raise ResultSchemaError(f"{source}: not a valid imubench result (schema {SCHEMA_VERSION}):\n"
                                + "\n".join(f"  - {p}" for p in problems))  # fmt: skip


@dataclass
class Result:
    """One estimator on one dataset split: identity, metrics (degrees) and the environment that produced it.

    ``to_dict()`` is exactly the result JSON (schema :data:`SCHEMA_VERSION`).
    """

    dataset: dict[str, Any]
    split: dict[str, Any]
    estimator: dict[str, Any]
    summary: dict[str, Any]
    per_trial: list[dict[str, Any]]
    per_segment: list[dict[str, Any]]
    environment: dict[str, Any]
    date: str
    wall_s: float | None = None
    seeds: dict[str, Any] = field(default_factory=dict)
    provenance: dict[str, Any] = field(default_factory=dict)
    timing: dict[str, Any] = field(default_factory=dict)
    files: dict[str, Any] = field(default_factory=dict)
    conventions: dict[str, Any] = field(default_factory=lambda: dict(CONVENTION))
    suite_version: str = __version__
    schema_version: int = SCHEMA_VERSION

    @property
    def name(self) -> str:
        return str(self.estimator["name"])

    @property
    def qad_mean_deg(self) -> float:
        return float("nan") if self.summary.get("qad_mean_deg") is None else float(self.summary["qad_mean_deg"])

    @property
    def qad_std_deg(self) -> float:
        return float("nan") if self.summary.get("qad_std_deg") is None else float(self.summary["qad_std_deg"])

    def to_dict(self) -> dict[str, Any]:
        """The result JSON as a dict (NaN written as null)."""
        return jsonable(asdict(self))

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=True)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], source: str = "result") -> Result:
        """Validate ``d`` against the schema and build a Result (unknown keys are ignored)."""
        validate_result(dict(d), source)
        names = set(cls.__dataclass_fields__)
        return cls(**{k: v for k, v in d.items() if k in names})

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the result JSON atomically."""
        return atomic_write_json(path, self.to_dict())

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Result:
        """Read and validate a result JSON file."""
        p = Path(path)
        try:
            d = json.loads(p.read_text())
        except FileNotFoundError:
            raise FileNotFoundError(f"result file not found: {p}") from None
        except json.JSONDecodeError as err:
            raise ResultSchemaError(f"{p}: not valid JSON ({err})") from err
        return cls.from_dict(d, source=str(p))


def _fmt(x: Any, digits: int = 2) -> str:
    return "—" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{digits}f}"


def format_result(result: Result) -> str:
    """The printed summary of a result: headline figure, timing and a per-segment table (degrees)."""
    from tabulate import tabulate

    s = result.summary
    head = (
        f"{result.name} {result.estimator.get('version', '')} on {result.dataset['name']} "
        f"(sha256 {result.dataset['sha256'][:12]}, scale {result.dataset.get('scale')}) "
        f"split {result.split['name']} ({result.split['n_trials']} trials)\n"
        f"QAD {_fmt(s.get('qad_mean_deg'))} ± {_fmt(s.get('qad_std_deg'))} deg (pooled mean ± std), "
        f"RMSE {_fmt(s.get('qad_rmse_deg'))}, heading RMSE {_fmt(s.get('heading_rmse_deg'))}, "
        f"inclination RMSE {_fmt(s.get('inclination_rmse_deg'))} deg\n"
        f"latency {_fmt(s.get('latency_ms_median'), 4)} ± {_fmt(s.get('latency_ms_std'), 4)} ms/sample "
        f"(full body), throughput {_fmt(s.get('throughput_samples_per_s'), 0)} segment-samples/s"
    )
    rows = [[r["segment"], _fmt(r.get("qad_mean_deg")), _fmt(r.get("qad_std_deg")), _fmt(r.get("qad_median_deg")),
             _fmt(r.get("qad_p95_deg")), _fmt(r.get("heading_rmse_deg")), _fmt(r.get("inclination_rmse_deg"))]
            for r in result.per_segment]  # fmt: skip
    table = tabulate(rows, headers=["segment", "mean", "std", "median", "p95", "heading RMSE", "inclination RMSE"],
                     tablefmt="github")  # fmt: skip
    files = "".join(f"\n{kind}: {path}" for kind, path in sorted(result.files.items()) if path)
    return head + "\n\n" + table + ("\n" + files if files else "")
