"""Result files: the versioned JSON schema, its validator and the :class:`Result` they hold.

``validate_result`` lists every problem of a result dict at once; :class:`Result` is exactly the JSON
(``to_dict``), written atomically.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from imubench._version import __version__
from imubench.errors import MissingFileError, ProblemsError
from imubench.io import atomic_write_json
from imubench.results.identity import CONVENTION, jsonable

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


def validate_result(d: Any, source: str = "result") -> None:
    """Raise :class:`ResultSchemaError` listing every schema problem of a result dict."""
    problems: list[str] = []
    if isinstance(d, dict) and isinstance(d.get("schema_version"), int) and d["schema_version"] != SCHEMA_VERSION:
        newer = d["schema_version"] > SCHEMA_VERSION
        hint = "written by a newer imubench; upgrade" if newer else "re-run the evaluation with this imubench"
        raise ResultSchemaError(f"schema_version {d['schema_version']} is not supported "
                                f"(expected {SCHEMA_VERSION}; {hint})", source)  # fmt: skip
    _check(d, _SCHEMA, "result", problems)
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
