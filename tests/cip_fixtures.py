"""Builders of small raw CIP trees in the exact file formats, from KNOWN synthetic motion.

``build_cip_tree(root, kind)`` writes ``root/Ergowear/...`` (numbered ``.txt`` files at ~100 Hz with
jittered ns timestamps, lost packets and zero-valued "missing" readings) or ``root/MTwAwinda/trials/...``
(one ``;`` CSV per sensor with ``//`` metadata and a 16-bit packet counter that wraps, sensors starting
and ending on different packets, lost packets; optional ``s2s_calibration_optim.json``), each trial with
an Xsens MVN ``.xlsx`` (sheet "Segment Orientation - Quat", heading-rotated Xsens world). The truth of
every trial (60 Hz segment orientations, T-pose relative, NWU magnetic world, and the world field) comes
back from :func:`build_cip_fixture`. Other teams use ``build_cip_tree`` to get a quick imported dataset.

Motion: the subject stands still in N-pose facing heading ``h0`` for ``MOTION_START_S`` seconds, then each
segment turns smoothly (sums of sines, < 1 Hz). Sensors read gravity, body angular rate and the Earth
field only (no linear acceleration), so the expected imported readings are known exactly.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from imubench import rotations as rot
from imubench.data import preprocess as pp
from imubench.data import segments as segsets
from imubench.data import splits as splitdefs
from imubench.data.importers.cip_common import (
    ERGOWEAR_HARD_IRON,
    ERGOWEAR_MANUAL_EULER,
    GRAVITY,
    MTW_SENSOR_IDS,
    XSENS_QUAT_SHEET,
)
from imubench.data.segments import XSENS23 as XSENS_SEGMENTS
from imubench.data.segments import XSENS_TO_ERGOWEAR
from imubench.data.segments import XSENS_TO_MTWAWINDA as XSENS_TO_MTW

Array = NDArray[np.float64]
MOTION_START_S = 6.0
FS_GT = 60.0
#: Earth field direction in NWU (dip 55° downwards); raw magnitudes differ per device.
DIP = np.radians(55.0)
FIELD = np.array([np.cos(DIP), 0.0, -np.sin(DIP)])
UP = np.array([0.0, 0.0, 1.0])


@dataclass
class TrueTrial:
    """Known truth of one fixture trial at 60 Hz from t = 0 (before trimming the calibration window)."""

    trial_id: str
    subject: str
    sequence: str
    repetition: str
    quat: Array  # (T, S, 4) segment -> NWU magnetic world, T-pose relative
    gyr: Array  # (T, S, 3) segment-frame angular rate, rad/s


@dataclass
class CIPFixture:
    """A built tree: the path to import and the truth of every trial by id."""

    path: Path
    kind: str
    truth: dict[str, TrueTrial] = field(default_factory=dict)
    s2s_json: Path | None = None


# --------------------------------------------------------------------------------------------- motion


def _segments(kind: str) -> tuple[str, ...]:
    return (segsets.ERGOWEAR if kind == "ergowear" else segsets.MTWAWINDA).segments


class _Motion:
    """Smooth known segment orientations q(t) = Rz(h0) ⊗ exp(r(t)) ⊗ Npose."""

    def __init__(self, rng: np.random.Generator, segments: tuple[str, ...], h0: float) -> None:
        s = len(segments)
        self.pose = pp.npose(segments)
        self.h0 = h0
        self.amp = rng.uniform(0.2, 0.6, size=(3, s, 3))
        self.freq = rng.uniform(0.15, 0.7, size=(3, s, 3))
        self.phase = rng.uniform(0, 2 * np.pi, size=(3, s, 3))

    def quat(self, t: Array) -> Array:
        t = np.asarray(t, dtype=np.float64)
        u = np.clip((t - MOTION_START_S) / 1.0, 0.0, 1.0)
        env = (0.5 - 0.5 * np.cos(np.pi * u))[:, None, None]  # C1 ramp from rest into motion
        arg = 2 * np.pi * self.freq[None] * t[:, None, None, None] + self.phase[None]
        r = env * np.sum(self.amp[None] * (np.sin(arg) - np.sin(self.phase[None])), axis=1)
        qz = rot.from_axis_angle(UP, self.h0)
        return rot.normalize(rot.multiply(rot.multiply(qz, rot.from_rotvec(r)), self.pose[None]))


def _body_rate(qfun, t: Array, s2s: Array | None = None, eps: float = 1e-4) -> Array:
    """Body-frame angular rate of ``qfun(t) ⊗ s2s`` by a central difference (rad/s)."""
    q0, q1 = qfun(t - eps), qfun(t + eps)
    if s2s is not None:
        q0, q1 = rot.multiply(q0, s2s[None]), rot.multiply(q1, s2s[None])
    return rot.to_rotvec(rot.multiply(rot.conjugate(q0), q1)) / (2 * eps)


def _tilt(rng: np.random.Generator, s: int, max_deg: float) -> Array:
    """Zero-yaw tilts (as from_acc returns them) of up to ``max_deg`` degrees."""
    ang = np.radians(rng.uniform(2.0, max_deg, size=s))
    az = rng.uniform(0, 2 * np.pi, size=s)
    g = np.stack([np.sin(ang) * np.cos(az), np.sin(ang) * np.sin(az), np.cos(ang)], axis=-1)
    return rot.from_acc(g)


# --------------------------------------------------------------------------------------------- writers


def write_xsens_xlsx(path: Path, q23: Array) -> None:
    """Write an MVN-like workbook with sheet "Segment Orientation - Quat" (Frame + 23 × q0..q3)."""
    import openpyxl

    wb = openpyxl.Workbook(write_only=True)
    info = wb.create_sheet("General Information")
    info.append(["MVN version", "fixture"])
    ws = wb.create_sheet(XSENS_QUAT_SHEET)
    names = [n.replace("_", " ").title() for n in XSENS_SEGMENTS]
    ws.append(["Frame"] + [f"{n} q{i}" for n in names for i in range(4)])
    flat = np.round(q23.reshape(len(q23), -1), 7)
    for k, row in enumerate(flat.tolist()):
        ws.append([k, *row])
    wb.save(path)


def _xsens_from(q: Array, kind: str, delta: float) -> Array:
    """23 Xsens segments from the dataset's segments (unmapped ones copy the pelvis), Xsens world."""
    idx = XSENS_TO_ERGOWEAR if kind == "ergowear" else XSENS_TO_MTW
    q23 = np.repeat(q[:, :1], len(XSENS_SEGMENTS), axis=1)
    q23[:, list(idx)] = q
    return rot.canonical(rot.multiply(rot.from_axis_angle(UP, delta), q23))


