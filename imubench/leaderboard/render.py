"""Deterministic rendering of rows: markdown (with the study sections stored beside the entries), csv and
json; the board's LEADERBOARD.md (:func:`write_markdown`).
"""

from __future__ import annotations

import csv
import io
import json
import os
from dataclasses import asdict
from pathlib import Path

from imubench.data.release import FIXED_SECTION
from imubench.errors import InputError
from imubench.io import atomic_write_text
from imubench.leaderboard.markdown import md_cell, number_cell
from imubench.leaderboard.rows import (
    Row,
    board_dirs,
    boards_of,
    ci_cell,
    extra_mark,
    latency_cell,
    load_rows,
    rank_value,
    seeds_cell,
)
from imubench.leaderboard.store import LOCAL, REFERENCE, board_lock, leaderboard_dir, reference_dir
from imubench.results import (
    jsonable,
)
from imubench.results.movement import movement_columns

FORMATS = ("md", "csv", "json")


HEADER = """# imubench leaderboard

Rendered by `imubench leaderboard` from `entries/`; do not edit by hand. QAD in degrees: pooled mean ± std
over every sample and segment of the split (lower is better). Heading/inclination: BROAD's split, RMS per
trial over the motion mask, averaged over trials. Position: mean keypoint error in cm, root-relative, both
poses through the suite's kinematic model (— where an entry predates it). Heading-aligned QAD: the same
pooled QAD after one rotation about the world vertical per trial, fitted to the reference (closed-form least
squares; never above the QAD): what a 6D estimator without a magnetometer is worth once its arbitrary heading is
removed. Latency: median [25th, 75th percentile] of one full-body streaming `step`, in ms, on the machine named in
the entry (— for submissions: the suite does not time what it did not run; the median alone for entries timed
before the quartiles). Latency tiers (t1 the fastest): rows sorted by median; each next row joins the current tier
unless its interquartile range clears that of the tier's fastest row and its median is more than 15 % slower (2×
for rows of another board or CPU: identical code measures 25-55 % apart between machines and runs): latencies in
one tier are not told apart by the measurement. Rows are ranked only within one dataset
release (name, generator version, scale, seed, hardware variant: the same on every machine; content hashes differ
between CPUs in last bits only and are kept as provenance). The overview orders estimators by their mean rank over
the releases that hold reference rows; rows of other releases (a run at another scale or length) are listed apart
below it. Reference rows are the committed board; rows marked *local* are your own runs and
submissions (data home). Duplicates: one row per estimator, version and board; the latest entry date wins. A local
run that gives exactly the reference row's scores is folded into it (✓ reproduced locally); one that differs keeps
its own row and both are marked (≠).
95 % CI: subject-level bootstrap of the mean QAD (subjects resampled with replacement, then each drawn subject's
trials), * marks an interval from fewer than 5 subjects: it cannot say how a new person will do. Rank groups
(the "group" column): rows sorted by mean QAD; the best opens group 1, and each next row joins the current group
while the subject-level 95 % interval of its paired difference to the group's best includes 0, else it opens the
next group. Rows in one group are not told apart by these subjects; "rank" is the strict order by mean.
† trained or tuned on the evaluated split. ‡ extra training data: trained with simulated subjects of other dataset
seeds beside the fixed train split (how many are added is shown; never a test subject, never a fresh-subject seed);
rows without ‡ are the default comparison. Every score was computed by the suite from predictions
(`imubench submit`), never taken from a submitter.
"""


def _group_title(r: Row) -> str:
    head = f"## {md_cell(r.dataset)} · release `{md_cell(r.release)}` · split {md_cell(r.split)} ({r.n_trials} trials)"
    if not r.release_ok:
        head += (
            f"\n\n**Not ranked with its release:** the dataset file (sha256 `{r.dataset_sha256[:12]}`) does "
            "not match the release fingerprint (`imubench datasets --verify`)."
        )
    return head


def _label(r: Row) -> str:
    return (
        md_cell(r.name)
        + (" †" if r.flagged else "")
        + (" *(local)*" if r.board == LOCAL else "")
        + CHECK_MARKS.get(r.local_check, "")
        + extra_mark(r.extra_training_subjects)
    )


#: How a row shows its local counterpart (:attr:`Row.local_check`).
CHECK_MARKS = {"reproduced": " ✓ reproduced locally", "differs": " ≠ local run differs"}


def _md_rows(rows: list[Row]) -> list[list[str]]:
    return [["—" if r.rank_group is None else str(r.rank_group), "—" if r.rank is None else str(r.rank), _label(r),
             md_cell(r.version), md_cell(r.family), f"{number_cell(r.qad_mean_deg)} ± {number_cell(r.qad_std_deg)}",
             ci_cell(r), number_cell(r.qad_aligned_mean_deg), number_cell(r.joint_qad_mean_deg),
             number_cell(r.heading_rmse_deg), number_cell(r.inclination_rmse_deg), number_cell(r.pos_mean_cm),
             latency_cell(r), seeds_cell(r), md_cell(r.kind), md_cell(r.board)] for r in rows]  # fmt: skip


