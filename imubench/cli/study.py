"""Studies as one command: ``imubench study robustness`` (and, with the training pipeline, ``ablations``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from imubench.cli._common import FORMAT_OPTION, Format, emit_json, fail, info, parse_scale
from imubench.cli.app import app
from imubench.cli.run import BACKEND_HELP, JOBS_HELP

study_app = typer.Typer(help="Studies as one command: robustness under perturbations, the paper's ablations.",
                        no_args_is_help=True)  # fmt: skip
app.add_typer(study_app, name="study")


def _split_names(values: list[str] | None) -> list[str]:
    """Repeatable options that also take comma-separated lists (``-e a,b -e c``)."""
    return [v.strip() for item in values or [] for v in item.split(",") if v.strip()]


@study_app.command("robustness")
def robustness(
    estimator: list[str] = typer.Option(
        None,
        "--estimators",
        "--estimator",
        "-e",
        help="estimator names or families (repeatable or comma-separated), or your own as module:Class or "
        "path/to/file.py:Class; default every registered estimator but family 'user'",
    ),
    dataset: list[str] = typer.Option(None, "--dataset", "-d", help="dataset(s); default both synthetic ones"),
    kind: list[str] = typer.Option(
        None, "--kind", "-k", help="perturbation kinds: magnetic, dropout, gyro-bias, mag-off (default all)"
    ),
    seed: int = typer.Option(0, help="perturbation seed (every estimator sees the same perturbed readings)"),
    trials: int | None = typer.Option(None, help="only the first N trials of the test split (default all)"),
    scale: str | None = typer.Option(None, help="synthetic dataset scale (default: the suite default)"),
    jobs: int | None = typer.Option(None, "--jobs", "-j", help=JOBS_HELP),
    backend: str = typer.Option("local", help=BACKEND_HELP),
    scheduler: str | None = typer.Option(None, help="Dask scheduler address with --backend dask"),
    out: Path | None = typer.Option(
        None, help="folder for robustness.json/.md and the plots (default <data home>/studies/robustness)"
    ),
    board: bool = typer.Option(
        False, "--leaderboard", help="also write the robustness section of your local leaderboard (data home)"
    ),
    reference: bool = typer.Option(
        False,
        "--reference",
        help="maintainers: write the robustness section of the "
        "committed reference board (the checkout's leaderboard/) instead",
    ),
    cache: bool = typer.Option(True, help="reuse finished cells (and clean jobs) from the cache"),
    fmt: Format = FORMAT_OPTION,
) -> None:
    """Every estimator on the test split under graded, seeded perturbations: QAD per level, the mean increase,
    degradation plots; with --leaderboard, the robustness section of the leaderboard."""
    from imubench.paths import data_home
    from imubench.studies.perturb import default_levels
    from imubench.studies.robustness import KINDS, run_robustness

    kinds = _split_names(kind)
    bad = [k for k in kinds if k not in KINDS]
    if bad:
        fail(f"unknown --kind {', '.join(bad)}; expected some of {', '.join(KINDS)}")
    levels = [lv for lv in default_levels() if lv.is_clean or not kinds or lv.kind in kinds]
    study = run_robustness(estimators=_split_names(estimator) or None, datasets=dataset or None, levels=levels,
                           seed=seed, trials=trials, scale=parse_scale(scale), jobs=jobs, backend=backend,
                           scheduler=scheduler, progress=fmt is Format.table, cache=cache)  # fmt: skip
    folder = out if out is not None else data_home() / "studies" / "robustness"
    paths = study.save(folder)
    if board or reference:
        from imubench.studies.board import write_board

        paths += write_board(study, reference=reference)
    _report(study, paths, fmt)


@study_app.command("ablations")
def ablations(
    dataset: list[str] = typer.Option(None, "--dataset", "-d", help="dataset(s); default both synthetic ones"),
    model: list[str] = typer.Option(
        None,
        "--models",
        "--model",
        "-m",
        help="learned estimators (repeatable or comma-separated); default the "
        "paper's five: lstm, comp-lstm, tgcn, comp-tgcn, lstm-mg-detach",
    ),
    variant: list[str] = typer.Option(
        None,
        "--variants",
        "--variant",
        "-v",
        help="recipe variants (default all eleven: baseline, no-augment, 6d, "
        "no-mag, window-50/5/2/1, mse, qdist, relqad)",
    ),
    budget: str = typer.Option(
        "full", help="full (the paper's recipe) or a named reduced budget: reduced, smoke (see docs/studies.md)"
    ),
    all_cells: bool = typer.Option(False, "--all-cells", help='also the cells the paper left empty ("-")'),
    jobs: int = typer.Option(1, "--jobs", "-j", help="cells trained at once in local processes"),
    backend: str = typer.Option("local", help=BACKEND_HELP),
    scheduler: str | None = typer.Option(None, help="Dask scheduler address with --backend dask"),
    out: Path | None = typer.Option(
        None, help="folder for ablations-<budget>.json/.md (default <data home>/studies/ablations)"
    ),
    fmt: Format = FORMAT_OPTION,
) -> None:
    """Train and evaluate every (model, variant, dataset) cell of the paper's ablation study; finished cells
    are kept, so an interrupted study resumes. Tables in the paper's layout, its values beside ours."""
    from imubench.studies.ablations import default_root, run_ablations

    study = run_ablations(datasets=dataset or None, models=_split_names(model) or None,
                          variants=_split_names(variant) or None, budget=budget, all_cells=all_cells, jobs=jobs,
                          backend=backend, scheduler=scheduler, progress=fmt is Format.table)  # fmt: skip
    paths = study.save(out if out is not None else default_root())
    _report(study, paths, fmt)


def _report(study: Any, paths: list[Path], fmt: Format) -> None:
    """Print a finished study (its table, or JSON with the files written); exit 1 when any cell failed."""
    if fmt is Format.json:
        emit_json({**study.to_dict(), "files": [str(p) for p in paths]})
    else:
        typer.echo(study.format())
        info("wrote " + ", ".join(str(p) for p in paths))
    if study.failures:
        raise typer.Exit(1)
