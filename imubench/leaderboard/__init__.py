"""The leaderboard: entry files, honest submission, deterministic rendering (md, csv, json).

Two boards, shown together by :func:`load_rows` and ``imubench leaderboard``:

- the **reference** board: the checkout's committed ``leaderboard/`` (``$IMUBENCH_REFERENCE_LEADERBOARD``
  overrides it; an empty value turns it off). Only the maintainer command ``imubench run-baselines
  --reference`` writes it; nothing a user runs does, so a clone stays clean.
- the **local** board, the user's own runs and submissions: the ``directory`` argument, else
  ``$IMUBENCH_LEADERBOARD``, else ``<data home>/leaderboard``.

Entries are result JSON files (see :mod:`imubench.results`) with an ``entry`` block, one per
estimator × version × dataset release::

    <board>/entries/<dataset>/<release folder>/<estimator>__<version>.json

Scores in entries are always computed by the suite (:func:`imubench.scoring.score_predictions`); a
submitter's numbers are never read. Writes are atomic and serialised by a file lock, so concurrent
submissions lose nothing.

Rendering rules: rows are grouped by dataset name, release (:mod:`imubench.data.release`: name, generator
version, scale, seed, hardware; the exact content hash is provenance) and split (trial-list hash) and ranked
only inside a group, by pooled QAD mean (lower is better), ties by name then version; reference and local
rows of one release share a table, local rows marked. A row whose dataset file did not match its release's
fingerprint is ranked apart, in a group titled with its content hash. Duplicate rule: one row per (release,
split hash, estimator, version, board); when several entry files carry that key the latest ``date`` wins,
ties broken by the larger content hash. Rows whose estimator was trained or tuned on the evaluated split
(``"<dataset>:<split>"``, ``"<dataset>"`` or ``"<dataset>:*"`` in ``trained_on``/``tuned_on``) are flagged †.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import json
import math
import os
import re
import statistics
import warnings
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from imubench.errors import InputError, ProblemsError
from imubench.io import atomic_write_json, atomic_write_text, clean_stale_tmp, file_lock
from imubench.paths import data_home, safe_name
from imubench.results import (
    PredictionsError,
    Result,
    ResultSchemaError,
    jsonable,
    read_predictions,
    score_predictions,
    seeds_problems,
    split_sha256,
    validate_result,
)
from imubench.sysinfo import environment, source_root

ENV_VAR = "IMUBENCH_LEADERBOARD"
REFERENCE_ENV_VAR = "IMUBENCH_REFERENCE_LEADERBOARD"
REFERENCE, LOCAL = "reference", "local"
ENTRY_SCHEMA_VERSION = 1
_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._+-]{0,79}$")
FORMATS = ("md", "csv", "json")


class SubmissionError(ProblemsError):
    """A submission was rejected; ``problems`` lists every problem. The leaderboard was not changed."""

    def __init__(self, problems: list[str]):
        super().__init__(problems, source="submission")

    def format(self) -> str:
        if len(self.problems) == 1:  # one problem, one line
            return f"submission rejected (leaderboard unchanged): {self.problems[0]}"
        lines = "\n".join(f"  - {p}" for p in self.problems)
        return f"submission rejected, {len(self.problems)} problem(s) (leaderboard unchanged):\n{lines}"


def leaderboard_dir(directory: str | os.PathLike[str] | None = None) -> Path:
    """The local (writable) leaderboard directory (see the module docstring); created on demand."""
    if directory is not None:
        path = Path(directory)
    elif os.environ.get(ENV_VAR):
        path = Path(os.environ[ENV_VAR]).expanduser()
    else:
        path = data_home() / "leaderboard"
    (path / "entries").mkdir(parents=True, exist_ok=True)
    return path


def reference_dir() -> Path | None:
    """The reference board: ``$IMUBENCH_REFERENCE_LEADERBOARD`` (empty: none), else the checkout's
    committed ``leaderboard/``; None for an installed package without a checkout. Never created."""
    if REFERENCE_ENV_VAR in os.environ:
        value = os.environ[REFERENCE_ENV_VAR].strip()
        return Path(value).expanduser() if value else None
    root = source_root()
    if (root / "pyproject.toml").exists() and (root / "leaderboard").is_dir():
        return root / "leaderboard"
    return None


def _safe(part: str) -> str:
    return safe_name(part)


def release_key(dataset: dict[str, Any]) -> tuple[str, bool]:
    """The release a dataset record belongs to and whether it may be ranked with it (its file matched the
    release fingerprint or the release has none); a mismatching file is keyed by its content hash too."""
    from imubench.data.release import MISMATCH, release_of_record

    rel = release_of_record(dataset)
    if (dataset.get("release_check") or {}).get("status") == MISMATCH:
        return f"{rel}:sha-{str(dataset['sha256'])[:12]}", False
    return rel, True


def entry_path(directory: Path, dataset: dict[str, Any], name: str, version: str) -> Path:
    """``entries/<dataset>/<release folder>/<name>__<version>.json`` under ``directory``."""
    from imubench.data.release import release_folder

    group = _safe(release_folder(release_key(dataset)[0]))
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


@contextlib.contextmanager
def _lock(directory: Path) -> Iterator[None]:
    """The board's write lock; temporary files an interrupted writer left behind are removed under it."""
    with file_lock(directory / "entries" / ".lock"):
        clean_stale_tmp(directory)
        yield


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


