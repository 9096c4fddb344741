"""The leaderboard: entry files, honest submission, deterministic rendering (md, csv, json).

Where it lives (first that applies): the ``directory`` argument; ``$IMUBENCH_LEADERBOARD``; the
checkout's committed ``leaderboard/`` when running from a source tree (so `imubench run-baselines` in a
clone updates the committed LEADERBOARD.md); else ``<data home>/leaderboard`` (an installed package).
The test suite points ``$IMUBENCH_LEADERBOARD`` at a temporary folder, so tests never touch a checkout.

Entries are result JSON files (see :mod:`imubench.results`) with an ``entry`` block, one per
estimator × version × dataset version × dataset content hash::

    <leaderboard>/entries/<dataset>/<dataset version>-<sha256[:12]>/<estimator>__<version>.json

Scores in entries are always computed by the suite (:func:`imubench.scoring.score_predictions`); a
submitter's numbers are never read. Writes are atomic and serialised by a file lock, so concurrent
submissions lose nothing.

Rendering rules: rows are grouped by dataset name, version, content hash and split (trial-list hash) and
ranked only inside a group, by pooled QAD mean (lower is better), ties by name then version. Duplicate
rule: one row per (dataset hash, split hash, estimator, version); when several entry files carry that key
the latest ``date`` wins, ties broken by the larger content hash. Rows whose estimator was trained or
tuned on the evaluated split (``"<dataset>:<split>"``, ``"<dataset>"`` or ``"<dataset>:*"`` in
``trained_on``/``tuned_on``) are flagged †.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
import re
import warnings
from dataclasses import asdict, dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from imubench.errors import InputError, ProblemsError
from imubench.io import atomic_write_json, atomic_write_text, file_lock
from imubench.paths import data_home, safe_name
from imubench.results import (
    PredictionsError,
    Result,
    ResultSchemaError,
    jsonable,
    read_predictions,
    score_predictions,
    split_sha256,
    validate_result,
)
from imubench.sysinfo import environment, source_root

ENV_VAR = "IMUBENCH_LEADERBOARD"
ENTRY_SCHEMA_VERSION = 1
_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._+-]{0,79}$")
FORMATS = ("md", "csv", "json")


class SubmissionError(ProblemsError):
    """A submission was rejected; ``problems`` lists every problem. The leaderboard was not changed."""

    def __init__(self, problems: list[str]):
        super().__init__(problems, source="submission")

    def format(self) -> str:
        lines = "\n".join(f"  - {p}" for p in self.problems)
        return f"submission rejected, {len(self.problems)} problem(s) (leaderboard unchanged):\n{lines}"


def leaderboard_dir(directory: str | os.PathLike[str] | None = None) -> Path:
    """The leaderboard directory (see the module docstring for the rule); created on demand."""
    if directory is not None:
        path = Path(directory)
    elif os.environ.get(ENV_VAR):
        path = Path(os.environ[ENV_VAR]).expanduser()
    elif (source_root() / "pyproject.toml").exists() and (source_root() / "leaderboard").is_dir():
        path = source_root() / "leaderboard"
    else:
        path = data_home() / "leaderboard"
    (path / "entries").mkdir(parents=True, exist_ok=True)
    return path


def _safe(part: str) -> str:
    return safe_name(part)


def entry_path(directory: Path, dataset: dict[str, Any], name: str, version: str) -> Path:
    """``entries/<dataset>/<version>-<sha12>/<name>__<version>.json`` under ``directory``."""
    group = f"{_safe(str(dataset['version']))}-{str(dataset['sha256'])[:12]}"
    return directory / "entries" / _safe(dataset["name"]) / group / f"{_safe(name)}__{_safe(version)}.json"


def content_sha256(d: dict[str, Any]) -> str:
    """Identity of an entry's content: dataset hash, split hash, estimator name/version/params, predictions."""
    key = [d["dataset"]["sha256"], d["split"]["trials_sha256"], d["estimator"]["name"], d["estimator"]["version"],
           d["estimator"].get("params", {}), d.get("provenance", {}).get("predictions_sha256")]  # fmt: skip
    return hashlib.sha256(json.dumps(jsonable(key), sort_keys=True).encode()).hexdigest()


