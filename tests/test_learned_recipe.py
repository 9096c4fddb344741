"""The learned baselines' training: named recipes, epoch 0 as a candidate, the command each run records,
the complementary networks' gate, and the training-seeds record a learned row carries to the board.

Tiny networks on the small synthetic MTw dataset (seconds each); no full training.
"""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path

import numpy as np
import pytest
import torch
from test_results import ToyTilt, make_toy_dataset
from typer.testing import CliRunner

import imubench
from imubench import leaderboard as lb
from imubench.cli import app
from imubench.errors import ImubenchError, UnknownNameError
from imubench.harness import evaluate
from imubench.results import seeds_problems, validate_result
from imubench.training import TrainConfig, load_weights, train
from imubench.training.config import nearest_recipe, parse_field, recipe

runner = CliRunner()


@pytest.fixture(scope="module")
def small():
    return imubench.load_dataset("synth-mtwawinda", scale="small")


# --- named recipes --------------------------------------------------------------------------------------------


def test_the_papers_recipe_is_kept_exactly_and_the_default_departs_in_batch_and_epochs():
    assert recipe("paper") == TrainConfig()  # the paper's, field for field
    assert recipe().differences(recipe("paper")) == {"batch_size": 8, "epochs": 20}
    assert recipe("cpu", seed=2).seed == 2 and nearest_recipe(recipe("cpu", seed=2)) == "cpu"
    assert nearest_recipe(TrainConfig(epochs=3)) == "paper"
    with pytest.raises(UnknownNameError, match="Did you mean 'paper'"):
        recipe("papr")


def test_recipe_fields_parse_by_their_type_and_refuse_what_does_not_parse():
    assert parse_field("lr", "1e-3") == 1e-3 and parse_field("epochs", "7") == 7
    assert parse_field("augment", "False") is False and parse_field("window", "full") is None
    with pytest.raises(ImubenchError, match="'augment' expects true or false, got 'maybe'"):
        parse_field("augment", "maybe")
    with pytest.raises(ImubenchError, match="'epochs' expects int"):
        parse_field("epochs", "2.5")
    with pytest.raises(UnknownNameError, match="Did you mean 'lr'"):
        parse_field("lrr", "1")


# --- epoch 0 is a candidate -----------------------------------------------------------------------------------


def test_a_network_that_training_only_makes_worse_ships_its_initial_weights(small, tmp_path):
    """A detached hybrid starts as its filter (zero residual); with a learning rate far too large, every epoch
    is worse on validation, so the shipped weights are the untrained network's, bit for bit."""
    config = TrainConfig(epochs=2, batch_size=64, lr=0.5, lr_min=0.5, warmup_epochs=0, augment=False)
    out = train("lstm-mg-detach", small, config, out_dir=tmp_path, model_params={"hidden": 4}, log=None)
    t = out.provenance["training"]
    assert t["best_epoch"] == 0
    assert all(h["val_loss"] > t["initial"]["val_loss"] for h in t["history"])
    assert t["best_val_qad_deg"] == t["initial"]["val_qad_deg"]
    state, _ = load_weights(out.weights_path)
    torch.manual_seed(config.seed)
    initial = imubench.make_estimator("lstm-mg-detach", hidden=4).build_module(tuple(small.segments), config)
    assert state.keys() == initial.state_dict().keys()
    assert all(torch.equal(state[k], v) for k, v in initial.state_dict().items())


def test_epoch_zero_survives_a_resume(small, tmp_path):
    config = TrainConfig(epochs=2, batch_size=64, lr=0.5, lr_min=0.5, warmup_epochs=0, augment=False)
    whole = train("lstm-mg-detach", small, config, out_dir=tmp_path / "a", model_params={"hidden": 4}, log=None)
    train("lstm-mg-detach", small, config, out_dir=tmp_path / "b", model_params={"hidden": 4}, log=None,
          max_epochs=1)  # fmt: skip
    resumed = train("lstm-mg-detach", small, config, out_dir=tmp_path / "b", model_params={"hidden": 4}, log=None,
                    resume=True)  # fmt: skip
    assert resumed.provenance["training"]["initial"] == whole.provenance["training"]["initial"]
    assert resumed.weights_path.read_bytes() == whole.weights_path.read_bytes()