def _ergowear_trial(folder: Path, motion: _Motion, rng: np.random.Generator, duration: float,
                    temperature: bool) -> None:  # fmt: skip
    segs = _segments("ergowear")
    n = int(duration * 100)
    t = np.arange(n) / 100.0 + np.concatenate([[0.0], rng.uniform(-8e-4, 8e-4, n - 1)])
    manual = rot.conjugate(rot.from_euler_xyz(ERGOWEAR_MANUAL_EULER))
    s2s = rot.multiply(rot.conjugate(motion.pose), rot.multiply(_tilt(rng, len(segs), 8.0), manual))
    qs = rot.multiply(motion.quat(t), s2s[None])
    acc = rot.rotate_inverse(qs, UP) * rng.uniform(0.97, 1.03, (1, len(segs), 1))
    gyr = _body_rate(motion.quat, t, s2s) + rng.uniform(-0.03, 0.03, (1, len(segs), 3))
    mag = rot.rotate_inverse(qs, FIELD) * rng.uniform(38.0, 46.0, (1, len(segs), 1))
    acc = acc + rng.normal(0, 0.005, acc.shape)
    gyr = gyr + rng.normal(0, 0.005, gyr.shape)
    mag = mag + rng.normal(0, 0.2, mag.shape)
    # Raw garment axes as hipose documents them (cip-format.md §2), stated independently of the importer:
    # gravity vector = raw acc × (-1, +1, +1), gyr = raw × (+1, -1, -1), mag = raw × (+1, -1, -1).
    gravity_vec = -acc * GRAVITY
    raw = np.concatenate([gravity_vec * np.array([-1.0, 1.0, 1.0]), gyr * np.array([1.0, -1.0, -1.0]),
                          mag * np.array([1.0, -1.0, -1.0]) + ERGOWEAR_HARD_IRON[None]], axis=-1)  # fmt: skip
    # Rearrange to per-IMU blocks acc, gyr, mag (+ temperature).
    blocks = np.concatenate([raw[..., 0:3], raw[..., 3:6], raw[..., 6:9]], axis=-1)
    if temperature:
        blocks = np.concatenate([blocks, np.full((n, len(segs), 1), 31.5)], axis=-1)
    # A few values lost (written as 0) and a few packets lost (rows absent).
    for k in (150, 420, 611):
        blocks[k, k % len(segs), 1] = 0.0
    lost = np.zeros(n, dtype=bool)
    lost[[90, 91, 92, 310, 530, 531, 532, 533, 780]] = True
    packets = 5000 + np.arange(n)
    stamps = np.round(1.6e18 + t * 1e9).astype(np.int64)
    lines = [
        ",".join([str(p), *(f"{v:.6f}" for v in row), str(ts)])
        for p, row, ts, gone in zip(packets, blocks.reshape(n, -1), stamps, lost, strict=True)
        if not gone
    ]
    # Eleven files so that numeric order (…, 9, 10) differs from lexicographic order.
    for i, chunk in enumerate(np.array_split(np.array(lines, dtype=object), 11)):
        (folder / f"{i}.txt").write_text("\n".join(chunk) + "\n")


