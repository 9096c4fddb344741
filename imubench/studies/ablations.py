"""The paper's ablation study as one command: train and evaluate every (model, variant, dataset) cell.

A variant is a switch of the training recipe (:class:`imubench.training.TrainConfig`); a :class:`Budget`
says how much of the paper's recipe a machine can afford (epochs, dataset scale) and is printed on every
table. Each cell trains with :func:`imubench.training.train` (``resume=True``: a killed training continues
from its last epoch checkpoint), evaluates the best weights on the test split with :func:`imubench.evaluate`
(QAD and the full-body streaming step latency) and writes one JSON record atomically::

    <root>/<budget>-<hash>/<dataset>-<sha12>/<model>__<variant>.json   (root: <data home>/studies/ablations)

A finished record is never recomputed, so an interrupted study resumes where it stopped, on any backend:
cells are independent jobs on local processes or an existing Dask cluster (the harness's backends), and
a worker that dies loses at most its unfinished epoch. Tables put the paper's values beside ours and mark
each of our cells as the paper does, relative to our own baseline row: better, slightly worse (< 1°), worse.
"""

from __future__ import annotations

import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from imubench.errors import UnknownNameError
from imubench.io import atomic_write_json
from imubench.paths import plain_name
from imubench.results.identity import jsonable
from imubench.studies.paper_ablations import PAPER_DATASETS, PAPER_MODELS, PAPER_VARIANTS, paper_cell, paper_cells

#: Each variant as its changes to the paper's recipe (TrainConfig fields).
VARIANTS: dict[str, dict[str, Any]] = {
    "baseline": {}, "no-augment": {"augment": False}, "6d": {"output": "6d"}, "no-mag": {"use_magnetometer": False},
    "window-50": {"window": 50}, "window-5": {"window": 5}, "window-2": {"window": 2}, "window-1": {"window": 1},
    "mse": {"loss": "mse"}, "qdist": {"loss": "qdist"}, "relqad": {"loss": "relqad"},
}  # fmt: skip
#: Slightly worse than the baseline means less than this many degrees worse (the paper's threshold).
SLIGHT_DEG = 1.0
#: The paper's (and TrainConfig's default) number of epochs.
PAPER_EPOCHS = 25


@dataclass(frozen=True)
class Budget:
    """How much of the paper's recipe to spend per cell: ``epochs`` (None = the recipe's 25), the synthetic
    dataset ``scale`` (None = the suite default, 1.0: the paper's trial counts and lengths), and estimator
    hyperparameters (``model_params``, e.g. a smaller network; empty = the shipped sizes)."""

    name: str
    epochs: int | None = None
    scale: float | str | None = None
    model_params: tuple[tuple[str, Any], ...] = ()
    note: str = ""
    batch_size: int | None = None

    def overrides(self) -> dict[str, Any]:
        """TrainConfig changes of this budget (on top of a variant's)."""
        out: dict[str, Any] = {} if self.epochs is None else {"epochs": int(self.epochs)}
        if self.batch_size is not None:
            out["batch_size"] = int(self.batch_size)
        return out

    def describe(self) -> str:
        """One line printed on every table: the budget and how it differs from the paper's."""
        epochs = self.epochs or PAPER_EPOCHS
        scale = "1 (default)" if self.scale is None else str(self.scale)
        params = ", ".join(f"{k}={v}" for k, v in self.model_params) or "shipped sizes"
        full = " (the paper's recipe)" if self.name == "full" else ""
        batch = "" if self.batch_size is None else f", batch {self.batch_size} (paper: 64)"
        return (f"budget {self.name!r}{full}: {epochs} epochs (paper: 25){batch}, dataset scale {scale}, "
                f"networks: {params}" + (f"; {self.note}" if self.note else ""))  # fmt: skip

    def record(self) -> dict[str, Any]:
        return {"name": self.name, "epochs": self.epochs, "scale": self.scale, "batch_size": self.batch_size,
                "model_params": dict(self.model_params), "note": self.note}  # fmt: skip


