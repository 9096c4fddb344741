"""Figures of results, rendered headless: QAD boxplots and QAD over time (:mod:`~imubench.plots.figures`),
skeleton pictures and animations (:mod:`~imubench.plots.skeleton`, imported on use: it compiles the kinematic
model), and what they draw from (:mod:`~imubench.plots.source`)."""

from __future__ import annotations

from imubench.plots.figures import boxplot_figure, plot_result, qad_time_figure
from imubench.plots.source import as_result, default_dir, result_stem, trial_estimate

__all__ = [
    "as_result",
    "boxplot_figure",
    "default_dir",
    "plot_result",
    "qad_time_figure",
    "result_stem",
    "trial_estimate",
]
