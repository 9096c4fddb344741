"""The harness: evaluate writes consistent files, refuses a fast path that stepping does not reproduce,
runs in processes with the same result, and run_baselines resumes without recomputing finished jobs."""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from test_results import ToyTilt, make_toy_dataset

from imubench import harness
from imubench.data import Dataset
from imubench.estimators import register_estimator, unregister_estimator
from imubench.estimators.recipe import resolve_estimator
from imubench.results import read_predictions, score_predictions
from imubench.studies import suite


@pytest.fixture(scope="module")
def toy(tmp_path_factory: pytest.TempPathFactory) -> Dataset:
    return make_toy_dataset(tmp_path_factory.mktemp("toyh") / "toy.h5")


@pytest.fixture()
def toy_registered() -> Iterator[list[str]]:
    names = ["toy-tilt-a", "toy-tilt-b"]
    register_estimator(names[0], ToyTilt, version="1", family="classical", params={"yaw_deg": 5.0})
    register_estimator(names[1], ToyTilt, version="1", family="classical", params={"yaw_deg": 20.0},
                       trained_on=["toy:test"])  # fmt: skip
    yield names
    for n in names:
        unregister_estimator(n)
    ToyTilt.fail_lengths = set()


class Drifting(ToyTilt):
    """A broken fast path: ``estimate`` adds a tiny drift that stepping does not have."""

    def estimate(self, acc, gyr, mag, dt):  # type: ignore[no-untyped-def]
        q = self._q(acc)
        q[:, :, 1] += 1e-4 * np.arange(len(q))[:, None]
        return q / np.linalg.norm(q, axis=-1, keepdims=True)


class NoFastPath:
    """A plain object (no BaseEstimator, no estimate): stepping only."""

    def reset(self, spec):  # type: ignore[no-untyped-def]
        self.n = spec.n_segments

    def step(self, acc, gyr, mag, dt):  # type: ignore[no-untyped-def]
        return np.tile([1.0, 0.0, 0.0, 0.0], (self.n, 1))


def test_evaluate_writes_result_and_predictions_that_rescore_identically(toy: Dataset, tmp_path: Path) -> None:
    r = harness.evaluate(ToyTilt(yaw_deg=5.0), toy, progress=False, out_dir=tmp_path)
    assert Path(r.files["result"]).exists() and Path(r.files["predictions"]).exists()
    again = score_predictions(read_predictions(r.files["predictions"]), toy)
    assert again["summary"] == {k: r.summary[k] for k in again["summary"]}
    assert again["per_trial"] == r.per_trial
    assert r.estimator["name"] == "ToyTilt" and r.estimator["params"] == {"yaw_deg": 5.0}
    assert r.provenance["stream_check"]["checked"] and r.provenance["stream_check"]["max_abs_diff"] <= 1e-6
    assert r.summary["latency_ms_median"] > 0
    assert harness.LATENCY_MIN_STEPS <= r.timing["latency_n_steps"] <= harness.LATENCY_STEPS  # a time budget
    assert r.timing["latency_ms_q25"] <= r.summary["latency_ms_median"] <= r.timing["latency_ms_q75"]
    assert r.summary["throughput_samples_per_s"] > 0
    assert [p["trial"] for p in r.per_trial] == toy.split("test")


def test_the_harness_predictions_file_is_compressed_and_keeps_each_job(toy: Dataset, tmp_path: Path) -> None:
    import h5py

    from imubench.results import stored_sha256

    r = harness.evaluate(ToyTilt(yaw_deg=5.0), toy, progress=False, out_dir=tmp_path, cache=True)
    path = r.files["predictions"]
    with h5py.File(path, "r") as f:
        arr = f["trials"][toy.split("test")[0]]
        assert arr.compression == "lzf" and arr.shuffle and arr.dtype == np.float32
        assert {"compute_s", "job_sha256", "prefix"} <= set(arr.attrs)
    assert stored_sha256(path) == r.provenance["predictions_sha256"]
    files = (Path(path), Path(r.files["result"]))
    before = [f.stat().st_mtime_ns for f in files]
    again = harness.evaluate(ToyTilt(yaw_deg=5.0), toy, progress=False, out_dir=tmp_path, cache=True)
    # Every job came from the file and this very code scored them: neither file is written again.
    assert [f.stat().st_mtime_ns for f in files] == before and again.to_dict() == r.to_dict()
    assert r.provenance["scorer_sha256"] == harness.evaluation.scorer_sha256()


