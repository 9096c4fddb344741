"""The trivial learned baseline a filter-hybrid network has to beat: a filter times one constant rotation per segment.

``madgwick-marg-const`` and ``madgwick-imu-const`` run Madgwick's filter and return ``q_filter ⊗ c_s``, one fixed
rotation ``c_s`` per segment fitted on the training split. No network, no state beyond the filter's.

Which side: the correction multiplies on the right, in the *segment* frame. The systematic errors it can remove are
fixed rotations between the sensor and the segment that the sensor-to-segment calibration leaves (a subject's
N-pose posture differs from the ideal one the static calibration assumes; the heading part of a mounting error is
invisible to a gravity-only calibration): ``q_ref = q_sensor ⊗ m⁻¹`` with ``m`` fixed in the segment, so the
error ``e = q_filter⁻¹ ⊗ q_ref`` is constant where the filter tracks the sensor. A world-frame (left) offset
would be a heading or tilt offset of the world itself, which the filter re-estimates from gravity and the field;
:func:`fit` can fit it too (``side="world"``) for comparison.

What is fitted: per segment, the rotation ``c`` minimising the *mean angle* between ``q_filter ⊗ c`` and the
reference over the training samples, i.e. the geodesic median of the error rotations ``e_i`` (QAD is bi-invariant:
``QAD(q_f ⊗ c, q_ref) = angle(c⁻¹ ⊗ e)``), so it minimises exactly the score the board reports (the pooled mean
QAD). It starts from the chordal mean (the principal eigenvector of ``Σ e eᵀ``) and takes Weiszfeld steps on
SO(3). Every ``stride``-th sample is used (neighbouring samples carry the same offset).

Fitted constants are small JSON files, ``baselines/corrections/<estimator>/<dataset>.json``, with provenance; the
estimator picks the file of the dataset it is reset on, or ``corrections=PATH``. Refit with
``python -m baselines.cff.refit synth-mtwawinda synth-ergowear``.

Quaternions are ``(w, x, y, z)``, segment -> NWU world.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from baselines.filters.madgwick import MadgwickBase, MadgwickIMU, MadgwickMARG
from imubench import rotations as rot
from imubench.errors import InputError
from imubench.estimators import BaseEstimator, TrialSpec, register_estimator

CORRECTIONS = Path(__file__).resolve().parent.parent / "corrections"
SCHEMA = "imubench.corrections/1"
SIDES = ("body", "world")


class CorrectionsError(InputError):
    """A corrections file is missing, malformed, or fitted for other segments or another dataset (a user error)."""


def corrections_path(estimator: str, dataset: str) -> Path:
    """Where the shipped corrections of ``estimator`` fitted on ``dataset`` live."""
    return CORRECTIONS / estimator / f"{dataset}.json"


def shipped(estimator: str) -> list[str]:
    """Datasets with shipped corrections for ``estimator``."""
    return sorted(p.stem for p in (CORRECTIONS / estimator).glob("*.json"))


def read_corrections(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The content of a corrections file, checked for its schema and shape; ``CorrectionsError`` otherwise."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise CorrectionsError(f"corrections file {path} does not exist") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise CorrectionsError(f"cannot read corrections file {path}: {err}") from None
    if not isinstance(doc, dict) or doc.get("schema") != SCHEMA:
        raise CorrectionsError(f"{path} is not an imubench corrections file (schema {SCHEMA!r})")
    c = np.asarray(doc.get("corrections"), dtype=np.float64)
    segs = doc.get("segments")
    if not isinstance(segs, list) or c.shape != (len(segs), 4) or not np.all(np.isfinite(c)):
        raise CorrectionsError(f"{path}: 'corrections' must be one finite (w, x, y, z) per segment of 'segments'")
    if doc.get("side") not in SIDES:
        raise CorrectionsError(f"{path}: 'side' must be one of {SIDES}, got {doc.get('side')!r}")
    return doc


def apply(q: NDArray[Any], c: NDArray[Any], side: str) -> NDArray[np.float64]:
    """``q ⊗ c`` (``side="body"``) or ``c ⊗ q`` (``"world"``); ``q`` ``(..., S, 4)``, ``c`` ``(S, 4)``."""
    return rot.multiply(q, c) if side == "body" else rot.multiply(c, q)


class _ConstCorrected(BaseEstimator):
    """A Madgwick filter whose output is multiplied by one fitted constant rotation per segment."""

    name: ClassVar[str] = ""
    filter_cls: ClassVar[type[MadgwickBase]] = MadgwickMARG

    def __init__(self, corrections: str | None = None, allow_other_dataset: bool = False) -> None:
        self.corrections = corrections
        self.allow_other_dataset = allow_other_dataset

    def has_weights_for(self, dataset: str) -> bool:
        """Whether this estimator can run on ``dataset`` (given or shipped corrections): run-baselines asks."""
        return self.corrections is not None or corrections_path(self.name, dataset).is_file()

    def _load(self, spec: TrialSpec) -> dict[str, Any]:
        if self.corrections is not None:
            path = Path(os.fspath(self.corrections)).expanduser()
        else:
            path = corrections_path(self.name, spec.dataset)
            if not path.is_file():
                raise CorrectionsError(
                    f"{self.name}: no fitted corrections for dataset {spec.dataset!r} (shipped: "
                    f"{shipped(self.name) or 'none'}); fit them with `python -m baselines.cff.refit "
                    f"{spec.dataset or 'DATASET'} --estimator {self.name}` and pass corrections=PATH"
                )
        doc = read_corrections(path)
        fitted_on = doc.get("dataset", {}).get("name")
        if doc.get("estimator") != self.name:
            raise CorrectionsError(f"{path} holds corrections of {doc.get('estimator')!r}, not {self.name!r}")
        if tuple(doc["segments"]) != tuple(spec.segments):
            raise CorrectionsError(f"{self.name}: {path} was fitted on the segments {doc['segments']} of "
                                   f"{fitted_on!r}, but this trial has {list(spec.segments)}")  # fmt: skip
        if spec.dataset and fitted_on != spec.dataset and not self.allow_other_dataset:
            raise CorrectionsError(f"{self.name}: {path} was fitted on {fitted_on!r}, not {spec.dataset!r}; fit "
                                   "corrections for it, or pass allow_other_dataset=True to apply them "
                                   "anyway")  # fmt: skip
        return doc

    def reset(self, spec: TrialSpec) -> None:
        """Load the corrections for ``spec.dataset`` (or ``corrections``) and reset the filter."""
        super().reset(spec)
        doc = self._load(spec)
        self._c = rot.normalize(np.asarray(doc["corrections"], dtype=np.float64))
        self._side = str(doc["side"])
        self._filter = self.filter_cls(**doc["filter"]["params"])
        self._filter.reset(spec)

    def _need_reset(self) -> None:
        if getattr(self, "_filter", None) is None:
            raise RuntimeError(f"{type(self).__name__}: call reset(spec) before step() or estimate()")

    def step(self, acc: Any, gyr: Any, mag: Any, dt: float) -> NDArray[np.float64]:
        """One sample for all segments: ``(S, 3)`` acc g, gyr rad/s, mag normalised, ``dt`` s -> ``(S, 4)``."""
        self._need_reset()
        return apply(self._filter.step(acc, gyr, mag, dt), self._c, self._side)

    def estimate(self, acc: Any, gyr: Any, mag: Any, dt: Any) -> NDArray[np.float64]:
        """Whole trial ``(T, S, 3)``, ``dt`` float or ``(T,)`` s -> ``(T, S, 4)``; equals stepping."""
        self._need_reset()
        return apply(self._filter.estimate(acc, gyr, mag, dt), self._c, self._side)


def _trained_on(name: str) -> tuple[str, ...]:
    out = []
    for ds in shipped(name):
        try:
            out.append(f"{ds}:{read_corrections(corrections_path(name, ds))['split']['name']}")
        except (CorrectionsError, KeyError, TypeError):
            continue
    return tuple(out)


@register_estimator(
    "madgwick-marg-const",
    version="1.0",
    family="hybrid-cff",
    baseline=True,
    trained_on=_trained_on("madgwick-marg-const"),
    reference="madgwick-marg times one constant rotation per segment fitted on the training split",
)
class MadgwickMARGConst(_ConstCorrected):
    """``madgwick-marg`` (beta 0.041) times one fitted constant rotation per segment (segment frame)."""

    name = "madgwick-marg-const"
    filter_cls = MadgwickMARG


@register_estimator(
    "madgwick-imu-const",
    version="1.0",
    family="hybrid-cff",
    baseline=True,
    trained_on=_trained_on("madgwick-imu-const"),
    reference="madgwick-imu times one constant rotation per segment fitted on the training split",
)
class MadgwickIMUConst(_ConstCorrected):
    """``madgwick-imu`` (beta 0.033) times one fitted constant rotation per segment (segment frame)."""

    name = "madgwick-imu-const"
    filter_cls = MadgwickIMU


ESTIMATORS: dict[str, type[_ConstCorrected]] = {c.name: c for c in (MadgwickMARGConst, MadgwickIMUConst)}


# ----------------------------------------------------------------------------------------------------
# Fitting
# ----------------------------------------------------------------------------------------------------


def error_rotations(q_filter: NDArray[Any], q_ref: NDArray[Any], side: str) -> NDArray[np.float64]:
    """The rotation each sample needs: ``q_f⁻¹ ⊗ q_ref`` (``"body"``) or ``q_ref ⊗ q_f⁻¹`` (``"world"``)."""
    if side == "body":
        return rot.multiply(rot.conjugate(q_filter), q_ref)
    return rot.multiply(q_ref, rot.conjugate(q_filter))


def geodesic_median(e: NDArray[Any], iterations: int = 100, tol: float = 1e-10) -> NDArray[np.float64]:
    """The rotation minimising the mean angle to the unit quaternions ``e`` ``(N, 4)``; ``(4,)``, ``w >= 0``.

    Chordal mean (principal eigenvector of ``Σ e eᵀ``) refined by Weiszfeld steps in the tangent space.
    """
    e = np.asarray(e, dtype=np.float64)
    _, vecs = np.linalg.eigh(e.T @ e)
    c = vecs[:, -1]
    for _ in range(iterations):
        v = rot.to_rotvec(rot.multiply(rot.conjugate(c), e))  # (N, 3), angle in [0, π]
        d = np.linalg.norm(v, axis=-1)
        w = 1.0 / np.maximum(d, 1e-9)  # a sample at the estimate would divide by zero
        delta = (w[:, None] * v).sum(axis=0) / w.sum()
        c = rot.normalize(rot.multiply(c, rot.from_rotvec(delta)))
        if np.linalg.norm(delta) < tol:
            break
    return rot.canonical(c)


def fit(estimator: str, dataset: Any, split: str = "train", side: str = "body", stride: int = 10,
        scale: Any = None, seed: int = 0) -> dict[str, Any]:  # fmt: skip
    """Fit the corrections of ``estimator`` on ``split`` of ``dataset``; the corrections-file content (with provenance).

    The filter runs on every trial of the split exactly as the harness runs it (TRIAD start, the magnetometer
    used); the error rotations of every ``stride``-th valid sample go into a per-segment geodesic median.
    """
    from imubench.data.catalog import load_dataset, open_dataset
    from imubench.estimators import run_trial
    from imubench.metrics import qad
    from imubench.results import dataset_record, split_record
    from imubench.sysinfo import git_info

    if estimator not in ESTIMATORS:
        raise CorrectionsError(f"unknown constant-correction estimator {estimator!r}; known: {sorted(ESTIMATORS)}")
    if side not in SIDES:
        raise CorrectionsError(f"side must be one of {SIDES}, got {side!r}")
    cls = ESTIMATORS[estimator]
    ds = load_dataset(dataset, scale=scale, seed=seed) if isinstance(dataset, str) else open_dataset(dataset)
    params = {"beta": cls.filter_cls().beta}
    n_seg = len(ds.segments)
    errs: list[list[NDArray[np.float64]]] = [[] for _ in range(n_seg)]
    ids = ds.split(split)
    for tid in ids:
        tr = ds.trial(tid)
        spec = TrialSpec(tuple(tr.segments), float(tr.fs), ds.name, True)
        q_f = run_trial(cls.filter_cls(**params), np.asarray(tr.acc, np.float64), np.asarray(tr.gyr, np.float64),
                        np.asarray(tr.mag, np.float64), tr.dt(), spec)  # fmt: skip
        q_ref = np.asarray(tr.quat, np.float64)[::stride]
        q_f = q_f[::stride]
        ok = np.all(np.isfinite(q_ref), axis=-1)
        e = error_rotations(q_f, np.where(ok[..., None], q_ref, 1.0), side)
        for s in range(n_seg):
            errs[s].append(rot.normalize(e[ok[:, s], s]))
    c = np.empty((n_seg, 4))
    before, after, counts = [], [], []
    for s in range(n_seg):
        e = np.concatenate(errs[s])
        c[s] = geodesic_median(e)
        counts.append(len(e))
        before.append(float(np.mean(qad(e, rot.identity((len(e),)), degrees=True))))
        after.append(float(np.mean(qad(e, c[s], degrees=True))))
    n = np.asarray(counts, dtype=np.float64)
    return {
        "schema": SCHEMA,
        "estimator": estimator,
        "filter": {"name": estimator.removesuffix("-const"), "params": params},
        "side": side,
        "segments": list(ds.segments),
        "corrections": c.tolist(),
        "correction_deg": [float(a) for a in np.degrees(np.linalg.norm(rot.to_rotvec(c), axis=-1))],
        "dataset": dataset_record(ds),
        "split": split_record(ds, split),
        "fit": {
            "what": "one constant rotation per segment, the geodesic median of the filter's error rotations",
            "method": "chordal mean, then Weiszfeld steps on SO(3) (minimises the mean QAD)",
            "stride": stride,
            "n_samples_per_segment": counts,
            "train_qad_mean_deg_before": float(np.dot(before, n) / n.sum()),
            "train_qad_mean_deg_after": float(np.dot(after, n) / n.sum()),
        },
        "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        **git_info(),
    }
