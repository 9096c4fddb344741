"""Honest submission: a predictions file plus metadata, checked (trial set, shapes, finiteness, dataset hash,
metadata) and scored by the suite itself, then written as a local entry (:func:`submit`).

Scores are never taken from the submitter. Latency is the one figure predictions cannot carry: a file that
``imubench evaluate`` wrote keeps the latency that evaluate measured (read from its result file, matched by the
predictions' hash and the dataset's, and named in the entry's provenance); other files have none. The same
predictions are one row: submitting them again under another name or version is refused.
"""

from __future__ import annotations

import json
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from imubench.io import atomic_write_json
from imubench.leaderboard.render import write_markdown_locked
from imubench.leaderboard.store import (
    NAME_RE,
    SubmissionError,
    board_lock,
    conflict_message,
    content_sha256,
    entry_dict,
    entry_path,
    leaderboard_dir,
    read_entry,
)
from imubench.paths import safe_name
from imubench.results import (
    PredictionsError,
    Result,
    extra_training_problems,
    read_predictions,
    score_predictions,
    seeds_problems,
    split_sha256,
)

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
    if "extra_training" in meta:
        problems += extra_training_problems(meta["extra_training"], "metadata 'extra_training'")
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
        if not NAME_RE.match(str(k)):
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


#: The version an entry gets when neither ``version=`` nor the metadata's ``"version"`` gives one (stated in
#: :attr:`SubmitOutcome.notes`).
DEFAULT_VERSION = "0"


@dataclass
class SubmitOutcome:
    """What :func:`submit` did: the entry path, the suite-computed result, whether the entry is new, and notes
    on what was assumed or carried over (the default version, the latency of the evaluate run)."""

    path: Path
    result: Result
    created: bool
    notes: list[str] = field(default_factory=list)


def submit(predictions_path: str | os.PathLike[str], name: str, meta: dict[str, Any] | str | None = None,
           directory: str | os.PathLike[str] | None = None, dataset: Any = None,
           render: bool = True, version: str | None = None) -> SubmitOutcome:  # fmt: skip
    """Score a predictions file with the suite's own scorer and add it to the leaderboard atomically.

    ``meta`` (dict or JSON file): ``version``, ``family``, ``trained_on``, ``tuned_on``, ``params``,
    ``description``, ``reference``, ``authors``, ``url``, ``seeds`` (a learned model's spread over training
    seeds, in the form :func:`imubench.results.schema.seeds_problems` checks; shown beside the row).
    ``version`` (or the metadata's ``"version"``; both given must agree) names the entry's version; without
    either it is :data:`DEFAULT_VERSION`, and ``notes`` says so.
    ``dataset`` overrides the catalog lookup of the dataset named in the file (its hash is still checked).
    Predictions that ``imubench evaluate`` wrote keep the latency it measured (:func:`evaluate_timing`).
    Raises :class:`SubmissionError` listing every problem; then nothing is written. Submitting identical
    content again is a no-op; the same predictions under another name or version are refused.
    """
    notes: list[str] = []
    if isinstance(meta, dict) and version is not None and "version" in meta and str(meta["version"]) != version:
        raise SubmissionError([f"version {version!r} and the metadata's version {meta['version']!r} differ; "
                               "give one"])  # fmt: skip
    m, ds, preds, scores, lb = _check_submission(predictions_path, name, meta, directory, dataset, version)
    if version is not None:
        m = {**m, "version": version}
    elif "version" not in m:
        notes.append(f'no version given (--version V, or "version" in --meta): recorded as {DEFAULT_VERSION!r}')
    timing = evaluate_timing(predictions_path, preds.sha256, ds)
    result = _submission_result(predictions_path, name, m, ds, preds, scores, timing)
    if timing is not None:
        notes.append(f"latency {timing['summary']['latency_ms_median']} ms (median) as measured by imubench evaluate "
                     f"({timing['result_file']})")  # fmt: skip
    outcome = _write_submission(result, name, m, lb, render)
    if not outcome.created:  # the entry there is identical in content and keeps the latency it has
        notes = [n for n in notes if not n.startswith("latency ")]
    outcome.notes = notes
    return outcome


def evaluate_timing(predictions_path: str | os.PathLike[str], predictions_sha: str,
                    ds: Any) -> dict[str, Any] | None:  # fmt: skip
    """The latency ``imubench evaluate`` measured for these predictions: ``{summary, timing, result_file, date}``
    from the result file beside them (``<stem>.json``) or in the results folder of the dataset, whose recorded
    predictions hash and dataset hash equal these; None when no such result exists (a hand-written file)."""
    from imubench.paths import results_dir

    path = Path(predictions_path)
    stem = path.name.removesuffix(".h5").removesuffix(".predictions")
    seen: set[Path] = set()
    candidates = [path.with_name(stem + ".json")]
    folder = results_dir() / str(getattr(ds, "name", ""))
    if folder.is_dir():  # the results of this dataset, should the predictions have been moved
        candidates += sorted(folder.glob("*.json"))
    for cand in candidates:
        if cand in seen or not cand.is_file():
            continue
        seen.add(cand)
        d = read_entry(cand)
        if not d or (d.get("provenance") or {}).get("predictions_sha256") != predictions_sha:
            continue
        if (d.get("dataset") or {}).get("sha256") != getattr(ds, "sha256", None):
            continue
        summ, tim = d.get("summary") or {}, d.get("timing") or {}
        if not isinstance(summ.get("latency_ms_median"), int | float):
            continue
        return {"summary": {k: v for k, v in summ.items() if k.startswith("latency_ms_")},
                "timing": {k: v for k, v in tim.items() if k.startswith("latency_")},
                "result_file": cand.name, "date": d.get("date")}  # fmt: skip
    return None


