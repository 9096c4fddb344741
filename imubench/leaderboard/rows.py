"""The rows of a board: entry files read into :class:`Row` records (reference and local boards together),
flagged and ranked within their dataset release and split.
"""

from __future__ import annotations

import os
import statistics
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from imubench.data.release import FIXED_SECTION, release_section
from imubench.leaderboard.markdown import number_cell
from imubench.leaderboard.store import (
    LOCAL,
    REFERENCE,
    leaderboard_dir,
    read_entry,
    reference_dir,
    release_key,
)
from imubench.results import (
    ResultSchemaError,
    seeds_problems,
    validate_result,
)
from imubench.results.movement import qad_by_sequence
from imubench.results.uncertainty import FEW_SUBJECTS_NOTE, rank_groups


@dataclass
class Row:
    """One leaderboard row (degrees, ms); ``rank`` is within its release group; ``board`` is
    ``"reference"`` (the committed board) or ``"local"`` (the user's own runs and submissions)."""

    dataset: str
    dataset_version: str
    dataset_sha256: str
    scale: float | None
    split: str
    split_sha256: str
    n_trials: int
    rank: int | None  # None: the entry has no score, so it is listed last and not ranked
    name: str
    version: str
    family: str
    kind: str
    qad_mean_deg: float | None
    qad_std_deg: float | None
    heading_rmse_deg: float | None
    inclination_rmse_deg: float | None
    latency_ms_median: float | None
    latency_ms_std: float | None
    flagged: bool
    date: str
    cpu: str | None
    content_sha256: str
    #: Mean keypoint position error (cm; None for entries scored before positions, or bodies without a model).
    pos_mean_cm: float | None = None
    #: Joint-angle QAD (degrees, pooled over samples and parent→child joints; None before joint scoring).
    joint_qad_mean_deg: float | None = None
    release: str = ""
    release_ok: bool = True
    board: str = LOCAL
    #: Learned rows: how many training seeds were trained (1 where the entry records none), and the mean and
    #: sample standard deviation of their test QAD (degrees; None with one seed). None for untrained rows.
    training_seeds: int | None = None
    seeds_qad_mean_deg: float | None = None
    seeds_qad_sd_deg: float | None = None
    #: Subject-level 95 % interval of the mean QAD (degrees; :mod:`imubench.results.uncertainty`), the number
    #: of test subjects, and its note ("few subjects", "interval needs >= 2 subjects", "no subjects recorded").
    qad_ci95_low_deg: float | None = None
    qad_ci95_high_deg: float | None = None
    n_subjects: int | None = None
    ci_note: str = ""
    #: Rows of one group whose subject-level interval of the difference to the group's best includes 0 share a
    #: rank group (1 = best); None where no interval exists. ``rank`` stays the strict order by mean.
    rank_group: int | None = None
    #: A reference row and a local run of the same estimator and version on the same release and split:
    #: ``"reproduced"`` (the reference row, shown once: the local run gave the same scores), ``"differs"``
    #: (both rows kept, each marked), ``""`` (no counterpart).
    local_check: str = ""
    #: :data:`~imubench.data.release.FIXED_SECTION` (the headline tables) or ``FRESH_SECTION`` (a release of the
    #: fresh-subject seeds: shown pooled in its own section, :mod:`imubench.leaderboard.fresh`).
    section: str = FIXED_SECTION
    #: Training subjects added from other simulated seeds (``provenance.training.extra_training``); None for rows
    #: trained on the fixed train split alone (the default comparison). Marked ‡ on the board.
    extra_training_subjects: int | None = None
    #: Heading-aligned QAD (degrees): the pooled QAD after one yaw per trial fitted to the reference
    #: (:func:`imubench.scoring.yaw_aligned_errors`); None for entries scored before it.
    qad_aligned_mean_deg: float | None = None
    #: Pooled QAD (degrees) of each movement type of the split, ``{sequence: QAD}`` in the order of
    #: :data:`~imubench.results.movement.MOVEMENT_ORDER` (from the entry's per-trial scores,
    #: :func:`~imubench.results.movement.qad_by_sequence`); None without them.
    qad_by_sequence: dict[str, float] | None = None
    #: Latency quartiles (ms; 25th and 75th percentile of the timed steps); None for entries measured before them.
    latency_ms_q25: float | None = None
    latency_ms_q75: float | None = None
    #: Rows of one group ordered by latency median: the fastest opens tier 1, each next row joins the current tier
    #: while :func:`latency_resolved` does not tell it from the tier's first row, else opens the next
    #: (:func:`latency_tiers`). Rows of one tier are not told apart by the measurement. None without quartiles.
    latency_tier: int | None = None


