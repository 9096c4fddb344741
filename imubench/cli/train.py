"""Training learned estimators: ``imubench train``."""

from __future__ import annotations

from pathlib import Path

import typer

from imubench.cli import app
from imubench.cli._common import FORMAT_OPTION, Format, emit_json, info, parse_params, parse_scale


@app.command()
def train(
    model: str = typer.Argument(..., help="a learned estimator (lstm, gru, tgcn, comp-lstm, ...)"),
    dataset: str = typer.Option(..., "--dataset", "-d", help="dataset name (its train split trains, val selects)"),
    epochs: int = typer.Option(25, help="epochs (the paper: 25)"),
    batch: int = typer.Option(64, help="batch size in trials or windows (the paper: 64)"),
    window: str = typer.Option("full", help="'full' trajectories (the paper) or a window length in samples"),
    loss: str = typer.Option("qad", help="qad (the paper), qdist, mse or relqad"),
    output: str = typer.Option("quat", help="network output representation: quat, 6d or euler"),
    no_magnetometer: bool = typer.Option(False, "--no-magnetometer", help="train without magnetometer readings"),
    no_augment: bool = typer.Option(False, "--no-augment", help="no train-time augmentation"),
    seed: int = typer.Option(0, help="training seed (initialisation, shuffling, augmentation, dropout)"),
    resume: bool = typer.Option(False, "--resume", help="continue from the last epoch checkpoint in --out"),
    out: Path | None = typer.Option(None, "--out", help="run folder (default: under the data home)"),
    scale: str | None = typer.Option(None, help="synthetic dataset scale (default: the suite default)"),
    data_seed: int = typer.Option(0, "--data-seed", help="seed of the synthetic dataset release"),
    param: list[str] = typer.Option(None, "--param", "-p", help="model hyperparameter name=value (repeatable)"),
    micro_batch: int | None = typer.Option(None, "--micro-batch", help="bound memory: accumulate each batch's "
                                           "gradient over chunks of this many trials (batch norm sees chunks)"),
    fmt: Format = FORMAT_OPTION,
) -> None:
    """Train a learned estimator with the paper's recipe; writes weights (.pt) and provenance (.json)."""
    from imubench.errors import InputError
    from imubench.training import TrainConfig
    from imubench.training import train as run_training

    if window == "full":
        win = None
    else:
        try:
            win = int(window)
        except ValueError:
            raise InputError(f"--window must be 'full' or a positive number of samples, got {window!r}") from None
    config = TrainConfig(epochs=epochs, batch_size=batch, window=win, loss=loss, output=output,
                         use_magnetometer=not no_magnetometer, augment=not no_augment, seed=seed)  # fmt: skip
    outcome = run_training(model, dataset, config, out_dir=out, resume=resume, scale=parse_scale(scale),
                           seed_data=data_seed, model_params=parse_params(param), log=info,
                           micro_batch=micro_batch)  # fmt: skip
    if fmt is Format.json:
        emit_json({"weights": str(outcome.weights_path), "provenance": outcome.provenance})
    else:
        t = outcome.provenance["training"]
        typer.echo(f"weights: {outcome.weights_path}\nprovenance: {outcome.provenance_path}\n"
                   f"best epoch {t['best_epoch']} of {t['epochs_run']}: val QAD {t['best_val_qad_deg']:.2f} deg, "
                   f"{t['wall_s'] / 60:.1f} min; evaluate with: imubench evaluate {model} -d {dataset} "
                   f"--param weights={outcome.weights_path}")  # fmt: skip
