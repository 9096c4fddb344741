"""Dataset: a lazy, picklable view of one canonical dataset file.

A Dataset holds a path, not an open handle, so it crosses process boundaries (joblib, Dask) and every
trial is read on demand.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from functools import cached_property
from pathlib import Path
from typing import Any

from imubench.data.format import DatasetMeta, check_trial_hashes, read_meta, read_trial, trial_ids, verify
from imubench.data.trial import Trial
from imubench.errors import UnknownNameError, did_you_mean
from imubench.memo import BytesBoundedCache

#: Bytes of trial data :meth:`Dataset.shared_trial` keeps per process (both default test splits: about 350 MB).
SHARED_TRIALS_MAX_BYTES = 512 * 2**20
_SHARED_TRIALS: BytesBoundedCache[Trial] = BytesBoundedCache(SHARED_TRIALS_MAX_BYTES)


class Dataset:
    """A canonical dataset on disk: metadata in memory, trials read lazily by id."""

    def __init__(self, path: str | os.PathLike[str], scale: float | None = None, seed: int | None = None):
        self.path = Path(path)
        self.meta: DatasetMeta = read_meta(self.path)
        check_trial_hashes(self.path, self.meta)  # then every trial read checks its data against its hash
        self.scale = scale if scale is not None else self.meta.provenance.get("scale")
        self.seed = seed if seed is not None else self.meta.provenance.get("seed")

    # Identity ---------------------------------------------------------------------------------------
    @property
    def name(self) -> str:
        return self.meta.name

    @property
    def version(self) -> str:
        return self.meta.version

    @property
    def sha256(self) -> str:
        """Content hash recorded in the file (see :func:`imubench.data.format.verify`)."""
        return self.meta.content_sha256

    @property
    def fs(self) -> float:
        return self.meta.fs

    @property
    def segments(self) -> tuple[str, ...]:
        return self.meta.segments

    @property
    def splits(self) -> dict[str, list[str]]:
        """Split name -> sorted trial ids."""
        return {k: sorted(v) for k, v in self.meta.splits.items()}

    @property
    def hardware(self) -> str | None:
        """Hardware variant of a simulated dataset (``"profile"``, ``"noise-free"`` or ``"ideal"``, see
        :data:`imubench.data.catalog.HARDWARE_VARIANTS`); None for real recordings."""
        profile = self.meta.provenance.get("profile")
        if not isinstance(profile, dict):
            return None
        for variant in ("noise-free", "ideal"):
            if str(profile.get("name", "")).endswith(f"-{variant}"):
                return variant
        return "profile"

    @property
    def release(self) -> str:
        """The release this file belongs to (:mod:`imubench.data.release`): the identity rows are ranked by."""
        from imubench.data.release import release_id

        synthetic = self.meta.provenance.get("source") == "simulated"
        return release_id(self.name, self.version, self.scale if synthetic else None,
                          self.seed if synthetic else None, self.hardware, self.sha256)  # fmt: skip

    @cached_property
    def trial_ids(self) -> list[str]:
        return trial_ids(self.path)

    # Access -----------------------------------------------------------------------------------------
    def split(self, name: str) -> list[str]:
        """Sorted trial ids of split ``name``; a clear error for unknown splits."""
        if name not in self.meta.splits:
            raise UnknownNameError(
                f"dataset {self.name!r} has no split {name!r}; available: "
                f"{sorted(self.meta.splits)}." + did_you_mean(name, self.meta.splits)
            )
        return sorted(self.meta.splits[name])

    def trial(self, trial_id: str) -> Trial:
        """Read and validate one trial."""
        if trial_id not in self.trial_ids:
            raise UnknownNameError(
                f"dataset {self.name!r} has no trial {trial_id!r}." + did_you_mean(trial_id, self.trial_ids)
            )
        return read_trial(self.path, trial_id, self.segments)

    def shared_trial(self, trial_id: str) -> Trial:
        """:meth:`trial`, read once per process and kept (arrays read-only) for the next caller that asks.

        For code that reads the same trials again and again: the harness's workers run every estimator over the
        same split, and scoring compares each estimator with the same references. Keyed by file, content hash
        and trial id, so a file rewritten with other content is read again; at most
        :data:`SHARED_TRIALS_MAX_BYTES` are kept (the oldest trial goes first).
        """
        if type(self) is not Dataset:  # a subclass may change what trial() returns: never share it
            return self.trial(trial_id)
        return _SHARED_TRIALS.get_or_make((str(self.path), self.sha256, trial_id), lambda: self.trial(trial_id))

    def trials(self, split: str | None = None) -> Iterator[Trial]:
        """Iterate trials of ``split`` (all trials when None), one at a time."""
        for tid in self.split(split) if split is not None else self.trial_ids:
            yield self.trial(tid)

    def split_summary(self) -> dict[str, dict[str, int]]:
        """Per split: number of subjects, trials and samples (read from array shapes, no data loaded)."""
        import h5py

        out: dict[str, dict[str, int]] = {}
        with h5py.File(self.path, "r") as f:
            trials = f["trials"]
            for split, ids in sorted(self.meta.splits.items()):
                subjects = {str(trials[t].attrs["subject"]) for t in ids}
                samples = sum(int(trials[t]["quat"].shape[0]) for t in ids)
                out[split] = {"subjects": len(subjects), "trials": len(ids), "samples": samples}
        return out

    def n_samples(self, split: str) -> dict[str, int]:
        """``{trial id: T}`` of ``split`` from the stored array shapes (no data loaded)."""
        import h5py

        ids = self.split(split)
        with h5py.File(self.path, "r") as f:
            return {t: int(f["trials"][t]["quat"].shape[0]) for t in ids}

    def verify(self) -> str:
        """Recompute and check the content hash; returns it."""
        return verify(self.path)

    def describe(self) -> dict[str, Any]:
        """Identity record used in result files: name, version, sha256 (provenance), scale, release."""
        return {"name": self.name, "version": self.version, "sha256": self.sha256, "scale": self.scale,
                "release": self.release, "hardware": self.hardware}  # fmt: skip

    def __repr__(self) -> str:
        n = {k: len(v) for k, v in self.meta.splits.items()}
        return f"Dataset({self.name!r}, version={self.version!r}, splits={n}, path={str(self.path)!r})"

    def __reduce__(self) -> tuple[Any, ...]:
        return (Dataset, (str(self.path), self.scale, self.seed))