BUDGETS: dict[str, Budget] = {
    "full": Budget("full"),
    # For this project's 2-core machines; sized by measuring per-cell time (docs/studies.md).
    "reduced": Budget(
        "reduced",
        epochs=4,
        scale=0.1,
        batch_size=8,
        note="trials 10 % as long; batch 8 so that a short run still makes about 60-90 optimizer "
        "steps (the full recipe makes about 75)",
    ),
    # Seconds per cell: for tests and for trying the command.
    "smoke": Budget("smoke", epochs=1, scale="small", model_params=(("hidden", 8),), note="tests only"),
}


def get_budget(name: str | Budget) -> Budget:
    """A named budget (``full``, ``reduced``, ``smoke``) or the given :class:`Budget`."""
    if isinstance(name, Budget):
        return name
    if name not in BUDGETS:
        raise UnknownNameError.of("budget", name, BUDGETS, hint=f"Known budgets: {', '.join(BUDGETS)}.")
    return BUDGETS[name]


def default_root() -> Path:
    """``<data home>/studies/ablations``."""
    from imubench.paths import data_home

    return data_home() / "studies" / "ablations"


def cell_path(root: Path, budget: Budget, dataset: Any, model: str, variant: str) -> Path:
    """Where the record of one cell lives (see the module docs); the budget folder carries a hash of the
    budget's content, so a changed budget never reuses cells trained under the old one."""
    import hashlib
    import json

    key = hashlib.sha256(json.dumps(budget.record(), sort_keys=True).encode()).hexdigest()[:8]
    return (
        Path(root)
        / f"{plain_name(budget.name)}-{key}"
        / f"{plain_name(dataset.name)}-{dataset.sha256[:12]}"
        / f"{plain_name(model)}__{plain_name(variant)}.json"
    )


def _load(path: Path) -> dict[str, Any] | None:
    import json

    try:
        rec = json.loads(path.read_text())
        return rec if isinstance(rec, dict) and rec.get("qad_mean_deg") is not None else None
    except (OSError, ValueError):
        return None  # missing or damaged: recompute


def run_cell(model: str, variant: str, dataset: Any, budget: Budget, root: str | Path,
             trainer: Callable[..., Any] | None = None, threads: int | None = None,
             parent_pid: int | None = None) -> dict[str, Any]:  # fmt: skip
    """Train and evaluate one cell (in whatever process this is called) and write its record; never raises.

    ``dataset``: a name (opened at ``budget.scale``), a path or a Dataset. ``trainer`` defaults to
    :func:`imubench.training.train` (same signature). A record already on disk is returned as it is
    (``cached: True``). On failure the record has ``error`` (and nothing is written). ``parent_pid`` (local
    worker processes): the worker exits when that process dies, as the harness's jobs do.
    """
    if parent_pid is not None:
        from imubench.harness import exit_with_parent

        exit_with_parent(parent_pid)
    t0 = time.perf_counter()
    head = {"model": model, "variant": variant, "budget": budget.record()}
    try:
        import torch

        from imubench.data.catalog import open_dataset
        from imubench.training import TrainConfig

        if threads:
            torch.set_num_threads(int(threads))
        ds = open_dataset(dataset, scale=budget.scale)
        head["dataset"] = ds.describe()
        path = cell_path(Path(root), budget, ds, model, variant)
        done = _load(path)
        if done is not None:
            return {**done, "cached": True}
        if variant not in VARIANTS:
            raise KeyError(f"unknown variant {variant!r}; known variants: {', '.join(VARIANTS)}")
        config = TrainConfig().replace(**VARIANTS[variant], **budget.overrides())
        train = trainer
        if train is None:
            from imubench.training import train
        from imubench.training.loop import CHECKPOINT

        run_dir = path.with_suffix("")  # the training run (checkpoint, weights) and the evaluation beside it
        # A killed cell's training continues from its checkpoint; a new cell starts one.
        outcome = train(model, ds, config, out_dir=run_dir / "train", resume=(run_dir / "train" / CHECKPOINT).exists(),
                        model_params=dict(budget.model_params) or None, log=None)  # fmt: skip
        t_eval = time.perf_counter()
        result = _evaluate(model, outcome.weights_path, ds, run_dir / "eval")
        prov = outcome.provenance.get("training", {})
        # The training's own wall time, summed over every run that resumed it (a killed worker's epochs count).
        t_train = float(prov.get("wall_s") or (t_eval - t0))
        rec = {
            **head, "recipe": config.to_dict(), "cached": False,
            "qad_mean_deg": result.summary["qad_mean_deg"], "qad_std_deg": result.summary["qad_std_deg"],
            "latency_ms_median": result.summary.get("latency_ms_median"),
            "latency_ms_std": result.summary.get("latency_ms_std"),
            "train_s": t_train, "eval_s": time.perf_counter() - t_eval,
            "epochs_run": prov.get("epochs_run"), "best_epoch": prov.get("best_epoch"),
            "optimizer_steps": prov.get("optimizer_steps"), "best_val_qad_deg": prov.get("best_val_qad_deg"),
            "weights": str(outcome.weights_path), "weights_sha256": result.provenance.get("weights_sha256"),
            "predictions_sha256": result.provenance.get("predictions_sha256"),
            "cpu": result.environment.get("cpu"), "torch_threads": torch.get_num_threads(),
        }  # fmt: skip
        atomic_write_json(path, jsonable(rec))
        return rec
    except Exception as err:  # noqa: BLE001 - a failing cell is reported, the others go on
        return {**head, "error": f"{type(err).__name__}: {err}", "traceback": traceback.format_exc(),
                "qad_mean_deg": None, "wall_s": time.perf_counter() - t0}  # fmt: skip


