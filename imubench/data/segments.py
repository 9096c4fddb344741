"""Body-segment definitions of the two CIP hardware setups (facts from the CIP dataset / hipose).

Segment orders are fixed per dataset and shared by the simulator, the importers, the environments
and the leaderboard. ``parents[i]`` is the index of segment ``i``'s parent in the kinematic tree
(``-1`` for the root, the pelvis); it follows the published segment adjacency. Lengths are the default
bone lengths in metres (the bone that starts at the segment's origin and points to its child).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass


@dataclass(frozen=True)
class SegmentSet:
    """A named, ordered set of body segments with their kinematic tree and default bone lengths (m)."""

    name: str
    segments: tuple[str, ...]
    parents: tuple[int, ...]
    lengths: tuple[float, ...]

    def __post_init__(self) -> None:
        n = len(self.segments)
        if len(self.parents) != n or len(self.lengths) != n:
            raise ValueError(f"segment set {self.name!r}: segments, parents and lengths differ in length")
        for i, p in enumerate(self.parents):
            if p >= i:
                raise ValueError(f"segment set {self.name!r}: parent of {self.segments[i]!r} must come first")

    @property
    def n(self) -> int:
        return len(self.segments)

    def index(self, segment: str) -> int:
        """Index of ``segment`` in this set's order; a clear error for unknown names."""
        try:
            return self.segments.index(segment)
        except ValueError:
            raise KeyError(f"unknown segment {segment!r} for {self.name}; expected one of {self.segments}") from None

    def adjacency(self) -> list[tuple[int, int]]:
        """Undirected (parent, child) edges of the kinematic tree, usable as a graph for TGCN models."""
        return [(p, i) for i, p in enumerate(self.parents) if p >= 0]


#: Low-cost 9-IMU upper-body garment (MPU9250). IMU order s1, t4, head, rua, rla, rh, lua, lla, lh.
ERGOWEAR = SegmentSet(
    name="ergowear",
    segments=(
        "pelvis",
        "t8",
        "neck",
        "right_upper_arm",
        "right_forearm",
        "right_hand",
        "left_upper_arm",
        "left_forearm",
        "left_hand",
    ),
    parents=(-1, 0, 1, 1, 3, 4, 1, 6, 7),
    lengths=(0.30, 0.25, 0.10, 0.35, 0.25, 0.10, 0.35, 0.25, 0.10),
)

#: High-end 17-sensor Xsens MTw Awinda full-body setup.
MTWAWINDA = SegmentSet(
    name="mtwawinda",
    segments=(
        "pelvis",
        "stern",
        "head",
        "right_shoulder",
        "right_upper_arm",
        "right_forearm",
        "right_hand",
        "left_shoulder",
        "left_upper_arm",
        "left_forearm",
        "left_hand",
        "right_upper_leg",
        "right_lower_leg",
        "right_foot",
        "left_upper_leg",
        "left_lower_leg",
        "left_foot",
    ),
    parents=(-1, 0, 1, 1, 3, 4, 5, 1, 7, 8, 9, 0, 11, 12, 0, 14, 15),
    lengths=(0.30, 0.25, 0.10, 0.10, 0.35, 0.25, 0.10, 0.10, 0.35, 0.25, 0.10, 0.45, 0.43, 0.10, 0.45, 0.43, 0.10),
)

#: A single sensor (BROAD).
SINGLE_IMU = SegmentSet(name="single", segments=("imu",), parents=(-1,), lengths=(0.0,))

#: The 23 segments of Xsens MVN ground truth, in file order.
XSENS23: tuple[str, ...] = (
    "pelvis", "l5", "l3", "t12", "t8", "neck", "head",
    "right_shoulder", "right_upper_arm", "right_forearm", "right_hand",
    "left_shoulder", "left_upper_arm", "left_forearm", "left_hand",
    "right_upper_leg", "right_lower_leg", "right_foot", "right_toe",
    "left_upper_leg", "left_lower_leg", "left_foot", "left_toe",
)  # fmt: skip

#: Indices into XSENS23 giving each dataset's segments, in that dataset's order.
XSENS_TO_ERGOWEAR: tuple[int, ...] = (0, 4, 5, 8, 9, 10, 12, 13, 14)
XSENS_TO_MTWAWINDA: tuple[int, ...] = (0, 4, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 19, 20, 21)

SEGMENT_SETS: dict[str, SegmentSet] = {s.name: s for s in (ERGOWEAR, MTWAWINDA, SINGLE_IMU)}


def find_segment_set(segments: Sequence[str]) -> SegmentSet | None:
    """The known segment set with exactly these ``segments``, in this order; None when no set has them."""
    return next((s for s in SEGMENT_SETS.values() if s.segments == tuple(segments)), None)
