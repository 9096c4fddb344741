"""Training runs are never overwritten by accident: folders keyed by recipe and hyperparameters, --resume that
resumes or refuses, --force to start over, and one-line errors for broken checkpoints and bad sizes."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

import imubench
from imubench.errors import InputError, ParameterError
from imubench.training import TrainConfig, train
from imubench.training.loop import CHECKPOINT, default_out_dir

CFG = TrainConfig(epochs=2, batch_size=32, augment=False)


@pytest.fixture(scope="module")
def small():
    return imubench.load_dataset("synth-mtwawinda", scale="small")


def test_resume_without_a_checkpoint_is_refused(small, tmp_path: Path) -> None:
    with pytest.raises(InputError, match="there is no checkpoint in .* to resume"):
        train("lstm", small, CFG, out_dir=tmp_path, model_params={"hidden": 4}, log=None, resume=True)
    assert not (tmp_path / CHECKPOINT).exists()


def test_an_interrupted_run_is_not_overwritten_without_force(small, tmp_path: Path) -> None:
    train("lstm", small, CFG, out_dir=tmp_path, model_params={"hidden": 4}, log=None, max_epochs=1)
    before = (tmp_path / CHECKPOINT).read_bytes()
    with pytest.raises(InputError, match="already holds a run of lstm .* --resume .* --force"):
        train("lstm", small, CFG, out_dir=tmp_path, model_params={"hidden": 4}, log=None)
    assert (tmp_path / CHECKPOINT).read_bytes() == before  # nothing lost
    outcome = train("lstm", small, CFG, out_dir=tmp_path, model_params={"hidden": 4}, log=None, force=True)
    assert outcome.provenance["training"]["epochs_run"] == 2
    with pytest.raises(InputError, match="give one of them"):
        train("lstm", small, CFG, out_dir=tmp_path, model_params={"hidden": 4}, log=None, resume=True, force=True)


def test_default_run_folders_are_keyed_by_hyperparameters_too(small) -> None:
    a = default_out_dir("lstm", small.name, CFG, small.sha256, {"hidden": 16, "layers": 2})
    b = default_out_dir("lstm", small.name, CFG, small.sha256, {"hidden": 64, "layers": 2})
    c = default_out_dir("lstm", small.name, CFG.replace(lr=1e-3), small.sha256, {"hidden": 16, "layers": 2})
    assert len({a, b, c}) == 3
    assert a == default_out_dir("lstm", small.name, CFG, small.sha256, {"layers": 2, "hidden": 16})


def test_a_checkpoint_of_other_hyperparameters_is_named_before_loading(small, tmp_path: Path) -> None:
    train("lstm", small, CFG, out_dir=tmp_path, model_params={"hidden": 4}, log=None, max_epochs=1)
    with pytest.raises(InputError, match=r"is of 'lstm' with hyperparameters \{'hidden': 4"):
        train("lstm", small, CFG, out_dir=tmp_path, model_params={"hidden": 8}, log=None, resume=True)


@pytest.mark.parametrize("damage", ["truncate", "flip", "directory", "empty"])
def test_a_damaged_checkpoint_is_one_line(small, tmp_path: Path, damage: str) -> None:
    train("lstm", small, CFG, out_dir=tmp_path, model_params={"hidden": 4}, log=None, max_epochs=1)
    ckpt = tmp_path / CHECKPOINT
    data = ckpt.read_bytes()
    if damage == "truncate":
        ckpt.write_bytes(data[: len(data) // 2])
    elif damage == "flip":
        ckpt.write_bytes(data[:100] + bytes(b ^ 0xFF for b in data[100:400]) + data[400:])
    elif damage == "empty":
        ckpt.write_bytes(b"")
    else:
        ckpt.unlink()
        ckpt.mkdir()
    with pytest.raises(InputError, match="checkpoint .* (cannot be read|is a directory|is not an imubench)"):
        train("lstm", small, CFG, out_dir=tmp_path, model_params={"hidden": 4}, log=None, resume=True)


def test_a_pickled_payload_in_a_checkpoint_never_runs(small, tmp_path: Path) -> None:
    class Payload:
        def __reduce__(self):  # noqa: ANN204
            return (print, ("PAYLOAD RAN",))

    (tmp_path / CHECKPOINT).write_bytes(b"")
    torch.save({"model": Payload(), "epoch": 0}, tmp_path / CHECKPOINT)
    with pytest.raises(InputError, match="cannot be read"):
        train("lstm", small, CFG, out_dir=tmp_path, model_params={"hidden": 4}, log=None, resume=True)


@pytest.mark.parametrize("params", [{"layers": 0}, {"hidden": 0}, {"hidden": -1}, {"graph_hidden": 0}])
def test_network_sizes_must_be_positive_integers(params: dict) -> None:
    name = "tgcn" if "graph_hidden" in params else "lstm"
    with pytest.raises(ParameterError, match="must be an integer >= 1"):
        imubench.make_estimator(name, **params)


@pytest.mark.parametrize("micro", [0, -4])
def test_micro_batch_must_be_positive(small, tmp_path: Path, micro: int) -> None:
    with pytest.raises(InputError, match="micro_batch must be a positive number"):
        train("lstm", small, CFG, out_dir=tmp_path, model_params={"hidden": 4}, log=None, micro_batch=micro)


def test_nan_weights_with_a_matching_hash_are_refused_as_bad_weights(tmp_path: Path) -> None:
    from imubench.training import load_weights, save_weights

    state = {"w": torch.tensor([1.0, float("nan")]), "steps": torch.tensor([3])}
    path = save_weights(tmp_path / "w.pt", state, {"model": {"name": "x"}})
    with pytest.raises(InputError, match="holds NaN or infinite values \\(in 'w'\\): the training diverged"):
        load_weights(path)
