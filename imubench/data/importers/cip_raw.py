"""Parsers of the raw CIP files: Ergowear numbered ``.txt`` files and MTw ``;``-separated CSVs.

Both parsers return :class:`RawImu`: readings on a regular packet grid in the *raw* sensor axes and
units (Ergowear acc m/s², gyr rad/s, mag µT; MTw acc m/s² specific force, gyr rad/s, mag a.u.), with NaN
where a packet or a value is missing. Unit conversion, axis fixes and interpolation happen later in
:mod:`imubench.data.importers.cip`. Every malformed input raises :class:`CIPFormatError` naming the file.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from imubench.data.importers.cip_common import (
    MIN_RAW_SAMPLES,
    MTW_SEGMENTS,
    MTW_SENSOR_IDS,
    SEQUENCES,
    TRIAL_DIR_RE,
    CIPFormatError,
    TrialRef,
)

Array = NDArray[np.float64]

N_ERGOWEAR_IMUS = 9
#: Fields per Ergowear row: packet index + 9 × 9 channels + timestamp, or + 9 × 10 with temperatures.
ERGOWEAR_FIELDS = (1 + 9 * 9 + 1, 1 + 9 * 10 + 1)
MTW_COUNTER_MODULUS = 1 << 16
MTW_REQUIRED_COLUMNS = (
    "PacketCounter",
    "Acc_X", "Acc_Y", "Acc_Z",
    "Gyr_X", "Gyr_Y", "Gyr_Z",
    "Mag_X", "Mag_Y", "Mag_Z",
)  # fmt: skip
#: Metadata that must agree between the sensor files of one MTw trial.
MTW_MATCHING_META = ("Update Rate", "Filter Profile", "Firmware Version")


@dataclass
class RawImu:
    """Raw readings of all sensors of one trial on a regular packet grid.

    ``acc``, ``gyr``, ``mag`` are ``(N, S, 3)`` float64 in raw axes/units, NaN where missing;
    ``time`` is ``(N,)`` seconds from the first packet; ``packets`` the ``(N,)`` unwrapped counters;
    ``sources`` the files read (for error messages).
    """

    acc: Array
    gyr: Array
    mag: Array
    time: Array
    packets: NDArray[np.int64]
    sources: list[Path]

    @property
    def n_missing(self) -> int:
        """Number of (sample, sensor) pairs with at least one missing value."""
        bad = ~np.isfinite(self.acc).all(-1) | ~np.isfinite(self.gyr).all(-1) | ~np.isfinite(self.mag).all(-1)
        return int(bad.sum())


# --------------------------------------------------------------------------------------------- discovery


def iter_trial_dirs(root: Path, kind: str) -> Iterator[TrialRef]:
    """Walk ``root`` for trial folders ``subjectXX_<seq>_<rep>[_extra]`` (sorted, deterministic).

    MTw trees ``trials_extra_indoors`` / ``trials_extra_outdoors`` reuse subject and trial names, so
    their repetitions get the suffix ``-indoors`` / ``-outdoors`` to keep trial ids unique.
    """
    for dirpath, dirnames, _files in os.walk(root):
        dirnames.sort()
        path = Path(dirpath)
        m = TRIAL_DIR_RE.match(path.name)
        if not m or m.group(2) not in SEQUENCES:
            continue
        dirnames[:] = []  # a trial folder holds files, not more trials
        subject, sequence, rep, extra = m.group(1), m.group(2), m.group(3), m.group(4) or ""
        if kind == "mtwawinda":
            for part in path.relative_to(root).parts:
                tag = re.match(r"^trials_extra_(\w+)$", part)
                if tag:
                    rep = f"{rep}-{tag.group(1)}"
        yield TrialRef(kind=kind, path=path, subject=subject, sequence=sequence, repetition=rep, extra=extra)


# --------------------------------------------------------------------------------------------- counters


def unwrap_counter(counter: NDArray[np.int64], modulus: int | None, path: Path) -> NDArray[np.int64]:
    """Unwrap a packet counter that wraps at ``modulus`` (``None``: it must never go back).

    A drop of more than half the modulus is a wrap; any other decrease is an error naming ``path``.
    Repeated values are kept (callers drop duplicate packets).
    """
    c = np.asarray(counter, dtype=np.int64)
    d = np.diff(c)
    wraps = np.zeros_like(d) if modulus is None else (d < -modulus // 2).astype(np.int64) * modulus
    unwrapped = np.concatenate([c[:1], c[0] + np.cumsum(d + wraps)]) if c.size else c
    back = np.flatnonzero(np.diff(unwrapped) < 0)
    if back.size:
        i = int(back[0])
        raise CIPFormatError(
            path,
            f"packet counter goes back from {int(c[i])} to {int(c[i + 1])} at data row {i + 2}; "
            "expected increasing packet counters" + ("" if modulus is None else f" (wrapping at {modulus})"),
        )
    return unwrapped


#: A packet grid may be at most this many times longer than the rows actually present (plus a margin): a
#: larger span means a corrupt counter, and allocating it could take terabytes.
MAX_GRID_FACTOR = 4
GRID_MARGIN = 10_000


def _reindex(packets: NDArray[np.int64], values: Array, lo: int, hi: int, where: Path | None = None) -> Array:
    """Place ``values`` (rows keyed by unique increasing ``packets``) on the grid ``lo..hi``, NaN elsewhere.

    The grid size is checked against the rows present before it is allocated.
    """
    n = hi - lo + 1
    if n > MAX_GRID_FACTOR * len(packets) + GRID_MARGIN:
        jump = int(np.argmax(np.diff(packets))) if len(packets) > 1 else 0
        raise CIPFormatError(
            where or Path("."),
            f"packet counters span {n} packets for {len(packets)} rows (largest "
            f"jump {int(packets[jump])} -> {int(packets[min(jump + 1, len(packets) - 1)])}); "
            f"expected at most {MAX_GRID_FACTOR}x as many packets as rows: a corrupt packet counter",
        )
    out = np.full((hi - lo + 1, *values.shape[1:]), np.nan)
    keep = (packets >= lo) & (packets <= hi)
    out[packets[keep] - lo] = values[keep]
    return out


def _dedupe(packets: NDArray[np.int64]) -> NDArray[np.bool_]:
    """Mask keeping the first row of each repeated packet counter."""
    keep = np.ones(packets.shape, dtype=bool)
    keep[1:] = np.diff(packets) != 0
    return keep


# --------------------------------------------------------------------------------------------- Ergowear


def ergowear_files(folder: Path) -> list[Path]:
    """The numbered text files ``0.txt, 1.txt, …`` of an Ergowear trial, in numeric order."""
    files = [p for p in folder.iterdir() if p.suffix == ".txt" and p.stem.isdigit()]
    if not files:
        raise CIPFormatError(folder, "no numbered Ergowear data files (0.txt, 1.txt, ...) in the trial folder")
    return sorted(files, key=lambda p: int(p.stem))


def _read_ergowear_file(path: Path, n_fields: int | None) -> tuple[Array, int]:
    text = path.read_text(encoding="utf-8", errors="replace")
    rows = [line.split(",") for line in text.splitlines() if line.strip()]
    if not rows:
        raise CIPFormatError(path, "empty Ergowear data file (truncated?); expected comma-separated rows")
    expected = n_fields or len(rows[0])
    if expected not in ERGOWEAR_FIELDS:
        raise CIPFormatError(
            path,
            f"line 1 has {expected} comma-separated fields; expected {ERGOWEAR_FIELDS[0]} (packet, 9 IMUs × "
            f"acc/gyr/mag xyz, timestamp ns) or {ERGOWEAR_FIELDS[1]} (with one temperature per IMU)",
        )
    for i, r in enumerate(rows):
        if len(r) != expected:
            last = " (the file looks truncated)" if i == len(rows) - 1 else ""
            raise CIPFormatError(path, f"line {i + 1} has {len(r)} fields, expected {expected}{last}")
    try:
        arr = np.array(rows, dtype=np.float64)
    except ValueError:
        for i, r in enumerate(rows):
            try:
                np.array(r, dtype=np.float64)
            except ValueError:
                raise CIPFormatError(path, f"line {i + 1} has a non-numeric field; expected numbers") from None
        raise
    return arr, expected


def parse_ergowear_trial(folder: Path) -> RawImu:
    """Read an Ergowear trial folder into :class:`RawImu` (9 IMUs, ~100 Hz, raw axes and units).

    Files are concatenated in numeric order. Lost packets are re-indexed as NaN rows (their timestamps
    interpolated from the packet index), values equal to 0 count as missing, temperatures are dropped.
    Raises :class:`CIPFormatError` naming the file on a wrong field count, a non-increasing packet
    index or timestamp, or too few samples.
    """
    files = ergowear_files(folder)
    chunks, origin = [], []
    n_fields: int | None = None
    for f in files:
        arr, n_fields = _read_ergowear_file(f, n_fields)
        chunks.append(arr)
        origin.extend((f, i + 1) for i in range(len(arr)))
    data = np.concatenate(chunks)
    packets_raw = data[:, 0]
    if not np.all(np.isfinite(packets_raw)) or np.any(packets_raw != np.round(packets_raw)):
        raise CIPFormatError(files[0], "packet index (first field) must be an integer")
    try:
        packets = unwrap_counter(packets_raw.astype(np.int64), None, folder)
    except CIPFormatError as err:
        i = int(np.flatnonzero(np.diff(packets_raw) < 0)[0]) + 1
        f, line = origin[i]
        raise CIPFormatError(f, f"line {line}: {err.problem}") from None
    keep = _dedupe(packets)
    data, packets = data[keep], packets[keep]
    origin = [o for o, k in zip(origin, keep, strict=True) if k]
    stamps = data[:, -1]
    bad = np.flatnonzero(~(np.diff(stamps) > 0))
    if bad.size:
        f, line = origin[int(bad[0]) + 1]
        raise CIPFormatError(
            f,
            f"line {line}: timestamp {stamps[bad[0] + 1]:.0f} ns does not increase (previous "
            f"{stamps[bad[0]]:.0f} ns); expected strictly increasing timestamps",
        )
    n_ch = (n_fields - 2) // N_ERGOWEAR_IMUS
    imu = data[:, 1:-1].reshape(len(data), N_ERGOWEAR_IMUS, n_ch)[:, :, :9]
    imu = np.where(imu == 0.0, np.nan, imu)  # the garment writes 0 for a value it lost
    lo, hi = int(packets[0]), int(packets[-1])
    grid = _reindex(packets, imu, lo, hi, folder)
    if hi - lo + 1 < MIN_RAW_SAMPLES:
        raise CIPFormatError(folder, f"only {hi - lo + 1} samples; expected more than {MIN_RAW_SAMPLES}")
    all_packets = np.arange(lo, hi + 1)
    time_ns = np.interp(all_packets, packets, stamps)
    return RawImu(
        acc=grid[..., 0:3],
        gyr=grid[..., 3:6],
        mag=grid[..., 6:9],
        time=(time_ns - time_ns[0]) * 1e-9,
        packets=all_packets,
        sources=files,
    )


# --------------------------------------------------------------------------------------------- MTw


@dataclass
class MTwFile:
    """One parsed MTw sensor CSV: metadata, counters and the 9 channels (raw units)."""

    path: Path
    sensor_id: str
    meta: dict[str, str]
    counter: NDArray[np.int64]
    values: Array  # (N, 9): acc xyz, gyr xyz, mag xyz


def mtw_sensor_id(path: Path) -> str:
    """Sensor ID (upper-case hex) from a file name ``<trial>_<sensorid>.csv``."""
    return path.stem.rsplit("_", 1)[-1].upper()


def parse_mtw_csv(path: Path) -> MTwFile:
    """Parse one MTw CSV: ``// key: value`` metadata lines, a ``;`` header, ``;`` data rows.

    Raises :class:`CIPFormatError` naming the file on a missing header or column, a row with the wrong
    number of fields (e.g. a truncated last line), non-numeric values, or too few rows.
    """
    meta: dict[str, str] = {}
    header: list[str] | None = None
    rows: list[list[str]] = []
    first_row_line = 0
    with open(path, encoding="utf-8", errors="replace") as fh:
        for lineno, line in enumerate(fh, start=1):
            line = line.strip()
            if not line:
                continue
            if line.startswith("//"):
                key, _, value = line[2:].partition(":")
                meta[key.strip()] = value.strip()
            elif header is None:
                header = [h.strip() for h in line.split(";")]
                first_row_line = lineno + 1
            else:
                rows.append(line.split(";"))
    if header is None:
        raise CIPFormatError(path, "no header row (expected 'PacketCounter;Acc_X;...'); the file looks truncated")
    missing = [c for c in MTW_REQUIRED_COLUMNS if c not in header]
    if missing:
        raise CIPFormatError(path, f"header lacks columns {missing}; found {header}")
    if len(rows) < MIN_RAW_SAMPLES:
        raise CIPFormatError(path, f"only {len(rows)} data rows; expected more than {MIN_RAW_SAMPLES} (truncated?)")
    for i, r in enumerate(rows):
        if len(r) != len(header):
            last = " (the file looks truncated)" if i == len(rows) - 1 else ""
            raise CIPFormatError(
                path, f"data row {i + 1} (line ~{first_row_line + i}) has {len(r)} fields, expected {len(header)}{last}"
            )
    cols = [header.index(c) for c in MTW_REQUIRED_COLUMNS]
    try:
        arr = np.array([[r[c] for c in cols] for r in rows], dtype=np.float64)
    except ValueError:
        raise CIPFormatError(path, "a data row holds a non-numeric value; expected numbers") from None
    if np.any(arr[:, 0] != np.round(arr[:, 0])) or np.any(arr[:, 0] < 0):
        raise CIPFormatError(path, "PacketCounter must hold non-negative integers")
    return MTwFile(path, mtw_sensor_id(path), meta, arr[:, 0].astype(np.int64), arr[:, 1:])


def _update_rate(f: MTwFile) -> float | None:
    m = re.match(r"^\s*([0-9.]+)\s*Hz", f.meta.get("Update Rate", ""))
    return float(m.group(1)) if m else None


def parse_mtw_trial(folder: Path, expected_rate: float = 60.0) -> RawImu:
    """Read the 17 sensor CSVs of an MTw trial into :class:`RawImu` (MTw segment order, 60 Hz).

    Packet counters are unwrapped (16-bit) jointly, all sensors are cropped to their common packet
    range, lost packets become NaN rows. Raises :class:`CIPFormatError` on an unknown or duplicate
    sensor ID, a missing sensor, mismatching metadata, a wrong update rate or disjoint packet ranges.
    """
    csvs = sorted(p for p in folder.iterdir() if p.suffix.lower() == ".csv")
    if not csvs:
        raise CIPFormatError(folder, "no MTw sensor files (<trial>_<sensorid>.csv) in the trial folder")
    by_segment: dict[str, MTwFile] = {}
    for p in csvs:
        sid = mtw_sensor_id(p)
        seg = MTW_SENSOR_IDS.get(sid)
        if seg is None:
            raise CIPFormatError(p, f"unknown sensor ID {sid!r}; expected one of {sorted(MTW_SENSOR_IDS)}")
        if seg in by_segment:
            raise CIPFormatError(p, f"second file for sensor {sid} ({seg}); first was {by_segment[seg].path.name}")
        by_segment[seg] = parse_mtw_csv(p)
    absent = [f"{sid} ({seg})" for sid, seg in MTW_SENSOR_IDS.items() if seg not in by_segment]
    if absent:
        raise CIPFormatError(folder, f"missing sensor files for {absent}; expected all 17 MTw sensors")
    files = [by_segment[s] for s in MTW_SEGMENTS]
    ref = files[0]
    for f in files[1:]:
        for key in MTW_MATCHING_META:
            if f.meta.get(key) != ref.meta.get(key):
                raise CIPFormatError(
                    f.path, f"metadata {key!r} is {f.meta.get(key)!r} but {ref.path.name} has {ref.meta.get(key)!r}"
                )
    rate = _update_rate(ref)
    if rate is not None and abs(rate - expected_rate) > 0.5:
        raise CIPFormatError(ref.path, f"Update Rate is {rate} Hz; expected {expected_rate} Hz")
    # Unwrap each file, then shift whole wraps so every sensor starts near the first one: the sensors
    # of one trial start within a few packets of each other, possibly on both sides of a wrap.
    unwrapped = []
    start0 = None
    for f in files:
        u = unwrap_counter(f.counter, MTW_COUNTER_MODULUS, f.path)
        if start0 is None:
            start0 = int(u[0])
        u = u + MTW_COUNTER_MODULUS * round((start0 - int(u[0])) / MTW_COUNTER_MODULUS)
        unwrapped.append(u)
    lo = max(int(u[0]) for u in unwrapped)
    hi = min(int(u[-1]) for u in unwrapped)
    if hi - lo + 1 < MIN_RAW_SAMPLES:
        late = files[int(np.argmax([u[0] for u in unwrapped]))]
        early = files[int(np.argmin([u[-1] for u in unwrapped]))]
        span = {f.path.name: (int(u[0]), int(u[-1])) for f, u in zip(files, unwrapped, strict=True)}
        raise CIPFormatError(
            folder,
            f"sensor files have disjoint packet ranges ({early.path.name} ends at {span[early.path.name][1]}, "
            f"{late.path.name} starts at {span[late.path.name][0]}); expected a common range of more than "
            f"{MIN_RAW_SAMPLES} packets",
        )
    stacked = []
    for f, u in zip(files, unwrapped, strict=True):
        keep = _dedupe(u)
        stacked.append(_reindex(u[keep], f.values[keep], lo, hi, f.path))
    grid = np.stack(stacked, axis=1)  # (N, 17, 9)
    fs = rate or expected_rate
    packets = np.arange(lo, hi + 1)
    return RawImu(
        acc=grid[..., 0:3],
        gyr=grid[..., 3:6],
        mag=grid[..., 6:9],
        time=(packets - lo) / fs,
        packets=packets,
        sources=[f.path for f in files],
    )