def extra_subjects(d: dict[str, Any]) -> int | None:
    """How many training subjects an entry's estimator added beyond the fixed train split (None: none)."""
    training = d.get("provenance", {}).get("training")
    extra = training.get("extra_training") if isinstance(training, dict) else None
    return int(extra["n_subjects"]) if isinstance(extra, dict) and isinstance(extra.get("n_subjects"), int) else None


def extra_mark(n: int | None) -> str:
    """The label mark of a row trained with extra subjects: `` ‡ +21 training subjects`` ("" for none)."""
    return "" if n is None else f" ‡ +{n} training subjects"


def _seed_spread(d: dict[str, Any]) -> tuple[int | None, float | None, float | None]:
    """``(n seeds, mean, sd)`` of a learned entry's test QAD over its training seeds (see :class:`Row`)."""
    training = d.get("provenance", {}).get("training")
    if not isinstance(training, dict):
        return None, None, None
    seeds = training.get("seeds")
    if not isinstance(seeds, dict) or seeds_problems(seeds):
        return 1, None, None
    values = [float(v) for v in seeds["test_qad_mean_deg"]]
    if len(values) < 2:
        return len(values), None, None
    return len(values), statistics.fmean(values), statistics.stdev(values)


def seeds_cell(r: Row) -> str:
    if r.training_seeds is None:
        return "—"
    if r.seeds_qad_mean_deg is None:
        return f"{r.training_seeds} seed" + ("s" if r.training_seeds != 1 else "")
    return f"{number_cell(r.seeds_qad_mean_deg)} ± {number_cell(r.seeds_qad_sd_deg)} ({r.training_seeds} seeds)"


def ci_cell(r: Row) -> str:
    """``[lo, hi]`` of the subject-level interval, marked ``*`` when computed from few subjects."""
    if r.qad_ci95_low_deg is None:
        return "—"
    mark = " *" if r.ci_note == FEW_SUBJECTS_NOTE else ""
    return f"[{number_cell(r.qad_ci95_low_deg)}, {number_cell(r.qad_ci95_high_deg)}]{mark}"


def trial_arrays(d: dict[str, Any], trials: list[str]) -> tuple[list[float], list[float], list[str]] | None:
    """An entry's per-trial pooled QAD means, valid-value counts and subjects in ``trials`` order (None when a
    trial names no subject)."""
    by = {t["trial"]: t for t in d["per_trial"]}
    if any(t not in by or not by[t].get("subject") for t in trials):
        return None
    values = [float("nan") if by[t].get("qad_mean_deg") is None else float(by[t]["qad_mean_deg"]) for t in trials]
    weights = [float(sum(by[t].get("per_segment_n") or [by[t].get("n_samples", 0)])) for t in trials]
    return values, weights, [str(by[t]["subject"]) for t in trials]


def _uncertainty(group: list[dict[str, Any]]) -> dict[int, dict[str, Any]]:
    """Row fields (interval, subjects, note, rank group) by position in ``group`` (one release and split)."""
    out: dict[int, dict[str, Any]] = {}
    scored = [i for i, d in enumerate(group) if d["summary"].get("qad_mean_deg") is not None]
    if not scored:
        return out
    trials = sorted(t["trial"] for t in group[scored[0]]["per_trial"])
    arrays = {i: trial_arrays(group[i], trials) for i in scored}
    usable = [i for i in scored if arrays[i] is not None]
    for i in scored:
        if arrays[i] is None:
            out[i] = {"ci_note": "no subjects recorded"}
    if usable:
        # One bootstrap serves every row's own interval and the rank groups (the same replicates).
        table = [arrays[i] for i in usable]
        ranked = rank_groups([a[0] for a in table], [a[1] for a in table], table[0][2])  # type: ignore[index]
        for i, group, iv in zip(usable, ranked.groups, ranked.means, strict=True):
            out[i] = {"qad_ci95_low_deg": iv.low, "qad_ci95_high_deg": iv.high, "n_subjects": iv.n_subjects,
                      "ci_note": iv.note, "rank_group": group}  # fmt: skip
    return out


