"""Predictions files (HDF5): the one format estimates travel in, written by the harness or by hand.

Predictions file (HDF5, format 1)::

    /                 attrs: imubench_predictions=1, dataset (JSON {name, version, sha256, scale, seed}),
                             split (JSON {name, trials_sha256, n_trials}), estimator (JSON), convention (JSON)
    /trials/<id>      (T, S, 4) float array per trial: w, x, y, z, segment -> NWU world

The harness writes its arrays float32, losslessly compressed (one chunk per quaternion component over time, byte
shuffle + LZF: about three quarters of the raw size, at ~80 MB/s per core; h5py reads LZF everywhere, other
HDF5 readers need its plugin), with each trial's job record as attributes (``compute_s``, ``job_sha256``,
``prefix``), so the file is also the harness's store of those jobs (:func:`read_job_records`): a prediction is
kept once. A file written by hand with h5py in this layout is valid; :func:`write_predictions` is a helper for it.
Reading never trusts the file: every array's declared shape and type are checked (against the dataset's
trials when it is given, else against :data:`MAX_PREDICTIONS_BYTES`) before a byte of it is read, so a
small file declaring a huge array cannot force a huge allocation.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np
from numpy.typing import ArrayLike, NDArray

from imubench.io import atomic_path
from imubench.results.identity import CONVENTION, dataset_record, jsonable, predictions_sha256, split_record
from imubench.scoring import PREDICTIONS_DTYPE, PredictionsError

PREDICTIONS_FORMAT = 1
#: Without a dataset to compare with, a predictions file may declare at most this many bytes of arrays
#: (float32). A full-scale test split of the largest dataset needs well under 1 GiB.
MAX_PREDICTIONS_BYTES = 4 * 2**30
#: HDF5 filters of the files the harness writes. LZF (h5py's own filter) compresses 2 GB of estimates in ~25 core-s
#: to 0.75 of their size; gzip level 1 reaches 0.72 at about three times the cost.
COMPRESSION = {"compression": "lzf", "shuffle": True}
#: The per-trial attributes of a job record (see :func:`read_job_records`).
JOB_ATTRS = ("compute_s", "job_sha256", "prefix")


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
    job_records: Mapping[str, Mapping[str, Any]] | None = None,
) -> Path:
    """Write ``arrays`` (trial id -> ``(T, S, 4)``) atomically as a compressed predictions file; returns the path.

    ``dataset`` is a Dataset or its record dict; ``split`` a split name (needs a Dataset) or record dict.
    ``job_records`` (trial id -> ``{compute_s, job_sha256, prefix[, code_sha256]}``): the harness's job records,
    stored as each trial's attributes. The root attribute ``predictions_sha256`` is the arrays' content hash.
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
        f.attrs["predictions_sha256"] = predictions_sha256(arrays)
        g = f.create_group("trials", track_order=True)
        for tid in sorted(arrays):
            arr = np.asarray(arrays[tid], dtype=PREDICTIONS_DTYPE)
            # A chunk holds one component of one segment over the whole trial: neighbouring values are alike, which
            # compresses better than whole samples side by side; HDF5 refuses chunks of empty arrays.
            filters = {**COMPRESSION, "chunks": (arr.shape[0], 1, 1)} if arr.size and arr.ndim == 3 else {}
            d = g.create_dataset(tid, data=arr, **filters)
            for key, val in (job_records or {}).get(tid, {}).items():
                d.attrs[key] = json.dumps(val) if key == "prefix" else val
    return path


def stored_sha256(path: str | os.PathLike[str]) -> str | None:
    """The ``predictions_sha256`` a predictions file records about itself, or None (absent, unreadable, older)."""
    try:
        with h5py.File(path, "r") as f:
            val = f.attrs.get("predictions_sha256")
    except (OSError, ValueError):
        return None
    return val if isinstance(val, str) else None


def read_job_records(path: str | os.PathLike[str], shapes: Mapping[str, tuple[int, ...]]
                     ) -> dict[str, tuple[NDArray[np.float32], dict[str, Any]]]:  # fmt: skip
    """The job records the harness stored in a predictions file: trial id -> (``(T, S, 4)`` float32 array,
    ``{compute_s, job_sha256, prefix, code_sha256}``, ``code_sha256`` None where the file has none), for the trials
    of ``shapes`` (id -> expected shape) that carry them.

    Only arrays of the expected shape and type are read (so the allocation is bounded by the dataset); a trial
    that cannot be read is left out, a file that cannot be opened raises ``OSError``. The caller verifies
    ``job_sha256``.
    """
    out: dict[str, tuple[NDArray[np.float32], dict[str, Any]]] = {}
    with h5py.File(path, "r") as f:
        group = f.get("trials")
        if not isinstance(group, h5py.Group):
            return out
        for tid, shape in shapes.items():
            obj = group.get(tid)
            if not isinstance(obj, h5py.Dataset) or obj.dtype != PREDICTIONS_DTYPE or obj.shape != tuple(shape):
                continue
            if not all(k in obj.attrs for k in JOB_ATTRS):
                continue
            try:
                record = {"compute_s": float(obj.attrs["compute_s"]), "job_sha256": str(obj.attrs["job_sha256"]),
                          "prefix": json.loads(str(obj.attrs["prefix"]))}  # fmt: skip
                code = obj.attrs.get("code_sha256")
                record["code_sha256"] = code if isinstance(code, str) else None
                out[tid] = (obj[()], record)
            except (OSError, RuntimeError, ValueError, TypeError):  # truncated chunks, bad attributes
                continue
    return out