def _entry_dict(result: Result | dict[str, Any], kind: str, meta: dict[str, Any] | None) -> dict[str, Any]:
    d = result.to_dict() if isinstance(result, Result) else jsonable(dict(result))
    d.pop("files", None)  # local paths mean nothing in a shared leaderboard
    d["entry"] = {"schema_version": ENTRY_SCHEMA_VERSION, "kind": kind, "content_sha256": content_sha256(d),
                  "meta": jsonable(meta or {})}  # fmt: skip
    return d


def _lock(directory: Path) -> Any:
    return file_lock(directory / "entries" / ".lock")


def write_entry(result: Result | dict[str, Any], kind: str = "baseline", meta: dict[str, Any] | None = None,
                overwrite: bool = False, directory: str | os.PathLike[str] | None = None) -> Path:  # fmt: skip
    """Write ``result`` as a leaderboard entry atomically; returns its path.

    An entry with the same path and the same content is left as it is. Different content under the same
    estimator name and version raises :class:`SubmissionError` unless ``overwrite`` (baselines re-run by
    the suite overwrite their own entries).
    """
    lb = leaderboard_dir(directory)
    d = _entry_dict(result, kind, meta)
    path = entry_path(lb, d["dataset"], d["estimator"]["name"], d["estimator"]["version"])
    with _lock(lb):
        _write_locked(path, d, overwrite)
    return path


def _write_locked(path: Path, d: dict[str, Any], overwrite: bool) -> None:
    if path.exists():
        old = _read_entry(path)
        same = old is not None and old.get("entry", {}).get("content_sha256") == d["entry"]["content_sha256"]
        if same and not overwrite:
            return
        if not same and not overwrite:
            raise SubmissionError([_conflict_message(path, d)])
    atomic_write_json(path, d)


def _conflict_message(path: Path, d: dict[str, Any]) -> str:
    e = d["estimator"]
    return (f"an entry named {e['name']!r} version {e['version']!r} already exists for {d['dataset']['name']} "
            f"(sha256 {d['dataset']['sha256'][:12]}) with other content ({path}); choose another name or version")


def _read_entry(path: Path) -> dict[str, Any] | None:
    try:
        d = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError):
        return None
    return d if isinstance(d, dict) else None


# ----------------------------------------------------------------------------------------------------
# Submit
# ----------------------------------------------------------------------------------------------------

#: Submission metadata: key -> (accepted types, the longest text allowed). Every value is checked before
#: anything is written, so a malformed file can neither break the board nor smuggle markup into it.
_META_LIMITS: dict[str, tuple[type | tuple[type, ...], int]] = {
    "version": ((str, int, float), 40), "family": (str, 40), "description": (str, 500), "reference": (str, 300),
    "url": (str, 300), "authors": ((str, list), 300), "trained_on": (list, 120), "tuned_on": (list, 120),
    "params": (dict, 200), "weights_sha256": (str, 64),
}  # fmt: skip
_MAX_LIST = 32
_MAX_PARAMS = 64
#: Control characters (newlines, tabs, escapes) and the table separator are never allowed in metadata text.
_BAD_TEXT = re.compile(r"[\x00-\x1f\x7f|]")
_USED_ON_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._+-]{0,79}(:[A-Za-z0-9*][A-Za-z0-9._+*-]{0,39})?$")
_HEX64 = re.compile(r"^[0-9a-f]{64}$")


def _text_problem(key: str, value: str, limit: int) -> str | None:
    if len(value) > limit:
        return f"metadata {key!r} is {len(value)} characters long; at most {limit}"
    if _BAD_TEXT.search(value):
        return f"metadata {key!r} contains a control character or '|' ({value!r:.60}); use plain one-line text"
    return None