MD_HEADERS = ["group", "rank", "estimator", "version", "family", "QAD (°) mean ± std", "95 % CI (subjects)",
              "heading-aligned QAD (°)", "joint-angle QAD (°)", "heading RMSE (°)",
              "inclination RMSE (°)", "position (cm)", "latency (ms) median [IQR] tier",
              "training seeds: test QAD (°) mean ± sd", "source", "board"]  # fmt: skip


def format_table(rows: list[Row]) -> str:
    """Markdown tables, one per dataset group (the printed form), without the page header."""
    from tabulate import tabulate

    if not rows:
        return "(no leaderboard entries)"
    parts = []
    groups: dict[tuple[str, ...], list[Row]] = {}
    for r in rows:
        if r.section != FIXED_SECTION:
            continue
        groups.setdefault((r.dataset, r.release, r.split, r.split_sha256), []).append(r)
    for g in groups.values():  # rows are already in deterministic group order
        parts.append(_group_title(g[0]) + "\n\n" + tabulate(_md_rows(g), headers=MD_HEADERS, tablefmt="github",
                                                          disable_numparse=True))  # fmt: skip
    return "\n\n".join(parts)


def format_joint_section(rows: list[Row]) -> str:
    """The joint-angle section: per dataset group, rows with a joint-angle score sorted by it (the orientation of
    each segment relative to its parent, where heading-free 6D estimators compete on equal terms)."""
    from tabulate import tabulate

    groups: dict[tuple[str, ...], list[Row]] = {}
    for r in rows:
        if r.joint_qad_mean_deg is not None:
            groups.setdefault((r.dataset, r.release, r.split, r.split_sha256), []).append(r)
    parts = []
    for g in groups.values():
        ordered = sorted(g, key=lambda r: (r.joint_qad_mean_deg, r.name, r.version, r.board))
        table = [[str(i), _label(r), md_cell(r.version), number_cell(r.joint_qad_mean_deg),
                  number_cell(r.qad_mean_deg), number_cell(r.inclination_rmse_deg)]
                 for i, r in enumerate(ordered, 1)]  # fmt: skip
        first = g[0]
        head = f"### Joint angles · {md_cell(first.dataset)} · release `{md_cell(first.release)}` · split {first.split}"
        parts.append(head + "\n\n" + tabulate(table, headers=["rank", "estimator", "version", "joint-angle QAD (°)",
                                                             "world QAD (°)", "inclination RMSE (°)"],
                                               tablefmt="github", disable_numparse=True))  # fmt: skip
    if not parts:
        return ""
    return (
        "## Joint angles: each segment relative to its parent\n\nQAD between the estimated and the reference "
        "q_parent⁻¹ ⊗ q_child for every parent→child joint of the dataset's kinematic tree, pooled over samples "
        "and joints. A heading (or any rotation) shared by the whole body cancels, so 6D estimators without a "
        "heading reference compete here on equal terms; read this section for joint angles (knee, elbow, "
        "shoulder), the world QAD for orientation in the room.\n\n" + "\n\n".join(parts)
    )


#: What the movement-type section says first (the printed board and the site).
MOVEMENT_INTRO = (
    "Pooled QAD (°) of each movement type of the split (the trials' sequence: static calibration poses, short "
    "validation recordings, daily tasks, walking circuits, single-joint sequences, and random: fast free movement "
    "of every joint while turning on the spot), from the entries' per-trial scores; rows in the order of the "
    "headline table. An estimator that is good on average can fail on one kind of movement: this is where to see it."
)


def format_movement_section(rows: list[Row]) -> str:
    """The movement-type section: per dataset group with more than one kind of trial, each row's QAD pooled per
    sequence type (degrees), in the headline table's order; empty when no group has."""
    from tabulate import tabulate

    groups: dict[tuple[str, ...], list[Row]] = {}
    for r in rows:
        if r.qad_by_sequence:
            groups.setdefault((r.dataset, r.release, r.split, r.split_sha256), []).append(r)
    parts = []
    for g in groups.values():
        kinds = movement_columns(r.qad_by_sequence for r in g)
        if not kinds:
            continue
        table = [[_label(r), md_cell(r.version), number_cell(r.qad_mean_deg),
                  *(number_cell((r.qad_by_sequence or {}).get(k)) for k in kinds)] for r in g]  # fmt: skip
        first = g[0]
        head = f"### By movement · {md_cell(first.dataset)} · release `{md_cell(first.release)}` · split {first.split}"
        parts.append(head + "\n\n" + tabulate(table, headers=["estimator", "version", "all (°)", *kinds],
                                               tablefmt="github", disable_numparse=True))  # fmt: skip
    if not parts:
        return ""
    return "## By movement type\n\n" + MOVEMENT_INTRO + "\n\n" + "\n\n".join(parts)


