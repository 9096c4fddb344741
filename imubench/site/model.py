"""What the site shows, gathered from the leaderboard's public functions (no rendering here).

Rows come from :func:`imubench.leaderboard.load_rows` (deduplicated and ranked exactly as the Markdown
board), the full entry of each row from :func:`imubench.leaderboard.load_entries` by its content hash.
Nothing here knows estimator names: families, sources and optional columns (position error) are read from
the rows and entries, and the paper's published values from :mod:`imubench.studies.reproduce`.
"""

from __future__ import annotations

import hashlib
import json
import re
import shlex
import statistics
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from imubench import leaderboard as lb
from imubench.results.movement import movement_columns

#: The DESIGN's families, in the order the filters list them; others found in entries follow, sorted.
FAMILY_ORDER = ("classical", "peer", "model-free", "hybrid-complementary", "hybrid-cff", "user")

RULE = ("Rows are ranked only within one dataset release (dataset name, generator version, scale, seed and "
        "hardware variant; the content hash is shown as provenance) and one split: scores of different releases "
        "are not comparable and are never ranked together.")  # fmt: skip


def safe(part: Any) -> str:
    """A file-name-safe form of ``part`` (letters, digits and ``._+-``; anything else becomes ``_``)."""
    s = re.sub(r"[^A-Za-z0-9._+-]", "_", str(part))[:80].strip(".")
    return s or "_"