class EditedTilt(ToyTilt):
    """ToyTilt whose code a test "edits" (``extra_deg``, a class attribute: not a parameter, not the version)."""

    extra_deg = 0.0

    def _q(self, acc: np.ndarray) -> np.ndarray:
        turned = ToyTilt(self.yaw_deg + type(self).extra_deg)
        return turned._q(acc)


def test_jobs_of_other_code_are_computed_again_into_the_same_files(toy: Dataset, tmp_path: Path,
                                                                  monkeypatch: pytest.MonkeyPatch) -> None:  # fmt: skip
    spec = resolve_estimator(EditedTilt(yaw_deg=5.0))
    r = harness.evaluate(spec, toy, progress=False, out_dir=tmp_path, cache=True)
    monkeypatch.setattr(EditedTilt, "extra_deg", 10.0)  # an edit without a version bump: other code, other hash
    edited = dataclasses.replace(spec, code_sha256="0" * 64)
    again = harness.evaluate(edited, toy, progress=False, out_dir=tmp_path, cache=True)
    # Neither the job cache nor the predictions file served the old code's jobs: the new code ran.
    fresh = harness.evaluate(EditedTilt(yaw_deg=5.0), toy, progress=False, out_dir=tmp_path / "fresh", cache=False)
    assert again.per_trial == fresh.per_trial != r.per_trial
    assert again.files == r.files and sorted(p.name for p in tmp_path.iterdir() if p.is_file()) == sorted(
        Path(f).name for k, f in r.files.items() if k != "dataset"
    )  # replaced, not left beside the new ones
    files = [Path(f) for k, f in again.files.items() if k != "dataset"]
    before = [f.stat().st_mtime_ns for f in files]
    third = harness.evaluate(edited, toy, progress=False, out_dir=tmp_path, cache=True)
    # The new code's jobs are served from its file and its result kept: nothing is written again.
    assert [f.stat().st_mtime_ns for f in files] == before and third.to_dict() == again.to_dict()