def overview_key(r: Row) -> tuple[str, ...]:
    """The overview line a row belongs to: ``(name, version, board)`` (reference and local rows apart)."""
    return (r.name, r.version, r.board)


def group_of(r: Row) -> tuple[str, ...]:
    """The table a row is ranked in: ``(dataset, release, split, split hash)``."""
    return (r.dataset, r.release, r.split, r.split_sha256)


def ranked_groups(rows: list[Row]) -> list[tuple[str, ...]]:
    """The groups (:func:`group_of`) the overview ranks: those holding a reference-board row, in board order (every
    group when no row is from the reference board, e.g. a local board rendered alone). A release of one's own (a
    scale-0.1 or 2-second run) has no reference row, so a "rank 1 of 1" there never sits above the baselines."""
    groups = list(dict.fromkeys(group_of(r) for r in rows))
    with_reference = {group_of(r) for r in rows if r.board == REFERENCE}
    return [g for g in groups if g in with_reference] or groups


def overview_order(rows: list[Row]) -> list[tuple[str, ...]]:
    """:func:`overview_key` of every estimator with a row in a :func:`ranked_groups` group, ordered by its mean
    rank across those groups (ties by the key)."""
    ranked = set(ranked_groups(rows))
    ranks: dict[tuple[str, ...], list[float]] = {}
    for r in rows:
        if group_of(r) in ranked:
            ranks.setdefault(overview_key(r), []).append(rank_value(r))
    return sorted(ranks, key=lambda n: (sum(ranks[n]) / len(ranks[n]), n))


def overview_apart(rows: list[Row]) -> list[Row]:
    """The rows the overview does not rank (groups outside :func:`ranked_groups`), in board order."""
    ranked = set(ranked_groups(rows))
    return [r for r in rows if group_of(r) not in ranked]


#: The heading of the overview's list of rows it does not rank.
APART_TITLE = "Not ranked in the overview: releases without a reference row"


def _overview_name(n: tuple[str, ...]) -> str:
    return md_cell(n[0]) + ("" if n[1] in ("", "0") else f" {md_cell(n[1])}") + (" *(local)*" if n[2] == LOCAL else "")


def format_overview(rows: list[Row]) -> str:
    """The paper's table shape: one row per estimator, per ranked dataset group a QAD (°) (with its rank group,
    ``g1`` the best) and an inference-time column (median, ms).

    Only groups that share a release with the reference board are ranked (:func:`ranked_groups`); estimators are
    ordered by their mean rank across those; a missing cell is "—". Rows of other releases (one's own scale or
    length) follow in a list of their own, with their rank within their own release ("1 of 1").
    """
    from tabulate import tabulate

    if not rows:
        return ""
    ranked = ranked_groups(rows)
    groups: dict[tuple[str, ...], dict[tuple[str, ...], Row]] = {g: {} for g in ranked}
    for r in rows:
        if group_of(r) in groups:
            groups[group_of(r)][overview_key(r)] = r
    headers = ["estimator"]
    for ds, rel, split, _ in groups:
        headers += [f"{md_cell(ds)} `{md_cell(rel.split('@', 1)[-1])}` {md_cell(split)}: QAD (°)", "time (ms)"]
    table = []
    for n in overview_order(rows):
        line = [_overview_name(n)]
        for g in groups.values():
            r = g.get(n)
            if r is None:
                line += ["—", "—"]
                continue
            group = "" if r.rank_group is None else f" (g{r.rank_group})"
            flag = " †" if r.flagged else ""
            line += [
                f"{number_cell(r.qad_mean_deg)} ± {number_cell(r.qad_std_deg)}{group}{flag}",
                "—" if r.latency_ms_median is None else number_cell(r.latency_ms_median, 4),
            ]
        table.append(line)
    text = tabulate(table, headers=headers, tablefmt="github", disable_numparse=True)
    apart = overview_apart(rows)
    if not apart:
        return text
    sizes: dict[tuple[str, ...], int] = {}
    for r in apart:
        sizes[group_of(r)] = sizes.get(group_of(r), 0) + 1
    lines = [[_overview_name(overview_key(r)), f"{md_cell(r.dataset)} `{md_cell(r.release)}` {md_cell(r.split)}",
              f"{'—' if r.rank is None else r.rank} of {sizes[group_of(r)]}",
              f"{number_cell(r.qad_mean_deg)} ± {number_cell(r.qad_std_deg)}",
              "—" if r.latency_ms_median is None else number_cell(r.latency_ms_median, 4)] for r in apart]  # fmt: skip
    return (text + f"\n\n**{APART_TITLE}** (their rank is among the rows of that release only; its scores are not "
            "comparable with the ranked releases'):\n\n"
            + tabulate(lines, headers=["estimator", "release", "rank in its release", "QAD (°)", "time (ms)"],
                       tablefmt="github", disable_numparse=True))  # fmt: skip


