"""The leaderboard side: ``submit``, ``leaderboard``, ``compare`` and ``plot``."""

from __future__ import annotations

from pathlib import Path

import typer

from imubench.cli._common import FORMAT_OPTION, Format, emit_json, info
from imubench.cli.app import app


@app.command()
def submit(
    predictions: Path = typer.Argument(..., help="predictions HDF5 file (one (T,S,4) array per trial)"),
    name: str = typer.Option(..., "--name", "-n", help="leaderboard name of the estimator"),
    meta: Path | None = typer.Option(None, help="JSON file with metadata (version, family, reference, ...)"),
    version: str | None = typer.Option(
        None, "--version", "-V", help="the entry's version (else the metadata's \"version\"; else '0', stated)"
    ),
    fmt: Format = FORMAT_OPTION,
) -> None:
    """Score a predictions file with the suite's own scorer and add it to the leaderboard."""
    from imubench.leaderboard import SubmissionError
    from imubench.leaderboard import submit as do_submit
    from imubench.results import format_result

    try:
        outcome = do_submit(predictions, name, meta=str(meta) if meta else None, version=version)
    except SubmissionError as err:
        typer.echo(f"error: {err}", err=True)  # the message starts with "submission rejected"
        raise typer.Exit(2) from None
    if fmt is Format.json:
        emit_json({"entry": str(outcome.path), "created": outcome.created, "notes": outcome.notes,
                   "result": outcome.result.to_dict()})  # fmt: skip
    else:
        for note in outcome.notes:
            info(f"note: {note}")
        typer.echo(format_result(outcome.result))
        typer.echo(f"\n{'added' if outcome.created else 'unchanged (identical entry)'}: {outcome.path}")


@app.command()
def leaderboard(
    dataset: list[str] = typer.Option(None, "--dataset", "-d", help="only these datasets"),
    fmt: str = typer.Option("md", "--format", "-f", help="md, csv, json, or html (a static site; needs --out)"),
    out: Path | None = typer.Option(None, "--out", "-o", help="with --format html: folder to write the site into"),
    stats: bool = typer.Option(
        True, "--stats/--no-stats", help="with --format html: descriptive statistics of local dataset files (cached)"
    ),
    board: str = typer.Option(
        "all", help="all (the committed reference rows and your local ones, marked), reference or local"
    ),
    section: str | None = typer.Option(
        None,
        "--section",
        help="only one section: fresh-subjects (the baselines on the test subjects of dataset seeds 1-5, pooled, "
        "as md or json)",
    ),
    write: bool = typer.Option(
        False,
        "--write",
        help="maintainers, with --board reference: re-render the committed leaderboard/"
        "LEADERBOARD.md from its entries (after a change to how the page is rendered; no score is recomputed)",
    ),
) -> None:
    """Render the leaderboard: rows ranked within one dataset release, reference and local rows together."""
    from imubench.cli._common import fail
    from imubench.leaderboard import leaderboard as render

    if write:
        from imubench import leaderboard as lb
        from imubench.errors import ImubenchError

        if board != "reference" or dataset or section is not None or fmt != "md" or out is not None:
            fail("--write re-renders the whole committed page: give it with --board reference and nothing else")
        try:
            path = lb.write_markdown(lb.require_reference_dir("re-renders"))
        except ImubenchError as err:
            fail(str(err).replace("--reference", "--write"))
        typer.echo(f"wrote {path}")
        return

    if section is not None:
        from imubench.leaderboard.fresh import FRESH_SECTION, boards_of, fresh_json, fresh_markdown

        if section != FRESH_SECTION:
            fail(f"--section must be {FRESH_SECTION} (the whole board is the default), got {section!r}")
        if fmt not in ("md", "json", "table"):
            fail(f"--section {FRESH_SECTION} renders md or json, got --format {fmt!r}")
        boards = boards_of(None, reference=board != "local", local=board != "reference")
        if fmt == "json":
            emit_json(fresh_json(boards, dataset or None))
        else:
            typer.echo(fresh_markdown(boards, dataset or None) or f"(no {FRESH_SECTION} entries: run `imubench "
                       f"run-baselines --section {FRESH_SECTION}`)")  # fmt: skip
        return

    if fmt not in ("md", "csv", "json", "table", "html"):
        fail(f"--format must be md, csv, json or html, got {fmt!r}")
    if board not in ("all", "reference", "local"):
        fail(f"--board must be all, reference or local, got {board!r}")
    if fmt == "html":
        from imubench.site import SiteError, build_site

        if out is None:
            fail("--format html writes a folder: give it with --out DIR")
        try:
            report = build_site(out, datasets=dataset or None, stats=stats, board=board)
        except SiteError as err:
            fail(str(err))
        typer.echo(
            f"wrote {report.out / 'index.html'}: {report.n_rows} rows, {report.n_files} files, "
            f"{report.n_bytes / 1024:.0f} KiB, in {report.seconds:.1f} s"
        )
        return
    if out is not None:
        fail("--out is only for --format html")
    typer.echo(render(dataset or None, fmt="md" if fmt == "table" else fmt, reference=board != "local",
                      local=board != "reference"))  # fmt: skip