def test_a_result_is_scored_again_when_the_scorer_changed(toy: Dataset, tmp_path: Path,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:  # fmt: skip
    r = harness.evaluate(ToyTilt(yaw_deg=5.0), toy, progress=False, out_dir=tmp_path, cache=True)
    res = Path(r.files["result"])
    before = res.stat().st_mtime_ns
    monkeypatch.setattr(harness.evaluation, "scorer_sha256", lambda: "another scorer")
    again = harness.evaluate(ToyTilt(yaw_deg=5.0), toy, progress=False, out_dir=tmp_path, cache=True)
    assert res.stat().st_mtime_ns != before and again.provenance["scorer_sha256"] == "another scorer"
    assert again.per_trial == r.per_trial and again.timing["n_cached"] == len(toy.split("test"))


def test_the_main_job_generates_only_the_split_it_scores(isolated_home: Path) -> None:
    from imubench.data.catalog import dataset_path

    report = suite.run_baselines(datasets=["synth-mtwawinda"], scale="small", estimators=["integral"],
                                 progress=False, jobs=1)  # fmt: skip
    assert report.ok
    folder = dataset_path("synth-mtwawinda", "small").parent
    assert [p.name for p in folder.glob("*.h5")] == [dataset_path("synth-mtwawinda", "small", split_only="test").name]
    whole = Dataset(dataset_path("synth-mtwawinda", "small", split_only="test"))
    assert {k for k, v in whole.splits.items() if v} == {"test"} and report.results[0].dataset[
        "release"
    ] == whole.release
    # The same release as the whole file, and the same trials: its fingerprint matches the whole file's exactly.
    from imubench.data import load_dataset
    from imubench.data.release import cached_fingerprint, compare

    full = load_dataset("synth-mtwawinda", scale="small")
    assert full.release == whole.release and full.path != whole.path
    worst, _, problems = compare(cached_fingerprint(whole), cached_fingerprint(full))
    assert problems == [] and worst == 0.0


def test_evaluate_checks_its_input_first_and_generates_only_the_split_it_scores(isolated_home: Path) -> None:
    from imubench.data.catalog import dataset_path
    from imubench.errors import ImubenchError

    folder = dataset_path("synth-mtwawinda", "small").parent
    with pytest.raises(ImubenchError, match="Did you mean 'madgwick-marg'"):
        harness.evaluate("madgwik-marg", "synth-mtwawinda", scale="small", progress=False)
    with pytest.raises(ImubenchError, match="unknown split 'tset'.*Did you mean 'test'"):
        harness.evaluate("integral", "synth-mtwawinda", scale="small", split="tset", progress=False)
    assert not list(folder.glob("*.h5"))  # neither bad input generated anything
    r = harness.evaluate("integral", "synth-mtwawinda", scale="small", progress=False)
    test_only = dataset_path("synth-mtwawinda", "small", split_only="test")
    assert [p.name for p in folder.glob("*.h5")] == [test_only.name] and r.files["dataset"] == str(test_only)


def test_evaluate_by_name_records_registry_metadata(toy: Dataset, tmp_path: Path, toy_registered: list[str]) -> None:
    r = harness.evaluate("toy-tilt-b", toy, progress=False, out_dir=tmp_path, params={"yaw_deg": 7.0})
    assert r.estimator["name"] == "toy-tilt-b" and r.estimator["family"] == "classical"
    assert r.estimator["params"]["yaw_deg"] == 7.0 and r.estimator["trained_on"] == ["toy:test"]
    with pytest.raises(TypeError, match="no parameter"):
        harness.evaluate("toy-tilt-b", toy, progress=False, params={"gain": 1})


def test_fast_path_that_differs_from_stepping_is_refused(toy: Dataset, tmp_path: Path) -> None:
    with pytest.raises(harness.StreamMismatchError, match="differs from stepping"):
        harness.evaluate(Drifting(), toy, progress=False, out_dir=tmp_path)
    assert not list(tmp_path.iterdir())  # nothing reported


def test_stepping_only_estimator_and_bad_inputs(toy: Dataset, tmp_path: Path) -> None:
    r = harness.evaluate(NoFastPath(), toy, progress=False, out_dir=tmp_path)
    assert not r.provenance["stream_check"]["checked"]
    with pytest.raises(KeyError, match="no split 'validation'"):
        harness.evaluate(NoFastPath(), toy, split="validation", progress=False)
    with pytest.raises(TypeError, match="reset\\(\\) and step\\(\\)"):
        harness.evaluate(object(), toy, progress=False)
    with pytest.raises(ValueError, match="backend must be"):
        harness.evaluate(NoFastPath(), toy, progress=False, backend="ray", out_dir=tmp_path)


def test_failing_job_names_the_trial(toy: Dataset, tmp_path: Path) -> None:
    ToyTilt.fail_lengths = {160}
    try:
        with pytest.raises(harness.EvaluationError) as info:
            harness.evaluate(ToyTilt(), toy, progress=False, out_dir=tmp_path)
    finally:
        ToyTilt.fail_lengths = set()
    assert len(info.value.failures) == 1 and info.value.failures[0].trial == toy.split("test")[1]
    assert "simulated crash" in str(info.value)


def test_processes_give_the_same_result_as_in_process(toy: Dataset, tmp_path: Path) -> None:
    one = harness.evaluate(ToyTilt(yaw_deg=5.0), toy, progress=False, out_dir=tmp_path / "a")
    two = harness.evaluate(ToyTilt(yaw_deg=5.0), toy, progress=False, out_dir=tmp_path / "b", jobs=2)
    assert two.per_trial == one.per_trial and two.per_segment == one.per_segment
    assert two.provenance["predictions_sha256"] == one.provenance["predictions_sha256"]


def test_probes_in_worker_processes_report_a_mismatch_and_score_the_rest(toy: Dataset, tmp_path: Path) -> None:
    """With several workers the stream checks run in parallel; a fast path that differs from stepping is a failure
    of that estimator only, named as such, and the other estimator is still scored (same result as one worker)."""
    pairs = [(harness.resolve_estimator(Drifting()), toy), (harness.resolve_estimator(ToyTilt(yaw_deg=5.0)), toy)]
    results, failures, _ = harness.run_pairs(
        pairs,
        "test",
        options=harness.RunOptions("local", 2),
        stream_check=True,
        progress=False,
        cache=False,
        out_dir=tmp_path / "two",
        strict=False,
    )
    assert [f.trial for f in failures] == ["(stream check / latency)"]
    assert "StreamMismatchError" in failures[0].error and "differs from stepping" in failures[0].error
    alone = harness.evaluate(ToyTilt(yaw_deg=5.0), toy, progress=False, out_dir=tmp_path / "one")
    assert len(results) == 1 and results[0].per_trial == alone.per_trial


def _cache_files() -> list[Path]:
    from imubench.paths import cache_dir

    return sorted((cache_dir() / "jobs").rglob("*.npz"))


def test_run_baselines_resumes_without_recomputing(toy: Dataset, toy_registered: list[str],
                                                    isolated_home: Path) -> None:  # fmt: skip
    kw = {"datasets": [toy], "estimators": toy_registered, "progress": False, "jobs": 1}  # in-process: fail_lengths
    ToyTilt.fail_lengths = {170}  # one trial crashes for both estimators: the "interrupted" run
    first = suite.run_baselines(**kw)
    assert not first.ok and len(first.failures) == 2 and first.n_computed == 8
    assert {f.trial for f in first.failures} == {toy.split("test")[2]}
    assert "FAILURE" in first.format()
    assert len(_cache_files()) == 6  # finished jobs were kept

    ToyTilt.fail_lengths = set()
    second = suite.run_baselines(**kw)
    assert second.ok and second.n_computed == 2 and second.n_cached == 6
    # Each scored pair's predictions file now keeps its jobs, and the job cache lets its copies go.
    assert _cache_files() == []
    Path(second.results[0].files["predictions"]).unlink()
    third = suite.run_baselines(**kw)
    assert third.ok and third.n_computed == 4 and third.n_cached == 4  # that pair's four trials, and only those
    assert third.table == second.table
    assert "toy-tilt-a" in third.table and "toy-tilt-b †" in third.table  # trained on toy:test: flagged
    from imubench.leaderboard import leaderboard_dir

    md = (leaderboard_dir() / "LEADERBOARD.md").read_text()
    assert third.leaderboard_md is not None and third.table in md
    scored = ("qad_mean_deg", "qad_std_deg", "heading_rmse_deg", "latency_ms_median")  # latency probe is cached too
    assert [[r.summary[k] for k in scored] for r in third.results] == [
        [r.summary[k] for k in scored] for r in second.results
    ]


def _leak_bound_in_worker() -> tuple[int, int]:
    import joblib.externals.loky.process_executor as executor

    harness.allow_worker_caches()
    return int(executor._MAX_MEMORY_LEAK_SIZE), os.getpid()


def test_local_workers_raise_lokys_leak_bound_above_the_bounded_caches() -> None:
    """loky replaces a worker that grew 300 MB since its first task; the harness's workers hold up to 768 MB of
    bounded caches (plus torch), so they raise that bound in themselves, and only there."""
    from joblib import Parallel, delayed

    out = Parallel(n_jobs=2)(delayed(_leak_bound_in_worker)() for _ in range(4))
    assert all(bound >= harness.WORKER_GROWTH_BYTES for bound, _ in out)
    assert all(pid != os.getpid() for _, pid in out)
    assert harness_cache_bytes() < harness.WORKER_GROWTH_BYTES


def harness_cache_bytes() -> int:
    from imubench.data.dataset import SHARED_TRIALS_MAX_BYTES
    from imubench.scoring import _REFERENCE_POSITIONS

    return SHARED_TRIALS_MAX_BYTES + _REFERENCE_POSITIONS.max_bytes + 300 * 2**20  # + torch and the networks
