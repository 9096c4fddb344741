"""Running estimators: ``evaluate``, ``run-baselines``, ``tune`` and ``bench``."""

from __future__ import annotations

import math

import typer

from imubench.cli._common import FORMAT_OPTION, Format, emit_json, fail, info, parse_params, parse_scale, resolve_jobs
from imubench.cli.app import app

#: The longest signal ``imubench bench`` synthesises (samples per segment): bounded memory, never a MemoryError.
MAX_BENCH_SAMPLES = 1_000_000

BACKEND_HELP = "local (processes on this machine) or dask (an existing cluster, extra 'dask')"
JOBS_HELP = "parallel worker processes (default: the available CPU cores; the results do not depend on it)"


@app.command()
def evaluate(
    estimator: str = typer.Argument(
        ...,
        help="registered estimator name (see `imubench estimators`), or your own class as module:Class or "
        "path/to/file.py:Class (the file is run, as python would run it)",
    ),
    dataset: str = typer.Option(..., "--dataset", "-d", help="dataset name, e.g. synth-mtwawinda"),
    split: str = typer.Option("test", help="split to evaluate"),
    param: list[str] = typer.Option(None, "--param", "-p", help="estimator parameter name=value (repeatable)"),
    scale: str | None = typer.Option(None, help="synthetic dataset scale (default: the suite default)"),
    jobs: int | None = typer.Option(None, "--jobs", "-j", help=JOBS_HELP),
    backend: str = typer.Option("local", help=BACKEND_HELP),
    scheduler: str | None = typer.Option(None, help="Dask scheduler address with --backend dask"),
    quiet: bool = typer.Option(
        False, "--quiet", "-q", help="no progress bars; print one line (QAD and the result file) instead of the summary"
    ),
    job_timeout: float | None = typer.Option(
        None,
        "--job-timeout",
        help="seconds one trial may take; a trial that runs longer fails with a clear error (a hanging estimator)",
    ),
    fmt: Format = FORMAT_OPTION,
) -> None:
    """Run one estimator over a split; write predictions and result files; print the summary."""
    from imubench.harness import default_jobs
    from imubench.harness import evaluate as run_evaluate
    from imubench.results import format_result

    result = run_evaluate(
        estimator,
        dataset,
        split=split,
        params=parse_params(param),
        jobs=default_jobs(jobs),
        backend=backend,
        scheduler=scheduler,
        progress=fmt is Format.table and not quiet,
        scale=parse_scale(scale),
        job_timeout=job_timeout,
    )
    if fmt is Format.json:
        emit_json(result.to_dict())
    elif quiet:
        typer.echo(f"{result.name} on {result.dataset['name']} {result.split['name']}: QAD "
                   f"{result.summary['qad_mean_deg']:.2f} ± {result.summary['qad_std_deg']:.2f} deg -> "
                   f"{result.files.get('result', '')}")  # fmt: skip
    else:
        typer.echo(format_result(result))


