"""The fresh-subjects section: test-only files of new dataset seeds, their entries pooled over ten people, the
section on the board and in ``imubench compare``; and the committed section verified against its releases."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from imubench.data import release
from imubench.data.catalog import dataset_path, load_dataset
from imubench.data.dataset import Dataset
from imubench.data.format import trial_hash
from imubench.errors import InputError, UnknownNameError
from imubench.leaderboard import compare as cmp
from imubench.leaderboard import fresh, leaderboard, load_rows
from imubench.studies.suite import run_baselines

REPO_ROOT = Path(__file__).resolve().parents[1]
NAME = "synth-mtwawinda"
ESTIMATORS = ["madgwick-marg", "madgwick-imu"]


@pytest.fixture(scope="module")
def section_board(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A local board holding the fresh-subjects section of two filters (small scale, generated test splits)."""
    board = tmp_path_factory.mktemp("fresh-board")
    report = run_baselines([NAME], scale="small", estimators=ESTIMATORS, jobs=1, progress=False,
                           leaderboard_dir=board, section=release.FRESH_SECTION)  # fmt: skip
    assert report.ok, report.format()
    return board


def test_a_test_only_file_holds_exactly_the_whole_files_test_trials(tmp_path: Path) -> None:
    part = load_dataset(NAME, scale="small", seed=1, split_only="test")
    assert part.path == dataset_path(NAME, "small", 1, split_only="test")
    whole = load_dataset(NAME, scale="small", seed=1)
    assert part.split("train") == part.split("val") == [] and part.split("test") == whole.split("test")
    assert sorted(part.trial_ids) == whole.split("test")
    for tid in part.trial_ids[:5]:
        assert trial_hash(part.trial(tid)) == trial_hash(whole.trial(tid))
    # Both belong to the same release; once the whole file is there, split_only uses it.
    assert part.release == whole.release
    assert load_dataset(NAME, scale="small", seed=1, split_only="test").path == whole.path