def _evaluate(model: str, weights: Path, ds: Any, out_dir: Path) -> Any:
    """The trained weights on the test split; the predictions file is dropped (its hash stays in the record)."""
    from imubench import evaluate, make_estimator

    result = evaluate(make_estimator(model, weights=str(weights)), ds, split="test", progress=False,
                      out_dir=out_dir)  # fmt: skip
    pred = result.files.get("predictions")
    if pred:
        Path(pred).unlink(missing_ok=True)  # 20-35 MB per cell at scale 1; the scores are what the study keeps
    return result


@dataclass
class AblationStudy:
    """The records of a study (one per cell) and how it ran; tables via :meth:`format`."""

    records: list[dict[str, Any]]
    budget: Budget
    models: list[str]
    variants: list[str]
    datasets: list[dict[str, Any]]
    wall_s: float = 0.0
    failures: list[str] = field(default_factory=list)

    def get(self, dataset: str, model: str, variant: str) -> dict[str, Any] | None:
        for r in self.records:
            if (r.get("dataset", {}).get("name"), r["model"], r["variant"]) == (dataset, model, variant):
                return r if r.get("qad_mean_deg") is not None else None
        return None

    @property
    def compute_s(self) -> float:
        """Training + evaluation seconds summed over every cell (cached cells count what they took then)."""
        return float(sum((r.get("train_s") or 0.0) + (r.get("eval_s") or 0.0) for r in self.records))

    def format_table(self, dataset: str, inference: bool = False) -> str:
        """The paper's layout for ``dataset``: variants as rows, models as columns; each cell ``ours | paper``
        (``inference``: also both inference times in ms). Marks: see :func:`mark`."""
        from tabulate import tabulate

        heads = ["variant"]
        for m in self.models:
            label = PAPER_MODELS.get(m, m)
            heads += [f"{label} ours", f"{label} paper"] + ([f"{label} ms ours", f"{label} ms paper"]
                                                             if inference else [])  # fmt: skip
        body = []
        for v in self.variants:
            line = [PAPER_VARIANTS.get(v, v)]
            for m in self.models:
                ours, base = self.get(dataset, m, v), self.get(dataset, m, "baseline")
                pap, pbase = paper_cell(dataset, v, m), paper_cell(dataset, "baseline", m)
                line += [_qad(ours, base, v), _qad(pap, pbase, v)]
                if inference:
                    line += [_ms(ours and ours.get("latency_ms_median"), ours and ours.get("latency_ms_std")),
                             _ms(pap and pap["time_ms"], pap and pap["time_ms_std"])]  # fmt: skip
            body.append(line)
        return tabulate(body, headers=heads, tablefmt="github", disable_numparse=True)

    def format(self) -> str:
        """Per dataset: the QAD table and the inference-time table, each headed by the budget and compute."""
        legend = (
            f"Marks relative to the baseline row of the same column (the paper's rule): **bold** better, "
            f'*italic* slightly worse (< {SLIGHT_DEG:g}°), plain worse; — not run (or "-" in the paper). '
            "QAD mean ± std (°) on the test split; ms: median ± std of one full-body streaming step."
        )
        parts = []
        for d in self.datasets:
            name = d["name"]
            recs = [r for r in self.records if r.get("dataset", {}).get("name") == name and r.get("qad_mean_deg")]
            cpu = sum((r.get("train_s") or 0) + (r.get("eval_s") or 0) for r in recs)
            head = (
                f"{name} `{d['sha256'][:12]}` (the paper's {PAPER_DATASETS.get(name, '—')}) — "
                f"{self.budget.describe()}; {len(recs)} cell(s), {cpu / 60:.1f} min of training + evaluation"
            )
            parts.append(f"## {head}\n\n{self.format_table(name)}\n\n### Inference time — {head}\n\n"
                         f"{self.format_table(name, inference=True)}")  # fmt: skip
        parts.append(legend)
        parts.append(f"{sum(1 for r in self.records if r.get('qad_mean_deg') is not None)} cell(s) "
                     f"({sum(1 for r in self.records if r.get('cached'))} from earlier runs); "
                     f"{self.compute_s / 60:.1f} min of cell compute; {self.wall_s:.1f} s wall")  # fmt: skip
        if self.failures:
            parts.append(f"{len(self.failures)} FAILURE(S):\n" + "\n".join(f"  - {f}" for f in self.failures))
        return "\n\n".join(parts)

    def to_dict(self) -> dict[str, Any]:
        return jsonable(
            {
                "study": "ablations",
                "budget": self.budget.record(),
                "budget_text": self.budget.describe(),
                "models": self.models,
                "variants": self.variants,
                "datasets": self.datasets,
                "wall_s": self.wall_s,
                "compute_s": self.compute_s,
                "failures": self.failures,
                "records": [{k: v for k, v in r.items() if k != "traceback"} for r in self.records],
            }
        )

    def save(self, out_dir: str | Path) -> list[Path]:
        """Write ``ablations-<budget>.json`` and ``.md`` into ``out_dir``."""
        from imubench.io import atomic_write_text

        out = Path(out_dir)
        stem = f"ablations-{plain_name(self.budget.name)}"
        return [
            atomic_write_json(out / f"{stem}.json", self.to_dict()),
            atomic_write_text(out / f"{stem}.md", "# Ablation study\n\n" + self.format() + "\n"),
        ]


