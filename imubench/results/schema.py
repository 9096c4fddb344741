"""Result files: the versioned JSON schema, its validator and the :class:`Result` they hold.

``validate_result`` lists every problem of a result dict at once; :class:`Result` is exactly the JSON
(``to_dict``), written atomically.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from imubench._version import __version__
from imubench.errors import MissingFileError, ProblemsError
from imubench.io import atomic_write_json
from imubench.results.identity import CONVENTION, dataset_record, jsonable, split_record
from imubench.sysinfo import environment

SCHEMA_VERSION = 1


class ResultSchemaError(ProblemsError):
    """A result file does not follow the schema; ``problems`` lists every problem."""

    def __init__(self, problems: list[str] | str, source: str = "result", headline: str = ""):
        self.headline_text = headline
        super().__init__([problems] if isinstance(problems, str) else problems, source)

    def format(self) -> str:
        if self.headline_text:
            return f"{self.source}: {self.headline_text}:\n" + "\n".join(f"  - {p}" for p in self.problems)
        return super().format()


# ----------------------------------------------------------------------------------------------------
# Result files
# ----------------------------------------------------------------------------------------------------

_NUM = (int, float)
_OPT_NUM = (int, float, type(None))
_SCHEMA: dict[str, Any] = {
    "schema_version": int, "suite_version": str, "date": str, "wall_s": _OPT_NUM,
    "dataset": {"name": str, "version": str, "sha256": str, "scale": _OPT_NUM},
    "split": {"name": str, "trials_sha256": str, "n_trials": int},
    "estimator": {"name": str, "version": str, "family": str, "params": dict, "trained_on": [str]},
    "summary": {"qad_mean_deg": _OPT_NUM, "qad_std_deg": _OPT_NUM, "qad_rmse_deg": _OPT_NUM,
                "heading_rmse_deg": _OPT_NUM, "inclination_rmse_deg": _OPT_NUM,
                "latency_ms_median": _OPT_NUM, "latency_ms_std": _OPT_NUM},
    "per_trial": [{"trial": str, "qad_mean_deg": _OPT_NUM, "rmse_total_deg": _OPT_NUM,
                   "rmse_heading_deg": _OPT_NUM, "rmse_inclination_deg": _OPT_NUM}],
    "per_segment": [{"segment": str}],
    "environment": {"python": str, "numpy": (str, type(None)), "torch": (str, type(None)),
                    "cpu": (str, type(None)), "gpu": (str, type(None)),
                    "git_commit": (str, type(None)), "git_dirty": (bool, type(None))},
    "seeds": dict, "provenance": dict,
}  # fmt: skip


def _check(value: Any, spec: Any, where: str, problems: list[str]) -> None:
    if isinstance(spec, dict):
        if not isinstance(value, dict):
            problems.append(f"{where}: expected an object, got {type(value).__name__}")
            return
        for key, sub in spec.items():
            if key not in value:
                problems.append(f"{where}.{key}: missing")
            else:
                _check(value[key], sub, f"{where}.{key}", problems)
    elif isinstance(spec, list):
        if not isinstance(value, list):
            problems.append(f"{where}: expected a list, got {type(value).__name__}")
            return
        for i, item in enumerate(value):
            _check(item, spec[0], f"{where}[{i}]", problems)
    else:
        types = spec if isinstance(spec, tuple) else (spec,)
        ok = isinstance(value, types) and not (isinstance(value, bool) and bool not in types)
        if not ok:
            want = " or ".join("null" if t is type(None) else t.__name__ for t in types)
            problems.append(f"{where}: expected {want}, got {type(value).__name__} {value!r:.40}")


def seeds_problems(rec: Any, where: str = "seeds") -> list[str]:
    """Every problem of a training-seeds record (empty when valid): ``{"n": k, "test_qad_mean_deg": [k finite
    numbers >= 0, degrees], "val_qad_mean_deg": [k such numbers], "shipped": a seed}``, optionally ``"seeds"``
    (the k seed values, distinct integers; ``shipped`` must be one of them) and ``"selected_on"`` (``"val"``:
    a shipped seed chosen on test is refused)."""
    if not isinstance(rec, dict):
        return [f"{where}: expected an object, got {type(rec).__name__}"]
    problems = []
    known = {"n", "seeds", "test_qad_mean_deg", "val_qad_mean_deg", "shipped", "selected_on"}
    problems += [
        f"{where}.{k}: unknown key; expected some of {sorted(known)}" for k in sorted(set(rec) - known, key=str)
    ]
    n = rec.get("n")
    if not isinstance(n, int) or isinstance(n, bool) or not 1 <= n <= 1000:
        problems.append(f"{where}.n: expected the number of training seeds (an integer 1-1000), got {n!r:.40}")
        n = None
    for key in ("test_qad_mean_deg", "val_qad_mean_deg"):
        values = rec.get(key)
        if not isinstance(values, list) or not all(isinstance(v, int | float) and not isinstance(v, bool)
                                                   and math.isfinite(v) and v >= 0 for v in values):  # fmt: skip
            problems.append(f"{where}.{key}: expected a list of finite QAD values >= 0 in degrees, one per seed, "
                            f"got {values!r:.60}")  # fmt: skip
        elif n is not None and len(values) != n:
            problems.append(f"{where}.{key}: has {len(values)} values for n = {n} seeds")
    seeds = rec.get("seeds")
    if seeds is not None and (not isinstance(seeds, list) or not all(isinstance(k, int) and not isinstance(k, bool)
                                                                    for k in seeds)
                              or len(set(seeds)) != len(seeds) or (n is not None and len(seeds) != n)):  # fmt: skip
        problems.append(f"{where}.seeds: expected {n if n is not None else 'n'} distinct integer seeds, "
                        f"got {seeds!r:.60}")  # fmt: skip
        seeds = None
    shipped = rec.get("shipped")
    if not isinstance(shipped, int) or isinstance(shipped, bool):
        problems.append(
            f"{where}.shipped: expected the seed whose weights are shipped (an integer), got {shipped!r:.40}"
        )
    elif isinstance(seeds, list) and shipped not in seeds:
        problems.append(f"{where}.shipped: seed {shipped} is not one of the trained seeds {seeds}")
    if rec.get("selected_on", "val") != "val":
        problems.append(f"{where}.selected_on: the shipped seed must be chosen on the validation split ('val'), "
                        f"got {rec.get('selected_on')!r:.40}")  # fmt: skip
    return problems


def extra_training_problems(rec: Any, where: str = "extra_training") -> list[str]:
    """Every problem of an extra-training-data record (empty when valid): ``{"seeds": [distinct dataset seeds
    whose train split was added, none of them a fresh-subject seed], "n_subjects": training subjects added (an
    integer >= 1), "base_subjects": those of the fixed train split (an integer >= 0)}``, optionally ``"n_trials"``."""
    from imubench.data.release import FRESH_SEEDS

    if not isinstance(rec, dict):
        return [f"{where}: expected an object, got {type(rec).__name__}"]
    known = {"seeds", "n_subjects", "base_subjects", "n_trials"}
    problems = [f"{where}.{k}: unknown key; expected some of {sorted(known)}"
                for k in sorted(set(rec) - known, key=str)]  # fmt: skip
    seeds = rec.get("seeds")
    if not isinstance(seeds, list) or not seeds or len(set(map(repr, seeds))) != len(seeds) or not all(
            isinstance(k, int) and not isinstance(k, bool) and k >= 0 for k in seeds):  # fmt: skip
        problems.append(f"{where}.seeds: expected a non-empty list of distinct dataset seeds, got {seeds!r:.60}")
    elif fresh := sorted(set(seeds) & set(FRESH_SEEDS)):
        problems.append(f"{where}.seeds: {fresh} are fresh-subject seeds (evaluation only); training on them is "
                        "refused")  # fmt: skip
    for key, low in (("n_subjects", 1), ("base_subjects", 0), ("n_trials", 1)):
        v = rec.get(key)
        if (key in rec or key != "n_trials") and (not isinstance(v, int) or isinstance(v, bool) or v < low):
            problems.append(f"{where}.{key}: expected an integer >= {low}, got {v!r:.40}")
    return problems


def validate_result(d: Any, source: str = "result") -> None:
    """Raise :class:`ResultSchemaError` listing every schema problem of a result dict."""
    problems: list[str] = []
    if isinstance(d, dict) and isinstance(d.get("schema_version"), int) and d["schema_version"] != SCHEMA_VERSION:
        newer = d["schema_version"] > SCHEMA_VERSION
        hint = "written by a newer imubench; upgrade" if newer else "re-run the evaluation with this imubench"
        raise ResultSchemaError(f"schema_version {d['schema_version']} is not supported "
                                f"(expected {SCHEMA_VERSION}; {hint})", source)  # fmt: skip
    _check(d, _SCHEMA, "result", problems)
    training = (
        d.get("provenance", {}).get("training")
        if isinstance(d, dict) and isinstance(d.get("provenance"), dict)
        else None
    )
    if isinstance(training, dict) and training.get("seeds") is not None:
        problems += seeds_problems(training["seeds"], "result.provenance.training.seeds")
    if isinstance(training, dict) and training.get("extra_training") is not None:
        problems += extra_training_problems(training["extra_training"], "result.provenance.training.extra_training")
    if problems:
        raise ResultSchemaError(problems, source, f"not a valid imubench result (schema {SCHEMA_VERSION})")


@dataclass
class Result:
    """One estimator on one dataset split: identity, metrics (degrees) and the environment that produced it.

    ``to_dict()`` is exactly the result JSON (schema :data:`SCHEMA_VERSION`).
    """

    dataset: dict[str, Any]
    split: dict[str, Any]
    estimator: dict[str, Any]
    summary: dict[str, Any]
    per_trial: list[dict[str, Any]]
    per_segment: list[dict[str, Any]]
    environment: dict[str, Any]
    date: str
    wall_s: float | None = None
    seeds: dict[str, Any] = field(default_factory=dict)
    provenance: dict[str, Any] = field(default_factory=dict)
    timing: dict[str, Any] = field(default_factory=dict)
    files: dict[str, Any] = field(default_factory=dict)
    #: Position error (cm) per non-root keypoint; empty for a segment set without a kinematic model.
    per_keypoint: list[dict[str, Any]] = field(default_factory=list)
    #: Joint-angle error (degrees) per parent→child joint of the kinematic tree; empty without a tree.
    per_joint: list[dict[str, Any]] = field(default_factory=list)
    conventions: dict[str, Any] = field(default_factory=lambda: dict(CONVENTION))
    suite_version: str = __version__
    schema_version: int = SCHEMA_VERSION

    @property
    def name(self) -> str:
        return str(self.estimator["name"])

    @property
    def qad_mean_deg(self) -> float:
        return float("nan") if self.summary.get("qad_mean_deg") is None else float(self.summary["qad_mean_deg"])

    @property
    def qad_std_deg(self) -> float:
        return float("nan") if self.summary.get("qad_std_deg") is None else float(self.summary["qad_std_deg"])

    def to_dict(self) -> dict[str, Any]:
        """The result JSON as a dict (NaN written as null)."""
        return jsonable(asdict(self))

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=True)

    @classmethod
    def from_scores(
        cls,
        scores: Mapping[str, Any],
        dataset: Any,
        split: str,
        *,
        estimator: dict[str, Any],
        summary: dict[str, Any],
        wall_s: float | None,
        seeds: dict[str, Any],
        provenance: dict[str, Any],
        timing: dict[str, Any] | None = None,
    ) -> Result:
        """The result of ``scores`` (:func:`imubench.scoring.score_predictions` on ``split`` of ``dataset``) with
        ``summary`` added to the scored summary, this machine's environment and the current time: the one place
        ``evaluate`` and ``submit`` build a Result."""
        return cls(
            dataset=dataset_record(dataset),
            split=split_record(dataset, split),
            estimator=estimator,
            summary={**scores["summary"], **summary},
            per_trial=scores["per_trial"],
            per_segment=scores["per_segment"],
            per_keypoint=scores["per_keypoint"],
            per_joint=scores.get("per_joint", []),
            environment=environment(),
            date=datetime.now(UTC).isoformat(timespec="seconds"),
            wall_s=wall_s,
            seeds=seeds,
            provenance=provenance,
            timing={} if timing is None else timing,
        )

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], source: str = "result") -> Result:
        """Validate ``d`` against the schema and build a Result (unknown keys are ignored)."""
        validate_result(dict(d), source)
        names = set(cls.__dataclass_fields__)
        return cls(**{k: v for k, v in d.items() if k in names})

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the result JSON atomically."""
        return atomic_write_json(path, self.to_dict())

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Result:
        """Read and validate a result JSON file."""
        p = Path(path)
        try:
            d = json.loads(p.read_text())
        except FileNotFoundError:
            raise MissingFileError(f"result file not found: {p}") from None
        except (OSError, UnicodeDecodeError) as err:
            raise ResultSchemaError(f"cannot be read ({err})", str(p)) from err
        except json.JSONDecodeError as err:
            raise ResultSchemaError(f"not valid JSON ({err})", str(p)) from err
        return cls.from_dict(d, source=str(p))
