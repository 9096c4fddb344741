"""Reader of the parsed CIP files of the original authors' parser (``ErgowearDataset.npz`` / ``MTwAwindaDataset.npz``).

The parser stores each key as a pickled nested dict ``{subject: {sequence: {repetition: (N, S, C)}}}``. Those
members are read with :func:`imubench.safe_pickle.restricted_load`, an unpickler that rebuilds numpy arrays in
plain containers and refuses every other global with one line naming it, so no code in the file ever runs; the
same content in a pickle-free layout (one plain array per trial under ``<field>/<subject>/<sequence>/<repetition>``
and ``metadata`` as a JSON string, ``docs/cip-npz.md``) is read too. Every member's declared array size is checked
against its stored size before it is read, and a pickled member may not rebuild more bytes than it holds.
The data are already calibrated, segment-aligned (T-pose frames), trimmed and resampled to 60 Hz (cip-format.md §3).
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
from imubench.errors import InputError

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


def _check_members(path: Path) -> list[str]:
    """Refuse members whose header declares more bytes than the member holds (a forged header would make
    numpy allocate the declared size before reading); returns the keys of members that hold pickled objects."""
    import zipfile

    pickled = []
    try:
        with zipfile.ZipFile(path) as z:
            for item in z.infolist():
                if not item.filename.endswith(".npy"):
                    continue
                with z.open(item) as fh:
                    major, _ = np.lib.format.read_magic(fh)
                    read_header = (
                        np.lib.format.read_array_header_1_0 if major == 1 else np.lib.format.read_array_header_2_0
                    )
                    shape, _, dtype = read_header(fh)  # the header only, no data
                key = item.filename[:-4]
                if dtype.hasobject:
                    pickled.append(key)  # read by the restricted unpickler, never by pickle itself
                    continue
                declared = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
                if declared > item.file_size:
                    raise CIPFormatError(path, f"key {key!r} declares {declared} bytes of {dtype} {shape} but holds "
                                         f"{item.file_size}: the file is damaged or forged")  # fmt: skip
    except CIPFormatError:
        raise
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as err:
        raise CIPFormatError(path, f"cannot read as an .npz file ({type(err).__name__}: {err})") from None
    return pickled


class _Members(dict):  # type: ignore[type-arg]
    """Flat ``key -> array`` members with ``np.load``'s ``files`` attribute."""

    @property
    def files(self) -> list[str]:
        return list(self)


def _read_pickled(path: Path) -> _Members:
    """The parser's pickled layout, flattened to the pickle-free keys: ``<field>/<subject>/<sequence>/<rep>``
    arrays and ``metadata`` as a JSON string. Only :func:`~imubench.safe_pickle.restricted_load` unpickles."""
    import json
    import zipfile

    from imubench.safe_pickle import UnsafePickleError, restricted_load

    out = _Members()
    with zipfile.ZipFile(path) as z:
        for item in z.infolist():
            if not item.filename.endswith(".npy"):
                continue
            key = item.filename[:-4]
            with z.open(item) as fh:
                major, _ = np.lib.format.read_magic(fh)
                read_header = np.lib.format.read_array_header_1_0 if major == 1 else np.lib.format.read_array_header_2_0
                shape, fortran, dtype = read_header(fh)
                if not dtype.hasobject:
                    fh.seek(0)  # a plain member: read it whole from its start, never through pickle
                    out[key] = np.lib.format.read_array(fh, allow_pickle=False)
                    continue
                try:  # a member cannot rebuild more array bytes than it stores
                    value = restricted_load(fh, max_bytes=item.file_size)
                except UnsafePickleError as err:
                    raise CIPFormatError(path, f"key {key!r}: {err}; nothing was run and nothing was written") from None
                except InputError as err:
                    raise CIPFormatError(path, f"key {key!r}: {err}") from None
            value = value.item() if isinstance(value, np.ndarray) and value.shape == () else value
            if key == "metadata":
                out[key] = np.array(json.dumps(value if isinstance(value, dict) else {}, default=str))
            elif key in NPZ_KEYS:
                if not isinstance(value, dict):
                    raise CIPFormatError(path, f"key {key!r} holds {type(value).__name__}; expected the parser's "
                                         "nested dict {subject: {sequence: {repetition: array}}}")  # fmt: skip
                for subject, sequences in value.items():
                    for sequence, reps in dict(sequences).items():
                        for rep, array in dict(reps).items():
                            out[f"{key}/{subject}/{sequence}/{rep}"] = array
    return out


def _tables(path: Path, data: Any) -> dict[str, dict[str, dict[str, dict[str, str]]]]:
    """``{field: {subject: {sequence: {repetition: npz key}}}}`` from the flat keys."""
    tables: dict[str, dict[str, dict[str, dict[str, str]]]] = {k: {} for k in NPZ_KEYS}
    for key in data.files:
        parts = key.split("/")
        if len(parts) == 4 and parts[0] in tables:
            tables[parts[0]].setdefault(parts[1], {}).setdefault(parts[2], {})[parts[3]] = key
    for k in NPZ_KEYS:
        if not tables[k]:
            raise CIPFormatError(path, f"no key {k + '/<subject>/<sequence>/<repetition>'!r}; expected the pickle-free "
                                 f"layout of the parser's output with fields {NPZ_KEYS} (docs/cip-npz.md)")  # fmt: skip
    return tables


def read_npz(path: Path, kind: str) -> tuple[dict[str, Any], Iterator[NpzTrial]]:
    """Open a parsed CIP npz (the parser's pickled layout, or the pickle-free one); returns ``(metadata dict,
    iterator of NpzTrial in sorted order)``.

    Raises :class:`CIPFormatError` naming the file if a pickled member names anything but arrays in plain
    containers, declares more data than it holds, lacks keys, the rate is not 60 Hz or the segment count does not
    match ``kind`` (9 Ergowear, 17 MTw).
    """
    import json

    pickled = _check_members(path)
    try:
        data = _read_pickled(path) if pickled else np.load(path, allow_pickle=False)
    except CIPFormatError:
        raise
    except Exception as err:
        raise CIPFormatError(path, f"cannot read as an .npz file ({type(err).__name__}: {err})") from None
    tables = _tables(path, data)
    meta: dict[str, Any] = {}
    if "metadata" in data.files:
        m = data["metadata"]
        try:
            meta = json.loads(str(m.item())) if m.dtype.kind == "U" and m.ndim == 0 else {}
        except ValueError:
            raise CIPFormatError(path, "key 'metadata' is not a JSON string") from None
        meta = meta if isinstance(meta, dict) else {}
    freq = meta.get("freq")
    if freq is not None and not (isinstance(freq, int | float) and abs(float(freq) - FS_OUT) <= 1e-6):
        raise CIPFormatError(path, f"metadata freq is {freq!r} Hz; expected {FS_OUT} Hz (the parser default)")
    n_seg = N_SEGMENTS[kind]

    def trials() -> Iterator[NpzTrial]:
        for subject in sorted(tables["segs_ori"]):
            for sequence in sorted(tables["segs_ori"][subject]):
                for rep in sorted(tables["segs_ori"][subject][sequence]):
                    arrays = {}
                    for k in NPZ_KEYS:
                        try:
                            arrays[k] = np.asarray(data[tables[k][subject][sequence][rep]], dtype=np.float64)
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
