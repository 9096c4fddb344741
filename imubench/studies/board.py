"""The robustness study's records on a leaderboard: one JSON file per dataset release.

Files live beside a board's entries, ``<board>/robustness/<dataset>-<release folder>.json``, written atomically
by ``imubench study robustness --leaderboard`` (your local board in the data home) or ``--reference`` (the
maintainer's regeneration of the committed board); the board's markdown page renders them
(:func:`imubench.leaderboard.sections.robustness_markdown`). Degrees throughout.
"""

from __future__ import annotations

import json
import os
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from imubench._version import __version__
from imubench.io import atomic_write_json
from imubench.leaderboard.sections import FOLDER, robustness_markdown
from imubench.paths import plain_name
from imubench.results.identity import jsonable
from imubench.studies.perturb import GRADED_KINDS
from imubench.studies.robustness import rank_key

SCHEMA_VERSION = 1


def board_record(study: Any, dataset: str) -> dict[str, Any]:
    """The leaderboard record of ``dataset`` in ``study``: identity, levels, and the summary rows."""
    meta = next(d for d in study.datasets if d["name"] == dataset)
    levels = {lv.id: lv.describe() for lv in study.levels}
    per_level = {r["estimator"]: {lv: getattr(study.cell(dataset, r["estimator"], lv), "qad_mean_deg", None)
                                  for lv in levels} for r in study.summary(dataset)}  # fmt: skip
    return jsonable({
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

    if reference:
        directory = leaderboard.require_reference_dir("writes")
    lb = leaderboard.leaderboard_dir(directory)
    paths = []
    for name in study.dataset_names():
        meta = next(d for d in study.datasets if d["name"] == name)
        folder = release_folder(meta.get("release") or release_of_record(meta))
        path = lb / FOLDER / f"{plain_name(name)}-{plain_name(folder)}.json"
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
    return {
        **new,
        "rows": sorted([*new["rows"], *kept], key=rank_key),
        "qad_mean_deg": {**per_level, **new["qad_mean_deg"]},
    }


__all__ = [
    "FOLDER",
    "SAME_STUDY",
    "SCHEMA_VERSION",
    "board_record",
    "merge_records",
    "robustness_markdown",
    "write_board",
]