def validate_meta(meta: Any) -> list[str]:
    """Every problem of submission metadata (types, lengths, characters); empty when it is valid."""
    if not isinstance(meta, dict):
        return [f"metadata must be a JSON object, got {type(meta).__name__}"]
    problems = []
    for key, (types, limit) in _META_LIMITS.items():
        if key not in meta:
            continue
        v = meta[key]
        if not isinstance(v, types) or isinstance(v, bool):
            want = types.__name__ if isinstance(types, type) else " or ".join(t.__name__ for t in types)
            problems.append(f"metadata {key!r} must be {want}, got {type(v).__name__}")
            continue
        if isinstance(v, float) and not math.isfinite(v):
            problems.append(f"metadata {key!r} must be finite, got {v}")
        elif isinstance(v, str | int | float) and (p := _text_problem(key, str(v), limit)):
            problems.append(p)
        elif isinstance(v, list):
            if len(v) > _MAX_LIST:
                problems.append(f"metadata {key!r} has {len(v)} items; at most {_MAX_LIST}")
            for i, item in enumerate(v[:_MAX_LIST]):
                if not isinstance(item, str):
                    problems.append(f"metadata {key}[{i}] must be a string, got {type(item).__name__}")
                elif key in ("trained_on", "tuned_on") and not _USED_ON_RE.match(item):
                    problems.append(f"metadata {key}[{i}] = {item!r:.60} must look like 'dataset' or 'dataset:split'")
                elif p := _text_problem(f"{key}[{i}]", item, limit):
                    problems.append(p)
        elif isinstance(v, dict):
            problems += _param_problems(v)
    if isinstance(meta.get("weights_sha256"), str) and not _HEX64.match(meta["weights_sha256"]):
        problems.append("metadata 'weights_sha256' must be 64 lowercase hex digits")
    from imubench.estimators import FAMILIES

    if isinstance(meta.get("family"), str) and meta["family"] not in FAMILIES:
        problems.append(f"metadata 'family' must be one of {FAMILIES}, got {meta['family']!r:.60}")
    return problems


def _param_problems(params: dict[str, Any]) -> list[str]:
    problems = []
    if len(params) > _MAX_PARAMS:
        problems.append(f"metadata 'params' has {len(params)} entries; at most {_MAX_PARAMS}")
    for k, v in list(params.items())[:_MAX_PARAMS]:
        if not _NAME_RE.match(str(k)):
            problems.append(f"metadata params key {k!r:.60} must be 1-80 letters, digits or . _ + -")
        vals = v if isinstance(v, list) else [v]
        if len(vals) > _MAX_LIST or not all(x is None or isinstance(x, bool | int | float | str) for x in vals):
            problems.append(f"metadata params[{k!r:.40}] must be a number, string, boolean, null or a short list "
                            "of them")  # fmt: skip
        elif any(isinstance(x, str) and _text_problem(f"params[{k}]", x, 200) for x in vals):
            problems.append(f"metadata params[{k!r:.40}] holds over-long text, a control character or '|'")
    return problems



def _load_meta(meta: dict[str, Any] | str | os.PathLike[str] | None, problems: list[str]) -> dict[str, Any]:
    if meta is None:
        return {}
    if not isinstance(meta, dict):
        try:
            if Path(meta).stat().st_size > 1_000_000:
                problems.append(f"metadata file {meta}: larger than 1 MB; expected a small JSON object")
                return {}
            meta = json.loads(Path(meta).read_text())
        except (OSError, UnicodeDecodeError, ValueError) as err:
            problems.append(f"metadata file {meta}: cannot be read as JSON ({err})")
            return {}
    found = validate_meta(meta)
    problems += found
    return meta if not found else {}


def _resolve_submission_dataset(ds_meta: dict[str, Any], problems: list[str]) -> Any:
    from imubench.data import DATASETS, DatasetNotFoundError, load_dataset

    name = ds_meta.get("name")
    if not isinstance(name, str) or name not in DATASETS:
        problems.append(f"unknown dataset {name!r} in the predictions file; known datasets: {', '.join(DATASETS)}")
        return None
    kind = DATASETS[name].kind
    try:
        if kind == "synthetic":
            scale, seed = ds_meta.get("scale"), ds_meta.get("seed") or 0
            if not (scale is None or isinstance(scale, int | float | str)) or not isinstance(seed, int):
                problems.append(f"the predictions' dataset record has an invalid scale {scale!r:.40} or seed "
                                f"{seed!r:.40}")  # fmt: skip
                return None
            return load_dataset(name, scale=scale, seed=seed, generate=False)
        return load_dataset(name, generate=False)
    except (DatasetNotFoundError, ValueError, KeyError) as err:
        problems.append(f"dataset {name!r} is not available to score against: {err}")
        return None