# --- the recorded command -------------------------------------------------------------------------------------


def _dry_run(words: list[str]) -> dict:
    result = runner.invoke(app, [*words, "--dry-run", "--format", "json"])
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)


def test_the_recorded_command_round_trips_every_option_that_changes_the_result(small, tmp_path):
    config = recipe("cpu", epochs=1, batch_size=32, window=40, loss="qdist", output="6d", seed=3,
                    use_magnetometer=False, augment=False, lr=3e-3, noise_gyr=0.05)  # fmt: skip
    params = {"hidden": 6, "layers": 1, "alpha": 0.05, "gate": False}
    out = train("comp-gru", small, config, out_dir=tmp_path, model_params=params, log=None, micro_batch=16,
                recipe_name="cpu", seed_data=0)  # fmt: skip
    command = out.provenance["command"]
    words = shlex.split(command)
    assert words[:3] == ["imubench", "train", "comp-gru"]
    parsed = _dry_run(words[1:])
    assert parsed["recipe"] == config.to_dict()
    assert parsed["hyperparameters"] == out.provenance["model"]["hyperparameters"] == params
    assert parsed["recipe_name"] == "cpu" and parsed["micro_batch"] == 16 and parsed["data_seed"] == 0
    assert parsed["scale"] == pytest.approx(small.describe()["scale"])  # "small" is recorded as its number
    assert parsed["command"] == command  # the record of the record is the record


def test_the_command_of_a_default_run_names_the_defaults_it_used(small, tmp_path):
    out = train("lstm", small, recipe("paper", epochs=1), out_dir=tmp_path, model_params={"hidden": 4}, log=None)
    words = shlex.split(out.provenance["command"])
    for option, value in (("--recipe", "paper"), ("--batch", "64"), ("--window", "full"), ("--loss", "qad"),
                          ("--output", "quat"), ("--seed", "0"), ("--epochs", "1")):  # fmt: skip
        assert words[words.index(option) + 1] == value
    assert "-p" in words and "hidden=4" in words and "layers=2" in words


# --- the complementary networks' gate -------------------------------------------------------------------------


def test_the_gate_sets_the_importance_per_sample_and_starts_as_the_constant(small):
    est = imubench.make_estimator("comp-lstm", hidden=8)
    module = est.build_module(tuple(small.segments), TrainConfig()).double().eval()
    tr = small.trial(small.split("val")[0])
    inputs = {k: torch.as_tensor(np.asarray(v, dtype=np.float64))[None] for k, v in
              (("acc", tr.acc), ("gyr", tr.gyr), ("mag", tr.mag), ("dt", tr.dt()))}  # fmt: skip
    inputs["valid"] = torch.ones(1, tr.n_samples, dtype=torch.bool)
    with torch.no_grad():
        raw, _ = module.backbone.raw(inputs)
        assert torch.all(raw[..., -1] == 0)  # the gate channel starts at exactly zero
        q_gated, _ = module(inputs)
        # Move only the gate: outputs change, and differently from one sample to the next.
        module.backbone.head.weight.view(len(small.segments), 5, -1)[:, 4].normal_(std=0.5)
        q_moved, _ = module(inputs)
    assert not torch.allclose(q_moved, q_gated)
    moved_by = (q_moved - q_gated).norm(dim=-1)[0]
    assert float(moved_by[1:].std()) > 0
    stepper = module.numpy_stepper()
    arrays = {k: np.ascontiguousarray(v[0].numpy()) for k, v in inputs.items() if k != "valid"}
    assert np.abs(stepper.sequence(arrays) - q_moved[0].numpy()).max() < 1e-12


# --- the seeds record -----------------------------------------------------------------------------------------

