"""The canonical HDF5 dataset layout (format version 1), its writer and its validating readers.

Layout::

    /                 attrs: format_version, name, version, fs, segments (JSON), splits (JSON),
                             subject_splits (JSON), provenance (JSON), content_sha256
    /trials/<id>/     acc, gyr, mag (T,S,3) float32; quat (T,S,4) float32;
                      optional pos (T,S,3) float32, mask (T,) bool, time (T,) float64
                      attrs: subject, sequence, repetition, fs, sha256

The content hash is a SHA-256 over the metadata and every trial's arrays, independent of HDF5's byte
layout, so it identifies the data itself. Writes go to a temporary file renamed at the end.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any

import h5py
import numpy as np

from imubench.data.trial import Trial, TrialValidationError
from imubench.errors import InputError, MissingFileError, UnknownNameError
from imubench.io import atomic_path, raise_if_stopped

FORMAT_VERSION = 1
_VECTOR_FIELDS = ("acc", "gyr", "mag")
_OPTIONAL_FIELDS = ("pos", "mask", "time")


class DatasetFormatError(InputError):
    """A dataset file is unreadable or breaks the canonical layout; the message names file, trial and field."""


@dataclass
class DatasetMeta:
    """Dataset-level metadata: identity, segment order, splits (split -> trial ids) and provenance."""

    name: str
    version: str
    fs: float
    segments: tuple[str, ...]
    splits: dict[str, list[str]]
    subject_splits: dict[str, list[str]] = field(default_factory=dict)
    provenance: dict[str, Any] = field(default_factory=dict)
    content_sha256: str = ""

    def canonical_json(self) -> str:
        """Metadata as key-sorted JSON, the form that enters the content hash (hash itself excluded)."""
        return json.dumps(
            {
                "format_version": FORMAT_VERSION,
                "name": self.name,
                "version": self.version,
                "fs": float(self.fs),
                "segments": list(self.segments),
                "splits": {k: sorted(v) for k, v in sorted(self.splits.items())},
                "subject_splits": {k: sorted(v) for k, v in sorted(self.subject_splits.items())},
                "provenance": self.provenance,
            },
            sort_keys=True,
        )


def trial_hash(trial: Trial) -> str:
    """SHA-256 of one trial's identity, metadata and arrays as stored (float32 / bool / float64)."""
    h = hashlib.sha256()
    h.update(json.dumps([trial.id, trial.subject, trial.sequence, trial.repetition, float(trial.fs)]).encode())
    for name in (*_VECTOR_FIELDS, "quat", *_OPTIONAL_FIELDS):
        arr = getattr(trial, name)
        if arr is None:
            h.update(f"{name}:none".encode())
            continue
        arr = np.ascontiguousarray(arr, dtype=_dtype(name))
        h.update(f"{name}:{arr.dtype.str}:{arr.shape}".encode())
        h.update(arr.tobytes())
    return h.hexdigest()


def content_hash(meta: DatasetMeta, trial_hashes: dict[str, str]) -> str:
    """Dataset content hash from the canonical metadata and the per-trial hashes (sorted by trial id)."""
    h = hashlib.sha256(meta.canonical_json().encode())
    for tid in sorted(trial_hashes):
        h.update(f"{tid}:{trial_hashes[tid]}".encode())
    return h.hexdigest()


def _dtype(name: str) -> np.dtype[Any]:
    if name == "mask":
        return np.dtype(bool)
    if name == "time":
        return np.dtype(np.float64)
    return np.dtype(np.float32)


