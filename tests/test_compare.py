"""Paired bootstrap comparison: exact on known offsets, seeded, and resolved by name from the leaderboard."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from test_results import ToyTilt, entry_from_predictions, make_toy_dataset, offset_predictions

from imubench import leaderboard as lb
from imubench.data import Dataset
from imubench.harness import evaluate
from imubench.leaderboard.compare import compare, format_comparison
from imubench.results import Result


@pytest.fixture(scope="module")
def toy(tmp_path_factory: pytest.TempPathFactory) -> Dataset:
    return make_toy_dataset(tmp_path_factory.mktemp("toyc") / "toy.h5", n_test=5)


def _from_preds(ds: Dataset, preds: dict, name: str) -> Result:
    return entry_from_predictions(ds, preds, name, ds.path.parent / "base")


def test_known_offsets_give_exact_difference(toy: Dataset) -> None:
    a = _from_preds(toy, offset_predictions(toy, "test", 5.0), "five")
    b = _from_preds(toy, offset_predictions(toy, "test", 10.0), "ten")
    c = compare(a, b, n_boot=2000)
    assert [r["segment"] for r in c.rows] == ["overall", *toy.segments]
    for r in c.rows:  # a constant -5 degree gain on every trial: every resample agrees
        assert r["diff_deg"] == pytest.approx(-5.0, abs=0.05)
        assert r["ci_low_deg"] == pytest.approx(-5.0, abs=0.05) and r["ci_high_deg"] == pytest.approx(-5.0, abs=0.05)
        assert r["verdict"] == "A better"
    assert "A better" in format_comparison(c)


def test_point_estimate_is_difference_of_pooled_means_and_seeded(toy: Dataset) -> None:
    rng = np.random.default_rng(3)
    pa = {t: q for t, q in offset_predictions(toy, "test", 0.0).items()}
    pb = {t: q for t, q in offset_predictions(toy, "test", 0.0).items()}
    for t in toy.split("test"):  # noisy, trial-dependent errors
        pa[t] = pa[t] + rng.normal(scale=0.05, size=pa[t].shape)
        pb[t] = pb[t] + rng.normal(scale=0.06, size=pb[t].shape)
    a, b = _from_preds(toy, pa, "a"), _from_preds(toy, pb, "b")
    c1 = compare(a, b, n_boot=3000, seed=1)
    c2 = compare(a, b, n_boot=3000, seed=1)
    c3 = compare(a, b, n_boot=3000, seed=2)
    overall = c1.rows[0]
    assert overall["diff_deg"] == pytest.approx(a.summary["qad_mean_deg"] - b.summary["qad_mean_deg"], rel=1e-9)
    assert overall["ci_low_deg"] <= overall["diff_deg"] <= overall["ci_high_deg"]
    assert c1.rows == c2.rows and c1.rows != c3.rows
    same = compare(a, a, n_boot=500)
    assert all(r["diff_deg"] == 0 and r["verdict"] == "no significant difference" for r in same.rows)


def test_names_resolve_from_the_leaderboard(toy: Dataset, tmp_path: Path) -> None:
    d = tmp_path / "lb"
    means = {}
    for name, yaw in (("near", 2.0), ("far", 40.0)):
        r = evaluate(ToyTilt(yaw_deg=yaw), toy, progress=False, out_dir=tmp_path)
        lb.write_entry(Result.from_dict(r.to_dict() | {"estimator": r.estimator | {"name": name}}), directory=d)
        means[name] = r.summary["qad_mean_deg"]
    c = compare("near", "far", dataset="toy", directory=d, n_boot=500)
    assert (c.a, c.b) == ("near@1", "far@1")
    assert c.rows[0]["diff_deg"] == pytest.approx(means["near"] - means["far"], rel=1e-9)
    with pytest.raises(LookupError, match="no result or leaderboard entry for 'ghost'"):
        compare("near", "ghost", dataset="toy", directory=d)
    other = make_toy_dataset(tmp_path / "other.h5", seed=9)
    r = evaluate(ToyTilt(), other, progress=False, out_dir=tmp_path / "o")
    with pytest.raises(ValueError, match="not evaluated on the same dataset"):
        compare(r, "near", dataset="toy", directory=d)


def test_names_resolve_from_the_reference_board_in_a_new_data_home(
    toy: Dataset, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    ref, local = tmp_path / "reference", tmp_path / "local"
    means = {}
    for name, yaw in (("near", 2.0), ("far", 40.0)):
        r = evaluate(ToyTilt(yaw_deg=yaw), toy, progress=False, out_dir=tmp_path / "runs")
        lb.write_entry(Result.from_dict(r.to_dict() | {"estimator": r.estimator | {"name": name}}), directory=ref)
        means[name] = r.summary["qad_mean_deg"]
    monkeypatch.setenv("IMUBENCH_REFERENCE_LEADERBOARD", str(ref))
    c = compare("near", "far", dataset="toy", directory=local, n_boot=500)  # nothing of either in the local board
    assert c.rows[0]["diff_deg"] == pytest.approx(means["near"] - means["far"], rel=1e-9)
    assert (c.a_origin, c.b_origin) == ("reference board", "reference board")
    assert "A = near@1 (yaw_deg=2.0) from the reference board" in format_comparison(c)
    # A run of the user's own (local board) is taken before the older reference row of the same release.
    r = evaluate(ToyTilt(yaw_deg=2.0), toy, progress=False, out_dir=tmp_path / "mine")
    lb.write_entry(Result.from_dict(r.to_dict() | {"estimator": r.estimator | {"name": "near"},
                                                   "date": "9999-01-01T00:00:00Z"}), directory=local)  # fmt: skip
    mine = compare("near", "far", dataset="toy", directory=local, n_boot=500)
    assert (mine.a_origin, mine.b_origin) == ("local board", "reference board")


def test_resampling_is_subject_level_by_default_and_labelled(toy: Dataset) -> None:
    rng = np.random.default_rng(8)
    pa = offset_predictions(toy, "test", 0.0)
    pb = {t: q + rng.normal(scale=0.05, size=q.shape) for t, q in offset_predictions(toy, "test", 3.0).items()}
    a, b = _from_preds(toy, pa, "a"), _from_preds(toy, pb, "b")
    c = compare(a, b, n_boot=1000)
    record = c.to_dict()
    assert record["resampling"] == "subject" and record["n_subjects"] == 5 and record["note"] == ""
    assert record["difference_deg"] == c.rows[0]["diff_deg"]
    assert record["ci95"] == [c.rows[0]["ci_low_deg"], c.rows[0]["ci_high_deg"]]
    assert "over subjects (5 subjects" in format_comparison(c)
    t = compare(a, b, n_boot=1000, resampling="trial")
    assert t.resampling == "trial" and "over trials" in format_comparison(t)
    with pytest.raises(ValueError, match="resampling must be one of"):
        compare(a, b, resampling="people")  # type: ignore[arg-type]


def test_one_subject_gives_a_note_instead_of_an_interval(toy: Dataset) -> None:
    a = _from_preds(toy, offset_predictions(toy, "test", 5.0), "five").to_dict()
    b = _from_preds(toy, offset_predictions(toy, "test", 10.0), "ten").to_dict()
    for r in (a, b):
        for trial in r["per_trial"]:
            trial["subject"] = "subject00"
    c = compare(a, b, n_boot=200)
    assert c.n_subjects == 1 and c.note == "interval needs >= 2 subjects"
    assert c.rows[0]["ci_low_deg"] is None and c.to_dict()["ci95"] is None
    assert c.rows[0]["diff_deg"] == pytest.approx(-5.0, abs=0.05)
    assert "interval needs >= 2 subjects" in format_comparison(c)