GOOD_SEEDS = {"n": 3, "seeds": [0, 1, 2], "test_qad_mean_deg": [31.0, 31.4, 30.8],
              "val_qad_mean_deg": [29.0, 28.5, 29.9], "shipped": 1, "selected_on": "val"}  # fmt: skip


def test_a_seeds_record_is_checked_field_by_field():
    assert seeds_problems(GOOD_SEEDS) == []
    bad = {"n": 2, "seeds": [0, 0], "test_qad_mean_deg": [1.0, float("nan")], "val_qad_mean_deg": [1.0],
           "shipped": 5, "selected_on": "test", "luck": 1}  # fmt: skip
    problems = seeds_problems(bad)
    for fragment in ("unknown key", "test_qad_mean_deg", "val_qad_mean_deg: has 1 values", "distinct integer seeds",
                     "selected_on"):  # fmt: skip
        assert any(fragment in p for p in problems), (fragment, problems)


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    return make_toy_dataset(tmp_path_factory.mktemp("toyseeds") / "toy.h5")


def test_a_submissions_seeds_record_is_validated_and_shown_beside_its_row(toy, tmp_path):
    res = evaluate(ToyTilt(yaw_deg=3.0), toy, progress=False, out_dir=tmp_path / "ev")
    preds = Path(res.files["predictions"])
    board = tmp_path / "lb"
    with pytest.raises(lb.SubmissionError, match="metadata 'seeds'.shipped"):
        lb.submit(preds, "my-net", meta={"seeds": {**GOOD_SEEDS, "shipped": 7}}, directory=board, dataset=toy)
    assert not (board / "entries").exists() or not list((board / "entries").rglob("*.json"))
    out = lb.submit(preds, "my-net", meta={"seeds": GOOD_SEEDS}, directory=board, dataset=toy)
    entry = json.loads(out.path.read_text())
    assert entry["provenance"]["training"]["seeds"] == GOOD_SEEDS
    validate_result(entry)
    rows = [r for r in lb.load_rows(board, reference=False) if r.name == "my-net"]
    assert rows[0].training_seeds == 3
    assert rows[0].seeds_qad_mean_deg == pytest.approx(31.066666, abs=1e-5)
    assert "31.07 ± 0.31 (3 seeds)" in lb.render(rows)
    # An entry file edited to carry a broken record is refused by the schema, like any other field.
    entry["provenance"]["training"]["seeds"]["n"] = 0
    with pytest.raises(ImubenchError, match="training.seeds.n"):
        validate_result(entry)


def test_a_learned_row_without_a_seeds_record_says_one_seed(small, tmp_path):
    weights = train("lstm", small, recipe("paper", epochs=1), out_dir=tmp_path, model_params={"hidden": 4},
                    log=None).weights_path  # fmt: skip
    res = evaluate("lstm", small, params={"weights": str(weights)}, progress=False, out_dir=tmp_path / "ev")
    lb.write_entry(res, directory=tmp_path / "lb")
    (row,) = [r for r in lb.load_rows(tmp_path / "lb", reference=False) if r.name == "lstm"]
    assert row.training_seeds == 1 and row.seeds_qad_mean_deg is None
    assert re.search(r"\| 1 seed +\|", lb.render([row]))


def test_a_gate_given_as_text_is_read_by_its_type_never_as_truthy_text(small):
    est = imubench.make_estimator("comp-lstm", hidden=4, gate="False")  # what `-p gate=False` gives
    assert est.hyperparameters()["gate"] is False
    with pytest.raises(ImubenchError, match="parameter 'gate' of estimator 'comp-lstm' expects true or false"):
        imubench.make_estimator("comp-lstm", hidden=4, gate="maybe")
    result = runner.invoke(app, ["train", "comp-lstm", "-d", "synth-mtwawinda", "--scale", "small", "-p", "gate=False",
                                 "--dry-run", "--format", "json"])  # fmt: skip
    assert result.exit_code == 0 and json.loads(result.stdout)["hyperparameters"]["gate"] is False
