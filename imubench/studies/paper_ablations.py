"""The Deep Inertial Pose paper's ablation tables (main text and appendix A), as published.

Values are QAD mean ± std in degrees and inference time mean ± std in ms per full-body sample (i9-10940X),
from ``reference/deep-inertial-pose.tex`` (tables ``tab:table_abl_ergowear``, ``tab:table_abl_mtwawinda``
and their ``_inference`` twins). A cell the paper leaves empty ("-") is absent. Keys: dataset (our
synthetic twin of the paper's dataset), variant, model (our registry name).
"""

from __future__ import annotations

#: The paper's model columns, in its order: our registry name -> the paper's label.
PAPER_MODELS = {"lstm": "LSTM", "comp-lstm": "COMP-LSTM", "tgcn": "TGCN", "comp-tgcn": "TGCN-COMP",
                "lstm-mg-detach": "LSTM-MG-detach"}  # fmt: skip
#: The paper's rows, in its order: our variant name -> the paper's label.
PAPER_VARIANTS = {"baseline": "Baseline", "no-augment": "no augmentation", "6d": "output (6D)",
                  "no-mag": "no magnetometer", "window-50": "window (50)", "window-5": "window (5)",
                  "window-2": "window (2)", "window-1": "window (1)", "mse": "MSE", "qdist": "qdist",
                  "relqad": "RelQAD"}  # fmt: skip
#: Our synthetic dataset -> the paper's dataset.
PAPER_DATASETS = {"synth-ergowear": "Ergowear", "synth-mtwawinda": "MTwAwinda"}

_Row = tuple[tuple[float, float, float, float] | None, ...]  # per model: (qad, qad std, ms, ms std) or None