def _mtw_trial(folder: Path, name: str, motion: _Motion, rng: np.random.Generator, duration: float,
               s2s: Array) -> None:  # fmt: skip
    segs = _segments("mtwawinda")
    n = int(duration * FS_GT)
    lo = (1 << 16) - 250  # the counter wraps about 4 s into the trial
    ids_by_seg = {seg: sid for sid, seg in MTW_SENSOR_IDS.items()}
    for j, seg in enumerate(segs):
        start_off = int(rng.integers(0, 4))
        end_off = int(rng.integers(0, 3))
        k = np.arange(-start_off, n + end_off)  # sample index relative to the common start
        keep = np.ones(k.shape, dtype=bool)
        if j % 4 == 1:
            keep[rng.integers(40, len(k) - 40, size=2)] = False  # lost packets
        k = k[keep]
        t = k / FS_GT
        qs = rot.multiply(motion.quat(t)[:, j], s2s[j])
        acc = rot.rotate_inverse(qs, UP) * GRAVITY + rng.normal(0, 0.03, (len(k), 3))
        gyr = _body_rate(lambda tt, jj=j: motion.quat(tt)[:, jj], t, s2s[j]) + rng.normal(0, 0.003, (len(k), 3))
        mag = rot.rotate_inverse(qs, FIELD) * 0.92 + rng.normal(0, 0.003, (len(k), 3))
        q_enu = rot.multiply(rot.from_axis_angle(UP, np.pi / 2), qs)
        counter = (lo + k) % (1 << 16)
        rows = [
            ";".join([str(c), *(f"{v:.6f}" for v in vals)])
            for c, vals in zip(counter, np.concatenate([acc, gyr, mag, q_enu], axis=-1), strict=True)
        ]
        head = [
            "// Start Time: 1643723400.123",
            "// Update Rate: 60.0Hz",
            "// Filter Profile: human (46.1)",
            "// Firmware Version: 4.4.0",
            "PacketCounter;Acc_X;Acc_Y;Acc_Z;Gyr_X;Gyr_Y;Gyr_Z;Mag_X;Mag_Y;Mag_Z;Quat_q0;Quat_q1;Quat_q2;Quat_q3",
        ]
        (folder / f"{name}_{ids_by_seg[seg].lower()}.csv").write_text("\n".join(head + rows) + "\n")


