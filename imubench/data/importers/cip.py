"""Import a user's copy of the real CIP dataset into ``cip-ergowear`` / ``cip-mtwawinda`` (60 Hz, 9 / 17 segments).

Two routes: the raw CIP tree (``subjectXX/subjectXX_<seq>/subjectXX_<seq>_<rep>/`` with Ergowear ``.txt``
files or MTw CSVs, plus one Xsens MVN ``.xlsx`` of ground truth per trial), or the ``.npz`` written by the
original authors' parser. The raw route runs the pipeline of :mod:`imubench.data.preprocess`, the one the
simulator uses (the steps are listed in :func:`process_raw_trial`).

Splits (version ``imubench.data.splits.SPLITS_VERSION``, subject lists ``SPLITS_V1``): a trial goes to its
subject's split, except that training keeps only ``TRAIN_SEQUENCES`` (task, circuit, sequence, random);
the other trials of training subjects (calibration, validation) and trials of subjects in no list are
still stored in the file but belong to no split, and the import report lists them. Calibration and
validation trials of val/test subjects stay in val/test, as in the paper. MTw validation trials are not
imported (hipose's MTw iterator has none); trials of the MTw ``trials_extra_<tag>`` trees get the
repetition suffix ``-<tag>`` so their ids stay unique. Trials that fail a check are skipped and listed
with the reason (naming the file) in ``<dataset>.import-report.json`` beside the dataset.

Output conventions: quaternions ``(w, x, y, z)`` segment→NWU world, identity in T-pose; acc specific force
in g (+1 g up at rest), gyr rad/s, mag normalised (|B| ≈ 1), arrays ``(T, S, C)``.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from imubench import rotations as rot
from imubench.data import preprocess as pp
from imubench.data import segments as segsets
from imubench.data import splits as splitdefs
from imubench.data.importers import cip_raw, cip_xsens
from imubench.data.importers.cip_common import (
    CALIB_WINDOW_S,
    DATA_FILE_NAMES,
    DATASET_NAMES,
    ERGOWEAR_AXES,
    ERGOWEAR_FS_RAW,
    ERGOWEAR_FS_TOLERANCE,
    ERGOWEAR_HARD_IRON,
    ERGOWEAR_MANUAL_EULER,
    FS_OUT,
    GRAVITY,
    HEADING_SAMPLES,
    MIN_TRIMMED_S,
    MTW_AXES,
    MTW_SENSOR_IDS,
    S2S_JSON_NAME,
    CIPFormatError,
    TrialRef,
    check_kind,
)
from imubench.data.importers.cip_npz import read_npz
from imubench.data.trial import Trial
from imubench.errors import MissingFileError

Array = NDArray[np.float64]

#: Version of the imported datasets; bump when the pipeline or the output changes.
DATASET_VERSION = "1.0"
#: Checks on the static N-pose window: mean |acc| (g) and mean |gyr - bias| (rad/s) per sensor.
CALIB_ACC_RANGE = (0.85, 1.15)
CALIB_MAX_GYR = 0.3
#: Root folders of each kind inside a CIP copy (the user may pass the CIP root itself).
KIND_FOLDERS = {"ergowear": ("ergowear",), "mtwawinda": ("mtwawinda", "mtw_awinda", "mtw")}

__all__ = ["CIPFormatError", "ImportReport", "import_cip", "process_raw_trial", "load_s2s_json"]


@dataclass
class ImportReport:
    """What an import did: every imported trial (with its split) and every skipped trial with its reason."""

    kind: str
    dataset: str
    route: str  # "raw" or "npz"
    source: str
    dest: str
    imported: list[dict[str, Any]] = field(default_factory=list)
    skipped: list[dict[str, str]] = field(default_factory=list)
    sha256: str = ""
    splits: dict[str, int] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    @property
    def n_imported(self) -> int:
        return len(self.imported)

    @property
    def n_skipped(self) -> int:
        return len(self.skipped)

    def unassigned(self) -> list[str]:
        """Imported trials that are in no split (other sequences of train subjects, unknown subjects)."""
        return [t["trial"] for t in self.imported if t["split"] is None]

    def to_dict(self) -> dict[str, Any]:
        """The report as plain JSON-ready data (what is saved beside the dataset)."""
        return asdict(self)

    as_dict = to_dict  # deprecated name (one verb for records: to_dict)

    def summary(self) -> str:
        """One human-readable paragraph: counts per split, skips and their reasons."""
        lines = [
            f"{self.dataset}: imported {self.n_imported} trials ({self.route} route) -> {self.dest}",
            "  splits: " + ", ".join(f"{k} {v}" for k, v in self.splits.items()),
        ]
        if self.unassigned():
            lines.append(f"  in no split: {len(self.unassigned())} trials (see report)")
        if self.skipped:
            lines.append(f"  skipped {self.n_skipped} trials:")
            lines += [f"    {s['trial']}: {s['reason']}" for s in self.skipped]
        return "\n".join(lines)


# --------------------------------------------------------------------------------------------- helpers


def _segment_set(kind: str) -> segsets.SegmentSet:
    return segsets.ERGOWEAR if kind == "ergowear" else segsets.MTWAWINDA


def _ergowear_manual() -> Array:
    """Nominal sensor->segment rotations of the garment in preprocess's convention (``v_seg = M v M*``).

    hipose rotates vectors by the *inverse* of its Euler-angle rotation, hence the conjugate.
    """
    return rot.conjugate(rot.from_euler_xyz(ERGOWEAR_MANUAL_EULER))


def load_s2s_json(path: Path) -> dict[str, Array]:
    """Read ``s2s_calibration_optim.json``: ``{subject: quaternions}`` → ``{subject: (17, 4)}`` in MTw order.

    Per subject either a list of 17 ``[w, x, y, z]`` (MTw segment order) or a dict keyed by sensor ID
    (e.g. ``"00B45C2D"``) or segment name. Quaternions follow hipose: ``q_segment = q_sensor ⊗ q``
    (N-pose-relative segment frames). Raises :class:`CIPFormatError` naming the file on bad content.
    """
    try:
        raw = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as err:
        raise CIPFormatError(path, f"cannot read JSON ({err})") from None
    if not isinstance(raw, dict):
        raise CIPFormatError(path, "expected a JSON object {subject: per-sensor quaternions}")
    order = segsets.MTWAWINDA.segments
    out: dict[str, Array] = {}
    for subject, entry in raw.items():
        if isinstance(entry, dict):
            q = np.full((len(order), 4), np.nan)
            for key, val in entry.items():
                seg = MTW_SENSOR_IDS.get(str(key).upper(), key)
                if seg not in order:
                    raise CIPFormatError(path, f"{subject}: unknown sensor {key!r}; expected sensor IDs or segments")
                q[order.index(seg)] = np.asarray(val, dtype=np.float64).reshape(4)
        else:
            q = np.asarray(entry, dtype=np.float64)
        if q.shape != (len(order), 4) or not np.all(np.isfinite(q)):
            raise CIPFormatError(path, f"{subject}: expected 17 quaternions [w, x, y, z] (one per MTw sensor)")
        n = np.linalg.norm(q, axis=-1)
        if np.any(np.abs(n - 1) > 0.05):
            raise CIPFormatError(path, f"{subject}: quaternions are not unit norm")
        out[str(subject)] = q / n[:, None]
    return out


def _truncate_at_missing(x: Array, still: NDArray[np.bool_], where: Path) -> tuple[Array, int]:
    """Cut ``x`` before the first sample that interpolation could not fill (hipose's rule)."""
    bad = still.reshape(still.shape[0], -1).any(axis=1)
    if not bad.any():
        return x, x.shape[0]
    first = int(np.argmax(bad))
    if first == 0:
        raise CIPFormatError(where, "the first samples are missing for too long to interpolate")
    return x[:first], first


def _fill(x: Array, where: Path) -> tuple[Array, int]:
    """Interpolate missing values (NaN) of ``(T, S, C)`` and truncate at a gap that stays open."""
    filled, still = pp.interpolate_missing(x, np.isfinite(x))
    return _truncate_at_missing(filled, still, where)


# --------------------------------------------------------------------------------------------- sensors


def _ergowear_sensors(ref: TrialRef) -> tuple[Array, Array, Array, dict[str, Any]]:
    """Ergowear raw files → 60 Hz sensor-frame readings (acc g, gyr rad/s, mag µT, suite axes)."""
    raw = cip_raw.parse_ergowear_trial(ref.path)
    fs_raw = (len(raw.time) - 1) / (raw.time[-1] - raw.time[0])
    if abs(fs_raw - ERGOWEAR_FS_RAW) > ERGOWEAR_FS_TOLERANCE:
        raise CIPFormatError(raw.sources[0], f"timestamps give {fs_raw:.2f} Hz; expected about {ERGOWEAR_FS_RAW:g} Hz")
    # Hard-iron offsets are known in raw axes; subtract them before the axis fix.
    x = np.concatenate([raw.acc / GRAVITY, raw.gyr, raw.mag - ERGOWEAR_HARD_IRON], axis=-1)
    x = x * np.tile(ERGOWEAR_AXES, 3)
    n_missing = int((~np.isfinite(x)).any(axis=-1).sum())
    x, n_kept = _fill(x, ref.path)
    t = raw.time[:n_kept]
    t_out = pp.uniform_times(0.0, float(t[-1]), FS_OUT)
    y = pp.resample_vectors(t, x, t_out)
    info = {"fs_raw": round(float(fs_raw), 3), "missing_values": n_missing, "raw_samples": int(len(raw.time))}
    return y[..., 0:3], y[..., 3:6], y[..., 6:9], info


def _mtw_sensors(ref: TrialRef) -> tuple[Array, Array, Array, dict[str, Any]]:
    """MTw CSVs → 60 Hz sensor-frame readings (acc g, gyr rad/s, mag a.u., suite axes)."""
    raw = cip_raw.parse_mtw_trial(ref.path, expected_rate=FS_OUT)
    x = np.concatenate([raw.acc / GRAVITY, raw.gyr, raw.mag], axis=-1) * np.tile(MTW_AXES, 3)
    n_missing = int((~np.isfinite(x)).any(axis=-1).sum())
    x, _ = _fill(x, ref.path)
    info = {"missing_values": n_missing, "packets": [int(raw.packets[0]), int(raw.packets[-1])]}
    return x[..., 0:3], x[..., 3:6], x[..., 6:9], info


# --------------------------------------------------------------------------------------------- pipeline


def process_raw_trial(ref: TrialRef, s2s_table: dict[str, Array] | None = None) -> tuple[Trial, dict[str, Any]]:
    """Run the whole pipeline on one raw trial folder; returns the canonical :class:`Trial` and notes.

    Steps: parse and unwrap/crop packets, interpolate missing samples, (Ergowear) hard-iron offsets,
    axis fixes, units, resample to 60 Hz; read the Xsens ground truth and map 23 → 9/17 segments;
    static bias/scale calibration on the first 5 s (Ergowear: acc scale, gyro bias, mag norm; MTw, whose
    sensors self-calibrate: mag norm only); sensor-to-segment rotation (Ergowear: static N-pose with the
    garment's manual alignment; MTw: ``s2s_table[subject]`` when given, else static); heading reset of the
    ground truth onto the IMUs' magnetic heading; removal of the calibration window.
    Raises :class:`CIPFormatError` (naming the file) when a check fails.
    """
    kind = ref.kind
    sset = _segment_set(kind)
    if kind == "ergowear":
        acc, gyr, mag, info = _ergowear_sensors(ref)
    else:
        acc, gyr, mag, info = _mtw_sensors(ref)
    xlsx = cip_xsens.find_xsens_xlsx(ref.path)
    gt = cip_xsens.map_segments(cip_xsens.read_xsens_quats(xlsx), kind)
    info["gt_samples"], info["imu_samples"] = int(gt.shape[0]), int(acc.shape[0])
    n = min(gt.shape[0], acc.shape[0])
    if n / FS_OUT < CALIB_WINDOW_S + MIN_TRIMMED_S:
        raise CIPFormatError(
            ref.path,
            f"only {n / FS_OUT:.1f} s of synchronised data; expected more than "
            f"{CALIB_WINDOW_S + MIN_TRIMMED_S:g} s (calibration window + {MIN_TRIMMED_S:g} s)",
        )
    acc, gyr, mag, gt = acc[:n], gyr[:n], mag[:n], gt[:n]

    window = pp.calibration_window(n, FS_OUT, CALIB_WINDOW_S)
    calib = pp.static_calibration(acc, gyr, mag, window)
    moving = np.linalg.norm(gyr[window] - calib.gyr_bias, axis=-1).mean(axis=0)
    for i, name in enumerate(sset.segments):
        if not CALIB_ACC_RANGE[0] <= calib.acc_norm[i] <= CALIB_ACC_RANGE[1] or moving[i] > CALIB_MAX_GYR:
            raise CIPFormatError(
                ref.path,
                f"sensor {name}: the first {CALIB_WINDOW_S:g} s are not a static pose (mean |acc| "
                f"{calib.acc_norm[i]:.2f} g, mean |gyr| {moving[i]:.2f} rad/s); expected a still N-pose",
            )
    if kind == "ergowear":
        acc, gyr, mag = pp.apply_calibration(acc, gyr, mag, calib)
    else:
        mag = mag / calib.mag_norm[:, None]

    pose = pp.npose(sset.segments)
    acc_mean = acc[window].mean(axis=0)
    if kind == "ergowear":
        s2s = pp.static_s2s(acc_mean, manual=_ergowear_manual(), pose=pose)
        info["s2s"] = "static"
    elif s2s_table is not None and ref.subject in s2s_table:
        # hipose's q maps N-pose segment frames to sensor frames; turn it into a T-pose sensor->segment map.
        s2s = rot.multiply(rot.conjugate(pose), rot.conjugate(s2s_table[ref.subject]))
        info["s2s"] = "optim"
    else:
        s2s = pp.static_s2s(acc_mean, manual=None, pose=pose)
        info["s2s"] = "static"
    acc, gyr, mag = (pp.apply_s2s(v, s2s) for v in (acc, gyr, mag))

    # Heading reset: in N-pose segment frames every segment faces the body's heading, so averaging the
    # first second over sensors is meaningful there (not in T-pose frames, where the arms are turned).
    h = cip_xsens.imu_heading(
        rot.rotate(pose[None], acc[:HEADING_SAMPLES]), rot.rotate(pose[None], mag[:HEADING_SAMPLES])
    )
    gt = cip_xsens.heading_reset(gt, h)
    info["imu_heading_deg"] = round(math.degrees(h), 3)

    keep = pp.trim_calibration(n, FS_OUT, CALIB_WINDOW_S)
    trial = Trial(
        id=ref.trial_id,
        subject=ref.subject,
        sequence=ref.sequence,
        repetition=ref.repetition,
        fs=FS_OUT,
        segments=sset.segments,
        acc=acc[keep].astype(np.float32),
        gyr=gyr[keep].astype(np.float32),
        mag=mag[keep].astype(np.float32),
        quat=rot.canonical(gt[keep]).astype(np.float32),
    )
    return trial.validate(), info


# --------------------------------------------------------------------------------------------- routes


def _kind_root(kind: str, src: Path) -> Path:
    """Descend into ``Ergowear`` / ``MTwAwinda`` when ``src`` is the CIP root holding both."""
    for child in sorted(p for p in src.iterdir() if p.is_dir()) if src.is_dir() else []:
        if child.name.lower() in KIND_FOLDERS[kind]:
            return child
    return src


def _find_s2s_json(root: Path, src: Path) -> Path | None:
    for folder in (root, src, root.parent):
        p = folder / S2S_JSON_NAME
        if p.is_file():
            return p
    return None


def _split_of(kind: str, subject: str, sequence: str) -> str | None:
    """The v1 split of a trial; training keeps only TRAIN_SEQUENCES, so other trials get ``None``."""
    try:
        split = splitdefs.subject_split(kind, subject)
    except KeyError:
        return None
    if split == "train" and sequence not in splitdefs.TRAIN_SEQUENCES:
        return None
    return split


class _Collector:
    """Adds trials to a writer, tracks splits and the report; duplicate ids become listed skips."""

    def __init__(self, kind: str, writer: Any, report: ImportReport) -> None:
        self.kind, self.writer, self.report = kind, writer, report
        self.splits: dict[str, list[str]] = {"train": [], "val": [], "test": []}
        self.subjects: dict[str, set[str]] = {"train": set(), "val": set(), "test": set()}

    def add(self, trial: Trial, info: dict[str, Any]) -> None:
        if trial.id in {t["trial"] for t in self.report.imported}:
            self.report.skipped.append({"trial": trial.id, "reason": "duplicate trial id (already imported)"})
            return
        self.writer.add(trial)
        split = _split_of(self.kind, trial.subject, trial.sequence)
        if split is not None:
            self.splits[split].append(trial.id)
            self.subjects[split].add(trial.subject)
        self.report.imported.append(
            {"trial": trial.id, "subject": trial.subject, "sequence": trial.sequence,
             "repetition": trial.repetition, "split": split, "n_samples": trial.n_samples, **info}
        )  # fmt: skip


def _raw_items(kind: str, root: Path, report: ImportReport) -> list[TrialRef]:
    refs = list(cip_raw.iter_trial_dirs(root, kind))
    if kind == "mtwawinda":
        # The MTw iterator of hipose leaves validation trials out; so do we, with a note.
        dropped = [r for r in refs if r.sequence == "validation"]
        refs = [r for r in refs if r.sequence != "validation"]
        for r in dropped:
            report.skipped.append({"trial": r.trial_id, "reason": f"{r.path}: MTw has no validation trials"})
    return refs


def import_cip(kind: str, src: Path, dest: Path | None = None, progress: bool = True) -> ImportReport:
    """Import a user's CIP copy (raw tree or parsed ``.npz``) as dataset ``cip-<kind>``; returns the report.

    ``kind`` is ``"ergowear"`` or ``"mtwawinda"``; ``src`` the CIP root, the ``Ergowear`` / ``MTwAwinda``
    folder, or the parser's ``ErgowearDataset.npz`` / ``MTwAwindaDataset.npz``; ``dest`` the dataset file
    (default: the catalog path under ``$IMUBENCH_HOME``). The dataset is written atomically; the report
    (imported trials with splits, skipped trials with reasons) is saved beside it as
    ``<name>.import-report.json``. Splits follow :data:`imubench.data.splits.SPLITS_V1`. Raises
    :class:`CIPFormatError` when nothing can be imported.
    """
    from tqdm.auto import tqdm

    from imubench.data.catalog import dataset_path
    from imubench.data.format import DatasetMeta, DatasetWriter
    from imubench.io import atomic_write_json

    kind = check_kind(kind)
    src = Path(src).expanduser()
    if not src.exists():
        raise MissingFileError(f"CIP source not found: {src}")
    name = DATASET_NAMES[kind]
    dest = Path(dest) if dest is not None else dataset_path(name)
    root = _kind_root(kind, src)
    npz = src if src.is_file() else None
    refs: list[TrialRef] = []
    report = ImportReport(kind=kind, dataset=name, route="raw", source=str(src), dest=str(dest))
    if npz is None:
        refs = _raw_items(kind, root, report)
        if not refs and (root / DATA_FILE_NAMES[kind]).is_file():
            npz = root / DATA_FILE_NAMES[kind]
        elif not refs and not report.skipped:
            raise CIPFormatError(
                src, f"no CIP trial folders (subjectXX_<sequence>_<rep>) and no {DATA_FILE_NAMES[kind]} found"
            )
    if npz is not None:
        if npz.suffix != ".npz":
            raise CIPFormatError(npz, f"expected a CIP folder or the parser's {DATA_FILE_NAMES[kind]}")
        report.route = "npz"

    s2s_table = None
    if kind == "mtwawinda" and npz is None:
        js = _find_s2s_json(root, src)
        if js is not None:
            s2s_table = load_s2s_json(js)
            report.notes.append(f"sensor-to-segment from {js} ({len(s2s_table)} subjects)")
        else:
            report.notes.append(f"no {S2S_JSON_NAME} found: static N-pose sensor-to-segment calibration")

    sset = _segment_set(kind)
    provenance = {
        "importer": "imubench.data.importers.cip",
        "route": report.route,
        "source": "CIP dataset, Zenodo 10.5281/zenodo.5801928",
        "split_version": splitdefs.SPLITS_VERSION,
        "pipeline": {"fs": FS_OUT, "calibration_window_s": CALIB_WINDOW_S, "heading_samples": HEADING_SAMPLES,
                     "s2s": "static" if kind == "ergowear" else ("optim" if s2s_table else "static")},
    }  # fmt: skip
    meta = DatasetMeta(name=name, version=DATASET_VERSION, fs=FS_OUT, segments=sset.segments, splits={},
                       provenance=provenance)  # fmt: skip
    try:
        with DatasetWriter(dest, meta) as writer:
            col = _Collector(kind, writer, report)
            if npz is None:
                for ref in tqdm(refs, desc=f"import {name}", unit="trial", disable=not progress):
                    try:
                        trial, info = process_raw_trial(ref, s2s_table)
                    except CIPFormatError as err:
                        report.skipped.append({"trial": ref.trial_id, "reason": str(err)})
                        continue
                    col.add(trial, info)
            else:
                _import_npz(kind, npz, col, report, progress, tqdm)
            if not report.imported:
                raise CIPFormatError(src, "no trial could be imported: " + "; ".join(
                    s["reason"] for s in report.skipped[:3]))  # fmt: skip
            meta.splits = {k: sorted(v) for k, v in col.splits.items()}
            meta.subject_splits = {k: sorted(v) for k, v in col.subjects.items()}
    except CIPFormatError:
        if report.skipped:  # a report of every skipped trial helps; a refused input file leaves nothing behind
            atomic_write_json(dest.with_suffix(".import-report.json"), report.to_dict())
        raise
    report.sha256 = writer.sha256
    report.splits = {k: len(v) for k, v in meta.splits.items()}
    atomic_write_json(dest.with_suffix(".import-report.json"), report.to_dict())
    return report


def _import_npz(kind: str, npz: Path, col: _Collector, report: ImportReport, progress: bool, tqdm: Any) -> None:
    sset = _segment_set(kind)
    meta, trials = read_npz(npz, kind)
    for t in tqdm(list(trials), desc=f"import {DATASET_NAMES[kind]} (npz)", unit="trial", disable=not progress):
        tid = f"{t.subject}_{t.sequence}_{t.repetition}"
        if t.acc.shape[0] / FS_OUT < MIN_TRIMMED_S:
            report.skipped.append({"trial": tid, "reason": f"{npz}: shorter than {MIN_TRIMMED_S:g} s"})
            continue
        bad = [k for k in ("acc", "gyr", "mag", "quat") if not np.all(np.isfinite(getattr(t, k)))]
        if bad:
            report.skipped.append({"trial": tid, "reason": f"{npz}: non-finite values in {bad}"})
            continue
        trial = Trial(
            id=tid, subject=t.subject, sequence=t.sequence, repetition=t.repetition, fs=FS_OUT,
            segments=sset.segments, acc=t.acc.astype(np.float32), gyr=t.gyr.astype(np.float32),
            mag=t.mag.astype(np.float32), quat=rot.canonical(rot.normalize(t.quat)).astype(np.float32),
        )  # fmt: skip
        col.add(trial, {"s2s": str(meta.get("s2s_calib_method", "from npz"))})
