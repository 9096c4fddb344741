"""Shared facts and the error type of the CIP importer (see ``reference/cip-format.md`` §1–§3).

Every constant here is a documented fact of the CIP dataset or of the original authors' parser
(hipose), restated in the suite's conventions: quaternions ``(w, x, y, z)`` segment→world, NWU world,
accelerometer as specific force (a resting sensor reads +1 g along world up).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from imubench.errors import InputError

#: Standard gravity (m/s²) used to convert raw accelerometer readings to g.
GRAVITY = 9.80665

KINDS = ("ergowear", "mtwawinda")
DATASET_NAMES = {"ergowear": "cip-ergowear", "mtwawinda": "cip-mtwawinda"}
N_SEGMENTS = {"ergowear": 9, "mtwawinda": 17}
#: Output sampling rate (Hz) of both imported datasets, the Xsens MVN ground-truth rate.
FS_OUT = 60.0
#: Nominal raw rate of the Ergowear garment (Hz) and the tolerance of the rate check.
ERGOWEAR_FS_RAW = 100.0
ERGOWEAR_FS_TOLERANCE = 5.0
#: The first seconds of every trial are the static N-pose calibration window.
CALIB_WINDOW_S = 5.0
#: Samples (60 Hz) averaged for the heading reset.
HEADING_SAMPLES = 60
#: A trial needs at least this many raw samples, and this much data after trimming.
MIN_RAW_SAMPLES = 50
MIN_TRIMMED_S = 5.0

SEQUENCES = ("task", "circuit", "sequence", "random", "validation", "calibration")

#: The 17 MTw segment names of the parser in the fixed MTw order.
MTW_SEGMENTS = (
    "pelvis", "stern", "head",
    "right_shoulder", "right_upper_arm", "right_forearm", "right_hand",
    "left_shoulder", "left_upper_arm", "left_forearm", "left_hand",
    "right_upper_leg", "right_lower_leg", "right_foot",
    "left_upper_leg", "left_lower_leg", "left_foot",
)  # fmt: skip

#: Ergowear IMU order as the files store it (repo names s1, t4, head, rua, rla, rh, lua, lla, lh).
ERGOWEAR_IMUS = ("s1", "t4", "head", "rua", "rla", "rh", "lua", "lla", "lh")

#: MTw sensor ID (upper-case hex) -> segment name.
MTW_SENSOR_IDS = {
    "00B45C23": "right_hand",
    "00B45C24": "right_foot",
    "00B45C25": "left_shoulder",
    "00B45C26": "left_upper_arm",
    "00B45C27": "left_forearm",
    "00B45C28": "left_hand",
    "00B45C29": "head",
    "00B45C2A": "stern",
    "00B45C2B": "right_upper_leg",
    "00B45C2C": "left_upper_leg",
    "00B45C2D": "pelvis",
    "00B45C2E": "right_lower_leg",
    "00B45C2F": "right_shoulder",
    "00B45C30": "right_forearm",
    "00B45C31": "left_foot",
    "00B45C33": "left_lower_leg",
    "00B45C34": "right_upper_arm",
}

#: Offline hard-iron offsets of the 9 Ergowear magnetometers (raw axes, µT), IMU order.
ERGOWEAR_HARD_IRON = np.array(
    [
        (4.0062, 21.93675, -15.75590),
        (10.4723, 6.63245, -32.30247),
        (19.8107, 27.14950, -48.31928),
        (24.2664, 15.32335, -10.71130),
        (18.0419, 33.62995, -18.57780),
        (9.6640, 13.97360, -3.14225),
        (24.0945, 37.34183, -13.39435),
        (9.5920, 15.46360, -21.30920),
        (2.6532, 9.93810, -15.85080),
    ]
)

# Raw-axis fixes to the suite's NWU-aligned sensor frame. hipose multiplies Ergowear acc by
# (-1, +1, +1) to get the *gravity* vector; the specific force is its negative, (+1, -1, -1), the same
# half-turn about x that hipose applies to gyr and mag. MTw acc is already specific force (hipose negates
# it to get gravity), so nothing changes for MTw.
ERGOWEAR_AXES = np.array([1.0, -1.0, -1.0])
MTW_AXES = np.array([1.0, 1.0, 1.0])

#: Manual sensor->segment pre-alignment of the Ergowear IMUs, intrinsic XYZ Euler angles (rad).
_BACK = (-np.pi / 2, 0.0, np.pi / 2)
_RARM = (-np.pi / 2, 0.0, 0.0)
_LARM = (-np.pi / 2, 0.0, np.pi)
ERGOWEAR_MANUAL_EULER = np.array([_BACK, _BACK, _BACK, _RARM, _RARM, _RARM, _LARM, _LARM, _LARM])

#: Segments whose N-pose frame turns into the T-pose frame by right-multiplying Rx(sign·π/2).
ERGOWEAR_ARM_SIGNS = np.array([0, 0, 0, 1, 1, 1, -1, -1, -1], dtype=float)
MTW_ARM_SIGNS = np.array([0, 0, 0, 0, 1, 1, 1, 0, -1, -1, -1, 0, 0, 0, 0, 0, 0], dtype=float)

XSENS_QUAT_SHEET = "Segment Orientation - Quat"

TRIAL_DIR_RE = re.compile(r"^(subject\d{2})_([a-z]+)_([A-Za-z0-9]+)(?:_(.*))?$")
DATA_FILE_NAMES = {"ergowear": "ErgowearDataset.npz", "mtwawinda": "MTwAwindaDataset.npz"}
S2S_JSON_NAME = "s2s_calibration_optim.json"


class CIPFormatError(InputError):
    """A CIP input file is malformed; the message names the file and what was expected."""

    def __init__(self, path: str | Path, problem: str) -> None:
        self.path = Path(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


@dataclass(frozen=True)
class TrialRef:
    """One trial folder of a raw CIP tree."""

    kind: str
    path: Path
    subject: str
    sequence: str
    repetition: str
    extra: str = ""

    @property
    def trial_id(self) -> str:
        """Canonical trial id ``subjectXX_<sequence>_<repetition>``."""
        return f"{self.subject}_{self.sequence}_{self.repetition}"


def check_kind(kind: str) -> str:
    """Validate ``kind`` ("ergowear" | "mtwawinda", case-insensitive) and return it lower-cased."""
    k = kind.lower().removeprefix("cip-")
    if k not in KINDS:
        raise InputError(f"unknown CIP kind {kind!r}; expected one of {KINDS}")
    return k