def write_hipose_npz(path: Path, kind: str, truth: dict[str, TrueTrial], trim_s: float = 5.0,
                     pickled: bool = False) -> Path:  # fmt: skip
    """Write what the original parser would output for the known truth (hipose conventions, 60 Hz, trimmed),
    in the pickle-free layout imubench reads (``pickled=True``: the parser's own pickled nested dicts).

    hipose stores the accelerometer as the gravity vector (-1 g along world up at rest).
    """
    tables: dict[str, dict] = {k: {} for k in ("imus_acc", "imus_gyr", "imus_mag", "segs_ori", "imus_ori")}
    k0 = int(round(trim_s * FS_GT))
    for tt in truth.values():
        q = tt.quat[k0:]
        arrays = {
            "imus_acc": -rot.rotate_inverse(q, UP),
            "imus_gyr": tt.gyr[k0:],
            "imus_mag": rot.rotate_inverse(q, FIELD),
            "segs_ori": q,
            "imus_ori": q,
        }
        for key, arr in arrays.items():
            tables[key].setdefault(tt.subject, {}).setdefault(tt.sequence, {})[tt.repetition] = arr.astype(np.float32)
    meta = {"dataset": kind, "freq": FS_GT, "ref_angles": "tpose", "n_segments": len(_segments(kind))}
    if pickled:
        obj = {k: np.array(v, dtype=object) for k, v in tables.items()}
        np.savez(path, metadata=np.array(meta, dtype=object), **obj)
        return path
    flat = {f"{k}/{s}/{q}/{r}": a for k, t in tables.items() for s, qs in t.items() for q, rs in qs.items()
            for r, a in rs.items()}  # fmt: skip
    np.savez(path, metadata=np.array(json.dumps(meta)), **flat)
    return path


# --------------------------------------------------------------------------------------------- tree