#: The scores two entries must share, exactly, for a local run to count as reproducing its reference row.
REPRODUCED_FIELDS = ("qad_mean_deg", "qad_std_deg", "heading_rmse_deg", "inclination_rmse_deg", "pos_mean_cm",
                     "n_samples", "n_values")  # fmt: skip


def _merge_reproduced(entries: list[dict[str, Any]]) -> tuple[list[dict[str, Any]], dict[int, str]]:
    """Entries of one release and split with each local run that reproduces its reference row folded into it;
    returns the entries kept and ``{id(entry): local_check}`` (see :attr:`Row.local_check`)."""
    by_name: dict[tuple[str, str], dict[str, dict[str, Any]]] = {}
    for d in entries:
        by_name.setdefault((d["estimator"]["name"], str(d["estimator"]["version"])), {})[d["entry"]["board"]] = d
    checks: dict[int, str] = {}
    dropped: set[int] = set()
    for pair in by_name.values():
        ref, local = pair.get(REFERENCE), pair.get(LOCAL)
        if ref is None or local is None:
            continue
        same = all(ref["summary"].get(k) == local["summary"].get(k) for k in REPRODUCED_FIELDS)
        if same:
            checks[id(ref)] = "reproduced"
            dropped.add(id(local))
        else:
            checks[id(ref)] = checks[id(local)] = "differs"
    return [d for d in entries if id(d) not in dropped], checks


def _number(x: Any) -> float | None:
    return float(x) if isinstance(x, int | float) and not isinstance(x, bool) and x == x else None


def latency_quartiles(d: dict[str, Any]) -> tuple[float | None, float | None]:
    """``(q25, q75)`` of an entry's streaming latency in ms (its summary, else its probe timing; None before the
    probe measured them)."""
    for block in (d.get("summary") or {}, d.get("timing") or {}):
        lo, hi = _number(block.get("latency_ms_q25")), _number(block.get("latency_ms_q75"))
        if lo is not None and hi is not None:
            return lo, hi
    return None, None


#: The smallest latency ratio told apart between rows timed in one run on one machine (same board and CPU): the
#: median of one probe moved by 1-11 % between repeated probes of five estimators on a loaded 2-core machine.
LATENCY_RESOLUTION_SAME_RUN = 1.15
#: ... and between rows of different runs or machines (the reference board against one's own): identical code
#: measured 25-55 % apart between the committed board and a local run.
LATENCY_RESOLUTION_ACROSS_RUNS = 2.0


def latency_resolved(a: Row, b: Row) -> bool | None:
    """Whether the latency measurement tells ``a`` and ``b`` apart: their interquartile ranges do not overlap and
    their medians differ by more than the run-to-run spread (:data:`LATENCY_RESOLUTION_SAME_RUN`, or
    :data:`LATENCY_RESOLUTION_ACROSS_RUNS` for rows of different boards or CPUs). None when either has no
    quartiles (measured before them, or not timed)."""
    if None in (a.latency_ms_q25, a.latency_ms_q75, b.latency_ms_q25, b.latency_ms_q75, a.latency_ms_median,
                b.latency_ms_median):  # fmt: skip
        return None
    if not (a.latency_ms_q75 < b.latency_ms_q25 or b.latency_ms_q75 < a.latency_ms_q25):  # type: ignore[operator]
        return False
    lo, hi = sorted((a.latency_ms_median, b.latency_ms_median))  # type: ignore[type-var]
    same = a.board == b.board and a.cpu == b.cpu
    return hi > lo * (LATENCY_RESOLUTION_SAME_RUN if same else LATENCY_RESOLUTION_ACROSS_RUNS)


