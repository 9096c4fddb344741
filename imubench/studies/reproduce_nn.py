"""The paper's neural-network table beside ours: QAD and inference time of every learned baseline.

Our rows are the shipped weights (or any registered learned estimator) evaluated on the test split of both
synthetic datasets; the paper's rows are :data:`imubench.paper.PAPER_NN` (real CIP data, i9-10940X). Each of
our rows says how far its training got (epochs run of the recipe's), read from its weights' provenance.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import pandas as pd

from imubench.paper import DATASET_FOR, PAPER_NN, PAPER_NN_ESTIMATORS


def _training_note(estimator: Any, dataset: str) -> str:
    """``"25/25 epochs"`` from the provenance of the weights ``estimator`` uses on ``dataset`` ('' if none)."""
    weights_for = getattr(estimator, "weights_for", None)
    if weights_for is None:
        return ""
    from imubench.training.weights import read_provenance

    try:
        prov = read_provenance(weights_for(dataset))
    except Exception:  # noqa: BLE001 - a row without weights is reported as missing, not a crash
        return ""
    return f"{prov['training']['epochs_run']}/{prov['recipe']['epochs']} epochs"


#: The longest status a table cell shows; the full text stays in the JSON rows.
STATUS_CELL_CHARS = 60


def short_status(status: str) -> str:
    """A status for a table cell: its first clause, cut to :data:`STATUS_CELL_CHARS` (a 200-character error
    message made the table unreadable)."""
    first = status.split(";")[0].split(". ")[0].strip()
    return first if len(first) <= STATUS_CELL_CHARS else first[: STATUS_CELL_CHARS - 1].rstrip() + "…"


def reproduce_nn(scale: float | str | None = None, seeds: Sequence[int] = (0,), jobs: int | None = None,
                 progress: bool = True) -> pd.DataFrame:  # fmt: skip
    """Every row of the paper's NN table that is registered here, on both synthetic datasets' test splits.

    One row per (dataset, seed, estimator): our QAD mean/std (degrees) and streaming latency (ms per full-body
    sample), the paper's, and the training state of the weights. Rows whose estimator is not registered or has
    no weights for the dataset get ``status`` saying so instead of numbers.
    """
    from imubench.data import load_dataset
    from imubench.errors import ImubenchError
    from imubench.estimators import estimator_info, make_estimator
    from imubench.harness import evaluate

    rows = []
    for seed in seeds:
        for family, name in DATASET_FOR.items():
            ds = load_dataset(name, scale=scale, seed=int(seed), progress=progress)
            for approach, variant, est in PAPER_NN_ESTIMATORS:
                paper = PAPER_NN[family][est]
                row: dict[str, Any] = {"dataset": name, "seed": int(seed), "approach": approach, "variant": variant,
                                       "estimator": est, "paper_mean": None if paper is None else paper.qad_mean,
                                       "paper_std": None if paper is None else paper.qad_std,
                                       "paper_ms": None if paper is None else paper.time_ms,
                                       "qad_mean": None, "qad_std": None, "latency_ms": None, "training": "",
                                       "status": ""}  # fmt: skip
                try:
                    estimator_info(est)
                except KeyError:
                    row["status"] = "not registered"
                    rows.append(row)
                    continue
                try:
                    res = evaluate(est, ds, split="test", jobs=jobs, progress=progress, cache=True)
                except ImubenchError as err:
                    row["status"] = str(err).splitlines()[0]
                else:
                    s = res.summary
                    row.update(qad_mean=s["qad_mean_deg"], qad_std=s["qad_std_deg"],
                               latency_ms=s.get("latency_ms_median"),
                               training=_training_note(make_estimator(est), name))  # fmt: skip
                rows.append(row)
    return pd.DataFrame(rows)


def _cell(mean: Any, std: Any) -> str:
    return "—" if mean is None or pd.isna(mean) else f"{mean:.2f} ± {std:.2f}"


def format_nn(df: pd.DataFrame) -> str:
    """Markdown: one block per (dataset, seed) in the paper's row order, ours beside the paper's."""
    lines: list[str] = []
    for (ds, seed), g in df.groupby(["dataset", "seed"], sort=True):
        lines += [f"### {ds} (seed {seed}), test split: the paper's NN table beside ours", "",
                  "| approach | variant | ours QAD° | paper QAD° | ours ms | paper ms | training |",
                  "|---|---|---|---|---|---|---|"]  # fmt: skip
        for _, r in g.iterrows():
            paper = (
                "diverged"
                if r["paper_mean"] is None or pd.isna(r["paper_mean"])
                else _cell(r["paper_mean"], r["paper_std"])
            )
            ours = short_status(r["status"]) or _cell(r["qad_mean"], r["qad_std"])
            ms = "—" if r["latency_ms"] is None or pd.isna(r["latency_ms"]) else f"{r['latency_ms']:.3f}"
            pms = "—" if r["paper_ms"] is None or pd.isna(r["paper_ms"]) else f"{r['paper_ms']:.2f}"
            lines.append(f"| {r['approach']} | {r['variant']} (`{r['estimator']}`) | {ours} | {paper} | {ms} | {pms} | "
                         f"{r['training']} |")  # fmt: skip
        lines.append("")
    lines.append("Paper: real CIP data, inference on an i9-10940X; ours: simulated data, this machine's full-body "
                 "streaming step (median).")  # fmt: skip
    return "\n".join(lines)
