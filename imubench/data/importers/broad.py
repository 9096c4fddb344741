"""Import a user's copy of BROAD (Laidig et al. 2021, doi:10.3390/data6070072) into the canonical ``broad`` dataset.

BROAD trials are HDF5 (``data_hdf5/*.hdf5``) or MAT v5 (``data_mat/*.mat``) files holding ``imu_acc`` (N,3)
m/s², ``imu_gyr`` (N,3) rad/s, ``imu_mag`` (N,3) µT, ``opt_quat`` (N,4) ``w, x, y, z`` sensor -> ENU (NaN where
the optical system lost the body), ``movement`` (N,) bool and the attribute/variable ``sampling_rate``
(2000/7 Hz). The importer converts at this boundary only:

- frame: ENU -> NWU, ``q_NWU = R_z(−90°) ⊗ q_ENU`` (``v_NWU = (v_N, −v_E, v_U)``); sensor-frame data are
  frame independent and unchanged;
- acc: m/s² divided by :data:`G0` = 9.80665 (standard gravity; BROAD's local gravity reads about 9.82, so
  a resting sensor shows about 1.001 g; filters normalise acc, so only this documented scale changes);
- mag: µT divided by the trial's *median* field norm (robust to the magnet trials, where a mean would be
  pulled by the disturbance), so the undisturbed field has norm ≈ 1; the divisor is kept in ``provenance``;
- ``movement`` becomes the trial mask; NaN reference rows stay NaN (metrics skip them).

Output: one segment ``imu``, split ``test`` = every trial found, ``fs`` 2000/7 Hz. BROAD's own metric
(total / heading / inclination RMS over the movement samples) is :func:`broad_rmse`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from imubench import rotations as rot
from imubench.data.segments import SINGLE_IMU
from imubench.errors import InputError, MissingFileError
from imubench.io import file_sha256

#: Standard gravity (m/s²) used to express acc in g.
G0 = 9.80665
#: BROAD's sampling rate (Hz).
FS = 2000.0 / 7.0
#: ENU -> NWU as a left factor: a −90° rotation about up.
ENU_TO_NWU = rot.from_axis_angle(np.array([0.0, 0.0, 1.0]), -np.pi / 2)
VARIABLES = ("imu_acc", "imu_gyr", "imu_mag", "opt_quat", "movement")
#: BROAD trial files are named ``NN_<description>``; anything else in a folder is ignored.
TRIAL_NAME = re.compile(r"^(\d{2})_([A-Za-z0-9_]+)$")
DATASET_VERSION = "1"


class BroadFormatError(InputError):
    """A BROAD file lacks a variable or has the wrong shape; the message names the file and the field."""


@dataclass
class BroadRecording:
    """One BROAD trial as stored: SI units, ENU reference. Arrays ``(N, 3)``/``(N, 4)``, ``movement`` ``(N,)``."""

    name: str
    fs: float
    acc: NDArray[np.float64]
    gyr: NDArray[np.float64]
    mag: NDArray[np.float64]
    quat_enu: NDArray[np.float64]
    movement: NDArray[np.bool_]
    sha256: str


#: The longest trial a BROAD file may declare (two hours at 285.7 Hz; BROAD's longest is a few minutes):
#: declared shapes are checked against it before any array is read.
MAX_SAMPLES = int(2 * 3600 * 285.7)


def _read_hdf5(path: Path) -> dict[str, Any]:
    import h5py

    try:
        f = h5py.File(path, "r")
    except OSError as err:
        raise BroadFormatError(f"{path}: not a readable HDF5 file ({err})") from None
    with f:
        missing = [k for k in VARIABLES if k not in f or not isinstance(f[k], h5py.Dataset)]
        if missing:
            raise BroadFormatError(f"{path}: missing dataset(s) {missing}; a BROAD trial has {list(VARIABLES)}")
        for k in VARIABLES:
            shape, dtype = f[k].shape, f[k].dtype
            if dtype.kind not in "fiub" or len(shape) > 2 or (shape and shape[0] > MAX_SAMPLES):
                raise BroadFormatError(f"{path}: {k} is {dtype} {shape}; expected a numeric (N, C) array with N <= "
                                       f"{MAX_SAMPLES}")  # fmt: skip
        try:
            out: dict[str, Any] = {k: f[k][()] for k in VARIABLES}
            out["sampling_rate"] = f.attrs.get("sampling_rate", None)
        except (OSError, RuntimeError, ValueError) as err:  # truncated or damaged chunks
            raise BroadFormatError(f"{path}: damaged HDF5 data ({err})") from None
    return out


def _read_mat(path: Path) -> dict[str, Any]:
    try:
        import scipy.io
    except ImportError as err:  # scipy is only a test extra
        raise BroadFormatError(f"reading BROAD .mat files needs scipy (pip install scipy); file: {path}") from err
    try:
        m = scipy.io.loadmat(path)  # MAT v5 holds plain arrays; loadmat never unpickles
    except (ValueError, TypeError, OSError, NotImplementedError) as err:
        raise BroadFormatError(f"{path}: not a readable MAT v5 file ({type(err).__name__}: {err})") from None
    missing = [k for k in VARIABLES if k not in m]
    if missing:
        raise BroadFormatError(f"{path}: missing variable(s) {missing}; a BROAD trial has {list(VARIABLES)}")
    out: dict[str, Any] = {k: m[k] for k in VARIABLES}
    out["sampling_rate"] = m.get("sampling_rate", None)
    return out


def read_broad_file(path: str | Path) -> BroadRecording:
    """Read one BROAD trial (``.hdf5``/``.h5`` or ``.mat``) without converting anything."""
    p = Path(path)
    raw = _read_mat(p) if p.suffix.lower() == ".mat" else _read_hdf5(p)
    if np.ndim(raw["imu_acc"]) != 2 or not 2 <= np.shape(raw["imu_acc"])[0] <= MAX_SAMPLES:
        raise BroadFormatError(f"{p}: imu_acc must be (N, 3) with 2 <= N <= {MAX_SAMPLES}, got "
                               f"{np.shape(raw['imu_acc'])}")  # fmt: skip
    n = np.asarray(raw["imu_acc"]).shape[0]
    arrays = {}
    for key, width in (("imu_acc", 3), ("imu_gyr", 3), ("imu_mag", 3), ("opt_quat", 4)):
        a = np.asarray(raw[key], dtype=np.float64)
        if a.shape != (n, width):
            raise BroadFormatError(f"{p}: {key} must have shape ({n}, {width}), got {a.shape}")
        arrays[key] = a
    for key in ("imu_acc", "imu_gyr", "imu_mag"):
        if not np.all(np.isfinite(arrays[key])):
            raise BroadFormatError(f"{p}: {key} contains non-finite values; BROAD IMU data must be finite")
    _check_reference(p, arrays["opt_quat"])
    movement = np.asarray(raw["movement"]).reshape(-1).astype(bool)
    if movement.shape != (n,):
        raise BroadFormatError(f"{p}: movement must have {n} entries, got {movement.shape}")
    fs = FS if raw["sampling_rate"] is None else float(np.asarray(raw["sampling_rate"]).reshape(-1)[0])
    if not abs(fs - FS) < 1e-3:
        raise BroadFormatError(f"{p}: sampling_rate is {fs} Hz; BROAD trials are recorded at {FS:.4f} Hz")
    return BroadRecording(
        name=p.stem, fs=fs, acc=arrays["imu_acc"], gyr=arrays["imu_gyr"], mag=arrays["imu_mag"],
        quat_enu=arrays["opt_quat"], movement=movement, sha256=file_sha256(p),
    )  # fmt: skip


#: Stored optical reference quaternions must be unit to this tolerance (NaN rows mark lost tracking).
UNIT_TOLERANCE = 1e-2


def _check_reference(path: Path, q: NDArray[np.float64]) -> None:
    """Refuse a reference that cannot score anything: no valid row, or rows that are not unit quaternions."""
    valid = np.isfinite(q).all(axis=-1)
    if not valid.any():
        raise BroadFormatError(f"{path}: opt_quat has no finite row; expected unit quaternions (NaN where "
                               "optical tracking was lost)")  # fmt: skip
    off = valid & (np.abs(np.linalg.norm(np.where(valid[:, None], q, 1.0), axis=-1) - 1.0) > UNIT_TOLERANCE)
    if off.any():
        k = int(np.argmax(off))
        raise BroadFormatError(f"{path}: opt_quat row {k} has norm {np.linalg.norm(q[k]):.3g} ({int(off.sum())} rows "
                               f"off unit by > {UNIT_TOLERANCE:g}); expected unit quaternions (NaN where optical "
                               "tracking was lost)")  # fmt: skip


def enu_to_nwu(q_enu: NDArray[np.float64]) -> NDArray[np.float64]:
    """Sensor->ENU quaternions ``(..., 4)`` to sensor->NWU; NaN rows stay NaN, others are re-normalised."""
    q = rot.multiply(ENU_TO_NWU, np.asarray(q_enu, dtype=np.float64))
    with np.errstate(invalid="ignore"):
        return q / np.linalg.norm(q, axis=-1, keepdims=True)


def to_trial(rec: BroadRecording) -> Any:
    """Convert a recording to a canonical :class:`~imubench.data.trial.Trial` (one segment ``imu``)."""
    from imubench.data.trial import Trial

    mag_norm = float(np.median(np.linalg.norm(rec.mag, axis=-1)))
    if not mag_norm > 0:
        raise BroadFormatError(f"trial {rec.name}: magnetometer norm is zero; cannot normalise it")
    m = TRIAL_NAME.match(rec.name)
    number, description = (m.group(1), m.group(2)) if m else ("", rec.name)
    return Trial(
        id=rec.name, subject="broad", sequence=description, repetition=number, fs=rec.fs,
        segments=SINGLE_IMU.segments,
        acc=(rec.acc / G0)[:, None, :], gyr=rec.gyr[:, None, :], mag=(rec.mag / mag_norm)[:, None, :],
        quat=enu_to_nwu(rec.quat_enu)[:, None, :], mask=rec.movement.copy(),
        extra={"mag_norm_uT": mag_norm, "source_sha256": rec.sha256},
    )  # fmt: skip


def find_trials(src: str | Path) -> list[Path]:
    """BROAD trial files under ``src`` (a file or a folder, searched recursively), HDF5 preferred over MAT.

    Files not named ``NN_<description>`` (e.g. BROAD's result ``.mat`` files) are ignored.
    """
    src = Path(src)
    if not src.exists():
        raise MissingFileError(f"BROAD source not found: {src}")
    if src.is_file():
        return [src]
    by_name: dict[str, Path] = {}
    for p in sorted(src.rglob("*")):
        ext = p.suffix.lower()
        if ext not in (".hdf5", ".h5", ".mat") or not TRIAL_NAME.match(p.stem):
            continue
        if p.stem not in by_name or (by_name[p.stem].suffix.lower() == ".mat" and ext != ".mat"):
            by_name[p.stem] = p
    if not by_name:
        raise MissingFileError(
            f"no BROAD trial files (NN_<name>.hdf5 or .mat) under {src}; point to BROAD's data_hdf5 or data_mat"
        )
    return [by_name[k] for k in sorted(by_name)]


def import_broad(src: Path, dest: Path | None = None, progress: bool = True) -> Path:
    """Write the canonical ``broad`` dataset from BROAD files under ``src``; returns its path.

    ``dest`` defaults to the catalog location of ``broad`` under ``$IMUBENCH_HOME``. The file is written
    atomically; split ``test`` holds every trial found (BROAD has no other split).
    """
    from imubench.data.format import DatasetMeta, DatasetWriter

    if dest is None:
        from imubench.data.catalog import dataset_path

        dest = dataset_path("broad")
    files = find_trials(src)
    ids = [p.stem for p in files]
    it: Any = files
    if progress:
        from tqdm import tqdm

        it = tqdm(files, desc="import broad", unit="trial")
    sources: dict[str, dict[str, Any]] = {}
    meta = DatasetMeta(
        name="broad", version=DATASET_VERSION, fs=FS, segments=SINGLE_IMU.segments, splits={"test": ids},
        provenance={
            "importer": "imubench.data.importers.broad", "source": "BROAD (github.com/dlaidig/broad)",
            "frame": "ENU -> NWU, q = Rz(-90 deg) * q_enu", "acc_divisor_m_s2": G0,
            "mag_normalisation": "divided by the trial's median field norm (uT)", "files": sources,
        },
    )  # fmt: skip
    with DatasetWriter(Path(dest), meta) as writer:
        for path in it:
            trial = to_trial(read_broad_file(path))
            sources[trial.id] = {"file": path.name, "sha256": trial.extra["source_sha256"],
                                 "mag_norm_uT": round(trial.extra["mag_norm_uT"], 6)}  # fmt: skip
            writer.add(trial)
    return Path(dest)


def broad_rmse(q_est: Any, q_ref: Any, mask: Any | None = None) -> dict[str, float]:
    """BROAD's metric for one trial: RMS (deg) over ``mask`` of total, heading and inclination error.

    ``q_est``, ``q_ref`` ``(T, 4)`` or ``(T, S, 4)`` (w, x, y, z, segment -> world, z-up world); NaN
    reference samples are skipped. Equal in ENU and NWU (a world rotation about z leaves it unchanged).
    """
    from imubench.metrics import heading_inclination, rms

    total, head, incl = heading_inclination(q_est, q_ref, degrees=True)
    m = None
    if mask is not None:
        m = np.asarray(mask, dtype=bool).reshape((-1,) + (1,) * (total.ndim - 1))
    return {
        "total_rmse_deg": float(rms(total, m)),
        "heading_rmse_deg": float(rms(head, m)),
        "inclination_rmse_deg": float(rms(incl, m)),
    }