def _check_submission(predictions_path: str | os.PathLike[str], name: str, meta: Any,
                      directory: str | os.PathLike[str] | None, dataset: Any, version_arg: str | None = None,
                      ) -> tuple[dict[str, Any], Any, Any, dict[str, Any], Path]:  # fmt: skip
    """Phase 1 of :func:`submit`: the metadata, the dataset, the predictions, their scores and the board, or a
    :class:`SubmissionError` listing every problem found (name, metadata, file, scores, a conflicting entry)."""
    problems: list[str] = []
    if not isinstance(name, str) or not NAME_RE.match(name):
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
    version = version_arg if version_arg is not None else str(m.get("version", DEFAULT_VERSION))
    if version_arg is not None and (p := _text_problem("version", version_arg, 40)):
        problems.append(p.replace("metadata 'version'", "--version"))
    scores = None
    if ds is not None:
        try:
            scores = score_predictions(preds, ds, preds.split.get("name"))
        except PredictionsError as err:
            problems += err.problems
    lb = leaderboard_dir(directory)
    if ds is not None and isinstance(name, str) and NAME_RE.match(name):
        # Check the name now too, so a rejection lists this problem with all the others.
        probe = {"dataset": {"name": ds.name, "version": ds.version, "sha256": ds.sha256},
                 "split": {"trials_sha256": split_sha256(ds.split(preds.split.get("name", "test")))
                           if preds.split.get("name", "test") in ds.splits else ""},
                 "estimator": {"name": name, "version": version, "params": m.get("params", {})},
                 "provenance": {"predictions_sha256": preds.sha256 if scores is not None else None}}  # fmt: skip
        path = entry_path(lb, probe["dataset"], name, version)
        old = read_entry(path) if path.exists() else None
        # Predictions that cannot be scored never equal an existing (scored) entry: no need to hash them.
        if path.exists() and (
            old is None or scores is None or old.get("entry", {}).get("content_sha256") != content_sha256(probe)
        ):
            problems.append(conflict_message(path, probe))
        if scores is not None:
            problems += _duplicate_problems(lb, ds, preds.sha256, name, version)
    if problems or scores is None:
        raise SubmissionError(problems or ["predictions could not be scored"])
    return m, ds, preds, scores, lb


def _duplicate_problems(lb: Path, ds: Any, predictions_sha: str, name: str, version: str) -> list[str]:
    """A problem for each entry of the board that already holds these predictions on this dataset under another
    name or version (one set of predictions is one row)."""
    group = lb / "entries" / safe_name(ds.name)
    out = []
    for path in sorted(group.glob("*/*.json")) if group.is_dir() else []:
        d = read_entry(path)
        if not d or (d.get("provenance") or {}).get("predictions_sha256") != predictions_sha:
            continue
        e = d.get("estimator") or {}
        if (e.get("name"), str(e.get("version"))) == (name, version):
            continue  # the same entry again: the conflict check above decides
        out.append(f"these predictions are already on the board as {e.get('name')!r} version "
                   f"{e.get('version')!r} ({path.relative_to(lb)}); one set of predictions is one row: submit "
                   "new predictions, or remove that entry first")  # fmt: skip
    return out


def _submission_result(predictions_path: str | os.PathLike[str], name: str, m: dict[str, Any], ds: Any, preds: Any,
                       scores: dict[str, Any], timing: dict[str, Any] | None = None) -> Result:  # fmt: skip
    """Phase 2 of :func:`submit`: the :class:`~imubench.results.Result` of the scored predictions (with the
    latency ``imubench evaluate`` measured for them, when ``timing`` has it)."""
    version = str(m.get("version", DEFAULT_VERSION))
    split = preds.split.get("name", "test")
    trained, tuned = list(m.get("trained_on", [])), list(m.get("tuned_on", []))
    result = Result.from_scores(
        scores, ds, split,
        estimator={"name": name, "version": version, "family": m.get("family", "user"),
                   "params": m.get("params", {}), "trained_on": trained, "tuned_on": tuned,
                   "reference": m.get("reference", ""), "target": "submission"},
        summary={"latency_ms_median": None, "latency_ms_std": None, **(timing["summary"] if timing else {})},
        wall_s=None, timing=dict(timing["timing"]) if timing else None,
        seeds={"dataset": getattr(ds, "seed", None)},
        provenance={"trained_on": trained, "tuned_on": tuned, "weights_sha256": m.get("weights_sha256"),
                    "predictions_sha256": preds.sha256, "predictions_file": Path(predictions_path).name,
                    "scored_by": "imubench.scoring.score_predictions", "submitted_estimator": preds.estimator,
                    "training": {k: m[k] for k in ("seeds", "extra_training") if k in m} or None,
                    "latency": None if timing is None else {"measured_by": "imubench evaluate",
                                                            "result_file": timing["result_file"],
                                                            "date": timing["date"]}},
    )  # fmt: skip
    return result


def _write_submission(result: Result, name: str, m: dict[str, Any], lb: Path, render: bool) -> SubmitOutcome:
    """Phase 3 of :func:`submit`: the entry, written under the board's lock (identical content: a no-op)."""
    d = entry_dict(result, "submission", m)
    path = entry_path(lb, d["dataset"], name, str(m.get("version", DEFAULT_VERSION)))
    with board_lock(lb):
        existed = path.exists()
        old = read_entry(path) if existed else None
        if existed and (old is None or old.get("entry", {}).get("content_sha256") != d["entry"]["content_sha256"]):
            raise SubmissionError([conflict_message(path, d)])
        if not existed:
            atomic_write_json(path, d)
        if render:
            write_markdown_locked(lb)
    return SubmitOutcome(path, result, created=not existed)