def fixture_subjects(kind: str, n_subjects: int) -> list[str]:
    """Subjects drawn round-robin from the v1 train, val and test lists (so every split is populated)."""
    lists = splitdefs.splits_for(kind)
    order = [lists["train"], lists["val"], lists["test"]]
    out: list[str] = []
    i = 0
    while len(out) < n_subjects:
        src = order[i % 3]
        if i // 3 < len(src):
            out.append(src[i // 3])
        i += 1
    return out


def build_cip_fixture(
    root: Path,
    kind: str,
    n_subjects: int = 3,
    sequences: tuple[str, ...] = ("task", "calibration"),
    duration_s: float = 12.0,
    seed: int = 0,
    s2s_json: bool = True,
    temperature: bool = False,
) -> CIPFixture:
    """Write a raw CIP tree under ``root`` and return it with the truth of every trial.

    ``kind`` "ergowear" or "mtwawinda"; each subject gets one ``rep1`` trial per sequence of
    ``duration_s`` seconds. MTw: with ``s2s_json`` the sensors are mounted with arbitrary rotations and
    ``s2s_calibration_optim.json`` gives them; without it they are only tilted (static calibration
    recovers that). Ergowear: ``temperature`` adds the per-IMU temperature columns of newer files.
    """
    root = Path(root)
    segs = _segments(kind)
    rng = np.random.default_rng(seed)
    base = root / ("Ergowear" if kind == "ergowear" else "MTwAwinda")
    trials_root = base if kind == "ergowear" else base / "trials"
    fx = CIPFixture(path=base, kind=kind)
    s2s_all: dict[str, dict[str, list[float]]] = {}
    for subject in fixture_subjects(kind, n_subjects):
        if kind == "mtwawinda":
            if s2s_json:
                mount = rot.from_rotvec(rng.normal(0, 0.5, (len(segs), 3)))
                s2s = rot.multiply(rot.conjugate(pp.npose(segs)), mount)
            else:
                s2s = rot.multiply(rot.conjugate(pp.npose(segs)), _tilt(rng, len(segs), 10.0))
            hip = rot.conjugate(rot.multiply(pp.npose(segs), s2s))  # hipose: q_seg(N) = q_sensor ⊗ hip
            ids_by_seg = {seg: sid for sid, seg in MTW_SENSOR_IDS.items()}
            s2s_all[subject] = {ids_by_seg[s]: hip[i].round(9).tolist() for i, s in enumerate(segs)}
        for sequence in sequences:
            name = f"{subject}_{sequence}_rep1"
            folder = trials_root / subject / f"{subject}_{sequence}" / name
            folder.mkdir(parents=True, exist_ok=True)
            motion = _Motion(rng, segs, h0=float(rng.uniform(-np.pi, np.pi)))
            if kind == "ergowear":
                _ergowear_trial(folder, motion, rng, duration_s, temperature)
            else:
                _mtw_trial(folder, name, motion, rng, duration_s, s2s)
            t = np.arange(int(duration_s * FS_GT)) / FS_GT
            q = motion.quat(t)
            write_xsens_xlsx(folder / f"{name}.xlsx", _xsens_from(q, kind, delta=float(rng.uniform(-3, 3))))
            fx.truth[name] = TrueTrial(name, subject, sequence, "rep1", q, _body_rate(motion.quat, t))
    if kind == "mtwawinda" and s2s_json:
        fx.s2s_json = base / "s2s_calibration_optim.json"
        fx.s2s_json.write_text(json.dumps(s2s_all, indent=1))
    return fx


def build_cip_tree(root: Path, kind: str, n_subjects: int = 3, **kwargs: object) -> Path:
    """Write a small raw CIP tree (see :func:`build_cip_fixture`) and return the folder to import."""
    return build_cip_fixture(root, kind, n_subjects=n_subjects, **kwargs).path  # type: ignore[arg-type]


def measure(n_subjects: int = 3) -> list[str]:
    """Import fixture trees and report ground-truth recovery (QAD, deg) and acc consistency (g) per kind."""
    import os
    import tempfile
    import time

    from imubench import metrics
    from imubench.data.dataset import Dataset
    from imubench.data.importers.cip import import_cip

    lines = []
    cases = [("ergowear", {"temperature": True, "seed": 1}), ("mtwawinda", {"seed": 2}),
             ("mtwawinda", {"seed": 3, "s2s_json": False})]  # fmt: skip
    for kind, kw in cases:
        d = Path(tempfile.mkdtemp())
        os.environ["IMUBENCH_HOME"] = str(d / "home")
        fx = build_cip_fixture(d / "CIP", kind, n_subjects=n_subjects, **kw)  # type: ignore[arg-type]
        t0 = time.perf_counter()
        rep = import_cip(kind, d / "CIP", progress=False)
        wall = time.perf_counter() - t0
        ds = Dataset(rep.dest)
        errs, accs = [], []
        for tid in ds.trial_ids:
            tr = ds.trial(tid)
            errs.append(metrics.qad(tr.quat, fx.truth[tid].quat[300 : 300 + tr.n_samples], degrees=True).ravel())
            accs.append(np.linalg.norm(tr.acc - rot.rotate_inverse(tr.quat.astype(float), UP), axis=-1).ravel())
        e, a = np.concatenate(errs), np.concatenate(accs)
        lines.append(
            f"{kind} {kw}: {rep.n_imported} trials, {rep.n_skipped} skipped, import {wall:.2f} s; "
            f"GT QAD mean {e.mean():.3f} max {e.max():.3f} deg; |acc - q*up| mean {a.mean():.4f} g"
        )
    return lines


if __name__ == "__main__":
    print("\n".join(measure()))