def mark(value: float, baseline: float | None, variant: str) -> str:
    """``better``, ``slight`` (worse by less than :data:`SLIGHT_DEG`), ``worse`` or ``baseline``."""
    if variant == "baseline" or baseline is None:
        return "baseline"
    if value < baseline:
        return "better"
    return "slight" if value - baseline < SLIGHT_DEG else "worse"


def _qad(cell: dict[str, Any] | None, base: dict[str, Any] | None, variant: str) -> str:
    if not cell or cell.get("qad_mean_deg") is None:
        return "—"
    text = f"{cell['qad_mean_deg']:.2f} ± {cell['qad_std_deg']:.2f}"
    how = mark(cell["qad_mean_deg"], base and base.get("qad_mean_deg"), variant)
    return {"better": f"**{text}**", "slight": f"*{text}*"}.get(how, text)


def _ms(value: float | None, std: float | None) -> str:
    return "—" if value is None else f"{value:.2f} ± {std or 0.0:.2f}"


def plan_cells(datasets: Sequence[str], models: Sequence[str] | None, variants: Sequence[str] | None,
               all_cells: bool = False) -> list[tuple[str, str, str]]:  # fmt: skip
    """(dataset, model, variant) cells to run: by default those the paper filled (its "-" left out) among the
    requested models and variants; ``all_cells`` fills the "-" too."""
    ms, vs = list(models or PAPER_MODELS), list(variants or VARIANTS)
    bad = [v for v in vs if v not in VARIANTS]
    if bad:
        raise KeyError(f"unknown variant(s) {bad}; known variants: {', '.join(VARIANTS)}")
    cells = []
    for d in datasets:
        filled = set(paper_cells(d)) if d in PAPER_DATASETS else None
        for v in vs:
            for m in ms:
                if all_cells or filled is None or (v, m) in filled or m not in PAPER_MODELS:
                    cells.append((d, m, v))
    return cells


