"""The training loop every learned estimator uses: small, explicit, resumable and deterministic on CPU.

One epoch: raise the augmentation strength, augment every training trial with a generator seeded by
``(seed, epoch)``, compute the estimator's extra inputs, cut windows (or keep full trajectories), shuffle into
batches, and for each batch run forward, the masked loss, backward (through time), gradient value clipping
and one AdamW step at the scheduled learning rate. Then score the validation split (full trajectories, no
augmentation) and checkpoint. The best epoch by validation loss is kept, the untrained network (epoch 0)
included; the test split is never read.
"""

from __future__ import annotations

import copy
import hashlib
import io
import json
import math
import os
import platform
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import torch

from imubench.errors import InputError
from imubench.estimators import estimator_info, make_estimator
from imubench.io import atomic_write_bytes
from imubench.paths import data_home
from imubench.results.identity import split_record
from imubench.training.augment import augment, strength
from imubench.training.command import training_command
from imubench.training.config import DEFAULT_RECIPE, RECIPES, TrainConfig, nearest_recipe, recipe
from imubench.training.data import TrialTensors, batch_groups, batches, collate, cut_windows, detach_state, load_split
from imubench.training.estimator import TorchEstimator
from imubench.training.losses import get_loss, qad_loss
from imubench.training.schedule import cosine_warmup_lr
from imubench.training.weights import read_provenance, save_weights

CHECKPOINT = "checkpoint.pt"


@dataclass(frozen=True)
class TrainOutcome:
    """What a training run produced: the best weights, their provenance file and its content."""

    weights_path: Path
    provenance_path: Path
    provenance: dict[str, Any]


def default_out_dir(model: str, dataset_name: str, config: TrainConfig, release: str,
                    hyperparameters: dict[str, Any] | None = None) -> Path:  # fmt: skip
    """``<data home>/training/<model>/<dataset>-<release hash>-<run hash>``: one folder per run, keyed by the
    recipe and the network's hyperparameters (everything that changes the result)."""
    blob = json.dumps([config.key(), hyperparameters or {}], sort_keys=True, default=repr)
    run_key = hashlib.sha256(blob.encode()).hexdigest()[:12]
    return data_home() / "training" / model / f"{dataset_name}-{release[:12]}-{run_key}"


def _read_checkpoint(path: Path) -> dict[str, Any]:
    """The checkpoint at ``path`` (weights only: no code runs), or a one-line error saying what is wrong with it."""
    if path.is_dir():
        raise InputError(f"checkpoint {path} is a directory, not a checkpoint file; use a new --out or remove it")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # noqa: BLE001 - truncated, corrupted or not a checkpoint: one line, not a dump
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise InputError(f"checkpoint {path} cannot be read ({first[:200]}); it is damaged or not an imubench "
                         "checkpoint: use a new --out, or --force to start this run over") from err  # fmt: skip
    if not isinstance(ckpt, dict) or "model" not in ckpt or "epoch" not in ckpt:
        raise InputError(f"checkpoint {path} is not an imubench training checkpoint; use a new --out or --force")
    return ckpt


# Splits already read in this process: a scheduler that trains several models in turn reads each dataset once.
_SPLITS: dict[tuple[str, str, bool], list[TrialTensors]] = {}


def _split(ds: Any, split: str, use_magnetometer: bool) -> list[TrialTensors]:
    key = (f"{ds.path}:{ds.sha256}", split, use_magnetometer)
    if key not in _SPLITS:
        _SPLITS[key] = load_split(ds, split, use_magnetometer)
    return _SPLITS[key]


def _with_extra(est: TorchEstimator, trial: TrialTensors) -> TrialTensors:
    extra = est.prepare_training(trial.acc.double().numpy(), trial.gyr.double().numpy(), trial.mag.double().numpy(),
                                 trial.dt.double().numpy())  # fmt: skip
    return replace(trial, extra={k: torch.as_tensor(np.asarray(v, dtype=np.float32)) for k, v in extra.items()})


def _loss_terms(module: torch.nn.Module, batch: Any, loss_fn: Callable[..., torch.Tensor]
                ) -> tuple[torch.Tensor, torch.Tensor]:  # fmt: skip
    pred, _ = module(batch.inputs, None)
    return loss_fn(pred, batch.target, batch.target_valid), qad_loss(pred.detach(), batch.target, batch.target_valid)


