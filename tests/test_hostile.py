"""Hostile and broken inputs (issue 12): each gets a clear error naming what was wrong, and nothing on disk
changes (every file of the data home and the leaderboard compared byte for byte before and after).

One or more cases per class of the issue: 1 untrusted files never execute code, 2 a submission cannot
break or forge the board, 3 causality over whole trials, 4 damage is detected, 5 no forced huge
allocations, 6 OS failures are one-line errors, 7 nothing is silently lost, 8 nothing is written outside
the data home, 9 imports refuse nonsense, 10 user errors are never tracebacks.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import warnings
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest
from test_results import ToyTilt, make_toy_dataset

from imubench import errors, leaderboard
from imubench.data import Dataset
from imubench.harness import EvaluationError, evaluate
from imubench.results import write_predictions


def snapshot(*roots: Path) -> dict[str, bytes]:
    """Every regular file under ``roots`` and its bytes."""
    out = {}
    for root in roots:
        for p in sorted(Path(root).rglob("*")):
            if p.is_file() and not p.name.endswith(".lock"):
                out[str(p)] = p.read_bytes()
    return out


@pytest.fixture()
def toy(tmp_path: Path) -> Dataset:
    return make_toy_dataset(tmp_path / "data" / "toy.h5", n_test=3, t=400)


@pytest.fixture()
def board(tmp_path: Path, toy: Dataset) -> Path:
    """A leaderboard holding one honest entry."""
    d = tmp_path / "lb"
    res = evaluate(ToyTilt(), toy, progress=False, out_dir=tmp_path / "res")
    leaderboard.write_entry(res, directory=d)
    leaderboard.write_markdown(directory=d)
    return d


def honest_predictions(toy: Dataset, path: Path, **ds_override: Any) -> Path:
    res = evaluate(ToyTilt(), toy, progress=False, out_dir=path.parent / "honest")
    arrays = dict(h5py.File(res.files["predictions"], "r")["trials"].items())
    arrays = {k: v[()] for k, v in arrays.items()}
    rec = {**res.dataset, **ds_override}
    return write_predictions(path, arrays, dataset=rec, split=res.split)


def one_line(err: BaseException) -> str:
    """The error as the CLI prints it; asserts it is an ImubenchError (never a bug's traceback)."""
    assert isinstance(err, errors.ImubenchError), type(err)
    return str(err)


# -------------------------------------------------------------------------------------------- class 1


class _Evil:
    """Unpickling this creates a file: proof that a loader ran code from the file."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple[Any, ...]:
        return (open, (str(self.marker), "w"))


def test_1_a_pickled_npz_is_refused_without_running_its_code(tmp_path: Path) -> None:
    from imubench.data.importers.cip import import_cip

    marker = tmp_path / "pwned"
    npz = tmp_path / "ErgowearDataset.npz"
    np.savez(npz, imus_acc=np.array([_Evil(marker)], dtype=object))
    before = snapshot(tmp_path)
    with pytest.raises(errors.ImubenchError, match=r"refused global (io|builtins)\.open") as e:
        import_cip("ergowear", npz, dest=tmp_path / "out.h5", progress=False)
    assert str(npz) in one_line(e.value)
    after = snapshot(tmp_path)
    after.pop(str(tmp_path / "out.import-report.json"), None)  # the import report is written by design
    assert not marker.exists() and after == before and not (tmp_path / "out.h5").exists()


def test_1_no_loader_in_the_package_unpickles() -> None:
    root = Path(__file__).resolve().parents[1]
    src = [p for d in ("imubench", "baselines") for p in (root / d).rglob("*.py")]
    bad = [f"{p}:{i}" for p in src for i, line in enumerate(p.read_text().splitlines(), 1)
           if "allow_pickle=True" in line or "pickle.load" in line or "weights_only=False" in line
           or ("torch.load(" in line and "weights_only=True" not in line)]  # fmt: skip
    assert bad == []


# -------------------------------------------------------------------------------------------- class 2


@pytest.mark.parametrize(
    ("meta", "needle"),
    [
        ({"trained_on": [{"a": 1}]}, "trained_on[0] must be a string"),
        ({"version": "1 | 0.00 ± 0.00 |\n| 1"}, "control character or '|'"),
        ({"description": "x" * 5000}, "at most 500"),
        ({"params": {"beta": {"nested": 1}}}, "params['beta']"),
        ({"family": "<script>"}, "family"),
    ],
)
def test_2_malformed_metadata_is_rejected_before_anything_is_written(toy: Dataset, board: Path, tmp_path: Path,
                                                                     meta: dict, needle: str) -> None:  # fmt: skip
    preds = honest_predictions(toy, tmp_path / "p.h5")
    before = snapshot(board)
    with pytest.raises(leaderboard.SubmissionError) as e:
        leaderboard.submit(preds, "mine", meta=meta, directory=board, dataset=toy)
    assert needle in one_line(e.value)
    assert snapshot(board) == before


def test_2_a_null_dataset_hash_is_a_rejection(toy: Dataset, board: Path, tmp_path: Path) -> None:
    preds = honest_predictions(toy, tmp_path / "p.h5", sha256=None)
    before = snapshot(board)
    with pytest.raises(leaderboard.SubmissionError, match="lacks 'sha256'"):
        leaderboard.submit(preds, "mine", directory=board, dataset=toy)
    assert snapshot(board) == before


def test_2_rendered_cells_are_escaped(toy: Dataset, tmp_path: Path) -> None:
    res = evaluate(ToyTilt(), toy, progress=False, out_dir=tmp_path / "res").to_dict()
    res["estimator"]["version"] = "1|fake|row\n| 1 | x"  # an entry written by hand, bypassing submit
    d = tmp_path / "lb"
    leaderboard.write_entry(res, directory=d)
    md = leaderboard.leaderboard(fmt="md", directory=d)
    table_lines = [ln for ln in md.splitlines() if ln.startswith("|") and "toy" not in ln]
    assert all("fake\\|row" in ln for ln in table_lines if "fake" in ln)
    assert not any(ln.startswith("| 1 | x") for ln in md.splitlines())


def test_2_one_malformed_entry_on_disk_is_skipped_not_fatal(board: Path) -> None:
    entry = next((board / "entries").rglob("*.json"))
    bad = entry.with_name("evil__1.json")
    d = json.loads(entry.read_text())
    d["estimator"]["trained_on"] = [{"a": 1}]
    bad.write_text(json.dumps(d))
    with pytest.warns(UserWarning, match="evil__1.json"):
        rows = leaderboard.load_rows(board)
    assert [r.name for r in rows] == ["ToyTilt"]


# -------------------------------------------------------------------------------------------- class 3


class LooksAheadFrom(ToyTilt):
    """Equals stepping until sample ``start``, then uses the sample 3 ahead (an invisible look-ahead)."""

    start = 200

    def estimate(self, acc, gyr, mag, dt):  # type: ignore[no-untyped-def]
        q = super().estimate(acc, gyr, mag, dt)
        j = np.arange(q.shape[0])
        late = j >= self.start
        q[late] = q[np.minimum(j + 3, q.shape[0] - 1)[late]]
        return q


class LooksAheadLater(LooksAheadFrom):
    """Looks ahead from sample 100 only in trials longer than the first (400 samples): the probe trial is clean."""

    start = 100

    def estimate(self, acc, gyr, mag, dt):  # type: ignore[no-untyped-def]
        if acc.shape[0] <= 400:
            return ToyTilt.estimate(self, acc, gyr, mag, dt)
        return super().estimate(acc, gyr, mag, dt)


def test_3_a_look_ahead_from_sample_200_fails_the_evaluation(toy: Dataset, tmp_path: Path) -> None:
    from imubench.harness import StreamMismatchError

    out = tmp_path / "res"
    with pytest.raises(StreamMismatchError, match="differs from stepping") as e:  # the whole probe trial
        evaluate(LooksAheadFrom(), toy, progress=False, out_dir=out)
    one_line(e.value)
    six = make_toy_dataset(tmp_path / "six" / "toy.h5", n_test=6, t=400)
    with pytest.raises(EvaluationError, match="cut after sample") as e2:  # the prefix check of every trial
        evaluate(LooksAheadLater(), six, progress=False, out_dir=out)
    assert "uses samples after the one it estimates" in one_line(e2.value)
    assert not out.exists() or not any(out.iterdir())  # no result, no predictions


def test_3_an_honest_fast_path_passes_and_the_check_is_recorded(toy: Dataset, tmp_path: Path) -> None:
    r = evaluate(ToyTilt(), toy, progress=False, out_dir=tmp_path / "res")
    prefix = r.provenance["stream_check"]["prefix"]
    assert prefix["n_trials_checked"] == prefix["n_trials"] == 3 and prefix["max_abs_diff"] <= 1e-6
    assert r.provenance["stream_check"]["n_samples"] == toy.trial(toy.split("test")[0]).n_samples  # whole trial


# -------------------------------------------------------------------------------------------- class 4


def _cache_files(home: Path) -> list[Path]:
    return sorted((home / "cache" / "jobs").rglob("*.npz"))


@pytest.mark.parametrize("damage", ["truncate", "empty", "alter"])
def test_4_a_damaged_job_cache_entry_is_recomputed_with_a_warning(
    toy: Dataset, isolated_home: Path, damage: str
) -> None:
    from imubench.estimators.recipe import resolve_estimator
    from imubench.harness import RunOptions, run_jobs
    from imubench.harness.jobs import JobStats

    spec = resolve_estimator(ToyTilt())
    calls = [(spec, toy, tid) for tid in toy.split("test")]
    kw = {"options": RunOptions("local", 1), "progress": False, "cache": True}
    clean = run_jobs(calls, stats=JobStats(), **kw)  # no results file to keep them: the job cache does
    victim = _cache_files(isolated_home)[0]
    if damage == "truncate":
        victim.write_bytes(victim.read_bytes()[:100])
    elif damage == "empty":
        victim.write_bytes(b"")
    else:  # altered values, old checksum kept
        with np.load(victim) as z:
            parts = {k: z[k] for k in z.files}
        parts["q"] = parts["q"][::-1].copy()
        np.savez(victim.with_suffix(""), **parts)
    stats = JobStats()
    with pytest.warns(UserWarning, match="damaged job cache entry"):
        again = run_jobs(calls, stats=stats, **kw)
    assert stats.n_computed == 1 and stats.n_cached == len(calls) - 1
    assert all(np.array_equal(again[k].q, clean[k].q) for k in clean)


@pytest.mark.parametrize("damage", ["truncate", "empty", "alter"])
def test_4_a_damaged_predictions_store_is_recomputed_with_a_warning(
    toy: Dataset, tmp_path: Path, isolated_home: Path, damage: str
) -> None:
    clean = evaluate(ToyTilt(), toy, progress=False, out_dir=tmp_path, cache=True)
    store = Path(clean.files["predictions"])
    assert _cache_files(isolated_home) == []  # the results file keeps the jobs, once
    if damage == "truncate":
        store.write_bytes(store.read_bytes()[:1000])
    elif damage == "empty":
        store.write_bytes(b"")
    else:  # altered values, the job record's checksum kept
        with h5py.File(store, "r+") as f:
            arr = f["trials"][toy.split("test")[0]]
            arr[...] = arr[()][::-1]
    with pytest.warns(UserWarning, match="damaged"):
        again = evaluate(ToyTilt(), toy, progress=False, out_dir=tmp_path, cache=True)
    assert again.summary["qad_mean_deg"] == clean.summary["qad_mean_deg"]
    assert again.timing["n_cached"] == (2 if damage == "alter" else 0)


def test_4_data_altered_inside_a_trial_is_refused_on_read(toy: Dataset) -> None:
    tid = toy.split("test")[0]
    with h5py.File(toy.path, "r+") as f:
        f["trials"][tid]["acc"][10, 0, 0] += 0.5
    with pytest.raises(errors.ImubenchError, match="do not match the sha256 stored with it"):
        Dataset(toy.path).trial(tid)


# -------------------------------------------------------------------------------------------- class 5


def test_5_a_small_file_declaring_a_huge_array_is_refused_before_reading(toy: Dataset, board: Path,
                                                                         tmp_path: Path) -> None:  # fmt: skip
    path = tmp_path / "huge.h5"
    with h5py.File(path, "w") as f:
        f.attrs["imubench_predictions"] = 1
        f.attrs["dataset"] = json.dumps({"name": toy.name, "sha256": toy.sha256})
        f.attrs["split"] = json.dumps({"name": "test"})
        for tid in toy.split("test"):  # 8 GB declared, nothing written: a few KB on disk
            f.create_dataset(f"trials/{tid}", shape=(500_000_000, 1, 4), dtype="f4", chunks=(1000, 1, 4))
    assert path.stat().st_size < 100_000
    before = snapshot(board)
    with pytest.raises(leaderboard.SubmissionError, match=r"shape \(500000000, 1, 4\)"):
        leaderboard.submit(path, "huge", directory=board, dataset=toy)
    assert snapshot(board) == before


def test_5_an_ergowear_packet_jump_is_refused_before_allocating() -> None:
    from imubench.data.importers.cip_raw import _reindex

    packets = np.array([0, 1, 2, 3_000_000_000])
    with pytest.raises(errors.ImubenchError, match="corrupt packet counter"):
        _reindex(packets, np.zeros((4, 9, 9)), 0, 3_000_000_000, Path("data_1.csv"))


# -------------------------------------------------------------------------------------------- class 6


def test_6_a_data_home_that_is_a_file_is_a_one_line_error(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from imubench.paths import datasets_dir

    home = tmp_path / "home"
    home.write_text("not a folder")
    monkeypatch.setenv("IMUBENCH_HOME", str(home))
    with pytest.raises(errors.StorageError, match="is a file, expected a folder"):
        datasets_dir()
    assert home.read_text() == "not a folder"


def test_6_a_name_too_long_is_a_one_line_error_and_leaves_no_tmp(tmp_path: Path) -> None:
    from imubench.io import atomic_write_text

    with pytest.raises(errors.StorageError, match="cannot write"):
        atomic_write_text(tmp_path / ("x" * 300), "data")
    assert list(tmp_path.iterdir()) == []


def test_6_stale_tmp_files_are_cleaned_and_ignored_by_git(tmp_path: Path) -> None:
    from imubench.io import clean_stale_tmp

    stale = tmp_path / ".entry.json.abc123.tmp"
    stale.write_text("half")
    os.utime(stale, (0, 0))
    fresh = tmp_path / ".other.json.def456.tmp"
    fresh.write_text("in progress")
    assert clean_stale_tmp(tmp_path) == 1 and not stale.exists() and fresh.exists()
    root = Path(__file__).resolve().parents[1]
    if (root / ".git").exists():
        res = subprocess.run(["git", "check-ignore", "-q", "leaderboard/entries/.x.json.abc.tmp"], cwd=root)
        assert res.returncode == 0


# -------------------------------------------------------------------------------------------- class 7


def test_7_results_are_keyed_by_parameters(toy: Dataset, tmp_path: Path) -> None:
    out = tmp_path / "res"
    a = evaluate(ToyTilt(yaw_deg=5.0), toy, progress=False, out_dir=out)
    b = evaluate(ToyTilt(yaw_deg=30.0), toy, progress=False, out_dir=out)
    assert a.files["result"] != b.files["result"] and Path(a.files["result"]).exists()
    assert json.loads(Path(a.files["result"]).read_text())["estimator"]["params"]["yaw_deg"] == 5.0


def test_7_generate_force_validates_before_deleting(monkeypatch: pytest.MonkeyPatch, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    from imubench.data.catalog import dataset_path

    monkeypatch.setenv("IMUBENCH_HOME", str(tmp_path / "home"))
    path = dataset_path("synth-ergowear", "small", 0)
    path.parent.mkdir(parents=True)
    path.write_bytes(b"precious")
    code, err = run_cli(monkeypatch, capsys, "generate", "synth-ergowear", "--scale", "small", "--force",
                        "--jobs", "0")  # fmt: skip
    assert code == 2 and "jobs must be an integer >= 1" in err
    assert path.read_bytes() == b"precious"


# -------------------------------------------------------------------------------------------- class 8


class _Odd(ToyTilt):
    version = "1/../../../escape"


def test_8_names_never_write_outside_the_data_home(toy: Dataset, isolated_home: Path) -> None:
    r = evaluate(_Odd(), toy, progress=False, cache=True)
    written = [Path(p) for p in r.files.values()]
    results = (isolated_home / "results").resolve()
    assert all(p.resolve().is_relative_to(results) for p in written[:2])
    assert not (isolated_home.parent / "escape").exists()
    assert all(p.resolve().is_relative_to(isolated_home.resolve()) for p in isolated_home.rglob("*"))
    assert all(p.parent.parent == results for p in written[:2])  # no sub-folders made from the version


# -------------------------------------------------------------------------------------------- class 9


def test_9_a_random_broad_file_and_a_zero_reference_are_refused(tmp_path: Path) -> None:
    from imubench.data.importers.broad import read_broad_file

    junk = tmp_path / "01_junk.hdf5"
    junk.write_bytes(np.random.default_rng(0).bytes(4096))
    with pytest.raises(errors.ImubenchError, match="not a readable HDF5 file"):
        read_broad_file(junk)
    zero = tmp_path / "02_zero.hdf5"
    with h5py.File(zero, "w") as f:
        n = 500
        for k in ("imu_acc", "imu_gyr", "imu_mag"):
            f[k] = np.ones((n, 3))
        f["opt_quat"] = np.zeros((n, 4))
        f["movement"] = np.ones(n)
    with pytest.raises(errors.ImubenchError, match="opt_quat row 0 has norm 0"):
        read_broad_file(zero)


def test_9_an_entry_without_a_score_never_outranks_one_with_a_score(toy: Dataset, tmp_path: Path) -> None:
    d = tmp_path / "lb"
    res = evaluate(ToyTilt(), toy, progress=False, out_dir=tmp_path / "res").to_dict()
    leaderboard.write_entry(res, directory=d)
    res["estimator"]["name"] = "AAA-unscored"
    res["summary"]["qad_mean_deg"] = None
    leaderboard.write_entry(res, directory=d)
    rows = leaderboard.load_rows(d)
    assert [(r.name, r.rank) for r in rows] == [("ToyTilt", 1), ("AAA-unscored", None)]


# -------------------------------------------------------------------------------------------- class 10


def run_cli(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str]:
    """Run ``imubench argv`` through the real entry point; returns (exit code, stderr)."""
    import imubench.cli as cli

    monkeypatch.setattr(sys, "argv", ["imubench", *argv])
    capsys.readouterr()
    try:
        cli.main()
        code = 0
    except SystemExit as ex:
        code = int(ex.code or 0)
    return code, capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["compare", "no-such-a", "no-such-b"], "no result or leaderboard entry"),
        (["compare", "a", "b", "--n-boot", "0"], "n_boot must be a positive"),
        (["evaluate", "madgwick-mrag", "-d", "synth-ergowear", "--scale", "small"], "Did you mean 'madgwick-marg'"),
        (["evaluate", "madgwick-marg", "-d", "synth-ergowear", "--scale", "small", "--jobs", "-3"], "jobs must be"),
        (["evaluate", "madgwick-marg", "-d", "synth-ergowaer"], "Did you mean 'synth-ergowear'"),
        (["evaluate", "madgwick-marg", "-d", "synth-ergowear", "--scale", "small", "-p", "nope=1"], "nope"),
        (["tune", "madgwick-marg", "-d", "synth-ergowear", "--scale", "small", "-g", "nope=1:2:2"], "no parameter"),
        (["submit", "/nonexistent.h5", "--name", "x"], "file not found"),
        (["leaderboard", "--format", "json", "--dataset", "synth-ergowaer"], ""),
    ],
)
def test_10_user_errors_are_one_line_never_tracebacks(monkeypatch: pytest.MonkeyPatch,
                                                      capsys: pytest.CaptureFixture[str], argv: list[str],
                                                      needle: str) -> None:  # fmt: skip
    try:
        code, err = run_cli(monkeypatch, capsys, *argv)
    except BaseException as exc:  # noqa: BLE001 - a traceback is exactly the failure this test looks for
        pytest.fail(f"{argv} raised {type(exc).__name__}: {exc}")
    assert "Traceback" not in err
    if needle:
        assert code == 2 and err.startswith("error: ") and needle in err, err


class _RaisesInStep(ToyTilt):
    def step(self, acc, gyr, mag, dt):  # type: ignore[no-untyped-def]
        raise RuntimeError("boom in step")


def test_10_an_estimator_raising_in_the_probe_is_a_job_failure_report(toy: Dataset, tmp_path: Path) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(EvaluationError, match="boom in step") as e:
            evaluate(_RaisesInStep(), toy, progress=False, out_dir=tmp_path / "r")
    assert "(stream check / latency)" in one_line(e.value)


def test_6_a_full_disk_is_refused_before_generating(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    import shutil
    from collections import namedtuple

    from imubench.data import load_dataset

    monkeypatch.setenv("IMUBENCH_HOME", str(tmp_path / "home"))
    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda _: usage(10**9, 10**9 - 1000, 1000))
    with pytest.raises(errors.StorageError, match="not enough free space"):
        load_dataset("synth-ergowear", scale="small")
    assert not list((tmp_path / "home").rglob("*.h5"))