@dataclass
class SubmitOutcome:
    """What :func:`submit` did: the entry path, the suite-computed result, and whether the entry is new."""

    path: Path
    result: Result
    created: bool


def submit(predictions_path: str | os.PathLike[str], name: str, meta: dict[str, Any] | str | None = None,
           directory: str | os.PathLike[str] | None = None, dataset: Any = None,
           render: bool = True) -> SubmitOutcome:  # fmt: skip
    """Score a predictions file with the suite's own scorer and add it to the leaderboard atomically.

    ``meta`` (dict or JSON file): ``version``, ``family``, ``trained_on``, ``tuned_on``, ``params``,
    ``description``, ``reference``, ``authors``, ``url``. ``dataset`` overrides the catalog lookup of the
    dataset named in the file (its hash is still checked). Raises :class:`SubmissionError` listing every
    problem; then nothing is written. Submitting identical content again is a no-op.
    """
    problems: list[str] = []
    if not isinstance(name, str) or not _NAME_RE.match(name):
        problems.append(f"name {name!r} is not valid: use 1-80 characters from letters, digits and . _ + - "
                        "(starting with a letter or digit)")  # fmt: skip
    m = _load_meta(meta, problems)
    try:
        header = read_predictions(predictions_path, header_only=True)
        ds = dataset if dataset is not None else _resolve_submission_dataset(header.dataset, problems)
        # Array shapes are checked against the dataset's trials before any array is read.
        preds = read_predictions(predictions_path, dataset=ds) if ds is not None else header
    except PredictionsError as err:
        raise SubmissionError(problems + err.problems) from None
    version = str(m.get("version", "0"))
    scores = None
    if ds is not None:
        try:
            scores = score_predictions(preds, ds, preds.split.get("name"))
        except PredictionsError as err:
            problems += err.problems
    lb = leaderboard_dir(directory)
    if ds is not None and isinstance(name, str) and _NAME_RE.match(name):
        # Check the name now too, so a rejection lists this problem with all the others.
        probe = {"dataset": {"name": ds.name, "version": ds.version, "sha256": ds.sha256},
                 "split": {"trials_sha256": split_sha256(ds.split(preds.split.get("name", "test")))
                           if preds.split.get("name", "test") in ds.splits else ""},
                 "estimator": {"name": name, "version": version, "params": m.get("params", {})},
                 "provenance": {"predictions_sha256": preds.sha256 if scores is not None else None}}  # fmt: skip
        path = entry_path(lb, probe["dataset"], name, version)
        old = _read_entry(path) if path.exists() else None
        # Predictions that cannot be scored never equal an existing (scored) entry: no need to hash them.
        if path.exists() and (old is None or scores is None
                              or old.get("entry", {}).get("content_sha256") != content_sha256(probe)):
            problems.append(_conflict_message(path, probe))
    if problems or scores is None:
        raise SubmissionError(problems or ["predictions could not be scored"])

    from imubench.results import dataset_record, split_record

    split = preds.split.get("name", "test")
    trained, tuned = list(m.get("trained_on", [])), list(m.get("tuned_on", []))
    result = Result(
        dataset=dataset_record(ds), split=split_record(ds, split),
        estimator={"name": name, "version": version, "family": m.get("family", "user"),
                   "params": m.get("params", {}), "trained_on": trained, "tuned_on": tuned,
                   "reference": m.get("reference", ""), "target": "submission"},
        summary={**scores["summary"], "latency_ms_median": None, "latency_ms_std": None},
        per_trial=scores["per_trial"], per_segment=scores["per_segment"], per_keypoint=scores["per_keypoint"],
        environment=environment(),
        date=datetime.now(UTC).isoformat(timespec="seconds"), wall_s=None,
        seeds={"dataset": getattr(ds, "seed", None)},
        provenance={"trained_on": trained, "tuned_on": tuned, "weights_sha256": m.get("weights_sha256"),
                    "predictions_sha256": preds.sha256, "predictions_file": Path(predictions_path).name,
                    "scored_by": "imubench.scoring.score_predictions", "submitted_estimator": preds.estimator},
    )  # fmt: skip
    d = _entry_dict(result, "submission", m)
    path = entry_path(lb, d["dataset"], name, version)
    with _lock(lb):
        existed = path.exists()
        old = _read_entry(path) if existed else None
        if existed and (old is None or old.get("entry", {}).get("content_sha256") != d["entry"]["content_sha256"]):
            raise SubmissionError([_conflict_message(path, d)])
        if not existed:
            atomic_write_json(path, d)
        if render:
            _write_markdown_locked(lb)
    return SubmitOutcome(path, result, created=not existed)