def test_a_partial_fingerprint_matches_on_the_trials_both_hold(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(release, "RELEASES_DIR", tmp_path / "releases")
    part = Dataset(dataset_path(NAME, "small", 2, split_only="test")) if dataset_path(
        NAME, "small", 2, split_only="test").exists() else load_dataset(NAME, scale="small", seed=2,
                                                                         split_only="test")  # fmt: skip
    release.write_reference(part, progress=False)
    ref = json.loads(release.reference_path(part.release).read_text())
    assert ref["splits"] == ["test"] and set(ref["trials"]) == set(part.trial_ids)
    whole = load_dataset(NAME, scale="small", seed=2)
    assert release.check_release(whole).ok  # the whole file matches the test-only reference on the test trials
    # ...but not when a trial of the test split was changed.
    tid = next(iter(ref["trials"]))
    ref["sha256"] = "0" * 64
    ref["trials"][tid]["acc"][0] += 0.01
    release.reference_path(part.release).write_text(json.dumps(ref))
    assert release.check_release(whole).status == release.MISMATCH


def test_split_only_and_splits_are_checked() -> None:
    with pytest.raises(InputError, match="single-split file holds one of test, train"):
        dataset_path(NAME, "small", 1, split_only="val")
    with pytest.raises(InputError, match="imported whole"):
        dataset_path("broad", split_only="test")
    from imubench.data.synth import generate_dataset

    with pytest.raises(InputError, match="subset of train, val, test"):
        generate_dataset(NAME, Path("/nonexistent/x.h5"), scale="small", splits=("tests",))


def test_the_section_pools_ten_subjects_labelled_by_seed(section_board: Path) -> None:
    rows = fresh.fresh_rows(fresh.boards_of(section_board, reference=False), [NAME])
    assert {r.name for r in rows} == set(ESTIMATORS)
    assert all(not r.incomplete and r.n_subjects == 10 and r.seeds == list(release.FRESH_SEEDS) for r in rows)
    assert [r.rank for r in rows] == [1, 2] and rows[0].rank_group == 1
    assert rows[0].qad_mean_deg <= rows[1].qad_mean_deg
    # The pooled mean is the sample-weighted mean of the five releases' entries (their per-trial figures).
    entries = [d for d in _entries(section_board) if d["estimator"]["name"] == rows[0].name]
    assert len(entries) == len(release.FRESH_SEEDS)
    values = [(t["qad_mean_deg"], sum(t["per_segment_n"])) for d in entries for t in d["per_trial"]]
    pooled = sum(v * n for v, n in values) / sum(n for _, n in values)
    assert rows[0].qad_mean_deg == pytest.approx(pooled, rel=1e-9)
    assert rows[0].n_trials == len(values)
    assert rows[0].qad_ci95_low_deg < rows[0].qad_mean_deg < rows[0].qad_ci95_high_deg
    # subject02 of seed 1 and subject02 of seed 2 are different people.
    p = fresh.pooled_entry(entries)
    assert len({t["subject"] for t in p["per_trial"]}) == 10
    assert {t["subject"].split("/")[0] for t in p["per_trial"]} == {f"seed-{k}" for k in release.FRESH_SEEDS}


def test_the_board_shows_the_section_pooled_and_not_five_tables(section_board: Path) -> None:
    md = leaderboard(directory=section_board, reference=False)
    assert "## Fresh subjects" in md and ":seeds-1-5:profile" in md
    assert "split test (41 trials)" not in md  # no per-seed tables on the main board
    rows = load_rows(section_board, reference=False)
    assert {r.section for r in rows} == {release.FRESH_SECTION}
    js = fresh.fresh_json(fresh.boards_of(section_board, reference=False))
    assert {d["name"] for d in js} == set(ESTIMATORS) and all(d["n_subjects"] == 10 for d in js)


def test_an_estimator_missing_a_seed_is_listed_incomplete(section_board: Path, tmp_path: Path) -> None:
    import shutil

    board = tmp_path / "board"
    shutil.copytree(section_board, board)
    (gone,) = [p for p in (board / "entries").glob("*/*seed-3*/madgwick-imu__*.json")]
    gone.unlink()
    rows = {r.name: r for r in fresh.fresh_rows(fresh.boards_of(board, reference=False), [NAME])}
    assert rows["madgwick-imu"].incomplete == "no entry for seed 3" and rows["madgwick-imu"].rank is None
    assert rows["madgwick-marg"].rank == 1 and rows["madgwick-marg"].n_subjects == 10
    with pytest.raises(InputError, match="no fresh-subjects entry for seed"):
        cmp.compare("madgwick-marg", "madgwick-imu", dataset=NAME, directory=board, section="fresh-subjects")


def test_compare_on_the_section_resamples_the_ten_people(section_board: Path) -> None:
    c = cmp.compare("madgwick-marg", "madgwick-imu", dataset=NAME, directory=section_board,
                    section="fresh-subjects", n_boot=500)  # fmt: skip
    d = c.to_dict()
    assert d["resampling"] == "subject" and d["n_subjects"] == 10 and d["note"] == ""
    rows = {r.name: r for r in fresh.fresh_rows(fresh.boards_of(section_board, reference=False), [NAME])}
    assert d["difference_deg"] == pytest.approx(rows["madgwick-marg"].qad_mean_deg - rows["madgwick-imu"].qad_mean_deg)
    assert d["ci95"][0] <= d["difference_deg"] <= d["ci95"][1]
    assert "fresh-subjects section" in cmp.format_comparison(c)
    with pytest.raises(InputError, match="needs the dataset"):
        cmp.compare("madgwick-marg", "madgwick-imu", directory=section_board, section="fresh-subjects")
    with pytest.raises(UnknownNameError, match="no fresh-subjects entries for 'ekf-marg'"):
        cmp.compare("ekf-marg", "madgwick-imu", dataset=NAME, directory=section_board, section="fresh-subjects")
    with pytest.raises(InputError, match="section must be"):
        cmp.compare("madgwick-marg", "madgwick-imu", dataset=NAME, directory=section_board, section="fresh")


def test_the_section_needs_synthetic_datasets() -> None:
    with pytest.raises(InputError, match="draws new subjects from the simulator"):
        run_baselines(["broad"], estimators=ESTIMATORS, progress=False, section=release.FRESH_SECTION)


def _entries(board: Path) -> list[dict]:
    return [json.loads(p.read_text()) for p in sorted((board / "entries").glob("*/*/*.json"))]


def test_the_committed_section_is_verified_against_its_releases() -> None:
    """Every committed fresh-subject entry names a release with a committed (test-only) fingerprint whose trials
    are exactly the entry's trials; the committed section has ten subjects per dataset."""
    entries = [d for d in _entries(REPO_ROOT / "leaderboard")
               if release.release_section(d["dataset"]["release"]) == release.FRESH_SECTION]  # fmt: skip
    if not entries:
        pytest.skip("the committed board has no fresh-subjects section yet")
    for d in entries:
        ref = release.reference_fingerprint(d["dataset"]["release"])
        assert ref is not None, d["dataset"]["release"]
        assert ref["splits"] == ["test"]
        assert sorted(t["trial"] for t in d["per_trial"]) == sorted(ref["trials"])
        assert d["dataset"]["release_check"]["status"] in (release.IDENTICAL, release.MATCH)
    rows = fresh.fresh_rows([(REPO_ROOT / "leaderboard", "reference")])
    assert rows and all(r.n_subjects == 10 for r in rows if not r.incomplete)
    assert np.all([r.rank_group is not None for r in rows if not r.incomplete])


def test_the_site_shows_the_section_pooled(section_board: Path, tmp_path: Path) -> None:
    from imubench.site import build_site

    build_site(tmp_path / "site", directory=section_board, stats=False, qad_time=False, board="local")
    index = (tmp_path / "site" / "index.html").read_text()
    assert 'id="fresh-subjects"' in index
    pooled = index.split('id="t-fresh"')[1].split("</table>")[0]
    assert pooled.count('<td class="name">madgwick-marg') == 1  # one pooled row, not one per seed
    assert "seed-3" not in index  # no per-seed release tables
    # ... and its movement types over the pooled people, as the printed section has them.
    moving = index.split(f'id="fm-{NAME}"')[1].split("</table>")[0]
    assert moving.count('<td class="name">madgwick-marg') == 1 and "<th>all (°)</th>" in moving


def test_compare_by_name_matches_rows_by_release_not_content_hash(section_board: Path, tmp_path: Path) -> None:
    """A board entry and a result computed on another CPU (same release, other last bits) are one release."""
    import shutil

    board = tmp_path / "board"
    shutil.copytree(section_board, board)
    for path in (board / "entries").glob("*/*seed-1*/*.json"):
        d = json.loads(path.read_text())
        d["dataset"]["sha256"] = "f" * 64  # as if generated on another CPU
        d["dataset"]["release"] = d["dataset"]["release"].replace(":seed-1:", ":seed-0:")  # a fixed-split release
        path.write_text(json.dumps(d))
    c = cmp.compare("madgwick-marg", "madgwick-imu", dataset=NAME, directory=board, n_boot=200)
    assert c.n_trials == 41 and c.resampling == "subject"
