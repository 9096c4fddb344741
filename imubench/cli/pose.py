"""The pose side: ``animate`` (a trial's skeleton over time) and ``kinematics-floor`` (the model's own error)."""

from __future__ import annotations

import math
from pathlib import Path

import typer

from imubench.cli._common import FORMAT_OPTION, Format, emit_json, table
from imubench.cli.app import app
from imubench.errors import InputError


@app.command()
def animate(
    result: Path = typer.Argument(..., help="result JSON file (its predictions file is read)"),
    trial: str | None = typer.Option(None, help="trial to animate (default: the first)"),
    out: Path | None = typer.Option(None, "--out", "-o", help="FILE.gif (pillow) or FILE.mp4 (needs ffmpeg)"),
    fps: float = typer.Option(15.0, help="frames per second of the animation (the trial is subsampled)"),
    start: float | None = typer.Option(None, help="first instant (s; default: the start of the trial)"),
    end: float | None = typer.Option(None, help="last instant (s; default: the end of the trial)"),
    dpi: int = typer.Option(80, help="resolution (80 gives about 860 x 460 pixels)"),
    max_frames: int = typer.Option(
        300, "--max-frames", help="without --end, draw at most this many frames (0: the whole trial)"
    ),
) -> None:
    """Animate the estimated vs reference skeleton of one trial, with a QAD/position strip under it."""
    from imubench.plots.skeleton import animate as do_animate

    if not (math.isfinite(fps) and fps > 0):
        raise InputError(f"--fps must be a positive number of frames per second, got {fps!r}")
    if not 1 <= dpi <= 600:
        raise InputError(f"--dpi must be between 1 and 600 dots per inch, got {dpi!r}")
    if max_frames < 0:
        raise InputError(f"--max-frames must be 0 (no limit) or a positive number of frames, got {max_frames}")
    typer.echo(str(do_animate(result, trial=trial, out=out, fps=fps, start=start, end=end, dpi=dpi,
                              max_frames=max_frames or None, progress=True)))  # fmt: skip


@app.command("kinematics-floor")
def kinematics_floor(
    dataset: str = typer.Argument(..., help="a synthetic dataset (its true keypoint positions are known)"),
    split: str = typer.Option("test", help="split to measure"),
    scale: str | None = typer.Option(None, help="synthetic dataset scale (default: the suite default)"),
    subject_lengths: bool = typer.Option(False, help="scale the default bone lengths by each subject's height"),
    fmt: Format = FORMAT_OPTION,
) -> None:
    """Position error (cm, root-relative) of the kinematic model fed the reference orientations, against the
    simulator's true keypoints: the floor under any estimator's position error."""
    from imubench.body.floor import model_floor
    from imubench.data import load_dataset

    ds = load_dataset(dataset, scale=scale, generate=False)
    floor = model_floor(ds, split, subject_lengths=subject_lengths)
    if fmt is Format.json:
        emit_json(floor)
        return
    s = floor["summary"]
    typer.echo(f"{s['dataset']} {s['split']}: kinematic model vs true keypoints "
               f"({'subject-scaled' if subject_lengths else 'default'} lengths): "
               f"{s['pos_mean_cm']:.2f} ± {s['pos_std_cm']:.2f} cm (RMS {s['pos_rmse_cm']:.2f})")  # fmt: skip
    typer.echo(table(floor["per_keypoint"]))