# ----------------------------------------------------------------------------------------------------
# Rows and rendering
# ----------------------------------------------------------------------------------------------------


@dataclass
class Row:
    """One leaderboard row (degrees, ms); ``rank`` is within its dataset group."""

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


def _flagged(d: dict[str, Any]) -> bool:
    ds, split = d["dataset"]["name"], d["split"]["name"]
    marks = {f"{ds}:{split}", ds, f"{ds}:*"}
    used = list(d["estimator"].get("trained_on", [])) + list(d["estimator"].get("tuned_on", []))
    used += list(d.get("provenance", {}).get("trained_on", [])) + list(d.get("provenance", {}).get("tuned_on", []))
    return any(isinstance(u, str) and u in marks for u in used)


def load_entries(directory: str | os.PathLike[str] | None = None, datasets: list[str] | None = None,
                 skipped: list[str] | None = None) -> list[dict[str, Any]]:  # fmt: skip
    """Every valid entry dict (sorted by path).

    A malformed entry file (not JSON, not the schema) is reported and skipped, never fatal: one bad file on
    disk must not take the board down for everyone. Each skip is a warning and, when ``skipped`` is a
    list, one line appended to it.
    """
    lb = leaderboard_dir(directory)
    out = []
    for path in sorted((lb / "entries").glob("*/*/*.json")):
        d = _read_entry(path)
        try:
            if d is None:
                raise ResultSchemaError("leaderboard entry is not valid JSON", str(path))
            validate_result(d, source=str(path))
        except ResultSchemaError as err:
            line = f"skipped malformed leaderboard entry {path.relative_to(lb)}: {err.problems[0]}" + (
                f" (+{len(err.problems) - 1} more)" if len(err.problems) > 1 else "")
            warnings.warn(line, stacklevel=2)
            if skipped is not None:
                skipped.append(line)
            continue
        if datasets and d["dataset"]["name"] not in datasets:
            continue
        d.setdefault("entry", {})["path"] = str(path.relative_to(lb))
        out.append(d)
    return out


def load_rows(directory: str | os.PathLike[str] | None = None, datasets: list[str] | None = None,
              skipped: list[str] | None = None) -> list[Row]:  # fmt: skip
    """Deduplicated, ranked rows (see the module docstring for the rules), in deterministic order; malformed
    entry files are skipped (see :func:`load_entries`)."""
    best: dict[tuple[str, ...], dict[str, Any]] = {}
    for d in load_entries(directory, datasets, skipped):
        key = (d["dataset"]["sha256"], d["split"]["trials_sha256"], d["estimator"]["name"], d["estimator"]["version"])
        old = best.get(key)
        rank = (d.get("date", ""), d["entry"].get("content_sha256", ""))
        if old is None or rank > (old.get("date", ""), old["entry"].get("content_sha256", "")):
            best[key] = d
    groups: dict[tuple[str, ...], list[dict[str, Any]]] = {}
    for d in best.values():
        g = (d["dataset"]["name"], str(d["dataset"]["version"]), d["dataset"]["sha256"], d["split"]["name"],
             d["split"]["trials_sha256"])  # fmt: skip
        groups.setdefault(g, []).append(d)
    rows = []
    for g in sorted(groups):
        ds = sorted(groups[g], key=lambda d: (_num(d["summary"].get("qad_mean_deg")), d["estimator"]["name"],
                                              d["estimator"]["version"]))  # fmt: skip
        scored = [d for d in ds if d["summary"].get("qad_mean_deg") is not None]
        for i, d in enumerate(ds, 1):
            s = d["summary"]
            rows.append(Row(
                dataset=g[0], dataset_version=g[1], dataset_sha256=g[2], scale=d["dataset"].get("scale"),
                split=g[3], split_sha256=g[4], n_trials=d["split"]["n_trials"], rank=i if i <= len(scored) else None,
                name=d["estimator"]["name"], version=d["estimator"]["version"], family=d["estimator"]["family"],
                kind=d["entry"].get("kind", "baseline"), qad_mean_deg=s.get("qad_mean_deg"),
                qad_std_deg=s.get("qad_std_deg"), heading_rmse_deg=s.get("heading_rmse_deg"),
                inclination_rmse_deg=s.get("inclination_rmse_deg"), pos_mean_cm=s.get("pos_mean_cm"),
                latency_ms_median=s.get("latency_ms_median"),
                latency_ms_std=s.get("latency_ms_std"), flagged=_flagged(d), date=d.get("date", ""),
                cpu=d.get("environment", {}).get("cpu"), content_sha256=d["entry"].get("content_sha256", ""),
            ))  # fmt: skip
    return rows


