"""The study sections of a board's markdown page, rendered from the records stored beside its entries.

Robustness: ``<board>/robustness/<dataset>-<release folder>.json`` (written by
:func:`imubench.studies.board.write_board`), one table per dataset release; rows ranked by the perturbed QAD (the
mean over the graded levels: magnetic disturbance, sensor dropout, gyroscope bias); degrees throughout.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from imubench.leaderboard.markdown import md_cell, number_cell

#: The folder of a board that holds the robustness records.
FOLDER = "robustness"


#: The increase columns of a robustness table: ``<kind>_increase_deg`` of each row, with its column heading.
DELTAS = (("mean", "mean Δ"), ("magnetic", "Δ magnetic"), ("dropout", "Δ dropout"), ("gyro-bias", "Δ gyro bias"),
          ("mag-off", "Δ mag off"))  # fmt: skip

#: What the robustness section says first (the printed board and the site).
INTRO = ("QAD (°) under seeded perturbations of the test split and its increase (Δ) over the clean score, each Δ "
         "the mean over that kind's levels (`imubench study robustness`; docs/studies.md). Without a magnetometer "
         "the absolute heading is unobservable, so mag-off is shown apart from the graded mean.")  # fmt: skip


@dataclass
class RobustnessTable:
    """One robustness record (one dataset release) as a ranked table: ``rows`` hold ``rank, estimator, family,
    clean_qad_deg, graded_qad_deg`` and each ``<kind>_increase_deg`` of :data:`DELTAS` (degrees; None: missing)."""

    release: str
    board: str
    split: str
    n_trials: Any
    seed: Any
    levels: list[str]
    graded_kinds: list[str]
    rows: list[dict[str, Any]] = field(default_factory=list)

    @property
    def slug(self) -> str:
        """An id for the table, unique per release and board (letters, digits, ``-``)."""
        return re.sub(r"[^A-Za-z0-9]+", "-", f"robustness-{self.release}-{self.board}").strip("-")


def _score(x: Any) -> float | None:
    return float(x) if isinstance(x, int | float) and not isinstance(x, bool) else None


Skipped = list[tuple[str, str, str]]


def robustness_tables(boards: list[tuple[Path, str]] | str | os.PathLike[str],
                      datasets: list[str] | None = None) -> tuple[list[RobustnessTable], Skipped]:  # fmt: skip
    """Each board's ``robustness/*.json`` records as ranked tables (by the perturbed QAD: the mean over the graded
    levels), and ``(file name, board, error kind)`` of each file that could not be read: never fatal.

    ``boards``: ``(folder, "reference" | "local")`` pairs, or one folder (a reference board).
    """
    pairs = [(Path(boards), "reference")] if isinstance(boards, str | os.PathLike) else list(boards)
    tables: list[RobustnessTable] = []
    notes: Skipped = []
    for folder, board in pairs:
        files = sorted((Path(folder) / FOLDER).glob("*.json")) if (Path(folder) / FOLDER).is_dir() else []
        for path in files:
            try:
                rec = json.loads(path.read_text())
                name, sha = str(rec["dataset"]["name"]), str(rec["dataset"]["sha256"])
                release = str(rec["dataset"].get("release") or f"{name} sha256 {sha[:12]}")
                if datasets is not None and name not in datasets:
                    continue
                rows = [r for r in rec["rows"] if isinstance(r, dict)]
                graded = [_score(r.get("graded_qad_deg")) for r in rows]
                order = sorted(range(len(rows)), key=lambda i: (graded[i] is None, graded[i] or 0.0,
                                                                 str(rows[i].get("estimator"))))  # fmt: skip
                ranked = [rows[i] for i in order]
                body = [{"rank": i + 1, "estimator": str(r.get("estimator")), "family": str(r.get("family")),
                         "clean_qad_deg": _score(r.get("clean_qad_deg")),
                         "graded_qad_deg": _score(r.get("graded_qad_deg")),
                         **{f"{k}_increase_deg": _score(r.get(f"{k}_increase_deg")) for k, _ in DELTAS}}
                        for i, r in enumerate(ranked)]  # fmt: skip
                table = RobustnessTable(
                    release=release, board=board, split=str(rec.get("split")), n_trials=rec.get("n_trials"),
                    seed=rec.get("seed"), levels=[str(lv.get("id")) for lv in rec.get("levels", [])
                                                  if isinstance(lv, dict)],
                    graded_kinds=[str(k) for k in rec.get("graded_kinds", [])], rows=body)  # fmt: skip
            except (OSError, ValueError, KeyError, TypeError, AttributeError) as err:
                notes.append((path.name, board, type(err).__name__))
                continue
            tables.append(table)
    return tables, notes


def robustness_markdown(boards: list[tuple[Path, str]] | str | os.PathLike[str],
                        datasets: list[str] | None = None) -> str:  # fmt: skip
    """The ``## Robustness`` section rendered from :func:`robustness_tables` ("" when there is none).

    A local record is titled as such; an unreadable or malformed file is named in a note and skipped.
    """
    from tabulate import tabulate

    tables, notes = robustness_tables(boards, datasets)
    if not tables and not notes:
        return ""
    heads = ["rank", "estimator", "family", "clean QAD (°)", "perturbed QAD (°)", *(h for _, h in DELTAS)]
    parts = []
    for t in tables:
        body = [[r["rank"], md_cell(r["estimator"]), md_cell(r["family"]), number_cell(r["clean_qad_deg"]),
                 number_cell(r["graded_qad_deg"]),
                 *(number_cell(r[f"{k}_increase_deg"], signed=True) for k, _ in DELTAS)] for r in t.rows]  # fmt: skip
        where = " · local board" if t.board == "local" else ""
        parts.append(f"### {md_cell(t.release)}{where} · split {md_cell(t.split)} ({md_cell(t.n_trials)} trials) "
                     f"· perturbation seed {md_cell(t.seed)}\n\n"
                     f"Levels: {'; '.join(md_cell(lv) for lv in t.levels)}. Ranked by the perturbed QAD: the mean "
                     f"QAD over every level of the graded kinds ({', '.join(md_cell(k) for k in t.graded_kinds)}); "
                     "mean Δ is its increase over the clean score.\n\n"
                     + tabulate(body, headers=heads, tablefmt="github", disable_numparse=True))  # fmt: skip
    lines = [f"- skipped `{md_cell(f)}` ({md_cell(b)} board): {md_cell(e)}" for f, b, e in notes]
    return "\n\n".join(["## Robustness\n\n" + INTRO, *parts, *(["\n".join(lines)] if lines else [])])