def latency_tiers(rows: list[Row]) -> dict[int, int]:
    """``{id(row): tier}`` of the rows with latency quartiles (see :attr:`Row.latency_tier`), tier 1 the fastest."""
    timed = sorted((r for r in rows if r.latency_ms_median is not None and r.latency_ms_q25 is not None),
                   key=lambda r: (r.latency_ms_median, r.name, r.version, r.board))  # fmt: skip
    out: dict[int, int] = {}
    tier, first = 0, None
    for r in timed:
        if first is None or latency_resolved(first, r):
            tier, first = tier + 1, r
        out[id(r)] = tier
    return out


def latency_cell(r: Row) -> str:
    """``median [q25, q75] (tier)`` in ms; the median alone for an entry measured before the quartiles; ``—``."""
    if r.latency_ms_median is None:
        return "—"
    if r.latency_ms_q25 is None:
        return number_cell(r.latency_ms_median, 4)
    tier = "" if r.latency_tier is None else f" t{r.latency_tier}"
    return f"{number_cell(r.latency_ms_median, 4)} [{number_cell(r.latency_ms_q25, 4)}, " \
           f"{number_cell(r.latency_ms_q75, 4)}]{tier}"  # fmt: skip


def _flagged(d: dict[str, Any]) -> bool:
    ds, split = d["dataset"]["name"], d["split"]["name"]
    marks = {f"{ds}:{split}", ds, f"{ds}:*"}
    used = list(d["estimator"].get("trained_on", [])) + list(d["estimator"].get("tuned_on", []))
    used += list(d.get("provenance", {}).get("trained_on", [])) + list(d.get("provenance", {}).get("tuned_on", []))
    return any(isinstance(u, str) and u in marks for u in used)


def load_entries(directory: str | os.PathLike[str] | None = None, datasets: list[str] | None = None,
                 board: str = LOCAL, skipped: list[str] | None = None) -> list[dict[str, Any]]:  # fmt: skip
    """Every valid entry dict of one board (sorted by path).

    ``directory`` None is the local board (:func:`leaderboard_dir`); each entry's ``entry.board`` says which.
    A malformed entry file (not JSON, not the schema) is reported and skipped, never fatal: one bad file on
    disk must not take the board down for everyone. Each skip is a warning and, when ``skipped`` is a
    list, one line appended to it.
    """
    lb = leaderboard_dir(directory) if board == LOCAL or directory is None else Path(directory)
    out = []
    for path in sorted((lb / "entries").glob("*/*/*.json")):
        d = read_entry(path)
        try:
            if d is None:
                raise ResultSchemaError("leaderboard entry is not valid JSON", str(path))
            validate_result(d, source=str(path))
        except ResultSchemaError as err:
            line = f"skipped malformed leaderboard entry {path.relative_to(lb)}: {err.problems[0]}" + (
                f" (+{len(err.problems) - 1} more)" if len(err.problems) > 1 else ""
            )
            warnings.warn(line, stacklevel=2)
            if skipped is not None:
                skipped.append(line)
            continue
        if datasets and d["dataset"]["name"] not in datasets:
            continue
        d.setdefault("entry", {})["path"] = str(path.relative_to(lb))
        d["entry"]["board"] = board
        out.append(d)
    return out


def board_dirs(directory: str | os.PathLike[str] | None, reference: bool) -> list[tuple[Path, str]]:
    """(path, board) pairs to read: the reference board (when asked and present) and the local one."""
    local = leaderboard_dir(directory)
    ref = reference_dir()
    if ref is not None and ref.resolve() == local.resolve():
        return [(ref, REFERENCE)]  # the directory asked for is the reference board itself
    out = [(ref, REFERENCE)] if reference and ref is not None and (ref / "entries").is_dir() else []
    return [*out, (local, LOCAL)]


Boards = list[tuple[Path, str]]


def boards_of(directory: str | os.PathLike[str] | None = None, reference: bool = True, local: bool = True) -> Boards:
    """:func:`board_dirs` less the local board when ``local`` is False: the boards a page or a section reads."""
    return [(p, b) for p, b in board_dirs(directory, reference) if b != LOCAL or local]


