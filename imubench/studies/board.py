"""The robustness section of the leaderboard: one JSON file per dataset release, rendered into markdown.

Files live beside a board's entries, ``<board>/robustness/<dataset>-<release folder>.json``, written atomically
by ``imubench study robustness --leaderboard`` (your local board in the data home) or ``--reference`` (the
maintainer's regeneration of the committed board); the board's markdown page appends the section they render
(nothing when there are none). Rows are ranked by the perturbed QAD (the mean over the graded levels:
magnetic disturbance, sensor dropout, gyroscope bias); degrees throughout.
"""

from __future__ import annotations

import json
import os
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from imubench._version import __version__
from imubench.io import atomic_write_json
from imubench.studies.robustness import _safe, rank_key

SCHEMA_VERSION = 1
FOLDER = "robustness"


def board_record(study: Any, dataset: str) -> dict[str, Any]:
    """The leaderboard record of ``dataset`` in ``study``: identity, levels, and the summary rows."""
    from imubench.studies.robustness import GRADED_KINDS, _finite

    meta = next(d for d in study.datasets if d["name"] == dataset)
    levels = {lv.id: lv.describe() for lv in study.levels}
    per_level = {r["estimator"]: {lv: getattr(study.cell(dataset, r["estimator"], lv), "qad_mean_deg", None)
                                  for lv in levels} for r in study.summary(dataset)}  # fmt: skip
    return _finite({
        "schema_version": SCHEMA_VERSION, "suite_version": __version__,
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
        "dataset": meta, "split": study.split, "n_trials": study.n_trials[dataset], "seed": study.seed,
        "graded_kinds": list(GRADED_KINDS), "levels": list(levels.values()),
        "rows": study.summary(dataset), "qad_mean_deg": per_level,
    })  # fmt: skip


def write_board(study: Any, directory: str | os.PathLike[str] | None = None, reference: bool = False) -> list[Path]:
    """Write one record per dataset of ``study`` into the local board (``directory`` or the default) or, with
    ``reference``, into the committed reference board; re-renders that board's LEADERBOARD.md. Returns the paths."""
    from imubench import leaderboard
    from imubench.data.release import release_folder, release_of_record
    from imubench.errors import ImubenchError

    if reference:
        ref = leaderboard.reference_dir()
        if ref is None:
            raise ImubenchError("no reference board: --reference writes a checkout's committed leaderboard/ "
                                "(or $IMUBENCH_REFERENCE_LEADERBOARD)")  # fmt: skip
        directory = ref
    lb = leaderboard.leaderboard_dir(directory)
    paths = []
    for name in study.dataset_names():
        meta = next(d for d in study.datasets if d["name"] == name)
        folder = release_folder(meta.get("release") or release_of_record(meta))
        path = lb / FOLDER / f"{_safe(name)}-{_safe(folder)}.json"
        paths.append(atomic_write_json(path, merge_records(board_record(study, name), path)))
    paths.append(leaderboard.write_markdown(lb))
    return paths


#: What two records must share for their rows to sit in one table: the same trials under the same perturbations.
SAME_STUDY = ("split", "n_trials", "seed", "levels")


def merge_records(new: dict[str, Any], path: Path) -> dict[str, Any]:
    """``new`` plus the rows of the record already at ``path`` for estimators ``new`` did not run, when both are
    the same study (dataset hash and :data:`SAME_STUDY`); else ``new`` alone. So a study of one more estimator
    (``-e NAME``) adds its row instead of replacing the section; a rerun replaces the rows it recomputed."""
    try:
        old = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return new  # none yet, or unreadable: the new record replaces it
    if not isinstance(old, dict) or not isinstance(old.get("rows"), list):
        return new
    same = old.get("dataset", {}).get("sha256") == new["dataset"].get("sha256") and all(
        old.get(k) == new.get(k) for k in SAME_STUDY)  # fmt: skip
    if not same:
        return new
    ran = {r["estimator"] for r in new["rows"]}
    kept = [r for r in old["rows"] if isinstance(r, dict) and r.get("estimator") not in ran]
    per_level = {k: v for k, v in (old.get("qad_mean_deg") or {}).items() if k not in ran}
    return {**new, "rows": sorted([*new["rows"], *kept], key=rank_key),
            "qad_mean_deg": {**per_level, **new["qad_mean_deg"]}}


def _cell(x: Any, signed: bool = False) -> str:
    if not isinstance(x, int | float):
        return "—"
    return f"{x:+.2f}" if signed else f"{x:.2f}"


def _text(x: Any) -> str:
    # Cells come from files on disk: never let one break the table (pipes, newlines).
    return str(x).replace("|", "\\|").replace("\n", " ").replace("\r", " ")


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
                graded = ", ".join(_text(k) for k in rec.get("graded_kinds", []))
                levels = "; ".join(_text(lv.get("id")) for lv in rec.get("levels", []) if isinstance(lv, dict))
                ranked = sorted(rows, key=lambda r: (not isinstance(r.get("graded_qad_deg"), int | float),
                                                     r.get("graded_qad_deg") or 0.0, str(r.get("estimator"))))
                body = [[i + 1, _text(r.get("estimator")), _text(r.get("family")), _cell(r.get("clean_qad_deg")),
                         _cell(r.get("graded_qad_deg")), _cell(r.get("mean_increase_deg"), True),
                         _cell(r.get("magnetic_increase_deg"), True), _cell(r.get("dropout_increase_deg"), True),
                         _cell(r.get("gyro-bias_increase_deg"), True), _cell(r.get("mag-off_increase_deg"), True)]
                        for i, r in enumerate(ranked)]  # fmt: skip
            except (OSError, ValueError, KeyError, TypeError, AttributeError) as err:
                notes.append(f"- skipped `{_text(path.name)}` ({_text(board)} board): {_text(type(err).__name__)}")
                continue
            heads = ["rank", "estimator", "family", "clean QAD (°)", "perturbed QAD (°)", "mean Δ", "Δ magnetic",
                     "Δ dropout", "Δ gyro bias", "Δ mag off"]  # fmt: skip
            where = " · local board" if board == "local" else ""
            parts.append(f"### {_text(release)}{where} · split {_text(rec.get('split'))} "
                         f"({_text(rec.get('n_trials'))} trials) · perturbation seed {_text(rec.get('seed'))}\n\n"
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