@app.command()
def compare(
    a: str = typer.Argument(
        ...,
        help="estimator name (name@version; or module:Class, path/to/file.py:Class) or a result JSON file; of "
        "several parameter sets, the registered defaults unless --a-param says otherwise",
    ),
    b: str = typer.Argument(..., help="estimator name or result JSON file (as A)"),
    a_param: list[str] = typer.Option(
        None, "--a-param", help="A's parameter name=value (repeatable): which of A's parameter sets to compare"
    ),
    b_param: list[str] = typer.Option(None, "--b-param", help="B's parameter name=value (repeatable), as --a-param"),
    dataset: str | None = typer.Option(None, "--dataset", "-d", help="dataset the results are on"),
    n_boot: int = typer.Option(10000, help="bootstrap resamples"),
    seed: int = typer.Option(0, help="bootstrap seed"),
    resampling: str = typer.Option(
        "subject",
        "--resampling",
        help="what the bootstrap resamples: 'subject' "
        "(subjects, then each drawn subject's trials) or 'trial' (trials as if "
        "independent)",
    ),
    section: str = typer.Option(
        "fixed-split",
        "--section",
        help="fixed-split (the entries or results of one dataset file) or fresh-subjects (the board's entries "
        "on the test subjects of dataset seeds 1-5, pooled: 10 people; needs --dataset)",
    ),
    movement: list[str] = typer.Option(
        None,
        "--movement",
        help="only the trials of this movement type (repeatable): calibration, validation, task, "
        "circuit, sequence, random (the board's By movement type section)",
    ),
    skip_movement: list[str] = typer.Option(
        None,
        "--skip-movement",
        help="leave out the trials of this movement type (repeatable), e.g. random",
    ),
    fmt: Format = FORMAT_OPTION,
) -> None:
    """Per-segment and overall QAD difference A − B with a paired bootstrap 95 % CI (subject-level by default)."""
    from imubench.cli._common import parse_params
    from imubench.leaderboard.compare import compare as do_compare
    from imubench.leaderboard.compare import format_comparison

    result = do_compare(a, b, dataset=dataset, n_boot=n_boot, seed=seed, resampling=resampling,  # type: ignore[arg-type]
                        section=section, params_a=parse_params(a_param) or None,
                        params_b=parse_params(b_param) or None, movements=movement or (),
                        skip_movements=skip_movement or ())  # fmt: skip
    if fmt is Format.json:
        emit_json(result.to_dict())
    else:
        typer.echo(format_comparison(result))


@app.command()
def plot(
    result: Path = typer.Argument(..., help="result JSON file"),
    out: Path | None = typer.Option(None, "--out", "-o", help="output folder (default: beside the result)"),
    trial: str | None = typer.Option(None, help="trial for the QAD-over-time figure (default: the first)"),
    skeleton: bool = typer.Option(False, "--skeleton", help="also draw the estimated vs reference skeleton"),
    time: float | None = typer.Option(None, "--time", help="instant (s) of the skeleton (default: mid-trial)"),
    fmt: Format = FORMAT_OPTION,
) -> None:
    """Write PNGs: QAD boxplot per segment, QAD over time for one trial, and with --skeleton its pose."""
    from imubench.plots import plot_result

    if time is not None and not skeleton:
        from imubench.errors import InputError

        raise InputError("--time sets the instant of the skeleton picture; add --skeleton")
    paths = plot_result(result, out_dir=out, trial=trial, skeleton=skeleton, skeleton_time=time)
    if fmt is Format.json:
        emit_json([str(p) for p in paths])
    else:
        for p in paths:
            typer.echo(str(p))
