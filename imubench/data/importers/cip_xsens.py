"""Xsens MVN ground truth of a CIP trial: the ``.xlsx`` export, the 23→9/17 mapping, the heading reset.

Quaternions are ``(w, x, y, z)`` segment→world; Xsens exports them w-first, T-pose relative, in its own
z-up world whose heading differs from the IMUs' magnetic NWU frame. :func:`heading_reset` moves them
into the IMUs' frame as hipose documents it (cip-format.md §2).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from imubench import rotations as rot
from imubench.data.importers.cip_common import HEADING_SAMPLES, XSENS_QUAT_SHEET, CIPFormatError
from imubench.data.segments import XSENS23 as XSENS_SEGMENTS
from imubench.data.segments import XSENS_TO_ERGOWEAR
from imubench.data.segments import XSENS_TO_MTWAWINDA as XSENS_TO_MTW

Array = NDArray[np.float64]
N_XSENS = len(XSENS_SEGMENTS)


def find_xsens_xlsx(folder: Path) -> Path:
    """The single Xsens MVN ``.xlsx`` of a trial folder; :class:`CIPFormatError` if none or several."""
    found = sorted(p for p in folder.iterdir() if p.suffix.lower() == ".xlsx" and not p.name.startswith("~$"))
    if not found:
        raise CIPFormatError(folder, "no Xsens MVN ground-truth .xlsx in the trial folder; expected exactly one")
    if len(found) > 1:
        raise CIPFormatError(folder, f"{len(found)} .xlsx files {[p.name for p in found]}; expected exactly one")
    return found[0]


def read_xsens_quats(path: Path) -> Array:
    """Read the sheet "Segment Orientation - Quat" of an MVN export as ``(T, 23, 4)`` w-first quaternions.

    A leading "Frame" column is dropped; the sheet must then hold 92 numeric columns (23 segments ×
    q0..q3) and no empty cells. Raises :class:`CIPFormatError` naming the file otherwise.
    """
    try:
        import openpyxl
    except ImportError as err:  # pragma: no cover - openpyxl is in the "cip" extra
        raise ImportError("importing CIP ground truth needs openpyxl: pip install 'imubench[cip]'") from err
    try:
        wb = openpyxl.load_workbook(path, read_only=True, data_only=True)
    except Exception as err:  # openpyxl raises zipfile/KeyError/... on broken files
        raise CIPFormatError(path, f"cannot read as an .xlsx workbook ({type(err).__name__}: {err})") from None
    try:
        if XSENS_QUAT_SHEET not in wb.sheetnames:
            raise CIPFormatError(path, f"no sheet {XSENS_QUAT_SHEET!r}; found sheets {wb.sheetnames}")
        rows = wb[XSENS_QUAT_SHEET].iter_rows(values_only=True)
        header = next(rows, None)
        if header is None:
            raise CIPFormatError(path, f"sheet {XSENS_QUAT_SHEET!r} is empty (truncated export?)")
        header = [h for h in header if h is not None]
        skip = 1 if header and str(header[0]).strip().lower() == "frame" else 0
        n_cols = len(header) - skip
        if n_cols != 4 * N_XSENS:
            raise CIPFormatError(
                path,
                f"sheet {XSENS_QUAT_SHEET!r} has {n_cols} quaternion columns; expected {4 * N_XSENS} "
                f"({N_XSENS} segments × q0..q3)",
            )
        data = []
        for i, row in enumerate(rows, start=2):
            vals = row[skip : skip + n_cols]
            if all(v is None for v in row):
                continue
            if len(vals) < n_cols or any(v is None for v in vals):
                raise CIPFormatError(path, f"sheet {XSENS_QUAT_SHEET!r} row {i} has empty cells (truncated export?)")
            data.append(vals)
    finally:
        wb.close()
    try:
        q = np.asarray(data, dtype=np.float64).reshape(-1, N_XSENS, 4)
    except (TypeError, ValueError):
        raise CIPFormatError(path, f"sheet {XSENS_QUAT_SHEET!r} holds non-numeric values") from None
    if len(q) == 0:
        raise CIPFormatError(path, f"sheet {XSENS_QUAT_SHEET!r} has no data rows")
    n = np.linalg.norm(q, axis=-1)
    if not np.all(np.isfinite(n)) or np.any(np.abs(n - 1.0) > 0.05):
        raise CIPFormatError(path, "segment quaternions are not unit norm; expected w-first unit quaternions")
    return q / n[..., None]


def map_segments(q23: Array, kind: str) -> Array:
    """Select the dataset's segments from the 23 Xsens segments: ``(T, 23, C)`` → ``(T, 9|17, C)``."""
    idx = XSENS_TO_ERGOWEAR if kind == "ergowear" else XSENS_TO_MTW
    return q23[:, list(idx)]


def mean_quaternion(q: Array) -> Array:
    """Sign-aligned, renormalised mean of ``(N, 4)`` quaternions (fine for tightly clustered samples)."""
    q = rot.normalize(q)
    q = np.where(np.sum(q * q[:1], axis=-1, keepdims=True) < 0, -q, q)
    return rot.normalize(q.mean(axis=0))


def imu_heading(acc: Array, mag: Array, n: int = HEADING_SAMPLES) -> float:
    """Magnetic heading (rad, NWU) of the body from calibrated, segment-frame IMU data ``(T, S, 3)``.

    Tilt-compensated e-compass on acc and mag averaged over the first ``n`` samples and all sensors.
    Use N-pose segment frames here: there every segment is level-ish and faces the same way, so the
    average over sensors does not mix differently rotated frames.
    """
    a = np.nanmean(acc[:n].reshape(-1, 3), axis=0)
    m = np.nanmean(mag[:n].reshape(-1, 3), axis=0)
    return float(rot.heading(rot.from_acc_mag(a, m)))


def heading_reset(quat: Array, target_heading: float, root: int = 0, n: int = HEADING_SAMPLES) -> Array:
    """Rotate ground truth ``(T, S, 4)`` about world z so the root's start heading equals ``target_heading``.

    Removes the heading of the mean root (pelvis) quaternion over the first ``n`` samples, then applies
    ``Rz(target_heading)``: ``q' = Rz(target − yaw₀) ⊗ q``.
    """
    yaw0 = float(rot.heading(mean_quaternion(quat[:n, root])))
    rz = rot.from_axis_angle(np.array([0.0, 0.0, 1.0]), target_heading - yaw0)
    return rot.normalize(rot.multiply(rz, quat))