def carried_step_count(groups: list[list[TrialTensors]], window: int) -> int:
    """Optimizer steps of :func:`carried_steps` over ``groups`` (batches of whole trials): one per ``window``
    samples of each batch's longest trial (a one-sample tail, left out there, still counts here)."""
    return sum(math.ceil(max(t.n_samples for t in g) / window) for g in groups)


def carried_steps(module: torch.nn.Module, optimizer: torch.optim.Optimizer, items: list[TrialTensors],
                  window: int, loss_fn: Callable[..., torch.Tensor], lr_at: Callable[[int], float],
                  clip_value: float) -> tuple[float, int, int]:  # fmt: skip
    """Truncated back-propagation through time over one batch of whole trials: one optimizer step per ``window``
    samples, in order, each starting from the state the last one ended in (its gradient cut). ``lr_at(i)`` is the
    learning rate of the batch's step ``i``. Returns ``(mean loss over the scored samples, scored samples, steps)``."""
    batch = collate(items)
    state, loss_sum, total, i = None, 0.0, 0, 0
    for start in range(0, batch.n_steps, window):
        part = batch.window(start, start + window)
        # A window needs a scored sample and two real ones (batch norm's statistics): the tail of the longest
        # trial can hold a single sample, which is then left out (nothing follows it to carry its state to).
        if part.n_valid == 0 or int(part.inputs["valid"].sum()) < 2:
            continue
        for group in optimizer.param_groups:
            group["lr"] = lr_at(i)
        optimizer.zero_grad(set_to_none=True)
        pred, state = module(part.inputs, state)
        loss = loss_fn(pred, part.target, part.target_valid)
        loss.backward()
        torch.nn.utils.clip_grad_value_(module.parameters(), clip_value)
        optimizer.step()
        state = detach_state(state)
        loss_sum += loss.item() * part.n_valid
        total += part.n_valid
        if not math.isfinite(loss_sum):
            raise FloatingPointError(f"training loss became {loss.item()} at window {i + 1} of batch {batch.ids[:3]}")
        i += 1
    return loss_sum / max(total, 1), total, i


def evaluate_split(module: torch.nn.Module, items: list[TrialTensors], config: TrainConfig
                   ) -> tuple[float, float]:  # fmt: skip
    """``(loss, QAD in degrees)`` of ``module`` over ``items`` (eval mode, full trajectories), sample-weighted."""
    loss_fn = get_loss(config.loss)
    module.eval()
    total_loss = total_qad = weight = 0.0
    with torch.no_grad():
        for batch in batches(items, config.batch_size):
            loss, qad = _loss_terms(module, batch, loss_fn)
            n = batch.n_valid
            total_loss += float(loss) * n
            total_qad += float(qad) * n
            weight += n
    return total_loss / max(weight, 1), math.degrees(total_qad / max(weight, 1))


def make_optimizer(module: torch.nn.Module, config: TrainConfig) -> torch.optim.AdamW:
    """AdamW at the recipe's peak learning rate and weight decay (decoupled, Loshchilov & Hutter)."""
    return torch.optim.AdamW(module.parameters(), lr=config.lr, weight_decay=config.weight_decay)


def train_step(module: torch.nn.Module, optimizer: torch.optim.Optimizer, items: list[TrialTensors],
               loss_fn: Callable[..., torch.Tensor], lr: float, clip_value: float,
               micro_batch: int | None = None) -> tuple[float, int]:  # fmt: skip
    """One optimizer step on the batch ``items``; returns ``(loss, scored samples)``.

    With ``micro_batch`` the batch is run in chunks of that many trials whose gradients are accumulated with
    weights ``n_chunk / n_batch``: the same gradient as the whole batch at a fraction of the memory, except that
    batch norm then normalises each chunk with its own statistics.
    """
    size = micro_batch or len(items)
    chunks = [collate(items[k : k + size]) for k in range(0, len(items), size)]
    total = sum(c.n_valid for c in chunks)
    loss_sum = 0.0
    for group in optimizer.param_groups:
        group["lr"] = lr
    optimizer.zero_grad(set_to_none=True)
    for batch in chunks:
        loss, _ = _loss_terms(module, batch, loss_fn)
        (loss * (batch.n_valid / max(total, 1))).backward()
        loss_sum += loss.item() * batch.n_valid
    torch.nn.utils.clip_grad_value_(module.parameters(), clip_value)
    optimizer.step()
    return loss_sum / max(total, 1), total


