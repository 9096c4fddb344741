"""Maintainer tool: (re)train the shipped weights of the learned baselines, several seeds, and file them.

    python -m baselines.nn.train_shipped --models lstm comp-lstm --seeds 0 1 2 [--jobs 2] [--recipe cpu]
    python -m baselines.nn.train_shipped --summary      # the shipped files' training summary, a markdown table
    python -m baselines.nn.train_shipped --task tgcn:synth-ergowear:0 --set tgcn:window=50 --set tgcn:batch_size=32

Each run is ``imubench train MODEL --dataset DATASET --recipe RECIPE --seed K`` (default scale; the command each
provenance records). Runs go to ``<data home>/shipped-runs/<recipe>/<model>/<dataset>/seed-<K>`` and resume from
their checkpoints, so an interrupted session continues where it stopped (same bytes as an uninterrupted run).
``--jobs`` runs that many trainings side by side (one torch thread each), in the order given, one (model,
dataset) pair after another, every pair's first seed before any pair's second.

When a run finishes, its weights are scored on the test split for the report (never for selection) and the
pair's seeds record is rewritten: the shipped weights (``baselines/weights/<model>/<dataset>.pt``) are those of
the finished seed with the best **validation** QAD, and their provenance carries
``training.seeds = {"n", "seeds", "val_qad_mean_deg", "test_qad_mean_deg", "shipped"}`` over every finished seed.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import shutil
import signal
import sys
import time
from pathlib import Path
from typing import Any

from baselines.nn.estimators import LEARNED, WEIGHTS
from imubench.io import atomic_write_json
from imubench.paths import data_home
from imubench.training.config import DEFAULT_RECIPE, RECIPES, recipe

DATASETS = ("synth-ergowear", "synth-mtwawinda")
SEEDS_FILE = "seeds.json"


def run_dir(runs: Path, recipe_name: str, model: str, dataset: str, seed: int,
            overrides: dict[str, Any] | None = None) -> Path:  # fmt: skip
    """The folder of one shipped run (``cpu+window=50`` for a recipe with per-model ``overrides``)."""
    variant = "".join(f"+{k}={v}" for k, v in sorted((overrides or {}).items()))
    return runs / f"{recipe_name}{variant}" / model / dataset / f"seed-{seed}"


def ship(weights: Path, model: str, dataset: str, seeds: dict[str, Any] | None = None) -> Path:
    """Copy a run's weights and provenance to the shipped location (provenance last: it names the hash),
    with the pair's seeds record in ``provenance.training.seeds`` when given."""
    dest = WEIGHTS / model / f"{dataset}.pt"
    dest.parent.mkdir(parents=True, exist_ok=True)
    prov = json.loads(weights.with_suffix(".json").read_text())
    if seeds is not None:
        prov["training"]["seeds"] = seeds
    shutil.copyfile(weights, dest.with_suffix(".pt.tmp"))
    dest.with_suffix(".pt.tmp").replace(dest)
    atomic_write_json(dest.with_suffix(".json"), prov)
    return dest


def test_qad(model: str, dataset: str, weights: Path) -> float:
    """Pooled test QAD (degrees) of ``weights``: the report's figure, never used to choose."""
    import imubench

    result = imubench.evaluate(model, dataset, split="test", params={"weights": str(weights)}, jobs=1,
                               stream_check=False, progress=False, out_dir=weights.parent / "test")  # fmt: skip
    return float(result.summary["qad_mean_deg"])


def seeds_record(pair_dir: Path) -> dict[str, Any] | None:
    """The seeds record of one (model, dataset) over its finished seeds, the shipped one chosen on validation."""
    path = pair_dir / SEEDS_FILE
    if not path.exists():
        return None
    done = json.loads(path.read_text())  # {seed: {"val": ..., "test": ..., "weights": ...}}
    order = sorted(done, key=int)
    best = min(order, key=lambda k: (done[k]["val"], int(k)))
    return {"n": len(order), "seeds": [int(k) for k in order],
            "val_qad_mean_deg": [done[k]["val"] for k in order],
            "test_qad_mean_deg": [done[k]["test"] for k in order],
            "shipped": int(best), "selected_on": "val", "weights": done[best]["weights"]}  # fmt: skip


Task = tuple[str, str, int, str, str, int | None, dict[str, Any]]


