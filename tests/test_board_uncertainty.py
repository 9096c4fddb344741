"""Board rows carry a subject-level interval of the mean QAD and rank groups (printed, JSON)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from test_results import ToyTilt, entry_from_predictions, make_toy_dataset, offset_predictions

from imubench import leaderboard as lb
from imubench.harness import evaluate
from imubench.leaderboard.render import render
from imubench.leaderboard.rows import load_rows
from imubench.results import Result


def test_rows_show_subject_intervals_and_rank_groups(tmp_path: Path) -> None:
    toy = make_toy_dataset(tmp_path / "toy.h5", n_test=6)
    board = tmp_path / "lb"
    rng = np.random.default_rng(2)
    # 5° and 5.01° (each trial off by its own ±1°) are the same to these subjects; 20° is a different league.
    for name, offset in (("near", 5.0), ("near-too", 5.01), ("far", 20.0)):
        preds = {t: offset_predictions(toy, "test", offset + rng.normal(0.0, 1.0))[t] for t in toy.split("test")}
        lb.write_entry(entry_from_predictions(toy, preds, name, tmp_path), directory=board)
    rows = {r.name: r for r in load_rows(board, reference=False)}
    assert {rows["near"].rank, rows["near-too"].rank} == {1, 2} and rows["far"].rank == 3  # strict ranks split them
    assert rows["near"].rank_group == rows["near-too"].rank_group == 1 and rows["far"].rank_group == 2
    for r in rows.values():
        assert r.n_subjects == 6 and r.ci_note == ""
        assert r.qad_ci95_low_deg <= r.qad_mean_deg <= r.qad_ci95_high_deg
    page = render(list(rows.values()), "md")
    assert "95 % CI (subjects)" in page and "rank group" in page.lower()
    records = {d["name"]: d for d in json.loads(render(list(rows.values()), "json"))}
    assert records["far"]["rank_group"] == 2 and records["near"]["qad_ci95_low_deg"] == pytest.approx(
        rows["near"].qad_ci95_low_deg
    )


def test_rows_of_one_subject_get_a_note_not_an_interval(tmp_path: Path) -> None:
    toy = make_toy_dataset(tmp_path / "toy.h5", n_test=3)
    board = tmp_path / "lb"
    r = evaluate(ToyTilt(), toy, progress=False, out_dir=tmp_path / "o").to_dict()
    for trial in r["per_trial"]:
        trial["subject"] = "subject00"
    lb.write_entry(Result.from_dict(r), directory=board)
    (row,) = load_rows(board, reference=False)
    assert row.qad_ci95_low_deg is None and row.rank_group is None
    assert row.ci_note == "interval needs >= 2 subjects"


def test_a_local_run_that_reproduces_its_reference_row_is_shown_once(tmp_path: Path, monkeypatch) -> None:  # noqa: ANN001
    toy = make_toy_dataset(tmp_path / "toy.h5", n_test=3)
    ref_board, local_board = tmp_path / "ref", tmp_path / "local"
    same = evaluate(ToyTilt(yaw_deg=3.0), toy, progress=False, out_dir=tmp_path / "a")
    other = evaluate(ToyTilt(yaw_deg=3.0), toy, progress=False, out_dir=tmp_path / "b")
    for board in (ref_board, local_board):
        lb.write_entry(Result.from_dict(same.to_dict() | {"estimator": same.estimator | {"name": "same"}}),
                       directory=board)  # fmt: skip
    lb.write_entry(Result.from_dict(other.to_dict() | {"estimator": other.estimator | {"name": "drift"}}),
                   directory=ref_board)  # fmt: skip
    drifted = other.to_dict()
    drifted["summary"] = drifted["summary"] | {"qad_mean_deg": drifted["summary"]["qad_mean_deg"] + 0.5}
    lb.write_entry(Result.from_dict(drifted | {"estimator": other.estimator | {"name": "drift"}}),
                   directory=local_board)  # fmt: skip
    monkeypatch.setenv("IMUBENCH_REFERENCE_LEADERBOARD", str(ref_board))
    rows = load_rows(local_board)
    seen = sorted((r.name, r.board, r.local_check) for r in rows)
    assert seen == [("drift", "local", "differs"), ("drift", "reference", "differs"),
                    ("same", "reference", "reproduced")]  # fmt: skip
    page = render(rows, "md")
    assert "same ✓ reproduced locally" in page and "drift *(local)* ≠ local run differs" in page
    assert {d["name"]: d["local_check"] for d in json.loads(render(rows, "json")) if d["board"] == "reference"} == {
        "same": "reproduced", "drift": "differs"}  # fmt: skip
