"""Extra training subjects from other simulated seeds: an explicit, recorded and marked option. The added trials
come from the train split of other seeds only, fresh-subject seeds are refused, the record survives training,
evaluation and submission, and the board marks such rows."""

from __future__ import annotations

import json
import shlex
from pathlib import Path

import pytest
from test_results import ToyTilt, make_toy_dataset

from imubench import leaderboard as lb
from imubench.data import load_dataset
from imubench.errors import ImubenchError, InputError
from imubench.harness import evaluate
from imubench.leaderboard.fresh import fresh_rows
from imubench.results import extra_training_problems, validate_result
from imubench.training import train
from imubench.training.config import recipe

GOOD = {"seeds": [10], "n_subjects": 7, "base_subjects": 7, "n_trials": 117}


@pytest.fixture(scope="module")
def small():
    return load_dataset("synth-mtwawinda", scale="small")


@pytest.fixture(scope="module")
def trained(small, tmp_path_factory):
    out = tmp_path_factory.mktemp("extra")
    return train("lstm-mg-detach", small, recipe("cpu", epochs=1), out_dir=out, model_params={"hidden": 4},
                 log=None, extra_train_seeds=(10,))  # fmt: skip


def test_the_added_subjects_are_the_train_split_of_another_seed_and_are_recorded(small, trained) -> None:
    prov = trained.provenance
    extra = prov["training"]["extra_training"]
    other = load_dataset("synth-mtwawinda", scale="small", seed=10, split_only="train")
    assert other.split("test") == [] and other.split("val") == []  # only its train split was generated
    assert extra == {"seeds": [10], "n_subjects": 7, "base_subjects": 7, "n_trials": len(other.split("train"))}
    assert "synth-mtwawinda@seed-10:train" in prov["trained_on"]
    assert prov["selected_on"] == ["synth-mtwawinda:val"]  # validation stays the dataset's own
    words = shlex.split(prov["command"])
    assert words[words.index("--extra-train-seed") + 1] == "10"
    assert extra_training_problems(extra) == []


def test_fresh_subject_seeds_and_the_own_seed_are_refused(small, tmp_path) -> None:
    with pytest.raises(InputError, match="fresh-subject section"):
        train("lstm-mg-detach", small, recipe("cpu", epochs=1), out_dir=tmp_path, extra_train_seeds=(3,), log=None)
    with pytest.raises(InputError, match="own release"):
        train("lstm-mg-detach", small, recipe("cpu", epochs=1), out_dir=tmp_path, extra_train_seeds=(0,), log=None)
    with pytest.raises(InputError, match="distinct non-negative integers"):
        train("lstm-mg-detach", small, recipe("cpu", epochs=1), out_dir=tmp_path, extra_train_seeds=(10, 10),
              log=None)  # fmt: skip
    problems = extra_training_problems({"seeds": [2], "n_subjects": 0, "why": 1})
    assert any("fresh-subject seeds" in p for p in problems)
    assert any("n_subjects" in p for p in problems) and any("unknown key" in p for p in problems)


def test_the_flag_reaches_the_evaluated_row_and_the_board_marks_it(small, trained, tmp_path) -> None:
    res = evaluate("lstm-mg-detach", small, params={"weights": str(trained.weights_path)}, progress=False,
                   out_dir=tmp_path / "ev")  # fmt: skip
    assert res.to_dict()["provenance"]["training"]["extra_training"]["n_subjects"] == 7
    lb.write_entry(res, directory=tmp_path / "lb")
    (row,) = [r for r in lb.load_rows(tmp_path / "lb", reference=False) if r.name == "lstm-mg-detach"]
    assert row.extra_training_subjects == 7
    assert "lstm-mg-detach *(local)* ‡ +7 training subjects" in lb.render([row])


def test_the_flag_survives_submit_and_a_broken_record_is_refused(tmp_path) -> None:
    toy = make_toy_dataset(tmp_path / "toy.h5")
    res = evaluate(ToyTilt(yaw_deg=3.0), toy, progress=False, out_dir=tmp_path / "ev")
    preds = Path(res.files["predictions"])
    board = tmp_path / "lb"
    with pytest.raises(lb.SubmissionError, match="metadata 'extra_training'.seeds"):
        lb.submit(preds, "my-net", meta={"extra_training": {**GOOD, "seeds": [1]}}, directory=board, dataset=toy)
    out = lb.submit(preds, "my-net", meta={"extra_training": GOOD}, directory=board, dataset=toy)
    entry = json.loads(out.path.read_text())
    assert entry["provenance"]["training"]["extra_training"] == GOOD
    (row,) = [r for r in lb.load_rows(board, reference=False) if r.name == "my-net"]
    assert row.extra_training_subjects == 7
    assert "‡ +7 training subjects" in (board / "LEADERBOARD.md").read_text()
    entry["provenance"]["training"]["extra_training"]["n_subjects"] = "many"
    with pytest.raises(ImubenchError, match="extra_training.n_subjects"):
        validate_result(entry)
    assert fresh_rows([(board, "local")]) == []  # a fixed-split entry is not part of the fresh section