def flatten(d: dict[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    """Nested dicts as ``(dotted key, value)`` pairs, in the dict's order (e.g. ``training.epochs``)."""
    out: list[tuple[str, Any]] = []
    for k, v in d.items():
        if isinstance(v, dict) and v:
            out += flatten(v, f"{prefix}{k}.")
        else:
            out.append((f"{prefix}{k}", v))
    return out


def release_id(dataset: dict[str, Any]) -> str:
    """The dataset release of a result's ``dataset`` record (``name@version:scale-S:seed-N:hardware``, or
    ``name@version:sha-…`` for an imported dataset), as :mod:`imubench.data.release` names it where present."""
    from imubench.data.release import release_of_record

    return release_of_record(dataset)


def position_cm(row: lb.Row, entry: dict[str, Any]) -> float | None:
    """Mean keypoint position error (cm) of a row: the board's ``pos_mean_cm``, else the entry's summary."""
    v = row.pos_mean_cm
    if v is None:
        v = entry.get("summary", {}).get("pos_mean_cm")
    return float(v) if isinstance(v, int | float) and not isinstance(v, bool) and v == v else None


def _paper_for(dataset: str) -> dict[str, Any]:
    """``{estimator: PaperRow}`` of the paper's table for a dataset name; {} where the paper has none."""
    from imubench.studies import reproduce

    try:
        return dict(reproduce.PAPER_CLASSICAL[reproduce.family_of(dataset)])
    except KeyError:
        return {}


def reproduce_command(entry: dict[str, Any]) -> str:
    """The shell command that recomputes ``entry``'s score with this suite (quoted for a POSIX shell)."""
    est, ds, split = entry["estimator"], entry["dataset"], entry["split"]
    q = shlex.quote
    if entry.get("entry", {}).get("kind") == "submission" or est.get("target") == "submission":
        pred = entry.get("provenance", {}).get("predictions_file") or "PREDICTIONS.h5"
        return f"imubench submit {q(str(pred))} --name {q(est['name'])} --meta META.json"
    cmd = ["imubench", "evaluate", q(_estimator_argument(est)), "--dataset", q(ds["name"]), "--split", q(split["name"])]
    if ds.get("scale") is not None:
        cmd += ["--scale", q(f"{ds['scale']:g}" if isinstance(ds["scale"], float | int) else str(ds["scale"]))]
    for k, v in sorted(est.get("params", {}).items()):
        cmd += ["-p", q(f"{k}={json.dumps(v, sort_keys=True)}")]
    return " ".join(cmd)


def _estimator_argument(est: dict[str, Any]) -> str:
    """What names ``est`` on the command line: a spec's code where it was loaded from (the name a user's file
    registers is known only in a process that loaded the file), else the registered name."""
    source = est.get("source") or {}
    if source.get("kind") == "file" and source.get("path") and source.get("attr"):
        return f"{source['path']}:{source['attr']}"
    return str(source.get("spec") or est["name"])


@dataclass
class SiteRow:
    """One ranked row of one release table, with its entry and where its detail page goes."""

    row: lb.Row
    entry: dict[str, Any]
    row_id: str
    href: str  # relative to the site root
    release: str
    origin: str  # "reference" or "local" when the board says so, else the entry kind
    paper: Any = None  # PaperRow or None
    position: float | None = None
    qad_time: str | None = None  # file of the QAD-over-time figure, relative to the site root
    group_slug: str = ""  # the id of its release table on the index

    @property
    def label(self) -> str:
        r = self.row
        return r.name if r.version in ("", "0") else f"{r.name} {r.version}"


@dataclass
class Group:
    """One table: one dataset release and split, ranked within itself."""

    key: tuple[str, ...]
    slug: str
    release: str
    dataset: dict[str, Any]
    split: str
    split_sha256: str
    n_trials: int
    release_ok: bool = True  # False: a file that did not match its release's fingerprint, ranked apart
    rows: list[SiteRow] = field(default_factory=list)

    @property
    def hashes(self) -> list[str]:
        """Every dataset content hash among the rows (one per machine whose bytes differ), sorted."""
        return sorted({r.row.dataset_sha256 for r in self.rows})

    @property
    def families(self) -> list[str]:
        return order_families({r.row.family for r in self.rows})

    @property
    def origins(self) -> list[str]:
        return sorted({r.origin for r in self.rows})

    @property
    def has_paper(self) -> bool:
        return any(r.paper is not None for r in self.rows)

    @property
    def has_position(self) -> bool:
        return any(r.position is not None for r in self.rows)

    @property
    def has_aligned(self) -> bool:
        return any(r.row.qad_aligned_mean_deg is not None for r in self.rows)

    @property
    def joint_rows(self) -> list[SiteRow]:
        """Rows with a joint-angle QAD, ranked by it (the board's joint-angle section)."""
        rows = [r for r in self.rows if r.row.joint_qad_mean_deg is not None]
        return sorted(rows, key=lambda r: (r.row.joint_qad_mean_deg, r.row.name, r.row.version, r.row.board))

    @property
    def movement_rows(self) -> list[SiteRow]:
        """Rows with QAD per movement type, in the table's order (the board's movement-type section); none when
        the release has one kind of trial only (the table would repeat the headline)."""
        return [r for r in self.rows if r.row.qad_by_sequence] if self.movement_kinds else []

    @property
    def movement_kinds(self) -> list[str]:
        """The movement types of :attr:`movement_rows`, in the board's order (none for one kind of trial)."""
        return movement_columns(r.row.qad_by_sequence for r in self.rows)


def order_families(families: set[str]) -> list[str]:
    """Families in the DESIGN's order, unknown ones after it, sorted."""
    return [f for f in FAMILY_ORDER if f in families] + sorted(families - set(FAMILY_ORDER))


def group_key(r: lb.Row) -> tuple[str, ...]:
    """The key the board ranks within: dataset, release and split (rows of one release from different
    machines share a table)."""
    return (r.dataset, r.release, r.split, r.split_sha256)


def _origin(row: lb.Row, entry: dict[str, Any]) -> str:
    """The row's source: its kind (baseline, user, submission), after "reference"/"local" where the board says which."""
    kind = str(entry.get("entry", {}).get("kind") or row.kind)
    return f"{row.board} {kind}".strip()


def median_trial(entry: dict[str, Any]) -> str | None:
    """The trial whose mean QAD is the median of the split's (a representative trial), or None."""
    trials = [t for t in entry.get("per_trial", []) if isinstance(t.get("qad_mean_deg"), int | float)]
    if not trials:
        return None
    trials.sort(key=lambda t: (t["qad_mean_deg"], t["trial"]))
    med = statistics.median_low([t["qad_mean_deg"] for t in trials])
    return next(t["trial"] for t in trials if t["qad_mean_deg"] == med)


@dataclass
class Board:
    """Everything the site renders: release groups (in the board's order) and the overview order."""

    groups: list[Group]
    overview: list[tuple[str, ...]]  # imubench.leaderboard.overview_key of each line, in the overview's order
    skipped: list[str] = field(default_factory=list)  # one line per malformed entry file left out
    #: The fresh-subjects section's rows (:func:`imubench.leaderboard.fresh.fresh_rows`), shown pooled.
    fresh: list[Any] = field(default_factory=list)
    #: The groups the overview ranks (:func:`imubench.leaderboard.ranked_groups`: those sharing a release with the
    #: reference board) and the rows of the others, listed apart from the ranking.
    overview_groups: list[Group] = field(default_factory=list)
    apart: list[SiteRow] = field(default_factory=list)
    #: The robustness section (:func:`imubench.leaderboard.sections.robustness_tables`) and its skipped files.
    robustness: list[Any] = field(default_factory=list)
    robustness_skipped: list[tuple[str, str, str]] = field(default_factory=list)

    @property
    def rows(self) -> list[SiteRow]:
        return [r for g in self.groups for r in g.rows]

    @property
    def fresh_movement(self) -> list[tuple[str, list[str], list[Any]]]:
        """Per dataset of the fresh-subjects section: ``(dataset, movement types, rows)`` of the rows with QAD per
        movement type, in the section's order (the printed section's movement tables)."""
        out: dict[str, list[Any]] = {}
        for r in self.fresh:
            if r.qad_by_sequence:
                out.setdefault(r.dataset, []).append(r)
        kinds = {ds: movement_columns(r.qad_by_sequence for r in rows) for ds, rows in out.items()}
        return [(ds, kinds[ds], rows) for ds, rows in out.items() if kinds[ds]]

    def group_size(self, r: SiteRow) -> int:
        """How many rows the release table of ``r`` holds."""
        return next(len(g.rows) for g in self.groups if g.slug == r.group_slug)


def _entries(directory: str | Path | None, datasets: list[str] | None) -> dict[tuple[str, str], dict[str, Any]]:
    """``{(board, content hash): entry}`` of the reference board (when present) and the local one."""
    boards: list[tuple[Any, str]] = [(directory, lb.LOCAL)]
    ref = lb.reference_dir()
    if ref is not None and (ref / "entries").is_dir():
        boards.insert(0, (ref, lb.REFERENCE))
    out: dict[tuple[str, str], dict[str, Any]] = {}
    for path, board in boards:
        for e in lb.load_entries(path, datasets, board=board, skipped=[]):  # load_rows reports the skips
            out.setdefault((board, e["entry"].get("content_sha256", "")), e)
    return out


def collect(directory: str | Path | None = None, datasets: list[str] | None = None, board: str = "all") -> Board:
    """Rows (as :func:`imubench.leaderboard.load_rows` ranks them: reference and local boards together) and
    their entries, grouped by release; ``directory`` is the local board (its default when None); ``board``
    "reference" or "local" keeps only that board's rows."""
    skipped: list[str] = []
    from imubench.data.release import FIXED_SECTION
    from imubench.leaderboard.fresh import boards_of, fresh_rows

    rows = lb.load_rows(directory, datasets, reference=board != lb.LOCAL, local=board != lb.REFERENCE,
                        skipped=skipped)  # fmt: skip
    # The fresh-subject seeds' releases are shown pooled (one table per dataset), not as ten release tables.
    rows = [r for r in rows if r.section == FIXED_SECTION]
    fresh = fresh_rows(boards_of(directory, reference=board != lb.LOCAL, local=board != lb.REFERENCE), datasets)
    entries = _entries(directory, datasets)
    groups: dict[tuple[str, ...], Group] = {}
    paper_cache: dict[str, dict[str, Any]] = {}
    for r in rows:
        e = entries.get((r.board, r.content_sha256)) or {}
        k = group_key(r)
        if k not in groups:
            ds = dict(e.get("dataset") or {"name": r.dataset, "version": r.dataset_version,
                                            "sha256": r.dataset_sha256, "scale": r.scale})  # fmt: skip
            release = r.release or release_id(ds)
            # Readable, and unique per table even where two keys look alike once made file-safe.
            tag = hashlib.sha256(json.dumps(k).encode()).hexdigest()[:8]
            slug = f"{safe(r.dataset)}-{safe(release.split('@')[-1])[:40]}-{safe(r.split)}-{tag}"
            groups[k] = Group(k, slug, release, ds, r.split, r.split_sha256, r.n_trials,
                              release_ok=r.release_ok)  # fmt: skip
        g = groups[k]
        paper = paper_cache.setdefault(r.dataset, _paper_for(r.dataset)).get(r.name)
        stem = f"{safe(r.name)}__{safe(r.version)}__{r.content_sha256[:8]}"
        g.rows.append(SiteRow(
            row=r, entry=e, row_id=f"{g.slug}--{stem}", href=f"e/{g.slug}/{stem}.html",
            release=g.release, origin=_origin(r, e), paper=paper,
            position=position_cm(r, e), group_slug=g.slug))  # fmt: skip
    ranked = lb.ranked_groups(rows)
    apart = [r for k, g in groups.items() if k not in ranked for r in g.rows]
    from imubench.leaderboard.sections import robustness_tables

    robustness, robustness_skipped = robustness_tables(
        boards_of(directory, reference=board != lb.LOCAL, local=board != lb.REFERENCE), datasets
    )
    return Board(list(groups.values()), lb.overview_order(rows), skipped, fresh,
                 overview_groups=[groups[k] for k in ranked if k in groups], apart=apart, robustness=robustness,
                 robustness_skipped=robustness_skipped)  # fmt: skip