def render(rows: list[Row], fmt: str = "md") -> str:
    """Rows as ``md`` (page with header), ``csv`` or ``json``; identical input gives identical text. The markdown
    tables hold the fixed-split rows; the fresh-subject releases are pooled in their own section
    (:func:`imubench.leaderboard.fresh.fresh_markdown`, added with the stored sections)."""
    if fmt == "md":
        rows = [r for r in rows if r.section == FIXED_SECTION]
        overview = format_overview(rows)
        body = format_table(rows)
        if overview:
            body = "## Overview\n\n" + overview + "\n\n" + body
        for section in (format_joint_section(rows), format_movement_section(rows)):
            if section:
                body = body + "\n\n" + section
        return HEADER + "\n" + body + "\n"
    if fmt == "json":
        return json.dumps([jsonable(asdict(r)) for r in rows], indent=2, sort_keys=True) + "\n"
    if fmt == "csv":
        buf = io.StringIO()
        names = list(Row.__dataclass_fields__)
        w = csv.DictWriter(buf, fieldnames=names, lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow({k: "" if v is None else json.dumps(v) if isinstance(v, dict) else v
                        for k, v in asdict(r).items()})  # fmt: skip
        return buf.getvalue()
    raise InputError(f"format must be one of {FORMATS}, got {fmt!r}")


def leaderboard(dataset: str | list[str] | None = None, fmt: str = "md",
                directory: str | os.PathLike[str] | None = None, reference: bool = True,
                local: bool = True) -> str:  # fmt: skip
    """The rendered leaderboard, reference and local rows together (optionally for some dataset names)."""
    names = [dataset] if isinstance(dataset, str) else dataset
    rows = load_rows(directory, names, reference=reference, local=local)
    text = render(rows, fmt)
    if fmt != "md":
        return text
    return _with_sections(text, boards_of(directory, reference, local), names, rows)


def _with_sections(text: str, boards: list[tuple[Path, str]], datasets: list[str] | None = None,
                   rows: list[Row] | None = None) -> str:  # fmt: skip
    """The markdown page plus the fresh-subject section (pooled from the fresh releases' entries, beside the
    fixed-split ``rows``) and the study sections stored beside the entries (robustness)."""
    from imubench.leaderboard.fresh import fixed_index, fresh_markdown
    from imubench.leaderboard.sections import robustness_markdown

    sections = (fresh_markdown(boards, datasets, fixed_index(rows or [])), robustness_markdown(boards, datasets))
    extra = "\n\n".join(x for x in sections if x)
    return text if not extra else text.rstrip("\n") + "\n\n" + extra + "\n"


def absent_baselines_markdown(rows: list[Row]) -> str:
    """A section naming every registered baseline with no row among ``rows``, with its registry reference (which
    says why, e.g. no shipped weights); empty when every baseline has a row."""
    from imubench.estimators import list_estimators

    present = {r.name for r in rows}
    missing = [i for i in list_estimators() if i.baseline and i.name not in present]
    if not missing:
        return ""
    lines = ["## Registered baselines without a row", "",
             "Registered and run by `imubench run-baselines`, but with no entry on this board:", "",
             "| estimator | family | registered as |", "|---|---|---|"]  # fmt: skip
    lines += [f"| {i.name} | {i.family} | {i.reference or i.description} |" for i in missing]
    return "\n".join(lines)


def write_markdown_locked(lb: Path) -> Path:
    # The reference board's page shows only its own entries; a local board's page shows both boards. The reference
    # page also names the registered baselines it has no row for (and why), so a missing row is never silent.
    ref = reference_dir()
    only_ref = ref is not None and ref.resolve() == lb.resolve()
    boards = [(lb, REFERENCE)] if only_ref else board_dirs(lb, True)
    rows = load_rows(lb, reference=not only_ref)
    text = _with_sections(render(rows, "md"), boards, rows=rows)
    absent = absent_baselines_markdown(rows) if only_ref else ""
    if absent:
        text = text.rstrip("\n") + "\n\n" + absent + "\n"
    return atomic_write_text(lb / "LEADERBOARD.md", text)


def write_markdown(directory: str | os.PathLike[str] | None = None) -> Path:
    """Render ``<leaderboard>/LEADERBOARD.md`` atomically (the local board by default); returns its path."""
    lb = leaderboard_dir(directory)
    with board_lock(lb):
        return write_markdown_locked(lb)