def _dataset_identity(ds: Any) -> dict[str, Any]:
    rec = dict(ds.describe())  # name, version, sha256, scale, release, hardware
    rec["seed"] = getattr(ds, "seed", None)
    return rec


def check_extra_seeds(ds: Any, seeds: Any) -> tuple[int, ...]:
    """The extra training seeds, checked: distinct non-negative integers, not the dataset's own seed, not a
    fresh-subject seed, and only for a simulated dataset (real recordings have no other seeds)."""
    from imubench.data.release import FRESH_SEEDS

    values = tuple(seeds or ())
    if not values:
        return ()
    if ds.meta.provenance.get("source") != "simulated":
        raise InputError(f"extra training seeds draw other simulated people; {ds.name!r} holds real recordings")
    if not all(isinstance(k, int) and not isinstance(k, bool) and k >= 0 for k in values) or len(set(values)) != len(
            values):  # fmt: skip
        raise InputError(f"extra training seeds must be distinct non-negative integers, got {list(values)!r}")
    if fresh := sorted(set(values) & set(FRESH_SEEDS)):
        raise InputError(f"seeds {fresh} hold the fresh-subject section's people (evaluation only); pick other "
                         f"extra training seeds (e.g. 10, 11, 12)")  # fmt: skip
    if ds.seed in values:
        raise InputError(f"seed {ds.seed} is the dataset's own release; its train split is already the training set")
    return values


def _save_checkpoint(path: Path, payload: dict[str, Any]) -> None:
    buf = io.BytesIO()
    torch.save(payload, buf)
    atomic_write_bytes(path, buf.getvalue())


