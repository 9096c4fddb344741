"""The canonical dataset format: round trip, content hash, and one clear error per malformed case."""

from __future__ import annotations

import hashlib
from pathlib import Path

import h5py
import numpy as np
import pytest

from imubench import rotations as rot
from imubench.data import Dataset, DatasetFormatError, DatasetMeta, DatasetWriter, Trial, TrialValidationError
from imubench.data.format import read_trial, verify

SEGMENTS = ("pelvis", "t8", "neck")


def make_trial(tid: str, seed: int, t: int = 120, with_optional: bool = True) -> Trial:
    rng = np.random.default_rng(seed)
    s = len(SEGMENTS)
    return Trial(
        id=tid, subject="subject00", sequence="task", repetition="rep1", fs=60.0, segments=SEGMENTS,
        acc=rng.normal(size=(t, s, 3)).astype(np.float32), gyr=rng.normal(size=(t, s, 3)).astype(np.float32),
        mag=rng.normal(size=(t, s, 3)).astype(np.float32),
        quat=rot.normalize(rng.normal(size=(t, s, 4))).astype(np.float32),
        pos=rng.normal(size=(t, s, 3)).astype(np.float32) if with_optional else None,
        mask=(rng.random(t) > 0.3) if with_optional else None,
        time=np.arange(t) / 60.0 if with_optional else None,
    )  # fmt: skip


def write(path: Path, trials: list[Trial], splits: dict[str, list[str]] | None = None) -> str:
    meta = DatasetMeta(name="toy", version="1", fs=60.0, segments=SEGMENTS,
                       splits=splits or {"test": [t.id for t in trials]}, provenance={"seed": 3})  # fmt: skip
    with DatasetWriter(path, meta) as w:
        for t in trials:
            w.add(t)
    return w.sha256


def test_round_trip_is_identical(tmp_path: Path) -> None:
    trials = [make_trial("a", 1), make_trial("b", 2, with_optional=False)]
    digest = write(tmp_path / "d.h5", trials)
    ds = Dataset(tmp_path / "d.h5")
    assert ds.sha256 == digest == verify(ds.path)
    assert ds.splits == {"test": ["a", "b"]}
    for orig in trials:
        back = ds.trial(orig.id)
        for name in ("acc", "gyr", "mag", "quat", "pos", "mask", "time"):
            a, b = getattr(orig, name), getattr(back, name)
            if a is None:
                assert b is None
            else:
                np.testing.assert_array_equal(a, b)
        assert (back.subject, back.sequence, back.repetition, back.fs) == ("subject00", "task", "rep1", 60.0)


def test_same_content_gives_same_bytes_and_hash(tmp_path: Path) -> None:
    h1 = write(tmp_path / "1.h5", [make_trial("a", 1)])
    h2 = write(tmp_path / "2.h5", [make_trial("a", 1)])
    h3 = write(tmp_path / "3.h5", [make_trial("a", 2)])
    assert h1 == h2 != h3
    b1, b2 = ((tmp_path / f"{i}.h5").read_bytes() for i in (1, 2))
    assert hashlib.sha256(b1).digest() == hashlib.sha256(b2).digest()


def test_failed_write_leaves_nothing_and_keeps_old_file(tmp_path: Path) -> None:
    path = tmp_path / "d.h5"
    write(path, [make_trial("a", 1)])
    before = path.read_bytes()
    bad = make_trial("b", 2)
    bad.acc[5, 1, 2] = np.nan
    with pytest.raises(TrialValidationError, match=r"trial 'b', field 'acc'"):
        write(path, [make_trial("a", 1), bad])
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.h5"]


def test_splits_must_name_added_trials(tmp_path: Path) -> None:
    with pytest.raises(DatasetFormatError, match="never added"):
        write(tmp_path / "d.h5", [make_trial("a", 1)], splits={"test": ["a", "zzz"]})


@pytest.mark.parametrize(
    ("mutate", "match"),
    [
        (lambda g: g.__delitem__("mag"), r"trial 'a', field 'mag': missing"),
        (lambda g: (g.__delitem__("acc"), g.create_dataset("acc", data=np.zeros((120, 2, 3), np.float32))),
         r"trial 'a', field 'acc': expected shape \(120, 3, 3\)"),
        (lambda g: g["gyr"].__setitem__((7, 0, 1), np.nan), r"trial 'a', field 'gyr': non-finite value at sample 7"),
        (lambda g: g["quat"].__setitem__((9, 2), np.array([2.0, 0, 0, 0], np.float32)),
         r"trial 'a', field 'quat': reference quaternion not unit at sample 9, segment 2"),
    ],
)  # fmt: skip
def test_malformed_trial_raises_naming_trial_and_field(tmp_path: Path, mutate, match: str) -> None:
    path = tmp_path / "d.h5"
    write(path, [make_trial("a", 1)])
    with h5py.File(path, "r+") as f:
        mutate(f["trials"]["a"])
    with pytest.raises(DatasetFormatError, match=match):
        read_trial(path, "a")


def test_nan_reference_rows_are_allowed(tmp_path: Path) -> None:
    trial = make_trial("a", 1)
    trial.quat[10:20, 0] = np.nan  # optical dropout, as in BROAD
    write(tmp_path / "d.h5", [trial])
    assert np.isnan(Dataset(tmp_path / "d.h5").trial("a").quat[15, 0]).all()


def test_truncated_file_is_a_clear_error(tmp_path: Path) -> None:
    path = tmp_path / "d.h5"
    write(path, [make_trial("a", 1)])
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(DatasetFormatError, match="truncated or corrupt"):
        Dataset(path)


def test_tampered_data_fails_verification(tmp_path: Path) -> None:
    path = tmp_path / "d.h5"
    write(path, [make_trial("a", 1)])
    with h5py.File(path, "r+") as f:
        f["trials"]["a"]["acc"][0, 0, 0] += 1.0
    with pytest.raises(DatasetFormatError, match="content hash mismatch"):
        verify(path)


def test_not_a_dataset(tmp_path: Path) -> None:
    path = tmp_path / "other.h5"
    with h5py.File(path, "w") as f:
        f.create_dataset("x", data=[1, 2])
    with pytest.raises(DatasetFormatError, match="not a canonical imubench dataset"):
        Dataset(path)


def test_dataset_pickles_as_a_path(tmp_path: Path) -> None:
    import pickle

    write(tmp_path / "d.h5", [make_trial("a", 1)])
    ds = pickle.loads(pickle.dumps(Dataset(tmp_path / "d.h5")))
    assert ds.trial("a").n_samples == 120
    assert ds.split_summary() == {"test": {"subjects": 1, "trials": 1, "samples": 120}}
    with pytest.raises(KeyError, match="no split 'val'"):
        ds.split("val")