def train_one(task: Task) -> tuple[str, str, int, str, float, float, float]:
    """Train (or finish) one run and score its weights on test; runs in a worker process."""
    from imubench.training import train
    from imubench.training.loop import CHECKPOINT

    model, dataset, seed, recipe_name, runs, micro_batch, overrides = task
    out = run_dir(Path(runs), recipe_name, model, dataset, seed, overrides)
    t0 = time.perf_counter()
    log_path = out.parent / f"seed-{seed}.log"
    log_path.parent.mkdir(parents=True, exist_ok=True)
    with log_path.open("a") as log:
        outcome = train(model, dataset, recipe(recipe_name, seed=seed, **overrides), out_dir=out,
                        resume=(out / CHECKPOINT).exists(), log=lambda msg: print(msg, file=log, flush=True),
                        micro_batch=micro_batch, recipe_name=recipe_name)  # fmt: skip
    val = float(outcome.provenance["training"]["best_val_qad_deg"])
    return (
        model,
        dataset,
        seed,
        str(outcome.weights_path),
        val,
        test_qad(model, dataset, outcome.weights_path),
        time.perf_counter() - t0,
    )


def record(runs: Path, recipe_name: str, finished: tuple[str, str, int, str, float, float, float],
           overrides: dict[str, Any] | None = None) -> Path:  # fmt: skip
    """Add a finished run to its pair's seeds file and ship the seed best on validation."""
    model, dataset, seed, weights, val, test, _ = finished
    pair = run_dir(runs, recipe_name, model, dataset, seed, overrides).parent
    path = pair / SEEDS_FILE
    done = json.loads(path.read_text()) if path.exists() else {}
    done[str(seed)] = {"val": val, "test": test, "weights": weights}
    atomic_write_json(path, done)
    rec = seeds_record(pair)
    assert rec is not None
    weights_path = Path(rec.pop("weights"))
    return ship(weights_path, model, dataset, rec)