class DatasetWriter:
    """Stream trials into a new canonical dataset file; the file appears only when the writer closes cleanly.

    Usage::

        with DatasetWriter(path, meta) as w:
            for trial in trials:
                w.add(trial)
        # path now exists; w.sha256 is the content hash

    Splits in ``meta`` must name only trials that were added. Nothing is left behind on error.
    """

    def __init__(self, path: str | os.PathLike[str], meta: DatasetMeta, compression: str | None = None):
        self.path = Path(path)
        self.meta = meta
        self.compression = compression
        self.sha256 = ""
        self._hashes: dict[str, str] = {}
        self._ctx = atomic_path(self.path, suffix=".h5")
        self._file: h5py.File | None = None

    def __enter__(self) -> DatasetWriter:
        tmp = self._ctx.__enter__()
        # track_order keeps iteration in insertion order; no timestamps, so equal content gives equal bytes.
        self._file = h5py.File(tmp, "w", track_order=True)
        self._file.create_group("trials", track_order=True)
        return self

    def add(self, trial: Trial) -> None:
        """Validate and append one trial (its segments must match the dataset's)."""
        assert self._file is not None, "DatasetWriter must be used as a context manager"
        raise_if_stopped()  # between trials, so a stop is prompt even if its first exception was dropped
        if tuple(trial.segments) != tuple(self.meta.segments):
            raise TrialValidationError(trial.id, "segments", f"expected {self.meta.segments}, got {trial.segments}")
        if trial.id in self._hashes:
            raise TrialValidationError(trial.id, "id", "duplicate trial id")
        if "/" in trial.id:
            raise TrialValidationError(trial.id, "id", "trial ids must not contain '/'")
        trial.validate()
        g = self._file["trials"].create_group(trial.id)
        for name in (*_VECTOR_FIELDS, "quat", *_OPTIONAL_FIELDS):
            arr = getattr(trial, name)
            if arr is None:
                continue
            g.create_dataset(name, data=np.asarray(arr, dtype=_dtype(name)), compression=self.compression)
        g.attrs["subject"] = trial.subject
        g.attrs["sequence"] = trial.sequence
        g.attrs["repetition"] = trial.repetition
        g.attrs["fs"] = float(trial.fs)
        digest = trial_hash(trial)
        g.attrs["sha256"] = digest
        self._hashes[trial.id] = digest

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> bool:
        assert self._file is not None
        try:
            if exc_type is None:
                missing = sorted({t for ids in self.meta.splits.values() for t in ids} - set(self._hashes))
                if missing:
                    raise DatasetFormatError(f"{self.path}: splits name trials that were never added: {missing[:5]}")
                self.sha256 = content_hash(self.meta, self._hashes)
                self.meta.content_sha256 = self.sha256
                a = self._file.attrs
                a["format_version"] = FORMAT_VERSION
                a["name"] = self.meta.name
                a["version"] = self.meta.version
                a["fs"] = float(self.meta.fs)
                a["segments"] = json.dumps(list(self.meta.segments))
                a["splits"] = json.dumps(self.meta.splits)
                a["subject_splits"] = json.dumps(self.meta.subject_splits)
                a["provenance"] = json.dumps(self.meta.provenance, sort_keys=True)
                a["content_sha256"] = self.sha256
        except BaseException as err:
            self._file.close()
            self._ctx.__exit__(type(err), err, err.__traceback__)
            raise
        self._file.close()
        if exc_type is None:
            self._ctx.__exit__(None, None, None)
        else:
            self._ctx.__exit__(exc_type, exc, tb)
        return False


def _open(path: str | os.PathLike[str]) -> h5py.File:
    p = Path(path)
    if not p.exists():
        raise MissingFileError(f"dataset file not found: {p}")
    try:
        return h5py.File(p, "r")
    except OSError as err:
        raise DatasetFormatError(f"{p}: not a readable HDF5 dataset file (truncated or corrupt?): {err}") from err


def read_meta(path: str | os.PathLike[str]) -> DatasetMeta:
    """Read and check the dataset-level metadata of a canonical file."""
    with _open(path) as f:
        a = f.attrs
        required = ("format_version", "name", "version", "fs", "segments", "splits", "content_sha256")
        missing = [k for k in required if k not in a]
        if missing or "trials" not in f:
            what = missing + ([] if "trials" in f else ["/trials group"])
            raise DatasetFormatError(f"{path}: not a canonical imubench dataset, missing {what}")
        if int(a["format_version"]) != FORMAT_VERSION:
            raise DatasetFormatError(
                f"{path}: format version {int(a['format_version'])} is not supported (expected {FORMAT_VERSION})"
            )
        try:
            return DatasetMeta(
                name=str(a["name"]),
                version=str(a["version"]),
                fs=float(a["fs"]),
                segments=tuple(json.loads(a["segments"])),
                splits={k: list(v) for k, v in json.loads(a["splits"]).items()},
                subject_splits={k: list(v) for k, v in json.loads(a.get("subject_splits", "{}")).items()},
                provenance=json.loads(a.get("provenance", "{}")),
                content_sha256=str(a["content_sha256"]),
            )
        except (json.JSONDecodeError, TypeError) as err:
            raise DatasetFormatError(f"{path}: malformed metadata attribute: {err}") from err


