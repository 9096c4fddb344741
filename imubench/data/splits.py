"""Fixed subject splits (version 1) of the CIP-like datasets, shared by the simulator and the CIP importer.

The paper splits each dataset by subject into train/val/test (Ergowear 15/4/2 subjects, MTw Awinda 7/1/2)
but does not publish which subjects went where, so these lists are our own fixed choice. They never
change within a split version: a new assignment gets a new ``SPLITS_V2`` and a bump of
:data:`SPLITS_VERSION`, so results stay comparable. Subject ids are the CIP folder names
(``subject00`` .. ``subject20`` for Ergowear, ``subject00`` .. ``subject09`` for MTw Awinda); the synthetic
datasets use the same ids, so one assignment serves both. Training splits contain only the
:data:`TRAIN_SEQUENCES` trial types (calibration and validation trials have little whole-body motion).
"""

from __future__ import annotations

from imubench.errors import UnknownNameError

SPLITS_VERSION = "v1"

#: Trial types allowed in a training split (the paper's "Data Splits" section).
TRAIN_SEQUENCES: tuple[str, ...] = ("task", "circuit", "sequence", "random")

#: Every trial type of each dataset (MTw Awinda has no validation trials).
SEQUENCES: dict[str, tuple[str, ...]] = {
    "ergowear": ("calibration", "task", "circuit", "sequence", "random", "validation"),
    "mtwawinda": ("calibration", "task", "circuit", "sequence", "random"),
}


def _ids(numbers: list[int]) -> list[str]:
    return [f"subject{i:02d}" for i in numbers]


SPLITS_V1: dict[str, dict[str, list[str]]] = {
    "ergowear": {
        "train": _ids([0, 1, 2, 4, 5, 7, 9, 10, 11, 13, 15, 16, 18, 19, 20]),
        "val": _ids([3, 8, 12, 17]),
        "test": _ids([6, 14]),
    },
    "mtwawinda": {
        "train": _ids([0, 1, 3, 5, 6, 7, 9]),
        "val": _ids([4]),
        "test": _ids([2, 8]),
    },
}


def subject_split(dataset: str, subject: str) -> str:
    """The split (``"train"``, ``"val"`` or ``"test"``) of ``subject`` in ``dataset`` ("ergowear"/"mtwawinda")."""
    splits = SPLITS_V1.get(_family(dataset))
    assert splits is not None
    for name, subjects in splits.items():
        if subject in subjects:
            return name
    known = sorted(s for v in splits.values() for s in v)
    raise UnknownNameError(f"subject {subject!r} is not in the {dataset} split lists; known subjects: {known}")


def _family(dataset: str) -> str:
    """Map a dataset name (``synth-ergowear``, ``cip-mtwawinda``, ``ergowear``...) to its split family."""
    for fam in SPLITS_V1:
        if dataset == fam or dataset.endswith("-" + fam):
            return fam
    raise UnknownNameError(f"no subject splits for dataset {dataset!r}; expected a name ending in {sorted(SPLITS_V1)}")


def splits_for(dataset: str) -> dict[str, list[str]]:
    """Copy of the v1 subject lists ``{split: [subject ids]}`` for ``dataset`` (any CIP-like name)."""
    return {k: list(v) for k, v in SPLITS_V1[_family(dataset)].items()}