_ORDER = tuple(PAPER_MODELS)
_TABLES: dict[str, dict[str, _Row]] = {
    "synth-ergowear": {
        "baseline": (
            (21.57, 14.97, 0.32, 0.01),
            (21.58, 18.89, 0.46, 0.01),
            (29.20, 21.43, 0.50, 0.01),
            (32.59, 23.60, 0.63, 0.01),
            (20.63, 16.45, 1.64, 0.02),
        ),
        "no-augment": (
            (22.20, 15.39, 0.32, 0.01),
            (21.70, 18.17, 0.32, 0.01),
            (29.73, 22.25, 0.54, 0.01),
            (34.85, 23.23, 0.66, 0.01),
            (20.54, 16.38, 1.60, 0.02),
        ),
        "6d": (
            (23.04, 16.82, 0.72, 0.01),
            (23.30, 21.44, 0.84, 0.01),
            (23.06, 17.17, 0.72, 0.01),
            (25.18, 23.25, 0.85, 0.01),
            (21.21, 16.35, 1.98, 0.02),
        ),
        "no-mag": (
            (36.97, 29.07, 0.32, 0.01),
            (33.95, 27.79, 0.48, 0.01),
            (41.15, 31.45, 0.52, 0.01),
            (42.41, 30.65, 0.66, 0.01),
            None,
        ),
        "window-50": (
            (17.48, 11.01, 0.33, 0.01),
            (27.44, 29.47, 0.33, 0.01),
            (30.08, 24.76, 0.70, 0.11),
            (46.56, 34.47, 0.81, 0.06),
            (22.70, 16.16, 1.82, 0.06),
        ),
        "window-5": ((46.08, 36.07, 0.33, 0.01), (84.60, 43.00, 0.47, 0.01), None, None, (23.46, 17.42, 1.59, 0.02)),
        "window-2": ((69.76, 31.47, 0.32, 0.01), (84.75, 47.76, 0.45, 0.01), None, None, (23.11, 16.16, 1.58, 0.02)),
        "window-1": ((109.41, 41.29, 0.33, 0.01), (95.80, 43.13, 0.46, 0.01), None, None, (23.17, 17.64, 1.61, 0.01)),
        "mse": ((30.80, 25.67, 0.32, 0.01), (33.46, 31.66, 0.32, 0.01), None, None, (23.53, 19.68, 1.59, 0.03)),
        "qdist": ((22.12, 15.57, 0.32, 0.01), (21.08, 17.64, 0.46, 0.01), None, None, (21.23, 16.97, 1.61, 0.01)),
        "relqad": ((35.28, 19.77, 0.32, 0.04), (21.37, 17.72, 0.47, 0.01), None, None, (20.78, 16.17, 1.63, 0.02)),
    },
    "synth-mtwawinda": {
        "baseline": (
            (27.97, 24.05, 0.34, 0.01),
            (24.30, 22.63, 0.49, 0.01),
            (37.21, 34.13, 0.60, 0.01),
            (38.68, 36.13, 0.74, 0.02),
            (8.08, 6.67, 1.63, 0.03),
        ),
        "no-augment": (
            (27.65, 24.05, 0.57, 0.01),
            (25.08, 23.95, 0.72, 0.01),
            (35.20, 32.54, 0.33, 0.01),
            (36.00, 32.91, 0.48, 0.01),
            (8.05, 6.85, 1.64, 0.02),
        ),
        "6d": (
            (29.53, 26.90, 0.84, 0.01),
            (31.40, 30.58, 0.89, 0.21),
            (30.23, 26.64, 0.79, 0.03),
            (34.73, 31.42, 0.89, 0.01),
            (7.82, 6.76, 0.32, 0.01),
        ),
        "no-mag": (
            (62.92, 39.69, 0.36, 0.04),
            (52.72, 37.88, 0.50, 0.01),
            (66.87, 40.04, 0.59, 0.01),
            (65.87, 41.60, 0.73, 0.01),
            None,
        ),
        "window-50": (
            (14.29, 12.17, 0.53, 0.04),
            (98.18, 56.96, 0.37, 0.04),
            (19.56, 17.20, 0.56, 0.01),
            (30.24, 25.83, 0.69, 0.01),
            (7.58, 6.72, 1.89, 0.05),
        ),
        "window-5": ((28.33, 30.83, 0.34, 0.03), (63.00, 48.63, 0.47, 0.01), None, None, (7.80, 6.76, 1.84, 0.05)),
        "window-2": ((36.26, 28.74, 0.33, 0.01), (47.77, 36.35, 0.47, 0.01), None, None, (7.87, 6.76, 1.62, 0.01)),
        "window-1": ((69.82, 40.09, 0.34, 0.02), (64.64, 40.19, 0.49, 0.01), None, None, (7.93, 7.92, 1.66, 0.01)),
        "mse": ((46.53, 36.94, 0.36, 0.04), (41.36, 35.59, 0.49, 0.01), None, None, (8.37, 7.00, 1.66, 0.02)),
        "qdist": ((28.55, 24.24, 0.35, 0.02), (23.86, 22.61, 0.48, 0.01), None, None, (8.15, 6.85, 1.68, 0.02)),
        "relqad": ((77.33, 45.35, 0.35, 0.05), (24.11, 22.40, 0.49, 0.01), None, None, (7.97, 6.76, 1.67, 0.06)),
    },
}


def paper_cell(dataset: str, variant: str, model: str) -> dict[str, float] | None:
    """The paper's ``{qad_mean_deg, qad_std_deg, time_ms, time_ms_std}`` for a cell, or None ("-" / not in it)."""
    row = _TABLES.get(dataset, {}).get(variant)
    if row is None or model not in _ORDER:
        return None
    v = row[_ORDER.index(model)]
    return None if v is None else dict(zip(("qad_mean_deg", "qad_std_deg", "time_ms", "time_ms_std"), v, strict=True))


def paper_cells(dataset: str) -> list[tuple[str, str]]:
    """The (variant, model) cells the paper filled for ``dataset``, in its row and column order."""
    return [(v, m) for v in PAPER_VARIANTS for m in PAPER_MODELS if paper_cell(dataset, v, m) is not None]