def run_ablations(
    datasets: Sequence[str] | None = None,
    models: Sequence[str] | None = None,
    variants: Sequence[str] | None = None,
    budget: str | Budget = "full",
    all_cells: bool = False,
    jobs: int = 1,
    backend: str = "local",
    scheduler: Any = None,
    root: str | Path | None = None,
    trainer: Callable[..., Any] | None = None,
    progress: bool = True,
) -> AblationStudy:
    """Train and evaluate every requested cell (see :func:`plan_cells`), reusing finished ones.

    Cells run through the harness's backends: in this process (``jobs=1``), in ``jobs`` local processes, or
    on a Dask cluster (``backend="dask"``, ``scheduler`` an address or a ``Client``). With ``jobs > 1`` each
    local worker gets ``cpu_count // jobs`` torch threads. Failures are collected, never raised.
    """
    import os

    from imubench import harness
    from imubench.data.catalog import open_dataset
    from imubench.estimators import estimator_info
    from imubench.estimators.sources import is_spec
    from imubench.paper import DEFAULT_DATASETS

    t0 = time.perf_counter()
    b = get_budget(budget)
    names = list(datasets or DEFAULT_DATASETS)
    # Unknown names fail now, with a hint; a 'module:Class' or 'file.py:Class' spec stays as written, so every
    # worker process resolves it itself.
    ms = [m if is_spec(m) else estimator_info(m).name for m in (models or PAPER_MODELS) if estimator_info(m)]
    cells = plan_cells(names, ms, variants, all_cells)
    dsets = {n: open_dataset(n, scale=b.scale) for n in names}
    folder = Path(root) if root is not None else default_root()
    threads = max(1, (os.cpu_count() or 1) // max(1, jobs)) if backend == "local" and jobs > 1 else None
    calls = [(m, v, dsets[d], b, str(folder), trainer, threads) for d, m, v in cells]
    # Finished cells are read here, so a resumed study only ships unfinished ones to the workers.
    todo, records = [], []
    for call in calls:
        done = _load(cell_path(folder, b, call[2], call[0], call[1]))
        if done is not None:
            records.append({**done, "cached": True})
        else:
            todo.append(call)
    it = harness.run_calls(run_cell, todo, options=harness.RunOptions(backend, max(1, int(jobs)), scheduler))
    from tqdm.auto import tqdm

    failures = []
    with tqdm(total=len(calls), initial=len(records), disable=not progress, desc="cells (model x variant x dataset)",
              unit="cell", leave=False) as bar:  # fmt: skip
        for rec in it:
            records.append(rec)
            if rec.get("error"):
                failures.append(f"{rec['model']} / {rec['variant']} on {rec.get('dataset', {}).get('name')}: "
                                f"{rec['error']}")  # fmt: skip
            bar.update(1)
    order = {(d, m, v): i for i, (d, m, v) in enumerate(cells)}
    records.sort(key=lambda r: order.get((r.get("dataset", {}).get("name"), r["model"], r["variant"]), len(order)))
    used_variants = [v for v in (variants or VARIANTS) if any(c[2] == v for c in cells)]
    return AblationStudy(records, b, ms, used_variants, [dsets[n].describe() for n in names],
                         time.perf_counter() - t0, failures)  # fmt: skip