def _rank(r: Row) -> float:
    return float("inf") if r.rank is None else float(r.rank)


def _num(x: Any) -> float:
    return float("inf") if x is None else float(x)


def _f(x: float | None, digits: int = 2) -> str:
    return "—" if x is None else f"{x:.{digits}f}"


HEADER = """# imubench leaderboard

Rendered by `imubench leaderboard` from `entries/`; do not edit by hand. QAD in degrees: pooled mean ± std
over every sample and segment of the split (lower is better). Heading/inclination: BROAD's split, RMS per
trial over the motion mask, averaged over trials. Position: mean keypoint error in cm, root-relative, both
poses through the suite's kinematic model (— where an entry predates it). Latency: median ± std of one
full-body streaming `step`, in ms, on the machine named in the entry (— for submissions: the suite does not
time what it did not run). Rows are ranked only within one dataset version and content hash. Duplicates: one
row per estimator and version; the latest entry date wins. † trained or tuned on the evaluated split. Every
score was computed by the suite from predictions (`imubench submit`), never taken from a submitter.
"""


def md_cell(text: Any) -> str:
    """``text`` safe inside one Markdown table cell: no line breaks or control characters, ``|`` and the
    characters Markdown or HTML would interpret escaped. Every cell the renderers emit goes through it."""
    t = re.sub(r"[\x00-\x1f\x7f]+", " ", str(text))
    t = t.replace("\\", "\\\\").replace("|", "\\|").replace("`", "\\`")
    return t.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def _group_title(r: Row) -> str:
    scale = "" if r.scale is None else f" · scale {r.scale:g}"
    return (f"## {md_cell(r.dataset)} v{md_cell(r.dataset_version)} · sha256 `{md_cell(r.dataset_sha256[:12])}`"
            f"{scale} · split {md_cell(r.split)} ({r.n_trials} trials)")  # fmt: skip


def _md_rows(rows: list[Row]) -> list[list[str]]:
    return [["—" if r.rank is None else str(r.rank), md_cell(r.name) + (" †" if r.flagged else ""),
             md_cell(r.version), md_cell(r.family),
             f"{_f(r.qad_mean_deg)} ± {_f(r.qad_std_deg)}", _f(r.heading_rmse_deg), _f(r.inclination_rmse_deg),
             _f(r.pos_mean_cm),
             "—" if r.latency_ms_median is None else f"{_f(r.latency_ms_median, 4)} ± {_f(r.latency_ms_std, 4)}",
             md_cell(r.kind)] for r in rows]  # fmt: skip


MD_HEADERS = ["rank", "estimator", "version", "family", "QAD (°) mean ± std", "heading RMSE (°)",
              "inclination RMSE (°)", "position (cm)", "latency (ms)", "source"]  # fmt: skip