def train(
    model: str,
    dataset: Any,
    config: TrainConfig | None = None,
    *,
    out_dir: str | os.PathLike[str] | None = None,
    resume: bool = False,
    scale: float | str | None = None,
    seed_data: int = 0,
    model_params: dict[str, Any] | None = None,
    log: Callable[[str], None] | None = print,
    max_epochs: int | None = None,
    threads: int | None = 1,
    micro_batch: int | None = None,
    recipe_name: str | None = None,
    force: bool = False,
    extra_train_seeds: tuple[int, ...] = (),
) -> TrainOutcome:
    """Train the registered learned estimator ``model`` on ``dataset``'s train split, selecting on val.

    ``dataset`` is a catalog name (``scale``/``seed_data`` pick the synthetic release), a path or a Dataset.
    ``config`` is the recipe (default: ``recipe(recipe_name or "cpu")``); ``recipe_name`` names the recipe it
    derives from in the provenance and its command (default: the nearest named one). ``model_params`` are the
    estimator's hyperparameters. The untrained network (epoch 0) is a candidate for the best checkpoint.
    Writes ``<out_dir>/<model>__<dataset>.pt`` (best ``state_dict``) and ``.json`` (provenance), and a
    checkpoint every epoch; ``resume=True`` continues from that checkpoint and gives the same result as an
    uninterrupted run. ``max_epochs`` stops early (after that many epochs in total) for interruption tests.
    ``threads`` sets torch's intra-op threads (None leaves it): one thread is the fastest for recurrent networks
    on small CPUs, since each time step is too small to split and extra threads spin-wait on a busy machine
    (measured 15x slower with 2 threads on a loaded 2-core machine). ``micro_batch`` bounds memory (see
    :func:`train_step`); it is recorded in the provenance. A run folder that already holds a run is never
    overwritten: ``resume`` continues it (and refuses when there is nothing to resume), ``force`` starts it over.
    ``extra_train_seeds`` adds the train split of those seeds of the same simulated dataset (other simulated people;
    generated on first use, train split only) to the training set: never a test subject of any seed, never a
    fresh-subject seed (:data:`~imubench.data.release.FRESH_SEEDS`), validation stays the dataset's own. The
    provenance records it (``training.extra_training``) and the board marks such rows.
    Returns a :class:`TrainOutcome`.
    """
    from imubench.data.catalog import open_dataset

    if config is None:
        config, recipe_name = recipe(recipe_name or DEFAULT_RECIPE), recipe_name or DEFAULT_RECIPE
    elif recipe_name is None:
        recipe_name = nearest_recipe(config)
    elif recipe_name not in RECIPES:
        recipe(recipe_name)  # the error naming the known recipes
    if micro_batch is not None and (isinstance(micro_batch, bool) or not isinstance(micro_batch, int)
                                    or micro_batch < 1):  # fmt: skip
        raise InputError(f"micro_batch must be a positive number of trials per chunk, got {micro_batch!r}")
    if micro_batch is not None and config.carry_state:
        raise InputError("micro_batch and carry_state do not combine: a carried state belongs to its whole batch")
    if resume and force:
        raise InputError("--resume continues a run and --force starts it over: give one of them")
    say = log or (lambda _msg: None)
    if threads is not None:
        torch.set_num_threads(threads)
    info = estimator_info(model)
    est = make_estimator(model, **(model_params or {}))
    if not isinstance(est, TorchEstimator):
        raise InputError(f"estimator {model!r} is not a learned (torch) estimator; trainable ones derive from "
                         "imubench.training.TorchEstimator (see `imubench estimators`)")  # fmt: skip
    ds = open_dataset(dataset, scale=scale, seed=seed_data)
    for split in ("train", "val"):
        if split not in ds.splits or not ds.splits[split]:
            raise InputError(f"dataset {ds.name!r} has no {split!r} split to train with; splits: {sorted(ds.splits)}")
    identity = _dataset_identity(ds)
    extra_seeds = check_extra_seeds(ds, extra_train_seeds)
    hyper = est.hyperparameters()
    key = {**hyper, "extra_train_seeds": list(extra_seeds)} if extra_seeds else hyper
    out = Path(out_dir) if out_dir is not None else default_out_dir(model, ds.name, config, str(ds.sha256), key)
    ckpt_path = out / CHECKPOINT
    weights_path = out / f"{model}__{ds.name}.pt"
    if resume and not ckpt_path.exists():
        raise InputError(f"--resume: there is no checkpoint in {out} to resume (runs are kept apart by recipe and "
                         "hyperparameters, so a changed option is a new run); drop --resume to start it")  # fmt: skip
    if not resume and not force and (ckpt_path.exists() or weights_path.exists()):
        raise InputError(f"{out} already holds a run of {model} (checkpoint or weights); add --resume to continue "
                         "it, --force to start it over (its files are replaced), or choose another --out")  # fmt: skip
    out.mkdir(parents=True, exist_ok=True)

    torch.manual_seed(config.seed)
    module = est.build_module(tuple(ds.segments), config)
    loss_fn = get_loss(config.loss)
    optimizer = make_optimizer(module, config)

    t_load = time.perf_counter()
    train_trials = _split(ds, "train", config.use_magnetometer)
    extra_training = None
    if extra_seeds:
        from imubench.data.catalog import load_dataset

        base_subjects = ds.split_summary()["train"]["subjects"]
        added, n_subjects = [], 0
        for k in extra_seeds:  # each seed's people are other people, so the counts add up
            other = load_dataset(ds.name, scale=ds.scale, seed=k, split_only="train", progress=log is not None)
            added += _split(other, "train", config.use_magnetometer)
            n_subjects += other.split_summary()["train"]["subjects"]
        train_trials = [*train_trials, *added]
        extra_training = {"seeds": list(extra_seeds), "n_subjects": n_subjects, "base_subjects": base_subjects,
                          "n_trials": len(added)}  # fmt: skip
        say(f"extra training data: {len(added)} trials of {n_subjects} subjects from seeds {list(extra_seeds)} "
            f"(train splits only) beside the {base_subjects} subjects of the fixed train split")  # fmt: skip
    val_items = [_with_extra(est, t) for t in _split(ds, "val", config.use_magnetometer)]
    say(f"loaded {len(train_trials)} train / {len(val_items)} val trials of {ds.name} in "
        f"{time.perf_counter() - t_load:.1f} s")  # fmt: skip
    if config.carry_state:
        # Batches of whole trials, one step per window of the batch's longest trial: the count depends on the
        # shuffle, so the schedule follows each epoch's own count (below) and this is the unshuffled one.
        steps_per_epoch = carried_step_count(batch_groups(train_trials, config.batch_size), config.window)
    else:
        steps_per_epoch = math.ceil(len(cut_windows(train_trials, config.window)) / config.batch_size)
    total_steps = steps_per_epoch * config.epochs
    warmup_steps = max(1, round(config.warmup_epochs * steps_per_epoch)) if config.warmup_epochs > 0 else 0

    start_epoch, step, history = 0, 0, []
    best: dict[str, Any] = {"loss": math.inf, "qad_deg": math.nan, "epoch": -1, "state": None}
    initial: dict[str, float] | None = None
    wall_before = 0.0
    if resume:
        ckpt = _read_checkpoint(ckpt_path)
        if ckpt.get("recipe") != config.to_dict() or ckpt.get("dataset_sha256") != ds.sha256:
            changed = sorted(k for k, v in config.to_dict().items() if (ckpt.get("recipe") or {}).get(k) != v)
            what = f"recipe fields {changed}" if changed else "dataset"
            raise InputError(f"checkpoint {ckpt_path} was written for another {what}; resuming needs the run's own "
                             "options: use a new --out, or drop --resume (and add --force) to start over")  # fmt: skip
        # Checked before loading, so another network's checkpoint is one line, not a size-mismatch dump.
        if ckpt.get("model_name", model) != model or ckpt.get("hyperparameters", hyper) != hyper:
            raise InputError(f"checkpoint {ckpt_path} is of {ckpt.get('model_name')!r} with hyperparameters "
                             f"{ckpt.get('hyperparameters')}, not of {model!r} with {hyper}; resume with the "
                             "run's own -p options or use a new --out")  # fmt: skip
        module.load_state_dict(ckpt["model"])
        optimizer.load_state_dict(ckpt["optimizer"])
        start_epoch, step, history = int(ckpt["epoch"]) + 1, int(ckpt["step"]), list(ckpt["history"])
        best = {"loss": float(ckpt["best_loss"]), "qad_deg": float(ckpt["best_qad_deg"]),
                "epoch": int(ckpt["best_epoch"]), "state": ckpt["best_state"]}  # fmt: skip
        wall_before = float(ckpt["wall_s"])
        initial = ckpt.get("initial")
        say(f"resuming {model} from epoch {start_epoch + 1}/{config.epochs} ({ckpt_path})")

    n_params = sum(p.numel() for p in module.parameters())
    say(f"training {model} ({n_params} parameters) on {ds.name} [{ds.sha256[:12]}]: {config.epochs} epochs x "
        f"{steps_per_epoch} steps, batch {config.batch_size}, window {config.window or 'full'}"
        f"{' (state carried across windows)' if config.carry_state else ''}, loss {config.loss}, "
        f"output {config.output}, magnetometer {'on' if config.use_magnetometer else 'off'}, "
        f"augment {'on' if config.augment else 'off'}"
        f"{', heading turns' if config.heading_augment else ''}")  # fmt: skip
    t0 = time.perf_counter()
    if start_epoch == 0:
        # The untrained network is a candidate too: a hybrid or complementary network starts as a filter, and
        # training must never ship something worse on validation than that start (epoch 0).
        val_loss, val_qad = evaluate_split(module, val_items, config)
        initial = {"val_loss": val_loss, "val_qad_deg": val_qad}
        best = {"loss": val_loss, "qad_deg": val_qad, "epoch": 0, "state": copy.deepcopy(module.state_dict())}
        say(f"epoch   0/{config.epochs}  (untrained)  val {val_loss:.4f} ({val_qad:.2f} deg) *")
    last_epoch = config.epochs if max_epochs is None else min(config.epochs, max_epochs)
    for epoch in range(start_epoch, last_epoch):
        t_epoch = time.perf_counter()
        # Every random draw of an epoch derives from (seed, epoch): a resumed run repeats it exactly.
        torch.manual_seed(config.seed * 100_003 + epoch)
        gen = torch.Generator().manual_seed(config.seed * 1_000_003 + epoch)
        level = strength(epoch, config.epochs) if config.augment else 0.0
        trials = [_with_extra(est, augment(t, config, level, gen)) for t in train_trials]
        module.train()
        train_loss = train_weight = 0.0
        if config.carry_state:
            groups = batch_groups(trials, config.batch_size, generator=gen)
            n_epoch = carried_step_count(groups, config.window)
            done = 0
            for group in groups:
                # The schedule's position: this epoch's own step count mapped onto the nominal one.
                def lr_at(i: int, first: int = done, e: int = epoch, n: int = n_epoch) -> float:
                    return cosine_warmup_lr((e + (first + i) / n) * steps_per_epoch, total_steps, warmup_steps,
                                            config.lr, config.lr_min)  # fmt: skip

                loss_value, n_valid, n_steps = carried_steps(module, optimizer, group, config.window, loss_fn, lr_at,
                                                             config.clip_value)  # fmt: skip
                lr = lr_at(n_steps - 1)
                done += n_steps
                step += n_steps
                train_loss += loss_value * n_valid
                train_weight += n_valid
        else:
            for chunk in batch_groups(cut_windows(trials, config.window), config.batch_size, generator=gen):
                lr = cosine_warmup_lr(step, total_steps, warmup_steps, config.lr, config.lr_min)
                loss_value, n_valid = train_step(module, optimizer, chunk, loss_fn, lr, config.clip_value,
                                                 micro_batch)  # fmt: skip
                if not math.isfinite(loss_value):
                    raise FloatingPointError(f"training loss became {loss_value} at epoch {epoch + 1}, step "
                                             f"{step + 1}")  # fmt: skip
                step += 1
                train_loss += loss_value * n_valid
                train_weight += n_valid
        val_loss, val_qad = evaluate_split(module, val_items, config)
        seconds = time.perf_counter() - t_epoch
        history.append({"epoch": epoch + 1, "train_loss": train_loss / max(train_weight, 1), "val_loss": val_loss,
                        "val_qad_deg": val_qad, "lr": lr, "seconds": seconds, "augment_strength": level})  # fmt: skip
        improved = val_loss < best["loss"]
        if improved:
            best = {"loss": val_loss, "qad_deg": val_qad, "epoch": epoch + 1,
                    "state": copy.deepcopy(module.state_dict())}  # fmt: skip
        say(f"epoch {epoch + 1:>3}/{config.epochs}  train {history[-1]['train_loss']:.4f}  val {val_loss:.4f} "
            f"({val_qad:.2f} deg){' *' if improved else '  '}  lr {lr:.2e}  {seconds:.1f} s")  # fmt: skip
        _save_checkpoint(ckpt_path, {
            "model": module.state_dict(), "optimizer": optimizer.state_dict(), "epoch": epoch, "step": step,
            "history": history, "best_loss": best["loss"], "best_qad_deg": best["qad_deg"],
            "best_epoch": best["epoch"], "best_state": best["state"], "recipe": config.to_dict(),
            "dataset_sha256": ds.sha256, "wall_s": wall_before + time.perf_counter() - t0, "initial": initial,
            "model_name": model, "hyperparameters": hyper,
        })  # fmt: skip

    from imubench import sysinfo

    wall = wall_before + time.perf_counter() - t0
    epochs_run = len(history)
    provenance = {
        "model": {
            "name": model,
            "version": info.version,
            "family": info.family,
            "class": f"{type(est).__module__}:{type(est).__qualname__}",
            "hyperparameters": hyper,
            "n_parameters": n_params,
        },  # fmt: skip
        "dataset": identity,
        "splits": {"train": split_record(ds, "train"), "val": split_record(ds, "val")},
        "trained_on": [f"{ds.name}:train", *(f"{ds.name}@seed-{k}:train" for k in extra_seeds)],
        "selected_on": [f"{ds.name}:val"],
        "segments": list(ds.segments),
        "fs": float(ds.fs),
        "recipe": config.to_dict(),
        "training": {
            "epochs_run": epochs_run,
            "complete": epochs_run == config.epochs,
            "optimizer_steps": step,
            "steps_per_epoch": steps_per_epoch,
            "micro_batch": micro_batch,
            "recipe_name": recipe_name,
            "initial": initial,
            **({"extra_training": extra_training} if extra_training else {}),
            "best_epoch": best["epoch"],
            "best_val_loss": best["loss"],
            "best_val_qad_deg": best["qad_deg"],
            "wall_s": wall,
            "minutes_per_epoch": wall / 60 / epochs_run if epochs_run else None,
            "history": history,
        },  # fmt: skip
        "environment": {
            **sysinfo.environment(),
            "machine": platform.machine(),
            "torch_threads": torch.get_num_threads(),
        },  # fmt: skip
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
        "command": training_command(
            model,
            ds.name,
            config,
            recipe_name,
            scale=identity.get("scale"),
            data_seed=identity.get("seed"),
            hyperparameters=hyper,
            micro_batch=micro_batch,
            extra_train_seeds=extra_seeds,
        ),  # fmt: skip
    }
    weights_path = out / f"{model}__{ds.name}.pt"
    if best["state"] is None:
        raise InputError(f"no epoch finished for {model}; nothing to save")
    save_weights(weights_path, best["state"], provenance)
    say(f"best epoch {best['epoch']}/{config.epochs}: val loss {best['loss']:.4f}, val QAD {best['qad_deg']:.2f} deg; "
        f"{wall / 60:.1f} min -> {weights_path}")  # fmt: skip
    return TrainOutcome(weights_path, weights_path.with_suffix(".json"), read_provenance(weights_path))
