"""The catalog of known datasets, where each lives under the data home, and how to obtain it."""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from imubench.data.dataset import Dataset
from imubench.errors import InputError, MissingFileError, ParameterError, StorageError, UnknownNameError, did_you_mean
from imubench.io import file_lock
from imubench.paths import datasets_dir


@dataclass(frozen=True)
class DatasetInfo:
    """One catalog row: the name used everywhere (CLI, API, result files) and its provenance."""

    name: str
    description: str
    n_segments: int
    fs: float
    kind: str  # "synthetic" (generated locally) or "imported" (from a user's copy)
    env_id: str
    obtain: str  # what to run when it is absent


DATASETS: dict[str, DatasetInfo] = {
    d.name: d
    for d in (
        DatasetInfo(
            "synth-ergowear", "simulated low-cost MPU9250 garment, indoor magnetic disturbances, loose sensors",
            9, 60.0, "synthetic", "imubench/SynthErgowear-v0", "imubench generate synth-ergowear",
        ),
        DatasetInfo(
            "synth-mtwawinda", "simulated high-end Xsens MTw, outdoor, strapped sensors",
            17, 60.0, "synthetic", "imubench/SynthMTwAwinda-v0", "imubench generate synth-mtwawinda",
        ),
        DatasetInfo(
            "cip-ergowear", "real CIP dataset, Ergowear part (Zenodo 10.5281/zenodo.5801928)",
            9, 60.0, "imported", "imubench/CIPErgowear-v0",
            "download CIP from https://doi.org/10.5281/zenodo.5801928, then: imubench import cip-ergowear PATH",
        ),
        DatasetInfo(
            "cip-mtwawinda", "real CIP dataset, MTw Awinda part (Zenodo 10.5281/zenodo.5801928)",
            17, 60.0, "imported", "imubench/CIPMTwAwinda-v0",
            "download CIP from https://doi.org/10.5281/zenodo.5801928, then: imubench import cip-mtwawinda PATH",
        ),
        DatasetInfo(
            "broad", "real BROAD benchmark, single IMU with optical ground truth (Laidig et al. 2021)",
            1, 2000.0 / 7.0, "imported", "imubench/BROAD-v0",
            "download BROAD from https://github.com/dlaidig/broad, then: imubench import broad PATH/data_hdf5",
        ),
    )
}  # fmt: skip


#: Hardware variants of a synthetic dataset (the same subjects and motions, each a separate file):
#: ``"profile"`` (its documented hardware profile, the default); ``"noise-free"`` (every sensor, mounting and
#: field error off, but the paper's pre-processing kept: the static sensor-to-segment calibration from the
#: subject's imperfect N-pose, the N-pose gyro-bias and magnitude estimates and the resampling still cost
#: degrees); ``"ideal"`` (readings exactly in the segment frame: the true sensor-to-segment rotation, no
#: sensor, mounting, field or calibration error: what the motion alone costs each estimator).
#: ``imubench reproduce --budget`` runs the filters on all three.
HARDWARE_VARIANTS = ("profile", "noise-free", "ideal")


def check_hardware(name: str, hardware: str) -> str:
    """``hardware`` if it is a known variant that ``name`` supports; otherwise a ValueError saying what is."""
    if hardware not in HARDWARE_VARIANTS:
        raise InputError(f"unknown hardware variant {hardware!r}; expected one of {', '.join(HARDWARE_VARIANTS)}")
    if hardware != "profile" and info(name).kind != "synthetic":
        raise InputError(f"dataset {name!r} holds real recordings; only synthetic datasets have a {hardware!r} "
                         f"variant")  # fmt: skip
    return hardware


class DatasetNotFoundError(MissingFileError):
    """A known dataset is not present locally; the message says how to get it."""


def info(name: str) -> DatasetInfo:
    """Catalog row for ``name``; unknown names get close-match suggestions."""
    if name not in DATASETS:
        raise UnknownNameError.of("dataset", name, DATASETS, hint=f"Known datasets: {', '.join(DATASETS)}.")
    return DATASETS[name]


def resolve_scale(name: str, scale: float | str | None) -> float | None:
    """The concrete scale of a synthetic dataset (default when None); None for imported datasets."""
    if info(name).kind != "synthetic":
        if scale is not None:
            raise InputError(f"dataset {name!r} is imported from real recordings and has no scale")
        return None
    from imubench.data import synth

    return synth.resolve_scale(synth.DEFAULT_SCALE if scale is None else scale)


#: Splits a synthetic file may be generated alone (``split_only``): the test split of the fresh-subject seeds, the
#: train split of the seeds that lend extra training subjects (``imubench train --extra-train-seeds``).
PARTIAL_SPLITS = ("test", "train")


def dataset_path(name: str, scale: float | str | None = None, seed: int = 0, hardware: str = "profile",
                 split_only: str | None = None) -> Path:  # fmt: skip
    """Where dataset ``name`` lives (or will live) under the data home (``hardware``: see :data:`HARDWARE_VARIANTS`;
    ``split_only``: the file that holds only that split, e.g. ``..._seed-1_test.h5``)."""
    s = resolve_scale(name, scale)
    check_hardware(name, hardware)
    folder = datasets_dir() / name
    if s is None:
        if split_only is not None:
            raise InputError(f"dataset {name!r} is imported whole; only synthetic datasets have single-split files")
        return folder / f"{name}.h5"
    if split_only is not None and split_only not in PARTIAL_SPLITS:
        raise InputError(f"a single-split file holds one of {', '.join(PARTIAL_SPLITS)}, got {split_only!r}")
    variant = "" if hardware == "profile" else f"_{hardware}"
    part = "" if split_only is None else f"_{split_only}"
    return folder / f"{name}{variant}_scale-{s:g}_seed-{seed}{part}.h5"


