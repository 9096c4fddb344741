"""Reader of the parsed CIP files of the original authors' parser (``ErgowearDataset.npz`` / ``MTwAwindaDataset.npz``).

Each key holds a 0-d object array with a nested dict ``{subject: {sequence: {repetition: (N, S, C)}}}``,
already calibrated, segment-aligned (T-pose frames), trimmed and resampled to 60 Hz (cip-format.md §3).
The only convention that differs from the suite is the accelerometer sign: hipose stores the gravity
vector (a resting sensor reads -1 g along world up), the suite the specific force, so acc is negated.
Quaternions are already ``(w, x, y, z)`` segment→NWU world.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from imubench.data.importers.cip_common import FS_OUT, N_SEGMENTS, CIPFormatError

Array = NDArray[np.float64]
NPZ_KEYS = ("imus_acc", "imus_gyr", "imus_mag", "segs_ori")


@dataclass
class NpzTrial:
    """One trial of a parsed npz in suite conventions: acc g (specific force), gyr rad/s, mag a.u., quat."""

    subject: str
    sequence: str
    repetition: str
    acc: Array
    gyr: Array
    mag: Array
    quat: Array


def _nested(path: Path, data: Any, key: str) -> dict[str, dict[str, dict[str, Any]]]:
    if key not in data.files:
        raise CIPFormatError(path, f"missing key {key!r}; expected keys {NPZ_KEYS} (hipose parser output)")
    obj = data[key]
    value = obj.item() if isinstance(obj, np.ndarray) and obj.dtype == object and obj.ndim == 0 else obj
    if not isinstance(value, dict):
        raise CIPFormatError(path, f"key {key!r} is not a nested dict {{subject: {{sequence: {{repetition: array}}}}}}")
    return value


def read_npz(path: Path, kind: str) -> tuple[dict[str, Any], Iterator[NpzTrial]]:
    """Open a parsed CIP npz; returns ``(metadata dict, iterator of NpzTrial in sorted order)``.

    Raises :class:`CIPFormatError` naming the file if keys are missing, the rate is not 60 Hz or
    the segment count does not match ``kind`` (9 Ergowear, 17 MTw).
    """
    try:
        data = np.load(path, allow_pickle=True)  # the parser stores nested dicts as pickled objects
    except Exception as err:
        raise CIPFormatError(path, f"cannot read as an .npz file ({type(err).__name__}: {err})") from None
    tables = {k: _nested(path, data, k) for k in NPZ_KEYS}
    meta: dict[str, Any] = {}
    if "metadata" in data.files:
        m = data["metadata"]
        meta = m.item() if isinstance(m, np.ndarray) and m.dtype == object else {}
        meta = meta if isinstance(meta, dict) else {}
    freq = meta.get("freq")
    if freq is not None and abs(float(freq) - FS_OUT) > 1e-6:
        raise CIPFormatError(path, f"metadata freq is {freq} Hz; expected {FS_OUT} Hz (the parser default)")
    n_seg = N_SEGMENTS[kind]

    def trials() -> Iterator[NpzTrial]:
        for subject in sorted(tables["segs_ori"]):
            for sequence in sorted(tables["segs_ori"][subject]):
                for rep in sorted(tables["segs_ori"][subject][sequence]):
                    arrays = {}
                    for k in NPZ_KEYS:
                        try:
                            arrays[k] = np.asarray(tables[k][subject][sequence][rep], dtype=np.float64)
                        except KeyError:
                            raise CIPFormatError(path, f"{k!r} lacks trial {subject}/{sequence}/{rep}") from None
                    where = f"trial {subject}/{sequence}/{rep}"
                    t = arrays["segs_ori"].shape[0]
                    for k, c in zip(NPZ_KEYS, (3, 3, 3, 4), strict=True):
                        if arrays[k].shape != (t, n_seg, c):
                            raise CIPFormatError(
                                path, f"{where}: {k!r} has shape {arrays[k].shape}; expected ({t}, {n_seg}, {c})"
                            )
                    yield NpzTrial(
                        subject=str(subject),
                        sequence=str(sequence),
                        repetition=str(rep),
                        acc=-arrays["imus_acc"],  # gravity vector -> specific force
                        gyr=arrays["imus_gyr"],
                        mag=arrays["imus_mag"],
                        quat=arrays["segs_ori"],
                    )

    return meta, trials()