@app.command("run-baselines")
def run_baselines(
    dataset: list[str] = typer.Option(None, "--dataset", "-d", help="dataset(s); default both synthetic ones"),
    scale: str | None = typer.Option(None, help="synthetic dataset scale (default: the suite default)"),
    estimator: list[str] = typer.Option(
        None,
        "--estimator",
        "-e",
        help="only these estimators (repeatable): baseline names, or your own as module:Class or "
        "path/to/file.py:Class, ranked among the baselines of the same release",
    ),
    jobs: int | None = typer.Option(None, "--jobs", "-j", help=JOBS_HELP),
    backend: str = typer.Option("local", help=BACKEND_HELP),
    scheduler: str | None = typer.Option(None, help="Dask scheduler address with --backend dask"),
    reference: bool = typer.Option(
        False,
        "--reference",
        help="maintainers: regenerate the committed reference "
        "board (the checkout's leaderboard/ and its LEADERBOARD.md) instead of "
        "writing your local board in the data home",
    ),
    job_timeout: float | None = typer.Option(
        None,
        "--job-timeout",
        help="seconds one trial may take; a trial that runs longer fails with a clear error, the others go on",
    ),
    section: str = typer.Option(
        "fixed-split",
        "--section",
        help="fixed-split (the paper's split of seed 0, the headline) or fresh-subjects (the test subjects of "
        "dataset seeds 1-5: 10 new people per dataset, no retraining; generates their test split on first use)",
    ),
    fmt: Format = FORMAT_OPTION,
) -> None:
    """Every baseline on the test split of each dataset; entries on your local board (data home), printed
    beside the committed reference rows of the same dataset release."""
    from imubench.studies.suite import run_baselines as run

    if reference and scale is not None and parse_scale(scale) not in (None, 1.0, "1.0", "1"):
        fail("--reference holds the default releases only (scale 1.0); drop --scale")
    report = run(datasets=dataset or None, scale=parse_scale(scale), estimators=estimator or None,
                 jobs=None if jobs is None else resolve_jobs(jobs),
                 progress=fmt is Format.table, backend=backend, scheduler=scheduler,
                 reference=reference, job_timeout=job_timeout, section=section)  # fmt: skip
    if fmt is Format.json:
        emit_json({"ok": report.ok, "n_jobs": report.n_jobs, "n_computed": report.n_computed,
                   "n_cached": report.n_cached, "wall_s": report.wall_s, "phases_s": report.phases,
                   "workers": report.workers,
                   "results": [r.to_dict() for r in report.results],
                   "failures": [f.describe() for f in report.failures]})  # fmt: skip
    else:
        typer.echo(report.format())
        side = _beside_paper(report) if section == "fixed-split" else ""
        if side:
            typer.echo("\n" + side)
    if not report.ok:
        raise typer.Exit(1)


def _beside_paper(report: object) -> str:
    """Our classical-filter means beside the paper's table, for the synthetic datasets that were run."""
    from imubench.studies.reproduce import format_beside_paper

    return format_beside_paper(getattr(report, "results", []))


@app.command()
def reproduce(
    scale: str | None = typer.Option(None, help="synthetic dataset scale (default: the suite default)"),
    seed: list[int] = typer.Option([0], "--seed", help="dataset seed(s) (repeatable)"),
    jobs: int | None = typer.Option(None, "--jobs", "-j", help=JOBS_HELP),
    hardware: str = typer.Option(
        "profile",
        help="'profile' (the documented hardware), 'noise-free' (every "
        "sensor, mounting and field error off; the N-pose calibration kept) or 'ideal' "
        "(readings exactly in the segment frame: what the motion alone costs)",
    ),
    budget: bool = typer.Option(
        False,
        "--budget",
        help="the error budget instead: per filter and dataset, QAD "
        "on ideal → noise-free → profile and what each stage adds (first --seed only)",
    ),
    nn: bool = typer.Option(True, "--nn/--no-nn", help="also the paper's neural-network table beside ours"),
    fmt: Format = FORMAT_OPTION,
) -> None:
    """The paper's classical-filter table beside ours on both synthetic datasets (means within ±25 %?)."""
    from imubench.data.catalog import HARDWARE_VARIANTS
    from imubench.errors import InputError, UnknownNameError
    from imubench.studies import reproduce as repro
    from imubench.studies import reproduce_nn

    # Checked before anything is generated or locked: a bad option must cost nothing and leave nothing behind.
    if hardware not in HARDWARE_VARIANTS:
        raise UnknownNameError.of("hardware variant", hardware, HARDWARE_VARIANTS)
    if budget and hardware != "profile":
        raise InputError(
            "--budget compares every hardware variant itself (ideal, noise-free, profile): drop --hardware"
        )
    bad_seeds = [s for s in seed if s < 0]
    if bad_seeds:
        raise InputError(f"--seed must be a non-negative dataset seed, got {bad_seeds[0]}")
    if budget:
        workers = None if jobs is None else resolve_jobs(jobs)
        bf = repro.budget(scale=parse_scale(scale), seed=seed[0], jobs=workers, progress=fmt is Format.table)
        if fmt is Format.json:
            emit_json({"rows": bf.to_dict(orient="records"), "floor": bf.attrs["floor"]})
        else:
            typer.echo(repro.format_budget(bf))
        return
    df = repro.reproduce(
        scale=parse_scale(scale),
        seeds=tuple(seed),
        jobs=None if jobs is None else resolve_jobs(jobs),
        progress=fmt is Format.table,
        hardware=hardware,
    )
    nets = (
        reproduce_nn.reproduce_nn(scale=parse_scale(scale), seeds=tuple(seed), jobs=jobs, progress=fmt is Format.table)
        if nn and hardware == "profile"
        else None
    )
    if fmt is Format.json:
        records = df.to_dict(orient="records")
        emit_json(records if nets is None else {"classical": records, "nn": nets.to_dict(orient="records")})
    else:
        typer.echo(repro.format_reproduction(df))
        if nets is not None:
            typer.echo("\n" + reproduce_nn.format_nn(nets))