def trial_ids(path: str | os.PathLike[str]) -> list[str]:
    """Every trial id stored in the file, in insertion order."""
    with _open(path) as f:
        return list(f["trials"].keys())


def read_trial(path: str | os.PathLike[str], trial_id: str, segments: tuple[str, ...] | None = None,
               verify_hash: bool = True) -> Trial:  # fmt: skip
    """Read one trial and validate it; errors name the file, the trial and the field.

    With ``verify_hash`` the trial's content is hashed and compared with the ``sha256`` stored beside it (which
    the dataset's content hash covers, see :func:`check_trial_hashes`), so data altered or damaged on disk is
    refused instead of scored. The cost is one SHA-256 pass over the trial's bytes (reported in the README).
    """
    with _open(path) as f:
        if trial_id not in f["trials"]:
            raise UnknownNameError(f"{path}: no trial {trial_id!r}")
        g = f["trials"][trial_id]
        if segments is None:
            segments = tuple(json.loads(f.attrs["segments"]))
        arrays: dict[str, Any] = {}
        for name in (*_VECTOR_FIELDS, "quat", *_OPTIONAL_FIELDS):
            if name not in g:
                if name in _OPTIONAL_FIELDS:
                    arrays[name] = None
                    continue
                raise DatasetFormatError(f"{path}: trial {trial_id!r}, field {name!r}: missing")
            try:
                arrays[name] = g[name][()]
            except OSError as err:
                raise DatasetFormatError(f"{path}: trial {trial_id!r}, field {name!r}: unreadable ({err})") from err
        for key in ("subject", "sequence", "repetition", "fs"):
            if key not in g.attrs:
                raise DatasetFormatError(f"{path}: trial {trial_id!r}, attribute {key!r}: missing")
        stored = g.attrs.get("sha256")
        trial = Trial(
            id=trial_id,
            subject=str(g.attrs["subject"]),
            sequence=str(g.attrs["sequence"]),
            repetition=str(g.attrs["repetition"]),
            fs=float(g.attrs["fs"]),
            segments=tuple(segments),
            **arrays,
        )
    try:
        trial.validate()
    except TrialValidationError as err:
        raise DatasetFormatError(f"{path}: {err}") from err
    if verify_hash and stored is not None and trial_hash(trial) != str(stored):
        raise DatasetFormatError(f"{path}: trial {trial_id!r}: its data do not match the sha256 stored with it; the "
                                 "file was modified or damaged: regenerate or re-import the dataset")  # fmt: skip
    return trial


def check_trial_hashes(path: str | os.PathLike[str], meta: DatasetMeta) -> None:
    """Check that the per-trial hashes stored in the file combine to its content hash (attributes only, no
    data read), so a trial's data cannot be changed together with its stored hash unnoticed."""
    with _open(path) as f:
        hashes = {tid: str(g.attrs.get("sha256", "")) for tid, g in f["trials"].items()}
    if content_hash(meta, hashes) != meta.content_sha256:
        raise DatasetFormatError(
            f"{path}: the per-trial hashes do not add up to the content hash "
            f"{meta.content_sha256[:12]}; the file was modified: regenerate or re-import it"
        )


def verify(path: str | os.PathLike[str]) -> str:
    """Recompute the content hash from the stored data; raise if it differs from the recorded one."""
    meta = read_meta(path)
    hashes = {tid: trial_hash(read_trial(path, tid, meta.segments, verify_hash=False)) for tid in trial_ids(path)}
    digest = content_hash(meta, hashes)
    if digest != meta.content_sha256:
        raise DatasetFormatError(f"{path}: content hash mismatch (file says {meta.content_sha256}, data is {digest})")
    return digest