def format_table(rows: list[Row]) -> str:
    """Markdown tables, one per dataset group (the printed form), without the page header."""
    from tabulate import tabulate

    if not rows:
        return "(no leaderboard entries)"
    parts = []
    groups: dict[tuple[str, ...], list[Row]] = {}
    for r in rows:
        groups.setdefault((r.dataset, r.dataset_version, r.dataset_sha256, r.split, r.split_sha256), []).append(r)
    for g in groups.values():  # rows are already in deterministic group order
        parts.append(_group_title(g[0]) + "\n\n" + tabulate(_md_rows(g), headers=MD_HEADERS, tablefmt="github",
                                                          disable_numparse=True))  # fmt: skip
    return "\n\n".join(parts)


def overview_key(r: Row) -> tuple[str, ...]:
    """The overview line a row belongs to: ``(name, version)``."""
    return (r.name, r.version)


def overview_order(rows: list[Row]) -> list[tuple[str, ...]]:
    """:func:`overview_key` of every estimator, ordered by its mean rank across the groups it appears in."""
    ranks: dict[tuple[str, ...], list[float]] = {}
    for r in rows:
        ranks.setdefault(overview_key(r), []).append(_rank(r))
    return sorted(ranks, key=lambda n: (sum(ranks[n]) / len(ranks[n]), n))


def format_overview(rows: list[Row]) -> str:
    """The paper's table shape: one row per estimator, per dataset group a QAD (°) and an inference-time column.

    Estimators are ordered by their mean rank across the groups they appear in; a missing cell is "—".
    """
    from tabulate import tabulate

    if not rows:
        return ""
    groups: dict[tuple[str, ...], dict[tuple[str, str], Row]] = {}
    for r in rows:
        key = (r.dataset, r.dataset_version, r.dataset_sha256, r.split, r.split_sha256)
        groups.setdefault(key, {})[overview_key(r)] = r
    names = overview_order(rows)
    headers = ["estimator"]
    for (ds, _, sha, split, _) in groups:
        headers += [f"{md_cell(ds)} `{md_cell(sha[:8])}` {md_cell(split)}: QAD (°)", "time (ms)"]
    table = []
    for n in names:
        line = [md_cell(n[0]) + ("" if n[1] in ("", "0") else f" {md_cell(n[1])}")]
        for g in groups.values():
            r = g.get(n)
            if r is None:
                line += ["—", "—"]
                continue
            line += [f"{_f(r.qad_mean_deg)} ± {_f(r.qad_std_deg)}" + (" †" if r.flagged else ""),
                     "—" if r.latency_ms_median is None else _f(r.latency_ms_median, 4)]
        table.append(line)
    return tabulate(table, headers=headers, tablefmt="github", disable_numparse=True)


def render(rows: list[Row], fmt: str = "md") -> str:
    """Rows as ``md`` (page with header), ``csv`` or ``json``; identical input gives identical text."""
    if fmt == "md":
        overview = format_overview(rows)
        body = format_table(rows)
        if overview:
            body = "## Overview\n\n" + overview + "\n\n" + body
        return HEADER + "\n" + body + "\n"
    if fmt == "json":
        return json.dumps([jsonable(asdict(r)) for r in rows], indent=2, sort_keys=True) + "\n"
    if fmt == "csv":
        buf = io.StringIO()
        names = list(Row.__dataclass_fields__)
        w = csv.DictWriter(buf, fieldnames=names, lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow({k: "" if v is None else v for k, v in asdict(r).items()})
        return buf.getvalue()
    raise InputError(f"format must be one of {FORMATS}, got {fmt!r}")


def leaderboard(dataset: str | list[str] | None = None, fmt: str = "md",
                directory: str | os.PathLike[str] | None = None) -> str:  # fmt: skip
    """The rendered leaderboard (optionally for one dataset name or a list of them)."""
    names = [dataset] if isinstance(dataset, str) else dataset
    return render(load_rows(directory, names), fmt)


def _write_markdown_locked(lb: Path) -> Path:
    return atomic_write_text(lb / "LEADERBOARD.md", render(load_rows(lb), "md"))


def write_markdown(directory: str | os.PathLike[str] | None = None) -> Path:
    """Render every entry into ``<leaderboard>/LEADERBOARD.md`` atomically; returns its path."""
    lb = leaderboard_dir(directory)
    with _lock(lb):
        return _write_markdown_locked(lb)
