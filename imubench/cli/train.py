"""Training learned estimators: ``imubench train``."""

from __future__ import annotations

from pathlib import Path

import typer

from imubench.cli._common import FORMAT_OPTION, Format, emit_json, info, parse_params, parse_scale
from imubench.cli.app import app


@app.command()
def train(
    model: str = typer.Argument(..., help="a learned estimator (lstm, gru, tgcn, comp-lstm, ...)"),
    dataset: str = typer.Option(..., "--dataset", "-d", help="dataset name (its train split trains, val selects)"),
    recipe: str = typer.Option(
        "cpu",
        "--recipe",
        help="'cpu' (the suite's default, docs/learned.md) or 'paper' "
        "(the study's, exactly); the options below override its fields",
    ),
    epochs: int | None = typer.Option(None, help="epochs (cpu: 30, paper: 25)"),
    batch: int | None = typer.Option(None, help="batch size in trials or windows (cpu: 8, paper: 64)"),
    window: str | None = typer.Option(None, help="'full' trajectories (both recipes) or a window length in samples"),
    loss: str | None = typer.Option(None, help="qad (both recipes), qdist, mse or relqad"),
    output: str | None = typer.Option(None, help="network output representation: quat (both recipes), 6d or euler"),
    no_magnetometer: bool = typer.Option(False, "--no-magnetometer", help="train without magnetometer readings"),
    no_augment: bool = typer.Option(False, "--no-augment", help="no train-time augmentation"),
    seed: int | None = typer.Option(
        None, help="training seed (initialisation, shuffling, augmentation, dropout; default 0)"
    ),
    set_fields: list[str] = typer.Option(
        None,
        "--set",
        help="any other recipe field name=value, e.g. lr=1e-3 (repeatable; fields: imubench.training.TrainConfig)",
    ),
    resume: bool = typer.Option(False, "--resume", help="continue from the last epoch checkpoint in --out"),
    force: bool = typer.Option(
        False,
        "--force",
        help="start over in a run folder that already holds a run (its checkpoint and weights are replaced)",
    ),
    out: Path | None = typer.Option(None, "--out", help="run folder (default: under the data home)"),
    scale: str | None = typer.Option(None, help="synthetic dataset scale (default: the suite default)"),
    data_seed: int = typer.Option(0, "--data-seed", help="seed of the synthetic dataset release"),
    param: list[str] = typer.Option(None, "--param", "-p", help="model hyperparameter name=value (repeatable)"),
    micro_batch: int | None = typer.Option(
        None,
        "--micro-batch",
        help="bound memory: accumulate each batch's gradient over chunks of this many trials (batch norm sees chunks)",
    ),
    extra_train_seed: list[int] = typer.Option(
        None,
        "--extra-train-seed",
        help="add the train split of this seed of the same simulated dataset (more training subjects; repeatable; "
        "never seeds 1-5, the fresh-subject section); the board marks such rows 'extra training data'",
    ),
    dry_run: bool = typer.Option(
        False,
        "--dry-run",
        help="print the resolved recipe, hyperparameters and the command recorded in the provenance, and train nothing",
    ),
    fmt: Format = FORMAT_OPTION,
) -> None:
    """Train a learned estimator (the cpu recipe unless --recipe paper); writes weights (.pt) and provenance (.json).

    Every option that changes the result is recorded in the provenance's command, so a run reproduces from
    its own record.
    """
    from imubench.estimators import make_estimator
    from imubench.training import train as run_training
    from imubench.training.command import training_command
    from imubench.training.config import parse_assignment, parse_field
    from imubench.training.config import recipe as named_recipe

    overrides: dict[str, object] = dict(parse_assignment(item) for item in set_fields or [])
    if window is not None:
        overrides["window"] = parse_field("window", window)
    explicit = {"epochs": epochs, "batch_size": batch, "loss": loss, "output": output, "seed": seed}
    overrides.update({k: v for k, v in explicit.items() if v is not None})
    if no_magnetometer:
        overrides["use_magnetometer"] = False
    if no_augment:
        overrides["augment"] = False
    config = named_recipe(recipe, **overrides)
    params = parse_params(param)
    if dry_run:
        hyper = make_estimator(model, **params).hyperparameters()
        scale_value = parse_scale(scale)
        command = training_command(model, dataset, config, recipe, scale=scale_value, data_seed=data_seed,
                                   hyperparameters=hyper, micro_batch=micro_batch,
                                   extra_train_seeds=tuple(extra_train_seed or ()))  # fmt: skip
        if fmt is Format.json:
            emit_json({"model": model, "dataset": dataset, "recipe_name": recipe, "recipe": config.to_dict(),
                       "hyperparameters": hyper, "scale": scale_value, "data_seed": data_seed,
                       "micro_batch": micro_batch, "command": command})  # fmt: skip
        else:
            typer.echo(f"recipe {recipe}: {config.to_dict()}\nhyperparameters: {hyper}\ncommand: {command}")
        return
    outcome = run_training(model, dataset, config, out_dir=out, resume=resume, force=force, scale=parse_scale(scale),
                           seed_data=data_seed, model_params=params, log=info, micro_batch=micro_batch,
                           recipe_name=recipe, extra_train_seeds=tuple(extra_train_seed or ()))  # fmt: skip
    if fmt is Format.json:
        emit_json({"weights": str(outcome.weights_path), "provenance": outcome.provenance})
    else:
        t = outcome.provenance["training"]
        typer.echo(f"weights: {outcome.weights_path}\nprovenance: {outcome.provenance_path}\n"
                   f"best epoch {t['best_epoch']} of {t['epochs_run']}: val QAD {t['best_val_qad_deg']:.2f} deg, "
                   f"{t['wall_s'] / 60:.1f} min; evaluate with: imubench evaluate {model} -d {dataset}"
                   f"{f' --scale {scale}' if scale else ''} "
                   f"--param weights={outcome.weights_path}")  # fmt: skip