def summary(models: list[str], datasets: list[str]) -> str:
    """Markdown table of the shipped weights' training (from their provenance files): epochs, steps, best val,
    and the spread over seeds where several were trained."""
    from statistics import mean, stdev

    from imubench.training.weights import read_provenance

    lines = ["| model | dataset | recipe | epochs run / recipe | optimizer steps | best epoch | best val QAD ° "
             "| min/epoch | total min | seeds: val QAD ° | seeds: test QAD ° (mean ± sd) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for model in models:
        for dataset in datasets:
            path = WEIGHTS / model / f"{dataset}.pt"
            if not path.exists():
                lines.append(f"| {model} | {dataset} | (none) | | | | | | | | |")
                continue
            prov = read_provenance(path)
            t, rec = prov["training"], prov["recipe"]
            seeds = t.get("seeds") or {}
            tests = seeds.get("test_qad_mean_deg", [])
            spread = (f"{mean(tests):.2f} ± {stdev(tests):.2f} ({len(tests)} seeds)" if len(tests) > 1 else
                      f"{tests[0]:.2f} (1 seed)" if tests else "1 seed")  # fmt: skip
            vals = ", ".join(f"{v:.2f}" for v in seeds.get("val_qad_mean_deg", []))
            lines.append(
                f"| {model} | {dataset} | {t.get('recipe_name', 'paper')} | {t['epochs_run']}/{rec['epochs']} "
                f"| {t['optimizer_steps']} | {t['best_epoch']} | {t['best_val_qad_deg']:.2f} | "
                f"{t['minutes_per_epoch']:.2f} | {t['wall_s'] / 60:.1f} | {vals or '-'} | {spread} |"
            )
    return "\n".join(lines)


def curves(models: list[str], datasets: list[str], runs: Path, before: Path | None, out: Path) -> Path:
    """Validation QAD per epoch (epoch 0 = untrained) of every finished seed under ``runs`` and, dashed, of the
    weights in ``before`` (a folder laid out as ``baselines/weights``, e.g. the paper-recipe files from git),
    one panel per (model, dataset); written as a PNG to ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(datasets), len(models), figsize=(3.2 * len(models), 2.6 * len(datasets)),
                             squeeze=False, sharex=True)  # fmt: skip
    for j, model in enumerate(models):
        for i, dataset in enumerate(datasets):
            ax = axes[i][j]
            for path in sorted((runs / DEFAULT_RECIPE / model / dataset).glob("seed-*/*.json")):
                prov = json.loads(path.read_text())
                t = prov["training"]
                start = [(0, t["initial"]["val_qad_deg"])] if t.get("initial") else []
                xs, ys = zip(*(start + [(h["epoch"], h["val_qad_deg"]) for h in t["history"]]), strict=True)
                ax.plot(xs, ys, lw=1.2, label=f"{DEFAULT_RECIPE}, seed {prov['recipe']['seed']}")
            old = before / model / f"{dataset}.json" if before else None
            if old is not None and old.exists():
                hist = json.loads(old.read_text())["training"]["history"]
                ax.plot([h["epoch"] for h in hist], [h["val_qad_deg"] for h in hist], "k--", lw=1.0,
                        label="paper recipe (before)")  # fmt: skip
            ax.set_title(f"{model} · {dataset.removeprefix('synth-')}", fontsize=9)
            ax.grid(alpha=0.3)
            if j == 0:
                ax.set_ylabel("val QAD (°)")
            if i == len(datasets) - 1:
                ax.set_xlabel("epoch")
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--models", nargs="+", default=list(LEARNED))
    parser.add_argument("--datasets", nargs="+", default=list(DATASETS))
    parser.add_argument("--seeds", nargs="+", type=int, default=[0])
    parser.add_argument("--recipe", default=DEFAULT_RECIPE, choices=sorted(RECIPES))
    parser.add_argument("--jobs", type=int, default=1, help="trainings side by side (one core each)")
    parser.add_argument("--runs", type=Path, default=None, help="run folders (default: <data home>/shipped-runs)")
    parser.add_argument(
        "--micro-batch",
        nargs="*",
        default=[],
        metavar="MODEL:N",
        help="accumulate gradients over chunks of N trials for MODEL (memory), e.g. tgcn:16",
    )
    parser.add_argument(
        "--set",
        nargs="*",
        default=[],
        metavar="MODEL:FIELD=VALUE",
        help="a recipe field for MODEL's runs, e.g. tgcn:window=50 (recorded in the provenance's command)",
    )
    parser.add_argument(
        "--task",
        nargs="+",
        default=None,
        metavar="MODEL:DATASET:SEED",
        help="train exactly these runs, in this order (instead of --models x --datasets x --seeds)",
    )
    parser.add_argument("--summary", action="store_true", help="print the shipped files' training summary and exit")
    parser.add_argument(
        "--curves",
        type=Path,
        default=None,
        metavar="PNG",
        help="plot the runs' validation curves (and --before's) to PNG and exit",
    )
    parser.add_argument(
        "--before",
        type=Path,
        default=None,
        metavar="DIR",
        help="with --curves: earlier weights laid out as baselines/weights, drawn dashed",
    )
    args = parser.parse_args(argv)
    if args.summary:
        print(summary(args.models, args.datasets))
        return
    runs = args.runs or data_home() / "shipped-runs"
    if args.curves:
        print(curves(args.models, args.datasets, runs, args.before, args.curves))
        return
    micro = {k: int(v) for k, _, v in (item.partition(":") for item in args.micro_batch)}
    from imubench.training.config import parse_assignment

    sets: dict[str, dict[str, Any]] = {}
    for item in args.set:
        model, _, assignment = item.partition(":")
        field, value = parse_assignment(assignment)
        sets.setdefault(model, {})[field] = value
    # Seed-major order: every pair's first seed before any second seed, so a short session ships every pair.
    tasks: list[Task] = [(m, d, s, args.recipe, str(runs), micro.get(m), sets.get(m, {})) for s in args.seeds
                         for m in args.models for d in args.datasets]  # fmt: skip
    if args.task:
        tasks = [(m, d, int(s), args.recipe, str(runs), micro.get(m), sets.get(m, {}))
                 for m, d, s in (t.split(":") for t in args.task)]  # fmt: skip
    # A stopped scheduler stops its trainings (the pool's exit terminates its workers), so no orphaned worker
    # keeps writing a run's checkpoint beside the resumed one.
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(args.jobs, maxtasksperchild=1) as pool:
        for finished in pool.imap_unordered(train_one, tasks):
            dest = record(runs, args.recipe, finished, sets.get(finished[0]))
            model, dataset, seed, _, val, test, seconds = finished
            print(f"{model:>14} {dataset:<16} seed {seed}: val {val:6.2f} deg, test {test:6.2f} deg, "
                  f"{seconds / 60:5.1f} min -> {dest}", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