def load_rows(directory: str | os.PathLike[str] | None = None, datasets: list[str] | None = None,
              reference: bool = True, local: bool = True, skipped: list[str] | None = None) -> list[Row]:  # fmt: skip
    """Deduplicated, ranked rows of the reference and local boards together (see the module docstring for
    the rules), in deterministic order. ``reference``/``local`` False leave that board out; malformed entry
    files are skipped (see :func:`load_entries`)."""
    best: dict[tuple[str, ...], dict[str, Any]] = {}
    for path, board in board_dirs(directory, reference):
        if board == LOCAL and not local:
            continue
        for d in load_entries(path, datasets, board=board, skipped=skipped):
            rel, _ = release_key(d["dataset"])
            key = (rel, d["split"]["trials_sha256"], d["estimator"]["name"], d["estimator"]["version"], board)
            old = best.get(key)
            rank = (d.get("date", ""), d["entry"].get("content_sha256", ""))
            if old is None or rank > (old.get("date", ""), old["entry"].get("content_sha256", "")):
                best[key] = d
    groups: dict[tuple[str, ...], list[dict[str, Any]]] = {}
    for d in best.values():
        g = (d["dataset"]["name"], release_key(d["dataset"])[0], d["split"]["name"], d["split"]["trials_sha256"])
        groups.setdefault(g, []).append(d)
    rows: list[Row] = []
    for g in sorted(groups):
        start = len(rows)
        kept, checks = _merge_reproduced(groups[g])
        ds = sorted(kept, key=lambda d: (_num(d["summary"].get("qad_mean_deg")), d["estimator"]["name"],
                                         d["estimator"]["version"], d["entry"]["board"]))  # fmt: skip
        scored = [d for d in ds if d["summary"].get("qad_mean_deg") is not None]
        uncertainty = _uncertainty(ds)
        for i, d in enumerate(ds, 1):
            s = d["summary"]
            rows.append(Row(
                dataset=g[0], dataset_version=str(d["dataset"]["version"]), dataset_sha256=d["dataset"]["sha256"],
                scale=d["dataset"].get("scale"), split=g[2], split_sha256=g[3], n_trials=d["split"]["n_trials"],
                rank=i if i <= len(scored) else None, name=d["estimator"]["name"], version=d["estimator"]["version"],
                family=d["estimator"]["family"], kind=d["entry"].get("kind", "baseline"),
                qad_mean_deg=s.get("qad_mean_deg"), qad_std_deg=s.get("qad_std_deg"),
                heading_rmse_deg=s.get("heading_rmse_deg"), inclination_rmse_deg=s.get("inclination_rmse_deg"),
                pos_mean_cm=s.get("pos_mean_cm"),
                joint_qad_mean_deg=s.get("joint_qad_mean_deg"),
                latency_ms_median=s.get("latency_ms_median"), latency_ms_std=s.get("latency_ms_std"),
                flagged=_flagged(d), date=d.get("date", ""), cpu=d.get("environment", {}).get("cpu"),
                content_sha256=d["entry"].get("content_sha256", ""), release=g[1],
                release_ok=release_key(d["dataset"])[1], board=d["entry"]["board"],
                **dict(zip(("training_seeds", "seeds_qad_mean_deg", "seeds_qad_sd_deg"), _seed_spread(d),
                           strict=True)),
                **uncertainty.get(i - 1, {}),
                local_check=checks.get(id(d), ""), section=release_section(g[1]),
                extra_training_subjects=extra_subjects(d),
                qad_aligned_mean_deg=_number(s.get("qad_aligned_mean_deg")),
                qad_by_sequence=qad_by_sequence(d.get("per_trial") or []),
                **dict(zip(("latency_ms_q25", "latency_ms_q75"), latency_quartiles(d), strict=True)),
            ))  # fmt: skip
        tiers = latency_tiers(rows[start:])
        for r in rows[start:]:
            r.latency_tier = tiers.get(id(r))
    return rows


def rank_value(r: Row) -> float:
    return float("inf") if r.rank is None else float(r.rank)


def _num(x: Any) -> float:
    return float("inf") if x is None else float(x)