def prune_superseded(written: list[Path], directory: str | os.PathLike[str] | None = None) -> list[Path]:
    """Remove entries of ``directory`` that ``written`` entries supersede: the same release, split, estimator
    and version at another path (e.g. the layout before releases). Returns the removed paths."""
    lb = leaderboard_dir(directory)

    def key(d: dict[str, Any]) -> tuple[str, ...]:
        return (release_key(d["dataset"])[0], d["split"]["trials_sha256"], d["estimator"]["name"],
                str(d["estimator"]["version"]))  # fmt: skip

    keep = {p.resolve() for p in written}
    new = {key(d) for p in written if (d := _read_entry(p)) is not None}
    removed = []
    with _lock(lb):
        for path in sorted((lb / "entries").glob("*/*/*.json")):
            d = _read_entry(path)
            if d is not None and path.resolve() not in keep and key(d) in new:
                path.unlink()
                removed.append(path)
                if not any(path.parent.iterdir()):
                    path.parent.rmdir()
    return removed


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
    if "seeds" in meta:
        problems += seeds_problems(meta["seeds"], "metadata 'seeds'")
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
    ``description``, ``reference``, ``authors``, ``url``, ``seeds`` (a learned model's spread over training
    seeds, in the form :func:`imubench.results.schema.seeds_problems` checks; shown beside the row).
    ``dataset`` overrides the catalog lookup of the dataset named in the file (its hash is still checked).
    Raises :class:`SubmissionError` listing every problem; then nothing is written. Submitting identical
    content again is a no-op.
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
                    "scored_by": "imubench.scoring.score_predictions", "submitted_estimator": preds.estimator,
                    "training": {"seeds": m["seeds"]} if "seeds" in m else None},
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
    release: str = ""
    release_ok: bool = True
    board: str = LOCAL
    #: Learned rows: how many training seeds were trained (1 where the entry records none), and the mean and
    #: sample standard deviation of their test QAD (degrees; None with one seed). None for untrained rows.
    training_seeds: int | None = None
    seeds_qad_mean_deg: float | None = None
    seeds_qad_sd_deg: float | None = None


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


def _seeds_cell(r: Row) -> str:
    if r.training_seeds is None:
        return "—"
    if r.seeds_qad_mean_deg is None:
        return f"{r.training_seeds} seed" + ("s" if r.training_seeds != 1 else "")
    return f"{_f(r.seeds_qad_mean_deg)} ± {_f(r.seeds_qad_sd_deg)} ({r.training_seeds} seeds)"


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
        d["entry"]["board"] = board
        out.append(d)
    return out


