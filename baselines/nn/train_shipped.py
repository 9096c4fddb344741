"""Maintainer tool: (re)train the shipped weights of the learned baselines and file them under baselines/weights.

    python -m baselines.nn.train_shipped [--models lstm gru ...] [--datasets synth-ergowear ...] [--runs DIR]
    python -m baselines.nn.train_shipped --summary      # the shipped files' training summary, a markdown table

Each (model, dataset) is exactly ``imubench train MODEL --dataset DATASET`` (the paper's recipe, default scale,
seed 0). The runs advance one epoch at a time in turn, resuming from their checkpoints, so every model makes
progress on a small machine and an interrupted session continues where it stopped (same bytes as one
uninterrupted run: the pipeline's resume is exact). After each epoch the best weights so far are copied to
``baselines/weights/<model>/<dataset>.pt`` with their provenance (``training.complete`` says whether all epochs ran).
"""

from __future__ import annotations

import argparse
import shutil
import time
from pathlib import Path

from baselines.nn.estimators import LEARNED, WEIGHTS
from imubench.paths import data_home
from imubench.training import TrainConfig, train

DATASETS = ("synth-ergowear", "synth-mtwawinda")


def ship(weights: Path, model: str, dataset: str) -> Path:
    """Copy a run's weights and provenance to the shipped location (provenance last: it names the hash)."""
    dest = WEIGHTS / model / f"{dataset}.pt"
    dest.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(weights, dest.with_suffix(".pt.tmp"))
    shutil.copyfile(weights.with_suffix(".json"), dest.with_suffix(".json.tmp"))
    dest.with_suffix(".pt.tmp").replace(dest)
    dest.with_suffix(".json.tmp").replace(dest.with_suffix(".json"))
    return dest


def summary(models: list[str], datasets: list[str]) -> str:
    """Markdown table of the shipped weights' training (from their provenance files): epochs, steps, best val."""
    from imubench.training.weights import read_provenance

    lines = ["| model | dataset | epochs run / recipe | optimizer steps | best epoch | best val loss | best val QAD ° "
             "| min/epoch | total min | micro-batch |", "|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for model in models:
        for dataset in datasets:
            path = WEIGHTS / model / f"{dataset}.pt"
            if not path.exists():
                lines.append(f"| {model} | {dataset} | (none) | | | | | | | |")
                continue
            prov = read_provenance(path)
            t, recipe = prov["training"], prov["recipe"]
            lines.append(f"| {model} | {dataset} | {t['epochs_run']}/{recipe['epochs']} | {t['optimizer_steps']} | "
                         f"{t['best_epoch']} | {t['best_val_loss']:.4f} | {t['best_val_qad_deg']:.2f} | "
                         f"{t['minutes_per_epoch']:.2f} | {t['wall_s'] / 60:.1f} | {t.get('micro_batch') or '-'} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--models", nargs="+", default=list(LEARNED))
    parser.add_argument("--datasets", nargs="+", default=list(DATASETS))
    parser.add_argument("--runs", type=Path, default=None, help="run folders (default: <data home>/shipped-runs)")
    parser.add_argument("--epochs", type=int, default=TrainConfig().epochs)
    parser.add_argument("--micro-batch", nargs="*", default=[], metavar="MODEL:N",
                        help="accumulate gradients over chunks of N trials for MODEL (memory), e.g. tgcn:16")
    parser.add_argument("--summary", action="store_true", help="print the shipped files' training summary and exit")
    args = parser.parse_args(argv)
    if args.summary:
        print(summary(args.models, args.datasets))
        return
    runs = args.runs or data_home() / "shipped-runs"
    config = TrainConfig(epochs=args.epochs)
    pending = [(m, d) for d in args.datasets for m in args.models]
    micro = {k: int(v) for k, _, v in (item.partition(":") for item in args.micro_batch)}
    for epoch in range(1, config.epochs + 1):
        for model, dataset in pending:
            out = runs / model / dataset
            t0 = time.perf_counter()
            outcome = train(model, dataset, config, out_dir=out, resume=True, max_epochs=epoch, log=None,
                            micro_batch=micro.get(model))
            hist = outcome.provenance["training"]["history"][-1]
            dest = ship(outcome.weights_path, model, dataset)
            best = outcome.provenance["training"]["best_val_qad_deg"]
            print(f"{model:>10} {dataset:<16} epoch {hist['epoch']:>2}/{config.epochs} val {hist['val_qad_deg']:6.2f} "
                  f"deg best {best:6.2f}  {time.perf_counter() - t0:6.1f} s -> {dest}", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