def is_present(name: str, scale: float | str | None = None, seed: int = 0) -> bool:
    return dataset_path(name, scale, seed).exists()


#: Size of each synthetic dataset file at scale 1.0 (generator 1.5/1.6), for the free-space check.
FULL_SCALE_BYTES = {"synth-ergowear": 641_000_000, "synth-mtwawinda": 808_000_000}
#: A split's share of a whole file (measured at scale 1), for the free-space check of a single-split file.
SPLIT_FRACTION = {"test": {"synth-ergowear": 0.22, "synth-mtwawinda": 0.26},
                  "train": {"synth-ergowear": 0.70, "synth-mtwawinda": 0.70}}  # fmt: skip


def check_free_space(name: str, path: Path, scale: float | None, split_only: str | None = None) -> None:
    """Refuse to generate when the disk cannot hold the file (plus 10 %): a full disk in the middle of an HDF5
    write can crash the HDF5 library itself instead of raising an error."""
    import shutil

    share = 1.0 if split_only is None else SPLIT_FRACTION[split_only].get(name, 1.0)
    need = int(1.1 * FULL_SCALE_BYTES.get(name, 0) * (scale or 1.0) * share)
    folder = path.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    free = shutil.disk_usage(folder).free
    if need > free:
        raise StorageError(
            f"not enough free space to generate {name} (scale {scale:g}) in {path.parent}: it needs "
            f"about {need / 1e6:.0f} MB, {free / 1e6:.0f} MB are free"
        )


def load_dataset(
    name: str,
    scale: float | str | None = None,
    seed: int = 0,
    generate: bool = True,
    progress: bool = False,
    jobs: int | None = None,
    hardware: str = "profile",
    split_only: str | None = None,
) -> Dataset:
    """Open dataset ``name``; synthetic datasets are generated on first use (deterministic in ``seed``).

    ``scale`` multiplies the synthetic trial durations (``None``: the default scale; ``"small"`` for tests);
    ``jobs`` is the number of generator worker processes (the bytes do not depend on it); ``hardware``
    picks a variant of a synthetic dataset (:data:`HARDWARE_VARIANTS`; a separate file). ``split_only``
    (``"test"``) needs only that split: the whole file when present, else a file generated with that split alone
    (the same trials, a fraction of the time and disk).
    Imported datasets that are absent raise :class:`DatasetNotFoundError` saying how to import them.
    """
    row = info(name)
    path = dataset_path(name, scale, seed, hardware)
    if split_only is not None and not path.exists():
        path = dataset_path(name, scale, seed, hardware, split_only)
    if not path.exists():
        if row.kind != "synthetic" or not generate:
            raise DatasetNotFoundError(f"dataset {name!r} is not present at {path}. To get it: {row.obtain}")
        from imubench.data import synth

        check_free_space(name, path, resolve_scale(name, scale), split_only)
        # A lock, so two processes asking for the same dataset generate it once.
        with file_lock(path.with_suffix(".lock")):
            if not path.exists():
                if progress:
                    variant = "" if hardware == "profile" else f", {hardware} hardware"
                    part = "" if split_only is None else f", {split_only} split only"
                    print(f"{name} is not in the data home yet: generating it (scale {resolve_scale(name, scale):g}, "
                          f"seed {seed}{variant}{part}) -> {path}", file=sys.stderr)  # fmt: skip
                synth.generate_dataset(name, path, scale=resolve_scale(name, scale), seed=seed, progress=progress,
                                       jobs=jobs, hardware=hardware,
                                       splits=None if split_only is None else (split_only,))  # fmt: skip
    return Dataset(path, scale=resolve_scale(name, scale), seed=seed if row.kind == "synthetic" else None)


#: The splits of every simulated dataset (the published subject splits).
SYNTHETIC_SPLITS = ("train", "val", "test")


def open_dataset(dataset: Any, scale: float | str | None = None, seed: int = 0, progress: bool = False,
                 split: str | None = None, jobs: int | None = None) -> Dataset:  # fmt: skip
    """A Dataset from an instance, a catalog name (generated on first use, with a progress bar when
    ``progress``) or a canonical file path.

    ``split``: the one split the caller will use. A simulated dataset that is absent is then generated with that
    split alone when a file may hold it alone (:data:`PARTIAL_SPLITS`; a whole file of the release is used when
    present), and an unknown split is refused before anything is generated. ``jobs``: generator workers.
    """
    if hasattr(dataset, "split") and hasattr(dataset, "sha256"):
        return dataset  # type: ignore[no-any-return]
    if isinstance(dataset, str) and dataset in DATASETS:
        part = None
        if split is not None and DATASETS[dataset].kind == "synthetic":
            if split not in SYNTHETIC_SPLITS:
                raise UnknownNameError(
                    f"unknown split {split!r} of {dataset!r}; expected one of "
                    f"{', '.join(SYNTHETIC_SPLITS)}." + did_you_mean(split, SYNTHETIC_SPLITS)
                )
            part = split if split in PARTIAL_SPLITS else None
        return load_dataset(dataset, scale=scale, seed=seed, progress=progress, jobs=jobs, split_only=part)
    if not isinstance(dataset, str | os.PathLike):
        raise ParameterError(f"dataset must be a name, a path or a Dataset, got {dataset!r}")
    path = Path(dataset)
    if path.suffix in (".h5", ".hdf5") or path.exists():
        return Dataset(path)
    raise UnknownNameError(f"unknown dataset {str(dataset)!r}: neither a known dataset name ({', '.join(DATASETS)}) "
                           "nor a file; pass a name, a path to a canonical .h5 file, or an imubench Dataset."
                           + did_you_mean(dataset, DATASETS))  # fmt: skip
