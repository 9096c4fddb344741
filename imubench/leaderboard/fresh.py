"""The fresh-subjects section ("generalisation"): every baseline scored on the test subjects of dataset seeds
:data:`~imubench.data.release.FRESH_SEEDS` (two new simulated people per seed, ten per dataset), pooled.

Each seed's test split is an ordinary dataset release with ordinary entries
(``entries/<dataset>/<release folder>/...``, written by ``imubench run-baselines --section fresh-subjects``), so
every entry is verified against its release like any other. This module pools them: per dataset and estimator
version, the trials of every fresh seed are concatenated, each subject labelled by its seed (``seed-3/subject02``:
subject02 of seed 3 is not subject02 of seed 4), and the pooled mean QAD gets the subject-level 95 % interval and
the rank groups of :mod:`imubench.results.uncertainty` over those ten people. An estimator that lacks an entry of
some fresh seed is listed as incomplete and not ranked. Degrees throughout.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import asdict, dataclass
from typing import Any

from imubench.data.release import (
    FIXED_SECTION,
    FRESH_SECTION,
    FRESH_SEEDS,
    fixed_release,
    pooled_release,
    release_section,
    release_seed,
)
from imubench.errors import InputError, UnknownNameError
from imubench.leaderboard.markdown import md_cell, number_cell
from imubench.leaderboard.rows import Boards, boards_of, ci_cell, extra_mark, extra_subjects, load_entries, trial_arrays
from imubench.leaderboard.store import LOCAL, release_key
from imubench.results import jsonable
from imubench.results.movement import movement_columns, qad_by_sequence
from imubench.results.uncertainty import rank_groups


@dataclass
class FreshRow:
    """One estimator version on the fresh subjects of one dataset (pooled over :data:`FRESH_SEEDS`)."""

    dataset: str
    release: str  # the pooled name, e.g. synth-ergowear@1.5.0:scale-1:seeds-1-5:profile
    name: str
    version: str
    family: str
    board: str
    seeds: list[int]
    n_trials: int
    n_subjects: int
    qad_mean_deg: float | None
    qad_ci95_low_deg: float | None = None
    qad_ci95_high_deg: float | None = None
    ci_note: str = ""
    rank: int | None = None
    rank_group: int | None = None
    #: Why the row is not ranked ("" when it is), e.g. "no entry for seed 4".
    incomplete: str = ""
    #: Training subjects added beyond the fixed train split (None: none), as :attr:`Row.extra_training_subjects`.
    extra_training_subjects: int | None = None
    #: Pooled QAD per movement type over the fresh subjects' trials (degrees), as :attr:`Row.qad_by_sequence`.
    qad_by_sequence: dict[str, float] | None = None


def pooled_entry(entries: list[dict[str, Any]]) -> dict[str, Any]:
    """One result-shaped dict from an estimator's entries on the fresh seeds: ``per_trial`` concatenated in seed
    order, trial and subject ids prefixed ``seed-<k>/``; ``dataset.release`` the pooled name, ``dataset.sha256``
    and ``split.trials_sha256`` digests of the pooled parts (two pools match when they pooled the same splits)."""
    ordered = sorted(entries, key=lambda d: release_seed(release_key(d["dataset"])[0]) or 0)
    per_trial = []
    for d in ordered:
        prefix = f"seed-{release_seed(release_key(d['dataset'])[0])}/"
        for t in d["per_trial"]:
            subject = t.get("subject")
            per_trial.append({**t, "trial": prefix + t["trial"], "subject": prefix + subject if subject else None})
    digest = hashlib.sha256("|".join(d["split"]["trials_sha256"] for d in ordered).encode()).hexdigest()
    first = ordered[0]
    release = pooled_release(release_key(first["dataset"])[0])
    return {
        **first,
        "dataset": {
            **first["dataset"],
            "release": release,
            "sha256": digest,
            "seeds": [release_seed(release_key(d["dataset"])[0]) for d in ordered],
        },  # fmt: skip
        "split": {**first["split"], "trials_sha256": digest, "n_trials": len(per_trial)},
        "per_trial": per_trial,
    }


PoolKey = tuple[str, str, str, str, str]


def _pools(boards: Boards, datasets: list[str] | None) -> dict[PoolKey, dict[int, dict[str, Any]]]:
    """``{(dataset, pooled release, name, version, board): {seed: entry}}`` over the fresh releases (latest entry
    per key; entries whose file does not match its release fingerprint are left out)."""
    pools: dict[PoolKey, dict[int, dict[str, Any]]] = {}
    for path, board in boards:
        for d in load_entries(path, datasets, board=board):
            rel, ok = release_key(d["dataset"])
            if not ok or release_section(rel) != FRESH_SECTION or d["split"]["name"] != "test":
                continue
            key = (d["dataset"]["name"], pooled_release(rel), d["estimator"]["name"], str(d["estimator"]["version"]),
                   board)  # fmt: skip
            seed = release_seed(rel)
            assert seed is not None
            old = pools.setdefault(key, {}).get(seed)
            if old is None or d.get("date", "") > old.get("date", ""):
                pools[key][seed] = d
    return pools


def fresh_rows(boards: Boards, datasets: list[str] | None = None) -> list[FreshRow]:
    """The section's rows (``boards``: :func:`boards_of`), per pooled release ranked by mean QAD with
    subject-level intervals and rank groups; incomplete rows (an entry missing for some fresh seed) follow, unranked."""
    pools = _pools(boards, datasets)
    groups: dict[tuple[str, str], list[tuple[tuple[str, ...], dict[int, dict[str, Any]]]]] = {}
    for key, by_seed in pools.items():
        groups.setdefault(key[:2], []).append((key, by_seed))
    rows: list[FreshRow] = []
    for (dataset, release), members in sorted(groups.items()):
        complete, partial = [], []
        for key, by_seed in members:
            missing = [s for s in FRESH_SEEDS if s not in by_seed]
            (partial if missing else complete).append((key, by_seed, missing))
        pooled = {m[0]: pooled_entry(list(m[1].values())) for m in complete}
        # Rows are ranked on the trials they all share (one pooled split: the same seeds' test splits).
        digests = {p["split"]["trials_sha256"] for p in pooled.values()}
        common = max(digests, key=lambda h: sum(p["split"]["trials_sha256"] == h for p in pooled.values()),
                     default=None)  # fmt: skip
        ranked = [(k, p) for k, p in pooled.items() if p["split"]["trials_sha256"] == common]
        scored = [(k, p) for k, p in ranked if p["summary"].get("qad_mean_deg") is not None]
        out: list[FreshRow] = []
        if scored:
            trials = [t["trial"] for t in scored[0][1]["per_trial"]]
            arrays = [trial_arrays(p, trials) for _, p in scored]
            usable = [(kp, a) for kp, a in zip(scored, arrays, strict=True) if a is not None]
            if usable:
                res = rank_groups([a[0] for _, a in usable], [a[1] for _, a in usable], usable[0][1][2])
                for ((key, p), a), group, iv in zip(usable, res.groups, res.means, strict=True):
                    out.append(_row(dataset, release, key, p, list(FRESH_SEEDS), len(set(a[2])), iv.estimate,
                                    iv.low, iv.high, iv.note, group))  # fmt: skip
        out.sort(key=lambda r: (r.qad_mean_deg, r.name, r.version, r.board))
        for i, r in enumerate(out, 1):
            r.rank = i
        rows += out
        in_ranking = {k for k, _ in ranked}
        for key, p in ((k, p) for k, p in pooled.items() if k not in in_ranking):
            rows.append(_row(dataset, release, key, p, list(FRESH_SEEDS), 0, None, None, None, "",
                             None, incomplete="scored on other test trials than the section's"))  # fmt: skip
        for key, by_seed, missing in sorted(partial):
            p = pooled_entry(list(by_seed.values()))
            rows.append(_row(dataset, release, key, p, sorted(by_seed), 0, None, None, None, "", None,
                             incomplete="no entry for seed " + ", ".join(map(str, missing))))  # fmt: skip
    return rows


def _row(dataset: str, release: str, key: tuple[str, ...], p: dict[str, Any], seeds: list[int], n_subjects: int,
         mean: float | None, low: float | None, high: float | None, note: str, group: int | None,
         incomplete: str = "") -> FreshRow:  # fmt: skip
    return FreshRow(dataset, release, key[2], key[3], p["estimator"]["family"], key[4], seeds,
                    len(p["per_trial"]), n_subjects, mean, low, high, note, None, group, incomplete,
                    extra_subjects(p), qad_by_sequence(p["per_trial"]) if not incomplete else None)  # fmt: skip


def fixed_index(rows: list[Any]) -> dict[tuple[str, str, str, str], Any]:
    """The fixed-split board rows (:class:`~imubench.leaderboard.rows.Row`) by ``(release, name, version, board)``,
    the ``fixed`` argument of :func:`fresh_markdown`."""
    return {(r.release, r.name, r.version, r.board): r for r in rows if r.section == FIXED_SECTION}


def fresh_pair(a: str, b: str, dataset: str, directory: str | os.PathLike[str] | None = None
               ) -> tuple[dict[str, Any], dict[str, Any]]:  # fmt: skip
    """The pooled fresh-subject entries of estimators ``a`` and ``b`` (``name`` or ``name@version``) on
    ``dataset``, for :func:`imubench.leaderboard.compare.compare` (both must have every fresh seed)."""
    pools = _pools(boards_of(directory), [dataset])

    def find(spec: str) -> dict[str, Any]:
        name, _, version = spec.partition("@")
        hits = [(k, v) for k, v in pools.items() if k[2] == name and (not version or k[3] == version)]
        if not hits:
            known = sorted({k[2] for k in pools})
            raise UnknownNameError(
                f"no {FRESH_SECTION} entries for {spec!r} on {dataset}; run `imubench run-baselines --section "
                f"{FRESH_SECTION} -d {dataset}` (or evaluate it on each fresh seed's test split)"
                + (f"; estimators with entries: {', '.join(known)}" if known else "")
            )
        # The reference row when both boards have one; else the only one.
        key, by_seed = sorted(hits, key=lambda kv: (kv[0][4] != "reference", kv[0][3]))[0]
        missing = [s for s in FRESH_SEEDS if s not in by_seed]
        if missing:
            raise InputError(f"{spec!r} has no {FRESH_SECTION} entry for seed(s) {missing} on {dataset}; the section "
                             f"needs all of {list(FRESH_SEEDS)}")  # fmt: skip
        return pooled_entry(list(by_seed.values()))

    return find(a), find(b)


def fresh_markdown(boards: Boards, datasets: list[str] | None = None,
                   fixed: dict[tuple[str, str, str, str], Any] | None = None) -> str:  # fmt: skip
    """The ``## Fresh subjects`` section ("" when no fresh entry exists). ``fixed``: the fixed-split rows by
    ``(release, name, version, board)``; the seed-0 row of each estimator is shown beside its fresh row."""
    from tabulate import tabulate

    rows = fresh_rows(boards, datasets)
    if not rows:
        return ""
    parts = []
    by_release: dict[tuple[str, str], list[FreshRow]] = {}
    for r in rows:
        by_release.setdefault((r.dataset, r.release), []).append(r)
    for (dataset, release), group in by_release.items():
        table = []
        for r in group:
            f = (fixed or {}).get((fixed_release(release), r.name, r.version, r.board))
            fixed_cell = "—" if f is None or f.qad_mean_deg is None else (
                f"{number_cell(f.qad_mean_deg)}" + ("" if f.rank_group is None else f" (g{f.rank_group})"))  # fmt: skip
            table.append([
                "—" if r.rank_group is None else str(r.rank_group), "—" if r.rank is None else str(r.rank),
                md_cell(r.name) + (" *(local)*" if r.board == LOCAL else "") + extra_mark(r.extra_training_subjects),
                md_cell(r.version), md_cell(r.family),
                number_cell(r.qad_mean_deg) if not r.incomplete else md_cell(r.incomplete), ci_cell(r),
                str(r.n_subjects or "—"), str(r.n_trials), fixed_cell,
            ])  # fmt: skip
        n = max((r.n_subjects for r in group), default=0)
        head = (f"### {md_cell(dataset)} · releases `{md_cell(release)}` · test split of seeds "
                f"{', '.join(map(str, FRESH_SEEDS))} ({n} subjects)")  # fmt: skip
        parts.append(head + "\n\n" + tabulate(
            table, headers=["group", "rank", "estimator", "version", "family", "QAD (°)", "95 % CI (subjects)",
                            "subjects", "trials", "fixed split (seed 0): QAD (°) (group)"],
            tablefmt="github", disable_numparse=True))  # fmt: skip
        moving = [r for r in group if r.qad_by_sequence]
        kinds = movement_columns(r.qad_by_sequence for r in moving)
        if kinds:
            mtable = [[md_cell(r.name) + (" *(local)*" if r.board == LOCAL else "")
                       + extra_mark(r.extra_training_subjects), number_cell(r.qad_mean_deg),
                       *(number_cell((r.qad_by_sequence or {}).get(k)) for k in kinds)] for r in moving]  # fmt: skip
            parts.append(f"By movement type ({n} subjects; `imubench compare A B -d {md_cell(dataset)} --section "
                         f"{FRESH_SECTION} --movement TYPE` for an interval):\n\n"
                         + tabulate(mtable, headers=["estimator", "all (°)", *kinds], tablefmt="github",
                                    disable_numparse=True))  # fmt: skip
    return (
        "## Fresh subjects: how each baseline does on people it has never seen\n\n"
        f"Every baseline as trained and tuned on seed 0 (no retraining, no tuning), on the test subjects of the "
        f"dataset seeds {', '.join(map(str, FRESH_SEEDS))}: new simulated people and motions, the same hardware. "
        "Pooled mean QAD over all their trials; the 95 % interval resamples the subjects (each labelled by its "
        "seed) and their trials; rank groups as on the main board. The fixed split's two test subjects decide "
        "the headline table; where its ranking and this one disagree, the fixed split's order is a fact about "
        "those two people, and this section is the better guide to a new wearer.\n\n" + "\n\n".join(parts)
    )


def fresh_json(boards: Boards, datasets: list[str] | None = None) -> list[dict[str, Any]]:
    """The section's rows as JSON-ready dicts."""
    return [jsonable(asdict(r)) for r in fresh_rows(boards, datasets)]
