"""Forward kinematics: segment orientations → 3D keypoint positions (float64 numpy reference).

The model is the CIP/hipose one (``reference/cip-format.md`` §6): every bone is a fixed vector in its
driving segment's frame, rotated into the world by that segment's orientation, and the keypoints are the
bone ends walked out from the root (the pelvis). Segment frames are aligned with the NWU world in the
T-pose (the suite's convention: every reference orientation is identity there), so a bone's direction in
its segment frame *is* its world direction in the T-pose: spine and head up (+z), right arm to the right
(−y), left arm to the left (+y), legs down (−z), feet forward (+x). Dummy bones (scapulae, hips) have no
sensor; they ride on a parent segment with the fixed rotation §6 gives: the scapulae point sideways and
10° down (π/1.8 = 100° about z, composed with the spine's up-turn), the hips straight sideways.

Quaternions are ``(w, x, y, z)``, rotating segment → NWU world; positions are metres in the world frame,
with the root keypoint at the origin (or at a given root trajectory). The torch twin is
:mod:`imubench.body.kinematics_torch` (same skeletons, same results to 1e-12 in float64).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from imubench import rotations as rot
from imubench.data.segments import ERGOWEAR, MTWAWINDA, SegmentSet
from imubench.errors import InputError, UnknownNameError
from imubench.rotations_numba import qrotate

Array = NDArray[np.float64]

#: Centimetres per metre: position errors are reported in cm.
CM = 100.0

# §6: the scapular dummy is the spine's orientation ⊗ Rz(∓π/1.8); with the spine's up-turn that puts the
# bone sideways and (π/1.8 − π/2) = 10° below horizontal.
_SCAP_DOWN = math.pi / 1.8 - math.pi / 2
_RIGHT_SCAPULA = (0.0, -math.cos(_SCAP_DOWN), -math.sin(_SCAP_DOWN))
_LEFT_SCAPULA = (0.0, math.cos(_SCAP_DOWN), -math.sin(_SCAP_DOWN))
_UP, _DOWN, _FORWARD = (0.0, 0.0, 1.0), (0.0, 0.0, -1.0), (1.0, 0.0, 0.0)
_RIGHT, _LEFT = (0.0, -1.0, 0.0), (0.0, 1.0, 0.0)  # NWU: y points west, the body's left in the T-pose

#: Lengths (m) of the dummy bones, which have no entry in the segment sets (§6).
DUMMY_LENGTHS = {"ergowear": {"scapula": 0.15}, "mtwawinda": {"scapula": 0.05, "hip": 0.10}}


class KinematicsError(InputError):
    """Forward kinematics cannot be set up or applied as asked; the message names what and what was expected."""


@dataclass(frozen=True)
class Bone:
    """One bone: from keypoint ``start`` to keypoint ``end``, along ``direction`` (unit, in the frame of
    segment ``segment``) for ``length`` metres. ``dummy`` bones have no sensor of their own."""

    name: str
    segment: int
    start: int
    end: int
    direction: tuple[float, float, float]
    length: float
    dummy: bool = False


@dataclass(frozen=True)
class Skeleton:
    """The kinematic model of one segment set: its segments, named keypoints and bones (root first).

    Bones are in walking order (a bone's start keypoint is the root or the end of an earlier bone), so
    one pass over them places every keypoint.
    """

    name: str
    segments: tuple[str, ...]
    keypoints: tuple[str, ...]
    bones: tuple[Bone, ...]
    root: int = 0

    def __post_init__(self) -> None:
        placed = {self.root}
        for b in self.bones:
            if b.start not in placed:
                raise KinematicsError(f"skeleton {self.name!r}: bone {b.name!r} starts at an unplaced keypoint")
            if b.end in placed:
                raise KinematicsError(f"skeleton {self.name!r}: keypoint {self.keypoints[b.end]!r} placed twice")
            placed.add(b.end)
        if len(placed) != len(self.keypoints):
            raise KinematicsError(f"skeleton {self.name!r}: {len(self.keypoints) - len(placed)} keypoint(s) unplaced")

    @property
    def n_keypoints(self) -> int:
        return len(self.keypoints)

    @property
    def bone_names(self) -> tuple[str, ...]:
        return tuple(b.name for b in self.bones)

    def default_lengths(self) -> Array:
        """Default bone lengths ``(B,)`` in metres, in bone order."""
        return np.array([b.length for b in self.bones])

    def lengths(self, lengths: Mapping[str, float] | ArrayLike | None = None, scale: float = 1.0) -> Array:
        """Bone lengths ``(B,)`` (m): the defaults, overridden by ``lengths`` (bone name → m, or a full
        ``(B,)`` array), all multiplied by ``scale`` (e.g. subject height / 1.71 m)."""
        out = self.default_lengths()
        if isinstance(lengths, Mapping):
            unknown = sorted(set(lengths) - set(self.bone_names))
            if unknown:
                raise KinematicsError(f"unknown bone(s) {unknown} for skeleton {self.name!r}; "
                                      f"expected names from {list(self.bone_names)}")  # fmt: skip
            for i, name in enumerate(self.bone_names):
                if name in lengths:
                    out[i] = float(lengths[name])
        elif lengths is not None:
            arr = np.asarray(lengths, dtype=np.float64)
            if arr.shape != out.shape:
                raise KinematicsError(f"lengths for skeleton {self.name!r} must have shape {out.shape} "
                                      f"(one per bone), got {arr.shape}")  # fmt: skip
            out = arr.copy()
        out = out * float(scale)
        if not np.all(np.isfinite(out)) or np.any(out < 0):
            raise KinematicsError(f"bone lengths must be finite and non-negative metres, got {out.tolist()}")
        return out

    def local_bones(self, lengths: Mapping[str, float] | ArrayLike | None = None, scale: float = 1.0) -> Array:
        """Bone vectors ``(B, 3)`` in their driving segments' frames (m)."""
        return np.array([b.direction for b in self.bones]) * self.lengths(lengths, scale)[:, None]

    @cached_property
    def bone_segments(self) -> NDArray[np.int64]:
        """Index of the driving segment of every bone ``(B,)``."""
        return np.array([b.segment for b in self.bones], dtype=np.int64)

    @cached_property
    def bone_starts(self) -> NDArray[np.int64]:
        """Start keypoint of every bone ``(B,)``."""
        return np.array([b.start for b in self.bones], dtype=np.int64)

    @cached_property
    def bone_ends(self) -> NDArray[np.int64]:
        """End keypoint of every bone ``(B,)``."""
        return np.array([b.end for b in self.bones], dtype=np.int64)

    @cached_property
    def keypoint_segments(self) -> tuple[frozenset[int], ...]:
        """For each keypoint, the segments whose orientation moves it (those on its path from the root)."""
        deps: dict[int, frozenset[int]] = {self.root: frozenset()}
        for b in self.bones:
            deps[b.end] = deps[b.start] | {b.segment}
        return tuple(deps[k] for k in range(self.n_keypoints))

    def keypoint(self, name: str) -> int:
        """Index of keypoint ``name``; a clear error for unknown names."""
        try:
            return self.keypoints.index(name)
        except ValueError:
            raise UnknownNameError.of(f"keypoint of skeleton {self.name!r}", name, self.keypoints) from None


def _make(segset: SegmentSet, keypoints: Sequence[str],
          spec: Sequence[tuple[str, str, str, str, tuple[float, float, float]]]) -> Skeleton:  # fmt: skip
    """Build a skeleton from ``(bone, driving segment, start keypoint, end keypoint, direction)`` rows.

    A bone named like a segment takes that segment's default length; the others are dummies.
    """
    seg_len = dict(zip(segset.segments, segset.lengths, strict=True))
    dummy = DUMMY_LENGTHS[segset.name]
    bones = []
    for name, seg, start, end, direction in spec:
        is_dummy = name not in seg_len
        length = dummy[name.split("_", 1)[1]] if is_dummy else seg_len[name]
        bones.append(Bone(name, segset.index(seg), keypoints.index(start), keypoints.index(end), direction,
                          length, is_dummy))  # fmt: skip
    return Skeleton(segset.name, segset.segments, tuple(keypoints), tuple(bones))


def _arm(side: str, origin: str, scap_segment: str, with_clavicle: bool) -> list[tuple]:
    d = _RIGHT if side == "right" else _LEFT
    scap = _RIGHT_SCAPULA if side == "right" else _LEFT_SCAPULA
    first = f"{side}_clavicle" if with_clavicle else f"{side}_shoulder"
    rows = [(f"{side}_scapula", scap_segment, origin, first, scap)]
    if with_clavicle:
        rows.append((f"{side}_shoulder", f"{side}_shoulder", first, f"{side}_shoulder", d))
    return rows + [
        (f"{side}_upper_arm", f"{side}_upper_arm", f"{side}_shoulder", f"{side}_elbow", d),
        (f"{side}_forearm", f"{side}_forearm", f"{side}_elbow", f"{side}_wrist", d),
        (f"{side}_hand", f"{side}_hand", f"{side}_wrist", f"{side}_fingertips", d),
    ]


def _leg(side: str) -> list[tuple]:
    return [
        (f"{side}_hip", "pelvis", "pelvis", f"{side}_hip", _RIGHT if side == "right" else _LEFT),
        (f"{side}_upper_leg", f"{side}_upper_leg", f"{side}_hip", f"{side}_knee", _DOWN),
        (f"{side}_lower_leg", f"{side}_lower_leg", f"{side}_knee", f"{side}_ankle", _DOWN),
        (f"{side}_foot", f"{side}_foot", f"{side}_ankle", f"{side}_toes", _FORWARD),
    ]


#: 9 segments, 12 keypoints (hipose's Ergowear order).
ERGOWEAR_SKELETON = _make(
    ERGOWEAR,
    ("pelvis", "t12", "neck", "right_shoulder", "right_elbow", "right_wrist", "left_shoulder", "left_elbow",
     "left_wrist", "head_top", "right_fingertips", "left_fingertips"),
    [("pelvis", "pelvis", "pelvis", "t12", _UP), ("t8", "t8", "t12", "neck", _UP),
     ("neck", "neck", "neck", "head_top", _UP),
     *_arm("right", "neck", "t8", False), *_arm("left", "neck", "t8", False)],
)  # fmt: skip

#: 17 segments, 22 keypoints (hipose's MTw order: the 17 segment origins, then the distal ends).
MTWAWINDA_SKELETON = _make(
    MTWAWINDA,
    ("pelvis", "t12", "neck", "right_clavicle", "right_shoulder", "right_elbow", "right_wrist", "left_clavicle",
     "left_shoulder", "left_elbow", "left_wrist", "right_hip", "right_knee", "right_ankle", "left_hip", "left_knee",
     "left_ankle", "head_top", "right_fingertips", "left_fingertips", "right_toes", "left_toes"),
    [("pelvis", "pelvis", "pelvis", "t12", _UP), ("stern", "stern", "t12", "neck", _UP),
     ("head", "head", "neck", "head_top", _UP),
     *_arm("right", "neck", "stern", True), *_arm("left", "neck", "stern", True), *_leg("right"), *_leg("left")],
)  # fmt: skip

SKELETONS: dict[str, Skeleton] = {s.name: s for s in (ERGOWEAR_SKELETON, MTWAWINDA_SKELETON)}


def skeleton_for(segments: Skeleton | str | Sequence[str]) -> Skeleton:
    """The skeleton of a segment set: a :class:`Skeleton`, a set name (``"mtwawinda"``), a dataset name
    ending in one (``"synth-ergowear"``) or the dataset's segment names in order."""
    if isinstance(segments, Skeleton):
        return segments
    if isinstance(segments, str):
        for name, sk in SKELETONS.items():
            if segments == name or segments.endswith(f"-{name}"):
                return sk
        raise KinematicsError(f"no kinematic model for {segments!r}; expected one of {sorted(SKELETONS)} "
                              "(or a dataset named after one)")  # fmt: skip
    segs = tuple(segments)
    for sk in SKELETONS.values():
        if segs == sk.segments:
            return sk
    raise KinematicsError(f"no kinematic model for the {len(segs)} segments {list(segs)[:4]}...; expected the "
                          f"segment order of one of {sorted(SKELETONS)}")  # fmt: skip


def _unit(q: Array) -> Array:
    with np.errstate(invalid="ignore", divide="ignore"):
        return q / np.linalg.norm(q, axis=-1, keepdims=True)


# The kernels evaluate the numpy formulas (normalise, :func:`rotations.rotate`'s Rodrigues form, the walk out
# from the root, the Euclidean norm) per sample with numpy's operation order and no fused multiply-add, so
# their outputs are bit-identical to the array expressions they replace.


@njit(cache=True, error_model="numpy")
def _walk(q, bone_segment, bone_start, bone_end, bones, root_index, root, pos):  # pragma: no cover - compiled
    """Keypoints ``pos`` ``(N, K, 3)`` from orientations ``q`` ``(N, S, 4)``: ``pos[:, root_index] = root``
    ``(N, 3)``, then bone by bone ``pos[end] = pos[start] + rotate(q̂[segment], bones[b])`` (``bones`` ``(B, 3)``
    in the segment frames)."""
    for i in range(q.shape[0]):
        pos[i, root_index, 0] = root[i, 0]
        pos[i, root_index, 1] = root[i, 1]
        pos[i, root_index, 2] = root[i, 2]
        for j in range(bones.shape[0]):
            s = bone_segment[j]
            w, x, y, z = q[i, s, 0], q[i, s, 1], q[i, s, 2], q[i, s, 3]
            n = math.sqrt(w * w + x * x + y * y + z * z)
            w, x, y, z = w / n, x / n, y / n, z / n
            rx, ry, rz = qrotate(w, x, y, z, bones[j, 0], bones[j, 1], bones[j, 2])
            a, e = bone_start[j], bone_end[j]
            pos[i, e, 0] = pos[i, a, 0] + rx
            pos[i, e, 1] = pos[i, a, 1] + ry
            pos[i, e, 2] = pos[i, a, 2] + rz


@njit(cache=True)
def _distances_cm(a, b, out):  # pragma: no cover - compiled
    """``out[i] = CM · |a[i] − b[i]|`` for rows of 3-vectors ``(N, 3)`` (m in, cm out)."""
    for i in range(a.shape[0]):
        dx, dy, dz = a[i, 0] - b[i, 0], a[i, 1] - b[i, 1], a[i, 2] - b[i, 2]
        out[i] = CM * math.sqrt(dx * dx + dy * dy + dz * dz)


def forward_kinematics(
    quat: ArrayLike,
    skeleton: Skeleton | str | Sequence[str],
    lengths: Mapping[str, float] | ArrayLike | None = None,
    scale: float = 1.0,
    root_position: ArrayLike | None = None,
) -> Array:
    """Keypoint positions ``(..., K, 3)`` in metres (NWU world) from segment orientations ``(..., S, 4)``.

    ``quat`` is ``w, x, y, z`` segment → world (normalised here; NaN rows give NaN for every keypoint
    they move). The root keypoint sits at the origin, or at ``root_position`` ``(..., 3)`` (m). Bone
    lengths are the defaults, or ``lengths``/``scale`` as in :meth:`Skeleton.lengths`. Vectorised over
    every leading axis (time, batch).
    """
    sk = skeleton_for(skeleton)
    q = np.asarray(quat, dtype=np.float64)
    if q.ndim < 2 or q.shape[-2:] != (len(sk.segments), 4):
        raise KinematicsError(f"quat must be (..., {len(sk.segments)}, 4) for skeleton {sk.name!r} "
                              f"(w, x, y, z per segment), got shape {q.shape}")  # fmt: skip
    bones = sk.local_bones(lengths, scale)  # (B, 3)
    lead = q.shape[:-2]
    rows = np.ascontiguousarray(q.reshape(-1, *q.shape[-2:]))
    root = np.zeros((rows.shape[0], 3)) if root_position is None else np.ascontiguousarray(np.broadcast_to(
        np.asarray(root_position, dtype=np.float64), (*lead, 3)).reshape(-1, 3))  # fmt: skip
    pos = np.empty((rows.shape[0], sk.n_keypoints, 3))
    _walk(rows, sk.bone_segments, sk.bone_starts, sk.bone_ends, bones, sk.root, root, pos)
    return pos.reshape(*lead, sk.n_keypoints, 3)


def keypoint_errors(
    q_est: ArrayLike,
    q_ref: ArrayLike,
    skeleton: Skeleton | str | Sequence[str],
    lengths: Mapping[str, float] | ArrayLike | None = None,
    scale: float = 1.0,
    ref_positions: ArrayLike | None = None,
) -> Array:
    """Root-relative keypoint position error ``(..., K)`` in centimetres.

    Both poses ``(..., S, 4)`` go through the same model and lengths with the root at the origin, so the
    error is what the orientation errors alone do to the body (the root's entry is 0 by construction).
    NaN where either pose cannot place the keypoint (a NaN reference on its path). ``ref_positions`` is
    ``forward_kinematics(q_ref, skeleton, lengths, scale)`` when the caller already has it (scoring many
    estimators against one reference); ``q_ref`` is then not used.
    """
    p_est = forward_kinematics(q_est, skeleton, lengths, scale)
    p_ref = forward_kinematics(q_ref, skeleton, lengths, scale) if ref_positions is None else ref_positions
    a, b = np.broadcast_arrays(p_est, np.asarray(p_ref, dtype=np.float64))
    out = np.empty(a.shape[:-1])
    _distances_cm(np.ascontiguousarray(a.reshape(-1, 3)), np.ascontiguousarray(b.reshape(-1, 3)), out.reshape(-1))
    return out


def scored_keypoints(skeleton: Skeleton | str | Sequence[str]) -> list[int]:
    """Keypoints that enter pooled position errors: every one but the root (0 by construction)."""
    sk = skeleton_for(skeleton)
    return [k for k in range(sk.n_keypoints) if k != sk.root]


def heading_frame(quat: ArrayLike, skeleton: Skeleton | str | Sequence[str]) -> Array:
    """Yaw-only quaternions ``(..., 4)`` of the root segment's heading, so that views can face the body.

    The heading is the azimuth of the root segment's forward (x) axis in the world; rotating a pose by
    the inverse turns the body to face +x (north) without changing its tilt.
    """
    sk = skeleton_for(skeleton)
    q = _unit(np.asarray(quat, dtype=np.float64)[..., sk.bones[0].segment, :])
    fwd = rot.rotate(q, np.array(_FORWARD))
    yaw = np.arctan2(fwd[..., 1], fwd[..., 0])
    return np.stack([np.cos(yaw / 2), np.zeros_like(yaw), np.zeros_like(yaw), np.sin(yaw / 2)], axis=-1)
