"""What the site shows, gathered from the leaderboard's public functions (no rendering here).

Rows come from :func:`imubench.leaderboard.load_rows` (deduplicated and ranked exactly as the Markdown
board), the full entry of each row from :func:`imubench.leaderboard.load_entries` by its content hash.
Nothing here knows estimator names: families, sources and optional columns (position error) are read from
the entries, and the paper's published values from :mod:`imubench.reproduce`.
"""

from __future__ import annotations

import json
import re
import shlex
import statistics
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from imubench import leaderboard as lb

#: The DESIGN's families, in the order the filters list them; others found in entries follow, sorted.
FAMILY_ORDER = ("classical", "peer", "model-free", "hybrid-complementary", "hybrid-cff", "user")
#: Summary keys of a position-error column (mean keypoint error), whichever the kinematics branch writes.
_POS_RE = re.compile(r"^(pos|position|keypoint|mpjpe)[a-z_]*_(cm|mm|m)$")

RULE = ("Rows are ranked only within one dataset release (dataset name, generator version, seed, scale and "
        "hardware variant, shown with its content hash) and one split: scores of different releases are not "
        "comparable and are never ranked together.")  # fmt: skip


def safe(part: Any) -> str:
    """A file-name-safe form of ``part`` (letters, digits and ``._+-``; anything else becomes ``_``)."""
    s = re.sub(r"[^A-Za-z0-9._+-]", "_", str(part))[:80].strip(".")
    return s or "_"


def release_id(dataset: dict[str, Any]) -> str:
    """The dataset release a row belongs to: the entry's own ``release`` when present, else composed from
    name, generator version, seed, scale and hardware variant (the parts the entry records)."""
    if isinstance(dataset.get("release"), str):
        return dataset["release"]
    parts = [f"{dataset.get('name')}@{dataset.get('version')}"]
    if dataset.get("seed") is not None:
        parts.append(f"seed {dataset['seed']}")
    if dataset.get("scale") is not None:
        parts.append(f"scale {dataset['scale']:g}" if isinstance(dataset["scale"], float | int) else
                     f"scale {dataset['scale']}")  # fmt: skip
    if dataset.get("hardware"):
        parts.append(str(dataset["hardware"]))
    return " · ".join(parts)


def position_key(summary: dict[str, Any]) -> str | None:
    """The summary key holding a position error (e.g. ``position_error_cm``), or None."""
    keys = sorted(k for k in summary if _POS_RE.match(k) and "std" not in k)
    return keys[0] if keys else None


def _paper_for(dataset: str) -> dict[str, Any]:
    """``{estimator: PaperRow}`` of the paper's table for a dataset name; {} where the paper has none."""
    from imubench import reproduce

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
    cmd = ["imubench", "evaluate", q(est["name"]), "--dataset", q(ds["name"]), "--split", q(split["name"])]
    if ds.get("scale") is not None:
        cmd += ["--scale", q(f"{ds['scale']:g}" if isinstance(ds["scale"], float | int) else str(ds["scale"]))]
    for k, v in sorted(est.get("params", {}).items()):
        cmd += ["-p", q(f"{k}={json.dumps(v, sort_keys=True)}")]
    return " ".join(cmd)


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
    rows: list[SiteRow] = field(default_factory=list)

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


def order_families(families: set[str]) -> list[str]:
    """Families in the DESIGN's order, unknown ones after it, sorted."""
    return [f for f in FAMILY_ORDER if f in families] + sorted(families - set(FAMILY_ORDER))


def group_key(r: lb.Row) -> tuple[str, ...]:
    """The key the board ranks within (as :func:`imubench.leaderboard.format_table` groups)."""
    return (r.dataset, r.dataset_version, r.dataset_sha256, r.split, r.split_sha256)


def _origin(row: lb.Row, entry: dict[str, Any]) -> str:
    """The row's source: its kind (baseline, submission), after "reference"/"local" where the board says which."""
    kind = str(entry.get("entry", {}).get("kind") or row.kind)
    board = next((v for a in ("origin", "board") if isinstance(v := getattr(row, a, None), str) and v), "")
    return f"{board} {kind}".strip()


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
    overview: list[tuple[str, str]]  # (name, version) in the paper-shaped overview's order

    @property
    def rows(self) -> list[SiteRow]:
        return [r for g in self.groups for r in g.rows]


def collect(directory: str | Path | None = None, datasets: list[str] | None = None) -> Board:
    """Rows and entries of the leaderboard ``directory`` (the board's default when None), grouped by release."""
    entries = {e["entry"].get("content_sha256", ""): e for e in lb.load_entries(directory, datasets)}
    rows = lb.load_rows(directory, datasets)
    groups: dict[tuple[str, ...], Group] = {}
    paper_cache: dict[str, dict[str, Any]] = {}
    for r in rows:
        e = entries.get(r.content_sha256) or {}
        k = group_key(r)
        if k not in groups:
            ds = dict(e.get("dataset") or {"name": r.dataset, "version": r.dataset_version,
                                            "sha256": r.dataset_sha256, "scale": r.scale})  # fmt: skip
            slug = f"{safe(r.dataset)}-{safe(r.dataset_version)}-{r.dataset_sha256[:12]}-{safe(r.split)}"
            groups[k] = Group(k, slug, release_id(ds), ds, r.split, r.split_sha256, r.n_trials)
        g = groups[k]
        paper = paper_cache.setdefault(r.dataset, _paper_for(r.dataset)).get(r.name)
        pos_key = position_key(e.get("summary", {}))
        stem = f"{safe(r.name)}__{safe(r.version)}__{r.content_sha256[:8]}"
        g.rows.append(SiteRow(
            row=r, entry=e, row_id=f"{g.slug}--{stem}", href=f"e/{g.slug}/{stem}.html",
            release=g.release, origin=_origin(r, e), paper=paper,
            position=e["summary"][pos_key] if pos_key else None))  # fmt: skip
    return Board(list(groups.values()), lb.overview_order(rows))