def _json_attr(f: h5py.File, key: str, problems: list[str]) -> dict[str, Any]:
    if key not in f.attrs:
        problems.append(f"missing root attribute {key!r} (a JSON object)")
        return {}
    try:
        val = json.loads(f.attrs[key])
    except (TypeError, ValueError) as err:
        problems.append(f"root attribute {key!r} is not valid JSON: {err}")
        return {}
    if not isinstance(val, dict):
        problems.append(f"root attribute {key!r} must be a JSON object, got {type(val).__name__}")
        return {}
    return val


def expected_shapes(dataset: Any, split: str) -> dict[str, tuple[int, int, int]]:
    """``{trial id: (T, S, 4)}`` of ``split``, read from the dataset's array shapes (no data loaded)."""
    n = dataset.n_samples(split)
    s = len(dataset.segments)
    return {tid: (t, s, 4) for tid, t in n.items()}


def read_predictions(path: str | os.PathLike[str], dataset: Any = None, split: str | None = None,
                     header_only: bool = False) -> Predictions:  # fmt: skip
    """Read a predictions file; raises :class:`PredictionsError` listing every layout problem.

    With ``dataset``, each array's declared shape must be its trial's ``(T, S, 4)`` on ``split`` (default:
    the split the file names) before it is read; without one the declared total must stay under
    :data:`MAX_PREDICTIONS_BYTES`. ``header_only`` reads the identity attributes and no array. Array
    contents (finiteness, norms) are checked by :func:`imubench.scoring.score_predictions`.
    """
    path = Path(path)
    if not path.is_file():
        raise PredictionsError([f"file not found: {path}" if not path.exists() else "not a regular file"],
                               source=str(path))  # fmt: skip
    try:
        f = h5py.File(path, "r")
    except OSError as err:
        raise PredictionsError([f"not a readable HDF5 file: {err}"], source=str(path)) from err
    problems: list[str] = []
    arrays: dict[str, NDArray[Any]] = {}
    with f:
        if "imubench_predictions" not in f.attrs:
            problems.append("missing root attribute 'imubench_predictions' (format version, expected 1)")
        else:
            fmt = f.attrs["imubench_predictions"]
            if not (np.ndim(fmt) == 0 and np.asarray(fmt).dtype.kind in "iu" and int(fmt) == PREDICTIONS_FORMAT):
                problems.append(f"predictions format {fmt!r:.40} is not supported (expected {PREDICTIONS_FORMAT})")
        ds = _json_attr(f, "dataset", problems)
        sp = _json_attr(f, "split", problems)
        est = _json_attr(f, "estimator", problems) if "estimator" in f.attrs else {}
        for key in ("name", "sha256"):
            if ds and not isinstance(ds.get(key), str):
                problems.append(f"root attribute 'dataset' lacks {key!r} (a string; got {ds.get(key)!r:.40})")
        if sp and not isinstance(sp.get("name"), str):
            problems.append("root attribute 'split' lacks 'name' (a string)")
        if "trials" not in f or not isinstance(f["trials"], h5py.Group):
            problems.append("missing group '/trials' (one (T, S, 4) dataset per trial)")
        elif not header_only:
            want = None
            if dataset is not None:
                name = split or (sp.get("name") if isinstance(sp.get("name"), str) else None) or "test"
                want = expected_shapes(dataset, name) if name in dataset.splits else {}
            arrays = _read_arrays(f["trials"], want, problems)
    if problems:
        raise PredictionsError(problems, source=str(path))
    return Predictions(arrays=arrays, dataset=ds, split=sp, estimator=est, path=str(path))


def _read_arrays(group: h5py.Group, want: Mapping[str, tuple[int, ...]] | None,
                 problems: list[str]) -> dict[str, NDArray[Any]]:  # fmt: skip
    """Arrays of ``group``, each read only after its declared dtype and size passed.

    With ``want`` (the dataset's shapes), an array of another shape, or of a trial the split does not have,
    is never read: a zero-stride stand-in of the declared shape takes its place, so the scorer still lists
    it with every other problem, and no memory is spent on it.
    """
    out: dict[str, NDArray[Any]] = {}
    total = 0
    for tid, obj in group.items():
        if not isinstance(obj, h5py.Dataset):
            problems.append(f"trial {tid!r}: '/trials/{tid}' must be an array, found a group")
            continue
        if obj.dtype.kind not in "fiu":
            problems.append(f"trial {tid!r}: dtype {obj.dtype} is not numeric (expected float quaternions)")
            continue
        if want is not None and want.get(tid) != obj.shape:
            out[tid] = np.broadcast_to(np.float32(np.nan), obj.shape)
            continue
        total += int(np.prod(obj.shape, dtype=np.int64)) * 4
        if want is None and total > MAX_PREDICTIONS_BYTES:
            problems.append(
                f"the arrays declare more than the {MAX_PREDICTIONS_BYTES / 2**30:.0f} GiB (float32) "
                "read without a dataset; pass the dataset so shapes are checked against it"
            )
            return {}
        out[tid] = None  # type: ignore[assignment]  # read below, once every declared size passed
    if problems:
        return {}
    for tid, arr in out.items():
        if arr is None:
            try:
                out[tid] = group[tid][()]
            except (OSError, RuntimeError, ValueError) as err:  # truncated or damaged chunks
                problems.append(f"trial {tid!r}: the array cannot be read ({err})")
    return {} if problems else out
