"""Figures of a result, rendered headless (Agg canvas; the global matplotlib backend is never touched).

- QAD boxplot per segment (the paper's figures), drawn from the result's per-segment statistics: box =
  25th-75th percentile, line = median, triangle = mean, whiskers = 5th and 95th percentiles.
- QAD over time for one trial, one line per segment, motion phases (mask) shaded; needs the result's
  predictions file and the dataset.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from imubench import metrics
from imubench.errors import InputError
from imubench.plots.source import as_result, default_dir, params_label, result_stem, trial_estimate
from imubench.results import Result


def boxplot_figure(result: Result | str | os.PathLike[str]) -> Figure:
    """QAD (degrees) per segment as boxes built from the result's percentiles."""
    r = as_result(result)
    stats = [{"label": s["segment"], "med": s["qad_median_deg"], "q1": s["qad_q25_deg"], "q3": s["qad_q75_deg"],
              "whislo": s["qad_p05_deg"], "whishi": s["qad_p95_deg"], "mean": s["qad_mean_deg"], "fliers": []}
             for s in r.per_segment if s.get("qad_median_deg") is not None]  # fmt: skip
    if not stats:
        raise InputError("result has no per-segment percentiles to plot (was it scored by this imubench?)")
    fig = Figure(figsize=(max(6.0, 0.55 * len(stats) + 2), 4.2), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.bxp(stats, showmeans=True, showfliers=False)
    ax.set_ylabel("QAD (°)")
    ax.set_ylim(bottom=0)
    ax.tick_params(axis="x", labelrotation=45)
    s = r.summary
    ax.set_title(f"{r.name} on {r.dataset['name']} ({r.split['name']}): QAD {s['qad_mean_deg']:.2f} ± "
                 f"{s['qad_std_deg']:.2f}°  (whiskers 5-95 %)\n{params_label(r)}", fontsize=9)  # fmt: skip
    ax.grid(axis="y", alpha=0.3)
    return fig


def qad_time_figure(result: Result | str | os.PathLike[str], trial: str | None = None, dataset: Any = None,
                    predictions: Any = None) -> Figure:  # fmt: skip
    """QAD (degrees) over time (s) for ``trial`` (default: the first of the split), one line per segment."""
    r, tr, q = trial_estimate(result, trial, dataset, predictions)
    trial = tr.id
    err = metrics.qad(q, tr.quat, degrees=True)
    t = np.arange(tr.n_samples) / tr.fs if tr.time is None else tr.time - tr.time[0]
    fig = Figure(figsize=(10.5, 4.2), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    # tab20 gives 20 distinct colours, so a 17-segment body never repeats one; the legend sits outside.
    colors = matplotlib.colormaps["tab20"].colors
    for s, name in enumerate(tr.segments):
        ax.plot(t, err[:, s], lw=0.9, label=name, color=colors[s % len(colors)],
                ls="-" if s < len(colors) else "--")  # fmt: skip
    if tr.mask is not None and not tr.mask.all():
        ax.fill_between(t, 0, 1, where=tr.mask, transform=ax.get_xaxis_transform(), color="0.85", alpha=0.5,
                        step="mid", label="motion mask")  # fmt: skip
    ax.set_xlabel("time (s)")
    ax.set_ylabel("QAD (°)")
    ax.set_ylim(bottom=0)
    ax.set_title(f"{r.name} on {r.dataset['name']}, trial {trial}\n{params_label(r)}", fontsize=9)
    ax.legend(fontsize=7, ncol=1 + len(tr.segments) // 12, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.grid(alpha=0.3)
    return fig


def plot_result(result: Result | str | os.PathLike[str], out_dir: str | os.PathLike[str] | None = None,
                trial: str | None = None, dataset: Any = None, dpi: int = 120,
                skeleton: bool = False, skeleton_time: float | None = None) -> list[Path]:  # fmt: skip
    """Write the boxplot PNG and, when predictions are available, the QAD-over-time PNG; returns the paths.

    ``skeleton`` adds the skeleton picture of ``trial`` at ``skeleton_time`` seconds (default: mid-trial;
    :func:`imubench.plots.skeleton.skeleton_figure`). ``out_dir`` defaults to the folder of the result file
    (or ``results_dir()/plots``).
    """
    from imubench.io import atomic_path

    r = as_result(result)
    out = Path(out_dir) if out_dir is not None else default_dir(result)
    stem = result_stem(r)
    figs = [(out / f"{stem}__qad_box.png", boxplot_figure(r))]
    if r.files.get("predictions") or trial is not None:
        trial = trial or r.per_trial[0]["trial"]
        fig = qad_time_figure(r, trial=trial, dataset=dataset)
        from imubench.paths import safe_name

        name = safe_name(trial)
        figs.append((out / f"{stem}__qad_time__{name}.png", fig))
        if skeleton:
            from imubench.plots.skeleton import skeleton_figure

            sfig = skeleton_figure(r, trial=trial, time_s=skeleton_time, dataset=dataset)
            at = sfig.get_label()  # the instant drawn, e.g. "t12.5s"
            figs.append((out / f"{stem}__skeleton__{name}__{at}.png", sfig))
    paths = []
    for path, fig in figs:
        with atomic_path(path, suffix=".png") as tmp:
            fig.savefig(tmp, dpi=dpi, format="png")
        paths.append(path)
    return paths
