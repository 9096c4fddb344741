"""Degradation curves of a robustness study, rendered headless (Agg canvas, as :mod:`imubench.plots`).

One figure per dataset, one panel per perturbation kind: pooled QAD mean (°) against the level's strength,
the clean score at strength 0, one line per estimator (the same colour and marker in every panel).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from imubench.io import atomic_path


def degradation_figure(study: Any, dataset: str) -> Figure:
    """The degradation curves of ``dataset`` in ``study`` (a :class:`~imubench.studies.robustness.RobustnessStudy`)."""
    from imubench.studies.perturb import KINDS

    kinds = [k for k in KINDS if any(lv.kind == k for lv in study.levels)]
    fig = Figure(figsize=(3.4 * max(1, len(kinds)) + 2.6, 4.0), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, max(1, len(kinds)), sharey=True, squeeze=False)[0]
    colors = matplotlib.colormaps["tab20"].colors
    markers = "osD^v<>ph*"
    names = [r["estimator"] for r in study.summary(dataset)]
    values = [c.qad_mean_deg for c in study.cells if c.dataset == dataset and c.qad_mean_deg]
    for ax, kind in zip(axes, kinds, strict=False):
        levels = sorted((lv for lv in study.levels if lv.kind == kind), key=lambda lv: lv.strength)
        unit = levels[0].unit if levels else ""
        for i, name in enumerate(names):
            clean = study.cell(dataset, name, "clean")
            pts = [(0.0, clean.qad_mean_deg if clean else None)]
            pts += [(lv.strength, getattr(study.cell(dataset, name, lv.id), "qad_mean_deg", None)) for lv in levels]
            xs = [x for x, y in pts if y is not None]
            ys = [y for _, y in pts if y is not None]
            ax.plot(xs, ys, color=colors[i % len(colors)], marker=markers[i % len(markers)], ms=4, lw=1.2,
                    label=name if ax is axes[0] else None)  # fmt: skip
        if kind == "mag-off":
            ax.set_xticks([0.0, 1.0], ["on", "off"])
            ax.set_xlabel("magnetometer")
        else:
            ax.set_xlabel(f"{KINDS[kind]} ({unit})" if unit else KINDS[kind])
        ax.set_title(KINDS[kind], fontsize=10)
        ax.grid(alpha=0.3)
    # Log scale: clean scores of a few degrees and saturated ones near 90° stay readable in one panel.
    axes[0].set_yscale("log")
    axes[0].set_yticks([1, 2, 5, 10, 20, 50, 100], ["1", "2", "5", "10", "20", "50", "100"])
    if values:
        axes[0].set_ylim(0.8 * min(values), 1.25 * max(values))
    axes[0].set_ylabel("QAD mean (°, log scale)")
    meta = next(d for d in study.datasets if d["name"] == dataset)
    # A picture is plain text: the release name (not markdown backticks around a hash) says which data it shows.
    fig.suptitle(f"{meta.get('release') or dataset}: {study.split} split, {study.n_trials[dataset]} trials, "
                 f"perturbation seed {study.seed}", fontsize=10)  # fmt: skip
    fig.legend(loc="outside right upper", fontsize=7)
    return fig


def save_degradation(study: Any, dataset: str, path: str | Path, dpi: int = 110) -> Path:
    """Write :func:`degradation_figure` as a PNG atomically; returns the path."""
    fig = degradation_figure(study, dataset)
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")
    return Path(path)
