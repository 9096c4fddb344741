"""The study sections of a board's markdown page, rendered from the records stored beside its entries.

Robustness: ``<board>/robustness/<dataset>-<release folder>.json`` (written by
:func:`imubench.studies.board.write_board`), one table per dataset release; rows ranked by the perturbed QAD (the
mean over the graded levels: magnetic disturbance, sensor dropout, gyroscope bias); degrees throughout.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from imubench.leaderboard.markdown import md_cell, number_cell

#: The folder of a board that holds the robustness records.
FOLDER = "robustness"


def robustness_markdown(boards: list[tuple[Path, str]] | str | os.PathLike[str],
                        datasets: list[str] | None = None) -> str:  # fmt: skip
    """The ``## Robustness`` section rendered from each board's ``robustness/*.json`` ("" when none).

    ``boards``: ``(folder, "reference" | "local")`` pairs, or one folder (a reference board). A local record is
    titled as such. An unreadable or malformed file is named in a note and skipped, never fatal to the page.
    """
    from tabulate import tabulate

    pairs = [(Path(boards), "reference")] if isinstance(boards, str | os.PathLike) else list(boards)
    parts, notes = [], []
    for folder, board in pairs:
        files = sorted((Path(folder) / FOLDER).glob("*.json")) if (Path(folder) / FOLDER).is_dir() else []
        for path in files:
            try:
                rec = json.loads(path.read_text())
                name, sha = str(rec["dataset"]["name"]), str(rec["dataset"]["sha256"])
                release = rec["dataset"].get("release") or f"{name} sha256 {sha[:12]}"
                if datasets is not None and name not in datasets:
                    continue
                rows = [r for r in rec["rows"] if isinstance(r, dict)]
                graded = ", ".join(md_cell(k) for k in rec.get("graded_kinds", []))
                levels = "; ".join(md_cell(lv.get("id")) for lv in rec.get("levels", []) if isinstance(lv, dict))
                ranked = sorted(
                    rows,
                    key=lambda r: (
                        not isinstance(r.get("graded_qad_deg"), int | float),
                        r.get("graded_qad_deg") or 0.0,
                        str(r.get("estimator")),
                    ),
                )
                deltas = ["mean", "magnetic", "dropout", "gyro-bias", "mag-off"]
                body = [
                    [
                        i + 1,
                        md_cell(r.get("estimator")),
                        md_cell(r.get("family")),
                        number_cell(r.get("clean_qad_deg")),
                        number_cell(r.get("graded_qad_deg")),
                        *(number_cell(r.get(f"{k}_increase_deg"), signed=True) for k in deltas),
                    ]
                    for i, r in enumerate(ranked)
                ]
            except (OSError, ValueError, KeyError, TypeError, AttributeError) as err:
                notes.append(
                    f"- skipped `{md_cell(path.name)}` ({md_cell(board)} board): {md_cell(type(err).__name__)}"
                )
                continue
            heads = ["rank", "estimator", "family", "clean QAD (°)", "perturbed QAD (°)", "mean Δ", "Δ magnetic",
                     "Δ dropout", "Δ gyro bias", "Δ mag off"]  # fmt: skip
            where = " · local board" if board == "local" else ""
            parts.append(f"### {md_cell(release)}{where} · split {md_cell(rec.get('split'))} "
                         f"({md_cell(rec.get('n_trials'))} trials) · perturbation seed {md_cell(rec.get('seed'))}\n\n"
                         f"Levels: {levels}. Ranked by the perturbed QAD: the mean QAD over every level of the "
                         f"graded kinds ({graded}); mean Δ is its increase over the clean score.\n\n"
                         + tabulate(body, headers=heads, tablefmt="github", disable_numparse=True))  # fmt: skip
    if not parts and not notes:
        return ""
    intro = ("## Robustness\n\nQAD (°) under seeded perturbations of the test split and its increase (Δ) over "
             "the clean score, each Δ the mean over that kind's levels (`imubench study robustness`; "
             "docs/studies.md). Without a magnetometer the absolute heading is unobservable, so mag-off is "
             "shown apart from the graded mean.")  # fmt: skip
    return "\n\n".join([intro, *parts, *(["\n".join(notes)] if notes else [])])