def _boards(directory: str | os.PathLike[str] | None, reference: bool) -> list[tuple[Path, str]]:
    """(path, board) pairs to read: the reference board (when asked and present) and the local one."""
    local = leaderboard_dir(directory)
    ref = reference_dir()
    if ref is not None and ref.resolve() == local.resolve():
        return [(ref, REFERENCE)]  # the directory asked for is the reference board itself
    out = [(ref, REFERENCE)] if reference and ref is not None and (ref / "entries").is_dir() else []
    return [*out, (local, LOCAL)]


def load_rows(directory: str | os.PathLike[str] | None = None, datasets: list[str] | None = None,
              reference: bool = True, local: bool = True, skipped: list[str] | None = None) -> list[Row]:  # fmt: skip
    """Deduplicated, ranked rows of the reference and local boards together (see the module docstring for
    the rules), in deterministic order. ``reference``/``local`` False leave that board out; malformed entry
    files are skipped (see :func:`load_entries`)."""
    best: dict[tuple[str, ...], dict[str, Any]] = {}
    for path, board in _boards(directory, reference):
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
    rows = []
    for g in sorted(groups):
        ds = sorted(groups[g], key=lambda d: (_num(d["summary"].get("qad_mean_deg")), d["estimator"]["name"],
                                              d["estimator"]["version"], d["entry"]["board"]))  # fmt: skip
        scored = [d for d in ds if d["summary"].get("qad_mean_deg") is not None]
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
                latency_ms_median=s.get("latency_ms_median"), latency_ms_std=s.get("latency_ms_std"),
                flagged=_flagged(d), date=d.get("date", ""), cpu=d.get("environment", {}).get("cpu"),
                content_sha256=d["entry"].get("content_sha256", ""), release=g[1],
                release_ok=release_key(d["dataset"])[1], board=d["entry"]["board"],
                **dict(zip(("training_seeds", "seeds_qad_mean_deg", "seeds_qad_sd_deg"), _seed_spread(d),
                           strict=True)),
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
time what it did not run). Rows are ranked only within one dataset release (name, generator version, scale,
seed, hardware variant: the same on every machine; content hashes differ between CPUs in last bits only and
are kept as provenance). Reference rows are the committed board; rows marked *local* are your own runs and
submissions (data home). Duplicates: one row per estimator, version and board; the latest entry date wins.
† trained or tuned on the evaluated split. Every score was computed by the suite from predictions
(`imubench submit`), never taken from a submitter.
"""


def md_cell(text: Any) -> str:
    """``text`` safe inside one Markdown table cell: no line breaks or control characters, ``|`` and the
    characters Markdown or HTML would interpret escaped. Every cell the renderers emit goes through it."""
    t = re.sub(r"[\x00-\x1f\x7f]+", " ", str(text))
    t = t.replace("\\", "\\\\").replace("|", "\\|").replace("`", "\\`")
    return t.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def _group_title(r: Row) -> str:
    head = f"## {md_cell(r.dataset)} · release `{md_cell(r.release)}` · split {md_cell(r.split)} ({r.n_trials} trials)"
    if not r.release_ok:
        head += (f"\n\n**Not ranked with its release:** the dataset file (sha256 `{r.dataset_sha256[:12]}`) does "
                 "not match the release fingerprint (`imubench datasets --verify`).")
    return head


def _label(r: Row) -> str:
    return md_cell(r.name) + (" †" if r.flagged else "") + (" *(local)*" if r.board == LOCAL else "")


def _md_rows(rows: list[Row]) -> list[list[str]]:
    return [["—" if r.rank is None else str(r.rank), _label(r), md_cell(r.version), md_cell(r.family),
             f"{_f(r.qad_mean_deg)} ± {_f(r.qad_std_deg)}", _f(r.heading_rmse_deg), _f(r.inclination_rmse_deg),
             _f(r.pos_mean_cm),
             "—" if r.latency_ms_median is None else f"{_f(r.latency_ms_median, 4)} ± {_f(r.latency_ms_std, 4)}",
             _seeds_cell(r), md_cell(r.kind), md_cell(r.board)] for r in rows]  # fmt: skip


MD_HEADERS = ["rank", "estimator", "version", "family", "QAD (°) mean ± std", "heading RMSE (°)",
              "inclination RMSE (°)", "position (cm)", "latency (ms)", "training seeds: test QAD (°) mean ± sd",
              "source", "board"]  # fmt: skip


def format_table(rows: list[Row]) -> str:
    """Markdown tables, one per dataset group (the printed form), without the page header."""
    from tabulate import tabulate

    if not rows:
        return "(no leaderboard entries)"
    parts = []
    groups: dict[tuple[str, ...], list[Row]] = {}
    for r in rows:
        groups.setdefault((r.dataset, r.release, r.split, r.split_sha256), []).append(r)
    for g in groups.values():  # rows are already in deterministic group order
        parts.append(_group_title(g[0]) + "\n\n" + tabulate(_md_rows(g), headers=MD_HEADERS, tablefmt="github",
                                                          disable_numparse=True))  # fmt: skip
    return "\n\n".join(parts)


def overview_key(r: Row) -> tuple[str, ...]:
    """The overview line a row belongs to: ``(name, version, board)`` (reference and local rows apart)."""
    return (r.name, r.version, r.board)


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
    groups: dict[tuple[str, ...], dict[tuple[str, str, str], Row]] = {}
    for r in rows:
        key = (r.dataset, r.release, r.split, r.split_sha256)
        groups.setdefault(key, {})[overview_key(r)] = r
    names = overview_order(rows)
    headers = ["estimator"]
    for (ds, rel, split, _) in groups:
        headers += [f"{md_cell(ds)} `{md_cell(rel.split('@', 1)[-1])}` {md_cell(split)}: QAD (°)", "time (ms)"]
    table = []
    for n in names:
        line = [md_cell(n[0]) + ("" if n[1] in ("", "0") else f" {md_cell(n[1])}")
                + (" *(local)*" if n[2] == LOCAL else "")]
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
                directory: str | os.PathLike[str] | None = None, reference: bool = True,
                local: bool = True) -> str:  # fmt: skip
    """The rendered leaderboard, reference and local rows together (optionally for some dataset names)."""
    names = [dataset] if isinstance(dataset, str) else dataset
    text = render(load_rows(directory, names, reference=reference, local=local), fmt)
    if fmt != "md":
        return text
    return _with_sections(text, [(p, b) for p, b in _boards(directory, reference) if b != LOCAL or local], names)


def _with_sections(text: str, boards: list[tuple[Path, str]], datasets: list[str] | None = None) -> str:
    """The markdown page plus the study sections stored beside the entries (robustness)."""
    from imubench.leaderboard.sections import robustness_markdown

    extra = robustness_markdown(boards, datasets)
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


def _write_markdown_locked(lb: Path) -> Path:
    # The reference board's page shows only its own entries; a local board's page shows both boards. The reference
    # page also names the registered baselines it has no row for (and why), so a missing row is never silent.
    ref = reference_dir()
    only_ref = ref is not None and ref.resolve() == lb.resolve()
    boards = [(lb, REFERENCE)] if only_ref else _boards(lb, True)
    rows = load_rows(lb, reference=not only_ref)
    text = _with_sections(render(rows, "md"), boards)
    absent = absent_baselines_markdown(rows) if only_ref else ""
    if absent:
        text = text.rstrip("\n") + "\n\n" + absent + "\n"
    return atomic_write_text(lb / "LEADERBOARD.md", text)


def write_markdown(directory: str | os.PathLike[str] | None = None) -> Path:
    """Render ``<leaderboard>/LEADERBOARD.md`` atomically (the local board by default); returns its path."""
    lb = leaderboard_dir(directory)
    with _lock(lb):
        return _write_markdown_locked(lb)