@app.command()
def tune(
    estimator: str = typer.Argument(..., help="registered estimator name, module:Class or path/to/file.py:Class"),
    dataset: str = typer.Option(..., "--dataset", "-d", help="dataset name"),
    split: str = typer.Option("val", help="split to tune on (test is refused unless it is the only split)"),
    grid: list[str] = typer.Option(..., "--grid", "-g", help="name=start:stop:n (repeatable)"),
    jobs: int = typer.Option(1, "--jobs", "-j", help="parallel worker processes"),
    scale: str | None = typer.Option(None, help="synthetic dataset scale (default: the suite default)"),
    top: int = typer.Option(20, help="rows of the table to print"),
    fmt: Format = FORMAT_OPTION,
) -> None:
    """Trial-agnostic tuning: one parameter set minimising the mean per-trial error on a non-test split."""
    from imubench.studies import tune as tuning

    result = tuning.tune(
        estimator, dataset, split, tuning.parse_grid(grid), jobs=resolve_jobs(jobs), scale=parse_scale(scale)
    )
    if fmt is Format.json:
        emit_json(result.to_dict())
    else:
        typer.echo(tuning.format_result(result, top=top))


@app.command()
def bench(
    segments: int = typer.Option(17, help="segments for the per-sample·segment figures"),
    seconds: float = typer.Option(60.0, help="signal length in seconds"),
    fs: float = typer.Option(100.0, help="sampling rate of the test signal (Hz)"),
    repeats: int = typer.Option(3, help="repeats per timing (the best is kept)"),
    peers: bool = typer.Option(True, help="also time ahrs and vqf when installed"),
    learned: bool = typer.Option(True, help="also time one streaming step of each learned baseline"),
    fmt: Format = FORMAT_OPTION,
) -> None:
    """Speed of every baseline (streaming and batch) beside ahrs and vqf, in one run, with ratios."""
    from imubench import bench as benchmark
    from imubench.bench import learned as bench_learned

    if segments < 1 or not seconds > 0 or not fs > 0 or repeats < 1:
        fail("--segments, --seconds, --fs and --repeats must be positive numbers")
    if not (math.isfinite(seconds) and math.isfinite(fs)) or seconds * fs > MAX_BENCH_SAMPLES:
        fail(
            f"--seconds x --fs must be a finite signal of at most {MAX_BENCH_SAMPLES:,} samples (e.g. 600 s at "
            f"1 kHz), got {seconds:g} s at {fs:g} Hz"
        )
    if fmt is Format.table:
        info("timing filters (numba kernels compile on first use)...")
    df = benchmark.run_bench(segments=segments, seconds=seconds, fs=fs, repeats=repeats, peers=peers)
    nets = bench_learned.learned_step_latency() if learned else None
    if fmt is Format.json:
        emit_json({"rows": df.to_dict(orient="records"),
                   "ratios": benchmark.ratios(df, segments=segments).to_dict(orient="records"),
                   "learned": [] if nets is None else nets.to_dict(orient="records")})  # fmt: skip
    else:
        typer.echo(benchmark.format_bench(df, segments=segments))
        if nets is not None:
            typer.echo("\n" + bench_learned.format_learned(nets))
